"""Round trips: logs written by the real writers of every format read back pixel-exactly."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.recording import writers as W
from topolog.recording import open_recording

RNG = np.random.default_rng(7)
RGB = RNG.integers(0, 256, (24, 32, 3), dtype=np.uint8)
GRAY = RNG.integers(0, 256, (24, 32), dtype=np.uint8)
DEPTH_MM = RNG.integers(0, 6000, (24, 32)).astype(np.uint16)  # 0 = invalid
DEPTH_M = RNG.uniform(0.2, 9.0, (24, 32)).astype(np.float32)
T0 = 1_700_000_000_000_000_000
DT = 100_000_000
K = [50.0, 0.0, 16.0, 0.0, 51.0, 12.0, 0.0, 0.0, 1.0]
#: RGB as nv12: the 24 luma rows, then 12 rows of interleaved chroma pairs
NV12 = RNG.integers(16, 236, (36, 32), dtype=np.uint8)


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img)
    assert ok
    return buf.tobytes()


def _messages(ros: bool) -> list[W.Msg]:
    """Five frames on a colour camera with depth and camera info, plus one topic per encoding."""
    msgs: list[W.Msg] = []
    for i in range(5):
        t = T0 + i * DT
        shifted = np.roll(RGB, i, axis=1)
        msgs.append(W.raw_msg("/cam/color/image_raw", t, "rgb8", shifted, step_pad=4))
        msgs.append(W.raw_msg("/cam/depth/image_raw", t + 3_000_000, "16UC1", DEPTH_MM,
                              bigendian=ros and i % 2 == 1))
        msgs.append(W.compressed_msg("/cam/color/image_raw/compressed", t, "png",
                                     _png(shifted[:, :, ::-1])))
    t = T0 + 7
    msgs += [
        W.raw_msg("/enc/bgr8", t, "bgr8", RGB[:, :, ::-1]),
        W.raw_msg("/enc/rgba8", t, "rgba8", np.dstack([RGB, GRAY])),
        W.raw_msg("/enc/bgra8", t, "bgra8", np.dstack([RGB[:, :, ::-1], GRAY])),
        W.raw_msg("/enc/mono8", t, "mono8", GRAY, step_pad=3),
        W.raw_msg("/enc/8UC1", t, "8UC1", GRAY),
        W.raw_msg("/enc/8UC3", t, "8UC3", RGB[:, :, ::-1]),
        W.raw_msg("/enc/mono16", t, "mono16", GRAY.astype(np.uint16) << 8,
                  bigendian=ros),
        W.raw_msg("/enc/32FC1", t, "32FC1", DEPTH_M),
        # semi-planar: the header's height is the luma plane's, not the buffer's rows
        W.Msg("/enc/nv12", t, "raw", dict(stamp=t, height=24, width=32, encoding="nv12",
                                          is_bigendian=0, step=32, data=NV12.tobytes())),
        W.compressed_msg("/enc/rgb8_jpeg_bgr8", t, "rgb8; jpeg compressed bgr8",
                         _png(RGB[:, :, ::-1])),  # PNG bytes under a jpeg label decode the same
        W.compressed_msg("/enc/mono_png", t, "mono8; png compressed ", _png(GRAY)),
        W.compressed_msg("/enc/depth_png", t, "16UC1; png compressed ", _png(DEPTH_MM)),
        W.compressed_msg("/enc/compressed_depth", t, "16UC1; compressedDepth png",
                         b"\x00" * 12 + _png(DEPTH_MM)),
    ]
    if ros:
        msgs.append(W.camera_info_msg("/cam/color/camera_info", T0 - 1, 32, 24, K))
    msgs.append(W.Msg("/ground_truth/place", T0 + 1, "string", {"data": "kitchen"}))
    return sorted(msgs, key=lambda m: m.log_time)


def _no_strings(msgs: list[W.Msg]) -> list[W.Msg]:
    return [m for m in msgs if m.kind in ("raw", "compressed")]


WRITERS: dict[str, Callable[[Path], Path]] = {
    "ros2.mcap": lambda p: W.write_ros2_mcap(p, _messages(True)),
    "ros2-lz4.mcap": lambda p: W.write_ros2_mcap(p, _messages(True), chunk_size=2048,
                                                 compression=__import__("mcap.writer").writer
                                                 .CompressionType.LZ4),
    "ros1.mcap": lambda p: W.write_ros1_mcap(p, _no_strings(_messages(True))),
    "protobuf.mcap": lambda p: W.write_foxglove_mcap(p, _no_strings(_messages(False)), "protobuf"),
    "json.mcap": lambda p: W.write_foxglove_mcap(p, _no_strings(_messages(False)), "json"),
    "ros1.bag": lambda p: W.write_rosbags(p, _messages(True), 1),
    "rosbag2-sqlite": lambda p: W.write_rosbags(p, _messages(True), 2),
    "rosbag2-mcap": lambda p: W.write_rosbags(p, _messages(True), 2, storage_plugin=__import__(
        "rosbags.rosbag2", fromlist=["StoragePlugin"]).StoragePlugin.MCAP),
}


@pytest.fixture(scope="module", params=sorted(WRITERS))
def log(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rt") / request.param
    return WRITERS[request.param](path)


def _only(rec_path: Path, topic: str) -> np.ndarray:
    with open_recording(rec_path) as rec:
        frames = list(rec.frames(topic, depth=None))
    assert len(frames) == 1
    return frames[0].image


def test_camera_stream_with_depth_and_info(log: Path) -> None:
    with open_recording(log) as rec:
        streams = {s.topic: s for s in rec.streams()}
        cam = streams["/cam/color/image_raw"]
        assert (cam.encoding, cam.width, cam.height, cam.message_count) == ("rgb8", 32, 24, 5)
        assert cam.depth_topic == "/cam/depth/image_raw"
        assert cam.rate_hz == pytest.approx(10.0)
        assert cam.duration_ns == 4 * DT
        assert streams["/cam/depth/image_raw"].is_depth
        frames = list(rec.frames("/cam/color/image_raw"))
        compressed = list(rec.frames("/cam/color/image_raw/compressed", depth=None))
        assert rec.stats.frames_skipped == 0
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [f.log_time for f in frames] == [T0 + i * DT for i in range(5)]
    expected_depth = np.where(DEPTH_MM == 0, np.nan, DEPTH_MM * np.float32(0.001))
    for i, (f, c) in enumerate(zip(frames, compressed, strict=True)):
        np.testing.assert_array_equal(f.image, np.roll(RGB, i, axis=1))
        np.testing.assert_array_equal(c.image, f.image)
        assert f.depth is not None and f.depth.dtype == np.float32
        np.testing.assert_allclose(f.depth, expected_depth, equal_nan=True, rtol=1e-6)
        assert c.depth is None
    if log.name not in ("protobuf.mcap", "json.mcap", "ros1.mcap"):  # no CameraInfo written
        cam_model = frames[0].camera
        assert cam_model is not None
        np.testing.assert_array_equal(cam_model.K, np.reshape(K, (3, 3)))
        assert (cam_model.width, cam_model.height) == (32, 24)


@pytest.mark.parametrize(
    ("topic", "expected"),
    [
        ("/enc/bgr8", RGB), ("/enc/rgba8", RGB), ("/enc/bgra8", RGB), ("/enc/8UC3", RGB),
        ("/enc/mono8", GRAY), ("/enc/8UC1", GRAY), ("/enc/mono16", GRAY),
        ("/enc/rgb8_jpeg_bgr8", RGB), ("/enc/mono_png", GRAY),
        ("/enc/nv12", cv2.cvtColor(NV12, cv2.COLOR_YUV2RGB_NV12)),
    ],
)
def test_every_intensity_encoding_is_pixel_exact(log: Path, topic: str,
                                                 expected: np.ndarray) -> None:
    np.testing.assert_array_equal(_only(log, topic), expected)


def test_depth_encodings(log: Path) -> None:
    with open_recording(log) as rec:
        streams = {s.topic: s for s in rec.streams()}
        for topic in ("/enc/32FC1", "/enc/depth_png", "/enc/compressed_depth"):
            assert streams[topic].is_depth, topic
        # Pair each depth topic explicitly with an image of the same instant.
        got = {}
        for topic in ("/enc/32FC1", "/enc/depth_png", "/enc/compressed_depth"):
            (frame,) = rec.frames("/enc/bgr8", depth=topic)
            got[topic] = frame.depth
    mm = np.where(DEPTH_MM == 0, np.nan, DEPTH_MM * np.float32(0.001)).astype(np.float32)
    np.testing.assert_array_equal(got["/enc/32FC1"], DEPTH_M)
    np.testing.assert_array_equal(got["/enc/depth_png"], mm)
    np.testing.assert_array_equal(got["/enc/compressed_depth"], mm)


def test_messages_and_topics(log: Path) -> None:
    with open_recording(log) as rec:
        topics = rec.topics()
        assert "/cam/color/image_raw" in topics
        if "/ground_truth/place" in topics:
            (t, msg), = list(rec.messages("/ground_truth/place"))
            assert t == T0 + 1
            assert msg.data == "kitchen"  # type: ignore[attr-defined]


def test_time_window_and_reduce(log: Path) -> None:
    with open_recording(log) as rec:
        frames = list(rec.frames("/cam/color/image_raw", start=T0 + DT, end=T0 + 3 * DT,
                                 reduce=2))
    assert [f.log_time for f in frames] == [T0 + DT, T0 + 2 * DT, T0 + 3 * DT]
    assert [f.index for f in frames] == [1, 2, 3]  # indices count the messages before start
    assert frames[0].image.shape == (12, 16, 3)
    assert frames[0].depth is not None and frames[0].depth.shape == (12, 16)


def test_workers_keep_order_and_pixels(log: Path) -> None:
    with open_recording(log) as rec:
        one = list(rec.frames("/cam/color/image_raw/compressed"))
        two = list(rec.frames("/cam/color/image_raw/compressed", workers=2))
    assert [f.index for f in two] == [f.index for f in one]
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a.image, b.image)


def test_folder_is_rosbag2_and_db3_reads_alone(tmp_path: Path) -> None:
    bag = W.write_rosbags(tmp_path / "bag", _messages(True), 2)
    with open_recording(bag) as rec:
        assert rec.format == "rosbag2"
    db3 = next(bag.glob("*.db3"))
    alone = tmp_path / "alone.db3"
    shutil.copy(db3, alone)
    with open_recording(alone) as rec:
        assert rec.format == "rosbag2"
        frames = list(rec.frames("/cam/color/image_raw", depth=None))
    assert len(frames) == 5
