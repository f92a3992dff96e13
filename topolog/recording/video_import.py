"""Turn a video file (MP4, MOV, MKV, AVI, WebM) into a ROS 2 MCAP log of JPEG frames.

A phone or dash-cam clip is the quickest recording most people have. Each decoded picture becomes
a ``sensor_msgs/msg/CompressedImage`` (JPEG, quality :data:`JPEG_QUALITY`) on
``/camera/image/compressed``, logged at the picture's own presentation time in the video (the
first at 0 s), or at ``i / rate_hz`` when a rate is given (a time-lapse, whose real rate is not
its playback rate). An intrinsics file adds ``sensor_msgs/msg/CameraInfo`` as for a folder
(:mod:`topolog.recording.importer`). Decoding uses PyAV, FFmpeg's decoders in a wheel (the
``video`` extra); a packet FFmpeg cannot decode is skipped and counted, never fatal.

A phone held upright stores its pictures on their side, with a display matrix that says how to
turn them: each picture is turned by it (:attr:`av.VideoFrame.rotation`, rounded to a quarter
turn), so the frames come out as a player shows them, and their CameraInfo has the turned size
(an intrinsics file describes the upright pictures). A matrix that mirrors (a front camera) is
not applied at all: those pictures are written as stored, with a warning.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from topolog.errors import OutputError, ParameterError, RecordingError
from topolog.output.atomic import atomic_output
from topolog.recording import ros2msgs
from topolog.recording.images import MAX_PIXELS
from topolog.recording.importer import ImportResult, camera_info, check_rate, read_intrinsics

log = logging.getLogger(__name__)

#: File suffixes ``topolog import`` reads as a video (any container FFmpeg reads would do).
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".mkv", ".avi", ".webm")
#: JPEG quality of the frames written (the pictures are decoded, so they are encoded again).
JPEG_QUALITY = 90
IMAGE_TOPIC = "/camera/image/compressed"
INFO_TOPIC = "/camera/camera_info"
#: A ROS 2 header stamp's seconds are int32.
_STAMP_LIMIT_NS = 2**31 * 1_000_000_000


def is_video(path: str | Path) -> bool:
    """Whether ``path`` names a video file by its suffix (:data:`VIDEO_SUFFIXES`)."""
    return Path(path).suffix.lower() in VIDEO_SUFFIXES


def _av() -> Any:
    try:
        import av
    except ImportError:
        raise ParameterError(
            "reading a video needs PyAV: pip install 'topolog[video]'"
        ) from None
    return av


def import_video(
    video: str | Path,
    dst: str | Path,
    *,
    rate_hz: float | None = None,
    intrinsics: str | Path | None = None,
    frame_id: str = "camera",
    force: bool = False,
) -> ImportResult:
    """Write the pictures of ``video`` into a new ROS 2 MCAP ``dst`` (see the module docstring).

    Parameters
    ----------
    video : str or Path
        The video file.
    dst : str or Path
        The MCAP to write (under a temporary name, renamed at the end).
    rate_hz : float, optional
        Log picture ``i`` at ``i / rate_hz`` seconds instead of at its time in the video.
    intrinsics : str or Path, optional
        Intrinsics file (:func:`~topolog.recording.importer.read_intrinsics`).
    frame_id : str
        ``header.frame_id`` of every message.
    force : bool
        Overwrite ``dst`` when it exists (refused otherwise: it may be a recording).

    Returns
    -------
    ImportResult
        ``skipped`` counts the packets that could not be decoded.

    Raises
    ------
    ParameterError
        A bad rate, a bad intrinsics file, or PyAV is not installed.
    RecordingError
        The file is missing, is not a video FFmpeg reads, has no video stream or no picture that
        decodes.
    OutputError
        ``dst`` exists (without ``force``) or cannot be written.
    """
    from mcap.writer import Writer

    src, out_path = Path(video), Path(dst)
    check_rate(rate_hz)
    if not src.is_file():
        raise RecordingError("no such video file", src)
    from topolog.output.targets import check_output

    check_output(out_path, inputs=[src, intrinsics])
    if out_path.exists() and not force:
        raise OutputError("exists; pass --force to overwrite it", out_path)
    camera = read_intrinsics(intrinsics) if intrinsics else None
    av = _av()
    try:
        container = av.open(str(src))
    except (av.error.FFmpegError, OSError, ValueError) as error:
        raise RecordingError(f"not a video file topolog can read ({_reason(error)})", src) from None
    written = skipped = 0
    first: float | None = None
    last_t = 0
    with container, atomic_output(out_path) as f:
        if not container.streams.video:
            raise RecordingError("has no video stream", src)
        stream = container.streams.video[0]
        # refused before FFmpeg allocates a picture of that size
        _check_size(stream.codec_context.width or 0, stream.codec_context.height or 0, src)
        writer = Writer(f)
        writer.start(profile="ros2", library="topolog import")
        schema = writer.register_schema("sensor_msgs/msg/CompressedImage", "ros2msg",
                                        ros2msgs.COMPRESSED_MSG.encode())
        channel = writer.register_channel(IMAGE_TOPIC, "cdr", schema)
        info_channel = None
        if camera is not None:
            info_schema = writer.register_schema("sensor_msgs/msg/CameraInfo", "ros2msg",
                                                 ros2msgs.CAMERA_INFO_MSG.encode())
            info_channel = writer.register_channel(INFO_TOPIC, "cdr", info_schema)
        undecodable = [0]
        warned: set[str] = set()
        for frame in _pictures(av, container, stream, src, undecodable):
            _check_size(frame.width, frame.height, src)
            if rate_hz is not None:
                t = int(round(written * 1e9 / rate_hz))
            else:
                seconds = frame.time if frame.time is not None else written / _rate(stream)
                first = seconds if first is None else first
                t = max(int(round((seconds - first) * 1e9)), last_t)  # never backwards
            if t >= _STAMP_LIMIT_NS:
                raise ParameterError(
                    f"picture {written} would be logged {t / 1e9:.3g} s in, past what a ROS 2 "
                    "stamp holds (2^31 s): give the video's real rate with --rate")
            picture = _upright(frame, src, warned)
            ok, jpeg = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
            if not ok:
                skipped += 1
                continue
            writer.add_message(channel, t,
                               ros2msgs.encode_compressed(t, frame_id, "jpeg", jpeg.tobytes()), t)
            if info_channel is not None and camera is not None:
                size = (picture.shape[1], picture.shape[0])
                writer.add_message(info_channel, t, camera_info(camera, t, frame_id, size), t)
            written += 1
            last_t = t
        skipped += undecodable[0]
        writer.finish()
        if written == 0:
            raise RecordingError("no picture of the video could be decoded", src)
    if skipped:
        log.warning("%s: %d packets could not be decoded and were skipped", src, skipped)
    return ImportResult(
        frames=written, depth_frames=0, skipped=skipped, duration_ns=last_t,
        image_topic=IMAGE_TOPIC, depth_topic=None,
        camera_info_topic=INFO_TOPIC if camera is not None else None,
    )


def _pictures(av: Any, container: Any, stream: Any, src: Path, undecodable: list[int]) -> Any:
    """Yield the decoded pictures of ``stream``, skipping a packet that fails to decode.

    Each skipped packet (or a container that breaks off) adds 1 to ``undecodable[0]``.
    """
    try:
        packets = container.demux(stream)
        for packet in packets:
            try:
                yield from packet.decode()
            except av.error.FFmpegError as error:
                undecodable[0] += 1
                log.debug("%s: packet at %s skipped: %s", src, packet.pts, error)
    except av.error.FFmpegError as error:
        # the container itself breaks off (a truncated file): keep what was decoded
        undecodable[0] += 1
        log.debug("%s: demuxing stopped: %s", src, error)


def _upright(frame: Any, src: Path, warned: set[str]) -> np.ndarray:
    """Return a decoded picture turned as the video's display matrix says, (H, W, 3) uint8 BGR.

    ``VideoFrame.rotation`` is the counter-clockwise angle the matrix turns the picture by (a
    portrait phone clip's ``[0 1; -1 0]`` reads -90: a quarter turn clockwise), and ``np.rot90``
    turns an image counter-clockwise. The angle is only the matrix's turn when the matrix does
    not mirror (a left-right mirror reads -180), so a mirroring matrix leaves the picture as
    stored. A warning is logged once each (``warned`` holds the ones given) for that, for an
    angle that is not a quarter turn (rounded to one), and for an angle PyAV cannot give (too old
    a PyAV, or a singular matrix): the picture is then left as stored.
    """
    picture = frame.to_ndarray(format="bgr24")
    if _mirrors(frame):
        _warn_once(warned, "mirror", "%s: the video's display matrix mirrors its pictures; they "
                   "are written as stored", src)
        return picture
    try:
        angle = float(frame.rotation)  # absent from an older PyAV
    except (AttributeError, TypeError, ValueError, OverflowError):
        _warn_once(warned, "angle?", "%s: cannot read the video's rotation (PyAV too old, or a "
                   "broken display matrix); pictures are written as stored", src)
        return picture
    if not math.isfinite(angle):
        _warn_once(warned, "angle?", "%s: the video's display matrix is singular; pictures "
                   "are written as stored", src)
        return picture
    quarters = round(angle / 90.0)
    if abs(angle - 90.0 * quarters) > 1.0:
        _warn_once(warned, "angle", "%s: the video is turned by %.1f degrees; its pictures are "
                   "turned by %d", src, angle, 90 * quarters)
    if quarters % 4 == 0:
        return picture
    return np.ascontiguousarray(np.rot90(picture, quarters % 4))


def _mirrors(frame: Any) -> bool:
    """Whether the picture's display matrix mirrors it (its 2 x 2 part has a negative determinant).

    The matrix is nine native-endian int32 (libavutil/display.h); a frame without one, or side
    data PyAV does not expose, does not mirror.
    """
    try:
        data = frame.side_data.get(_display_matrix_type())
        values = np.frombuffer(bytes(data), dtype=np.int32, count=9) if data is not None else None
    except (AttributeError, TypeError, ValueError, ImportError):
        return False
    if values is None:
        return False
    a, b, c, d = (int(v) for v in values[[0, 1, 3, 4]])
    return a * d - b * c < 0


def _display_matrix_type() -> Any:
    from av.sidedata.sidedata import Type

    return Type.DISPLAYMATRIX


def _warn_once(warned: set[str], key: str, message: str, *args: object) -> None:
    if key not in warned:
        warned.add(key)
        log.warning(message, *args)


def _check_size(width: int, height: int, src: Path) -> None:
    """Refuse pictures above the pixel cap (:class:`RecordingError`)."""
    if width * height > MAX_PIXELS:
        raise RecordingError(
            f"pictures of {width}x{height} are larger than topolog decodes ({MAX_PIXELS} pixels)",
            src)


def _rate(stream: Any) -> float:
    """Return the stream's average frame rate (a picture without a time is placed by it)."""
    rate = stream.average_rate or stream.guessed_rate
    return float(rate) if rate else 30.0


def _reason(error: BaseException) -> str:
    """FFmpeg's one-line reason, without the path it repeats."""
    text = getattr(error, "strerror", None) or str(error)
    return str(text).split(":")[0].strip() or type(error).__name__
