"""Depth and camera-info pairing by camera namespace, and depth matching by stamp."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.recording import writers as W
from topolog.recording import open_recording
from topolog.recording.pairing import pair_camera_info, pair_depth


def test_spot_style_names_pair_by_camera() -> None:
    images = ["/spot/camera/frontleft/image", "/spot/camera/hand_color/image",
              "/spot/camera/hand_mono/image"]
    depths = ["/spot/depth/frontleft/image"]
    assert pair_depth(images[0], depths, images) == depths[0]
    assert pair_depth(images[1], depths, images) is None
    assert pair_depth(images[2], depths, images) is None


def test_realsense_style_names() -> None:
    images = ["/camera/color/image_raw", "/camera/color/image_raw/compressed"]
    depths = ["/camera/aligned_depth_to_color/image_raw"]
    assert pair_depth(images[0], depths, images) == depths[0]
    assert pair_depth(images[1], depths, images) == depths[0]
    infos = ["/camera/color/camera_info", "/camera/aligned_depth_to_color/camera_info"]
    assert pair_camera_info(images[1], infos, 3) == "/camera/color/camera_info"
    assert pair_camera_info(depths[0], infos, 3) == infos[1]


def test_two_cameras_never_cross() -> None:
    images = ["/left/image", "/right/image"]
    depths = ["/left/depth", "/right/depth"]
    assert pair_depth("/left/image", depths, images) == "/left/depth"
    assert pair_depth("/right/image", depths, images) == "/right/depth"
    assert pair_camera_info("/left/image", ["/right/camera_info"], 2) is None


def test_depth_matched_by_nearest_stamp_within_tolerance(tmp_path: Path) -> None:
    t0 = 10**18
    img = np.zeros((4, 4, 3), np.uint8)
    msgs = []
    offsets = [2_000_000, -5_000_000, 30_000_000, 1_000_000]  # third is beyond 20 ms
    for i, off in enumerate(offsets):
        t = t0 + i * 100_000_000
        msgs.append(W.raw_msg("/cam/image", t, "rgb8", img))
        depth = np.full((4, 4), 1000 + i, np.uint16)
        # depth logged in a different order than stamped: pairing must use header stamps
        msgs.append(W.raw_msg("/cam/depth", t + 50_000_000, "16UC1", depth, stamp=t + off))
    path = W.write_ros2_mcap(tmp_path / "pair.mcap", sorted(msgs, key=lambda m: m.log_time))
    with open_recording(path) as rec:
        frames = list(rec.frames("/cam/image"))
        assert rec.stats.depth_unmatched == 1
        wide = list(rec.frames("/cam/image", depth_tolerance_ns=40_000_000))
    got = [None if f.depth is None else round(float(f.depth[0, 0]) * 1000) for f in frames]
    assert got == [1000, 1001, None, 1003]
    assert [round(float(f.depth[0, 0]) * 1000) for f in wide if f.depth is not None] == [
        1000, 1001, 1002, 1003]
