"""Regression tests of issue 11 (input half): every bad input the fuzz harness found, built here.

Each is a skipped and counted frame or chunk, or a one-line :class:`TopologError` naming the file;
never a traceback, a hang or an allocation for a size the bytes cannot hold.
"""

from __future__ import annotations

import logging
import os
import struct
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.writer import CompressionType

from tests.paths import FIXTURES
from tests.recording import hostile as H
from topolog.errors import DecodeError, RecordingError
from topolog.recording import detect_format, open_recording
from topolog.recording.images import (
    MAX_JPEG_PIXELS_PER_BYTE,
    check_header,
    decode_compressed,
    decode_raw,
)
from topolog.recording.quote import quoted


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


def _frames(path: Path, topic: str = H.IMAGE) -> tuple[list[int], object]:
    with open_recording(path) as rec:
        return [f.index for f in rec.frames(topic)], rec.stats


# ------------------------------------------------------------------------------------ decoding
def test_an_empty_compressed_payload_is_a_skipped_frame(tmp_path: Path) -> None:
    with pytest.raises(DecodeError, match="empty"):
        decode_compressed("jpeg", b"")
    msgs = [H.compressed(i) for i in range(6)]
    msgs[2] = H.compressed(2, b"")
    indices, stats = _frames(_write(tmp_path, "empty.mcap", H.build(msgs)))
    assert indices == [0, 1, 3, 4, 5]
    assert stats.frames_skipped == 1  # type: ignore[attr-defined]


def test_yuv422_with_an_odd_width_is_refused() -> None:
    with pytest.raises(DecodeError, match="width must be even"):
        decode_raw("yuv422", 7, 4, 14, False, bytes(14 * 4))
    assert decode_raw("yuv422", 8, 4, 16, False, bytes(16 * 4)).image.shape == (4, 8, 3)


def test_opencv_errors_become_decode_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*_: object) -> None:
        raise cv2.error("OpenCV(4.10) /io/x.cpp:1: error: (-215:Assertion failed) boom in 'f'")

    monkeypatch.setattr(cv2, "imdecode", boom)
    with pytest.raises(DecodeError, match="could not be decoded.*boom"):
        decode_compressed("jpeg", H.jpeg(1))


def test_a_jpeg_header_claiming_more_pixels_than_its_bytes_hold_is_corrupt() -> None:
    lie = H.with_sof_size(H.jpeg(3), 10_000, 10_000)  # a few KB claiming 100 Mpx
    assert len(lie) * MAX_JPEG_PIXELS_PER_BYTE < 10_000 * 10_000
    started = time.perf_counter()
    with pytest.raises(DecodeError, match="more than its .* bytes can hold"):
        decode_compressed("jpeg", lie)
    assert time.perf_counter() - started < 0.1  # refused from the header, nothing decoded


@pytest.mark.parametrize("shape", [(480, 640), (480, 640, 3), (2048, 4096, 3)])
def test_the_most_compressible_real_jpegs_and_pngs_still_decode(shape: tuple[int, ...]) -> None:
    # An all-black frame (lens cap) with optimised Huffman tables is the densest a JPEG gets.
    black = np.zeros(shape, np.uint8)
    for params in ([cv2.IMWRITE_JPEG_OPTIMIZE, 1], [cv2.IMWRITE_JPEG_PROGRESSIVE, 1], []):
        data = cv2.imencode(".jpg", black, [cv2.IMWRITE_JPEG_QUALITY, 5, *params])[1].tobytes()
        assert decode_compressed("jpeg", data).image.shape[:2] == shape[:2]
    png = cv2.imencode(".png", black, [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes()
    assert decode_compressed("png", png).image.shape[:2] == shape[:2]


def test_a_png_header_claiming_more_than_deflate_can_hold_is_corrupt() -> None:
    png = bytearray(cv2.imencode(".png", np.zeros((8, 8), np.uint8))[1].tobytes())
    struct.pack_into(">II", png, 16, 4000, 4000)  # 16 MB of rows from ~70 bytes
    with pytest.raises(DecodeError, match="more than its .* bytes can hold"):
        check_header(bytes(png), "png")
    # 16-bit depth counts twice the bytes of 8-bit: compressedDepth payloads are checked too
    depth = bytearray(cv2.imencode(".png", np.zeros((8, 8), np.uint16))[1].tobytes())
    struct.pack_into(">II", depth, 16, 300, 300)
    with pytest.raises(DecodeError, match="more than its"):
        decode_compressed("16UC1; compressedDepth png", struct.pack("<iff", 0, 0, 0) + depth)


def test_absurd_sof_frames_are_skipped_without_allocating(tmp_path: Path) -> None:
    msgs = [H.compressed(i) for i in range(8)]
    for i in (0, 3, 6):
        msgs[i] = H.compressed(i, H.with_sof_size(H.jpeg(i), 10_000, 10_000))
    path = _write(tmp_path, "sof.mcap", H.build(msgs))
    with open_recording(path) as rec:
        (info,) = rec.streams()
        assert (info.width, info.height) == (64, 48)  # the size of the first plausible frame
        indices = [f.index for f in rec.frames(H.IMAGE)]
        assert indices == [1, 2, 4, 5, 7] and rec.stats.frames_skipped == 3


def test_a_frame_far_larger_than_its_stream_is_corrupt(tmp_path: Path) -> None:
    # A plausible JPEG (its bytes could hold it) of 16x the stream's pixels, among 64x48 frames.
    big = cv2.imencode(".jpg", np.random.default_rng(0).integers(0, 255, (192, 256, 3),
                                                                 dtype=np.uint8))[1].tobytes()
    msgs = [H.compressed(i) for i in range(6)]
    msgs[3] = H.compressed(3, big)
    with open_recording(_write(tmp_path, "big.mcap", H.build(msgs))) as rec:
        assert [f.index for f in rec.frames(H.IMAGE)] == [0, 1, 2, 4, 5]


def test_a_camera_that_changes_resolution_for_good_is_followed(tmp_path: Path) -> None:
    msgs = [H.compressed(i) for i in range(4)]
    msgs += [H.compressed(i, H.jpeg(i, (240, 320))) for i in range(4, 20)]
    with open_recording(_write(tmp_path, "switch.mcap", H.build(msgs))) as rec:
        frames = list(rec.frames(H.IMAGE))
    sizes = [f.image.shape[:2] for f in frames]
    assert sizes[:4] == [(48, 64)] * 4 and sizes[-1] == (240, 320)
    assert len(frames) >= 20 - 8  # a few frames are refused before the new size is adopted


def test_long_or_binary_strings_are_quoted_short() -> None:
    assert quoted("jpeg") == "'jpeg'"
    long = quoted("jpeg" * 5000)
    assert len(long) < 80 and "20000 characters" in long
    binary = quoted("\xff\xfe\x00" * 300)
    assert "binary" in binary and len(binary) < 200
    with pytest.raises(DecodeError) as error:
        decode_raw("rgb8" * 10000, 4, 4, 12, False, bytes(48))
    assert len(str(error.value)) < 120


def test_a_long_format_string_error_stays_short(tmp_path: Path) -> None:
    msgs = [H.compressed(i, fmt="jpeg" * 5000) for i in range(3)]
    with open_recording(_write(tmp_path, "fmt.mcap", H.build(msgs))) as rec:
        (info,) = rec.streams()
        assert not info.supported and len(info.reason) < 120


# ------------------------------------------------------------------------------------ MCAP
def test_a_chunk_cut_short_inside_in_a_log_without_summary_is_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = bytearray(H.build([H.compressed(i) for i in range(30)], summary=False,
                             compression=CompressionType.NONE))
    chunks = [(off, length) for off, op, length in H.records(bytes(data)) if op == 0x06]
    off, _ = chunks[1]
    # Shorten the chunk's records by cutting the last message's length field to overrun the end.
    start, end, usize, crc, clen = struct.unpack_from("<QQQII", data, off + 9)
    body = off + 9 + 32 + clen + 8
    records = bytes(data[body : body + usize])
    pos = 0
    while pos + 9 <= len(records):
        op, length = struct.unpack_from("<BQ", records, pos)
        last = pos
        pos += 9 + length
    struct.pack_into("<Q", data, body + last + 1, usize)  # runs past the end of the chunk
    struct.pack_into("<I", data, off + 9 + 24, 0)  # no CRC (as if recomputed)
    path = _write(tmp_path, "cut_inside.mcap", bytes(data))
    with caplog.at_level(logging.WARNING):
        indices, stats = _frames(path)
    assert 0 < len(indices) < 30 and stats.corrupt_chunks == [off]  # type: ignore[attr-defined]
    assert caplog.text.count(f"corrupt chunk at offset {off}") == 1


def _unchunked(n: int = 10) -> bytes:
    return H.build([H.compressed(i) for i in range(n)], chunked=False, summary=False)


def test_a_channel_record_whose_string_runs_past_it_is_skipped(tmp_path: Path) -> None:
    data = bytearray(_unchunked())
    off, length = H.first(bytes(data), 0x04)  # channel: id u16, schema u16, topic string...
    struct.pack_into("<I", data, off + 9 + 4, 0xFFFFFFFF)  # topic length overruns the record
    with pytest.raises(RecordingError, match="image"):  # no channel left: no image stream
        _frames(_write(tmp_path, "chan.mcap", bytes(data)))


def test_a_schema_record_with_undecodable_text_is_skipped(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = bytearray(_unchunked())
    off, _ = H.first(bytes(data), 0x03)  # schema: id u16, name string
    data[off + 9 + 2 + 4] = 0xFF  # first byte of the name: not UTF-8
    with caplog.at_level(logging.WARNING):
        with open_recording(_write(tmp_path, "schema.mcap", bytes(data))) as rec:
            assert rec.topics() == {H.IMAGE: ""}  # the channel stays; its type is unknown
    assert f"record at offset {off}" in caplog.text


def test_a_message_record_of_length_zero_is_skipped(tmp_path: Path) -> None:
    data = bytearray(_unchunked())
    msgs = [(off, length) for off, op, length in H.records(bytes(data)) if op == 0x05]
    off, length = msgs[-1]
    struct.pack_into("<Q", data, off + 1, 0)
    try:
        indices, _ = _frames(_write(tmp_path, "msg0.mcap", bytes(data)))
    except RecordingError as error:  # pragma: no cover - acceptable, but not what happens
        pytest.fail(str(error))
    assert indices == list(range(9))


@pytest.mark.parametrize("where", ["after_magic", "at_end", "before_the_summary"])
def test_a_gigabyte_of_zeros_is_skipped_fast(tmp_path: Path, where: str) -> None:
    # before_the_summary: a complete log whose footer now points into the zeros (the mcap library
    # walked them 9 bytes at a time)
    data = (H.build([H.compressed(i) for i in range(10)]) if where == "before_the_summary"
            else _unchunked())
    path = tmp_path / f"zeros_{where}.mcap"
    zeros = 1 << 30
    with open(path, "wb") as f:
        if where in ("after_magic", "before_the_summary"):
            f.write(data[:8])
            f.truncate(8 + zeros)  # sparse: a GiB of zeros without writing it
            f.seek(8 + zeros)
            f.write(data[8:])
        else:
            f.write(data)
            f.truncate(len(data) + zeros)
    started = time.perf_counter()
    indices, stats = _frames(path)
    assert time.perf_counter() - started < 30
    assert indices == list(range(10))  # every record before and after the zeros


def test_a_summary_whose_crc_fails_is_not_trusted(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    data = bytearray(H.build([H.compressed(i) for i in range(10)]))
    off, _ = H.first(bytes(data), 0x0B)  # statistics, in the summary section
    struct.pack_into("<Q", data, off + 9, 10**12)  # message count: a lie the CRC catches
    with caplog.at_level(logging.WARNING):
        indices, _ = _frames(_write(tmp_path, "crc.mcap", bytes(data)))
    assert indices == list(range(10)) and "summary CRC mismatch" in caplog.text


def test_a_fifo_is_refused_without_opening_it(tmp_path: Path) -> None:
    fifo = tmp_path / "log.mcap"
    os.mkfifo(fifo)
    with pytest.raises(RecordingError, match="FIFO"):
        detect_format(fifo)
    with pytest.raises(RecordingError, match="not a regular file"):
        open_recording(fifo)


def test_a_ros1_bag_named_mcap_is_read_as_a_bag(tmp_path: Path) -> None:
    bag = _write(tmp_path, "spot.mcap", (FIXTURES / "real" / "ctu" / "raw.bag").read_bytes())
    assert detect_format(bag) == "ros1bag"
    with open_recording(bag) as rec:
        assert rec.format == "ros1bag"
        assert "/spot/camera/hand_color/image" in rec.topics()


# ------------------------------------------------------------------------------------ streams
def test_per_frame_warnings_collapse_into_one_counted_line(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    msgs = [H.compressed(i, H.jpeg(i)[: 300]) for i in range(41)] + [H.compressed(41)]
    with caplog.at_level(logging.WARNING):
        indices, stats = _frames(_write(tmp_path, "cut.mcap", H.build(msgs)))
    assert indices == [41] and stats.frames_skipped == 41  # type: ignore[attr-defined]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2, lines
    assert "skipping frame 0" in lines[0]
    assert f"... 40 more frames of {H.IMAGE} skipped as corrupt" in lines[1]


def test_a_frame_in_another_encoding_is_a_corrupt_frame_not_a_dead_stream(tmp_path: Path) -> None:
    msgs = [H.compressed(i) for i in range(5)]
    msgs[2] = H.compressed(2, fmt="jpeg" * 5000)
    indices, stats = _frames(_write(tmp_path, "fmt2.mcap", H.build(msgs)))
    assert indices == [0, 1, 3, 4] and stats.frames_skipped == 1  # type: ignore[attr-defined]


def test_a_stream_whose_messages_cannot_be_read_is_unknown_not_a_camera(tmp_path: Path) -> None:
    # Every chunk corrupt: nothing says what /cam/depth/image holds, so it is no camera (and no
    # depth), whatever its name says.
    from topolog.recording import select_cameras

    msgs = [m for i in range(10) for m in (H.compressed(i), H.depth16(i))]
    data = bytearray(H.build(msgs, compression=CompressionType.NONE))
    for off, op, length in H.records(bytes(data)):
        if op == 0x06:
            data[off + 9 + 40 + 12 : off + 9 + length] = bytes(length - 40 - 12)  # records zeroed
    path = _write(tmp_path, "dead.mcap", bytes(data))
    with open_recording(path) as rec:
        streams = {s.topic: s for s in rec.streams()}
        assert not streams[H.DEPTH].supported and not streams[H.DEPTH].is_depth
        assert "could be read" in streams[H.DEPTH].reason
        with pytest.raises(RecordingError, match="no image stream topolog can decode"):
            select_cameras(rec.streams(), [], path)


def test_a_depth_stream_reads_on_its_own(tmp_path: Path) -> None:
    from topolog.recording import select_cameras
    from topolog.recording.images import DEPTH_IMAGE_RANGE_M, depth_image

    path = _write(tmp_path, "tof.mcap", H.build([H.depth16(i) for i in range(6)]))
    with open_recording(path) as rec:
        (info,) = rec.streams()
        assert info.is_depth and select_cameras(rec.streams(), [], path) == [info]
        frames = list(rec.frames(H.DEPTH))
        with pytest.raises(RecordingError, match="carries its own depth"):
            list(rec.frames(H.DEPTH, depth="/other"))
    assert [f.index for f in frames] == list(range(6))
    f = frames[0]
    assert f.depth is not None and f.depth.dtype == np.float32 and f.image.dtype == np.uint8
    np.testing.assert_array_equal(f.image, depth_image(f.depth))
    assert f.image[0, 0] == 0 and np.isnan(f.depth[0, 0])  # invalid depth is black
    near = np.nanargmin(f.depth[10])
    assert f.image[10, near] > 180 and DEPTH_IMAGE_RANGE_M == 8.0  # near is bright


def test_a_paired_depth_stream_is_not_a_camera_of_its_own(tmp_path: Path) -> None:
    from topolog.recording import select_cameras

    msgs = [m for i in range(4) for m in (H.compressed(i, topic="/cam/color/image/compressed"),
                                          H.depth16(i))]
    path = _write(tmp_path, "rgbd.mcap", H.build(msgs))
    with open_recording(path) as rec:
        chosen = select_cameras(rec.streams(), [], path)
        assert [s.topic for s in chosen] == ["/cam/color/image/compressed"]
        assert chosen[0].depth_topic == H.DEPTH
        # named on purpose, the depth stream is read on its own
        assert [s.topic for s in select_cameras(rec.streams(), [H.DEPTH], path)] == [H.DEPTH]


def test_the_spot_depth_only_bag_reads_as_a_camera() -> None:
    from topolog.recording import select_cameras

    bag = FIXTURES / "real" / "ctu" / "compressedDepth.bag"
    with open_recording(bag) as rec:
        (info,) = select_cameras(rec.streams(), [], bag)
        (frame,) = rec.frames(info.topic)
    assert info.is_depth and frame.depth is not None
    assert frame.image.shape == frame.depth.shape == (240, 424)


def test_a_chunk_index_giving_a_chunk_no_length_skips_that_chunk(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # (fuzz seed 4, case 238: chunk_length 0 in the summary was an IndexError traceback)
    data = bytearray(H.build([H.compressed(i) for i in range(10)]))
    chunks = [off for off, op, _ in H.records(bytes(data)) if op == 0x06]
    assert len(chunks) >= 3
    off, _ = H.first(bytes(data), 0x08)  # the first chunk index, in the summary section
    struct.pack_into("<Q", data, off + 9 + 24, 0)  # its chunk_length
    struct.pack_into("<I", data, len(data) - 8 - 4, 0)  # summary CRC 0: "not computed"
    with caplog.at_level(logging.WARNING):
        indices, stats = _frames(_write(tmp_path, "zero-length.mcap", bytes(data)))
    # the other chunks' frames are read; that chunk is skipped and said so, or found by a scan
    assert indices and set(indices) <= set(range(10))
    assert len(indices) == 10 or stats.corrupt_chunks  # type: ignore[attr-defined]
    assert "Traceback" not in caplog.text


# ----------------------------------------------------------------- times that int64 cannot hold
_PAST_2262 = 2**64 - 1  # MCAP log times are uint64; topolog holds times as int64 ns


def _with_one_message_past_2262(tmp_path: Path, topic: str, nth: int = 100,
                                every: bool = False) -> Path:
    """office_pano with the ``nth`` message of ``topic`` (or ``every`` one) at 2**64 - 1 - k."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    out = tmp_path / f"{topic.strip('/').replace('/', '_')}.mcap"
    with open(FIXTURES / "office_pano.mcap", "rb") as f, open(out, "wb") as g:
        writer = Writer(g)
        writer.start()
        schemas: dict[int, int] = {}
        channels: dict[int, int] = {}
        seen = 0
        for schema, channel, message in make_reader(f).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding,
                                                            schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id])
            log_time = message.log_time
            if channel.topic == topic:
                seen += 1
                if every:
                    log_time = _PAST_2262 - 10**9 * (300 - seen)  # in order, 1 s apart
                elif seen == nth:
                    log_time = _PAST_2262
            writer.add_message(channels[channel.id], log_time, message.data, message.publish_time)
        writer.finish()
    return out


def test_a_frame_past_the_year_2262_is_a_skipped_frame(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from topolog.annotate.job import annotate_log
    from topolog.pipeline import RunSpec

    path = _with_one_message_past_2262(tmp_path, "/camera/image/compressed")
    with caplog.at_level(logging.WARNING):
        indices, stats = _frames(path, "/camera/image/compressed")
    assert len(indices) == 209 and stats.frames_skipped == 1  # type: ignore[attr-defined]
    assert stats.frames_out_of_time == 1  # type: ignore[attr-defined]
    assert "past the year 2262" in caplog.text
    # the whole run goes through and appends (it raised OverflowError, a traceback, before)
    result = annotate_log(path, RunSpec(method="place"), progress=False)
    assert result.streams[0].n_frames == 209


def test_a_camera_whose_every_frame_is_past_2262_says_so_not_corrupt(tmp_path: Path) -> None:
    # (it said "none of its frames could be decoded (210 skipped as corrupt)" of valid JPEGs)
    from typer.testing import CliRunner

    from topolog.cli import app

    path = _with_one_message_past_2262(tmp_path, "/camera/image/compressed", every=True)
    result = CliRunner().invoke(app, ["annotate", str(path), "--no-progress", "-o",
                                      str(tmp_path / "out.mcap"), "--method", "gist"])
    assert result.exit_code == 2, result.output
    last = result.output.strip().splitlines()[-1]
    assert "none of its 210 frames has a log time topolog can hold" in last, last
    assert "corrupt" not in last and not (tmp_path / "out.mcap").exists()


@pytest.mark.parametrize("topic", ["/ground_truth/place", "/odom", "/tf", "/camera/depth"])
def test_other_messages_past_the_year_2262_are_left_out(tmp_path: Path, topic: str) -> None:
    from topolog.evaluation.logs import truth_from_channel
    from topolog.recording.poses import read_poses

    path = _with_one_message_past_2262(tmp_path, topic)
    with open_recording(path) as rec:
        truth = truth_from_channel(rec)
        track = read_poses(rec)
    rows = truth.places + truth.transitions
    assert rows and max(r.end for r in rows) < 2**63  # the label past 2262 left out, not fatal
    assert track is not None and len(track) > 100


def test_a_header_stamp_that_int64_cannot_hold_is_no_stamp() -> None:
    import json

    from topolog.recording import wire

    def stamp(sec: object) -> int:
        text = json.dumps({"timestamp": {"sec": sec, "nsec": 0}, "format": "jpeg", "data": ""})
        return wire.safe_call(wire._PARSERS[("json", wire.COMPRESSED)], memoryview(text.encode()),
                              "image").stamp

    assert stamp(1_700_000_000) == 1_700_000_000 * 10**9
    assert stamp(10**12) == -1 and stamp(-(10**12)) == -1 and stamp(10**30) == -1
    # a pose's header stamp too: the log time stands for it (0 means "no stamp" there)
    from topolog.recording.poses import _ns

    assert _ns({"sec": 10**30, "nsec": 0}) == 0 and _ns({"sec": float("inf")}) == 0
    assert _ns({"sec": 1_700_000_000, "nanosec": 5}) == 1_700_000_000 * 10**9 + 5


# ------------------------------------------------------- a chunk that claims more than it holds
def _claiming(tmp_path: Path, delta: int, compression: CompressionType, *, crc: bool = True,
              summary: bool = True) -> Path:
    """20 frames whose first chunk claims ``delta`` more uncompressed bytes than it holds."""
    data = bytearray(H.build([H.compressed(i) for i in range(20)], compression=compression,
                             summary=summary))
    at = H.first(bytes(data), 0x06)[0] + 9 + 16  # the chunk's uncompressed_size, then its CRC
    (size,) = struct.unpack_from("<Q", data, at)
    struct.pack_into("<Q", data, at, size + delta)
    if not crc:
        struct.pack_into("<I", data, at + 8, 0)
    return _write(tmp_path, f"claims{delta:+d}.mcap", bytes(data))


@pytest.mark.parametrize("compression", [CompressionType.ZSTD, CompressionType.LZ4])
@pytest.mark.parametrize("crc", [True, False])
def test_a_chunk_claiming_more_bytes_than_its_records_is_read(
    tmp_path: Path, compression: CompressionType, crc: bool
) -> None:
    # @mcap/core (Foxglove's reader) decompresses into the claimed size and reads these; a
    # claim smaller than the records fails there, and is a skipped chunk here
    indices, stats = _frames(_claiming(tmp_path, 1, compression, crc=crc))
    assert indices == list(range(20)) and stats.frames_skipped == 0  # type: ignore[attr-defined]
    indices, stats = _frames(_claiming(tmp_path, -1, compression, crc=crc))
    assert 0 < len(indices) < 20 and stats.corrupt_chunks  # type: ignore[attr-defined]


def test_a_copy_keeps_a_chunk_claiming_more_bytes_than_its_records(tmp_path: Path) -> None:
    # no summary: the --output copy rewrites the records into new chunks (fuzz seed 18, case 143
    # lost this chunk's messages)
    from mcap.reader import make_reader

    from topolog.annotate.job import annotate_log
    from topolog.pipeline import RunSpec

    path = _claiming(tmp_path, 1, CompressionType.ZSTD, summary=False)
    out = tmp_path / "copy.mcap"
    annotate_log(path, RunSpec(method="gist"), output=out, progress=False)
    with open(out, "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert topics.count(H.IMAGE) == 20


def test_a_rosbag2_message_before_1970_is_left_out(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # rosbag2 times are int64: a negative one made the MCAP writer raise struct.error (uint64)
    import shutil
    import sqlite3

    from mcap.reader import make_reader

    from topolog.annotate.job import annotate_log
    from topolog.pipeline import RunSpec

    bag = tmp_path / "office_rosbag2"
    shutil.copytree(FIXTURES / "office_rosbag2", bag)
    (before,) = annotate_log(bag, RunSpec(method="place"), output=tmp_path / "before.mcap",
                             progress=False).streams
    with sqlite3.connect(bag / "office_rosbag2.db3") as db:
        topics = dict(db.execute("select name, id from topics").fetchall())
        for topic, at in (("/camera/image", -5), ("/odom", -7)):
            (row,) = db.execute("select id from messages where topic_id = ? order by timestamp "
                                "limit 1 offset 10", (topics[topic],)).fetchone()
            db.execute("update messages set timestamp = ? where id = ?", (at, row))
    with caplog.at_level(logging.WARNING):
        result = annotate_log(bag, RunSpec(method="place"), progress=False)
    assert "before 1970" in caplog.text
    (stream,) = result.streams
    assert stream.n_frames == before.n_frames - 1  # the frame before 1970, skipped and counted
    with open(result.output, "rb") as f:
        assert all(m.log_time >= 0 for _, _, m in make_reader(f).iter_messages())
