"""Reading the robot's position from a log's pose topics (topolog.recording.poses)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from topolog.recording import open_recording
from topolog.recording.poses import PoseTrack, pose_topics, read_poses

S = 1_000_000_000
T0 = 1_700_000_000 * S


def _json_mcap(path: Path, messages: list[tuple[str, str, int, dict[str, Any]]]) -> Path:
    """Write an MCAP of JSON messages: (topic, schema name, log time, message)."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start()
        channels: dict[str, int] = {}
        for topic, schema, t, message in messages:
            if topic not in channels:
                sid = writer.register_schema(schema, "jsonschema", b"{}")
                channels[topic] = writer.register_channel(topic, "json", sid)
            writer.add_message(channels[topic], t, json.dumps(message).encode(), t)
        writer.finish()
    return path


def _stamp(t: int) -> dict[str, int]:
    return {"sec": t // S, "nanosec": t % S}


def _tf(t: int, parent: str, child: str, xyz: tuple[float, float, float], yaw: float = 0.0):
    return {
        "header": {"stamp": _stamp(t), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": dict(zip("xyz", xyz, strict=True)),
            "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
        },
    }


def test_tf_chain_map_odom_base_is_composed(tmp_path: Path) -> None:
    # map -> odom: odom is 10 m along x in map, turned by 90 degrees; base_link moves along
    # odom's x. A joint transform (base_link -> arm) is ignored.
    msgs = [("/tf_static", "tf2_msgs/msg/TFMessage", T0, {"transforms": [
        _tf(T0, "map", "odom", (10.0, 0.0, 0.0), math.pi / 2)]})]
    for k in range(5):
        t = T0 + k * S // 10
        msgs.append(("/tf", "tf2_msgs/msg/TFMessage", t, {"transforms": [
            _tf(t, "odom", "base_link", (float(k), 0.0, 0.0)),
            _tf(t, "base_link", "arm", (0.0, 0.0, 1.0)),
        ]}))
    path = _json_mcap(tmp_path / "tf.mcap", msgs)
    with open_recording(path) as rec:
        track = read_poses(rec)
    assert track is not None
    assert (track.frame_id, track.child_frame_id) == ("map", "base_link")
    assert track.source == "/tf, /tf_static (base_link in map)"
    np.testing.assert_allclose(track.xyz, [[10.0, k, 0.0] for k in range(5)], atol=1e-9)
    np.testing.assert_array_equal(track.times, [T0 + k * S // 10 for k in range(5)])


def test_odometry_then_pose_messages_when_there_is_no_tf(tmp_path: Path) -> None:
    odom = {
        "header": {"stamp": _stamp(T0), "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": 1.0, "y": 2.0, "z": 0.0},
                          "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}},
    }
    pose = {"header": {"stamp": _stamp(T0), "frame_id": "map"},
            "pose": {"position": {"x": 5.0, "y": 6.0, "z": 0.0}}}
    path = _json_mcap(tmp_path / "o.mcap", [
        ("/amcl_pose", "geometry_msgs/msg/PoseStamped", T0, pose),
        ("/odom", "nav_msgs/msg/Odometry", T0, odom),
        ("/camera/image", "sensor_msgs/msg/Image", T0, {}),
    ])
    with open_recording(path) as rec:
        assert set(pose_topics(rec.topics())) == {"/amcl_pose", "/odom"}
        track = read_poses(rec)
        only_pose = read_poses(rec, topics=["/amcl_pose"])
    assert track is not None and track.source == "/odom (nav_msgs/Odometry)"
    assert (track.frame_id, track.child_frame_id) == ("odom", "base_link")
    np.testing.assert_array_equal(track.xyz, [[1.0, 2.0, 0.0]])
    assert only_pose is not None and only_pose.frame_id == "map"
    np.testing.assert_array_equal(only_pose.xyz, [[5.0, 6.0, 0.0]])


def test_foxglove_frame_transforms_and_pose_in_frame(tmp_path: Path) -> None:
    ft = {"timestamp": {"sec": T0 // S, "nsec": 0}, "parent_frame_id": "odom",
          "child_frame_id": "base_link", "translation": {"x": 3.0, "y": 4.0, "z": 0.5},
          "rotation": {"x": 0, "y": 0, "z": 0, "w": 1}}
    pif = {"timestamp": {"sec": T0 // S, "nsec": 0}, "frame_id": "world",
           "pose": {"position": {"x": 7.0, "y": 8.0, "z": 9.0}}}
    path = _json_mcap(tmp_path / "f.mcap", [
        ("/tfs", "foxglove.FrameTransforms", T0, {"transforms": [ft]}),
        ("/pose", "foxglove.PoseInFrame", T0, pif),
    ])
    with open_recording(path) as rec:
        track = read_poses(rec)
        in_frame = read_poses(rec, topics=["/pose"])
    assert track is not None and track.frame_id == "odom"
    np.testing.assert_array_equal(track.xyz, [[3.0, 4.0, 0.5]])
    assert in_frame is not None and in_frame.frame_id == "world"
    np.testing.assert_array_equal(in_frame.xyz, [[7.0, 8.0, 9.0]])


def test_no_pose_topics_gives_none(tmp_path: Path) -> None:
    path = _json_mcap(tmp_path / "n.mcap", [("/camera/image", "sensor_msgs/msg/Image", T0, {})])
    with open_recording(path) as rec:
        assert read_poses(rec) is None


def test_memory_is_bounded_by_decimation(tmp_path: Path) -> None:
    # 1000 odometry messages at 1 kHz: one sample per 20 ms at most, and at most max_samples.
    msgs = []
    for k in range(1000):
        t = T0 + k * 1_000_000
        msgs.append(("/odom", "nav_msgs/msg/Odometry", t, {
            "header": {"stamp": _stamp(t), "frame_id": "odom"}, "child_frame_id": "base_link",
            "pose": {"pose": {"position": {"x": k * 0.001, "y": 0.0, "z": 0.0}}}}))
    path = _json_mcap(tmp_path / "d.mcap", msgs)
    with open_recording(path) as rec:
        track = read_poses(rec)
        capped = read_poses(rec, max_samples=10)
    assert track is not None and len(track) == 50
    assert np.all(np.diff(track.times) >= 20_000_000)
    assert capped is not None and len(capped) <= 10
    assert capped.times[0] == T0 and capped.times[-1] > T0 + 800_000_000


def test_interpolation_and_gaps() -> None:
    track = PoseTrack(
        times=np.array([0, S, 10 * S], np.int64),
        xyz=np.array([[0.0, 0, 0], [2.0, 0, 0], [2.0, 9, 0]]),
        frame_id="odom",
        child_frame_id="base_link",
        source="test",
    )
    got = track.at([0, S // 2, S, 5 * S, 10 * S, 12 * S, -3 * S])
    np.testing.assert_allclose(got[:3], [[0, 0, 0], [1, 0, 0], [2, 0, 0]])
    assert np.isnan(got[3]).all()  # 4 s from the nearest sample
    np.testing.assert_allclose(got[4], [2, 9, 0])
    assert np.isnan(got[5]).all() and np.isnan(got[6]).all()


FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"


@pytest.mark.parametrize("name", ["office_pano.mcap", "office_ros1.bag", "office_rosbag2"])
def test_the_fixtures_poses_come_from_the_sims_tf(name: str) -> None:
    if not (FIXTURES / name).exists():
        pytest.skip(f"fixture {name} is not in this checkout")
    with open_recording(FIXTURES / name) as rec:
        track = read_poses(rec)
        odom = read_poses(rec, topics=["/odom"])
    assert track is not None and odom is not None
    assert track.source == "/tf (base_link in odom)" and track.frame_id == "odom"
    assert len(track) == len(odom) > 10
    np.testing.assert_allclose(track.xyz, odom.xyz, atol=1e-9)
