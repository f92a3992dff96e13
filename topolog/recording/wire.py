"""Cut image and camera-info fields straight out of serialized messages.

Generic decoders (mcap-ros2-support, rosbags) build a Python object per message (~46 µs for an
image); images are the hot path of ``annotate``, so ``Image``, ``CompressedImage`` and
``CameraInfo`` are parsed here with ``struct`` on the bytes, in the four serializations topolog
reads: ROS 2 CDR, ROS 1, protobuf
(``foxglove.*``, a tiny wire-format reader, no protobuf dependency) and JSON (``foxglove.*``, base64
data). Pixel buffers are returned as zero-copy ``memoryview`` slices.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from topolog.errors import DecodeError
from topolog.recording.quote import quoted

if TYPE_CHECKING:
    from mcap.records import Schema

#: Message kinds topolog understands.
RAW, COMPRESSED, VIDEO, CAMERA_INFO = "raw", "compressed", "video", "camera_info"
#: The image kinds: messages that are frames of a camera.
IMAGE_KINDS = (RAW, COMPRESSED, VIDEO)

_KINDS = {
    "sensor_msgs/msg/Image": RAW,
    "sensor_msgs/Image": RAW,
    "foxglove.RawImage": RAW,
    "sensor_msgs/msg/CompressedImage": COMPRESSED,
    "sensor_msgs/CompressedImage": COMPRESSED,
    "foxglove.CompressedImage": COMPRESSED,
    "foxglove.CompressedVideo": VIDEO,
    "foxglove_msgs/msg/CompressedVideo": VIDEO,
    "foxglove_msgs/CompressedVideo": VIDEO,
    "sensor_msgs/msg/CameraInfo": CAMERA_INFO,
    "sensor_msgs/CameraInfo": CAMERA_INFO,
    "foxglove.CameraCalibration": CAMERA_INFO,
}


def message_kind(message_type: str) -> str | None:
    """``raw``, ``compressed``, ``video``, ``camera_info`` or None for a message type name."""
    return _KINDS.get(message_type)


@dataclass(frozen=True, slots=True)
class ImageFields:
    """The fields of one image message needed to decode it.

    Attributes
    ----------
    stamp : int
        Header stamp (ns), or -1 when the message has none.
    kind : str
        ``raw``, ``compressed`` or ``video``.
    encoding : str
        Raw pixel encoding, or the compressed (video) ``format`` string.
    width, height, step : int
        Raw images only (0 for compressed).
    is_bigendian : bool
    data : memoryview
        Pixel buffer, compressed payload or video frame.
    """

    stamp: int
    kind: str
    encoding: str
    width: int
    height: int
    step: int
    is_bigendian: bool
    data: memoryview


@dataclass(frozen=True, slots=True)
class CameraFields:
    """The fields of a ``CameraInfo`` / ``foxglove.CameraCalibration`` message.

    Attributes
    ----------
    stamp : int
    width, height : int
    distortion_model : str
    D : (N,) float64
    K : (3, 3) float64
    """

    stamp: int
    width: int
    height: int
    distortion_model: str
    D: np.ndarray
    K: np.ndarray


#: Stamps and log times are held as int64 nanoseconds (to the year 2262).
INT64_MAX = (1 << 63) - 1


def _held(stamp: int) -> int:
    """``stamp``, or -1 (no stamp) when int64 nanoseconds cannot hold it (a corrupt header)."""
    return stamp if -INT64_MAX <= stamp <= INT64_MAX else -1


_u32 = struct.Struct("<I").unpack_from


def _fail(what: str, error: Exception) -> DecodeError:
    return DecodeError(f"malformed {what} message ({type(error).__name__}: {error})")


# ------------------------------------------------------------------------------------ ROS 2 CDR
class _Cdr:
    """A cursor over a CDR buffer; alignment is relative to the end of the 4-byte encapsulation."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: memoryview) -> None:
        if len(buf) < 4:
            raise DecodeError("CDR message shorter than its 4-byte header")
        # byte 1 of the encapsulation header: 0 = big endian, 1 = little endian (CDR / PL_CDR)
        self.buf = buf
        self.pos = 4
        self.end = "<" if buf[1] & 1 else ">"

    def align(self, n: int) -> None:
        self.pos += (-(self.pos - 4)) % n

    def u32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from(self.end + "I", self.buf, self.pos)
        self.pos += 4
        return int(v)

    def i32(self) -> int:
        self.align(4)
        (v,) = struct.unpack_from(self.end + "i", self.buf, self.pos)
        self.pos += 4
        return int(v)

    def u8(self) -> int:
        v = self.buf[self.pos]
        self.pos += 1
        return int(v)

    def string(self) -> str:
        n = self.u32()
        if n > len(self.buf) - self.pos:
            raise DecodeError(f"CDR string of {n} bytes runs past the end of the message")
        raw = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return raw.rstrip(b"\0").decode("utf-8", "replace")

    def octets(self) -> memoryview:
        n = self.u32()
        if n > len(self.buf) - self.pos:
            raise DecodeError(f"byte sequence of {n} bytes runs past the end of the message")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def doubles(self, n: int) -> np.ndarray:
        self.align(8)
        if 8 * n > len(self.buf) - self.pos:
            raise DecodeError(f"{n} doubles run past the end of the message")
        out = np.frombuffer(self.buf, dtype=self.end + "f8", count=n, offset=self.pos)
        self.pos += 8 * n
        return out.astype(np.float64)

    def stamp(self) -> int:
        sec = self.i32()
        nsec = self.u32()
        return sec * 1_000_000_000 + nsec


def _cdr_image(buf: memoryview) -> ImageFields:
    c = _Cdr(buf)
    stamp = c.stamp()
    c.string()  # frame_id
    height = c.u32()
    width = c.u32()
    encoding = c.string()
    big = c.u8()
    step = c.u32()
    data = c.octets()
    return ImageFields(stamp, RAW, encoding, width, height, step, bool(big), data)


def _cdr_compressed(buf: memoryview) -> ImageFields:
    c = _Cdr(buf)
    stamp = c.stamp()
    c.string()
    fmt = c.string()
    data = c.octets()
    return ImageFields(stamp, COMPRESSED, fmt, 0, 0, 0, False, data)


def _cdr_video(buf: memoryview) -> ImageFields:
    # foxglove_msgs/msg/CompressedVideo: timestamp, frame_id, data, format (no Header)
    c = _Cdr(buf)
    stamp = c.stamp()
    c.string()
    data = c.octets()
    fmt = c.string()
    return ImageFields(stamp, VIDEO, fmt, 0, 0, 0, False, data)


def _cdr_camera_info(buf: memoryview) -> CameraFields:
    c = _Cdr(buf)
    stamp = c.stamp()
    c.string()
    height = c.u32()
    width = c.u32()
    model = c.string()
    n = c.u32()
    if n > 64:
        raise DecodeError(f"CameraInfo claims {n} distortion coefficients")
    d = c.doubles(n)
    k = c.doubles(9).reshape(3, 3)
    return CameraFields(stamp, width, height, model, d, k)


# ----------------------------------------------------------------------------------------- ROS 1
class _Ros1:
    """A cursor over a ROS 1 serialized buffer (little endian, no alignment)."""

    __slots__ = ("buf", "pos")

    def __init__(self, buf: memoryview) -> None:
        self.buf = buf
        self.pos = 0

    def u32(self) -> int:
        (v,) = _u32(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def octets(self) -> memoryview:
        n = self.u32()
        if n > len(self.buf) - self.pos:
            raise DecodeError(f"field of {n} bytes runs past the end of the message")
        out = self.buf[self.pos : self.pos + n]
        self.pos += n
        return out

    def string(self) -> str:
        return bytes(self.octets()).decode("utf-8", "replace")

    def header(self) -> int:
        self.pos += 4  # seq
        sec = self.u32()
        nsec = self.u32()
        self.octets()  # frame_id
        return sec * 1_000_000_000 + nsec

    def doubles(self, n: int) -> np.ndarray:
        if 8 * n > len(self.buf) - self.pos:
            raise DecodeError(f"{n} doubles run past the end of the message")
        out = np.frombuffer(self.buf, dtype="<f8", count=n, offset=self.pos)
        self.pos += 8 * n
        return out.astype(np.float64)


def _ros1_image(buf: memoryview) -> ImageFields:
    r = _Ros1(buf)
    stamp = r.header()
    height = r.u32()
    width = r.u32()
    encoding = r.string()
    big = buf[r.pos]
    r.pos += 1
    step = r.u32()
    data = r.octets()
    return ImageFields(stamp, RAW, encoding, width, height, step, bool(big), data)


def _ros1_compressed(buf: memoryview) -> ImageFields:
    r = _Ros1(buf)
    stamp = r.header()
    fmt = r.string()
    data = r.octets()
    return ImageFields(stamp, COMPRESSED, fmt, 0, 0, 0, False, data)


def _ros1_video(buf: memoryview) -> ImageFields:
    # foxglove_msgs/CompressedVideo: time timestamp, string frame_id, uint8[] data, string format
    r = _Ros1(buf)
    sec = r.u32()
    nsec = r.u32()
    r.octets()
    data = r.octets()
    fmt = r.string()
    return ImageFields(sec * 1_000_000_000 + nsec, VIDEO, fmt, 0, 0, 0, False, data)


def _ros1_camera_info(buf: memoryview) -> CameraFields:
    r = _Ros1(buf)
    stamp = r.header()
    height = r.u32()
    width = r.u32()
    model = r.string()
    n = r.u32()
    if n > 64:
        raise DecodeError(f"CameraInfo claims {n} distortion coefficients")
    d = r.doubles(n)
    k = r.doubles(9).reshape(3, 3)
    return CameraFields(stamp, width, height, model, d, k)


# -------------------------------------------------------------------------------------- protobuf
def _varint(buf: memoryview, pos: int) -> tuple[int, int]:
    result = 0
    shift = 0
    while True:
        if pos >= len(buf):
            raise DecodeError("protobuf varint runs past the end of the message")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise DecodeError("protobuf varint longer than 10 bytes")


def protobuf_fields(buf: memoryview) -> dict[int, list[int | memoryview]]:
    """Split a protobuf message into ``{field number: [values]}``.

    Varint and fixed-width fields give ints (fixed32/fixed64 as unsigned; reinterpret doubles with
    :func:`struct.unpack`), length-delimited fields give zero-copy ``memoryview`` slices.
    """
    out: dict[int, list[int | memoryview]] = {}
    pos = 0
    n = len(buf)
    while pos < n:
        key, pos = _varint(buf, pos)
        number, wire = key >> 3, key & 7
        value: int | memoryview
        if wire == 0:
            value, pos = _varint(buf, pos)
        elif wire == 1:
            if pos + 8 > n:
                raise DecodeError("protobuf fixed64 runs past the end of the message")
            (value,) = struct.unpack_from("<Q", buf, pos)
            pos += 8
        elif wire == 2:
            length, pos = _varint(buf, pos)
            if pos + length > n:
                raise DecodeError(f"protobuf field {number} of {length} bytes runs past the end")
            value = buf[pos : pos + length]
            pos += length
        elif wire == 5:
            if pos + 4 > n:
                raise DecodeError("protobuf fixed32 runs past the end of the message")
            (value,) = struct.unpack_from("<I", buf, pos)
            pos += 4
        else:
            raise DecodeError(f"protobuf wire type {wire} is not supported")
        out.setdefault(number, []).append(value)
    return out


def _pb_last(fields: dict[int, list[int | memoryview]], number: int, default: object) -> object:
    values = fields.get(number)
    return values[-1] if values else default


def _pb_str(fields: dict[int, list[int | memoryview]], number: int) -> str:
    v = _pb_last(fields, number, b"")
    return bytes(v).decode("utf-8", "replace") if isinstance(v, memoryview | bytes) else ""


def _pb_int(fields: dict[int, list[int | memoryview]], number: int) -> int:
    v = _pb_last(fields, number, 0)
    return v if isinstance(v, int) else 0


def _pb_bytes(fields: dict[int, list[int | memoryview]], number: int) -> memoryview:
    v = _pb_last(fields, number, None)
    return v if isinstance(v, memoryview) else memoryview(b"")


def _pb_stamp(fields: dict[int, list[int | memoryview]], number: int) -> int:
    ts = _pb_last(fields, number, None)
    if not isinstance(ts, memoryview):
        return -1
    inner = protobuf_fields(ts)
    sec = _pb_int(inner, 1)
    if sec >= 1 << 63:  # int64 varints are two's complement
        sec -= 1 << 64
    return _held(sec * 1_000_000_000 + _pb_int(inner, 2))


def _pb_doubles(fields: dict[int, list[int | memoryview]], number: int) -> np.ndarray:
    values = fields.get(number, [])
    parts: list[np.ndarray] = []
    for v in values:
        if isinstance(v, memoryview):  # packed (proto3 default)
            parts.append(np.frombuffer(v, dtype="<f8", count=len(v) // 8))
        else:  # one unpacked fixed64
            parts.append(np.frombuffer(struct.pack("<Q", v), dtype="<f8"))
    return np.concatenate(parts).astype(np.float64) if parts else np.zeros(0)


def _pb_image(buf: memoryview) -> ImageFields:
    # foxglove.RawImage: 1 timestamp, 2 width, 3 height, 4 encoding, 5 step, 6 data, 7 frame_id
    f = protobuf_fields(buf)
    return ImageFields(_pb_stamp(f, 1), RAW, _pb_str(f, 4), _pb_int(f, 2), _pb_int(f, 3),
                       _pb_int(f, 5), False, _pb_bytes(f, 6))


def _pb_compressed(buf: memoryview) -> ImageFields:
    # foxglove.CompressedImage: 1 timestamp, 2 data, 3 format, 4 frame_id
    f = protobuf_fields(buf)
    return ImageFields(_pb_stamp(f, 1), COMPRESSED, _pb_str(f, 3), 0, 0, 0, False, _pb_bytes(f, 2))


def _pb_video(buf: memoryview) -> ImageFields:
    # foxglove.CompressedVideo: 1 timestamp, 2 frame_id, 3 data, 4 format
    f = protobuf_fields(buf)
    return ImageFields(_pb_stamp(f, 1), VIDEO, _pb_str(f, 4), 0, 0, 0, False, _pb_bytes(f, 3))


def _pb_camera_info(buf: memoryview) -> CameraFields:
    # foxglove.CameraCalibration: 1 timestamp, 2 width, 3 height, 4 distortion_model, 5 D, 6 K
    f = protobuf_fields(buf)
    k = _pb_doubles(f, 6)
    if k.size != 9:
        raise DecodeError(f"CameraCalibration K has {k.size} values, expected 9")
    return CameraFields(_pb_stamp(f, 1), _pb_int(f, 2), _pb_int(f, 3), _pb_str(f, 4),
                        _pb_doubles(f, 5), k.reshape(3, 3))


# ------------------------------------------------------------------------------------------- JSON
def _json(buf: memoryview) -> dict[str, object]:
    obj = json.loads(bytes(buf))
    if not isinstance(obj, dict):
        raise DecodeError("JSON image message is not an object")
    return obj


def _num(obj: dict[str, object], key: str, default: object = 0) -> int:
    value = obj.get(key, default)
    if isinstance(value, int | float | str):
        return int(value)
    raise DecodeError(f"JSON field {key!r} is not a number")


def _json_stamp(obj: dict[str, object]) -> int:
    ts = obj.get("timestamp")
    if isinstance(ts, dict):
        return _held(_num(ts, "sec") * 1_000_000_000 + _num(ts, "nsec", ts.get("nanosec", 0)))
    return -1


def _json_data(obj: dict[str, object]) -> memoryview:
    data = obj.get("data", "")
    if isinstance(data, list):
        return memoryview(bytes(data))
    return memoryview(base64.b64decode(str(data), validate=False))


def _json_image(buf: memoryview) -> ImageFields:
    o = _json(buf)
    return ImageFields(_json_stamp(o), RAW, str(o.get("encoding", "")), _num(o, "width"),
                       _num(o, "height"), _num(o, "step"), False, _json_data(o))


def _json_compressed(buf: memoryview) -> ImageFields:
    o = _json(buf)
    return ImageFields(_json_stamp(o), COMPRESSED, str(o.get("format", "")), 0, 0, 0, False,
                       _json_data(o))


def _json_video(buf: memoryview) -> ImageFields:
    o = _json(buf)
    return ImageFields(_json_stamp(o), VIDEO, str(o.get("format", "")), 0, 0, 0, False,
                       _json_data(o))


def _json_camera_info(buf: memoryview) -> CameraFields:
    o = _json(buf)
    k = np.asarray(o.get("K", []), dtype=np.float64)
    if k.size != 9:
        raise DecodeError(f"CameraCalibration K has {k.size} values, expected 9")
    return CameraFields(_json_stamp(o), _num(o, "width"), _num(o, "height"),
                        str(o.get("distortion_model", "")),
                        np.asarray(o.get("D", []), dtype=np.float64), k.reshape(3, 3))


_PARSERS: dict[tuple[str, str], Callable[[memoryview], ImageFields | CameraFields]] = {
    ("cdr", RAW): _cdr_image,
    ("cdr", COMPRESSED): _cdr_compressed,
    ("cdr", VIDEO): _cdr_video,
    ("cdr", CAMERA_INFO): _cdr_camera_info,
    ("ros1", RAW): _ros1_image,
    ("ros1", COMPRESSED): _ros1_compressed,
    ("ros1", VIDEO): _ros1_video,
    ("ros1", CAMERA_INFO): _ros1_camera_info,
    ("protobuf", RAW): _pb_image,
    ("protobuf", COMPRESSED): _pb_compressed,
    ("protobuf", VIDEO): _pb_video,
    ("protobuf", CAMERA_INFO): _pb_camera_info,
    ("json", RAW): _json_image,
    ("json", COMPRESSED): _json_compressed,
    ("json", VIDEO): _json_video,
    ("json", CAMERA_INFO): _json_camera_info,
}


def parser_for(
    message_encoding: str, kind: str
) -> Callable[[memoryview], ImageFields | CameraFields] | None:
    """Look up the parser for messages of ``kind`` in ``message_encoding``.

    Look it up once per channel, not per message.

    Parameters
    ----------
    message_encoding : str
        ``cdr``, ``ros1``, ``protobuf`` or ``json``.
    kind : str
        The message kind: :data:`RAW`, :data:`COMPRESSED`, :data:`VIDEO` or :data:`CAMERA_INFO`.

    Returns
    -------
    callable or None
        The parser, taking the serialized message; None when there is none.
    """
    return _PARSERS.get((message_encoding, kind))


def parse(message_encoding: str, kind: str, data: bytes | memoryview) -> ImageFields | CameraFields:
    """Parse one message; raise :class:`DecodeError` (never another exception) if malformed."""
    fn = parser_for(message_encoding, kind)
    if fn is None:
        raise DecodeError(f"cannot read {kind} messages encoded as {quoted(message_encoding)}")
    return safe_call(fn, memoryview(data), kind)


_T = TypeVar("_T")


def safe_call(fn: Callable[[memoryview], _T], data: memoryview, kind: str) -> _T:
    """Call a parser, turning any low-level failure on a bad buffer into :class:`DecodeError`."""
    try:
        return fn(data)
    except DecodeError:
        raise
    except (struct.error, IndexError, ValueError, TypeError, KeyError, OverflowError) as error:
        raise _fail(kind, error) from None


def message_decoder(
    topic: str, encoding: str, type_name: str, schema: Schema | None, where: str | Path
) -> Callable[[memoryview], object]:
    """Return a function turning one serialized message into a Python object.

    One factory for every reader (MCAP files, live WebSocket channels): ``json`` to a dict,
    ``cdr`` with mcap-ros2-support, ``ros1`` with mcap-ros1-support (both from the schema text),
    ``protobuf`` for the image and camera types topolog parses.

    Parameters
    ----------
    topic : str
        Named in errors.
    encoding : str
        The channel's message encoding.
    type_name : str
        The message type (schema name).
    schema : mcap.records.Schema or None
        The schema the ROS decoders are built from.
    where : str or Path
        The file or URL the messages come from, named in errors.

    Raises
    ------
    DecodeError
        An unreadable schema, or an encoding without a decoder.
    """
    if encoding == "json":
        return lambda data: json.loads(bytes(data))
    fn = None
    try:
        if encoding == "cdr":
            from mcap_ros2.decoder import DecoderFactory as Ros2Factory

            fn = Ros2Factory().decoder_for(encoding, schema)
        elif encoding == "ros1":
            from mcap_ros1.decoder import DecoderFactory as Ros1Factory

            fn = Ros1Factory().decoder_for(encoding, schema)
        elif encoding == "protobuf" and message_kind(type_name):
            kind = message_kind(type_name) or ""
            return lambda data: parse("protobuf", kind, data)
    except Exception as error:  # noqa: BLE001 - schema parsers raise many types on bad text
        raise DecodeError(f"{topic}: unreadable {quoted(type_name)} schema ({error})",
                          where) from None
    if fn is None:
        raise DecodeError(f"{topic}: cannot decode {quoted(type_name)} messages encoded as "
                          f"{quoted(encoding)}", where)
    decode = fn
    return lambda data: decode(bytes(data))
