"""Write small logs with the real third-party writers, to test the readers on others' files.

The writers are mcap-ros2-support, mcap-ros1-support, mcap and rosbags, so that the readers are
tested against files they did not write themselves.
"""

from __future__ import annotations

import base64
import json
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topolog.recording.ros2msgs import CAMERA_INFO_MSG, COMPRESSED_MSG, IMAGE_MSG
from topolog.sim.writers import VIDEO_MSG

STRING_MSG = "string data\n"


@dataclass
class Msg:
    """One message to write: ``kind`` is raw / compressed / camera_info / string."""

    topic: str
    log_time: int
    kind: str
    fields: dict[str, object]


def raw_msg(topic: str, t: int, encoding: str, array: np.ndarray, *, step_pad: int = 0,
            bigendian: bool = False, stamp: int | None = None) -> Msg:
    """Build a raw Image message of ``array`` (already in the encoding's byte layout)."""
    a = np.ascontiguousarray(array)
    if bigendian and a.dtype.itemsize > 1:
        a = a.astype(a.dtype.newbyteorder(">"))
    h = a.shape[0]
    row = a.reshape(h, -1).view(np.uint8)
    if step_pad:
        row = np.concatenate([row, np.full((h, step_pad), 7, np.uint8)], axis=1)
    return Msg(topic, t, "raw", dict(stamp=t if stamp is None else stamp, height=h,
                                     width=a.shape[1], encoding=encoding,
                                     is_bigendian=int(bigendian), step=row.shape[1],
                                     data=row.tobytes()))


def compressed_msg(topic: str, t: int, fmt: str, data: bytes, stamp: int | None = None) -> Msg:
    return Msg(topic, t, "compressed", dict(stamp=t if stamp is None else stamp, format=fmt,
                                            data=data))


def video_msg(topic: str, t: int, fmt: str, data: bytes, stamp: int | None = None) -> Msg:
    """Build a foxglove CompressedVideo message: one encoded frame."""
    return Msg(topic, t, "video", dict(stamp=t if stamp is None else stamp, format=fmt,
                                       data=data))


def encode_video(frames: Sequence[np.ndarray], fmt: str = "h264", *, gop: int = 10,
                 b_frames: int = 0) -> list[bytes]:
    """Encode ``(H, W, 3)`` RGB frames with PyAV, one packet per frame (Foxglove's rule).

    ``b_frames > 0`` makes a stream that reorders frames, which CompressedVideo does not allow.
    """
    import fractions

    import av

    encoder, options = {
        "h264": ("libx264", {"preset": "ultrafast", "crf": "18"}),
        "h265": ("libx265", {"preset": "ultrafast", "x265-params": "log-level=none"}),
        "vp9": ("libvpx-vp9", {"deadline": "realtime", "lag-in-frames": "0"}),
        "av1": ("libsvtav1", {"preset": "10", "svtav1-params": "pred-struct=1"}),
    }[fmt]
    if not b_frames and fmt in ("h264", "h265"):
        options["tune"] = "zerolatency"
    context = av.CodecContext.create(encoder, "w")
    height, width = frames[0].shape[:2]
    context.width, context.height, context.pix_fmt = width, height, "yuv420p"
    context.time_base = fractions.Fraction(1, 10)
    context.framerate = fractions.Fraction(10, 1)
    context.gop_size = gop
    context.max_b_frames = b_frames
    context.options = options
    packets: list[bytes] = []
    for i, rgb in enumerate(frames):
        picture = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
        picture.pts = i
        packets += [bytes(p) for p in context.encode(picture)]
    packets += [bytes(p) for p in context.encode(None)]
    return packets


def camera_info_msg(topic: str, t: int, width: int, height: int, k: Sequence[float]) -> Msg:
    return Msg(topic, t, "camera_info", dict(stamp=t, width=width, height=height, k=list(k),
                                             d=[0.1, -0.2, 0.0, 0.0, 0.0]))


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def write_ros2_mcap(path: Path, msgs: Sequence[Msg], **writer_kw: object) -> Path:
    """MCAP, profile ros2, CDR, written by mcap-ros2-support."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f, **writer_kw)  # type: ignore[arg-type]
        schemas = {
            "raw": w.register_msgdef("sensor_msgs/msg/Image", IMAGE_MSG),
            "compressed": w.register_msgdef("sensor_msgs/msg/CompressedImage", COMPRESSED_MSG),
            "camera_info": w.register_msgdef("sensor_msgs/msg/CameraInfo", CAMERA_INFO_MSG),
            "string": w.register_msgdef("std_msgs/msg/String", STRING_MSG),
            "video": w.register_msgdef("foxglove_msgs/msg/CompressedVideo", VIDEO_MSG),
        }
        for m in msgs:
            fl = dict(m.fields)
            if m.kind == "string":
                body: dict[str, object] = {"data": fl["data"]}
            elif m.kind == "video":
                body = {"timestamp": _stamp(int(fl.pop("stamp"))), "frame_id": "cam", **fl}  # type: ignore[arg-type]
            else:
                header = {"stamp": _stamp(int(fl.pop("stamp"))), "frame_id": "cam"}  # type: ignore[arg-type]
                body = {"header": header, **fl}
                if m.kind == "camera_info":
                    body.update(distortion_model="plumb_bob", r=[0.0] * 9, p=[0.0] * 12,
                                binning_x=0, binning_y=0,
                                roi={"x_offset": 0, "y_offset": 0, "height": 0, "width": 0,
                                     "do_rectify": False})
            w.write_message(m.topic, schemas[m.kind], body, log_time=m.log_time,
                            publish_time=m.log_time)
        w.finish()
    return path


def write_ros1_mcap(path: Path, msgs: Sequence[Msg]) -> Path:
    """MCAP, profile ros1, written by mcap-ros1-support with genpy-style messages."""
    from mcap_ros1._vendor.genpy import Time
    from mcap_ros1._vendor.genpy.dynamic import generate_dynamic
    from mcap_ros1.writer import Writer

    header = ("\n================================================================================\n"
              "MSG: std_msgs/Header\nuint32 seq\ntime stamp\nstring frame_id\n")
    img_t = generate_dynamic("sensor_msgs/Image", "std_msgs/Header header\nuint32 height\n"
                             "uint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\n"
                             "uint8[] data" + header)["sensor_msgs/Image"]
    cmp_t = generate_dynamic("sensor_msgs/CompressedImage", "std_msgs/Header header\n"
                             "string format\nuint8[] data" + header)["sensor_msgs/CompressedImage"]
    hdr_t = generate_dynamic("std_msgs/Header", "uint32 seq\ntime stamp\nstring frame_id")[
        "std_msgs/Header"]
    vid_t = generate_dynamic("foxglove_msgs/CompressedVideo", "time timestamp\nstring frame_id\n"
                             "uint8[] data\nstring format")["foxglove_msgs/CompressedVideo"]
    with open(path, "wb") as f:
        w = Writer(f)
        for m in msgs:
            fl = dict(m.fields)
            ns = int(fl.pop("stamp"))  # type: ignore[arg-type]
            hdr = hdr_t(seq=0, stamp=Time(ns // 10**9, ns % 10**9), frame_id="cam")
            if m.kind == "video":
                msg = vid_t(timestamp=Time(ns // 10**9, ns % 10**9), frame_id="cam", **fl)
            else:
                msg = img_t(header=hdr, **fl) if m.kind == "raw" else cmp_t(header=hdr, **fl)
            w.write_message(m.topic, msg, log_time=m.log_time, publish_time=m.log_time)
        w.finish()
    return path


def _pb_varint(v: int) -> bytes:
    out = bytearray()
    while True:
        b = v & 0x7F
        v >>= 7
        out.append(b | (0x80 if v else 0))
        if not v:
            return bytes(out)


def _pb_field(number: int, wire: int, payload: bytes | int) -> bytes:
    key = _pb_varint(number << 3 | wire)
    if wire == 0:
        return key + _pb_varint(int(payload))  # type: ignore[arg-type]
    if wire == 5:
        return key + struct.pack("<I", payload)
    assert isinstance(payload, bytes)
    return key + _pb_varint(len(payload)) + payload


def pb_timestamp(ns: int) -> bytes:
    return _pb_field(1, 0, ns // 10**9) + _pb_field(2, 0, ns % 10**9)


def pb_raw_image(m: Msg) -> bytes:
    f = m.fields
    return (_pb_field(1, 2, pb_timestamp(int(f["stamp"]))) + _pb_field(7, 2, b"cam")  # type: ignore[arg-type]
            + _pb_field(2, 5, int(f["width"])) + _pb_field(3, 5, int(f["height"]))  # type: ignore[arg-type]
            + _pb_field(4, 2, str(f["encoding"]).encode()) + _pb_field(5, 5, int(f["step"]))  # type: ignore[arg-type]
            + _pb_field(6, 2, bytes(f["data"])))  # type: ignore[arg-type]


def pb_compressed(m: Msg) -> bytes:
    f = m.fields
    return (_pb_field(1, 2, pb_timestamp(int(f["stamp"]))) + _pb_field(4, 2, b"cam")  # type: ignore[arg-type]
            + _pb_field(2, 2, bytes(f["data"])) + _pb_field(3, 2, str(f["format"]).encode()))  # type: ignore[arg-type]


def pb_video(m: Msg) -> bytes:
    f = m.fields
    return (_pb_field(1, 2, pb_timestamp(int(f["stamp"]))) + _pb_field(2, 2, b"cam")  # type: ignore[arg-type]
            + _pb_field(3, 2, bytes(f["data"])) + _pb_field(4, 2, str(f["format"]).encode()))  # type: ignore[arg-type]


def write_foxglove_mcap(path: Path, msgs: Sequence[Msg], encoding: str) -> Path:
    """Write an MCAP of foxglove.RawImage / CompressedImage / CompressedVideo (protobuf or json).

    It is written by the mcap Writer; schema bytes are placeholders (topolog does not read them).
    """
    from mcap.writer import Writer

    names = {"raw": "foxglove.RawImage", "compressed": "foxglove.CompressedImage",
             "video": "foxglove.CompressedVideo"}
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        channels: dict[str, int] = {}
        for m in msgs:
            if m.topic not in channels:
                if encoding == "json":
                    sid = w.register_schema(names[m.kind], "jsonschema",
                                            json.dumps({"type": "object"}).encode())
                else:
                    sid = w.register_schema(names[m.kind], "protobuf", b"")
                channels[m.topic] = w.register_channel(m.topic, encoding, sid)
            if encoding == "json":
                fl = dict(m.fields)
                ns = int(fl.pop("stamp"))  # type: ignore[arg-type]
                fl["data"] = base64.b64encode(bytes(fl["data"])).decode()  # type: ignore[arg-type]
                fl.pop("is_bigendian", None)
                fl["timestamp"] = {"sec": ns // 10**9, "nsec": ns % 10**9}
                data = json.dumps(fl).encode()
            else:
                data = {"raw": pb_raw_image, "compressed": pb_compressed,
                        "video": pb_video}[m.kind](m)
            w.add_message(channels[m.topic], m.log_time, data, m.log_time)
        w.finish()
    return path


def write_rosbags(path: Path, msgs: Sequence[Msg], version: int, **kw: object) -> Path:
    """Write a ROS 1 bag (``version=1``) or rosbag2 folder (``version=2``) with rosbags."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    Image = store.types["sensor_msgs/msg/Image"]
    Compressed = store.types["sensor_msgs/msg/CompressedImage"]
    CameraInfo = store.types["sensor_msgs/msg/CameraInfo"]
    String = store.types["std_msgs/msg/String"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Roi = store.types["sensor_msgs/msg/RegionOfInterest"]
    types = {"raw": Image, "compressed": Compressed, "camera_info": CameraInfo, "string": String}
    if version == 1:
        from rosbags.rosbag1 import Writer as W1

        writer: object = W1(path)
    else:
        from rosbags.rosbag2 import Writer as W2

        writer = W2(path, version=8, **kw)
    with writer as w:  # type: ignore[attr-defined]
        conns: dict[str, object] = {}
        for m in msgs:
            typ = types[m.kind]
            if m.topic not in conns:
                conns[m.topic] = w.add_connection(m.topic, typ.__msgtype__, typestore=store)
            fl = dict(m.fields)
            if m.kind == "string":
                msg = String(data=fl["data"])
            else:
                ns = int(fl.pop("stamp"))  # type: ignore[arg-type]
                hdr = (Header(seq=0, stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                              frame_id="cam") if version == 1 else
                       Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="cam"))
                if m.kind == "raw":
                    msg = Image(header=hdr, height=fl["height"], width=fl["width"],
                                encoding=fl["encoding"], is_bigendian=fl["is_bigendian"],
                                step=fl["step"], data=np.frombuffer(fl["data"], np.uint8))  # type: ignore[arg-type]
                elif m.kind == "compressed":
                    msg = Compressed(header=hdr, format=fl["format"],
                                     data=np.frombuffer(fl["data"], np.uint8))  # type: ignore[arg-type]
                else:
                    msg = CameraInfo(header=hdr, height=fl["height"], width=fl["width"],
                                     distortion_model="plumb_bob",
                                     D=np.array(fl["d"], float), K=np.array(fl["k"], float),
                                     R=np.zeros(9), P=np.zeros(12), binning_x=0, binning_y=0,
                                     roi=Roi(x_offset=0, y_offset=0, height=0, width=0,
                                             do_rectify=False)) if version == 1 else CameraInfo(
                        header=hdr, height=fl["height"], width=fl["width"],
                        distortion_model="plumb_bob", d=np.array(fl["d"], float),
                        k=np.array(fl["k"], float), r=np.zeros(9), p=np.zeros(12), binning_x=0,
                        binning_y=0, roi=Roi(x_offset=0, y_offset=0, height=0, width=0,
                                             do_rectify=False))
            data = (store.serialize_ros1(msg, typ.__msgtype__) if version == 1
                    else store.serialize_cdr(msg, typ.__msgtype__))
            w.write(conns[m.topic], m.log_time, data)
    return path
