"""`topolog diff A B`: what changed between two annotation runs of one recording."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.annotate.job import annotate_log
from topolog.channels.read import CameraResults, LogResults
from topolog.cli import app
from topolog.errors import EvaluationError
from topolog.evaluation.diff import Detection, check_same_recording, graph_of, match
from topolog.evaluation.logs import Margins
from topolog.pipeline import Parameters, RunSpec

CAMERA = "/camera/image/compressed"
runner = CliRunner()


def _d(*frames: int) -> list[Detection]:
    return [Detection(f, 1_000_000_000 * f) for f in frames]


def test_same_frame_first_then_within_the_margin() -> None:
    removed, added, shifted = match(_d(10, 12, 50, 90), _d(12, 14, 70, 91), Margins(5))
    # 12 stays; 10 and 14 are 4 apart: shifted; 50 and 70 are too far: removed and added.
    assert [(x.frame, y.frame) for x, y in shifted] == [(10, 14), (90, 91)]
    assert [d.frame for d in removed] == [50] and [d.frame for d in added] == [70]
    assert match(_d(10), _d(16), Margins(5)) == (_d(10), _d(16), [])
    assert match(_d(10), _d(16), Margins(None, 6.0))[2] == [(_d(10)[0], _d(16)[0])]
    assert match(_d(10), _d(16), Margins(10, 1.0))[2] == []  # both margins, both must hold
    assert match([], _d(3), Margins()) == ([], _d(3), [])


def _camera(times: list[int], nodes: list[int] | None = None) -> CameraResults:
    n = len(times)
    return CameraResults(
        camera=CAMERA, frame_indices=np.arange(n, dtype=np.int64),
        log_times=np.asarray(times, np.int64), stamps=np.asarray(times, np.int64),
        descriptors={"gist": np.zeros((n, 18), np.float32)}, eta00=None, variance=None,
        events={"gist": []}, primary=None if nodes is None else "gist",
        labels={} if nodes is None else {"gist": np.asarray(nodes, np.int64)},
    )


def test_graph_places_visits_and_revisits() -> None:
    graph = graph_of(_camera(list(range(9)), [0, 0, -1, 0, 1, 1, 0, 2, 1]))
    # the gap in node 0 does not end its visit; 0 again at 6 and 1 again at 8 are revisits
    assert (graph.method, graph.places, graph.visits) == ("gist", 3, 5)
    assert [r.frame for r in graph.revisits] == [6, 8]
    assert graph_of(_camera([0, 1])).method is None


def _run(path: str, times: list[int], **identity: str) -> LogResults:
    return LogResults(Path(path), dict(identity), Parameters(), {CAMERA: _camera(times)})


def test_the_same_recording_by_identity_or_frame_times() -> None:
    ident = {"original_size": "10", "original_data_end": "8", "original_data_crc": "0",
             "original_tail_sha256": "ab" * 32}
    assert check_same_recording(_run("a", [1, 2], **ident), _run("b", [5], **ident))[0] == \
        "identity"
    other = dict(ident, original_size="11")
    by, why = check_same_recording(_run("a", [1, 2], **ident), _run("b", [1, 2], **other))
    assert by == "frame_times" and "original files differ (size)" in why
    assert check_same_recording(_run("a", [1, 2]), _run("b", [1, 2]))[0] == "frame_times"
    with pytest.raises(EvaluationError, match="not an annotation of the same recording as a"):
        check_same_recording(_run("a", [1, 2], **ident), _run("b", [1, 3], **other))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(campus annotated with the defaults, the same annotated with a much higher tau_3)."""
    folder = tmp_path_factory.mktemp("diff")
    a = folder / "campus.mcap"
    shutil.copy2(FIXTURES / "campus_pano.mcap", a)
    annotate_log(a, progress=False)
    b = folder / "campus.tau.mcap"
    spec = RunSpec(params=Parameters().with_flags(["bubble_detector.tau_3=20"]))
    annotate_log(FIXTURES / "campus_pano.mcap", spec, output=b, progress=False)
    return a, b


def test_a_run_against_itself_is_unchanged(runs: tuple[Path, Path]) -> None:
    a, _ = runs
    result = runner.invoke(app, ["diff", str(a), str(a), "--fail-on-change"])
    assert result.exit_code == 0, result.output
    assert "parameters: the same" in result.stdout
    assert "changed: nothing beyond the margin" in result.stdout


def test_a_changed_parameter_is_named_and_what_moved_is_listed(runs: tuple[Path, Path]) -> None:
    a, b = runs
    text = runner.invoke(app, ["diff", str(a), str(b)])
    assert text.exit_code == 0, text.output  # without --fail-on-change a change is only shown
    assert "bubble_detector.tau_3: 5.0 -> 20.0" in text.stdout
    assert "same recording: the same original file" in text.stdout
    result = runner.invoke(app, ["diff", str(a), str(b), "--fail-on-change", "--json"])
    assert result.exit_code == 1, result.output
    out = json.loads(result.stdout)
    assert out["parameters"] == [{"name": "bubble_detector.tau_3", "a": 5.0, "b": 20.0}]
    assert out["same_recording"]["by"] == "identity" and not out["version_changed"]
    camera = out["cameras"][CAMERA]
    bubble, gist = camera["methods"]["bubble"], camera["methods"]["gist"]
    assert not gist["changed"] and gist["a"] == gist["b"]
    assert bubble["changed"] and bubble["b"] < bubble["a"]
    assert len(bubble["removed"]) - len(bubble["added"]) == bubble["a"] - bubble["b"]
    assert all("window" in d and "time_s" in d for d in bubble["removed"])
    assert not camera["methods"]["place"]["changed"]  # a bubble parameter leaves place alone
    assert camera["places"]["method"] == ["place", "place"]  # the default primary method
    assert out["changed"] and any("bubble" in line for line in out["changes"])
    assert "topolog: changed:" in result.stderr


def test_refusals_are_exit_2(runs: tuple[Path, Path], tmp_path: Path) -> None:
    a, _ = runs
    office = FIXTURES / "office_pano.mcap"  # not annotated
    result = runner.invoke(app, ["diff", str(a), str(office)])
    assert result.exit_code == 2 and "has no topolog annotations" in result.stderr
    other = tmp_path / "office.mcap"
    shutil.copy2(office, other)
    annotate_log(other, RunSpec(method="gist"), progress=False)
    result = runner.invoke(app, ["diff", str(a), str(other)])
    assert result.exit_code == 2, result.output
    assert "not an annotation of the same recording" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    result = runner.invoke(app, ["diff", str(a), str(tmp_path / "nope.mcap")])
    assert result.exit_code == 2 and "no such file" in result.stderr


@pytest.mark.parametrize(("frames", "seconds"), [(10**20, None), (None, 1e30), (None, float("inf")),
                                                 (-1, None), (None, float("nan"))])
def test_a_margin_beyond_any_log_is_refused(frames: int | None, seconds: float | None) -> None:
    # 1e30 s and 1e20 frames overflowed the int64 arithmetic (a traceback, not exit 2)
    with pytest.raises(EvaluationError, match="must be between 0 and"):
        Margins.from_options(frames, seconds)
