"""Build the bad layouts of issue 11 in a test: valid-but-awkward MCAPs and byte edits of good ones.

Everything is made from a few frames of a bundled fixture (a camera stream topolog can annotate),
written by the mcap Writer with the options under test, then edited byte by byte. Nothing large is
committed.
"""

from __future__ import annotations

import struct
from pathlib import Path

from mcap.reader import make_reader
from mcap.records import Channel, ChunkIndex, MetadataIndex, Schema
from mcap.writer import CompressionType, IndexType, Writer

from tests.paths import FIXTURES
from topolog.output.mcap_layout import parse_summary, serialize

MAGIC = b"\x89MCAP0\r\n"
CAMERA = "/camera/image/compressed"
_HEAD = struct.Struct("<BQ")


def camera_log(
    path: Path,
    *,
    frames: int = 20,
    chunking: bool = True,
    chunk_index: bool = True,
    summary: bool = True,
    chunk_size: int = 32 * 1024,
) -> Path:
    """Write the first ``frames`` camera frames (and camera infos) of campus_pano anew."""
    with open(FIXTURES / "campus_pano.mcap", "rb") as f:
        reader = make_reader(f)
        src = reader.get_summary()
        assert src is not None
        picked = []
        for schema, channel, message in reader.iter_messages(
            topics=[CAMERA, "/camera/camera_info"]
        ):
            if channel.topic == CAMERA:
                frames -= 1
                if frames < 0:
                    break
            picked.append((schema, channel, message))
    index = IndexType.ALL if chunk_index else IndexType.ALL & ~IndexType.CHUNK
    with open(path, "wb") as out:
        w = Writer(
            out,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            use_chunking=chunking,
            index_types=index if summary else IndexType.NONE | IndexType.MESSAGE,
            repeat_channels=summary,
            repeat_schemas=summary,
            use_statistics=summary,
            use_summary_offsets=summary,
        )
        w.start(profile="ros2", library="test")
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        for schema, channel, message in picked:
            if channel.id not in channels:
                if schema.id not in schemas:
                    schemas[schema.id] = w.register_schema(schema.name, schema.encoding,
                                                           schema.data)
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            w.add_message(channels[channel.id], message.log_time, message.data,
                          message.publish_time, message.sequence)
        w.add_metadata("robot", {"name": "campus"})
        w.finish()
    return path


def records(data: bytes, start: int = len(MAGIC), stop: int | None = None) -> list[tuple[int, int,
                                                                                       int]]:
    """``(offset, opcode, length)`` of the top-level records from ``start`` (by length fields)."""
    out = []
    pos, stop = start, len(data) if stop is None else stop
    while pos + 9 <= stop:
        opcode, length = _HEAD.unpack_from(data, pos)
        out.append((pos, opcode, length))
        if opcode == 0x02:  # footer
            break
        pos += 9 + length
    return out


def footer(data: bytes) -> tuple[int, int]:
    """``(summary_start, summary_offset_start)`` of a file with a footer."""
    return struct.unpack_from("<QQ", data, len(data) - len(MAGIC) - 20)


def summary_records(data: bytes) -> list[tuple[int, int, int]]:
    """Return the records of the summary section (absolute offsets)."""
    start, _ = footer(data)
    return [r for r in records(data, start) if r[1] != 0x02]


def set_length(data: bytes, offset: int, length: int) -> bytes:
    """Return ``data`` with the length field of the record at ``offset`` set to ``length``."""
    out = bytearray(data)
    struct.pack_into("<Q", out, offset + 1, length)
    return bytes(out)


def replace_value(data: bytes, key: str, old: str, new: str) -> bytes:
    """Change one value of a metadata map in place (``old`` and ``new`` the same length)."""
    assert len(old) == len(new)

    def s(x: str) -> bytes:
        return struct.pack("<I", len(x)) + x.encode()

    needle = s(key) + s(old)
    at = data.rfind(needle)
    assert at > 0, (key, old)
    return data[:at] + s(key) + s(new) + data[at + len(needle) :]


def insert_record(data: bytes, at: int, blob: bytes) -> bytes:
    """Return ``data`` with ``blob`` (whole records) inserted at ``at``, later offsets fixed.

    Rebuilds the summary section (chunk, attachment and metadata indexes shifted; summary offsets
    dropped) and the footer: the file stays a valid MCAP whose records after ``at`` moved, as when
    another tool rewrites an original chunk with a different size.
    """
    summary_start, _ = footer(data)
    shift = len(blob)

    def moved(offset: int) -> int:
        return offset + shift if offset >= at else offset

    parsed = parse_summary(data[summary_start : len(data) - len(MAGIC) - 29], "x")
    out = bytearray()
    for x in parsed.schemas:
        out += serialize(Schema(id=x.id, name=x.name, encoding=x.encoding, data=x.data))
    for c in parsed.channels:
        out += serialize(Channel(id=c.id, topic=c.topic, message_encoding=c.message_encoding,
                                 metadata=c.metadata, schema_id=c.schema_id))
    if parsed.statistics is not None:
        out += serialize(parsed.statistics)
    for ci in parsed.chunk_indexes:
        out += serialize(ChunkIndex(
            message_start_time=ci.message_start_time, message_end_time=ci.message_end_time,
            chunk_start_offset=moved(ci.chunk_start_offset), chunk_length=ci.chunk_length,
            message_index_offsets={k: moved(v) for k, v in ci.message_index_offsets.items()},
            message_index_length=ci.message_index_length, compression=ci.compression,
            compressed_size=ci.compressed_size, uncompressed_size=ci.uncompressed_size))
    for a in parsed.attachment_indexes:
        a.offset = moved(a.offset)
        out += serialize(a)
    for m in parsed.metadata_indexes:
        out += serialize(MetadataIndex(offset=moved(m.offset), length=m.length, name=m.name))
    body = data[:at] + blob + data[at:summary_start]
    new_start = len(body)
    head = struct.pack("<BQQQ", 0x02, 20, new_start, 0)
    return body + bytes(out) + head + struct.pack("<I", 0) + MAGIC


def messages_of(path: Path) -> list[tuple[str, int, bytes]]:
    """Every (topic, log time, data) through the index (the mcap SeekingReader)."""
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, m.data)
                for _, c, m in make_reader(f).iter_messages(log_time_order=False)]


def unknown_record(payload: bytes = b"abc", opcode: int = 0x80) -> bytes:
    """Return a whole record of a user-defined (unknown) kind."""
    return _HEAD.pack(opcode, len(payload)) + payload


__all__ = [
    "CAMERA",
    "camera_log",
    "footer",
    "insert_record",
    "messages_of",
    "records",
    "replace_value",
    "set_length",
    "summary_records",
    "unknown_record",
]
