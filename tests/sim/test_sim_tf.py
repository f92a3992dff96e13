"""The simulator's ``/tf``: CDR equal to mcap-ros2-support's, and the same pose as ``/odom``."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from topolog.recording import open_recording
from topolog.recording.poses import read_poses
from topolog.sim import SimConfig, simulate
from topolog.sim.cdr import encode
from topolog.sim.simulate import ODOM_TOPIC, TF_TOPIC, _header, _tf
from topolog.sim.writers import _typestore


def _reference(msgtype: str, message: dict[str, Any]) -> bytes:
    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf)
    msgdef, _ = _typestore(False).generate_msgdef(msgtype, ros_version=2)
    schema = writer.register_msgdef(msgtype, msgdef)
    writer.write_message("/t", schema, message, log_time=1, publish_time=1)
    writer.finish()
    buf.seek(0)
    ((_, _, record),) = make_reader(buf).iter_messages()
    return bytes(record.data)


@pytest.mark.parametrize(
    "message",
    [
        _tf(1_700_000_123_456_789_012, 1.25, -3.5, 2.9),
        _tf(0, 0.0, 0.0, 0.0),
        {"transforms": []},
        {
            "transforms": [
                {
                    "header": _header(5, "map"),
                    "child_frame_id": "odom",
                    "transform": {
                        "translation": {"x": 1.0, "y": 2.0, "z": 3.0},
                        "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    },
                },
                *_tf(7, 0.5, 0.25, 1.0)["transforms"],
            ]
        },
    ],
)
def test_tf_bytes_equal_mcap_ros2_support(message: dict[str, Any]) -> None:
    assert encode("tf2_msgs/msg/TFMessage", message) == _reference(
        "tf2_msgs/msg/TFMessage", message
    )


@pytest.mark.parametrize("fmt", ["mcap", "bag", "rosbag2"])
def test_sim_tf_gives_the_odometry_track(tmp_path: Path, fmt: str) -> None:
    out = tmp_path / ("run" if fmt == "rosbag2" else f"run.{fmt}")
    simulate(out, SimConfig(frames=12, rate=4.0, width=64, height=32, format=fmt, seed=3))
    with open_recording(out) as rec:
        assert rec.topics()[TF_TOPIC].replace("/msg/", "/") == "tf2_msgs/TFMessage"
        tf = read_poses(rec)
        odom = read_poses(rec, topics=[ODOM_TOPIC])
    assert tf is not None and odom is not None
    assert (tf.frame_id, tf.child_frame_id) == ("odom", "base_link")
    assert tf.source.startswith(TF_TOPIC) and odom.source.startswith(ODOM_TOPIC)
    assert len(tf) == len(odom) == 12
    np.testing.assert_array_equal(tf.times, odom.times)
    np.testing.assert_allclose(tf.xyz, odom.xyz, atol=1e-12)
    assert np.ptp(tf.xyz[:, 0]) + np.ptp(tf.xyz[:, 1]) > 0.5  # the robot moved
