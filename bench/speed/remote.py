"""Bytes fetched from object storage vs the log's size, for one stream of a multi-stream log.

    python bench/speed/remote.py [--frames 400] [--seed 1]

A simulated RGB-D-style log (``topolog sim --compressed``: a JPEG panorama stream, a raw 16-bit
depth stream, camera info, odometry, TF and the truth channel) is written twice: as the simulator
writes it (every topic in the same time-ordered chunks: ``interleaved``) and rewritten topic by
topic (each topic in chunks of its own: ``per_topic``). Both go into a bucket of a loopback S3
server (moto's server mode on 127.0.0.1, ``loopback_s3.py``), and for each the bench runs, by URL,
``topolog info`` and ``topolog annotate --sidecar`` on the camera stream with and without its
depth. Each row is what topolog itself reports (``remote`` in ``--json``: bytes fetched, range
requests) against the object's size, plus the bytes of the chunks that hold the streams read
(the floor: a chunk is fetched whole) from the log's own index. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from pathlib import Path
from typing import Any

import loopback_s3
from common import fail
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from typer.testing import CliRunner

from topolog.cli import app
from topolog.sim import SimConfig, simulate

CAMERA = "/camera/image/compressed"


def per_topic(src: Path, dst: Path) -> Path:
    """Rewrite ``src`` with each topic's messages in chunks of their own (topic after topic)."""
    with open(src, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = sorted({c.topic for c in summary.channels.values()})
        with open(dst, "wb") as out:
            writer = Writer(out, compression=CompressionType.ZSTD)
            writer.start(profile="ros2", library="bench")
            ids: dict[int, int] = {}
            schemas: dict[int, int] = {}
            for topic in topics:
                for schema, channel, message in reader.iter_messages(topics=[topic]):
                    if channel.id not in ids:
                        if schema is not None and schema.id not in schemas:
                            schemas[schema.id] = writer.register_schema(
                                schema.name, schema.encoding, schema.data)
                        ids[channel.id] = writer.register_channel(
                            channel.topic, channel.message_encoding,
                            schemas[schema.id] if schema is not None else 0, channel.metadata)
                    writer.add_message(ids[channel.id], message.log_time, message.data,
                                       message.publish_time, message.sequence)
            writer.finish()
    return dst


def chunk_floor(path: Path, topics: set[str]) -> int:
    """Bytes of the chunks (with their message indexes) that hold any of ``topics``."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    wanted = {cid for cid, c in summary.channels.items() if c.topic in topics}
    return sum(ci.chunk_length + ci.message_index_length for ci in summary.chunk_indexes
               if wanted & set(ci.message_index_offsets))


def _remote(args: list[str]) -> dict[str, Any]:
    result = CliRunner().invoke(app, args)
    if result.exit_code != 0:
        raise SystemExit(f"bench: topolog {' '.join(args)} failed: {result.output[-500:]}")
    return json.loads(result.output[result.output.index("{"):])["remote"]  # type: ignore[no-any-return]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    why = loopback_s3.available()
    if why:
        fail(why)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    server, fs = loopback_s3.start()
    out: dict[str, Any] = {"frames": args.frames}
    try:
        with tempfile.TemporaryDirectory(prefix="topolog-bench-remote-") as tmp:
            sim = simulate(Path(tmp) / "interleaved.mcap",
                           SimConfig(frames=args.frames, compressed=True, seed=args.seed)).path
            logs = {"interleaved": Path(sim), "per_topic": per_topic(Path(sim),
                                                                     Path(tmp) / "per_topic.mcap")}
            loopback_s3.upload(fs, list(logs.values()), "bench/logs")
            for name, path in logs.items():
                url = f"s3://bench/logs/{path.name}"
                size = path.stat().st_size
                rows: dict[str, Any] = {"size": size}
                rows["info"] = _remote(["info", url, "--json"])
                for label, depth in (("annotate_camera", "none"), ("annotate_camera_depth",
                                                                   "auto")):
                    rows[label] = _remote(["annotate", url, "--sidecar", "--force", "--json",
                                           "--no-progress", "--camera", CAMERA, "--depth", depth,
                                           "--method", "gist" if depth == "none" else "all"])
                rows["floor_camera"] = chunk_floor(path, {CAMERA, "/camera/camera_info", "/tf",
                                                          "/odom"})
                rows["floor_fraction"] = round(rows["floor_camera"] / size, 4)
                out[name] = rows
    finally:
        server.stop()
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
