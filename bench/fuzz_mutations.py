"""MCAP structure, seed logs and mutations for ``bench/fuzz.py``.

Nothing here imports topolog: the seeds are written with the ``mcap`` package's Writer, the
mutations work on bytes through a small MCAP record parser of their own (magic, then records of
opcode u8 + length u64 + body; chunks hold records; summary; footer), and the message sets used to
judge a run are read back with ``mcap`` readers.

Layout of this module:

* record parsing: :func:`parse_top`, :func:`record_fields` (every fixed-width field and length
  prefix of every record type, with absolute offsets), chunk payload (de)compression;
* :func:`rebuild`: re-serialise a log after some record bodies changed size, fixing every absolute
  offset, length and CRC that refers to them (chunk/attachment/metadata indexes, summary offsets,
  footer), so a mutation can lie in one field while everything else stays consistent;
* seeds: :func:`build_seeds` cuts the bundled fixtures down to a few dozen frames and adds logs
  built from scratch (un-chunked, no chunk index, no summary, raw images, foxglove JSON);
* image payload codecs (ROS 2 CDR ``Image``/``CompressedImage``, foxglove JSON) for lying headers;
* message sets: :func:`message_sets` reads ``(topic, log_time, sha1(data))`` by the indexed route
  and by a linear scan.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import os
import random
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MAGIC = b"\x89MCAP0\r\n"
OP = {
    "header": 0x01,
    "footer": 0x02,
    "schema": 0x03,
    "channel": 0x04,
    "message": 0x05,
    "chunk": 0x06,
    "message_index": 0x07,
    "chunk_index": 0x08,
    "attachment": 0x09,
    "attachment_index": 0x0A,
    "statistics": 0x0B,
    "metadata": 0x0C,
    "metadata_index": 0x0D,
    "summary_offset": 0x0E,
    "data_end": 0x0F,
}
OPNAME = {v: k for k, v in OP.items()}
SUMMARY_OPS = {0x03, 0x04, 0x08, 0x0A, 0x0B, 0x0D, 0x0E}


# ------------------------------------------------------------------------------ record parsing
@dataclass
class Rec:
    """One top-level record: ``off`` is the opcode byte, the body is ``[off + 9, end)``."""

    off: int
    op: int
    length: int
    complete: bool

    @property
    def body(self) -> int:
        return self.off + 9

    @property
    def end(self) -> int:
        return self.off + 9 + self.length


@dataclass
class Layout:
    recs: list[Rec]
    size: int
    footer: Rec | None
    summary_start: int  # 0 when none
    has_magic_end: bool

    def in_summary(self, r: Rec) -> bool:
        return bool(self.summary_start) and r.off >= self.summary_start and r.op != 0x02


def parse_top(data: bytes, start: int = 8) -> Layout:
    """Top-level records from ``start`` until the footer, the end, or a length that overruns."""
    recs: list[Rec] = []
    p = start
    footer = None
    while p + 9 <= len(data):
        op, ln = struct.unpack_from("<BQ", data, p)
        complete = p + 9 + ln <= len(data)
        recs.append(Rec(p, op, ln, complete))
        if not complete:
            break
        if op == 0x02:
            footer = recs[-1]
            break
        p += 9 + ln
    summary_start = 0
    if footer is not None and footer.length >= 16:
        summary_start = struct.unpack_from("<Q", data, footer.body)[0]
    return Layout(recs, len(data), footer, summary_start, data.endswith(MAGIC) and len(data) > 16)


@dataclass(frozen=True)
class Field:
    """A fixed-width integer in a record: a value (``int``) or a length prefix (``len``)."""

    name: str
    off: int  # absolute
    width: int  # bytes
    kind: str  # "int" | "len"
    room: int  # for "len": bytes left in the record after this prefix

    def read(self, data: bytes) -> int:
        return int.from_bytes(data[self.off : self.off + self.width], "little")


class _Cur:
    def __init__(self, data: bytes, start: int, end: int, prefix: str, out: list[Field]):
        self.d, self.p, self.end, self.prefix, self.out = data, start, end, prefix, out

    def u(self, n: int, name: str) -> int:
        if self.p + n > self.end:
            raise ValueError("short")
        v = int.from_bytes(self.d[self.p : self.p + n], "little")
        self.out.append(Field(f"{self.prefix}.{name}", self.p, n, "int", 0))
        self.p += n
        return v

    def ln(self, n: int, name: str) -> int:
        if self.p + n > self.end:
            raise ValueError("short")
        v = int.from_bytes(self.d[self.p : self.p + n], "little")
        self.out.append(Field(f"{self.prefix}.{name}", self.p, n, "len", self.end - self.p - n))
        self.p += n
        if self.p + v > self.end:
            raise ValueError("overrun")
        return v

    def string(self, name: str) -> str:
        n = self.ln(4, name + ".len")
        s = self.d[self.p : self.p + n]
        self.p += n
        return s.decode("utf-8", "replace")

    def blob(self, n_width: int, name: str) -> tuple[int, int]:
        n = self.ln(n_width, name + ".len")
        start = self.p
        self.p += n
        return start, n

    def str_map(self, name: str) -> dict[str, str]:
        n = self.ln(4, name + ".len")
        stop = self.p + n
        out = {}
        while self.p < stop:
            k = self.string(name + ".key")
            out[k] = self.string(name + ".value")
        return out


def record_fields(data: bytes, r: Rec, prefix: str | None = None) -> list[Field]:
    """Every field of record ``r`` (header fields first); stops quietly where the body is short."""
    name = prefix or OPNAME.get(r.op, f"op{r.op:#x}")
    out = [
        Field(f"{name}.opcode", r.off, 1, "int", 0),
        Field(f"{name}.record_length", r.off + 1, 8, "len", max(0, len(data) - r.body)),
    ]
    c = _Cur(data, r.body, min(r.end, len(data)), name, out)
    try:
        _body_fields(c, r.op)
    except (ValueError, IndexError):
        pass
    return out


def _body_fields(c: _Cur, op: int) -> None:
    if op == 0x01:
        c.string("profile")
        c.string("library")
    elif op == 0x02:
        c.u(8, "summary_start")
        c.u(8, "summary_offset_start")
        c.u(4, "summary_crc")
    elif op == 0x03:
        c.u(2, "id")
        c.string("name")
        c.string("encoding")
        c.blob(4, "data")
    elif op == 0x04:
        c.u(2, "id")
        c.u(2, "schema_id")
        c.string("topic")
        c.string("message_encoding")
        c.str_map("metadata")
    elif op == 0x05:
        c.u(2, "channel_id")
        c.u(4, "sequence")
        c.u(8, "log_time")
        c.u(8, "publish_time")
    elif op == 0x06:
        c.u(8, "message_start_time")
        c.u(8, "message_end_time")
        c.u(8, "uncompressed_size")
        c.u(4, "uncompressed_crc")
        c.string("compression")
        c.blob(8, "records")
    elif op == 0x07:
        c.u(2, "channel_id")
        n = c.ln(4, "records.len")
        stop = c.p + n
        i = 0
        while c.p + 16 <= stop and i < 64:
            c.u(8, "entry.log_time")
            c.u(8, "entry.offset")
            i += 1
    elif op == 0x08:
        c.u(8, "message_start_time")
        c.u(8, "message_end_time")
        c.u(8, "chunk_start_offset")
        c.u(8, "chunk_length")
        n = c.ln(4, "message_index_offsets.len")
        stop = c.p + n
        while c.p + 10 <= stop:
            c.u(2, "message_index_offsets.channel")
            c.u(8, "message_index_offsets.offset")
        c.u(8, "message_index_length")
        c.string("compression")
        c.u(8, "compressed_size")
        c.u(8, "uncompressed_size")
    elif op == 0x09:
        c.u(8, "log_time")
        c.u(8, "create_time")
        c.string("name")
        c.string("media_type")
        c.blob(8, "data")
        c.u(4, "crc")
    elif op == 0x0A:
        c.u(8, "offset")
        c.u(8, "length")
        c.u(8, "log_time")
        c.u(8, "create_time")
        c.u(8, "data_size")
        c.string("name")
        c.string("media_type")
    elif op == 0x0B:
        c.u(8, "message_count")
        c.u(2, "schema_count")
        c.u(4, "channel_count")
        c.u(4, "attachment_count")
        c.u(4, "metadata_count")
        c.u(4, "chunk_count")
        c.u(8, "message_start_time")
        c.u(8, "message_end_time")
        n = c.ln(4, "channel_message_counts.len")
        stop = c.p + n
        while c.p + 10 <= stop:
            c.u(2, "channel_message_counts.channel")
            c.u(8, "channel_message_counts.count")
    elif op == 0x0C:
        c.string("name")
        c.str_map("metadata")
    elif op == 0x0D:
        c.u(8, "offset")
        c.u(8, "length")
        c.string("name")
    elif op == 0x0E:
        c.u(1, "group_opcode")
        c.u(8, "group_start")
        c.u(8, "group_length")
    elif op == 0x0F:
        c.u(4, "data_section_crc")


# ------------------------------------------------------------------------------ chunk payloads
def chunk_parts(data: bytes, r: Rec) -> dict[str, Any]:
    """Return the fields of chunk record ``r`` and where its compressed records sit."""
    p = r.body
    t0, t1, usize, crc = struct.unpack_from("<QQQI", data, p)
    p += 28
    (clen,) = struct.unpack_from("<I", data, p)
    comp = data[p + 4 : p + 4 + clen].decode("utf-8", "replace")
    p += 4 + clen
    (rlen,) = struct.unpack_from("<Q", data, p)
    p += 8
    return {
        "t0": t0,
        "t1": t1,
        "usize": usize,
        "crc": crc,
        "compression": comp,
        "records_off": p,
        "records_len": rlen,
    }


def decompress(compression: str, blob: bytes, usize: int) -> bytes:
    if compression == "":
        return blob
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(blob, max_output_size=usize)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(blob)
    raise ValueError(f"unknown compression {compression!r}")


def compress(compression: str, raw: bytes) -> bytes:
    if compression == "":
        return raw
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdCompressor(level=3).compress(raw)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.compress(raw)
    raise ValueError(compression)


def chunk_body(
    parts: dict[str, Any], raw: bytes, *, fix_crc: bool = True, usize: int | None = None
) -> bytes:
    """Build a chunk body holding ``raw`` (compressed as the original chunk was)."""
    packed = compress(parts["compression"], raw)
    comp = parts["compression"].encode()
    crc = zlib.crc32(raw) if fix_crc else parts["crc"]
    return (
        struct.pack("<QQQI", parts["t0"], parts["t1"], len(raw) if usize is None else usize, crc)
        + struct.pack("<I", len(comp))
        + comp
        + struct.pack("<Q", len(packed))
        + packed
    )


def inner_records(raw: bytes) -> list[Rec]:
    return parse_top(raw, 0).recs


# ------------------------------------------------------------------------------ rebuild + fixups
def rebuild(
    data: bytes,
    new_bodies: dict[int, bytes],
    *,
    fix_summary_crc: bool = True,
    fix_chunk_sizes: bool = True,
) -> bytes:
    """Re-serialise ``data`` with the bodies of some top-level records replaced (by record index).

    Every absolute offset that pointed at a record start is moved with it: chunk indexes (start,
    length, message index offsets and their total length, compressed/uncompressed sizes of a
    replaced chunk), attachment and metadata indexes (offset and length), summary offsets (start
    and length of each group) and the footer (summary start, summary offset start, summary CRC).
    """
    lay = parse_top(data)
    recs = [r for r in lay.recs if r.complete]
    if lay.footer is None:
        raise ValueError("rebuild needs a complete log")
    old2new: dict[int, int] = {}
    pos = 8
    bodies: list[bytes] = []
    for i, r in enumerate(recs):
        body = new_bodies.get(i, data[r.body : r.end])
        old2new[r.off] = pos
        bodies.append(body)
        pos += 9 + len(body)
    old2new[recs[-1].end] = pos
    new_len = {r.off: 9 + len(b) for r, b in zip(recs, bodies, strict=True)}

    def moved(off: int) -> int:
        return old2new.get(off, off + (pos - recs[-1].end) if off > recs[-1].end else off)

    footer_i = len(recs) - 1
    new_summary_start = 0
    for i, (r, body) in enumerate(zip(recs, bodies, strict=True)):
        b = bytearray(body)
        if r.op == 0x08:  # chunk index
            b = _patch_chunk_index(b, moved, new_len, recs, bodies, fix_chunk_sizes)
        elif r.op == 0x0A:
            off, ln = struct.unpack_from("<QQ", b, 0)
            struct.pack_into("<QQ", b, 0, moved(off), new_len.get(off, ln))
        elif r.op == 0x0D:
            off, ln = struct.unpack_from("<QQ", b, 0)
            struct.pack_into("<QQ", b, 0, moved(off), new_len.get(off, ln))
        elif r.op == 0x0E:
            _, gs, gl = struct.unpack_from("<BQQ", b, 0)
            ngs = moved(gs)
            nge = moved(gs + gl)
            struct.pack_into("<QQ", b, 1, ngs, max(0, nge - ngs))
        elif r.op == 0x02:
            s0, so = struct.unpack_from("<QQ", b, 0)
            new_summary_start = moved(s0) if s0 else 0
            struct.pack_into("<QQ", b, 0, new_summary_start, moved(so) if so else 0)
        bodies[i] = bytes(b)
    out = bytearray(data[:8])
    for r, body in zip(recs, bodies, strict=True):
        out += struct.pack("<BQ", r.op, len(body)) + body
    out += data[recs[-1].end :]
    if fix_summary_crc and new_summary_start:
        f_off = old2new[recs[footer_i].off]
        crc_old = struct.unpack_from("<I", data, recs[footer_i].body + 16)[0]
        if crc_old:
            crc = zlib.crc32(bytes(out[new_summary_start : f_off + 9 + 16]))
            struct.pack_into("<I", out, f_off + 9 + 16, crc)
    return bytes(out)


def _patch_chunk_index(
    b: bytearray,
    moved: Callable[[int], int],
    new_len: dict[int, int],
    recs: list[Rec],
    bodies: list[bytes],
    fix_sizes: bool,
) -> bytearray:
    t0, t1, cs, cl = struct.unpack_from("<QQQQ", b, 0)
    struct.pack_into("<QQ", b, 16, moved(cs), new_len.get(cs, cl))
    (n,) = struct.unpack_from("<I", b, 32)
    p = 36
    stop = 36 + n
    while p + 10 <= stop:
        ch, off = struct.unpack_from("<HQ", b, p)
        struct.pack_into("<Q", b, p + 2, moved(off))
        p += 10
    if p + 8 <= len(b):
        (mil,) = struct.unpack_from("<Q", b, p)
        end = cs + cl
        struct.pack_into("<Q", b, p, max(0, moved(end + mil) - moved(end)))
        p += 8
    # compression string, compressed_size, uncompressed_size of a replaced chunk
    if fix_sizes and p + 4 <= len(b):
        (sl,) = struct.unpack_from("<I", b, p)
        p += 4 + sl
        idx = next((i for i, r in enumerate(recs) if r.off == cs and r.op == 0x06), None)
        if idx is not None and p + 16 <= len(b):
            body = bodies[idx]
            try:
                usize = struct.unpack_from("<Q", body, 16)[0]
                (clen,) = struct.unpack_from("<I", body, 28)
                (rlen,) = struct.unpack_from("<Q", body, 32 + clen)
                struct.pack_into("<QQ", b, p, rlen, usize)
            except struct.error:
                pass
    return b


def fix_footer_crc(data: bytearray) -> None:
    """Recompute the summary CRC after summary bytes were changed in place (if it was set)."""
    lay = parse_top(bytes(data))
    f = lay.footer
    if f is None or f.length < 20:
        return
    s0 = struct.unpack_from("<Q", data, f.body)[0]
    if not s0 or s0 > f.off:
        return
    if struct.unpack_from("<I", data, f.body + 16)[0] == 0:
        return
    struct.pack_into("<I", data, f.body + 16, zlib.crc32(bytes(data[s0 : f.body + 16])))


# ------------------------------------------------------------------------------ image payloads
class _CdrW:
    def __init__(self) -> None:
        self.b = bytearray(b"\x00\x01\x00\x00")

    def align(self, n: int) -> None:
        while (len(self.b) - 4) % n:
            self.b.append(0)

    def u32(self, v: int) -> None:
        self.align(4)
        self.b += struct.pack("<I", v & 0xFFFFFFFF)

    def i32(self, v: int) -> None:
        self.align(4)
        self.b += struct.pack("<i", v)

    def u8(self, v: int) -> None:
        self.b.append(v & 0xFF)

    def string(self, s: bytes | str) -> None:
        raw = s.encode("utf-8", "surrogateescape") if isinstance(s, str) else s
        self.u32(len(raw) + 1)
        self.b += raw + b"\x00"

    def seq(self, raw: bytes, n: int | None = None) -> None:
        self.u32(len(raw) if n is None else n)
        self.b += raw


class _CdrR:
    def __init__(self, b: bytes) -> None:
        self.b, self.p = b, 4

    def align(self, n: int) -> None:
        while (self.p - 4) % n:
            self.p += 1

    def u32(self) -> int:
        self.align(4)
        v = struct.unpack_from("<I", self.b, self.p)[0]
        self.p += 4
        return v

    def u8(self) -> int:
        v = self.b[self.p]
        self.p += 1
        return v

    def string(self) -> str:
        n = self.u32()
        s = self.b[self.p : self.p + n]
        self.p += n
        return s.rstrip(b"\x00").decode("utf-8", "replace")

    def seq(self) -> bytes:
        n = self.u32()
        s = self.b[self.p : self.p + n]
        self.p += n
        return s


def cdr_image(
    stamp_ns: int,
    frame_id: str,
    height: int,
    width: int,
    encoding: bytes | str,
    step: int,
    data: bytes,
    bigendian: int = 0,
    data_len: int | None = None,
) -> bytes:
    w = _CdrW()
    w.i32(stamp_ns // 1_000_000_000)
    w.u32(stamp_ns % 1_000_000_000)
    w.string(frame_id)
    w.u32(height)
    w.u32(width)
    w.string(encoding)
    w.u8(bigendian)
    w.u32(step)
    w.seq(data, data_len)
    return bytes(w.b)


def parse_cdr_image(b: bytes) -> dict[str, Any]:
    r = _CdrR(b)
    sec = r.u32()
    nsec = r.u32()
    fid = r.string()
    h = r.u32()
    wd = r.u32()
    enc = r.string()
    be = r.u8()
    step = r.u32()
    data = r.seq()
    return {
        "stamp": sec * 1_000_000_000 + nsec,
        "frame_id": fid,
        "height": h,
        "width": wd,
        "encoding": enc,
        "is_bigendian": be,
        "step": step,
        "data": data,
    }


def cdr_compressed(
    stamp_ns: int, frame_id: str, fmt: bytes | str, data: bytes, data_len: int | None = None
) -> bytes:
    w = _CdrW()
    w.i32(stamp_ns // 1_000_000_000)
    w.u32(stamp_ns % 1_000_000_000)
    w.string(frame_id)
    w.string(fmt)
    w.seq(data, data_len)
    return bytes(w.b)


def parse_cdr_compressed(b: bytes) -> dict[str, Any]:
    r = _CdrR(b)
    sec = r.u32()
    nsec = r.u32()
    fid = r.string()
    fmt = r.string()
    data = r.seq()
    return {"stamp": sec * 1_000_000_000 + nsec, "frame_id": fid, "format": fmt, "data": data}


def jpeg_set_size(jpeg: bytes, width: int, height: int) -> bytes:
    """Return the JPEG with its SOF marker claiming ``width`` x ``height`` (scan data kept)."""
    b = bytearray(jpeg)
    p = 2
    while p + 4 <= len(b):
        if b[p] != 0xFF:
            break
        marker = b[p + 1]
        (seglen,) = struct.unpack_from(">H", b, p + 2)
        if marker in (0xC0, 0xC1, 0xC2):
            struct.pack_into(">HH", b, p + 5, height & 0xFFFF, width & 0xFFFF)
            return bytes(b)
        p += 2 + seglen
    return bytes(b)


# JSON schemas for the foxglove seeds (only names and encodings matter to readers)
FOXGLOVE_RAW_SCHEMA = json.dumps(
    {
        "type": "object",
        "title": "foxglove.RawImage",
        "properties": {
            "timestamp": {"type": "object"},
            "frame_id": {"type": "string"},
            "width": {"type": "integer"},
            "height": {"type": "integer"},
            "encoding": {"type": "string"},
            "step": {"type": "integer"},
            "data": {"type": "string", "contentEncoding": "base64"},
        },
    }
).encode()
def _payload_schema(title: str) -> bytes:
    """JSON schema of a foxglove message that carries one payload: CompressedImage or -Video."""
    return json.dumps(
        {
            "type": "object",
            "title": title,
            "properties": {
                "timestamp": {"type": "object"},
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"},
            },
        }
    ).encode()


FOXGLOVE_COMPRESSED_SCHEMA = _payload_schema("foxglove.CompressedImage")
FOXGLOVE_VIDEO_SCHEMA = _payload_schema("foxglove.CompressedVideo")


def fox_json(stamp_ns: int, fields: dict[str, Any], data: bytes) -> bytes:
    obj = {
        "timestamp": {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000},
        "frame_id": "camera",
        **fields,
        "data": base64.b64encode(data).decode(),
    }
    return json.dumps(obj).encode()


# ------------------------------------------------------------------------------ reading logs
@dataclass
class LogContent:
    """Everything needed to write a log again with the mcap Writer."""

    schemas: dict[int, tuple[str, str, bytes]]
    channels: dict[int, tuple[str, str, int, dict[str, str]]]
    messages: list[tuple[int, int, int, int, bytes]]  # channel, seq, log_time, publish, data
    metadata: list[tuple[str, dict[str, str]]]
    attachments: list[tuple[int, int, str, str, bytes]]


def read_content(path: Path) -> LogContent:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        msgs = []
        sch: dict[int, Any] = dict(s.schemas) if s is not None else {}
        chans: dict[int, Any] = dict(s.channels) if s is not None else {}
        for schema, channel, m in r.iter_messages(log_time_order=True):
            msgs.append((m.channel_id, m.sequence, m.log_time, m.publish_time, m.data))
            chans.setdefault(channel.id, channel)
            if schema is not None:
                sch.setdefault(schema.id, schema)
        schemas = {i: (x.name, x.encoding, x.data) for i, x in sch.items()}
        channels = {
            i: (c.topic, c.message_encoding, c.schema_id, dict(c.metadata))
            for i, c in chans.items()
        }
        meta = [(m.name, dict(m.metadata)) for m in r.iter_metadata()]
        atts = [
            (a.log_time, a.create_time, a.name, a.media_type, a.data) for a in r.iter_attachments()
        ]
    return LogContent(schemas, channels, msgs, meta, atts)


@dataclass(frozen=True)
class WriterOpts:
    compression: str = "zstd"  # zstd | lz4 | none
    chunk_size: int = 96 * 1024
    chunking: bool = True
    index: str = "all"  # all | no_chunk
    summary: bool = True
    crcs: bool = True


def write_content(
    path: Path,
    content: LogContent,
    opts: WriterOpts,
    transform: Callable[[int, int, bytes], bytes] | None = None,
) -> None:
    """Write ``content`` with the mcap Writer (``transform(channel, index, data)`` may lie)."""
    from mcap.writer import CompressionType, IndexType, Writer

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[
        opts.compression
    ]
    index = (
        IndexType.ALL
        if opts.index == "all"
        else (IndexType.ATTACHMENT | IndexType.MESSAGE | IndexType.METADATA)
    )
    buf = io.BytesIO()
    w = Writer(
        buf,
        chunk_size=opts.chunk_size,
        compression=comp,
        index_types=index,
        use_chunking=opts.chunking,
        enable_crcs=opts.crcs,
    )
    w.start(profile="ros2", library="topolog-fuzz")
    sid_map: dict[int, int] = {}
    for i in sorted(content.schemas):
        n, e, d = content.schemas[i]
        sid_map[i] = w.register_schema(n, e, d)
    cid_map: dict[int, int] = {}
    for i in sorted(content.channels):
        t, enc, sid, md = content.channels[i]
        cid_map[i] = w.register_channel(t, enc, sid_map.get(sid, 0), md)
    counter: dict[int, int] = {}
    for ch, seq, lt, pt, data in content.messages:
        k = counter.get(ch, 0)
        counter[ch] = k + 1
        if transform is not None:
            data = transform(ch, k, data)
        w.add_message(cid_map[ch], lt, data, pt, seq)
    for name, md in content.metadata:
        w.add_metadata(name, md)
    for lt, ct, name, media, data in content.attachments:
        w.add_attachment(ct, lt, name, media, data)
    w.finish()
    raw = buf.getvalue()
    if not opts.summary:
        raw = strip_summary(raw)
    path.write_bytes(raw)


def strip_summary(data: bytes) -> bytes:
    """Return the log without its summary section (summary_start 0), as some recorders write."""
    lay = parse_top(data)
    if not lay.summary_start:
        return data
    head = data[: lay.summary_start]
    footer = struct.pack("<BQQQI", 0x02, 20, 0, 0, 0)
    return head + footer + MAGIC


# ------------------------------------------------------------------------------ seeds
@dataclass(frozen=True)
class Seed:
    name: str
    path: str  # file or folder
    kind: str  # "mcap" | "bag" | "rosbag2"
    image_topic: str = ""
    image_kind: str = ""  # cdr_compressed | cdr_raw | json_raw | json_compressed | json_video
    annotated: bool = False
    opts: WriterOpts | None = None
    structured: bool = True  # a complete indexed MCAP the structure mutations apply to


def _first_frames(content: LogContent, image_topic: str, n: int) -> LogContent:
    """Return the messages of the first ``n`` frames of ``image_topic`` (all topics till then)."""
    cid = next(i for i, c in content.channels.items() if c[0] == image_topic)
    times = [m[2] for m in content.messages if m[0] == cid]
    limit = times[min(n, len(times)) - 1] if times else 0
    msgs = [m for m in content.messages if m[2] <= limit]
    return LogContent(
        content.schemas, content.channels, msgs, content.metadata, content.attachments
    )


def _only_topics(content: LogContent, topics: Iterable[str]) -> LogContent:
    keep = {i for i, c in content.channels.items() if c[0] in set(topics)}
    channels = {i: c for i, c in content.channels.items() if i in keep}
    schemas = {
        i: s for i, s in content.schemas.items() if any(c[2] == i for c in channels.values())
    }
    # renumber so that ids stay dense (Writer assigns sequential ids)
    return LogContent(
        schemas,
        channels,
        [m for m in content.messages if m[0] in keep],
        content.metadata,
        content.attachments,
    )


def _with_extras(content: LogContent) -> LogContent:
    meta = list(content.metadata) + [("fuzz.seed", {"purpose": "topolog fuzz seed", "n": "1"})]
    atts = list(content.attachments) + [
        (
            1700000000000000000,
            1700000000000000000,
            "calibration.yaml",
            "application/yaml",
            b"fx: 525.0\nfy: 525.0\ncx: 80.0\ncy: 60.0\n" * 4,
        )
    ]
    return LogContent(content.schemas, content.channels, content.messages, meta, atts)


def _raw_from_compressed(
    content: LogContent, topic: str, *, kind: str, size: tuple[int, int], encoding: str = "rgb8"
) -> LogContent:
    """Replace the CompressedImage stream by raw images (CDR ``Image`` or foxglove JSON)."""
    import cv2
    import numpy as np

    cid = next(i for i, c in content.channels.items() if c[0] == topic)
    _, _, sid, md = content.channels[cid]
    schemas = dict(content.schemas)
    channels = dict(content.channels)
    image_schema = next(
        (s for s in content.schemas.values() if s[0] == "sensor_msgs/msg/Image"), None
    )
    if kind == "cdr_raw":
        assert image_schema is not None
        schemas[sid] = image_schema
        channels[cid] = ("/camera/image", "cdr", sid, md)
    elif kind == "json_raw":
        schemas[sid] = ("foxglove.RawImage", "jsonschema", FOXGLOVE_RAW_SCHEMA)
        channels[cid] = ("/camera/image", "json", sid, md)
    elif kind == "json_compressed":
        schemas[sid] = ("foxglove.CompressedImage", "jsonschema", FOXGLOVE_COMPRESSED_SCHEMA)
        channels[cid] = ("/camera/image/compressed", "json", sid, md)
    msgs = []
    for ch, seq, lt, pt, data in content.messages:
        if ch == cid:
            c = parse_cdr_compressed(data)
            if kind == "json_compressed":
                data = fox_json(lt, {"format": c["format"]}, c["data"])
            else:
                img = cv2.imdecode(np.frombuffer(c["data"], np.uint8), cv2.IMREAD_COLOR)
                if img is None:
                    img = np.zeros((size[1], size[0], 3), np.uint8)
                img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
                if encoding == "mono8":
                    px = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
                    step = size[0]
                else:
                    px = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
                    step = size[0] * 3
                raw = np.ascontiguousarray(px).tobytes()
                if kind == "cdr_raw":
                    data = cdr_image(lt, "camera", size[1], size[0], encoding, step, raw)
                else:
                    data = fox_json(
                        lt,
                        {"width": size[0], "height": size[1], "encoding": encoding, "step": step},
                        raw,
                    )
        msgs.append((ch, seq, lt, pt, data))
    return LogContent(schemas, channels, msgs, content.metadata, content.attachments)


def _video_from_compressed(
    content: LogContent, topic: str, size: tuple[int, int] = (128, 64)
) -> LogContent | None:
    """Replace the CompressedImage stream by foxglove.CompressedVideo H.264 in JSON (None: no PyAV).

    One frame a message, no B-frames, a keyframe every 8 frames (Foxglove's rules).
    """
    try:
        import av
    except ImportError:
        return None
    import fractions

    import cv2
    import numpy as np

    cid = next(i for i, c in content.channels.items() if c[0] == topic)
    _, _, sid, md = content.channels[cid]
    schemas = dict(content.schemas)
    channels = dict(content.channels)
    schemas[sid] = ("foxglove.CompressedVideo", "jsonschema", FOXGLOVE_VIDEO_SCHEMA)
    channels[cid] = ("/camera/h264", "json", sid, md)
    encoder = av.CodecContext.create("libx264", "w")
    encoder.width, encoder.height, encoder.pix_fmt = size[0], size[1], "yuv420p"
    encoder.time_base = fractions.Fraction(1, 10)
    encoder.gop_size = 8
    encoder.max_b_frames = 0
    encoder.options = {"preset": "ultrafast", "tune": "zerolatency"}
    msgs = []
    k = 0
    for ch, seq, lt, pt, data in content.messages:
        if ch == cid:
            c = parse_cdr_compressed(data)
            img = cv2.imdecode(np.frombuffer(c["data"], np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                img = np.zeros((size[1], size[0], 3), np.uint8)
            rgb = cv2.cvtColor(cv2.resize(img, size, interpolation=cv2.INTER_AREA),
                               cv2.COLOR_BGR2RGB)
            picture = av.VideoFrame.from_ndarray(rgb, format="rgb24")
            picture.pts = k
            k += 1
            packets = [bytes(p) for p in encoder.encode(picture)]
            data = fox_json(lt, {"format": "h264"}, packets[0] if packets else b"")
        msgs.append((ch, seq, lt, pt, data))
    return LogContent(schemas, channels, msgs, content.metadata, content.attachments)


def build_seeds(fixtures: Path, out: Path, frames: int = 24) -> list[Seed]:
    """Write the seed logs into ``out`` and return their descriptions.

    The topolog-annotated seeds are added by the harness, which runs topolog.
    """
    out.mkdir(parents=True, exist_ok=True)
    seeds: list[Seed] = []
    comp_topic = "/camera/image/compressed"

    def add(
        name: str,
        content: LogContent,
        opts: WriterOpts,
        topic: str,
        kind: str,
        structured: bool = True,
    ) -> None:
        p = out / f"{name}.mcap"
        write_content(p, content, opts)
        seeds.append(Seed(name, str(p), "mcap", topic, kind, False, opts, structured))

    pano = _with_extras(
        _first_frames(read_content(fixtures / "office_pano.mcap"), comp_topic, frames)
    )
    add("pano_zstd", pano, WriterOpts("zstd", 96 * 1024), comp_topic, "cdr_compressed")
    campus = _first_frames(read_content(fixtures / "campus_pano.mcap"), comp_topic, frames)
    add(
        "campus_lz4",
        _with_extras(campus),
        WriterOpts("lz4", 64 * 1024),
        comp_topic,
        "cdr_compressed",
    )
    rgbd = _with_extras(
        _first_frames(read_content(fixtures / "office_rgbd.mcap"), comp_topic, frames)
    )
    add("rgbd_plain_chunks", rgbd, WriterOpts("none", 64 * 1024), comp_topic, "cdr_compressed")
    # 40 messages, none of them in a chunk (valid MCAP: use_chunking=False)
    small = _first_frames(
        _only_topics(
            read_content(fixtures / "campus_pano.mcap"), [comp_topic, "/camera/camera_info"]
        ),
        comp_topic,
        20,
    )
    add("unchunked", small, WriterOpts("none", chunking=False), comp_topic, "cdr_compressed")
    add(
        "no_chunk_index",
        small,
        WriterOpts("zstd", 32 * 1024, index="no_chunk"),
        comp_topic,
        "cdr_compressed",
    )
    add(
        "no_summary",
        small,
        WriterOpts("zstd", 32 * 1024, summary=False),
        comp_topic,
        "cdr_compressed",
    )
    rgbd_raw = _raw_from_compressed(rgbd, comp_topic, kind="cdr_raw", size=(160, 120))
    add("raw_rgb8", rgbd_raw, WriterOpts("zstd", 128 * 1024), "/camera/image", "cdr_raw")
    fox_raw = _raw_from_compressed(
        small, comp_topic, kind="json_raw", size=(128, 64), encoding="mono8"
    )
    add("fox_json_raw", fox_raw, WriterOpts("zstd", 64 * 1024), "/camera/image", "json_raw")
    fox_c = _raw_from_compressed(small, comp_topic, kind="json_compressed", size=(0, 0))
    add("fox_json_compressed", fox_c, WriterOpts("lz4", 64 * 1024), comp_topic, "json_compressed")
    fox_v = _video_from_compressed(small, comp_topic)
    if fox_v is not None:  # PyAV (topolog's 'video' extra) is installed
        add("fox_json_video", fox_v, WriterOpts("zstd", 64 * 1024), "/camera/h264", "json_video")
    seeds.append(
        Seed(
            "ros1_bag",
            str(fixtures / "office_ros1.bag"),
            "bag",
            comp_topic,
            "cdr_compressed",
            structured=False,
        )
    )
    seeds.append(
        Seed(
            "rosbag2",
            str(fixtures / "office_rosbag2"),
            "rosbag2",
            "/camera/image",
            "cdr_raw",
            structured=False,
        )
    )
    return seeds


# ------------------------------------------------------------------------------ message sets
class _NoSeek(io.RawIOBase):
    """A forward-only view of bytes (makes ``make_reader`` pick its linear reader)."""

    def __init__(self, data: bytes) -> None:
        self._b = io.BytesIO(data)

    def readable(self) -> bool:
        return True

    def seekable(self) -> bool:
        return False

    def readinto(self, buf: Any) -> int:
        chunk = self._b.read(len(buf))
        buf[: len(chunk)] = chunk
        return len(chunk)

    def read(self, n: int = -1) -> bytes:
        return self._b.read(n)


MessageKey = tuple[str, int, str]


def _collect(it: Iterable[Any]) -> tuple[set[MessageKey], str]:
    got: set[MessageKey] = set()
    err = ""
    try:
        for _, channel, message in it:
            got.add((channel.topic, message.log_time, hashlib.sha1(message.data).hexdigest()))
    except BaseException as e:  # noqa: BLE001 - a reader giving up ends the route
        if isinstance(e, KeyboardInterrupt):
            raise
        err = f"{type(e).__name__}: {str(e)[:120]}"
    return got, err


def message_sets(data: bytes) -> dict[str, Any]:
    """Return the messages readable by the indexed route and by a linear scan.

    The indexed route is ``make_reader`` on a seekable stream: summary and chunk indexes, falling
    back to a scan when there is none.
    """
    from mcap.reader import NonSeekingReader, SeekingReader

    out: dict[str, Any] = {}
    try:
        r = SeekingReader(io.BytesIO(data), validate_crcs=False)
        out["indexed"], out["indexed_error"] = _collect(r.iter_messages(log_time_order=False))
    except Exception as e:  # noqa: BLE001
        out["indexed"], out["indexed_error"] = set(), f"{type(e).__name__}: {str(e)[:120]}"
    try:
        r2 = NonSeekingReader(_NoSeek(data), validate_crcs=False)
        out["linear"], out["linear_error"] = _collect(r2.iter_messages())
    except Exception as e:  # noqa: BLE001
        out["linear"], out["linear_error"] = set(), f"{type(e).__name__}: {str(e)[:120]}"
    return out


def crc_refused(data: bytes) -> set[MessageKey]:
    """Return the messages of top-level chunks whose CRC does not match their records.

    Foxglove's reader refuses such a chunk, and topolog follows it where it rewrites a log into
    new chunks (the ``--output`` copy of a log without a usable index): those messages are left
    out of the copy by design, so their absence there is no loss.
    """
    topics: dict[int, str] = {}
    refused: list[tuple[int, int, bytes]] = []

    def walk(buf: bytes, recs: list[Rec], bad: bool) -> None:
        for r in recs:
            if not r.complete:
                return
            try:
                if r.op == 0x04:  # channel: id, schema id, topic
                    cid, _, n = struct.unpack_from("<HHI", buf, r.body)
                    topics.setdefault(cid, buf[r.body + 8 : r.body + 8 + n].decode("utf-8",
                                                                                   "replace"))
                elif r.op == 0x05 and bad:  # message: channel, sequence, log and publish time
                    cid, _, log_time, _ = struct.unpack_from("<HIQQ", buf, r.body)
                    refused.append((cid, log_time, bytes(buf[r.body + 22 : r.end])))
                elif r.op == 0x06 and buf is data:
                    parts = chunk_parts(data, r)
                    at = parts["records_off"]
                    raw = decompress(parts["compression"], data[at : at + parts["records_len"]],
                                     parts["usize"])
                    walk(raw, inner_records(raw), bool(parts["crc"]) and zlib.crc32(raw) !=
                         parts["crc"])
            except Exception:  # noqa: BLE001, S112 - a record that does not parse refuses nothing
                continue

    walk(data, parse_top(data).recs, False)
    return {(topics.get(cid, ""), t, hashlib.sha1(body).hexdigest()) for cid, t, body in refused}


def read_metadata(data: bytes, name: str) -> dict[str, str] | None:
    from mcap.reader import SeekingReader

    try:
        r = SeekingReader(io.BytesIO(data))
        found = None
        for m in r.iter_metadata():
            if m.name == name:
                found = dict(m.metadata)
        return found
    except Exception:  # noqa: BLE001
        return None


# ------------------------------------------------------------------------------ value strategies
U = {1: 0xFF, 2: 0xFFFF, 4: 0xFFFFFFFF, 8: 0xFFFFFFFFFFFFFFFF}


def int_value(rng: random.Random, f: Field, v: int) -> tuple[int, str]:
    m = U[f.width]
    choices = [
        (0, "0"),
        (1, "1"),
        (m, "max"),
        (m - 1, "max-1"),
        (1 << (8 * f.width - 1), "2^(n-1)"),
        ((v + 1) & m, "v+1"),
        ((v - 1) & m, "v-1"),
        ((v * 2) & m, "v*2"),
        (v >> 1, "v/2"),
        (v ^ (1 << rng.randrange(8 * f.width)), "bitflip"),
        (rng.randrange(m + 1), "random"),
    ]
    if f.width == 8:
        choices += [
            (m - rng.randrange(16), "near 2^64"),
            (1 << 63, "2^63"),
            ((1 << 63) - 1, "2^63-1"),
        ]
    val, how = rng.choice(choices)
    return val, how


def len_value(rng: random.Random, f: Field, v: int) -> tuple[int, str]:
    m = U[f.width]
    room = f.room
    choices = [
        ((room + 1) & m, "room+1"),
        ((room + rng.randrange(2, 4096)) & m, "room+k"),
        (m, "max"),
        (m - 1, "max-1"),
        ((v + 1) & m, "v+1"),
        ((v - 1) & m, "v-1"),
        (0, "0"),
        (1 << (8 * f.width - 1), "2^(n-1)"),
        (min(room, m), "room"),
    ]
    if f.width == 8:
        choices += [(1 << 32, "2^32"), (1 << 40, "1 TiB")]
    return rng.choice(choices)


def mutate_field(rng: random.Random, data: bytearray, f: Field) -> str:
    v = f.read(bytes(data))
    if f.kind == "len":
        nv, how = len_value(rng, f, v)
    else:
        nv, how = int_value(rng, f, v)
    data[f.off : f.off + f.width] = nv.to_bytes(f.width, "little")
    return f"{f.name}: {v} -> {nv} ({how})"


def sha256_file(path: str | os.PathLike[str], limit: int | None = None) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        if limit is None:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
        else:
            size = os.fstat(f.fileno()).st_size
            h.update(str(size).encode())
            h.update(f.read(limit))
            if size > 2 * limit:
                f.seek(size - limit)
            h.update(f.read(limit))
    return h.hexdigest()
