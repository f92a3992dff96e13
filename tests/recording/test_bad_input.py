"""Damaged and hostile inputs: cut and flipped bytes of real files, absurd headers, corrupt JPEGs.

Every failure must be a one-line :class:`TopologError` naming the file, or a skipped-and-counted
frame / chunk; never another exception.
"""

from __future__ import annotations

import logging
import shutil
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType

from tests.paths import FIXTURES
from tests.recording import writers as W
from topolog.errors import DecodeError, RecordingError, TopologError
from topolog.recording import open_recording

CTU = FIXTURES / "real" / "ctu"
T0 = 1_600_000_000_000_000_000
DT = 50_000_000
TOPIC = "/cam/image/compressed"


def _jpeg(i: int) -> bytes:
    img = np.full((32, 48, 3), (i * 7) % 256, np.uint8)
    cv2.putText(img, str(i), (4, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (255, 0, 0), 2)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    return buf.tobytes()


def _log(path: Path, n: int = 40, bad: dict[int, W.Msg] | None = None,
         compression: CompressionType = CompressionType.ZSTD) -> Path:
    """Write an MCAP of ``n`` JPEG frames in small chunks (several frames per chunk)."""
    msgs = [W.compressed_msg(TOPIC, T0 + i * DT, "jpeg", _jpeg(i)) for i in range(n)]
    for i, msg in (bad or {}).items():
        msgs[i] = msg
    return W.write_ros2_mcap(path, msgs, chunk_size=4096, compression=compression)


def _read(path: Path) -> tuple[list[int], object]:
    with open_recording(path) as rec:
        indices = [f.index for f in rec.frames(TOPIC)]
        return indices, rec.stats


def test_truncated_mcap_reads_up_to_the_last_complete_record(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    full = _log(tmp_path / "full.mcap")
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    with caplog.at_level(logging.WARNING):
        indices, stats = _read(cut)
    assert stats.truncated  # type: ignore[attr-defined]
    assert "truncated" in caplog.text
    assert 0 < len(indices) < 40
    assert indices == list(range(len(indices)))  # every complete frame, in order, none invented


def _chunk_offsets(path: Path) -> list[tuple[int, int]]:
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


@pytest.mark.parametrize(("compression", "why"), [
    (CompressionType.NONE, "CRC mismatch"),
    (CompressionType.ZSTD, "does not decompress"),
    (CompressionType.LZ4, "CRC mismatch"),  # a flipped lz4 literal decompresses: CRC catches it
])
def test_corrupt_chunk_is_skipped_with_its_offset(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                  compression: CompressionType, why: str) -> None:
    path = _log(tmp_path / "crc.mcap", compression=compression)
    chunks = _chunk_offsets(path)
    assert len(chunks) >= 3
    offset, length = chunks[1]
    data = bytearray(path.read_bytes())
    data[offset + length - 10] ^= 0xFF  # inside the compressed records of the second chunk
    path.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING):
        indices, stats = _read(path)
    assert stats.corrupt_chunks == [offset]  # type: ignore[attr-defined]
    assert f"offset {offset}" in caplog.text and why in caplog.text
    lost = 40 - len(indices)
    assert lost > 0
    # the lost frames are a gap: later frames keep the index of their message in the log
    assert indices[0] == 0 and indices[-1] == 39
    assert stats.frames_skipped == lost  # type: ignore[attr-defined]
    gap = sorted(set(range(40)) - set(indices))
    assert gap == list(range(gap[0], gap[0] + lost))  # one contiguous run: the chunk


def test_corrupt_jpeg_is_skipped_and_counted(tmp_path: Path) -> None:
    broken = _jpeg(5)
    broken = broken[:200] + bytes(len(broken) - 200)  # header intact, entropy data zeroed/cut
    junk = W.compressed_msg(TOPIC, T0 + 5 * DT, "jpeg", b"\xff\xd8\xff\xe0garbage")
    path = _log(tmp_path / "jpeg.mcap", bad={5: junk, 9: W.compressed_msg(
        TOPIC, T0 + 9 * DT, "jpeg", broken[:150])})
    indices, stats = _read(path)
    assert 5 not in indices and 9 not in indices
    assert len(indices) == 38
    assert stats.frames_skipped == 2  # type: ignore[attr-defined]
    assert stats.frames_decoded == 38  # type: ignore[attr-defined]


@pytest.mark.parametrize(("width", "height", "size"), [
    (100_000, 100_000, 64),     # 10^10 pixels: above the cap
    (640, 480, 1000),           # data far shorter than height * step
])
def test_absurd_image_header_is_refused_before_allocating(tmp_path: Path, width: int,
                                                          height: int, size: int) -> None:
    good = np.zeros((4, 4, 3), np.uint8)
    msgs = [W.raw_msg("/cam/image_raw", T0 + i * DT, "rgb8", good) for i in range(3)]
    msgs[1].fields.update(width=width, height=height, step=width * 3, data=bytes(size))
    path = W.write_ros2_mcap(tmp_path / "absurd.mcap", msgs)
    with open_recording(path) as rec:
        assert [f.index for f in rec.frames("/cam/image_raw")] == [0, 2]
        assert rec.stats.frames_skipped == 1


def test_unsupported_encoding_is_reported_and_named(tmp_path: Path) -> None:
    msgs = [W.raw_msg("/cam/image_raw", T0, "64FC1", np.zeros((4, 4), np.float64))]
    path = W.write_ros2_mcap(tmp_path / "enc.mcap", msgs)
    with open_recording(path) as rec:
        (stream,) = rec.streams()
        assert not stream.supported and "64FC1" in stream.reason
        with pytest.raises(DecodeError, match=r"/cam/image_raw.*64FC1"):
            list(rec.frames("/cam/image_raw"))


def test_empty_and_foreign_files_fail_with_the_file_named(tmp_path: Path) -> None:
    cases = {"empty.bag": b"", "empty.mcap": b"", "text.mcap": b"hello world\n" * 10,
             "header-only.mcap": b"\x89MCAP0\r\n"}
    for name, content in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(RecordingError) as info:
            with open_recording(path) as rec:
                list(rec.frames(TOPIC))
        assert str(path) in str(info.value)
        assert "\n" not in str(info.value)
    with pytest.raises(RecordingError, match="no such file"):
        open_recording(tmp_path / "missing.mcap")


def test_a_folder_of_images_is_pointed_to_topolog_import(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    frames.mkdir()
    (frames / "notes.txt").write_text("no frame")
    with pytest.raises(RecordingError, match="not a rosbag2 bag"):
        open_recording(frames)
    (frames / "frame-000000.color.JPG").write_bytes(b"\xff\xd8")
    with pytest.raises(RecordingError, match=r"is a folder of image files, not a log; turn it "
                       r"into one with 'topolog import .*frames OUT.mcap --rate HZ'"):
        open_recording(frames)


def test_log_without_images_says_so(tmp_path: Path) -> None:
    msgs = [W.Msg("/chatter", T0, "string", {"data": "hi"})]
    path = W.write_ros2_mcap(tmp_path / "strings.mcap", msgs)
    with open_recording(path) as rec:
        assert rec.streams() == []
        with pytest.raises(RecordingError, match="image topics: none"):
            list(rec.frames("/cam"))


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9])
def test_truncated_real_bag_is_refused_at_open_naming_the_file(
    tmp_path: Path, fraction: float
) -> None:
    # A ROS 1 bag keeps its index (connections, chunk infos) at the end: cut anywhere, the index is
    # gone and the bag cannot be read at all. That is a one-line RecordingError naming the file,
    # raised by open_recording itself (not later, half-way through the frames). Converting a
    # damaged bag is refused the same way (test_convert).
    data = (CTU / "raw.bag").read_bytes()
    cut = tmp_path / f"cut{fraction}.bag"
    cut.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(RecordingError, match="cannot read this bag") as error:
        open_recording(cut)
    assert str(cut) in str(error.value) and "\n" not in str(error.value)
    assert "rosbag reindex" in str(error.value) and "('" not in str(error.value)


def test_damaged_rosbag2_database_is_read_up_to_the_damage(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # One flipped byte on a leaf page of the bundled rosbag2's messages table: sqlite says
    # "database disk image is malformed" when the messages are read. Listing the streams reads
    # each topic's times, which escaped as a traceback (apsw.CorruptError); it now ends at the
    # damage with a warning, as reading the frames does.
    bag = tmp_path / "office_rosbag2"
    shutil.copytree(FIXTURES / "office_rosbag2", bag)
    db = bag / "office_rosbag2.db3"
    data = bytearray(db.read_bytes())
    data[733595] ^= 0xFF
    db.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING), open_recording(bag) as rec:
        topics = {s.topic for s in rec.streams()}
    assert "/camera/image" in topics
    assert any("stopped reading at a damaged part of the bag (database disk image is malformed)"
               in r.getMessage() and str(bag) in r.getMessage() for r in caplog.records)


def test_a_bag_rosbags_cannot_parse_says_what_in_one_line(tmp_path: Path) -> None:
    # rosbags' error spans many lines ("Could not parse:" and the whole definition): the line
    # says what could not be parsed, and a rosbag2 bag stored as MCAP how to read its file.
    bag = tmp_path / "services"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 8}\n")
    (bag / "services.mcap").write_bytes(b"")
    from topolog.recording.rosbag import _reader_error

    error = _reader_error(bag, ValueError("Could not parse:\n'MSG: pkg/srv/Thing_Event\\nbool b"
                                          "\\n'\n296\n---\nbool b\n"))
    text = str(error)
    assert "\n" not in text and str(bag) in text
    assert "cannot read this bag: Could not parse: MSG: pkg/srv/Thing_Event (" in text
    assert f"topolog annotate {bag / 'services.mcap'} --output OUT.mcap" in text


@pytest.fixture(scope="module")
def small_log(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return _log(tmp_path_factory.mktemp("fuzz") / "small.mcap", n=12).read_bytes()


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_flipped_bytes_never_escape_as_other_errors(small_log: bytes, tmp_path: Path,
                                                    data: st.DataObject) -> None:
    buf = bytearray(small_log)
    for _ in range(data.draw(st.integers(1, 4))):
        pos = data.draw(st.integers(0, len(buf) - 1))
        buf[pos] ^= data.draw(st.integers(1, 255))
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bytes(buf))
    # Either the damage is read past (frames are decoded images) or it is a one-line TopologError
    # naming the file; any other exception escapes and fails the test.
    try:
        with open_recording(path) as rec:
            for s in rec.streams():
                if s.supported and not s.is_depth:
                    frames = list(rec.frames(s.topic))
                    assert all(f.image.dtype == np.uint8 for f in frames)
    except TopologError as error:
        assert str(path) in str(error) and "\n" not in str(error), str(error)


def test_cut_anywhere_reads_the_complete_frames_or_fails_naming_the_file(
    small_log: bytes, tmp_path: Path
) -> None:
    path = tmp_path / "cut.mcap"
    counts = []
    for end in range(0, len(small_log), max(1, len(small_log) // 60)):
        path.write_bytes(small_log[:end])
        try:
            with open_recording(path) as rec:
                indices = [f.index for f in rec.frames(TOPIC)] if rec.streams() else []
        except TopologError as error:
            assert str(path) in str(error) and "\n" not in str(error), str(error)
            continue
        assert indices == list(range(len(indices)))  # the complete frames, in order, none invented
        counts.append(len(indices))
    # A longer cut never reads fewer frames, and the data section ends before the summary: the last
    # cuts read all 12 frames.
    assert counts == sorted(counts) and counts[-1] == 12
    assert len(counts) >= 55  # only a cut inside the first record header fails outright


def test_compressed_depth_header_is_checked() -> None:
    from topolog.recording.images import decode_compressed

    with pytest.raises(DecodeError, match="12-byte header"):
        decode_compressed("16UC1; compressedDepth png", b"\x00" * 5)
    rvl = struct.pack("<iff", 2, 0.0, 0.0) + b"\x00" * 20
    with pytest.raises(DecodeError, match="RVL"):
        decode_compressed("16UC1; compressedDepth rvl", rvl)


def test_a_damaged_chunk_of_a_ros1_bag_is_skipped_and_the_rest_read(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # One chunk that does not decompress ended the read, and the conversion refused the bag:
    # the chunks after it were lost with it.
    from rosbags.highlevel import AnyReader

    from topolog.recording.convert import to_mcap

    with AnyReader([FIXTURES / "office_ros1.bag"]) as reader:
        chunks = list(reader.readers[0].chunk_infos)  # (close() empties them)
        header = reader.readers[0].chunks[chunks[1].pos]
        total = sum(1 for _ in reader.messages())
    assert len(chunks) >= 3
    bag = tmp_path / "run.bag"
    data = bytearray((FIXTURES / "office_ros1.bag").read_bytes())
    for at in range(header.datapos + 100, header.datapos + header.datasize - 100, 997):
        data[at] ^= 0x5A  # (lz4: the chunk no longer decompresses)
    bag.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING), open_recording(bag) as rec:
        (stream,) = [s for s in rec.streams() if not s.is_depth]
        frames = list(rec.frames(stream.topic, depth=None))
        stats = rec.stats
    assert stats.corrupt_chunks == [chunks[1].pos] and not stats.truncated
    assert 0 < len(frames) < stream.message_count
    assert any(f.log_time > chunks[1].end_time for f in frames)  # read on after the damage
    assert any(f"skipped the damaged chunk at byte {chunks[1].pos}" in r.getMessage()
               for r in caplog.records)
    to_mcap(bag, tmp_path / "copy.mcap")  # the copy holds the rest
    with open(tmp_path / "copy.mcap", "rb") as f:
        copied = sum(1 for _ in make_reader(f).iter_messages())
    assert 0 < copied < total


@pytest.mark.parametrize(("md5", "definition", "why"), [
    ("*", "string data", "digest \\* disagrees"),  # topic_tools' relays record '*'
    ("0123456789abcdef0123456789abcdef", "string data", "disagrees with its definition"),
    ("992ce8a1687cec8c8bd883ec73ca41d1", "strin data\nMSG: broken", "does not parse"),
])
def test_a_topic_whose_type_fails_does_not_make_the_bag_unreadable(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, md5: str, definition: str, why: str
) -> None:
    # rosbags refused the whole bag for one connection whose type it could not register;
    # topolog parses images itself, so only that topic is left undecoded.
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    Compressed = store.types["sensor_msgs/msg/CompressedImage"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    bag = tmp_path / "run.bag"
    with Writer(bag) as writer:
        camera = writer.add_connection(TOPIC, Compressed.__msgtype__, typestore=store)
        diag = writer.add_connection("/diag", "std_msgs/msg/String", msgdef=definition,
                                     md5sum=md5)
        for i in range(12):
            t = T0 + i * DT
            msg = Compressed(header=Header(seq=i, stamp=Time(sec=t // 10**9, nanosec=t % 10**9),
                                           frame_id="cam"), format="jpeg",
                             data=np.frombuffer(_jpeg(i), np.uint8))
            writer.write(camera, t, store.serialize_ros1(msg, Compressed.__msgtype__))
            writer.write(diag, t, b"\x02\x00\x00\x00ok")
    with caplog.at_level(logging.WARNING), open_recording(bag) as rec:
        assert len(list(rec.frames(TOPIC))) == 12
        with pytest.raises(DecodeError, match=f"/diag: cannot decode std_msgs/msg/String: .*{why}"):
            list(rec.messages("/diag"))
    assert any("/diag (std_msgs/msg/String)" in r.getMessage() and "read as bytes only"
               in r.getMessage() for r in caplog.records)


def test_a_rosbag2_folder_named_like_a_ros1_bag_is_read(tmp_path: Path) -> None:
    # rosbags picks its ROS 1 reader for a path ending in .bag, and failed on the folder
    bag = tmp_path / "drive.bag"
    shutil.copytree(FIXTURES / "office_rosbag2", bag)
    with open_recording(bag) as rec:
        assert rec.format == "rosbag2"
        (stream,) = [s for s in rec.streams() if not s.is_depth]
        frames = list(rec.frames(stream.topic, depth=None))  # (the fixture has a corrupt one)
        assert 0 < len(frames) == stream.message_count - rec.stats.frames_skipped
