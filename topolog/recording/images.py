"""Decode pixels: raw ``sensor_msgs/Image`` buffers and compressed payloads.

The compressed payloads are JPEG, PNG and compressedDepth.

Every function here works on bytes already cut out of a message (see
:mod:`topolog.recording.wire`) and returns numpy arrays in topolog's conventions: colour images
``(H, W, 3) uint8`` RGB, gray images ``(H, W) uint8``, depth ``(H, W) float32`` metres with NaN
where invalid. Sizes are checked *before* anything is allocated: headers come from untrusted files.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import cv2
import numpy as np

from topolog.errors import DecodeError
from topolog.recording.quote import quoted

#: Hard cap on the pixel count of one image (100 Mpx): a header claiming more is refused
#: before anything is allocated.
MAX_PIXELS = 100_000_000

#: Most pixels one byte of a Huffman-coded JPEG can stand for. Every 8x8 block of every component
#: costs at least one bit (a DC code; an AC scan's end-of-block), so a grayscale JPEG cannot exceed
#: 512 pixels per byte, colour ones far less (measured: an all-black 640x480 JPEG with optimised
#: tables is 256 px/byte gray, 148 colour). Twice the bound: a header claiming more pixels than
#: this times its payload is corrupt (a 4.8 KB JPEG whose SOF says 10000x10000 would otherwise
#: allocate 300 MB). Arithmetic-coded JPEGs (SOF9-SOF15), which can go below a bit per block, are
#: held to :data:`MAX_PIXELS` only.
MAX_JPEG_PIXELS_PER_BYTE = 1024
#: Most uncompressed bytes one byte of a PNG can stand for: deflate's ceiling is about 1032:1 (a
#: 258-byte match coded in 2 bits); measured 1025 on an all-zero 2048x4096 RGB PNG. A header whose
#: rows (filter byte included, bit depth and channels from IHDR) need more is corrupt.
MAX_PNG_RATIO = 1040

#: ``reduce`` factors accepted by :func:`decode_raw` and :func:`decode_compressed`.
REDUCE_FACTORS = (1, 2, 4, 8)

# bytes per pixel and channel count of every raw encoding we decode
_RAW_LAYOUT: dict[str, tuple[int, int]] = {
    "rgb8": (3, 3),
    "bgr8": (3, 3),
    "8UC3": (3, 3),
    "rgba8": (4, 4),
    "bgra8": (4, 4),
    "8UC4": (4, 4),
    "mono8": (1, 1),
    "8UC1": (1, 1),
    "mono16": (2, 1),
    "16UC1": (2, 1),
    "32FC1": (4, 1),
    "bayer_rggb8": (1, 1),
    "bayer_bggr8": (1, 1),
    "bayer_gbrg8": (1, 1),
    "bayer_grbg8": (1, 1),
    "yuv422": (2, 2),
    "uyvy": (2, 2),
    "yuyv": (2, 2),
    "yuv422_yuy2": (2, 2),
    "rgb16": (6, 3),
    "bgr16": (6, 3),
    "rgba16": (8, 4),
    "bgra16": (8, 4),
    "bayer_rggb16": (2, 1),
    "bayer_bggr16": (2, 1),
    "bayer_gbrg16": (2, 1),
    "bayer_grbg16": (2, 1),
    # semi-planar YUV: the luma plane's bytes per pixel (the chroma plane follows it)
    "nv12": (1, 3),
    "nv21": (1, 3),
    "nv24": (1, 3),
}
#: 16-bit intensity encodings and the 8-bit one each decodes as (its high bytes, as mono16 does).
_SIXTEEN_BIT = {
    "rgb16": "rgb8",
    "bgr16": "bgr8",
    "rgba16": "rgba8",
    "bgra16": "bgra8",
    "bayer_rggb16": "bayer_rggb8",
    "bayer_bggr16": "bayer_bggr8",
    "bayer_gbrg16": "bayer_gbrg8",
    "bayer_grbg16": "bayer_grbg8",
}

#: Raw encodings that carry depth rather than intensity.
DEPTH_ENCODINGS = frozenset({"16UC1", "32FC1"})

# OpenCV names Bayer patterns after the second row's first two pixels, ROS after the first row's:
# the mapping below is the one cv_bridge uses.
_BAYER = {
    "bayer_rggb8": cv2.COLOR_BayerBG2RGB,
    "bayer_bggr8": cv2.COLOR_BayerRG2RGB,
    "bayer_gbrg8": cv2.COLOR_BayerGR2RGB,
    "bayer_grbg8": cv2.COLOR_BayerGB2RGB,
}
# ROS' "yuv422" is UYVY byte order (sensor_msgs/image_encodings.h); "yuv422_yuy2" is YUYV.
_YUV = {
    "yuv422": cv2.COLOR_YUV2RGB_UYVY,
    "uyvy": cv2.COLOR_YUV2RGB_UYVY,
    "yuyv": cv2.COLOR_YUV2RGB_YUYV,
    "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUYV,
}

#: Semi-planar YUV: a full-resolution luma plane of ``height`` rows ``step`` bytes apart, then one
#: plane of interleaved chroma pairs. Per encoding: chroma subsampling per axis (4:2:0 or 4:4:4)
#: and the OpenCV conversion (None: 4:4:4, converted by :data:`_YUV444_TO_RGB`). Chroma rows are
#: ``step`` bytes apart in 4:2:0 (as Foxglove's ``nv12`` defines it) and ``2 * step`` in 4:4:4
#: (libcamera's ``NV24``, which ROS 2's camera_ros publishes with its luma stride as ``step``).
_SEMI_PLANAR: dict[str, tuple[int, int | None]] = {
    "nv12": (2, cv2.COLOR_YUV2RGB_NV12),
    "nv21": (2, cv2.COLOR_YUV2RGB_NV21),
    "nv24": (1, None),
}
#: Studio-range luma (16-235, what cameras and video send) to full range (0-255), rounded.
STUDIO_TO_FULL = np.clip(np.round((np.arange(256) - 16) * (255 / 219)), 0, 255).astype(np.uint8)
#: BT.601 studio-range Y'CbCr (Y, U, V) to RGB with offsets, the coefficients of OpenCV's own
#: 4:2:0 conversions (``ITUR_BT_601_*``), so that nv24 and nv12 of one picture give one image.
_YUV444_TO_RGB = np.array([
    [1.164, 0.0, 1.596, -1.164 * 16 - 1.596 * 128],
    [1.164, -0.391, -0.813, -1.164 * 16 + (0.391 + 0.813) * 128],
    [1.164, 2.018, 0.0, -1.164 * 16 - 2.018 * 128],
])

_REDUCED_COLOR = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
                  8: cv2.IMREAD_REDUCED_COLOR_8}
_REDUCED_GRAY = {1: cv2.IMREAD_GRAYSCALE, 2: cv2.IMREAD_REDUCED_GRAYSCALE_2,
                 4: cv2.IMREAD_REDUCED_GRAYSCALE_4, 8: cv2.IMREAD_REDUCED_GRAYSCALE_8}
# OpenCV >= 4.10 can hand back RGB directly, saving a colour conversion per frame.
_RGB_FLAG: int = int(getattr(cv2, "IMREAD_COLOR_RGB", 0))


@dataclass(frozen=True)
class Decoded:
    """What one image message decodes to.

    Attributes
    ----------
    image : (H, W) or (H, W, 3) uint8 or None
        Intensity image (RGB for colour); None for a depth message.
    depth : (H, W) float32 or None
        Depth in metres, NaN = invalid; None for an intensity message.
    """

    image: np.ndarray | None
    depth: np.ndarray | None


def is_supported_raw(encoding: str) -> bool:
    """Tell whether :func:`decode_raw` can decode ``encoding``.

    Parameters
    ----------
    encoding : str
        A ``sensor_msgs/Image`` encoding, e.g. ``rgb8`` or ``16UC1``.

    Returns
    -------
    bool
        True when the encoding is one topolog decodes.
    """
    return encoding in _RAW_LAYOUT


def check_reduce(reduce: int) -> None:
    """Raise :class:`DecodeError` unless ``reduce`` is one of :data:`REDUCE_FACTORS`."""
    if reduce not in REDUCE_FACTORS:
        raise DecodeError(f"reduce must be one of {REDUCE_FACTORS}, got {reduce!r}")


def _check_pixels(width: int, height: int) -> None:
    if width <= 0 or height <= 0:
        raise DecodeError(f"image header claims {width}x{height} pixels")
    if width * height > MAX_PIXELS:
        raise DecodeError(
            f"image header claims {width}x{height} pixels, above the {MAX_PIXELS} pixel cap"
        )


def _check_plausible(data: memoryview, size: tuple[int, int], what: str) -> None:
    """Refuse a JPEG/PNG header claiming more pixels than its payload can encode.

    The limits are :data:`MAX_JPEG_PIXELS_PER_BYTE` and :data:`MAX_PNG_RATIO`: never allocate for
    a lie.

    Raises
    ------
    DecodeError
        When the claimed size is beyond what the payload can hold.
    """
    width, height = size
    n = len(data)
    if _is_png(data):
        bit_depth, colour = data[24], data[25]
        channels = _PNG_CHANNELS.get(colour, 4)
        row = 1 + -(-(width * channels * max(int(bit_depth), 1)) // 8)
        if height * row > MAX_PNG_RATIO * n:
            raise DecodeError(
                f"{what} header claims {width}x{height} pixels, more than its {n} bytes can hold"
            )
        return
    marker = _jpeg_sof(data)
    if marker is not None and marker not in _JPEG_ARITHMETIC and (
        width * height > MAX_JPEG_PIXELS_PER_BYTE * n
    ):
        raise DecodeError(
            f"{what} header claims {width}x{height} pixels, more than its {n} bytes can hold"
        )


def reduced_size(width: int, height: int, reduce: int) -> tuple[int, int]:
    """Size ``(width, height)`` of an image decoded at 1/``reduce`` (rounded up like libjpeg)."""
    return -(-width // reduce), -(-height // reduce)


def shrink_image(image: np.ndarray, reduce: int) -> np.ndarray:
    """Area-average an ``(H, W)`` or ``(H, W, C)`` image to 1/``reduce`` (:func:`reduced_size`)."""
    if reduce == 1:
        return image
    h, w = image.shape[:2]
    nw, nh = reduced_size(w, h, reduce)
    return cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)


def _shrink_depth(depth: np.ndarray, reduce: int) -> np.ndarray:
    # Nearest sampling: averaging would blend invalid (NaN) pixels and depth edges into false
    # depths.
    if reduce == 1:
        return depth
    return np.ascontiguousarray(depth[::reduce, ::reduce])


#: Range in metres spanned by the gray levels of :func:`depth_image` (the bubble descriptor's
#: default ``depth_max``, the range it maps to the full deformation).
DEPTH_IMAGE_RANGE_M = 8.0


def depth_image(depth: np.ndarray) -> np.ndarray:
    """Render the image of a depth stream read on its own (a ToF or depth-only camera).

    Gray levels are proximity on a fixed scale, the same for every frame of every stream, so that
    a descriptor of it changes with the scene and not with the frame's own depth range:
    ``255 * (1 - depth / DEPTH_IMAGE_RANGE_M)``, clipped to [0, 255]. Near is bright; invalid
    depth (NaN, <= 0) and anything beyond :data:`DEPTH_IMAGE_RANGE_M` is black.

    Parameters
    ----------
    depth : (H, W) float32
        Metres, NaN where invalid.

    Returns
    -------
    (H, W) uint8
    """
    d = np.asarray(depth, np.float32)
    with np.errstate(invalid="ignore"):
        valid = d > 0
        level = np.float32(255.0) * (np.float32(1.0) - d / np.float32(DEPTH_IMAGE_RANGE_M))
    level = np.where(valid & np.isfinite(level), level, np.float32(0.0))
    return np.clip(level + np.float32(0.5), 0.0, 255.0).astype(np.uint8)


def _mm_to_metres(raw: np.ndarray) -> np.ndarray:
    depth = raw.astype(np.float32)
    depth *= np.float32(0.001)
    depth[raw == 0] = np.nan
    return depth


def _metres(raw: np.ndarray) -> np.ndarray:
    depth = np.array(raw, dtype=np.float32, copy=True)
    depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
    return depth


def decode_raw(
    encoding: str,
    width: int,
    height: int,
    step: int,
    is_bigendian: bool,
    data: bytes | memoryview,
    *,
    reduce: int = 1,
    gray: bool = False,
) -> Decoded:
    """Decode a raw image buffer (``sensor_msgs/Image`` or ``foxglove.RawImage``).

    Parameters
    ----------
    encoding : str
        ROS encoding string (``rgb8``, ``16UC1``, ``bayer_rggb8``, ``yuv422``...).
    width, height : int
        Size in pixels from the message header.
    step : int
        Bytes per row, including padding (0 means tightly packed).
    is_bigendian : bool
        Byte order of 16- and 32-bit samples (ignored for 8-bit encodings).
    data : (step * height,) bytes
        The pixel buffer.
    reduce : {1, 2, 4, 8}
        Return the image at 1/``reduce`` of its size (area averaging; depth is subsampled).
    gray : bool
        Return a colour image as ``(H, W) uint8`` luma (no effect on gray images and depth).

    Returns
    -------
    Decoded
        ``image`` (H, W) or (H, W, 3) uint8 RGB, or ``depth`` (H, W) float32 metres.

    Raises
    ------
    DecodeError
        Unsupported encoding, absurd size, or a buffer shorter than the header says.
    """
    layout = _RAW_LAYOUT.get(encoding)
    if layout is None:
        raise DecodeError(f"unsupported image encoding {quoted(encoding)}")
    bpp, channels = layout
    _check_pixels(width, height)
    if encoding in _SEMI_PLANAR:
        return _decode_semi_planar(encoding, width, height, step, data, reduce, gray)
    if encoding in _YUV and width % 2:
        # 4:2:2 shares one chroma pair between two pixels: an odd width cannot be laid out.
        raise DecodeError(f"{encoding} image width must be even, got {width}")
    row = width * bpp
    if step == 0:
        step = row
    if step < row:
        raise DecodeError(f"{encoding} image row step {step} is shorter than {width} pixels")
    # The last row may come without its padding; anything shorter is a broken message.
    need = step * (height - 1) + row
    if len(data) < need:
        raise DecodeError(
            f"{encoding} {width}x{height} image needs {need} bytes of data, message has {len(data)}"
        )
    try:
        return _decode_rows(encoding, width, height, step, row, need, bpp, channels,
                            is_bigendian, data, reduce, gray)
    except cv2.error as error:
        raise DecodeError(
            f"{encoding} {width}x{height} image could not be converted ({_cv_reason(error)})"
        ) from None


def _decode_rows(encoding: str, width: int, height: int, step: int, row: int, need: int,
                 bpp: int, channels: int, is_bigendian: bool, data: bytes | memoryview,
                 reduce: int, gray: bool) -> Decoded:
    buf = np.frombuffer(data, dtype=np.uint8, count=need)
    if step == row:
        rows = buf.reshape(height, row)
    else:
        rows = np.lib.stride_tricks.as_strided(buf, shape=(height, row), strides=(step, 1))

    eight = _SIXTEEN_BIT.get(encoding)
    if eight is not None:
        # 16-bit colour or Bayer: keep the high byte of each sample, then decode as 8-bit
        dtype = np.dtype(np.uint16).newbyteorder(">" if is_bigendian else "<")
        high = (np.ascontiguousarray(rows).view(dtype) >> 8).astype(np.uint8)
        return _decode_rows(eight, width, height, row // 2, row // 2, high.size, bpp // 2,
                            channels, False, memoryview(high.reshape(-1)), reduce, gray)

    if bpp == 2 and channels == 1 or encoding == "32FC1":
        dtype = np.dtype(np.uint16 if bpp == 2 else np.float32)
        dtype = dtype.newbyteorder(">" if is_bigendian else "<")
        samples = np.ascontiguousarray(rows).view(dtype).reshape(height, width)
        if encoding == "mono16":
            image = (samples >> 8).astype(np.uint8)
            return Decoded(shrink_image(image, reduce), None)
        if encoding == "16UC1":
            return Decoded(None, _shrink_depth(_mm_to_metres(samples), reduce))
        return Decoded(None, _shrink_depth(_metres(samples), reduce))

    if channels == 1:
        # One copy at most: the frame must not pin the (possibly chunk-sized) message buffer.
        plane = np.ascontiguousarray(rows)
        if encoding in _BAYER:
            image = cv2.cvtColor(plane, _BAYER[encoding])
        else:
            image = plane.copy() if step == row else plane
    else:
        pixels = np.ascontiguousarray(rows).reshape(height, width, channels)
        if encoding in ("rgb8",):
            image = pixels.copy() if step == row else pixels
        elif encoding in ("bgr8", "8UC3"):
            image = cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)
        elif encoding == "rgba8":
            image = cv2.cvtColor(pixels, cv2.COLOR_RGBA2RGB)
        elif encoding in ("bgra8", "8UC4"):
            image = cv2.cvtColor(pixels, cv2.COLOR_BGRA2RGB)
        else:  # YUV 4:2:2
            image = cv2.cvtColor(pixels, _YUV[encoding])
    if gray and image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    return Decoded(shrink_image(image, reduce), None)


def _decode_semi_planar(encoding: str, width: int, height: int, step: int,
                        data: bytes | memoryview, reduce: int, gray: bool) -> Decoded:
    """Decode ``nv12``, ``nv21`` or ``nv24`` (:data:`_SEMI_PLANAR`); gray is the luma plane."""
    sub, code = _SEMI_PLANAR[encoding]
    if sub == 2 and (width % 2 or height % 2):
        # 4:2:0 shares one chroma pair between 2x2 pixels: an odd side cannot be laid out.
        raise DecodeError(f"{encoding} image width and height must be even, got {width}x{height}")
    if step == 0:
        step = width
    if step < width:
        raise DecodeError(f"{encoding} image row step {step} is shorter than {width} pixels")
    chroma_step, chroma_rows, chroma_row = 2 * step // sub, height // sub, 2 * width // sub
    # The last chroma row may come without its padding, as the last row of any raw image.
    need = step * height + chroma_step * (chroma_rows - 1) + chroma_row
    if len(data) < need:
        raise DecodeError(
            f"{encoding} {width}x{height} image needs {need} bytes of data, message has {len(data)}"
        )
    buf = np.frombuffer(data, dtype=np.uint8, count=need)
    luma = np.lib.stride_tricks.as_strided(buf, shape=(height, width), strides=(step, 1))
    if gray:
        # The luma plane is the picture's gray, as the video path reads it: no chroma touched.
        return Decoded(shrink_image(cv2.LUT(np.ascontiguousarray(luma), STUDIO_TO_FULL), reduce),
                       None)
    chroma = np.lib.stride_tricks.as_strided(
        buf[step * height:], shape=(chroma_rows, chroma_row), strides=(chroma_step, 1))
    try:
        if code is not None:
            image = cv2.cvtColor(np.vstack([luma, chroma]), code)
        else:
            yuv = np.dstack([luma, chroma.reshape(height, width, 2)])
            image = cv2.transform(yuv, _YUV444_TO_RGB)
    except cv2.error as error:
        raise DecodeError(
            f"{encoding} {width}x{height} image could not be converted ({_cv_reason(error)})"
        ) from None
    return Decoded(shrink_image(image, reduce), None)


# --------------------------------------------------------------------------------- compressed
@dataclass(frozen=True)
class CompressedFormat:
    """A parsed ``CompressedImage.format`` string.

    Attributes
    ----------
    codec : str
        ``jpeg``, ``png``, ``webp``, ``compressedDepth`` or another (unsupported) name.
    source_encoding : str
        Encoding of the image before compression (``rgb8``, ``mono8``, ``16UC1``) or ``""``.
    is_depth : bool
        True for depth payloads (``16UC1``/``32FC1`` sources, compressedDepth).
    supported : bool
    """

    codec: str
    source_encoding: str
    is_depth: bool
    supported: bool


_CODECS = ("jpeg", "jpg", "png", "webp", "tiff", "bmp")


def parse_format(fmt: str) -> CompressedFormat:
    """Parse ``CompressedImage.format`` into a :class:`CompressedFormat`.

    Formats look like ``jpeg``, ``rgb8; jpeg compressed bgr8`` or ``16UC1; compressedDepth png``.

    Parameters
    ----------
    fmt : str
        The message's ``format`` string.

    Returns
    -------
    CompressedFormat
        The parsed format.
    """
    text = fmt.strip()
    source, _, rest = text.partition(";")
    if not rest:
        # a bare codec name ("jpeg", "png"), as foxglove.CompressedImage and image_transport use
        rest, source = source, ""
    source = source.strip()
    words = rest.strip().lower().split()
    if "compresseddepth" in words:
        return CompressedFormat("compressedDepth", source or "16UC1", True, source in ("", "16UC1",
                                                                                      "32FC1"))
    codec = next((w for w in words if w in _CODECS), words[0] if words else "")
    codec = "jpeg" if codec == "jpg" else codec
    is_depth = source in DEPTH_ENCODINGS
    supported = codec in _CODECS and (not is_depth or codec == "png" or codec == "tiff")
    return CompressedFormat(codec, source, is_depth, supported)


# PNG colour type -> channels (gray, RGB, palette, gray + alpha, RGBA)
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}
# SOFn markers of arithmetic-coded JPEGs
_JPEG_ARITHMETIC = frozenset({0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF})


def _is_png(data: memoryview) -> bool:
    return len(data) >= 26 and bytes(data[:8]) == b"\x89PNG\r\n\x1a\n"


def _jpeg_frame(data: memoryview) -> tuple[int, int, int] | None:
    # Walk the marker segments up to the first SOFn frame header (a few hundred bytes in practice):
    # (marker, width, height).
    n = len(data)
    i = 2
    while i + 9 < n:
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker == 0xFF:
            i += 1
            continue
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            height, width = struct.unpack_from(">HH", data, i + 5)
            return marker, width, height
        (length,) = struct.unpack_from(">H", data, i + 2)
        i += 2 + length
    return None


def _jpeg_sof(data: memoryview) -> int | None:
    if len(data) < 4 or data[0] != 0xFF or data[1] != 0xD8:
        return None
    frame = _jpeg_frame(data)
    return None if frame is None else frame[0]


def compressed_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """``(width, height)`` read from a JPEG/PNG header without decoding, None when not found."""
    mv = memoryview(data)
    if len(mv) >= 24 and bytes(mv[:8]) == b"\x89PNG\r\n\x1a\n":
        width, height = struct.unpack_from(">II", mv, 16)
        return width, height
    if len(mv) >= 4 and mv[0] == 0xFF and mv[1] == 0xD8:
        frame = _jpeg_frame(mv)
        return None if frame is None else (frame[1], frame[2])
    return None


def check_header(data: bytes | memoryview, what: str = "image") -> tuple[int, int] | None:
    """Read the ``(width, height)`` a JPEG/PNG header claims, after checking it is not absurd.

    Parameters
    ----------
    data : bytes or memoryview
        The compressed payload.
    what : str, default "image"
        Named in errors.

    Returns
    -------
    (int, int) or None
        ``(width, height)``; None when no JPEG/PNG header is found.

    Raises
    ------
    DecodeError
        An empty payload, a size of 0 or above :data:`MAX_PIXELS`, or more pixels than the payload
        can encode (:data:`MAX_JPEG_PIXELS_PER_BYTE`, :data:`MAX_PNG_RATIO`).
    """
    mv = memoryview(data)
    if len(mv) == 0:
        raise DecodeError(f"empty {what} payload (0 bytes)")
    size = compressed_size(mv)
    if size is not None:
        _check_pixels(*size)
        _check_plausible(mv, size, what)
    return size


def _imdecode(data: bytes | memoryview, flags: int, what: str) -> np.ndarray:
    check_header(data, what)
    try:
        out = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), flags)
    except cv2.error as error:
        raise DecodeError(
            f"corrupt {what} data ({len(data)} bytes) could not be decoded ({_cv_reason(error)})"
        ) from None
    if out is None:
        raise DecodeError(f"corrupt {what} data ({len(data)} bytes) could not be decoded")
    return out


def _cv_reason(error: Exception) -> str:
    """Cut an OpenCV error down to a one-line reason (its text spans lines and names C++ files).

    Parameters
    ----------
    error : Exception
        The error ``cv2`` raised.

    Returns
    -------
    str
        The reason, at most 120 characters.
    """
    text = str(error).strip().splitlines()
    last = text[-1] if text else type(error).__name__
    return last.split(") ", 1)[-1][:120] if "error: (" in last else last[:120]


def _decode_compressed_depth(source: str, data: memoryview, reduce: int) -> np.ndarray:
    # compressed_depth_image_transport prefixes a 12-byte ConfigHeader: int32 format (0 = inverse
    # depth PNG, 1 = PNG, 2 = RVL) and float32 depthQuantA, depthQuantB used for 32FC1 only.
    if len(data) < 12:
        raise DecodeError(f"compressedDepth payload of {len(data)} bytes has no 12-byte header")
    fmt, quant_a, quant_b = struct.unpack_from("<iff", data, 0)
    if fmt == 2:
        raise DecodeError("compressedDepth RVL payloads are not supported (only PNG)")
    raw = _imdecode(data[12:], cv2.IMREAD_UNCHANGED, "compressedDepth PNG")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise DecodeError(
            f"compressedDepth PNG holds {raw.dtype} x{raw.ndim}, expected 16-bit gray"
        )
    if source == "32FC1":
        # Inverse-depth quantisation: depth = A / (q - B), q == 0 means no measurement.
        q = raw.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.float32(quant_a) / (q - np.float32(quant_b))
        depth[raw == 0] = np.nan
        return _shrink_depth(depth.astype(np.float32, copy=False), reduce)
    return _shrink_depth(_mm_to_metres(raw), reduce)


def decode_compressed(fmt: str | CompressedFormat, data: bytes | memoryview, *,
                      reduce: int = 1, gray: bool = False) -> Decoded:
    """Decode a compressed image payload.

    The payload is that of a ``sensor_msgs/CompressedImage`` or a ``foxglove.CompressedImage``.

    Parameters
    ----------
    fmt : str or CompressedFormat
        The message's ``format`` string, or its parsed form (cache it per stream).
    data : bytes
        The compressed payload.
    reduce : {1, 2, 4, 8}
        Decode at 1/``reduce`` size (``cv2.IMREAD_REDUCED_*`` for 8-bit images; depth is
        subsampled).
    gray : bool
        Decode a colour image straight to ``(H, W) uint8`` luma (libjpeg then skips the colour
        planes: about half the cost of a colour decode plus a conversion).

    Returns
    -------
    Decoded
        ``image`` (H, W) uint8 for mono sources, (H, W, 3) uint8 RGB otherwise, or ``depth``
        (H, W) float32 metres for 16UC1/32FC1 and compressedDepth payloads.

    Raises
    ------
    DecodeError
        Unsupported codec, absurd size, or corrupt data.
    """
    parsed = parse_format(fmt) if isinstance(fmt, str) else fmt
    if not parsed.supported:
        raise DecodeError(f"unsupported compressed image format {quoted(str(fmt))}")
    mv = memoryview(data)
    if parsed.codec == "compressedDepth":
        return Decoded(None, _decode_compressed_depth(parsed.source_encoding, mv, reduce))
    if parsed.is_depth:
        raw = _imdecode(mv, cv2.IMREAD_UNCHANGED, f"{parsed.codec} depth")
        if raw.ndim != 2 or raw.dtype not in (np.uint16, np.float32):
            raise DecodeError(f"{parsed.codec} depth image holds {raw.dtype} x{raw.ndim}")
        depth = _mm_to_metres(raw) if raw.dtype == np.uint16 else _metres(raw)
        return Decoded(None, _shrink_depth(depth, reduce))
    mono = parsed.source_encoding in ("mono8", "mono16", "8UC1")
    if mono or gray:
        return Decoded(_imdecode(mv, _REDUCED_GRAY[reduce], parsed.codec), None)
    if _RGB_FLAG:
        flags = (_REDUCED_COLOR[reduce] & ~cv2.IMREAD_COLOR) | _RGB_FLAG
        return Decoded(_imdecode(mv, flags, parsed.codec), None)
    bgr = _imdecode(mv, _REDUCED_COLOR[reduce], parsed.codec)
    return Decoded(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), None)
