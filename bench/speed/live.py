"""End-to-end latency of ``topolog serve``: a frame's publication to its place message.

For each run, ``topolog serve LOG --speed S --wait`` runs in a subprocess and N protocol clients
(``topolog.live.LiveClient``, in this process) subscribe to its camera, ``detector``, ``place`` and
``status`` channels and note when each message arrives. Per frame (matched by log time), on each
client's own clock:

* ``place_ms``: the camera image's arrival to the arrival of that frame's ``place`` message. A place
  is final only when its segment closes, so this includes the detector's delay and the rest of the
  segment: it is a decision delay, not a compute time;
* ``detector_ms``: the image's arrival to its ``detector`` message (the pipeline's own latency).

Median and p99 pooled over the clients, at 1x and at the fastest speed that keeps up, with 1 and 3
clients. Keeping up: no frame skipped and the queue never held more than one second of frames
(final ``status``: ``max_queue <= rate x speed``), so the run never falls behind for good; the
fastest is found by doubling the speed from 2x with the most clients.

Baseline, measured in the same run because the machine is shared: the offline pipeline's cost per
frame (``run_stream`` without real time, same log and method, best of 2). Printed ratios:
``detector_x_offline_frame`` (live latency in offline frame costs) and ``fastest_x_offline``
(frames/s the live path sustains at the fastest speed, as a fraction of the offline frames/s).

Run: ``python bench/speed/live.py [--log LOG] [--method all] [--clients 1 3] [--max-speed 64]
[--no-1x] [--fastest S]``
(default ``fixtures/office_pano.mcap``, 210 frames at 3 Hz: the 1x runs take 70 s each).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import FIXTURES, REPO, fail

CAMERA = "/camera/image/compressed"


def offline_frame_ms(log: Path, method: str) -> tuple[float, int]:
    """Best-of-2 wall ms per frame of the offline pipeline, and the frame count."""
    from topolog.pipeline import RunSpec, choose_methods, run_stream
    from topolog.recording import open_recording, select_cameras

    best = float("inf")
    frames = 0
    for _ in range(2):
        with open_recording(log) as recording:
            info = select_cameras(recording.streams(), [CAMERA], log)[0]
            methods, _ = choose_methods(info, method)
            start = time.perf_counter()
            result = run_stream(recording, info, RunSpec(method=method), methods=methods)
            best = min(best, (time.perf_counter() - start) / max(1, result.n_frames))
            frames = result.n_frames
    return best * 1e3, frames


class Listener:
    """One client noting the arrival time (``perf_counter``) of each message by topic and time."""

    def __init__(self, url: str, topics: list[str]) -> None:
        from topolog.live import LiveClient

        self.arrivals: dict[str, dict[int, float]] = {t: {} for t in topics}
        self.final: dict[str, Any] | None = None
        self.done = threading.Event()
        self.client = LiveClient(url, topics, on_message=self._on_message, min_backoff=0.05)

    def _on_message(self, topic: str, log_time: int, payload: memoryview) -> None:
        self.arrivals[topic].setdefault(log_time, time.perf_counter())
        if topic.endswith("/status"):
            status = json.loads(bytes(payload))
            if status["final"]:
                self.final = status
                self.done.set()


def one_run(log: Path, method: str, speed: float, clients: int,
            rate_hz: float) -> dict[str, Any]:
    """Serve ``log`` at ``speed`` to ``clients`` listeners; latencies and the final status."""
    from topolog.channels.messages import topic_for

    place, detector, status = (topic_for(CAMERA, s) for s in ("place", "detector", "status"))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH",
                                                                                     "")]))
    proc = subprocess.Popen([sys.executable, "-m", "topolog", "serve", str(log), "--camera",
                             CAMERA, "--method", method, "--speed", str(speed), "--port", "0",
                             "--wait", "--linger", "1"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    listeners: list[Listener] = []
    try:
        assert proc.stderr is not None
        url = ""
        for line in proc.stderr:
            found = re.search(r"serving on (ws://\S+)", line)
            if found:
                url = found.group(1)
                break
        if not url:
            fail(f"topolog serve did not start: {proc.communicate()[1].strip()[-300:]}")
        threading.Thread(target=proc.stderr.read, daemon=True).start()
        topics = [CAMERA, detector, place, status]
        # the others first: the replay starts when the last one (any one) subscribes to place
        listeners = [Listener(url, topics) for _ in range(clients)]
        for listener in listeners:
            listener.client.wait_for_topics(topics, 30)
        timeout = 60 + 3 * 70 / speed
        for listener in listeners:
            if not listener.done.wait(timeout):
                fail(f"no final status within {timeout:.0f} s at speed {speed}")
        proc.wait(30)
    finally:
        for listener in listeners:
            listener.client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    place_ms: list[float] = []
    detector_ms: list[float] = []
    for listener in listeners:
        images = listener.arrivals[CAMERA]
        for out, topic in ((place_ms, place), (detector_ms, detector)):
            out += [(at - images[t]) * 1e3 for t, at in listener.arrivals[topic].items()
                    if t in images]
    final = listeners[0].final or {}
    return {
        "speed": speed,
        "clients": clients,
        "frames": final.get("frames"),
        "max_queue": final.get("max_queue"),
        "kept_up": (final.get("max_queue", 1 << 30) <= max(1.0, rate_hz * speed)
                    and final.get("skipped", 1) == 0),
        "place_ms_median": round(float(np.median(place_ms)), 1),
        "place_ms_p99": round(float(np.percentile(place_ms, 99)), 1),
        "detector_ms_median": round(float(np.median(detector_ms)), 1),
        "detector_ms_p99": round(float(np.percentile(detector_ms, 99)), 1),
        "samples": len(place_ms),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--log", type=Path, default=FIXTURES / "office_pano.mcap")
    parser.add_argument("--method", default="all", choices=("gist", "bubble", "all"))
    parser.add_argument("--clients", type=int, nargs="+", default=[1, 3])
    parser.add_argument("--max-speed", type=float, default=64.0)
    parser.add_argument("--no-1x", action="store_true", help="skip the (long) 1x runs")
    parser.add_argument("--fastest", type=float,
                        help="measure at this speed instead of searching for the fastest")
    args = parser.parse_args()
    if not args.log.is_file():
        fail(f"{args.log}: no such file")
    try:
        import foxglove  # noqa: F401
        import websockets  # noqa: F401
    except ImportError:
        fail("needs the live extra: pip install 'topolog[live]'")
    frame_ms, frames = offline_frame_ms(args.log, args.method)
    from topolog.recording import open_recording

    with open_recording(args.log) as recording:
        info = next(s for s in recording.streams() if s.topic == CAMERA)
        rate_hz = (frames - 1) / (info.duration_ns / 1e9) if info.duration_ns else 0.0
    runs = []
    fastest, speed = 1.0, 2.0
    if args.fastest:
        fastest, speed = args.fastest, args.max_speed + 1
    while speed <= args.max_speed:  # the fastest speed that keeps up, with the most clients
        run = one_run(args.log, args.method, speed, max(args.clients), rate_hz)
        runs.append(run)
        print(json.dumps(run), file=sys.stderr, flush=True)
        if not run["kept_up"]:
            break
        fastest, speed = speed, speed * 2
    for clients in args.clients:
        for s in ([] if args.no_1x else [1.0]) + [fastest]:
            done = next((r for r in runs if r["speed"] == s and r["clients"] == clients), None)
            if done is None:
                done = one_run(args.log, args.method, s, clients, rate_hz)
                runs.append(done)
                print(json.dumps(done), file=sys.stderr, flush=True)
    for run in runs:
        run["detector_x_offline_frame"] = round(run["detector_ms_median"] / frame_ms, 2)
    print(json.dumps({
        "log": str(args.log.relative_to(REPO) if args.log.is_relative_to(REPO) else args.log),
        "method": args.method,
        "frames": frames,
        "log_rate_hz": round(rate_hz, 2),
        "offline_frame_ms": round(frame_ms, 2),
        "fastest_speed_kept_up": fastest,
        "fastest_x_offline": round(fastest * rate_hz * frame_ms / 1e3, 2),
        "runs": sorted(runs, key=lambda r: (r["clients"], r["speed"])),
    }, indent=2))


if __name__ == "__main__":
    main()
