"""`topolog evaluate LOG...`: several logs, each one's own truth, gates, exit codes, JUnit."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner, Result

from tests.paths import FIXTURES
from tests.recording import writers as W
from topolog.annotate.job import annotate_log
from topolog.cli import app
from topolog.evaluation.logs import truth_files

CAMERA = "/camera/image/compressed"
runner = CliRunner()


def _no_truth_log(path: Path, n: int = 30) -> Path:
    """Write a small JPEG log with no truth channel (and no CSV beside it)."""
    msgs = []
    for i in range(n):
        img = np.full((64, 128, 3), (i * 37) % 256, np.uint8)
        ok, buf = cv2.imencode(".jpg", img)
        assert ok
        msgs.append(W.compressed_msg("/cam/image/compressed", 1_700_000_000_000_000_000
                                     + i * 100_000_000, "jpeg", buf.tobytes()))
    return W.write_ros2_mcap(path, msgs)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Make office.mcap (annotated, truth CSV beside) and again.mcap (its copy, truth channel)."""
    folder = tmp_path_factory.mktemp("fleet")
    office = folder / "office.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", office)
    annotate_log(office, progress=False)
    shutil.copy2(FIXTURES / "office_pano.truth.csv", folder / "office.truth.csv")
    shutil.copy2(office, folder / "again.mcap")
    return folder


def _run(*args: str) -> Result:
    return runner.invoke(app, ["evaluate", *args])


def _json(*args: str, code: int = 0) -> dict[str, Any]:
    result = _run(*args, "--json")
    assert result.exit_code == code, result.output
    return json.loads(result.stdout)  # type: ignore[no-any-return]


def test_truth_files_beside_the_log() -> None:
    assert truth_files(Path("d/run.mcap")) == [Path("d/run.truth.csv")]
    assert truth_files(Path("d/run.bag")) == [Path("d/run.truth.csv")]
    assert truth_files(Path("d/run.topolog.mcap")) == [
        Path("d/run.topolog.truth.csv"), Path("d/run.truth.csv")]


def test_a_folder_is_every_log_with_its_own_truth(fleet: Path) -> None:
    out = _json(str(fleet))
    assert set(out) == {"logs", "aggregate", "no_truth", "errors", "gates"}
    by_name = {Path(e["log"]).name: e for e in out["logs"]}
    assert set(by_name) == {"office.mcap", "again.mcap"}
    assert by_name["office.mcap"]["truth"].endswith("office.truth.csv")  # the CSV beside it first
    assert by_name["again.mcap"]["truth"].endswith(":/ground_truth/place")
    one = by_name["office.mcap"]["cameras"][CAMERA]["methods"]["gist"]
    pooled = out["aggregate"]["methods"]["gist"]
    assert pooled["streams"] == 2 and pooled["true_positives"] == 2 * one["true_positives"]
    assert pooled["f1"] == pytest.approx(one["f1"])  # the same log twice pools to itself
    assert out["no_truth"] == [] and out["errors"] == [] and out["gates"]["passed"]


def test_one_log_keeps_its_json_shape_and_gets_gates_only_when_asked(fleet: Path) -> None:
    office = str(fleet / "office.mcap")
    assert set(_json(office)) == {"log", "truth", "results_from", "cameras"}
    gated = _json(office, "--fail-under", "recall=0.5")
    assert set(gated) == {"log", "truth", "results_from", "cameras", "gates"}
    # one check per camera x method: gist, bubble and place (the default runs all three)
    assert gated["gates"]["passed"] and gated["gates"]["checks"][0]["checked"] == 3


def test_a_gate_passes_fails_and_names_the_row(fleet: Path, tmp_path: Path) -> None:
    glob = str(fleet / "*.mcap")
    ok = _run(glob, "--fail-under", "recall=0.9", "--method", "bubble")
    assert ok.exit_code == 0, ok.output
    assert "gates on bubble: recall >= 0.9: passed (2 checks)" in ok.stdout
    junit = tmp_path / "places.xml"
    bad = _run(glob, "--fail-under", "f1=0.9", "--fail-over", "false_positives=10",
               "--junit", str(junit))
    assert bad.exit_code == 1, bad.output
    for log in ("office", "again"):
        assert f"{log}.mcap {CAMERA} gist: f1 = 0.6667 < 0.9 (floor)" in bad.stdout
        assert f"{log}.mcap {CAMERA} place: f1 = 0.75 < 0.9 (floor)" in bad.stdout
    assert "bubble: f1" not in bad.stdout  # bubble scores 1.0 here: no failure for it
    root = ET.parse(junit).getroot()
    assert (root.get("tests"), root.get("failures")) == ("6", "4")  # 2 logs x 3 methods
    messages = sorted(f.get("message") for f in root.iter("failure"))
    assert messages == ["f1 = 0.6667 < 0.9 (floor)"] * 2 + ["f1 = 0.75 < 0.9 (floor)"] * 2
    as_json = _run(glob, "--fail-under", "f1=0.9", "--json")
    assert as_json.exit_code == 1
    assert not json.loads(as_json.stdout)["gates"]["passed"]
    assert "topolog: gate failed:" in as_json.stderr  # the why, where a CI log shows it


def test_usage_errors_are_exit_2(fleet: Path) -> None:
    glob = str(fleet / "*.mcap")
    unknown = _run(glob, "--fail-under", "F1=0.8")
    assert unknown.exit_code == 2 and "unknown metric 'F1'" in unknown.stderr
    truth = _run(glob, "--truth", str(fleet / "office.truth.csv"))
    assert truth.exit_code == 2 and "--truth FILE describes one log" in truth.stderr
    nothing = _run(str(fleet / "*.bag"))
    assert nothing.exit_code == 2 and "no logs matched" in nothing.stderr


def test_logs_without_truth_are_listed_and_fail_a_gate(fleet: Path, tmp_path: Path) -> None:
    shutil.copy2(fleet / "office.mcap", tmp_path / "office.mcap")
    shutil.copy2(fleet / "office.truth.csv", tmp_path / "office.truth.csv")
    _no_truth_log(tmp_path / "plain.mcap")
    out = _json(str(tmp_path))
    assert [Path(e["log"]).name for e in out["logs"]] == ["office.mcap"]
    assert [Path(e["log"]).name for e in out["no_truth"]] == ["plain.mcap"]
    assert "plain.truth.csv" in out["no_truth"][0]["reason"]
    text = _run(str(tmp_path))
    assert text.exit_code == 0 and "not evaluated, no truth:" in text.stdout
    gated = _run(str(tmp_path), "--fail-under", "recall=0.5")
    assert gated.exit_code == 1 and "plain.mcap: no truth" in gated.stdout
    allowed = _run(str(tmp_path), "--fail-under", "recall=0.5", "--allow-missing-truth")
    assert allowed.exit_code == 0, allowed.output
    (tmp_path / "office.mcap").unlink()
    nothing = _run(str(tmp_path))
    assert nothing.exit_code == 2 and "nothing evaluated" in nothing.stderr


def test_an_unreadable_log_is_exit_2_and_the_others_still_count(
    fleet: Path, tmp_path: Path
) -> None:
    shutil.copy2(fleet / "office.mcap", tmp_path / "office.mcap")
    (tmp_path / "broken.mcap").write_bytes(b"\x89MCAP0\r\nnot really")
    junit = tmp_path / "out.xml"
    result = _run(str(tmp_path), "--truth", "channel", "--junit", str(junit), "--json")
    assert result.exit_code == 2, result.output
    out = json.loads(result.stdout)
    assert [Path(e["log"]).name for e in out["logs"]] == ["office.mcap"]
    assert [Path(e["log"]).name for e in out["errors"]] == ["broken.mcap"]
    assert "broken.mcap" in result.stderr
    assert len(list(ET.parse(junit).getroot().iter("error"))) == 1


def test_one_unreadable_log_still_gets_its_junit_file(tmp_path: Path) -> None:
    broken = tmp_path / "broken.mcap"
    broken.write_bytes(b"\x89MCAP0\r\nnot really")
    junit = tmp_path / "out.xml"
    result = _run(str(broken), "--truth", str(FIXTURES / "office_pano.truth.csv"),
                  "--junit", str(junit))
    assert result.exit_code == 2 and result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1
    errors = list(ET.parse(junit).getroot().iter("error"))
    assert len(errors) == 1 and "broken.mcap" in (errors[0].get("message") or "")
