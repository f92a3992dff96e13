"""Reading an annotated log's topolog channels back: exactly what annotate computed."""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.annotate.job import annotate_log
from topolog.channels.read import is_annotated, read_results, results_from_stream, stored_parameters
from topolog.errors import RecordingError
from topolog.pipeline import Parameters, RunSpec

CAMERA = "/camera/image/compressed"


@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """office_pano annotated once (non-default nu and primary, so stored parameters matter)."""
    path = tmp_path_factory.mktemp("results") / "office_pano.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", path)
    params = Parameters().with_flags(["kalman.nu=0.5", "pipeline.primary=bubble"])
    result = annotate_log(path, RunSpec(params=params), progress=False)
    return path, result


def test_round_trip_equals_what_annotate_computed(annotated: tuple[Path, object]) -> None:
    path, result = annotated
    stream = result.streams[0]  # type: ignore[attr-defined]
    back = read_results(path).cameras[CAMERA]
    assert back.n_frames == stream.n_frames > 0
    np.testing.assert_array_equal(back.frame_indices, stream.frame_indices)
    np.testing.assert_array_equal(back.log_times, stream.log_times)
    np.testing.assert_array_equal(back.stamps, stream.stamps)
    assert back.methods == ("gist", "bubble", "place")
    # gist and place both emit change points: each event names its method, so none is mixed up
    for name, method in stream.methods.items():
        # float32 is written with 9 significant digits: the exact vector comes back.
        np.testing.assert_array_equal(back.descriptors[name], method.descriptors)
        assert len(back.events[name]) == len(method.events) > 0
        for got, made in zip(back.events[name], method.events, strict=True):
            # A change declared at finish() is stamped on the last frame, the only change.
            last = stream.n_frames - 1
            if getattr(made, "declared_at", 0) > last:
                made = dataclasses.replace(made, declared_at=last)
            assert got == made
    extras = stream.methods["bubble"].extras
    np.testing.assert_array_equal(back.eta00, extras["eta00"])
    np.testing.assert_array_equal(back.variance, extras["variance"])
    # The place channel carries the primary method's graph (bubble here, by parameter).
    assert back.primary == "bubble"
    np.testing.assert_array_equal(back.node_ids, stream.methods["bubble"].labels)
    assert set(back.labels) == {"bubble"}


def test_in_memory_record_matches_the_read_back_one(annotated: tuple[Path, object]) -> None:
    path, result = annotated
    memory = results_from_stream(result.streams[0])  # type: ignore[attr-defined]
    back = read_results(path).cameras[CAMERA]
    assert memory.primary == back.primary
    assert memory.events == back.events
    assert set(memory.labels) == set(back.labels)
    for name in memory.labels:
        np.testing.assert_array_equal(memory.labels[name], back.labels[name])


def test_stored_parameters_come_back(annotated: tuple[Path, object]) -> None:
    path, _ = annotated
    params = read_results(path).parameters
    assert params.kwargs("kalman")["nu"] == 0.5
    assert params.kwargs("pipeline")["primary"] == "bubble"
    # Values equal to the defaults are not turned into overrides.
    assert set(params.overrides) == {"kalman", "pipeline"}


def test_stored_parameters_skip_unknown_names(caplog: pytest.LogCaptureFixture) -> None:
    resolved = Parameters().with_flags(["kalman.nu=0.9"]).resolved()
    resolved["kalman"]["no_such_name"] = 3
    resolved["no_such_stage"] = {"x": 1}
    with caplog.at_level(logging.WARNING):
        params = stored_parameters(json.dumps(resolved))
    assert params.overrides == {"kalman": {"nu": 0.9}}
    assert "no_such_name" in caplog.text and "no_such_stage" in caplog.text
    with pytest.raises(RecordingError, match="parameters JSON"):
        stored_parameters("{not json")


def test_camera_subset_and_unknown_camera(annotated: tuple[Path, object]) -> None:
    path, _ = annotated
    assert list(read_results(path, [CAMERA]).cameras) == [CAMERA]
    with pytest.raises(RecordingError, match="annotated cameras: /camera/image/compressed"):
        read_results(path, ["/camera/depth"])


def test_unannotated_log_is_refused_in_one_line(tmp_path: Path) -> None:
    copy = tmp_path / "plain.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", copy)
    assert not is_annotated(copy)
    assert not is_annotated(FIXTURES / "office_ros1.bag")
    with pytest.raises(RecordingError, match="topolog annotate") as error:
        read_results(copy)
    assert "\n" not in str(error.value)
