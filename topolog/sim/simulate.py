"""``simulate``: drive a robot through a world and write the recording plus its truth CSV.

Topics (``/camera`` namespace, so readers pair image, depth and camera info)::

    /camera/image               sensor_msgs/msg/Image rgb8       (or, with compressed=True,)
    /camera/image/compressed    sensor_msgs/msg/CompressedImage  format "jpeg"
    /camera/depth               sensor_msgs/msg/Image 16UC1, millimetres, 0 = invalid
    /camera/camera_info         sensor_msgs/msg/CameraInfo
    /odom                       nav_msgs/msg/Odometry (odom -> base_link)
    /tf                         tf2_msgs/msg/TFMessage (the same pose as odom -> base_link)
    /ground_truth/place         std_msgs/msg/String, one per frame

Header stamps equal log times. A panorama's CameraInfo has ``distortion_model = "equirectangular"``,
empty ``d``, and ``k = [W/2pi, 0, W/2, 0, W/2pi, H/2, 0, 0, 1]`` (pixels per radian, centre).
Beside the log: ``<stem>.truth.csv`` (see :mod:`topolog.sim.truth`) and, when any nuisance frame was
made, ``<stem>.nuisance.csv`` (``log_time_ns,kind`` with kind ``dark``, ``closeup``, ``corrupt``,
``dropped``, ``light_switch``).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from topolog.errors import OutputError, ParameterError
from topolog.sim.nuisance import NuisanceApplier, Nuisances, plan_frames
from topolog.sim.render import CameraSpec, Renderer
from topolog.sim.trajectory import Motion, Trajectory, make_trajectory
from topolog.sim.truth import segments_from_labels, write_truth_csv
from topolog.sim.world import World, get_world
from topolog.sim.writers import FORMATS, RecordingWriter, open_writer

log = logging.getLogger(__name__)

IMAGE_TOPIC = "/camera/image"
COMPRESSED_TOPIC = "/camera/image/compressed"
VIDEO_TOPIC = "/camera/video"
#: Formats ``video`` may name, and the PyAV (libavcodec) encoder of each.
VIDEO_ENCODERS = {"h264": "libx264", "h265": "libx265"}
#: A keyframe every this many frames (a robot's compressed-video transport sends one a second or
#: so; a stream decodes from one).
VIDEO_GOP = 10
DEPTH_TOPIC = "/camera/depth"
INFO_TOPIC = "/camera/camera_info"
ODOM_TOPIC = "/odom"
TF_TOPIC = "/tf"
TRUTH_TOPIC = "/ground_truth/place"
#: ``CameraInfo.distortion_model`` marking an equirectangular panorama.
EQUIRECTANGULAR = "equirectangular"


@dataclass(frozen=True)
class SimConfig:
    """Everything that determines a simulated recording (same config, byte-identical files).

    Attributes
    ----------
    world : str
        ``office``, ``campus`` or a world file path.
    frames : int or None
        Frame count; None = one pass over the world's route.
    rate : float
        Frame rate, Hz.
    camera_model : str
        ``panoramic`` (equirectangular, default 256x512) or ``rgbd`` (640x480, fx = fy = 525).
    width, height : int or None
        Image size; None = the camera's default.
    compressed : bool
        JPEG ``CompressedImage`` instead of raw ``rgb8``.
    video : str or None
        ``h264`` or ``h265``: the camera as ``foxglove_msgs/msg/CompressedVideo`` on
        ``/camera/video`` instead (one frame a message, no B-frames, a keyframe every
        :data:`VIDEO_GOP` frames; needs PyAV, the ``video`` extra). A corrupt frame's packet is
        replaced by junk, so the frames after it show the decoder's concealment up to the next
        keyframe.
    jpeg_quality : int
    depth : bool
        Write the depth stream.
    format : str
        ``mcap``, ``bag`` or ``rosbag2``.
    storage : str
        rosbag2 storage plugin (``sqlite3`` or ``mcap``).
    seed : int
    nuisances : Nuisances
    motion : Motion
    route : tuple of str or None
        Places to visit; None = the world's route.
    """

    world: str = "office"
    frames: int | None = None
    rate: float = 10.0
    camera_model: str = "panoramic"
    width: int | None = None
    height: int | None = None
    compressed: bool = False
    video: str | None = None
    jpeg_quality: int = 90
    depth: bool = True
    format: str = "mcap"
    storage: str = "sqlite3"
    seed: int = 0
    nuisances: Nuisances = field(default_factory=Nuisances)
    motion: Motion = field(default_factory=Motion)
    route: tuple[str, ...] | None = None

    def camera_spec(self) -> CameraSpec:
        """Build the camera of :attr:`camera_model` at :attr:`width` x :attr:`height`.

        Returns
        -------
        CameraSpec
            The camera; an unset width or height takes the model's default.

        Raises
        ------
        ParameterError
            For a camera model other than ``panoramic`` or ``rgbd``.
        """
        if self.camera_model == "panoramic":
            return CameraSpec.panoramic(self.width or 512, self.height or 256)
        if self.camera_model == "rgbd":
            return CameraSpec.rgbd(self.width or 640, self.height or 480)
        raise ParameterError(
            f"unknown camera model {self.camera_model!r}; use panoramic or rgbd"
        )


@dataclass(frozen=True)
class SimResult:
    """What :func:`simulate` wrote.

    Attributes
    ----------
    path : Path
        The recording (file, or folder for rosbag2).
    truth_csv : Path
    nuisance_csv : Path or None
    frames : int
        Simulated frames (one truth message each).
    images_written : int
        Image messages written (frames minus dropped ones).
    corrupt, dropped : int
    """

    path: Path
    truth_csv: Path
    nuisance_csv: Path | None
    frames: int
    images_written: int
    corrupt: int
    dropped: int


def sidecar(path: Path, suffix: str) -> Path:
    """``office.mcap`` -> ``office<suffix>`` beside it (a rosbag2 folder keeps its whole name)."""
    name = path.name
    for ext in (".mcap", ".bag"):
        if name.endswith(ext):
            name = name[: -len(ext)]
    return path.with_name(name + suffix)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _header(ns: int, frame_id: str) -> dict[str, Any]:
    return {"stamp": _stamp(ns), "frame_id": frame_id}


def camera_info(cam: CameraSpec, ns: int) -> dict[str, Any]:
    """Build the ``sensor_msgs/msg/CameraInfo`` dict of ``cam``.

    Parameters
    ----------
    cam : CameraSpec
        The simulated camera.
    ns : int
        The message stamp, nanoseconds.

    Returns
    -------
    dict
        The ROS2-shaped message: K from ``cam``, R = identity, P = [K | 0], no binning or ROI;
        a panorama gets the equirectangular distortion model and no coefficients, a perspective
        camera ``plumb_bob`` with five zeros.
    """
    k = cam.K
    panoramic = cam.kind == "panoramic"
    p = np.zeros((3, 4))
    p[:, :3] = k
    return {
        "header": _header(ns, "camera"),
        "height": cam.height,
        "width": cam.width,
        "distortion_model": EQUIRECTANGULAR if panoramic else "plumb_bob",
        "d": [] if panoramic else [0.0] * 5,
        "k": k.ravel().tolist(),
        "r": np.eye(3).ravel().tolist(),
        "p": p.ravel().tolist(),
        "binning_x": 0,
        "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def _odometry(ns: int, x: float, y: float, yaw: float, v: float, omega: float) -> dict[str, Any]:
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    return {
        "header": _header(ns, "odom"),
        "child_frame_id": "base_link",
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
            },
            "covariance": [0.0] * 36,
        },
        "twist": {
            "twist": {"linear": {"x": v, "y": 0.0, "z": 0.0}, "angular": {**zero, "z": omega}},
            "covariance": [0.0] * 36,
        },
    }


def _tf(ns: int, x: float, y: float, yaw: float) -> dict[str, Any]:
    """``odom -> base_link`` as a ``tf2_msgs/msg/TFMessage`` (the pose of :func:`_odometry`)."""
    return {
        "transforms": [
            {
                "header": _header(ns, "odom"),
                "child_frame_id": "base_link",
                "transform": {
                    "translation": {"x": x, "y": y, "z": 0.0},
                    "rotation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2),
                                 "w": math.cos(yaw / 2)},
                },
            }
        ]
    }


#: Kinect disparity quantisation: depth steps of ``KINECT_INV_STEP * d**2`` metres (1.1 cm at 2 m).
KINECT_INV_STEP = 0.00285
#: Panoramic depth is stored in 1 cm steps (still 16UC1 millimetres): it compresses ~3x better.
PANORAMA_DEPTH_STEP = 0.01


def depth_to_mm(depth: np.ndarray, cam: CameraSpec) -> np.ndarray:
    """Metres to ``(H, W) uint16`` millimetres, 0 where invalid or outside the camera's range.

    The values are quantised like the sensor would: in inverse depth for the Kinect-like camera, in
    :data:`PANORAMA_DEPTH_STEP` for panoramas.

    Parameters
    ----------
    depth : (H, W) float32
        Metres; 0, NaN or out of range = invalid.
    cam : CameraSpec

    Returns
    -------
    (H, W) uint16
    """
    valid = depth > cam.min_depth
    valid &= depth < min(cam.max_depth, 65.0)
    if cam.kind == "rgbd":
        safe = np.where(valid, depth, 1.0)
        inv = np.rint(1.0 / (safe * KINECT_INV_STEP)) * KINECT_INV_STEP
        metres = 1.0 / np.maximum(inv, KINECT_INV_STEP)
        return np.where(valid, np.rint(metres * 1000.0), 0).astype(np.uint16)
    # Whole-log speed: rint(rint(d / step) * step * 1000) is exactly 10 * rint(d / step) for every
    # step count below 6,600 (checked exhaustively in float32 and float64), so the panorama needs
    # one division, one rounding and an integer multiply instead of ten float passes.
    with np.errstate(invalid="ignore", over="ignore"):
        steps = np.divide(depth, PANORAMA_DEPTH_STEP)
    np.copyto(steps, 0.0, where=~valid)  # invalid (NaN, inf, out of range) -> 0 mm
    np.rint(steps, out=steps)
    mm = steps.astype(np.uint16)
    mm *= 10
    return mm


def simulate(out: str | Path, config: SimConfig) -> SimResult:
    """Write a simulated recording and its truth CSV.

    Parameters
    ----------
    out : str or Path
        Output file (``mcap``, ``bag``) or folder (``rosbag2``); must not exist.
    config : SimConfig

    Returns
    -------
    SimResult
    """
    out = Path(out)
    if config.format not in FORMATS:
        raise ParameterError(f"unknown format {config.format!r}; use {', '.join(FORMATS)}")
    if config.format != "rosbag2":  # (a rosbag2 bag is a folder)
        from topolog.output.targets import check_output

        check_output(out)
    if not 1 <= config.jpeg_quality <= 100:
        raise ParameterError("jpeg_quality must be 1..100")
    if config.video is not None and config.video not in VIDEO_ENCODERS:
        raise ParameterError(f"unknown video format {config.video!r}; use "
                             f"{', '.join(VIDEO_ENCODERS)}")
    if config.video is not None and config.compressed:
        raise ParameterError("video and compressed are two ways to write the camera: choose one")
    world = get_world(config.world)
    cam = config.camera_spec()
    motion = config.motion
    if config.nuisances.closeup and motion.closeup_prob == 0:
        motion = Motion(**{**vars(motion), "closeup_prob": 0.15})
    traj = make_trajectory(
        world,
        frames=config.frames,
        rate=config.rate,
        motion=motion,
        route=config.route,
        seed=config.seed,
    )
    renderer = Renderer(world, cam, seed=config.seed)
    truth_csv = sidecar(out, ".truth.csv")
    nuisance_path = sidecar(out, ".nuisance.csv")
    for beside in (truth_csv, nuisance_path):
        if beside.exists():  # (it may be the user's own: a truth written by hand for a real log)
            raise OutputError("already exists; remove it or choose another name for the log",
                              beside)
    metadata = {
        "world": world.name,
        "seed": str(config.seed),
        "camera": cam.kind,
        "size": f"{cam.width}x{cam.height}",
        "rate_hz": repr(config.rate),
        "frames": str(len(traj)),
        "truth_csv": truth_csv.name,
    }
    # before the file exists: an encoder that refuses the camera leaves nothing behind
    encoder = _VideoEncoder(config.video, cam, config.rate) if config.video else None
    if out.exists():  # (open_writer says so too; a file log is written under another name)
        raise OutputError("already exists; remove it or choose another name", path=str(out))
    written = _file_temporary(out) if config.format != "rosbag2" else out
    writer = open_writer(written, config.format, metadata=metadata, storage=config.storage)
    nuisance_csv = None
    linked = False
    try:
        try:
            counts = _write_frames(writer, world, renderer, traj, config, cam, encoder)
        finally:
            writer.close()
        if written != out:  # whole now: under its name, never over a file made meanwhile
            _place(written, out)
            linked = True
        segments = segments_from_labels(traj.log_times.tolist(), traj.labels, traj.period_ns)
        write_truth_csv(truth_csv, segments)
        events = counts.pop("events")
        if events:
            nuisance_csv = nuisance_path
            lines = ["log_time_ns,kind"] + [f"{t},{k}" for t, k in events]
            nuisance_csv.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except BaseException as error:
        # A log cut short (an error, Ctrl-C) would be taken for a whole one, and the next run
        # refuses its name: what this run wrote goes (none of it existed before: open_writer).
        if written != out:
            written.unlink(missing_ok=True)
        # (the log under its name only once it is ours: a file made there meanwhile is not)
        _remove_written(out if written == out or linked else None, truth_csv, nuisance_path)
        if isinstance(error, OSError):
            raise OutputError(f"cannot write ({error.strerror or error})", out) from None
        raise
    log.info("wrote %s: %d frames, %d images", out, len(traj), counts["images"])
    return SimResult(
        out,
        truth_csv,
        nuisance_csv,
        len(traj),
        counts["images"],
        counts["corrupt"],
        counts["dropped"],
    )


class _VideoEncoder:
    """Encode the camera's frames one at a time, one packet each (Foxglove's CompressedVideo)."""

    def __init__(self, fmt: str, cam: CameraSpec, rate: float) -> None:
        import fractions

        try:
            import av
        except ImportError:
            raise ParameterError(f"{fmt} video needs PyAV: pip install 'topolog[video]'") from None
        if cam.width % 2 or cam.height % 2:
            raise ParameterError(f"{fmt} video needs an even width and height (its colour is "
                                 f"sampled in 2x2 blocks), got {cam.width}x{cam.height}")
        self._av = av
        context: Any = av.CodecContext.create(VIDEO_ENCODERS[fmt], "w")
        context.width, context.height, context.pix_fmt = cam.width, cam.height, "yuv420p"
        context.time_base = fractions.Fraction(1, 1000)
        context.framerate = fractions.Fraction(rate).limit_denominator(1000)
        context.gop_size = VIDEO_GOP
        context.max_b_frames = 0
        # zerolatency: one packet out per frame in, none held back; one thread: the same bytes on
        # every run (the simulator's promise)
        options = {"preset": "veryfast", "tune": "zerolatency", "threads": "1"}
        if fmt == "h265":
            options["x265-params"] = "log-level=none:pools=1:frame-threads=1"
        context.options = options
        try:
            context.open()
        except av.FFmpegError as error:
            raise ParameterError(f"the {fmt} encoder refuses a {cam.width}x{cam.height} camera at "
                                 f"{rate} Hz: {error.strerror}") from None
        self._context = context
        self._count = 0

    def encode(self, image: np.ndarray) -> bytes:
        """Return the packet of one ``(H, W, 3)`` RGB frame."""
        picture = self._av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
        picture.pts = self._count
        self._count += 1
        packets = self._context.encode(picture)
        if len(packets) != 1:  # pragma: no cover - zerolatency encoders give one per frame
            raise ParameterError(f"the video encoder gave {len(packets)} packets for one frame")
        return bytes(packets[0])


def _write_frames(
    writer: RecordingWriter,
    world: World,
    renderer: Renderer,
    traj: Trajectory,
    config: SimConfig,
    cam: CameraSpec,
    encoder: _VideoEncoder | None,
) -> dict[str, Any]:
    n = len(traj)
    plan = plan_frames(config.nuisances, n, config.seed)
    step = 2 * math.pi / cam.width if cam.kind == "panoramic" else 1.0 / cam.fx
    applier = NuisanceApplier(config.nuisances, (cam.height, cam.width), step, config.seed)
    garbage = np.random.default_rng([config.seed, 17])
    period_s = traj.period_ns / 1e9
    speed = np.hypot(np.gradient(traj.x), np.gradient(traj.y)) / period_s if n > 1 else np.zeros(n)
    events: list[tuple[int, str]] = []
    images = corrupt = dropped = 0
    for k in range(n):
        ns = int(traj.log_times[k])
        x, y, yaw = float(traj.x[k]), float(traj.y[k]), float(traj.yaw[k])
        for flag, kind in (
            (plan.dark[k], "dark"),
            (traj.closeup[k] and config.nuisances.closeup, "closeup"),
            (plan.switch[k], "light_switch"),
            (plan.corrupt[k], "corrupt"),
            (plan.dropped[k], "dropped"),
        ):
            if flag:
                events.append((ns, kind))
        writer.write(
            ODOM_TOPIC,
            "nav_msgs/msg/Odometry",
            _odometry(ns, x, y, yaw, float(speed[k]), float(traj.omega[k])),
            ns,
        )
        writer.write(TF_TOPIC, "tf2_msgs/msg/TFMessage", _tf(ns, x, y, yaw), ns)
        writer.write(TRUTH_TOPIC, "std_msgs/msg/String", {"data": traj.labels[k]}, ns)
        if plan.dropped[k]:
            dropped += 1
            continue
        image, depth = renderer.render(x, y, yaw, depth=config.depth)
        image = applier.image(
            image, gain=float(plan.gain[k]), omega=float(traj.omega[k]), period_s=period_s
        )
        writer.write(INFO_TOPIC, "sensor_msgs/msg/CameraInfo", camera_info(cam, ns), ns)
        header = _header(ns, "camera")
        if encoder is not None:
            data = encoder.encode(image)
            if plan.corrupt[k]:
                data = b"\x00\x00\x00\x01" + garbage.integers(
                    0, 256, size=max(64, len(data) // 2), dtype=np.uint8).tobytes()
            writer.write(
                VIDEO_TOPIC,
                "foxglove_msgs/msg/CompressedVideo",
                {"timestamp": header["stamp"], "frame_id": "camera", "data": data,
                 "format": config.video},
                ns,
            )
        elif config.compressed:
            ok, buf = cv2.imencode(
                ".jpg",
                cv2.cvtColor(image, cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality],
            )
            data = buf.tobytes()
            if plan.corrupt[k]:
                # No JPEG start marker: every decoder must refuse it.
                noise = garbage.integers(0, 256, size=max(64, len(data) // 2), dtype=np.uint8)
                data = b"\x00\x00" + noise.tobytes()
            writer.write(
                COMPRESSED_TOPIC,
                "sensor_msgs/msg/CompressedImage",
                {"header": header, "format": "jpeg", "data": data},
                ns,
            )
        else:
            data = image.tobytes()
            if plan.corrupt[k]:
                # Fewer bytes than height * step: a reader must detect the size mismatch.
                data = data[: len(data) // 3]
            writer.write(
                IMAGE_TOPIC,
                "sensor_msgs/msg/Image",
                {
                    "header": header,
                    "height": cam.height,
                    "width": cam.width,
                    "encoding": "rgb8",
                    "is_bigendian": 0,
                    "step": cam.width * 3,
                    "data": data,
                },
                ns,
            )
        corrupt += int(plan.corrupt[k])
        images += 1
        if depth is not None:
            if cam.kind == "rgbd":
                depth = applier.depth(depth)
            mm = depth_to_mm(depth, cam)
            writer.write(
                DEPTH_TOPIC,
                "sensor_msgs/msg/Image",
                {
                    "header": header,
                    "height": cam.height,
                    "width": cam.width,
                    "encoding": "16UC1",
                    "is_bigendian": 0,
                    "step": cam.width * 2,
                    "data": mm.tobytes(),
                },
                ns,
            )
    return {"images": images, "corrupt": corrupt, "dropped": dropped, "events": events}


def _place(written: Path, out: Path) -> None:
    """Give the finished log its name, never replacing a file made there meanwhile."""
    try:
        os.link(written, out)  # fails if ``out`` exists
    except FileExistsError:
        raise
    except OSError:  # no hard links on this file system: a rename, checked just before
        if out.exists():
            raise FileExistsError(errno.EEXIST, "created while the log was written",
                                  str(out)) from None
        os.replace(written, out)
        return
    written.unlink()


def _file_temporary(out: Path) -> Path:
    """Return a new temporary name beside ``out`` to write a file log under (none there yet).

    A run killed midway (SIGKILL, a CI timeout) leaves it hidden, not a log cut short under the
    final name that the next run refuses; the next run removes it (its process is gone).
    """
    from topolog.fileio import exclusive_temp, remove_dead_temps

    remove_dead_temps(out)
    try:
        fd, path = exclusive_temp(out)
    except OSError as error:
        raise OutputError(f"cannot write: {error.strerror or error}", path=str(out)) from None
    os.close(fd)
    path.unlink()  # (the writers create their file, and the bag writer refuses an existing one)
    return path


def _remove_written(out: Path | None, *beside: Path) -> None:
    """Remove the log (a file, or a rosbag2 folder; None: none) and the CSVs a failed run wrote."""
    with contextlib.suppress(OSError):
        if out is None:
            pass
        elif out.is_dir() and not out.is_symlink():
            shutil.rmtree(out)
        else:
            out.unlink(missing_ok=True)
    for path in beside:
        with contextlib.suppress(OSError):
            path.unlink(missing_ok=True)
