"""`topolog evaluate`: an annotated log and the same log evaluated on the fly score the same."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.annotate.job import annotate_log
from topolog.cli import app
from topolog.errors import EvaluationError
from topolog.evaluation.logs import truth_from_channel

TRUTH = FIXTURES / "office_pano.truth.csv"
CAMERA = "/camera/image/compressed"
runner = CliRunner()


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(annotated copy, untouched copy) of office_pano."""
    folder = tmp_path_factory.mktemp("evaluate")
    annotated, plain = folder / "annotated.mcap", folder / "plain.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", annotated)
    shutil.copy2(FIXTURES / "office_pano.mcap", plain)
    annotate_log(annotated, progress=False)
    return annotated, plain


def _json(*args: str) -> dict[str, Any]:
    result = runner.invoke(app, ["evaluate", *args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)  # type: ignore[no-any-return]


def test_annotated_equals_on_the_fly_and_input_untouched(logs: tuple[Path, Path]) -> None:
    annotated, plain = logs
    before = plain.read_bytes()
    stored = _json(str(annotated), "--truth", str(TRUTH))
    fresh = _json(str(plain), "--truth", str(TRUTH))
    assert plain.read_bytes() == before  # evaluating on the fly never writes the input
    assert stored["results_from"] == "channels" and fresh["results_from"] == "computed"
    assert stored["cameras"] == fresh["cameras"]
    methods = stored["cameras"][CAMERA]["methods"]
    assert set(methods) == {"gist", "bubble", "place"}
    gist, place = methods["gist"], methods["place"]
    assert gist["n_frames"] == 210 and gist["n_true_changes"] > 0
    # The primary method (place, the default) has graph nodes, so revisits are scored; the log
    # stores no graph of the others; gist and place flag no frame uninformative.
    assert place["adjusted_rand_index"] is not None and place["revisit_accuracy"] is not None
    assert gist["adjusted_rand_index"] is None and gist["uninformative_pct"] is None
    assert place["uninformative_pct"] is None
    assert methods["bubble"]["incoherent_pct"] is not None
    for row in methods.values():
        assert row["random_baseline"]["n_detections"] == row["n_detections"]
        assert 0.0 <= row["random_baseline"]["mean_f1"] <= 1.0


def test_table_shows_methods_and_the_random_floor(logs: tuple[Path, Path]) -> None:
    annotated, _ = logs
    result = runner.invoke(app, ["evaluate", str(annotated), "--truth", str(TRUTH)])
    assert result.exit_code == 0, result.output
    lines = result.stdout.splitlines()
    assert any(line.startswith("gist ") for line in lines)
    assert any(line.startswith("bubble ") for line in lines)
    assert any(line.startswith("place ") for line in lines)
    assert sum(line.startswith("random ") for line in lines) == 3


def test_truth_from_the_channel_by_default(logs: tuple[Path, Path]) -> None:
    annotated, _ = logs
    default = _json(str(annotated))
    named = _json(str(annotated), "--truth", "channel")
    assert default == named
    assert default["truth"].endswith("/ground_truth/place")
    # The channel and the CSV describe the same tour: the same true changes are found.
    csv = _json(str(annotated), "--truth", str(TRUTH))
    for method in ("gist", "bubble"):
        a = default["cameras"][CAMERA]["methods"][method]
        b = csv["cameras"][CAMERA]["methods"][method]
        assert a["n_true_changes"] == b["n_true_changes"]


def test_margins_are_passed_through(logs: tuple[Path, Path]) -> None:
    annotated, _ = logs
    seconds = _json(str(annotated), "--truth", str(TRUTH), "--margin-s", "0.5")
    gist = seconds["cameras"][CAMERA]["methods"]["gist"]
    assert gist["margin_frames"] is None and gist["margin_s"] == 0.5
    wide = _json(str(annotated), "--truth", str(TRUTH), "--margin-frames", "40")
    narrow = _json(str(annotated), "--truth", str(TRUTH), "--margin-frames", "0")
    tp_wide = wide["cameras"][CAMERA]["methods"]["gist"]["true_positives"]
    tp_narrow = narrow["cameras"][CAMERA]["methods"]["gist"]["true_positives"]
    assert tp_wide >= tp_narrow


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("start,end,label,kind\n0,1,a,place\n", "header must be"),
        ("start_ns,end_ns,label,kind\n5,1,a,place\n", "must be greater"),
        ("start_ns,end_ns,label,kind\n0,10,a,place\n", "none of the 210 frames"),
    ],
)
def test_bad_truth_file_is_exit_2_one_line(
    logs: tuple[Path, Path], tmp_path: Path, text: str, expected: str
) -> None:
    annotated, _ = logs
    truth = tmp_path / "bad.csv"
    truth.write_text(text)
    for command in ("evaluate", "sweep"):
        extra = ["--param", "nu=0.5"] if command == "sweep" else []
        result = runner.invoke(app, [command, str(annotated), "--truth", str(truth), *extra])
        assert result.exit_code == 2, result.output
        assert result.stdout == ""
        assert len(result.stderr.strip().splitlines()) == 1
        assert expected in result.stderr and "bad.csv" in result.stderr


def test_missing_truth_file_and_log(logs: tuple[Path, Path], tmp_path: Path) -> None:
    annotated, _ = logs
    result = runner.invoke(app, ["evaluate", str(annotated), "--truth", str(tmp_path / "no.csv")])
    assert result.exit_code == 2 and "cannot read the truth file" in result.stderr
    result = runner.invoke(app, ["evaluate", str(tmp_path / "no.mcap"), "--truth", str(TRUTH)])
    assert result.exit_code == 2 and len(result.stderr.strip().splitlines()) == 1


def test_unknown_camera_is_exit_2(logs: tuple[Path, Path]) -> None:
    annotated, _ = logs
    result = runner.invoke(app, ["evaluate", str(annotated), "--camera", "/nope"])
    assert result.exit_code == 2 and "annotated cameras" in result.stderr


class _NoTruthRecording:
    path = Path("run.mcap")

    def topics(self) -> dict[str, str]:
        return {"/camera/image": "sensor_msgs/msg/Image"}


def test_no_truth_channel_says_what_to_pass() -> None:
    with pytest.raises(EvaluationError, match="pass --truth FILE"):
        truth_from_channel(_NoTruthRecording())


def test_a_method_that_detects_nothing_is_scored_not_refused(tmp_path: Path) -> None:
    # A strict threshold leaves both detectors silent: evaluate scores "no detection" (recall 0
    # where the truth has changes) instead of failing.
    log = tmp_path / "office.mcap"
    shutil.copy(FIXTURES / "office_pano.mcap", log)
    result = runner.invoke(
        app,
        ["evaluate", str(log), "--truth", str(TRUTH), "--json",
         "-p", "kalman.nu=1000", "-p", "tau_3=1e9"],
    )
    assert result.exit_code == 0, result.output
    methods = json.loads(result.stdout)["cameras"][CAMERA]["methods"]
    for name in ("gist", "bubble"):
        assert methods[name]["n_detections"] == 0, name
        assert methods[name]["recall"] == 0.0 and methods[name]["f1"] == 0.0, name
