"""Video streams (``foxglove.CompressedVideo``): decoded in order, from a keyframe, one per message.

The streams are the bundled rtabmap corridor frames, encoded here with PyAV (libx264 and the
others), one frame per message as Foxglove's schema requires, and written by the third-party
writers (mcap, mcap-ros2-support, mcap-ros1-support). The reference pictures are PyAV's own
decode of the same packets.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path
from typing import Any

import av
import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from tests.recording.writers import (
    Msg,
    encode_video,
    raw_msg,
    video_msg,
    write_foxglove_mcap,
    write_ros1_mcap,
    write_ros2_mcap,
)
from topolog.cli import app
from topolog.pipeline import run_stream
from topolog.recording import images, open_recording, video
from topolog.recording.importer import import_folder
from topolog.sim.writers import VIDEO_MSG

RTABMAP = FIXTURES / "real" / "rtabmap" / "samples"
TOPIC = "/camera/h264"
NS = 1_000_000_000
T0 = 1_700_000_000 * NS


def _corridor(size: tuple[int, int] | None = (160, 120)) -> list[np.ndarray]:
    frames = []
    for i in range(1, 85):
        bgr = cv2.imread(str(RTABMAP / f"{i}.jpg"))
        if size is not None:
            bgr = cv2.resize(bgr, size, interpolation=cv2.INTER_AREA)
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    return frames


def _reference(packets: list[bytes], fmt: str = "h264") -> list[np.ndarray | None]:
    """PyAV's decode of the packets: each one's RGB picture, by stamp, or None when none came."""
    context = av.CodecContext.create(video.DECODERS[fmt], "r")
    out: list[np.ndarray | None] = [None] * len(packets)
    pictures = []
    for i, data in enumerate(packets):
        packet = av.Packet(data)
        packet.pts = i
        try:
            pictures += context.decode(packet)
        except av.FFmpegError:
            pass
    pictures += context.decode(None)
    for picture in pictures:
        out[picture.pts] = picture.to_ndarray(format="rgb24")
    return out


def _messages(packets: list[bytes], fmt: str = "h264", period: int = NS // 10) -> list[Msg]:
    return [video_msg(TOPIC, T0 + i * period, fmt, data, stamp=T0 + i * period + 7)
            for i, data in enumerate(packets)]


@pytest.fixture(scope="module")
def h264() -> tuple[list[bytes], list[np.ndarray | None]]:
    packets = encode_video(_corridor(), "h264", gop=10)
    return packets, _reference(packets)


WRITERS = {
    "protobuf": lambda path, msgs: write_foxglove_mcap(path, msgs, "protobuf"),
    "json": lambda path, msgs: write_foxglove_mcap(path, msgs, "json"),
    "ros2": write_ros2_mcap,
    "ros1": write_ros1_mcap,
}


@pytest.mark.parametrize("serialization", list(WRITERS))
def test_every_frame_decodes_to_its_own_picture_in_every_serialization(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]], serialization: str
) -> None:
    packets, reference = h264
    path = WRITERS[serialization](tmp_path / "run.mcap", _messages(packets))
    with open_recording(path) as rec:
        (info,) = rec.streams()
        assert (info.encoding, info.supported, info.is_depth) == ("h264", True, False)
        assert (info.width, info.height) == (160, 120)
        frames = list(rec.frames(TOPIC))
        assert rec.stats.frames_skipped == 0
    assert [f.index for f in frames] == list(range(84))
    assert [f.stamp for f in frames] == [T0 + i * NS // 10 + 7 for i in range(84)]
    for frame, picture in zip(frames, reference, strict=True):
        np.testing.assert_array_equal(frame.image, picture)


@pytest.mark.parametrize("version", [1, 2], ids=["ros1-bag", "rosbag2"])
def test_a_ros_bag_of_foxglove_msgs_video_decodes_every_frame(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]], version: int
) -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    packets, reference = h264
    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(VIDEO_MSG, "foxglove_msgs/msg/CompressedVideo"))
    Video = store.types["foxglove_msgs/msg/CompressedVideo"]
    Time = store.types["builtin_interfaces/msg/Time"]
    if version == 1:
        from rosbags.rosbag1 import Writer as Ros1Writer

        path, writer = tmp_path / "run.bag", Ros1Writer(tmp_path / "run.bag")
        serialize = store.serialize_ros1
    else:
        from rosbags.rosbag2 import Writer as Ros2Writer

        path, writer = tmp_path / "run", Ros2Writer(tmp_path / "run", version=8)
        serialize = store.serialize_cdr
    with writer:
        connection = writer.add_connection(TOPIC, Video.__msgtype__, typestore=store)
        for i, data in enumerate(packets):
            t = T0 + i * NS // 10
            message = Video(timestamp=Time(sec=t // NS, nanosec=t % NS), frame_id="cam",
                            data=np.frombuffer(data, np.uint8), format="h264")
            writer.write(connection, t, serialize(message, Video.__msgtype__))
    with open_recording(path) as rec:
        frames = list(rec.frames(TOPIC))
    assert len(frames) == 84
    for frame, picture in zip(frames, reference, strict=True):
        np.testing.assert_array_equal(frame.image, picture)


def test_a_video_camera_gets_its_depth_paired_by_stamp(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    """An RGB-D camera that sends H.264 colour beside raw depth (bubble space uses the depth)."""
    packets, _ = h264
    msgs = _messages(packets[:20])
    depth = [raw_msg("/camera/depth", m.log_time, "16UC1",
                     np.full((120, 160), 1000 + i, np.uint16), stamp=int(m.fields["stamp"]))  # type: ignore[call-overload]
             for i, m in enumerate(msgs)]
    path = write_ros2_mcap(tmp_path / "run.mcap", sorted(msgs + depth, key=lambda m: m.log_time))
    with open_recording(path) as rec:
        info = next(s for s in rec.streams() if s.topic == TOPIC)
        assert info.depth_topic == "/camera/depth"
        frames = list(rec.frames(TOPIC, depth="auto", workers=2))
    assert len(frames) == 20
    for i, frame in enumerate(frames):
        assert frame.depth is not None
        np.testing.assert_allclose(frame.depth, (1000 + i) / 1000, rtol=1e-6)


def test_a_decode_pool_gray_and_reduced_luma_give_the_same_pictures(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    packets, _ = h264
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets), "protobuf")
    with open_recording(path) as rec:
        alone = list(rec.frames(TOPIC, gray=True))
        pooled = list(rec.frames(TOPIC, workers=4, gray=True, luma_reduce=2))
    assert len(alone) == len(pooled) == 84
    for a, b in zip(alone, pooled, strict=True):
        np.testing.assert_array_equal(a.image, b.image)
        assert b.luma is not None and b.luma.shape == (60, 80)
        np.testing.assert_array_equal(b.luma, images.shrink_image(a.image, 2))


@pytest.mark.parametrize("fmt", ["h265", "vp9", "av1"])
def test_every_foxglove_video_format_decodes(tmp_path: Path, fmt: str) -> None:
    source = _corridor((128, 96))[:12]
    packets = encode_video(source, fmt, gop=6)
    assert len(packets) == 12
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets, fmt), "protobuf")
    with open_recording(path) as rec:
        frames = list(rec.frames(TOPIC))
    assert len(frames) == 12
    for frame, rgb, picture in zip(frames, source, _reference(packets, fmt), strict=True):
        np.testing.assert_array_equal(frame.image, picture)
        assert np.abs(frame.image.astype(int) - rgb).mean() < 12  # the corridor, not noise


def test_a_stream_that_starts_inside_a_group_of_pictures_waits_for_its_keyframe(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    packets, reference = h264
    # The recording starts at packet 3; the next keyframe is packet 10 (every 10th).
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets[3:]), "protobuf")
    with open_recording(path) as rec:
        (info,) = rec.streams()
        assert (info.width, info.height) == (160, 120)  # found at the first keyframe
        frames = list(rec.frames(TOPIC))
        skipped = [s.index for s in rec.stats.skipped_frames]
    assert skipped == list(range(7))
    assert [f.index for f in frames] == list(range(7, 81))
    for frame in frames:  # from a keyframe on, the same pictures as a decode from the start
        np.testing.assert_array_equal(frame.image, reference[frame.index + 3])


def test_corrupt_packets_are_skipped_and_counted_and_the_stream_goes_on(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]], caplog: pytest.LogCaptureFixture
) -> None:
    packets, reference = h264
    damaged = list(packets)
    damaged[14] = b"\x00\x00\x00\x01" + bytes(range(256)) * 3  # not H.264 at all
    damaged[25] = packets[25][: len(packets[25]) // 2]  # cut short: decoded with errors
    damaged[33] = b""  # empty: to libavcodec, the end of the stream
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(damaged), "protobuf")
    with open_recording(path) as rec:
        frames = list(rec.frames(TOPIC))
        skipped = [s.index for s in rec.stats.skipped_frames]
    assert skipped == [14, 25, 33]
    assert "corrupt h264 frame" in caplog.text
    assert len(frames) == 81
    # from the next keyframe (every 10th frame) on, nothing of the damage is left
    clean = [f for f in frames if not any(lost <= f.index < lost // 10 * 10 + 10
                                          for lost in skipped)]
    assert [f.index for f in clean][:16] == [*range(14), 20, 21]
    for frame in clean:
        np.testing.assert_array_equal(frame.image, reference[frame.index])


def test_a_stream_with_b_frames_gives_each_message_its_own_picture(tmp_path: Path) -> None:
    """Pictures come out late and out of order: each still goes to the message that carried it."""
    source = _corridor()[:30]
    packets = encode_video(source, "h264", gop=10, b_frames=2)
    reference = _reference(packets)
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets), "protobuf")
    with open_recording(path) as rec:
        frames = list(rec.frames(TOPIC))
        assert rec.stats.frames_skipped == 0
    assert [f.index for f in frames] == list(range(30))
    for frame in frames:  # the picture its own packet carries (a P-frame's before the B's)
        np.testing.assert_array_equal(frame.image, reference[frame.index])


def test_a_foreign_keyframe_in_a_stream_costs_only_its_own_frames(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    """One keyframe of another encoder (whose parameter set declares reordering) mid-stream."""
    packets, reference = h264
    foreign = encode_video(_corridor()[50:60], "h264", gop=10, b_frames=2)[0]
    mixed = packets[:15] + [foreign] + packets[16:]
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(mixed), "protobuf")
    with open_recording(path) as rec:
        frames = list(rec.frames(TOPIC))
    assert len(frames) >= 80  # the foreign frame (and, at most, a few after it) skipped or shown
    by_index = {f.index: f for f in frames}
    for i in [*range(15), *range(20, 84)]:  # before it, and from the next keyframe on
        np.testing.assert_array_equal(by_index[i].image, reference[i])


def test_one_frame_decodes_from_the_keyframe_before_it(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]], caplog: pytest.LogCaptureFixture
) -> None:
    """What the report's thumbnails use: any frame, not only keyframes, and quietly."""
    packets, reference = h264
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets, period=NS), "protobuf")
    with open_recording(path) as rec:
        for i in (0, 9, 10, 13, 47, 83):
            frame = rec.frame_at(TOPIC, T0 + i * NS)
            assert frame is not None and frame.index == i
            np.testing.assert_array_equal(frame.image, reference[i])
        assert rec.frame_at(TOPIC, T0 + NS // 2) is None  # no message then
        # what was read on the way is not the recording's count of frames
        assert (rec.stats.frames_decoded, rec.stats.frames_skipped) == (0, 0)
        assert rec.stats.skipped_frames == []
    assert "skipping" not in caplog.text


def test_the_corridor_as_h264_gives_the_places_of_its_jpeg_frames(tmp_path: Path) -> None:
    """What a camera's codec does to the places: nothing, at a good quality."""
    folder = tmp_path / "samples"
    shutil.copytree(RTABMAP, folder)
    jpeg_log = tmp_path / "jpeg.mcap"
    import_folder(folder, jpeg_log, rate_hz=1.0, compressed=True)
    packets = encode_video(_corridor(size=None), "h264", gop=30)
    video_log = write_foxglove_mcap(tmp_path / "video.mcap", _messages(packets, period=NS),
                                    "protobuf")
    found = []
    for log in (jpeg_log, video_log):
        with open_recording(log) as rec:
            (info,) = [s for s in rec.streams() if not s.is_depth]
            result = run_stream(rec, info, methods=["place"])
        found.append([c.index for c in result.methods["place"].change_points])
    assert len(found[0]) >= 3
    assert found[1] == found[0]


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_without_pyav_a_video_stream_says_what_to_install(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]], monkeypatch: pytest.MonkeyPatch
) -> None:
    packets, _ = h264
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets), "protobuf")
    before = _sha(path)
    monkeypatch.setattr(video, "_pyav", lambda: None)
    with open_recording(path) as rec:
        (info,) = rec.streams()
    assert not info.supported and "pip install 'topolog[video]'" in info.reason
    shown = CliRunner().invoke(app, ["info", str(path)])
    assert shown.exit_code == 0 and "h264 (unsupported)" in shown.output
    assert f"  unsupported: {info.reason}" in shown.output
    result = CliRunner().invoke(app, ["annotate", str(path), "--no-progress"])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("topolog:")]
    assert lines and "run.mcap" in lines[-1] and "topolog[video]" in lines[-1], result.output
    assert "Traceback" not in result.output
    assert _sha(path) == before


def test_an_annotated_video_log_has_one_overlay_per_video_message(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    from mcap.reader import make_reader

    packets, _ = h264
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets, period=NS // 4),
                               "protobuf")
    result = CliRunner().invoke(app, ["annotate", str(path), "--no-progress"])
    assert result.exit_code == 0, result.output
    times, stamps = [], []
    with path.open("rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages():
            if channel.topic.endswith("/place_overlay"):
                times.append(message.log_time)
                stamps.append(_overlay_stamp(message.data))
    assert times == [T0 + i * NS // 4 for i in range(84)]  # at each video message
    assert stamps == [t + 7 for t in times]  # stamped as its picture, for Foxglove's sync


def _overlay_stamp(data: bytes) -> int:
    """Return the ``timestamp`` of an ImageAnnotations message (JSON), ns."""
    import json

    stamps = [item["timestamp"] for key in ("points", "circles", "texts")
              for item in json.loads(data).get(key, [])]
    assert stamps, "an overlay with no annotation"
    return int(stamps[0]["sec"]) * NS + int(stamps[0]["nsec"])


def test_a_picture_above_the_pixel_cap_is_refused_before_it_is_allocated(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    packets = encode_video(_corridor()[:5], "h264", gop=10)
    monkeypatch.setattr(images, "MAX_PIXELS", 160 * 120 - 1)
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(packets), "protobuf")
    with open_recording(path) as rec:
        assert list(rec.frames(TOPIC)) == []
        assert rec.stats.frames_skipped == 5
    # refused by libavcodec from the parameter set, not after the picture was made
    assert "pixel cap" not in caplog.text and "h264 frame" in caplog.text


def _pictures(codec: str, pix_fmt: str, color_range: int | None, count: int) -> list[Any]:
    """Encode the corridor's first frames in ``pix_fmt``; return topolog's decode of them."""
    import fractions

    encoder = av.CodecContext.create(codec, "w")
    encoder.width, encoder.height, encoder.pix_fmt = 160, 120, pix_fmt
    encoder.time_base = fractions.Fraction(1, 10)
    encoder.options = {"preset": "ultrafast", "tune": "zerolatency"}
    if codec == "libx265":
        encoder.options = {**encoder.options, "x265-params": "log-level=0"}
    if color_range is not None:
        encoder.color_range = color_range
    packets = []
    for i, rgb in enumerate(_corridor()[:count]):
        picture = av.VideoFrame.from_ndarray(rgb, format="rgb24").reformat(format=pix_fmt)
        picture.pts = i
        packets += [bytes(p) for p in encoder.encode(picture)]
    packets += [bytes(p) for p in encoder.encode(None)]
    decoder = video.VideoDecoder("h265" if codec == "libx265" else "h264")
    pictures = [picture for data in packets for _, picture in decoder.send(data)]
    pictures += [picture for _, picture in decoder.flush()]
    assert len(pictures) == count
    return pictures


@pytest.mark.parametrize(("pix_fmt", "color_range"),
                         [("yuv420p", None), ("yuv420p", 2), ("yuvj420p", None), ("yuv444p", None)])
def test_gray_is_the_luma_plane_as_libswscale_converts_it(pix_fmt: str,
                                                          color_range: int | None) -> None:
    """Studio range (the usual) and full range, 4:2:0 and 4:4:4: the same values, read faster."""
    for picture in _pictures("libx264", pix_fmt, color_range, 4):
        expected = picture.to_ndarray(format="gray")
        np.testing.assert_array_equal(video.picture_array(picture, 1, True), expected)
        np.testing.assert_array_equal(video.picture_array(picture, 2, True),
                                      images.shrink_image(expected, 2))


@pytest.mark.parametrize(("codec", "pix_fmt", "color_range"),
                         [("libx265", "yuv420p10le", None), ("libx265", "yuv420p10le", 2),
                          ("libx264", "yuv444p10le", None)])
def test_ten_bit_gray_is_the_luma_scaled_to_eight_bits(
        codec: str, pix_fmt: str, color_range: int | None) -> None:
    """10-bit pictures (H.265 Main 10, HDR cameras): libswscale's gray, dithered to 8 bits."""
    for picture in _pictures(codec, pix_fmt, color_range, 3):
        assert picture.format.name == pix_fmt
        plane = picture.planes[0]
        luma = np.frombuffer(plane, np.uint16).reshape(120, plane.line_size // 2)[:, :160]
        black, white = (0, 1023) if picture.color_range == 2 else (64, 940)
        exact = np.clip(np.round((luma - black) * (255 / (white - black))), 0, 255)
        gray = video.picture_array(picture, 1, True)
        assert gray.dtype == np.uint8 and gray.shape == (120, 160)
        assert np.abs(gray.astype(int) - exact).max() <= 1  # not the high byte, not 16 bits


def test_a_camera_that_changes_resolution_at_a_keyframe_goes_on(tmp_path: Path) -> None:
    """A new parameter set at a keyframe (a driver reconfigured): the pictures take its size."""
    small = encode_video(_corridor((160, 120))[:20], "h264", gop=10)
    large = encode_video(_corridor((320, 240))[20:40], "h264", gop=10)
    path = write_foxglove_mcap(tmp_path / "run.mcap", _messages(small + large, period=NS),
                               "protobuf")
    with open_recording(path) as rec:
        shapes = [f.image.shape[:2] for f in rec.frames(TOPIC)]
    assert shapes == [(120, 160)] * 20 + [(240, 320)] * 20
    result = CliRunner().invoke(app, ["annotate", str(path), "--no-progress"])
    assert result.exit_code == 0, result.output


def test_a_stream_whose_first_messages_are_unreadable_decodes_from_the_first_good_one(
    tmp_path: Path, h264: tuple[list[bytes], list[np.ndarray]]
) -> None:
    """Its format is not known when the stream is listed: the first readable message gives it."""
    from mcap.writer import Writer

    from tests.recording.writers import pb_video

    packets, reference = h264
    path = tmp_path / "run.mcap"
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        channel = writer.register_channel(
            TOPIC, "protobuf", writer.register_schema("foxglove.CompressedVideo", "protobuf", b""))
        for i in range(3):  # not protobuf at all
            writer.add_message(channel, T0 + i, b"\xff\xff", T0 + i)
        for msg in _messages(packets, period=NS):
            writer.add_message(channel, msg.log_time + NS, pb_video(msg), msg.log_time + NS)
        writer.finish()
    with open_recording(path) as rec:
        (info,) = rec.streams()
        assert not info.supported and info.encoding == ""  # its first messages say nothing
        frames = list(rec.frames(TOPIC))
    assert [f.index for f in frames] == list(range(3, 87))
    for frame in frames:
        np.testing.assert_array_equal(frame.image, reference[frame.index - 3])
