"""Does a long live run keep its per-frame cost? The publisher's work per frame, early and late.

A live run (``topolog live`` / ``serve``) can last a robot's whole day. This bench replays a long
JPEG log (the bundled corridor frames, 160x120, cycled at 30 Hz) through ``run_stream`` with the
live publisher (:class:`topolog.live.publish.LiveAnnotations`) as its observer, unpaced, into a
sink that keeps nothing, and times each call of the publisher's ``frame()``: what it does after a
frame's detection (descriptor, detector state, new events, final places, ``status``). Detection
itself is not in it.

Printed per run: the median ms of that call over the first and the last ``--block`` frames, and
their ratio (the baseline is the same run's first frames: this machine is shared). A ratio near 1
means the publisher's cost does not grow with the frames published; before the publisher's
columns were NumPy arrays it took a copy of three Python lists and a median of every latency at
each frame, O(N): 8.7 ms a frame at 10k frames, 49 ms at 100k, more than a 30 Hz camera allows.

Run: ``python bench/speed/live_long.py [--frames 20000 100000] [--block 1000] [--method place]``
(about 1.5 ms a frame: 100k frames take 3 min).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import jpeg_sources, write_jpeg_log


class NullSink:
    """The ``add_channel`` / ``write`` interface of a live sink, keeping nothing."""

    def __init__(self) -> None:
        self.messages = 0

    def add_channel(self, topic: str, **_: Any) -> int:
        return 0

    def write(self, channel: int, log_time: int, data: bytes) -> None:
        self.messages += 1


def small_jpegs() -> list[bytes]:
    """Return the bundled corridor JPEGs at 160x120 (cheap to decode: the publisher is timed)."""
    import cv2

    jpegs, _ = jpeg_sources(None)
    out = []
    for raw in jpegs:
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        img = cv2.resize(img, (160, 120), interpolation=cv2.INTER_AREA)
        out.append(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
    return out


def one_run(log: Path, method: str, block: int) -> dict[str, float]:
    """Publish ``log`` live into a :class:`NullSink`; per-frame ms of the first / last frames."""
    from topolog.live.publish import LiveAnnotations
    from topolog.pipeline import RunSpec, choose_methods, run_stream
    from topolog.recording import open_recording

    sink = NullSink()
    live = LiveAnnotations(sink, pace=False)  # type: ignore[arg-type]
    calls: list[float] = []
    publish = live.frame

    def timed(*args: Any) -> None:
        start = time.perf_counter()
        publish(*args)
        calls.append(time.perf_counter() - start)

    live.frame = timed  # type: ignore[method-assign]
    spec = RunSpec(method=method, realtime=True)
    wall = time.perf_counter()
    with open_recording(log) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        methods, _ = choose_methods(info, method)
        result = run_stream(recording, info, spec, methods=methods, observer=live)
    wall = time.perf_counter() - wall
    ms = np.asarray(calls) * 1e3
    early, late = float(np.median(ms[:block])), float(np.median(ms[-block:]))
    return {
        "frames": result.n_frames,
        "messages": sink.messages,
        "wall_s": round(wall, 1),
        "early_ms": round(early, 3),
        "late_ms": round(late, 3),
        "late_over_early": round(late / early, 2),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, nargs="+", default=[20_000, 100_000])
    parser.add_argument("--block", type=int, default=1000)
    parser.add_argument("--method", default="place", choices=("place", "gist", "bubble", "all"))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    jpegs = small_jpegs()
    rows = []
    with tempfile.TemporaryDirectory(prefix="topolog-live-long-") as tmp:
        for frames in args.frames:
            log = Path(tmp) / f"long-{frames}.mcap"
            write_jpeg_log(log, jpegs, frames)
            row = {"method": args.method, **one_run(log, args.method, args.block)}
            log.unlink()
            rows.append(row)
            print(f"{row['frames']:>7} frames ({row['method']}): publisher {row['early_ms']:.3f} "
                  f"ms a frame over the first {args.block}, {row['late_ms']:.3f} over the last: "
                  f"x{row['late_over_early']:.2f}  ({row['wall_s']} s, {row['messages']} "
                  "messages)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
