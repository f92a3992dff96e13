"""The simulator's packed CDR bytes and fast depth conversion equal their plain references.

The CDR bytes equal mcap-ros2-support's serialisation of the same dicts, and the fast panoramic
depth conversion equals the plain quantisation formula.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from topolog.errors import ParameterError
from topolog.sim import CameraSpec
from topolog.sim.cdr import encode
from topolog.sim.simulate import (
    PANORAMA_DEPTH_STEP,
    _header,
    _odometry,
    camera_info,
    depth_to_mm,
)
from topolog.sim.writers import _typestore


def _reference(msgtype: str, message: dict[str, Any]) -> bytes:
    """Return what mcap-ros2-support's Writer stores for ``message`` (through its public API)."""
    from mcap.reader import make_reader
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf)
    msgdef, _ = _typestore(False).generate_msgdef(msgtype, ros_version=2)
    schema = writer.register_msgdef(msgtype, msgdef)
    writer.write_message("/t", schema, message, log_time=1, publish_time=1)
    writer.finish()
    buf.seek(0)
    (_, _, record), = make_reader(buf).iter_messages()
    return bytes(record.data)


NS = 1_700_000_123_456_789_012


def _messages() -> list[tuple[str, dict[str, Any]]]:
    rng = np.random.default_rng(3)
    header = _header(NS, "camera")
    image = rng.integers(0, 256, size=(6, 10, 3), dtype=np.uint8)
    depth = rng.integers(0, 9000, size=(6, 10), dtype=np.uint16)
    return [
        ("nav_msgs/msg/Odometry", _odometry(NS, 1.25, -3.5, 2.9, 0.7, -0.4)),
        ("nav_msgs/msg/Odometry", _odometry(0, 0.0, 0.0, 0.0, 0.0, 0.0)),
        ("std_msgs/msg/String", {"data": "transition:lab->corridor"}),
        ("std_msgs/msg/String", {"data": ""}),
        ("sensor_msgs/msg/CameraInfo", camera_info(CameraSpec.panoramic(64, 32), NS)),
        ("sensor_msgs/msg/CameraInfo", camera_info(CameraSpec.rgbd(160, 120), NS)),
        (
            "sensor_msgs/msg/Image",
            {"header": header, "height": 6, "width": 10, "encoding": "rgb8", "is_bigendian": 0,
             "step": 30, "data": image.tobytes()},
        ),
        (
            "sensor_msgs/msg/Image",
            {"header": header, "height": 6, "width": 10, "encoding": "16UC1", "is_bigendian": 0,
             "step": 20, "data": depth.tobytes()},
        ),
        (
            "sensor_msgs/msg/CompressedImage",
            {"header": header, "format": "jpeg", "data": bytes(range(7))},
        ),
        (
            "foxglove_msgs/msg/CompressedVideo",
            {"timestamp": header["stamp"], "frame_id": "cam", "data": bytes(range(5)),
             "format": "h264"},
        ),
        (
            "foxglove_msgs/msg/CompressedVideo",
            {"timestamp": header["stamp"], "frame_id": "", "data": b"", "format": "h265"},
        ),
    ]


@pytest.mark.parametrize("index", range(len(_messages())))
def test_packed_bytes_equal_mcap_ros2_support(index: int) -> None:
    msgtype, message = _messages()[index]
    assert encode(msgtype, message) == _reference(msgtype, message)


@given(
    text=st.text(max_size=12),
    frame=st.text(alphabet="abcdef_/", max_size=9),
    x=st.floats(-1e3, 1e3),
    yaw=st.floats(-7.0, 7.0),
    ns=st.integers(0, 2**31 * 1_000_000_000 - 1),  # int32 seconds
)
@settings(max_examples=25, deadline=None)
def test_packed_bytes_equal_for_any_string_length(
    text: str, frame: str, x: float, yaw: float, ns: int
) -> None:
    # String lengths move every later field's padding: the case a hand packer gets wrong.
    odom = _odometry(ns, x, -x, yaw, x / 3, yaw / 2)
    odom["header"]["frame_id"] = frame
    odom["child_frame_id"] = text
    assert encode("nav_msgs/msg/Odometry", odom) == _reference("nav_msgs/msg/Odometry", odom)
    assert encode("std_msgs/msg/String", {"data": text}) == _reference(
        "std_msgs/msg/String", {"data": text}
    )


def test_unknown_type_and_unpackable_camera_info_are_refused() -> None:
    with pytest.raises(ParameterError, match="no CDR encoder"):
        encode("sensor_msgs/msg/Imu", {})
    info = camera_info(CameraSpec.rgbd(160, 120), NS)
    info["binning_x"] = 2
    with pytest.raises(ParameterError, match="CameraInfo"):
        encode("sensor_msgs/msg/CameraInfo", info)


def _plain_panorama_mm(depth: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """Quantise depth step by step: the formula the fast path must equal, written out."""
    valid = (depth > cam.min_depth) & (depth < min(cam.max_depth, 65.0))
    safe = np.where(valid, depth, 1.0)
    metres = np.rint(safe / PANORAMA_DEPTH_STEP) * PANORAMA_DEPTH_STEP
    return np.where(valid, np.rint(metres * 1000.0), 0).astype(np.uint16)


@given(
    depth=arrays(
        np.float32,
        (7, 9),
        elements=st.one_of(
            st.floats(0.0, 70.0, width=32),
            # Edge values as float32 holds them: hypothesis refuses a float64 that float32
            # would round (64.995 is not exactly representable).
            st.sampled_from(
                [
                    float(np.float32(v))
                    for v in (np.nan, np.inf, -np.inf, 0.0, 64.995, 65.0, 0.005, 0.015)
                ]
            ),
        ),
    )
)
@settings(max_examples=60, deadline=None)
def test_fast_panorama_depth_equals_the_plain_formula(depth: np.ndarray) -> None:
    cam = CameraSpec.panoramic(9, 7)
    with np.errstate(invalid="ignore", over="ignore"):
        expected = _plain_panorama_mm(depth, cam)
    got = depth_to_mm(depth, cam)
    assert got.dtype == np.uint16
    assert np.array_equal(got, expected)
