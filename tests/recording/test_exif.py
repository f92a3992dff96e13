"""EXIF photo times (``topolog import --times exif``): read exactly, and never trusted."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.recording import open_recording
from topolog.recording.exif import photo_time_ns
from topolog.recording.importer import import_folder

NS = 1_000_000_000
#: 2024-05-17 08:30:15 UTC
T = 1_715_934_615


def _tiff(order: str, entries0: list[tuple[int, int, bytes]],
          exif: list[tuple[int, int, bytes]] | None) -> bytes:
    """Build a TIFF structure: IFD0 (plus a pointer to an Exif IFD), ASCII values after both."""
    directories = [entries0 + ([(0x8769, 4, b"")] if exif is not None else [])]
    if exif is not None:
        directories.append(exif)
    size = [2 + 12 * len(d) + 4 for d in directories]
    ifd_at = [8, 8 + size[0]]
    data_at = 8 + sum(size)
    blobs = b""
    out = bytearray(b"II" if order == "<" else b"MM") + struct.pack(order + "HI", 42, 8)
    for entries in directories:
        out += struct.pack(order + "H", len(entries))
        for tag, kind, value in entries:
            if tag == 0x8769:
                out += struct.pack(order + "HHII", tag, 4, 1, ifd_at[1])
            elif len(value) <= 4:
                out += struct.pack(order + "HHI", tag, kind, len(value)) + value.ljust(4, b"\0")
            else:
                out += struct.pack(order + "HHII", tag, kind, len(value), data_at + len(blobs))
                blobs += value
        out += struct.pack(order + "I", 0)
    return bytes(out) + blobs


def _jpeg(tiff: bytes | None, seed: int = 0) -> bytes:
    """Build a real JPEG, with an Exif APP1 segment after its JFIF one when ``tiff`` is given."""
    image = np.random.default_rng(seed).integers(0, 256, (16, 24, 3), dtype=np.uint8)
    jpeg = cv2.imencode(".jpg", image)[1].tobytes()
    if tiff is None:
        return jpeg
    app1 = b"Exif\x00\x00" + tiff
    return jpeg[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + jpeg[2:]


def _ascii(text: str) -> bytes:
    return text.encode() + b"\x00"


@pytest.mark.parametrize("order", ["<", ">"])
def test_date_time_original_with_its_fraction_and_offset(tmp_path: Path, order: str) -> None:
    exif = [(0x9003, 2, _ascii("2024:05:17 10:30:15")), (0x9291, 2, _ascii("25")),
            (0x9011, 2, _ascii("+02:00"))]
    path = tmp_path / "p.jpg"
    path.write_bytes(_jpeg(_tiff(order, [(0x0132, 2, _ascii("2030:01:01 00:00:00"))], exif)))
    assert photo_time_ns(path) == T * NS + 250_000_000


def test_without_an_exif_directory_the_file_time_stands_in_and_no_time_is_none(
        tmp_path: Path) -> None:
    path = tmp_path / "p.jpg"
    path.write_bytes(_jpeg(_tiff("<", [(0x0132, 2, _ascii("2024:05:17 08:30:15"))], None)))
    assert photo_time_ns(path) == T * NS
    for data in [_jpeg(None),  # no APP1
                 _jpeg(_tiff("<", [(0x0132, 2, _ascii("0000:00:00 00:00:00"))], None)),
                 _jpeg(_tiff("<", [(0x0132, 3, b"\x01\x00")], None)),  # not ASCII
                 b"\x89PNG\r\n\x1a\n", b""]:
        path.write_bytes(data)
        assert photo_time_ns(path) is None
    assert photo_time_ns(tmp_path / "missing.jpg") is None
    # a clock never set (before 1970), or an offset that leaves the calendar: no time
    for stamp, offset in [("1969:12:31 23:59:59", None), ("1970:01:01 00:00:00", "+01:00"),
                          ("9999:12:31 23:59:59", "-01:00"), ("0001:01:01 00:00:00", "+01:00")]:
        exif = [(0x9003, 2, _ascii(stamp))] + ([(0x9011, 2, _ascii(offset))] if offset else [])
        path.write_bytes(_jpeg(_tiff("<", [], exif)))
        assert photo_time_ns(path) is None, stamp


def _time_of(data: bytes) -> int | None:
    """Return :func:`photo_time_ns` of a file holding ``data``."""
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".jpg") as handle:
        handle.write(data)
        handle.flush()
        return photo_time_ns(Path(handle.name))


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 400), st.integers(0, 255), st.binary(max_size=8))
def test_a_damaged_exif_segment_gives_a_time_or_none_never_an_exception(
        at: int, value: int, junk: bytes) -> None:
    exif = [(0x9003, 2, _ascii("2024:05:17 10:30:15")), (0x9291, 2, _ascii("123456789012"))]
    data = bytearray(_jpeg(_tiff(">", [], exif)))
    if at < len(data):
        data[at] = value
    data[at:at] = junk
    result = _time_of(bytes(data))
    assert result is None or isinstance(result, int)


def test_a_photo_stream_imports_at_its_exif_times_gaps_included(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """One photo each ~30 s, a lunch break of an hour, and one photo without EXIF left out."""
    folder = tmp_path / "photos"
    folder.mkdir()
    offsets = [0, 31, 59, 92, 3692, 3721]
    for i, seconds in enumerate(offsets):
        hour, rest = divmod(8 * 3600 + 30 * 60 + 15 + seconds, 3600)
        stamp = f"2024:05:17 {hour:02d}:{rest // 60:02d}:{rest % 60:02d}"
        tiff = _tiff("<", [], [(0x9003, 2, _ascii(stamp))])
        (folder / f"IMG_{i:04d}.JPG").write_bytes(_jpeg(tiff, seed=i))
    (folder / "IMG_0099.jpg").write_bytes(_jpeg(None, seed=99))
    out = tmp_path / "day.mcap"
    result = import_folder(folder, out, times="exif", compressed=True, image_glob="IMG_*")
    assert result.frames == 6
    assert "1 of 7 frames have no time and are left out" in caplog.text
    with open_recording(out) as rec:
        times = [f.log_time for f in rec.frames("/camera/image/compressed")]
    assert times == [(T + s) * NS for s in offsets]


@pytest.mark.parametrize("compressed", [False, True])
def test_a_turned_photo_imports_upright_raw_or_compressed(tmp_path: Path, compressed: bool) -> None:
    """EXIF orientation 6 (turn 90 degrees clockwise): both imports give the decoder's frame."""
    folder = tmp_path / "photos"
    folder.mkdir()
    tiff = _tiff("<", [(0x0112, 3, struct.pack("<H", 6))],
                 [(0x9003, 2, _ascii("2024:05:17 08:30:15"))])
    data = _jpeg(tiff)
    (folder / "IMG_0001.jpg").write_bytes(data)
    upright = cv2.cvtColor(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR),
                           cv2.COLOR_BGR2RGB)
    assert upright.shape == (24, 16, 3)  # stored 24 wide, 16 high
    out = tmp_path / "o.mcap"
    import_folder(folder, out, times="exif", compressed=compressed)
    with open_recording(out) as rec:
        (frame,) = list(rec.frames(next(s.topic for s in rec.streams())))
    np.testing.assert_array_equal(frame.image, upright)
