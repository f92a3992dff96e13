"""Benchmark of topolog's frame reader against a plain loop, measured in the same run.

Prints JSON: ``frames_per_s`` of :meth:`Recording.frames` (one thread, two decode workers) and
of the plain loop a user would write (mcap iteration with mcap-ros2-support decoding +
``cv2.imdecode`` to colour), on a generated MCAP (zstd chunks) of ``--frames`` 640x480 JPEG
frames: the bundled rtabmap JPEGs resized, or the 7-Scenes kitchen's under ``--data DIR``.
Targets: ratio >= 0.95 on one thread and >= 1.6 with two workers.

``--big`` also streams a ~2 GB log (raw ``rgb8`` frames, generated in a temporary folder, deleted
after) in a child process and reports its peak RSS (target: under 400 MB).

    python bench/speed/read.py [--frames 3000] [--repeat 3] [--big] [--data DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from common import JPEG_TOPIC as TOPIC
from common import add_data_argument, jpeg_sources, write_jpeg_log
from mcap.writer import CompressionType

from topolog.recording import open_recording, ros2msgs


def _plain_loop(path: Path) -> int:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    n = 0
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(topics=[TOPIC]):
            img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
            n += img is not None
    return n


def _topolog(path: Path, workers: int) -> int:
    n = 0
    with open_recording(path) as rec:
        for _frame in rec.frames(TOPIC, depth=None, workers=workers):
            n += 1
    return n


def _rate(fn, *args) -> float:  # type: ignore[no-untyped-def]
    start = time.perf_counter()
    n = fn(*args)
    return n / (time.perf_counter() - start)


def throughput(frames: int, repeat: int, data: Path | None) -> dict[str, object]:
    payloads, origin = jpeg_sources(data)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        write_jpeg_log(path, payloads, frames, compression=CompressionType.ZSTD)
        size = path.stat().st_size
        runs: dict[str, list[float]] = {"plain": [], "topolog_1": [], "topolog_2": []}
        _topolog(path, 0)  # warm the page cache and OpenCV
        for _ in range(repeat):  # interleaved, so load drift hits every variant alike
            runs["plain"].append(_rate(_plain_loop, path))
            runs["topolog_1"].append(_rate(_topolog, path, 0))
            runs["topolog_2"].append(_rate(_topolog, path, 2))
    best = {k: max(v) for k, v in runs.items()}
    return {
        "frames": frames, "source": origin, "log_bytes": size, "repeat": repeat,
        "frames_per_s": {k: round(v, 1) for k, v in best.items()},
        "all_runs_frames_per_s": {k: [round(x, 1) for x in v] for k, v in runs.items()},
        "ratio_one_thread": round(best["topolog_1"] / best["plain"], 3),
        "ratio_two_workers": round(best["topolog_2"] / best["plain"], 3),
        "targets": {"ratio_one_thread": 0.95, "ratio_two_workers": 1.6},
    }


def _write_big_log(path: Path, target_bytes: int) -> int:
    from mcap.writer import Writer

    rng = np.random.default_rng(1)
    # noisy frames: zstd cannot shrink them much, so the file really is ~target_bytes
    frames = [rng.integers(0, 256, (480, 640, 3), dtype=np.uint8).tobytes() for _ in range(8)]
    n = 0
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema("sensor_msgs/msg/Image", "ros2msg", ros2msgs.IMAGE_MSG.encode())
        cid = w.register_channel("/camera/image", "cdr", sid)
        while f.tell() < target_bytes:
            t = 1_000_000_000 + n * 33_333_333
            w.add_message(cid, t, ros2msgs.encode_image(t, "cam", 480, 640, "rgb8", 1920,
                                                        frames[n % 8]), t)
            n += 1
        w.finish()
    return n


def _stream_child(path: str) -> None:
    n = 0
    with open_recording(path) as rec:
        for frame in rec.frames("/camera/image", depth=None, workers=2):
            n += frame.image.shape[0] > 0
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"frames": n, "peak_rss_mb": round(peak_kb / 1024, 1)}))


def memory(target_bytes: int) -> dict[str, object]:
    tmp = Path(tempfile.mkdtemp(prefix="topolog-bench-"))
    try:
        path = tmp / "big.mcap"
        written = _write_big_log(path, target_bytes)
        child = subprocess.run([sys.executable, __file__, "--stream-child", str(path)],
                               capture_output=True, text=True, check=True)
        result = json.loads(child.stdout.strip().splitlines()[-1])
        return {"log_bytes": path.stat().st_size, "frames_written": written, **result,
                "target_peak_rss_mb": 400}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--big", action="store_true", help="also the 2 GB streaming memory check")
    parser.add_argument("--big-bytes", type=int, default=2 * 1024**3)
    parser.add_argument("--stream-child", help=argparse.SUPPRESS)
    add_data_argument(parser)
    args = parser.parse_args()
    if args.stream_child:
        _stream_child(args.stream_child)
        return
    report: dict[str, object] = {"throughput": throughput(args.frames, args.repeat, args.data)}
    if args.big:
        report["memory"] = memory(args.big_bytes)
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
