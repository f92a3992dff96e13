"""Make small MCAP inputs for the output tests; snapshot every record of an MCAP to compare."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

COMPRESSED_IMAGE = """std_msgs/Header header
string format
uint8[] data
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
"""

T0 = 1_700_000_000_000_000_000


def make_ros2_mcap(path: Path, *, n_images: int = 30, seed: int = 0) -> Path:
    """Write a ROS 2 log: compressed images, a string topic, 2 attachments, 2 metadata records.

    Written with mcap's own Writer and topolog's CDR encoders: mcap_ros2's Writer has
    ``add_attachment`` and ``add_metadata`` only from 0.6 (which needs mcap 1.6), and the tests
    run at the lowest versions ``pyproject.toml`` allows as well.
    """
    from topolog.sim.cdr import encode

    rng = np.random.default_rng(seed)
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=64 * 1024)
        w.start(profile="ros2", library="test-writer")
        img_schema = w.register_schema(
            "sensor_msgs/msg/CompressedImage", "ros2msg", COMPRESSED_IMAGE.encode()
        )
        txt_schema = w.register_schema("std_msgs/msg/String", "ros2msg", b"string data\n")
        img = w.register_channel("/cam/image/compressed", "cdr", img_schema)
        txt = w.register_channel("/chatter", "cdr", txt_schema)
        for i in range(n_images):
            t = T0 + i * 100_000_000
            payload = rng.integers(0, 256, size=int(rng.integers(2000, 9000)), dtype=np.uint8)
            msg = {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "cam"},
                "format": "jpeg",
                "data": payload.tobytes(),
            }
            w.add_message(
                img, t, encode("sensor_msgs/msg/CompressedImage", msg), t + 7, sequence=i
            )
            if i % 3 == 0:
                data = encode("std_msgs/msg/String", {"data": f"hello {i}"})
                w.add_message(txt, t + 1, data, t + 2, sequence=1000 + i)
        w.add_attachment(T0, T0 + 5, "calib.yaml", "application/yaml", b"K: [1, 0, 0]\n")
        w.add_attachment(0, T0 + 9, "map.bin", "application/octet-stream", rng.bytes(3000))
        w.add_metadata("robot", {"name": "r2", "site": "lab"})
        w.add_metadata("run", {"operator": "x"})
        w.finish()
    return path


def make_plain_mcap(
    path: Path,
    *,
    compression: str = "zstd",
    n: int = 200,
    data_crcs: bool = False,
    chunk_size: int = 4096,
    seed: int = 1,
) -> Path:
    """Write a plain JSON log with the mcap Writer, in zstd, lz4 or uncompressed chunks."""
    kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    rng = np.random.default_rng(seed)
    with open(path, "wb") as f:
        w = Writer(
            f, chunk_size=chunk_size, compression=kinds[compression], enable_data_crcs=data_crcs
        )
        w.start(profile="", library="test-writer")
        schema = w.register_schema(
            "Odom", "jsonschema", json.dumps({"title": "Odom", "type": "object"}).encode()
        )
        odom = w.register_channel("/odom", "json", schema, {"frame": "map"})
        raw = w.register_channel("/raw", "application/octet-stream", 0)
        for i in range(n):
            t = T0 + i * 50_000_000
            w.add_message(odom, t, json.dumps({"x": float(rng.normal())}).encode(), t, i)
            if i % 4 == 0:
                w.add_message(raw, t + 3, rng.bytes(64), t + 3, i // 4)
        w.add_metadata("robot", {"name": "plain"})
        w.add_attachment(T0, T0, "note.txt", "text/plain", b"hi")
        w.finish()
    return path


def make_unindexed_mcap(path: Path) -> Path:
    """Write an MCAP without a summary section (no indexes)."""
    with open(path, "wb") as f:
        w = Writer(
            f,
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
        )
        w.start()
        ch = w.register_channel("/x", "json", 0)
        for i in range(5):
            w.add_message(ch, T0 + i, b"{}", T0 + i)
        w.finish()
    return path


@dataclass(frozen=True)
class Snapshot:
    """Every record of an MCAP, as plain comparable values."""

    messages: list[tuple[Any, ...]]
    schemas: dict[int, tuple[str, str, bytes]]
    channels: dict[int, tuple[str, str, int, tuple[tuple[str, str], ...]]]
    attachments: list[tuple[Any, ...]]
    metadata: list[tuple[str, tuple[tuple[str, str], ...]]]
    streamed_messages: list[tuple[Any, ...]]


def snapshot(path: Path) -> Snapshot:
    """Read every message through the indexes (as Foxglove) and by a linear scan."""
    with open(path, "rb") as f:
        r = make_reader(f)
        summary = r.get_summary()
        assert summary is not None
        messages = [
            (c.topic, m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
            for _, c, m in r.iter_messages(log_time_order=False)
        ]
        attachments = [
            (a.name, a.media_type, a.log_time, a.create_time, a.data) for a in r.iter_attachments()
        ]
        metadata = [(m.name, tuple(m.metadata.items())) for m in r.iter_metadata()]
    schemas = {k: (s.name, s.encoding, s.data) for k, s in summary.schemas.items()}
    channels = {
        k: (c.topic, c.message_encoding, c.schema_id, tuple(c.metadata.items()))
        for k, c in summary.channels.items()
    }
    streamed = []
    with open(path, "rb") as f:
        for rec in StreamReader(f, validate_crcs=True).records:
            if type(rec).__name__ == "Message":
                streamed.append(
                    (rec.channel_id, rec.log_time, rec.publish_time, rec.sequence, rec.data)
                )
    return Snapshot(messages, schemas, channels, attachments, metadata, streamed)
