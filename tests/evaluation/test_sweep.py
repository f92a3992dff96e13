"""`topolog sweep`: every combination, scored on stored descriptors, best setting found."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.annotate.job import annotate_log
from topolog.channels.read import CameraResults
from topolog.cli import app
from topolog.errors import ParameterError
from topolog.evaluation import Truth, TruthSegment
from topolog.evaluation.sweep import Axis, parse_axis, settings, sweep_results
from topolog.pipeline.params import Parameters

TRUTH = FIXTURES / "office_pano.truth.csv"
CAMERA = "/camera/image/compressed"
runner = CliRunner()


# ------------------------------------------------------------------------------------ the grid
def test_parse_axis_resolves_bare_names_and_keeps_values() -> None:
    axis = parse_axis("nu=0.25, 0.35,0.6")
    assert (axis.stage, axis.name, axis.values) == ("kalman", "nu", ("0.25", "0.35", "0.6"))
    assert parse_axis("bubble_detector.tau_3=5").key == "bubble_detector.tau_3"


@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("nu", "expected NAME=V1"),
        ("nu=", "comma-separated"),
        ("nu=0.3,,0.4", "comma-separated"),
        ("no_such_parameter=1", "unknown parameter"),
        ("pipeline.reduce=1,2", "reuses the descriptors"),
    ],
)
def test_parse_axis_refuses(spec: str, expected: str) -> None:
    with pytest.raises(ParameterError, match=expected):
        parse_axis(spec)


def test_descriptor_parameters_cannot_be_swept() -> None:
    gist_param = next(iter(Parameters().resolved(["gist"])["gist"]))
    with pytest.raises(ParameterError, match="annotate once per value"):
        parse_axis(f"gist.{gist_param}=1,2")


@hsettings(max_examples=30, deadline=None)
@given(st.lists(st.integers(1, 4), min_size=1, max_size=3))
def test_settings_are_the_full_product(sizes: list[int]) -> None:
    keys = ["kalman.nu", "bubble_detector.tau_3", "graph.match_threshold"]
    axes = [Axis(*keys[i].split("."), tuple(str(v) for v in range(n))) for i, n in enumerate(sizes)]
    grid = settings(axes)
    assert len(grid) == math.prod(sizes)
    assert len({tuple(s.items()) for s in grid}) == len(grid)
    assert all(list(s) == [a.key for a in axes] for s in grid)


def test_repeated_or_huge_grids_are_refused() -> None:
    axis = Axis("kalman", "nu", ("1", "2"))
    with pytest.raises(ParameterError, match="given twice"):
        settings([axis, axis])
    big = Axis("kalman", "nu", tuple(str(i) for i in range(101)))
    other = Axis("graph", "match_threshold", tuple(str(i) for i in range(100)))
    with pytest.raises(ParameterError, match="more than"):
        settings([big, other])


# ------------------------------------------------------------------- on synthetic descriptors
def _synthetic(n_places: int = 6, length: int = 50) -> tuple[CameraResults, Truth]:
    """GIST-like descriptors that jump at each place boundary, and the matching truth."""
    rng = np.random.default_rng(3)
    n = n_places * length
    means = rng.normal(0.0, 1.0, (n_places, 18))
    gist = np.exp(means[np.arange(n) // length] + 0.05 * rng.normal(size=(n, 18)))
    times = 1_000_000_000 + np.arange(n, dtype=np.int64) * 100_000_000
    rows = tuple(
        TruthSegment(
            int(times[k * length]), int(times[k * length]) + length * 100_000_000, f"p{k}", "place"
        )
        for k in range(n_places)
    )
    results = CameraResults(
        camera="/cam",
        frame_indices=np.arange(n, dtype=np.int64),
        log_times=times,
        stamps=times,
        descriptors={"gist": gist.astype(np.float32)},
        eta00=None,
        variance=None,
        events={"gist": []},
        primary=None,
    )
    return results, Truth(rows)


def test_sweep_rows_score_the_known_outcome_of_each_setting() -> None:
    # The constructed case: 6 places of 50 frames, 5 true changes (frames 50, 100, ..., 250). Each
    # place has its own mean in all 18 dimensions (drawn with sd 1) under noise of sd 0.05, so after
    # normalisation every boundary is a clean step far above the noise in most dimensions.
    # * nu = 0.6 (the working threshold): each step is found, at its frame (the detector's delay
    #   correction is exact on a clean step), and nothing else: 5 detections, all true positives,
    #   P = R = F1 = 1, TDR 1; the 6 detected segments are the 6 places: covering 1, ARI 1, one
    #   detected place per true visit and back (over = under = 1).
    # * nu = 50: |k| of a unit-scale step never comes near 50: no detection at all. Precision is 1
    #   by convention with nothing detected, recall 0, F1 0, TDR 0. The one segment spans all 300
    #   frames: covering = sum over the 6 places of (50/300) * IoU = 6 * (1/6) * (50/300) = 1/6; it
    #   holds the 6 true visits (under-segmentation 6, over 1) and a single cluster has ARI 0.
    # No place is visited twice, so revisit accuracy does not apply (None) in either case.
    results, truth = _synthetic()
    sweep = sweep_results(
        results, truth.at(results.log_times), [parse_axis("nu=0.6,50"), parse_axis("tau_3=5,20")]
    )
    assert [(r.setting["kalman.nu"], r.setting["bubble_detector.tau_3"]) for r in sweep.rows] == [
        ("0.6", "5"), ("0.6", "20"), ("50", "5"), ("50", "20")
    ]
    assert {r.method for r in sweep.rows} == {"gist"}
    assert sweep.detections == 2  # tau_3 does not touch the GIST detector: 2 runs, not 4
    found, none = sweep.rows[0].metrics, sweep.rows[2].metrics
    assert sweep.rows[1].metrics == found and sweep.rows[3].metrics == none
    assert (found.n_frames, found.n_true_changes, found.margin_frames) == (300, 5, 5)
    assert (found.n_detections, found.true_positives, found.false_positives) == (5, 5, 0)
    assert found.false_negatives == 0 and found.transition_detection_rate == 1.0
    assert (found.precision, found.recall, found.f1) == (1.0, 1.0, 1.0)
    assert (found.covering, found.adjusted_rand_index) == (1.0, 1.0)
    assert (found.over_segmentation, found.under_segmentation) == (1.0, 1.0)
    assert found.revisit_accuracy is None
    assert (none.n_detections, none.true_positives, none.false_negatives) == (0, 0, 5)
    assert (none.precision, none.recall, none.f1) == (1.0, 0.0, 0.0)
    assert none.transition_detection_rate == 0.0
    assert none.covering == pytest.approx(1 / 6)
    assert (none.over_segmentation, none.under_segmentation) == (1.0, 6.0)
    assert none.adjusted_rand_index == 0.0 and none.revisit_accuracy is None
    best = sweep.best()["gist"]
    assert best.setting["kalman.nu"] == "0.6"
    assert sweep.baselines["gist"].n_detections == 5  # the random floor at the best count
    text = sweep.format()
    assert "best gist: kalman.nu=0.6" in text and "tau_3" not in text.splitlines()[-1]


def test_sweep_refuses_a_truth_of_another_length() -> None:
    results, truth = _synthetic()
    other, _ = _synthetic(n_places=3)
    with pytest.raises(ParameterError, match="frames"):
        sweep_results(results, truth.at(other.log_times), [parse_axis("nu=1")])


# ------------------------------------------------------------------------ the command, on a log
@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("sweep") / "office_pano.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", path)
    annotate_log(path, progress=False)
    return path


def _sweep(*args: str) -> list[dict[str, Any]]:
    result = runner.invoke(app, ["sweep", *args, "--json"])
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)  # type: ignore[no-any-return]


def test_sweep_command_on_an_annotated_log(annotated: Path) -> None:
    before = annotated.read_bytes()
    [out] = _sweep(
        str(annotated), "--truth", str(TRUTH), "-p", "nu=0.3,0.6,1.2", "-p", "tau_3=5,20"
    )
    assert annotated.read_bytes() == before
    assert out["camera"] == CAMERA and out["frames"] == 210
    assert len(out["rows"]) == 3 * 2 * 3  # settings x methods (gist, bubble, place)
    assert out["detections"] == 3 + 2 + 1  # place depends on neither axis: detected once
    gist_f1 = {r["setting"]["kalman.nu"]: r["f1"] for r in out["rows"] if r["method"] == "gist"}
    assert len(set(gist_f1.values())) > 1
    assert set(out["best"]) == {"gist", "bubble", "place"}
    for method, best in out["best"].items():
        assert best["f1"] == max(r["f1"] for r in out["rows"] if r["method"] == method)


def test_sweep_at_the_stored_setting_matches_evaluate(annotated: Path) -> None:
    # The pipeline default the log was annotated with: the sweep re-runs exactly that.
    nu = Parameters().resolved()["kalman"]["nu"]
    primary = Parameters().resolved()["pipeline"]["primary"]
    [out] = _sweep(str(annotated), "--truth", str(TRUTH), "-p", f"nu={nu}")
    result = runner.invoke(app, ["evaluate", str(annotated), "--truth", str(TRUTH), "--json"])
    stored = json.loads(result.stdout)["cameras"][CAMERA]["methods"]
    for row in out["rows"]:
        expected = dict(stored[row["method"]])
        expected.pop("random_baseline")
        got = {k: v for k, v in row.items() if k not in ("setting", "method")}
        if row["method"] != primary:  # the log holds graph nodes of the primary method only
            for key in ("revisit_accuracy", "adjusted_rand_index"):
                got.pop(key), expected.pop(key)
        assert got == expected


def test_sweep_table_and_errors(annotated: Path) -> None:
    result = runner.invoke(app, ["sweep", str(annotated), "-p", "nu=0.3,1.2"])
    assert result.exit_code == 0, result.output
    assert "correct%" in result.stdout and "best gist: kalman.nu=" in result.stdout
    result = runner.invoke(app, ["sweep", str(annotated), "-p", "gist.size=1,2"])
    assert result.exit_code == 2 and len(result.stderr.strip().splitlines()) == 1
    result = runner.invoke(app, ["sweep", str(annotated)])
    assert result.exit_code != 0
