"""Simulated real time: frames released at log-time pace, latency from a single-worker queue.

The pipeline's clock is replaced by a fake one (sleeping advances it; a stage can be made to cost
fake time), so pacing and queueing are checked exactly, without timing the machine.
"""

from __future__ import annotations

import types
from typing import Any

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.descriptors import PanoramicGist
from topolog.pipeline import RunSpec
from topolog.pipeline import run as pipeline
from topolog.recording import open_recording

FIXTURE = FIXTURES / "office_pano.mcap"


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0
        self.slept = 0.0

    def perf_counter(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds >= 0
        self.now += seconds
        self.slept += seconds


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(pipeline, "time", types.SimpleNamespace(
        perf_counter=fake.perf_counter, sleep=fake.sleep))
    return fake


def _run(speed: float) -> pipeline.StreamResult:
    with open_recording(FIXTURE) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        return pipeline.run_stream(
            recording, info, RunSpec(realtime=True, speed=speed), methods=["gist"]
        )


@pytest.mark.parametrize("speed", [1.0, 2.0, 8.0])
def test_frames_are_released_at_log_time_pace(clock: FakeClock, speed: float) -> None:
    stream = _run(speed)
    duration_s = (stream.log_times[-1] - stream.log_times[0]) / 1e9
    # Free processing: the run waits exactly the recording's duration divided by the speed...
    assert clock.slept == pytest.approx(duration_s / speed, rel=1e-9)
    report = stream.realtime
    assert report is not None and report.speed == speed
    # ...and every frame is done the moment it is released, with none queued.
    assert report.busy_arrivals == 0 and report.kept_up
    assert np.all(report.latencies_ns == 0)


def test_a_slow_stage_queues_frames_and_is_counted(
    clock: FakeClock, monkeypatch: pytest.MonkeyPatch
) -> None:
    compute = PanoramicGist.compute
    cost = 0.5  # fake seconds per frame; the fixture runs at 3 Hz (0.333 s between frames)

    def slow(self: PanoramicGist, gray: np.ndarray, **where: Any) -> np.ndarray:
        clock.now += cost
        return compute(self, gray, **where)

    monkeypatch.setattr(PanoramicGist, "compute", slow)
    stream = _run(1.0)
    report = stream.realtime
    assert report is not None
    n = stream.n_frames
    assert report.busy_arrivals == n - 1  # every frame after the first found the pipeline busy
    assert not report.kept_up
    period = float(np.median(np.diff(stream.log_times))) / 1e9
    # In the queue, frame i is done at i * cost + cost after the first release, released at
    # i * period: latency grows by (cost - period) per frame.
    expected = (np.arange(n) * (cost - period) + cost) * 1e9
    assert np.allclose(report.latencies_ns, expected, rtol=1e-3, atol=2e6)
    summary = report.summary()
    assert summary["latency_p99_ms"] > summary["latency_median_ms"] > cost * 1e3


def test_a_long_gap_in_the_log_is_cut_to_max_gap_s(
    clock: FakeClock, tmp_path: Any
) -> None:
    # Ten years between two frames at --speed 1000 would be 3.65 days of sleep.
    from tests.recording import hostile as H

    ten_years = 10 * 365 * 24 * 3600 * 10**9
    msgs = [H.compressed(i) for i in range(6)]
    msgs += [H.Message(m.topic, m.log_time + ten_years, m.kind, m.data)
             for m in (H.compressed(i) for i in range(6, 12))]
    path = tmp_path / "gap.mcap"
    path.write_bytes(H.build(msgs))
    with open_recording(path) as recording:
        (info,) = recording.streams()
        stream = pipeline.run_stream(
            recording, info, RunSpec(realtime=True, speed=1000.0), methods=["gist"]
        )
    assert stream.n_frames == 12
    report = stream.realtime
    assert report is not None and report.gaps_cut == 1
    paced = 10 * H.DT / 1e9 / 1000.0  # the other ten gaps, at their pace
    assert clock.slept == pytest.approx(5.0 + paced, rel=1e-6)
    assert report.gap_time_skipped_s == pytest.approx(ten_years / 1e9 + H.DT / 1e9 - 5000.0)
    assert report.summary()["gaps_cut"] == 1
