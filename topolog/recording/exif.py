"""When a photo was taken: the EXIF ``DateTimeOriginal`` of a JPEG, read without a dependency.

A camera writes the time a photo was taken into the JPEG's APP1 segment: a TIFF structure whose
first directory (IFD0) points to the Exif directory, which holds ``DateTimeOriginal`` (0x9003,
``"YYYY:MM:DD HH:MM:SS"``), its fraction of a second ``SubSecTimeOriginal`` (0x9291) and its
offset from UTC ``OffsetTimeOriginal`` (0x9011, ``"+02:00"``). IFD0's ``DateTime`` (0x0132, when
the file was last written) stands in when the Exif directory has no time. Without an offset the
time is taken as UTC: what a photo stream needs is the intervals between photos, which are right
either way.

The file is untrusted: only its first :data:`MAX_HEAD` bytes are read, every offset is checked
against them, and anything that is not the expected structure means "no time" (None), never an
exception.
"""

from __future__ import annotations

import datetime as dt
import re
import struct
from pathlib import Path

#: Bytes of a file read: an APP1 segment is at most 64 KiB, and comes before the image data.
MAX_HEAD = 1 << 17
#: Most entries read from one directory (a real one holds a few dozen).
_MAX_ENTRIES = 512
_DATE_TIME_ORIGINAL, _SUB_SEC_ORIGINAL, _OFFSET_ORIGINAL = 0x9003, 0x9291, 0x9011
_DATE_TIME, _EXIF_POINTER = 0x0132, 0x8769
_ASCII, _LONG = 2, 4
_STAMP = re.compile(r"(\d{4}):(\d\d):(\d\d) (\d\d):(\d\d):(\d\d)")
_OFFSET = re.compile(r"([+-])(\d\d):(\d\d)")


def photo_time_ns(path: Path) -> int | None:
    """Return when a JPEG photo was taken, nanoseconds since the Unix epoch (None: no EXIF time).

    Parameters
    ----------
    path : Path
        A JPEG file (any other file, or one that cannot be read, gives None).
    """
    try:
        with open(path, "rb") as handle:
            head = handle.read(MAX_HEAD)
    except OSError:
        return None
    tiff = _exif_tiff(head)
    return None if tiff is None else _tiff_time(tiff)


def _exif_tiff(jpeg: bytes) -> bytes | None:
    """Return the TIFF structure of a JPEG's Exif APP1 segment (None when it has none)."""
    if jpeg[:2] != b"\xff\xd8":
        return None
    pos = 2
    while pos + 4 <= len(jpeg) and jpeg[pos] == 0xFF:
        marker = jpeg[pos + 1]
        if marker == 0xDA:  # start of scan: the metadata segments are all before it
            return None
        (length,) = struct.unpack_from(">H", jpeg, pos + 2)
        body = jpeg[pos + 4: pos + 2 + length]
        if marker == 0xE1 and body[:6] == b"Exif\x00\x00":
            return body[6:]
        if length < 2:
            return None
        pos += 2 + length
    return None


def _tiff_time(tiff: bytes) -> int | None:
    order = {b"II": "<", b"MM": ">"}.get(tiff[:2])
    if order is None or len(tiff) < 8 or struct.unpack_from(order + "H", tiff, 2)[0] != 42:
        return None
    ifd0 = _entries(tiff, order, struct.unpack_from(order + "I", tiff, 4)[0])
    exif: dict[int, tuple[int, int, bytes]] = {}
    pointer = ifd0.get(_EXIF_POINTER)
    if pointer is not None and pointer[0] == _LONG:
        exif = _entries(tiff, order, struct.unpack_from(order + "I", pointer[2])[0])
    stamp = _text(tiff, order, exif.get(_DATE_TIME_ORIGINAL)) or _text(
        tiff, order, ifd0.get(_DATE_TIME))
    match = _STAMP.fullmatch(stamp.strip())
    if match is None:
        return None
    year, month, day, hour, minute, second = (int(g) for g in match.groups())
    try:
        when = dt.datetime(year, month, day, hour, minute, second, tzinfo=dt.timezone.utc)
    except ValueError:  # 0000:00:00 00:00:00 (no time set), month 13, ...
        return None
    offset = _OFFSET.fullmatch(_text(tiff, order, exif.get(_OFFSET_ORIGINAL)).strip())
    if offset is not None:
        sign = 1 if offset.group(1) == "+" else -1
        try:
            when -= sign * dt.timedelta(hours=int(offset.group(2)), minutes=int(offset.group(3)))
        except OverflowError:  # year 1 or 9999 moved out of range
            return None
    digits = "".join(c for c in _text(tiff, order, exif.get(_SUB_SEC_ORIGINAL)) if c.isdigit())
    fraction = int((digits + "000000000")[:9]) if digits else 0
    seconds = int((when - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)).total_seconds())
    # Before 1970 is a camera whose clock was never set, not a time a log can hold.
    return seconds * 1_000_000_000 + fraction if seconds >= 0 else None


def _entries(tiff: bytes, order: str, offset: int) -> dict[int, tuple[int, int, bytes]]:
    """Return a directory's entries: tag -> (type, count, the 4 value-or-offset bytes)."""
    if offset + 2 > len(tiff):
        return {}
    (count,) = struct.unpack_from(order + "H", tiff, offset)
    out = {}
    for i in range(min(count, _MAX_ENTRIES)):
        at = offset + 2 + 12 * i
        if at + 12 > len(tiff):
            break
        tag, kind, n = struct.unpack_from(order + "HHI", tiff, at)
        out[tag] = (kind, n, tiff[at + 8: at + 12])
    return out


def _text(tiff: bytes, order: str, entry: tuple[int, int, bytes] | None) -> str:
    """Return an ASCII entry's text ("" when absent, of another type or out of bounds)."""
    if entry is None or entry[0] != _ASCII:
        return ""
    _, n, value = entry
    if n <= 4:
        data = value[:n]
    else:
        (start,) = struct.unpack_from(order + "I", value)
        if start + n > len(tiff):
            return ""
        data = tiff[start: start + n]
    return data.split(b"\x00", 1)[0].decode("ascii", errors="replace")
