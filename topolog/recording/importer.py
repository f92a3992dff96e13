"""Turn a folder of image files (most public datasets come this way) into a ROS 2 MCAP log.

Frames are sorted by the last number in their file name (``frame-000012.color.jpg`` → 12; a name
that is a decimal number, as TUM RGB-D's ``1305031102.175304.png``, by that number) and given log
times: ``i / rate`` seconds, their names' times or a times file's
(:mod:`topolog.recording.frame_times`), then ordered by time. Colour files become
``sensor_msgs/msg/Image`` (``rgb8`` / ``mono8``) on ``/camera/image``, or with ``compressed=True``
``sensor_msgs/msg/CompressedImage`` on ``/camera/image/compressed`` holding the original file
bytes (no re-encoding). 16-bit depth PNGs in millimetres become ``16UC1`` images on
``/camera/depth/image`` (65535, 7-Scenes' invalid marker, becomes 0, ROS's), paired with colour
frames by file number, or, when the depth files have times of their own (TUM), with the colour
frame nearest in time, within half the median colour frame interval, one to one. An intrinsics
file adds
``sensor_msgs/msg/CameraInfo`` on ``/camera/camera_info``.

Intrinsics file formats
-----------------------
* a text file holding a 3x3 matrix, whitespace separated (7-Scenes' ``camera-intrinsics.txt``);
* JSON or YAML with ``fx``, ``fy``, ``cx``, ``cy`` (optional ``width``, ``height``,
  ``distortion_model``, ``D``).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from topolog.errors import OutputError, ParameterError, RecordingError
from topolog.output.atomic import atomic_output
from topolog.recording import ros2msgs
from topolog.recording.frame_times import (
    EXIF,
    NAMES,
    FrameTimes,
    exif_times,
    file_number,
    file_times,
    name_times,
    rate_times,
)
from topolog.recording.images import MAX_PIXELS, compressed_size

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera: ``K`` (3, 3) float64, distortion ``D`` and optional image size."""

    K: np.ndarray
    D: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    distortion_model: str = "plumb_bob"
    width: int = 0
    height: int = 0


@dataclass(frozen=True)
class ImportResult:
    """What :func:`import_folder` wrote."""

    frames: int
    depth_frames: int
    skipped: int
    duration_ns: int
    image_topic: str
    depth_topic: str | None
    camera_info_topic: str | None


#: Frame times start at 0: a ROS 2 header stamp holds int32 seconds.
_STAMP_LIMIT_NS = 2**31 * 1_000_000_000


#: CameraInfo's width and height are uint32
_SIZE_LIMIT = 2**32


def _real(value: object) -> float | None:
    """Return ``value`` as a finite float (a number or a numeric string), else None."""
    if isinstance(value, bool):  # (JSON's true would read as 1.0)
        return None
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _size(data: dict[object, object], key: str, p: Path) -> int:
    value = data.get(key, 0)
    number = _real(value)
    if number is None or number != int(number) or not 0 <= number < _SIZE_LIMIT:
        raise ParameterError(f"intrinsics {key} must be a whole number of pixels, 0 to 2^32 - 1; "
                             f"got {value!r}", p)
    return int(number)


def _from_mapping(data: dict[object, object], p: Path) -> Intrinsics:
    """Read the JSON/YAML form, every field checked (a NaN would reach CameraInfo as it is)."""
    missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
    if missing:
        raise ParameterError("intrinsics JSON/YAML needs numbers fx, fy, cx, cy (missing: "
                             f"{', '.join(missing)})", p)
    fx, fy, cx, cy = (_real(data[k]) for k in ("fx", "fy", "cx", "cy"))
    if fx is None or fy is None or cx is None or cy is None:
        raise ParameterError("intrinsics fx, fy, cx, cy must be finite numbers", p)
    raw_d = data.get("D", data.get("d"))
    d: tuple[float, ...] = (0.0,) * 5
    if raw_d is not None and raw_d != []:  # (none, or an empty list: no distortion)
        values = [_real(v) for v in raw_d] if isinstance(raw_d, (list, tuple)) else [None]
        if any(v is None for v in values):
            raise ParameterError(f"intrinsics D must be a list of finite numbers; got {raw_d!r}",
                                 p)
        d = tuple(v for v in values if v is not None)
    model = data.get("distortion_model", "plumb_bob")
    if not isinstance(model, str) or not model:
        raise ParameterError(f"intrinsics distortion_model must be a name; got {model!r}", p)
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    return Intrinsics(_focal_checked(k, p), d, model, _size(data, "width", p),
                      _size(data, "height", p))


def _focal_checked(k: np.ndarray, p: Path) -> np.ndarray:
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise ParameterError(f"intrinsics focal lengths must be > 0; got fx {k[0, 0]:g}, "
                             f"fy {k[1, 1]:g}", p)
    return k


def read_intrinsics(path: str | Path) -> Intrinsics:
    """Read an intrinsics file (3x3 matrix text, or JSON/YAML with fx, fy, cx, cy).

    Raises
    ------
    ParameterError
        The file is missing, not text, or holds neither form; a value is not a finite number,
        a focal length is not positive, or a size is not a whole number of pixels.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise ParameterError(f"cannot read intrinsics: {error.strerror}", p) from None
    except UnicodeDecodeError:
        raise ParameterError("cannot read intrinsics: not a text file (a 3x3 matrix, or JSON/YAML "
                             "with fx, fy, cx, cy)", p) from None
    data: object = None
    try:
        data = json.loads(text)
    except ValueError:
        try:
            from ruamel.yaml import YAML

            data = YAML(typ="safe", pure=True).load(text)
        except Exception:  # noqa: BLE001 - not YAML either: try the matrix form
            data = None
    if isinstance(data, dict):
        return _from_mapping(data, p)
    values = [_real(v) for v in text.split()]
    if len(values) != 9 or any(v is None for v in values):
        raise ParameterError("intrinsics must be a 3x3 matrix (9 finite numbers) or JSON/YAML "
                             "with fx, fy, cx, cy", p)
    return Intrinsics(_focal_checked(np.array(values, dtype=np.float64).reshape(3, 3), p))


def _sorted(paths: list[Path]) -> list[Path]:
    return sorted(paths, key=lambda p: (file_number(p), p.name))


def is_depth_png(path: Path) -> bool:
    """Tell whether a file is a 16-bit single-channel PNG (depth maps look so).

    Only the IHDR header is read.

    Parameters
    ----------
    path : Path
        The image file.

    Returns
    -------
    bool
        True for a 16-bit gray PNG; False for anything else, or a file that cannot be read.
    """
    try:
        with open(path, "rb") as handle:
            head = handle.read(26)
    except OSError:
        return False
    # signature (8), IHDR length and type (8), width, height (8), bit depth, colour type
    return head[:8] == b"\x89PNG\r\n\x1a\n" and len(head) == 26 and head[24] == 16 and head[25] == 0


def _glob(folder: Path, pattern: str) -> list[Path]:
    """Return the files matching a glob relative to ``folder`` (an absolute one is refused)."""
    try:
        return list(folder.glob(pattern))
    except (NotImplementedError, ValueError) as error:  # absolute or empty patterns
        raise ParameterError(f"glob {pattern!r} must be relative to the folder ({error})",
                             folder) from None


def list_frames(folder: Path, image_glob: str | None, depth_glob: str | None
                ) -> tuple[list[Path], list[Path]]:
    """Colour and depth files of a folder, each sorted by file number.

    Without ``image_glob``, the colour frames are the PNG/JPEG files not taken as depth; 16-bit
    gray PNGs (depth maps) are left out of them and, when no ``depth_glob`` is given, reported.
    """
    depth = _sorted([p for p in _glob(folder, depth_glob) if p.is_file()]) if depth_glob else []
    if depth_glob and not depth:  # asked for, so a log without it would be a surprise
        raise RecordingError(f"--depth {depth_glob!r} matches no file in it", folder)
    taken = set(depth)
    if image_glob:
        images = [p for p in _glob(folder, image_glob) if p.is_file() and p not in taken]
    else:
        candidates = [p for p in folder.iterdir()
                      if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES and p not in taken]
        depth_like = [p for p in candidates if p.suffix.lower() == ".png" and is_depth_png(p)]
        if depth_like:
            log.warning("%s: %d 16-bit gray PNGs look like depth maps and are not imported as "
                        "colour frames; pass --depth GLOB (e.g. '*.depth.png') to import them",
                        folder, len(depth_like))
        left_out = set(depth_like)
        images = [p for p in candidates if p not in left_out]
    return _sorted(images), depth


def _imdecode(data: np.ndarray, flags: int) -> np.ndarray | None:
    """Decode with OpenCV; None for bytes it cannot decode (empty ones raise in OpenCV)."""
    if data.size == 0:
        return None
    try:
        return cv2.imdecode(data, flags)
    except cv2.error:
        return None


def _read_colour(path: Path) -> np.ndarray | None:
    """Decode a colour file as topolog's reader decodes the same bytes (None: unreadable).

    A JPEG is turned upright by its EXIF orientation, as every decode of a compressed frame is
    (``IMREAD_UNCHANGED`` would skip it, so a folder imported raw and one imported with
    ``--compressed`` gave differently turned frames); a PNG keeps its bit depth and alpha here.
    """
    data = np.fromfile(path, dtype=np.uint8)
    size = compressed_size(data.tobytes()[:4096] if data.size > 4096 else data.tobytes())
    if size is not None and size[0] * size[1] > MAX_PIXELS:
        return None
    jpeg = data[:2].tobytes() == b"\xff\xd8"
    img = _imdecode(data, cv2.IMREAD_ANYCOLOR if jpeg else cv2.IMREAD_UNCHANGED)
    if img is None:
        return None
    if img.ndim == 2:
        return img if img.dtype == np.uint8 else (img // 256).astype(np.uint8)
    if img.dtype != np.uint8:
        img = (img // 256).astype(np.uint8)
    code = cv2.COLOR_BGRA2RGB if img.shape[2] == 4 else cv2.COLOR_BGR2RGB
    return cv2.cvtColor(img, code)


def _frame_times(folder: Path, images: list[Path], depths: list[Path], rate_hz: float | None,
                 times: str | Path | None) -> FrameTimes:
    """Every file's time, from the one source given, each within a ROS 2 stamp's range."""
    if rate_hz is not None:
        return rate_times(images, rate_hz)
    if str(times) == NAMES:
        clock = name_times(images, depths)
    elif str(times) == EXIF:
        clock = exif_times(images)
    else:
        clock = file_times(Path(str(times)), folder, images, depths)
    every = [*clock.images.values(), *(clock.depths or {}).values()]
    latest = max(every, default=0)
    if latest >= _STAMP_LIMIT_NS:
        raise ParameterError(f"--times: a time of {latest // 10**9} s is past what a ROS 2 "
                             "stamp holds (2^31 s, January 2038)")
    if min(every, default=0) < 0:
        raise ParameterError("--times: a time before 1970 (a log time is unsigned)")
    return clock


def _timed(folder: Path, images: list[Path], clock: FrameTimes, source: str) -> list[Path]:
    """Return the colour frames that have a time, in time order (file order among equal times)."""
    timed = [p for p in images if p in clock.images]
    if not timed:
        why = ("no photo has an EXIF DateTimeOriginal; give --rate HZ" if source == EXIF else
               f"the times file {source} names none of them (its paths are relative to the "
               "folder, or bare file names)")
        raise RecordingError(f"no frame has a time: {why}", folder)
    if len(timed) < len(images):
        log.warning("%s: %d of %d frames have no time and are left out",
                    folder, len(images) - len(timed), len(images))
    return sorted(timed, key=lambda p: clock.images[p])  # sorted() is stable


def _depth_pairing(images: list[Path], depths: list[Path], clock: FrameTimes
                   ) -> dict[Path, Path]:
    """Return the depth file of each colour frame: same file number, or nearest in time.

    In time, as TUM's ``associate.py`` pairs: the pairs closer than half the median interval of
    the colour frames (any distance for one frame), closest first, each file in one pair at most.
    """
    if clock.depths is None:
        by_number = {file_number(p): p for p in depths}
        return {p: d for p in images if (d := by_number.get(file_number(p))) is not None}
    timed = sorted((t, p) for p, t in clock.depths.items())
    depth_t = np.array([t for t, _ in timed], dtype=np.int64)
    colour_t = [clock.images[p] for p in images]
    tolerance = 0.5 * float(np.median(np.diff(colour_t))) if len(images) > 1 else np.inf
    candidates = []
    for i, t in enumerate(colour_t):
        lo = int(np.searchsorted(depth_t, t - tolerance, side="left"))
        hi = int(np.searchsorted(depth_t, t + tolerance, side="right"))
        candidates += [(abs(int(depth_t[k]) - t), i, k) for k in range(lo, hi)]
    paired_colour: set[int] = set()
    paired_depth: set[int] = set()
    out: dict[Path, Path] = {}
    for _, i, k in sorted(candidates):
        if i not in paired_colour and k not in paired_depth:
            paired_colour.add(i)
            paired_depth.add(k)
            out[images[i]] = timed[k][1]
    return out


#: the fastest ``--rate``: no camera is faster, and at 1e9 Hz every frame would share one ns
MAX_RATE_HZ = 1e6


def check_rate(rate_hz: float | None) -> None:
    """Refuse a ``--rate`` that is not a positive frame rate with a finite interval.

    Raises
    ------
    ParameterError
    """
    if rate_hz is not None and (not np.isfinite(rate_hz) or rate_hz <= 0
                                or not np.isfinite(1e9 / rate_hz) or rate_hz > MAX_RATE_HZ):
        raise ParameterError(
            f"--rate must be a positive frame rate in Hz, at most {MAX_RATE_HZ:g}, got {rate_hz}"
        )


def camera_info(camera: Intrinsics, t: int, frame_id: str, size: tuple[int, int] | None) -> bytes:
    """Return the ``CameraInfo`` message of a frame of ``size`` (w, h) logged at ``t`` ns.

    The intrinsics file's own width and height win over the frame's when it gives them.
    """
    w, h = (camera.width, camera.height) if camera.width or size is None else size
    return ros2msgs.encode_camera_info(t, frame_id, w, h, camera.K.ravel().tolist(), camera.D,
                                       camera.distortion_model)


def import_folder(
    folder: str | Path,
    dst: str | Path,
    *,
    rate_hz: float | None = None,
    times: str | Path | None = None,
    depth_glob: str | None = None,
    intrinsics: str | Path | None = None,
    compressed: bool = False,
    image_glob: str | None = None,
    frame_id: str = "camera",
    force: bool = False,
) -> ImportResult:
    """Write the frames of ``folder`` into a new ROS 2 MCAP ``dst`` (see the module docstring).

    Parameters
    ----------
    folder : str or Path
        The folder of PNG/JPEG frames.
    dst : str or Path
        The MCAP to write (under a temporary name, renamed at the end).
    rate_hz : float, optional
        Frame rate: frame ``i`` is logged at ``i / rate_hz`` seconds.
    times : ``"names"`` or str or Path, optional
        Instead of a rate: the frames' times are their file names, or are read from this text
        file (:mod:`topolog.recording.frame_times`). Exactly one of ``rate_hz`` and ``times``.
    depth_glob : str, optional
        Glob (relative to ``folder``) of 16-bit depth PNGs in millimetres.
    intrinsics : str or Path, optional
        Intrinsics file (see :func:`read_intrinsics`).
    compressed : bool
        Store colour frames as ``CompressedImage`` with the files' own bytes.
    image_glob : str, optional
        Glob of the colour frames (default: every PNG/JPEG not matched by ``depth_glob``).
    frame_id : str
        ``header.frame_id`` of every message.
    force : bool
        Overwrite ``dst`` when it exists (refused otherwise: it may be a recording).

    Raises
    ------
    ParameterError
        Bad rate, times or intrinsics.
    RecordingError
        The folder is missing or holds no frames.
    OutputError
        ``dst`` cannot be written.
    """
    from mcap.writer import Writer

    src = Path(folder)
    out_path = Path(dst)
    if (rate_hz is None) == (times is None):
        raise ParameterError("give the frames' times one way: --rate HZ, --times names|exif or "
                             "--times FILE" + (", not both" if times is not None else ""))
    check_rate(rate_hz)
    if not src.is_dir():
        raise RecordingError("not a folder of frames", src)
    if out_path.exists() and not force:
        raise OutputError("exists; pass --force to overwrite it", out_path)
    camera = read_intrinsics(intrinsics) if intrinsics else None
    images, depths = list_frames(src, image_glob, depth_glob)
    if not images:
        raise RecordingError("no PNG or JPEG frames found (check --images / --depth)", src)
    from topolog.output.targets import check_output

    times_file = None if times is None or str(times) in (NAMES, EXIF) else times
    # never over a frame or a file it reads, even with --force
    check_output(out_path, inputs=[*images, *depths, intrinsics, times_file])
    if rate_hz is not None and (len(images) - 1) * 1e9 / rate_hz >= _STAMP_LIMIT_NS:
        # a ROS 2 stamp's seconds are int32
        raise ParameterError(
            f"--rate {rate_hz:g} Hz puts the last of {len(images)} frames "
            f"{(len(images) - 1) / rate_hz:.3g} s in, past what a ROS 2 stamp holds (2^31 s): "
            "give the frames' real rate"
        )
    clock = _frame_times(src, images, depths, rate_hz, times)
    images = _timed(src, images, clock, str(times))
    depth_for = _depth_pairing(images, depths, clock)
    image_topic = "/camera/image/compressed" if compressed else "/camera/image"
    depth_topic = "/camera/depth/image" if depths else None
    info_topic = "/camera/camera_info" if camera else None
    written = depth_written = skipped = 0
    last_t = 0
    with atomic_output(out_path) as f:
        writer = Writer(f)
        writer.start(profile="ros2", library="topolog import")
        img_schema = writer.register_schema(
            "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image",
            "ros2msg",
            (ros2msgs.COMPRESSED_MSG if compressed else ros2msgs.IMAGE_MSG).encode())
        img_chan = writer.register_channel(image_topic, "cdr", img_schema)
        if depth_topic:
            raw_schema = (img_schema if not compressed else writer.register_schema(
                "sensor_msgs/msg/Image", "ros2msg", ros2msgs.IMAGE_MSG.encode()))
            depth_chan = writer.register_channel(depth_topic, "cdr", raw_schema)
        if info_topic:
            info_schema = writer.register_schema("sensor_msgs/msg/CameraInfo", "ros2msg",
                                                 ros2msgs.CAMERA_INFO_MSG.encode())
            info_chan = writer.register_channel(info_topic, "cdr", info_schema)
        for path in images:
            t = clock.images[path]
            size: tuple[int, int] | None = None
            if compressed:
                data = path.read_bytes()
                size = compressed_size(data)
                fmt = "png" if data[:4] == b"\x89PNG" else "jpeg"
                # (an eighth-size decode proves the file whole at little cost; not below 8 px)
                check = cv2.IMREAD_REDUCED_GRAYSCALE_8 if size and min(size) >= 8 else \
                    cv2.IMREAD_GRAYSCALE
                if size is None or _imdecode(np.frombuffer(data, np.uint8), check) is None:
                    log.warning("%s: unreadable image, skipped", path)
                    skipped += 1
                    continue
                payload = ros2msgs.encode_compressed(t, frame_id, fmt, data)
            else:
                img = _read_colour(path)
                if img is None:
                    log.warning("%s: unreadable image, skipped", path)
                    skipped += 1
                    continue
                h, w = img.shape[:2]
                size = (w, h)
                enc, ch = ("mono8", 1) if img.ndim == 2 else ("rgb8", 3)
                payload = ros2msgs.encode_image(t, frame_id, h, w, enc, w * ch,
                                                np.ascontiguousarray(img).tobytes())
            writer.add_message(img_chan, t, payload, t)
            written += 1
            last_t = t
            if info_topic and camera is not None:
                writer.add_message(info_chan, t, camera_info(camera, t, frame_id, size), t)
            dpath = depth_for.get(path)
            if depth_topic and dpath is not None:
                depth = cv2.imread(str(dpath), cv2.IMREAD_UNCHANGED)
                if depth is None or depth.dtype != np.uint16 or depth.ndim != 2:
                    log.warning("%s: not a 16-bit depth PNG, skipped", dpath)
                    skipped += 1
                    continue
                # 65535 marks "no measurement" in 7-Scenes-style PNGs; ROS 16UC1 uses 0
                depth = np.where(depth == 65535, np.uint16(0), depth)
                dh, dw = depth.shape
                writer.add_message(depth_chan, t, ros2msgs.encode_image(
                    t, frame_id, dh, dw, "16UC1", dw * 2,
                    depth.astype("<u2").tobytes()), t)
                depth_written += 1
        writer.finish()
        if written == 0:
            raise RecordingError("no frame could be read", src)
    if depths and depth_written < len(depths):
        how = "of the same number" if clock.depths is None else "near them in time"
        log.warning("%s: %d depth files had no colour frame %s", src,
                    len(depths) - depth_written, how)
    return ImportResult(written, depth_written, skipped, last_t, image_topic, depth_topic,
                        info_topic)
