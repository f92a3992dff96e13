"""CDR bytes of the simulator's ROS 2 messages, packed directly from their ROS2-shaped dicts.

mcap-ros2-support's dynamic serialiser walks every field in Python: ~0.33 ms for one Odometry
(its two 36-double covariances go one value at a time), ~0.54 ms for a panoramic frame's five
messages; packing with ``struct`` and the raw pixel bytes costs ~0.1 ms (timeit, 256x512
frame). The image types go through the reader engineer's encoders in
:mod:`topolog.recording.ros2msgs`; ``nav_msgs/msg/Odometry``, ``tf2_msgs/msg/TFMessage`` and
``std_msgs/msg/String`` are packed here. The bytes are exactly what mcap-ros2-support writes for
the same dict (``tests/sim/test_cdr.py`` compares them).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Any

from topolog.errors import ParameterError
from topolog.recording import ros2msgs

#: CDR encapsulation header: little-endian plain CDR.
_ENCAPSULATION = b"\x00\x01\x00\x00"
#: Pose (3 + 4), pose covariance (36), twist (3 + 3), twist covariance (36): all 8-aligned.
_ODOM_DOUBLES = struct.Struct("<85d")


def _stamp(header: dict[str, Any]) -> int:
    stamp = header["stamp"]
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])


def _string(text: str, size: int) -> tuple[bytes, int]:
    """Pack ``text`` as a CDR string (u32 length with the NUL, bytes, NUL) starting at ``size``.

    Parameters
    ----------
    text : str
        The string to pack.
    size : int
        Bytes of the message body already packed before it, for the 4-byte alignment.

    Returns
    -------
    bytes
        Alignment padding, the length and the NUL-terminated UTF-8 bytes.
    int
        The body size after them.
    """
    data = text.encode() + b"\x00"
    pad = b"\x00" * ((-size) % 4)
    out = pad + struct.pack("<I", len(data)) + data
    return out, size + len(out)


def _header(header: dict[str, Any]) -> tuple[bytes, int]:
    """``std_msgs/Header`` at the start of a message body: int32 sec, uint32 nanosec, frame_id."""
    stamp = header["stamp"]
    head = struct.pack("<iI", int(stamp["sec"]), int(stamp["nanosec"]))
    text, size = _string(header["frame_id"], len(head))
    return head + text, size


def encode_odometry(message: dict[str, Any]) -> bytes:
    """Pack a ``nav_msgs/msg/Odometry`` dict as CDR bytes.

    Parameters
    ----------
    message : dict
        ``header``, ``child_frame_id``, ``pose`` and ``twist``, each of the last two with its
        ``covariance`` list of 36 floats.

    Returns
    -------
    bytes
        The encapsulation header and the message body.
    """
    head, size = _header(message["header"])
    child, size = _string(message["child_frame_id"], size)
    pad = b"\x00" * ((-size) % 8)
    pose, twist = message["pose"], message["twist"]
    p, q = pose["pose"]["position"], pose["pose"]["orientation"]
    lin, ang = twist["twist"]["linear"], twist["twist"]["angular"]
    values = (
        p["x"], p["y"], p["z"], q["x"], q["y"], q["z"], q["w"], *pose["covariance"],
        lin["x"], lin["y"], lin["z"], ang["x"], ang["y"], ang["z"], *twist["covariance"],
    )
    return _ENCAPSULATION + head + child + pad + _ODOM_DOUBLES.pack(*values)


_TRANSFORM_DOUBLES = struct.Struct("<7d")


def encode_tf(message: dict[str, Any]) -> bytes:
    """Pack a ``tf2_msgs/msg/TFMessage`` dict as CDR bytes.

    Parameters
    ----------
    message : dict
        ``transforms``: a list of ``geometry_msgs/msg/TransformStamped`` dicts.

    Returns
    -------
    bytes
        The encapsulation header and the message body.
    """
    transforms = message["transforms"]
    out = [struct.pack("<I", len(transforms))]
    size = 4
    for item in transforms:
        pad = b"\x00" * ((-size) % 4)
        stamp = item["header"]["stamp"]
        head = pad + struct.pack("<iI", int(stamp["sec"]), int(stamp["nanosec"]))
        size += len(head)
        frame, size = _string(item["header"]["frame_id"], size)
        child, size = _string(item["child_frame_id"], size)
        align = b"\x00" * ((-size) % 8)
        t, q = item["transform"]["translation"], item["transform"]["rotation"]
        body = _TRANSFORM_DOUBLES.pack(t["x"], t["y"], t["z"], q["x"], q["y"], q["z"], q["w"])
        size += len(align) + len(body)
        out += [head, frame, child, align, body]
    return _ENCAPSULATION + b"".join(out)


def encode_string(message: dict[str, Any]) -> bytes:
    """CDR bytes of a ``std_msgs/msg/String`` dict (``data``)."""
    text, _ = _string(message["data"], 0)
    return _ENCAPSULATION + text


def encode_image(message: dict[str, Any]) -> bytes:
    """CDR bytes of a ``sensor_msgs/msg/Image`` dict (``data`` as bytes)."""
    return ros2msgs.encode_image(
        _stamp(message["header"]),
        message["header"]["frame_id"],
        message["height"],
        message["width"],
        message["encoding"],
        message["step"],
        message["data"],
        is_bigendian=bool(message["is_bigendian"]),
    )


def encode_compressed(message: dict[str, Any]) -> bytes:
    """CDR bytes of a ``sensor_msgs/msg/CompressedImage`` dict."""
    header = message["header"]
    return ros2msgs.encode_compressed(
        _stamp(header), header["frame_id"], message["format"], message["data"]
    )


def encode_camera_info(message: dict[str, Any]) -> bytes:
    """CDR bytes of a ``sensor_msgs/msg/CameraInfo`` dict.

    :func:`topolog.recording.ros2msgs.encode_camera_info` writes R = identity, P = [K | 0], zero
    binning and an empty ROI, which is what the simulator's dicts hold; a dict holding anything else
    is refused rather than silently written differently.
    """
    header = message["header"]
    k = [float(v) for v in message["k"]]
    expected_p = [k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, k[6], k[7], k[8], 0.0]
    roi = message["roi"]
    if (
        list(message["r"]) != [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        or list(message["p"]) != expected_p
        or message["binning_x"] or message["binning_y"]
        or any(roi[f] for f in ("x_offset", "y_offset", "height", "width", "do_rectify"))
    ):
        raise ParameterError("CameraInfo: only R = identity, P = [K | 0], no binning/ROI is packed")
    return ros2msgs.encode_camera_info(
        _stamp(header),
        header["frame_id"],
        message["width"],
        message["height"],
        k,
        d=[float(v) for v in message["d"]],
        distortion_model=message["distortion_model"],
    )


def encode_video(message: dict[str, Any]) -> bytes:
    """CDR bytes of a ``foxglove_msgs/msg/CompressedVideo`` dict (timestamp, not a header)."""
    stamp = message["timestamp"]
    head = struct.pack("<iI", int(stamp["sec"]), int(stamp["nanosec"]))
    frame_id, size = _string(message["frame_id"], len(head))
    data = bytes(message["data"])
    pad = b"\x00" * ((-size) % 4)
    body = pad + struct.pack("<I", len(data)) + data
    fmt, _ = _string(message["format"], size + len(body))
    return _ENCAPSULATION + head + frame_id + body + fmt


#: Message type -> encoder of its dict.
ENCODERS: dict[str, Callable[[dict[str, Any]], bytes]] = {
    "nav_msgs/msg/Odometry": encode_odometry,
    "tf2_msgs/msg/TFMessage": encode_tf,
    "std_msgs/msg/String": encode_string,
    "sensor_msgs/msg/Image": encode_image,
    "sensor_msgs/msg/CompressedImage": encode_compressed,
    "foxglove_msgs/msg/CompressedVideo": encode_video,
    "sensor_msgs/msg/CameraInfo": encode_camera_info,
}


def encode(msgtype: str, message: dict[str, Any]) -> bytes:
    """CDR bytes of ``message`` (a ROS2-shaped dict) of type ``msgtype``.

    Raises
    ------
    ParameterError
        For a type without an encoder here.
    """
    encoder = ENCODERS.get(msgtype)
    if encoder is None:
        raise ParameterError(
            f"no CDR encoder for {msgtype}; the simulator writes {', '.join(sorted(ENCODERS))}"
        )
    return encoder(message)
