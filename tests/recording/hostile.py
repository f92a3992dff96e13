"""Build small hostile inputs in a test: MCAP logs, their records, lying images.

The logs are built from CDR messages, chunked or not, with or without a summary; their top-level
records are listed for byte edits; the images lie about their size.

Used by the recording and pipeline tests and by the bad-input corpus (``tests/corpus``); nothing
here is large enough to be worth committing as a file.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from mcap.writer import CompressionType, Writer

from topolog.recording import ros2msgs

T0 = 1_700_000_000_000_000_000
DT = 100_000_000
IMAGE = "/cam/image/compressed"
DEPTH = "/cam/depth/image"
RAW = "/cam/image"

_SCHEMAS = {
    "compressed": ("sensor_msgs/msg/CompressedImage", ros2msgs.COMPRESSED_MSG),
    "raw": ("sensor_msgs/msg/Image", ros2msgs.IMAGE_MSG),
}


@dataclass(frozen=True)
class Message:
    """One message of a hostile log: ``kind`` is ``compressed`` or ``raw``; ``data`` is CDR."""

    topic: str
    log_time: int
    kind: str
    data: bytes


def jpeg(i: int, shape: tuple[int, int] = (48, 64)) -> bytes:
    """Encode a small JPEG that differs with ``i`` (a gradient and a number)."""
    img = np.zeros((*shape, 3), np.uint8)
    img[:] = np.linspace(0, 255, shape[1], dtype=np.uint8)[None, :, None]
    img[..., 1] = (i * 37) % 256
    cv2.putText(img, str(i), (4, shape[0] // 2), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 0, 0), 2)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def with_sof_size(data: bytes, width: int, height: int) -> bytes:
    """Return JPEG ``data`` with its frame header (SOFn) claiming ``width`` x ``height``.

    The compressed data is unchanged.
    """
    out = bytearray(data)
    i = 2
    while i + 9 < len(out):
        marker = out[i + 1]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            struct.pack_into(">HH", out, i + 5, height, width)
            return bytes(out)
        (length,) = struct.unpack_from(">H", out, i + 2)
        i += 2 + length
    raise ValueError("no SOF marker")


def compressed(i: int, payload: bytes | None = None, fmt: str = "jpeg",
               topic: str = IMAGE) -> Message:
    """CompressedImage ``i`` of a stream (``payload`` defaults to :func:`jpeg` of ``i``)."""
    t = T0 + i * DT
    data = jpeg(i) if payload is None else payload
    return Message(topic, t, "compressed", ros2msgs.encode_compressed(t, "cam", fmt, data))


def raw(i: int, encoding: str, width: int, height: int, step: int, data: bytes,
        topic: str = RAW) -> Message:
    """Build the raw Image message ``i`` with whatever header it is given."""
    t = T0 + i * DT
    return Message(topic, t, "raw",
                   ros2msgs.encode_image(t, "cam", height, width, encoding, step, data))


def depth16(i: int, shape: tuple[int, int] = (48, 64), topic: str = DEPTH) -> Message:
    """Build a 16UC1 depth image in millimetres (a slope from 0.5 m to 4.5 m, a hole of zeros)."""
    mm = np.linspace(500, 4500, shape[1], dtype=np.uint16)[None, :].repeat(shape[0], axis=0)
    mm = np.roll(mm, i * 3, axis=1)
    mm[:4, :4] = 0
    return raw(i, "16UC1", shape[1], shape[0], 2 * shape[1], mm.tobytes(), topic=topic)


def build(messages: Sequence[Message], *, chunked: bool = True, summary: bool = True,
          chunk_size: int = 4096,
          compression: CompressionType = CompressionType.ZSTD) -> bytes:
    """Write an MCAP (profile ros2) of ``messages``.

    ``summary=False`` cuts it at its DataEnd record, after the last message or chunk and its
    indexes: what a writer killed mid-run leaves.
    """
    out = io.BytesIO()
    writer = Writer(out, chunk_size=chunk_size, compression=compression, use_chunking=chunked)
    writer.start(profile="ros2", library="topolog tests")
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    for m in messages:
        if m.kind not in schemas:
            name, text = _SCHEMAS[m.kind]
            schemas[m.kind] = writer.register_schema(name, "ros2msg", text.encode())
        if m.topic not in channels:
            channels[m.topic] = writer.register_channel(m.topic, "cdr", schemas[m.kind])
        writer.add_message(channels[m.topic], m.log_time, m.data, m.log_time)
    writer.finish()
    data = out.getvalue()
    if not summary:
        end = next(off for off, op, _ in records(data) if op == 0x0F)  # DataEnd
        data = data[:end]
    return data


def records(data: bytes) -> list[tuple[int, int, int]]:
    """Top-level records ``(offset, opcode, length)`` of an MCAP, up to the footer or damage."""
    out = []
    pos = 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if pos + 9 + length > len(data):
            break
        out.append((pos, op, length))
        if op == 0x02:  # footer
            break
        pos += 9 + length
    return out


def first(data: bytes, opcode: int) -> tuple[int, int]:
    """``(offset, length)`` of the first top-level record with ``opcode``."""
    return next((off, length) for off, op, length in records(data) if op == opcode)
