"""The pipeline: one detection stage whether fed from frames or from stored descriptors."""

from __future__ import annotations

import numpy as np
import pytest

import topolog.detectors.arrays.kalman as arrays_kalman
import topolog.pipeline.detection as detection
import topolog.pipeline.spilled as spilled
from tests.paths import FIXTURES
from topolog.detectors import Ignored
from topolog.pipeline import choose_methods, detect, run_stream
from topolog.pipeline.detection import Detectors
from topolog.pipeline.params import Parameters
from topolog.recording import open_recording

FIXTURE = FIXTURES / "office_pano.mcap"


def test_detect_from_arrays_equals_the_frame_pipeline() -> None:
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        methods, notes = choose_methods(info, "all")
        assert methods == ["gist", "bubble", "place"] and notes == []
        stream = run_stream(recording, info, methods=methods)
    gist, bubble, place = (stream.methods[m] for m in ("gist", "bubble", "place"))
    # the place method reads the very GIST the gist method computed (one GIST pass)
    assert np.array_equal(place.descriptors, gist.descriptors)
    again = detect(
        stream.log_times,
        gist=gist.descriptors,
        bubble=bubble.descriptors,
        eta00=bubble.extras["eta00"],
        variance=bubble.extras["variance"],
        place=gist.descriptors,
    )
    for method in (gist, bubble, place):
        assert again[method.name].events == method.events
        assert np.array_equal(again[method.name].labels, method.labels)
    assert gist.change_points, "the office loop has place changes"
    assert place.change_points, "the office loop has place changes"


def test_offline_gist_traces_are_the_same_in_memory_and_spilled(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # In memory the offline Kalman detector runs in its whole-array form; spilled descriptors,
    # and long ones, are fed to it frame by frame. The events and every frame's trace must not
    # tell them apart.
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["gist"])
    gist = stream.methods["gist"].descriptors
    in_memory = detect(stream.log_times, gist=gist)["gist"]
    monkeypatch.setattr(spilled, "SPILL_BYTES", 4096)
    monkeypatch.setattr(spilled, "BLOCK_BYTES", 8192)
    on_disk = detect(stream.log_times, gist=gist)["gist"]
    assert isinstance(on_disk.descriptors, spilled.SpilledRows)
    assert isinstance(in_memory.descriptors, np.ndarray)
    assert in_memory.events == on_disk.events and in_memory.change_points
    assert len(in_memory.traces) == len(gist)
    assert list(in_memory.traces) == list(on_disk.traces)
    assert any(any(row["abs_k_peak"]) for row in in_memory.traces)
    monkeypatch.undo()
    # past ARRAY_FORM_ROWS, in memory too, frame by frame (bounded memory): the same again
    monkeypatch.setattr(detection, "ARRAY_FORM_ROWS", 10)

    def whole_array_form(*_: object) -> None:
        raise AssertionError("the whole-array form ran past ARRAY_FORM_ROWS")

    monkeypatch.setattr(arrays_kalman, "kalman_events_with_traces", whole_array_form)
    long_log = detect(stream.log_times, gist=gist)["gist"]
    assert isinstance(long_log.descriptors, np.ndarray) and len(gist) > 10
    assert long_log.events == in_memory.events
    assert list(long_log.traces) == list(in_memory.traces)
    monkeypatch.undo()
    untraced = Detectors(["gist"], Parameters(), "offline", keep_traces=False)
    for i, row in enumerate(gist):
        untraced.update(i, int(stream.log_times[i]), gist=row)
    result = untraced.finish(len(gist), stream.log_times)["gist"]
    assert result.events == in_memory.events and len(result.traces) == 0


def test_parameters_change_the_result_and_causal_differs_from_offline() -> None:
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["gist"])
    gist = stream.methods["gist"].descriptors
    strict = detect(stream.log_times, gist=gist, params=Parameters().with_flags(["kalman.nu=50"]))
    assert strict["gist"].change_points == []
    assert len(strict["gist"].graph.nodes) == 1
    causal = detect(stream.log_times, gist=gist, normalization="causal")
    for cp in causal["gist"].change_points:
        assert cp.declared_at >= cp.index


def test_detect_without_traces_gives_the_same_events_and_graph() -> None:
    # Without traces detect() runs the whole-array detectors: same events, same places.
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["gist", "bubble"])
    gist, bubble = stream.methods["gist"], stream.methods["bubble"]
    arrays = dict(
        gist=gist.descriptors,
        bubble=bubble.descriptors,
        eta00=bubble.extras["eta00"],
        variance=bubble.extras["variance"],
    )
    cache: dict[object, object] = {}
    for normalization in ("offline", "causal", "offline"):  # the third run reuses the cache
        for flags in ([], ["kalman.nu=0.3", "tau_3=3"]):
            params = Parameters().with_flags(flags)
            online = detect(stream.log_times, params=params, normalization=normalization, **arrays)
            fast = detect(
                stream.log_times, params=params, normalization=normalization,
                keep_traces=False, cache=cache, **arrays,
            )
            for method in ("gist", "bubble"):
                assert fast[method].events == online[method].events, (normalization, flags)
                assert np.array_equal(fast[method].labels, online[method].labels)
    assert cache, "what does not depend on the parameters is kept"


def test_gist_does_not_depend_on_which_other_methods_run() -> None:
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        alone = run_stream(recording, info, methods=["gist"]).methods["gist"]
        both = run_stream(recording, info, methods=["gist", "bubble"]).methods["gist"]
    assert np.array_equal(alone.descriptors, both.descriptors)
    assert alone.events == both.events


def test_a_dark_stretch_is_held_as_one_run_of_ignored_frames() -> None:
    """A camera dark for 3,000 frames: 3,000 ignored frames, held in a handful of entries."""
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["place"])
    gist = stream.methods["place"].descriptors
    half = gist.shape[0] // 2
    dark = np.zeros((3000, gist.shape[1]), np.float32)  # GIST of a uniform image: no log
    rows = np.concatenate([gist[:half], dark, gist[half:]])
    interval = int(np.median(np.diff(stream.log_times)))
    times = stream.log_times[0] + interval * np.arange(rows.shape[0], dtype=np.int64)
    for keep_traces in (True, False):
        place = detect(times, place=rows, keep_traces=keep_traces)["place"]
        assert place.ignored_count == 3000
        assert place.events.entries < 10 + len(place.change_points)
        dark_frames = [e.index for e in place.events if isinstance(e, Ignored)]
        assert dark_frames == list(range(half, half + 3000))
