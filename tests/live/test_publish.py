"""The live publisher's bookkeeping: what it tells in ``status`` after every frame."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from tests.paths import FIXTURES
from topolog.channels.messages import topic_for
from topolog.live.publish import LiveAnnotations
from topolog.pipeline import RunSpec, choose_methods, run_stream
from topolog.recording import open_recording


class _Sink:
    """A live sink that keeps every message by topic."""

    def __init__(self) -> None:
        self.topics: list[str] = []
        self.messages: dict[str, list[bytes]] = {}

    def add_channel(self, topic: str, **_: Any) -> int:
        self.topics.append(topic)
        return len(self.topics) - 1

    def write(self, channel: int, log_time: int, data: bytes) -> None:
        self.messages.setdefault(self.topics[channel], []).append(bytes(data))


def _statuses() -> list[dict[str, Any]]:
    log = FIXTURES / "office_pano.mcap"
    sink = _Sink()
    live = LiveAnnotations(sink, pace=False)  # type: ignore[arg-type]
    with open_recording(log) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        methods, _ = choose_methods(info, "place")
        run_stream(recording, info, RunSpec(method="place", realtime=True), methods=methods,
                   observer=live)
    return [json.loads(m) for m in sink.messages[topic_for(info.topic, "status")]]


def test_status_gives_the_median_and_p99_latency_of_every_frame_so_far() -> None:
    statuses = _statuses()
    assert [s["frames"] for s in statuses[:-1]] == list(range(1, 211))
    assert statuses[-1]["final"] and statuses[-1]["frames"] == 210
    latencies = np.array([s["latency_ms"] for s in statuses[:-1]])
    # exact while the run is short (refreshed once the frames grow by 0.1 %: every frame here)
    for k, status in enumerate(statuses[:-1]):
        so_far = latencies[: k + 1]
        assert abs(status["latency_median_ms"] - np.median(so_far)) < 2e-3
        assert abs(status["latency_p99_ms"] - np.percentile(so_far, 99)) < 2e-3
    assert abs(statuses[-1]["latency_median_ms"] - np.median(latencies)) < 2e-3
