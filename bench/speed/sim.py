"""Simulator speed: panoramas per second at 256x512 on one core, and a whole log per frame.

Prints one JSON object. Absolute figures drift with machine load, so each is also given as a ratio
against a baseline measured in the same run: one 256x512 float32 ``cv2.GaussianBlur`` (a fixed,
load-sensitive reference), so runs on different days compare by ``*_per_blur``. ``whole_log`` is
one ``simulate`` run (default panoramic 256x512 camera, JPEG, depth, MCAP) per frame and projected
to 10,000 frames, with ``ratio_to_baseline`` against the same run written through
mcap-ros2-support's serialiser (the writer before the whole-log work).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python bench/speed/sim.py [--frames 400]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import importlib  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

cv2.setNumThreads(1)

from topolog.sim import CameraSpec, Renderer, SimConfig, get_world, simulate  # noqa: E402
from topolog.sim.trajectory import make_trajectory  # noqa: E402


def _render_rate(r: Renderer, traj: object, n: int, depth: bool = True) -> float:
    """Return the views rendered per second along a trajectory's poses."""
    x, y, yaw = traj.x, traj.y, traj.yaw  # type: ignore[attr-defined]
    return _rate(lambda i: r.render(float(x[i]), float(y[i]), float(yaw[i]), depth=depth), n)


def _rate(func, n: int) -> float:
    func(0)
    t = time.perf_counter()
    for i in range(n):
        func(i)
    return n / (time.perf_counter() - t)


class _McapRos2SupportWriter:
    """The writer before the whole-log work, kept as the same-run baseline of ``whole_log``.

    It is mcap-ros2-support's per-field CDR serialiser (the same schemas, chunks and indexes).
    """

    def __init__(self, path: Path, metadata: dict[str, str] | None = None) -> None:
        from mcap_ros2.writer import Writer

        from topolog.sim.writers import _typestore

        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file)
        self._store = _typestore(False)
        self._schemas: dict[str, Any] = {}
        self._seq: dict[str, int] = {}
        if metadata:
            self._writer.add_metadata("topolog.sim", metadata)

    def write(self, topic: str, msgtype: str, message: dict, log_time: int) -> None:
        schema = self._schemas.get(msgtype)
        if schema is None:
            msgdef, _ = self._store.generate_msgdef(msgtype, ros_version=2)
            schema = self._schemas[msgtype] = self._writer.register_msgdef(msgtype, msgdef)
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        self._writer.write_message(
            topic, schema, message, log_time=log_time, publish_time=log_time, sequence=seq
        )

    def close(self) -> None:
        self._writer.finish()
        self._file.close()


def _simulate_ms(tmp: Path, name: str, n: int) -> tuple[float, float]:
    """Return wall and CPU milliseconds per frame of one whole ``simulate`` run.

    The run is panoramic 256x512, JPEG, with depth. CPU time is the one-core figure: on the shared
    machine, wall time also counts the time the process waited for a core.
    """
    t, c = time.perf_counter(), time.process_time()
    simulate(tmp / name, SimConfig(frames=n, compressed=True))
    return (time.perf_counter() - t) / n * 1e3, (time.process_time() - c) / n * 1e3


def _whole_log(n: int, blur_rate: float, repeats: int = 3) -> dict[str, float]:
    """Time a whole ``simulate`` run per frame, against the mcap-ros2-support writer, in one run.

    The two are alternated (baseline, ours, baseline, ours, ...) and the fastest run of each kept,
    so a load spike on the shared machine does not land on one side only.
    """
    # The package re-exports the function under the module's name: fetch the module itself.
    sim_module: Any = importlib.import_module("topolog.sim.simulate")
    ours, base = [], []
    original = sim_module.open_writer
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(repeats):
            sim_module.open_writer = lambda path, fmt, *, metadata=None, storage="sqlite3": (
                _McapRos2SupportWriter(path, metadata)
            )
            try:
                base.append(_simulate_ms(Path(tmp), f"base{rep}.mcap", n))
            finally:
                sim_module.open_writer = original
            ours.append(_simulate_ms(Path(tmp), f"ours{rep}.mcap", n))
            for old in Path(tmp).iterdir():
                old.unlink()  # a 1,000-frame log is ~37 MB
    ms, cpu = min(w for w, _ in ours), min(c for _, c in ours)
    ms_base, cpu_base = min(w for w, _ in base), min(c for _, c in base)
    blur_ms = 1e3 / blur_rate
    return {
        "ms_per_frame": round(ms, 2),
        "cpu_ms_per_frame": round(cpu, 2),
        "projected_s_10000_frames": round(ms * 10, 1),
        "projected_cpu_s_10000_frames": round(cpu * 10, 1),
        "ms_per_frame_per_blur": round(ms / blur_ms, 2),
        "baseline_mcap_ros2_support_ms_per_frame": round(ms_base, 2),
        "baseline_mcap_ros2_support_cpu_ms_per_frame": round(cpu_base, 2),
        "ratio_to_baseline": round(ms / ms_base, 3),
        "cpu_ratio_to_baseline": round(cpu / cpu_base, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--frames", type=int, default=400)
    args = parser.parse_args()
    n = args.frames
    img = np.random.default_rng(0).random((256, 512), dtype=np.float32)
    blur_rate = _rate(lambda i: cv2.GaussianBlur(img, (0, 0), 2.0), 200)
    out: dict[str, object] = {"frames": n, "baseline_blurs_per_s": round(blur_rate, 1)}
    for world_name in ("office", "campus"):
        world = get_world(world_name)
        traj = make_trajectory(world, frames=n, rate=10.0, seed=0)
        r = Renderer(world, CameraSpec.panoramic(512, 256))
        for depth in (True, False):
            fps = _render_rate(r, traj, n - 1, depth)
            key = f"{world_name}_panoramas_per_s{'' if depth else '_no_depth'}"
            out[key] = round(fps, 1)
            out[key.replace("_per_s", "_per_blur")] = round(fps / blur_rate, 4)
    rgbd = Renderer(get_world("office"), CameraSpec.rgbd())
    traj = make_trajectory(get_world("office"), frames=n, rate=10.0, seed=0)
    fps = _render_rate(rgbd, traj, n - 1)
    out["office_rgbd_640x480_per_s"] = round(fps, 1)
    out["whole_log"] = _whole_log(n, blur_rate)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
