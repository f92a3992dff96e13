"""Benchmark: the write phase of an in-place append does not depend on the log's size.

Makes a short log and a long one (``--big``: 2 GB; default 256 MB) of JPEG-sized image messages in
a temporary folder, appends the same annotations to each (the messages of a 2,000-frame run: a
descriptor, detector state, place, overlay per frame and a graph update every 50 frames), and
times ``commit`` (build, journal, truncate, write, fsync, unlink) of a first run and of a
re-annotation, in rounds that alternate the two logs (medians). Prints JSON; the figure to read is
``ratio``: long / short write time (1.0 = independent of size). The logs are deleted afterwards.

    python bench/speed/append.py [--big] [--frames N] [--repeat R]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from topolog.channels.messages import (
    CHANNELS,
    GraphNode,
    descriptor_message,
    detector_message,
    overlay_message,
    place_message,
    scene_update_message,
)
from topolog.output import AnnotationSink
from topolog.output.mcap_layout import read_layout

T0 = 1_700_000_000_000_000_000
IMAGE_BYTES = 94_000  # a 640x480 JPEG at quality 90


def make_log(path: Path, size: int, seed: int = 0) -> int:
    """Write an MCAP of ~``size`` bytes of image messages (uncompressed chunks, as JPEG logs)."""
    rng = np.random.default_rng(seed)
    blocks = [rng.bytes(IMAGE_BYTES) for _ in range(16)]
    n = max(1, size // IMAGE_BYTES)
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE, chunk_size=4 << 20)
        w.start()
        sid = w.register_schema("sensor_msgs/msg/CompressedImage", "ros2msg", b"uint8[] data")
        cid = w.register_channel("/cam/image/compressed", "cdr", sid)
        for i in range(n):
            t = T0 + i * 100_000_000
            w.add_message(cid, t, blocks[i % 16], t, i)
        w.finish()
        f.flush()
        # A recorded log is on disk already: without this the append's fsync would also flush
        # the whole freshly written log and time the disk, not the append.
        os.fsync(f.fileno())
    return n


def annotate(path: Path, frames: int) -> dict[str, float]:
    """Buffer a run's annotations, then time the commit alone."""
    rng = np.random.default_rng(1)
    t_open = time.perf_counter()
    sink = AnnotationSink.open(path)
    t_opened = time.perf_counter()
    ids = {
        s: CHANNELS[s].add_to(sink, "/cam/image")
        for s in ("gist", "detector", "place", "place_overlay", "place_graph")
    }
    nodes: list[GraphNode] = []
    for i in range(frames):
        t = T0 + i * 100_000_000
        vec = rng.normal(size=18).astype(np.float32)
        sink.write(ids["gist"], t, descriptor_message(vec, frame=i, stamp=t, descriptor="gist18"))
        sink.write(
            ids["detector"],
            t,
            detector_message(frame=i, stamp=t, detector="kalman", values={"k": vec, "score": 1.0}),
        )
        sink.write(
            ids["place"],
            t,
            place_message(
                frame=i, stamp=t, place_id=i // 50, node_id=i // 50, revisit=False, transition=False
            ),
        )
        sink.write(ids["place_overlay"], t, overlay_message(stamp=t, text=f"place {i // 50}"))
        if i % 50 == 0:
            nodes.append(GraphNode(i // 50, (float(i // 50), 0.0, 0.0), f"place {i // 50}"))
            edges = [(k, k + 1) for k in range(len(nodes) - 1)]
            sink.write(
                ids["place_graph"], t, scene_update_message(stamp=t, nodes=nodes, edges=edges)
            )
    sink.set_metadata("topolog", {"version": "bench"})
    t_commit = time.perf_counter()
    sink.commit()
    t_done = time.perf_counter()
    return {"open_s": t_opened - t_open, "write_s": t_done - t_commit}


def restore_original(path: Path, data_end: int, tail: bytes) -> None:
    """Put the original tail back (what ``recover`` would do), so a first append can be re-timed."""
    with open(path, "r+b") as f:
        f.truncate(data_end)
        f.seek(data_end)
        f.write(tail)
        f.flush()
        os.fsync(f.fileno())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--big", action="store_true", help="long log of 2 GB (default 256 MB)")
    parser.add_argument("--frames", type=int, default=2000, help="annotated frames (default 2000)")
    parser.add_argument("--repeat", type=int, default=5, help="rounds timed (medians reported)")
    args = parser.parse_args()
    long_size = (2 << 30) if args.big else (256 << 20)
    with tempfile.TemporaryDirectory(prefix="topolog-bench-append-", dir="/tmp") as tmp:
        logs = {"short": Path(tmp) / "short.mcap", "long": Path(tmp) / "long.mcap"}
        make_log(logs["short"], 4 << 20)
        made = time.perf_counter()
        make_log(logs["long"], long_size)
        make_s = time.perf_counter() - made
        originals = {}
        for name, path in logs.items():
            with open(path, "rb") as f:
                end = read_layout(f, path).data_end
                f.seek(end)
                originals[name] = (end, f.read())
        samples: dict[str, dict[str, list[float]]] = {
            name: {"open_s": [], "write_first_s": [], "write_again_s": []} for name in logs
        }
        # Rounds interleave the two logs so that load on the shared machine hits both alike.
        for _ in range(args.repeat):
            for name, path in logs.items():
                restore_original(path, *originals[name])
                first = annotate(path, args.frames)
                again = annotate(path, args.frames)
                samples[name]["open_s"].append(first["open_s"])
                samples[name]["write_first_s"].append(first["write_s"])
                samples[name]["write_again_s"].append(again["write_s"])
        results = {
            name: {"size_bytes": originals[name][0] + len(originals[name][1])}
            | {k: round(statistics.median(v), 4) for k, v in samples[name].items()}
            for name in logs
        }
    ratio = {
        k: round(results["long"][k] / results["short"][k], 3)
        for k in ("write_first_s", "write_again_s")
    }
    print(
        json.dumps(
            {
                "benchmark": "append_write_phase",
                "frames": args.frames,
                "rounds": args.repeat,
                "long_log_make_s": round(make_s, 2),
                "short": results["short"],
                "long": results["long"],
                "ratio": ratio,
                "python": sys.version.split()[0],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
