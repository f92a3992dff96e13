"""Pixel decoders: every raw encoding, byte order, row padding, reduce, size checks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tests.paths import FIXTURES
from topolog.errors import DecodeError
from topolog.recording.images import (
    MAX_PIXELS,
    compressed_size,
    decode_compressed,
    decode_raw,
    parse_format,
)


def _raw(encoding: str, array: np.ndarray, pad: int = 0, big: bool = False):  # type: ignore[no-untyped-def]
    a = np.ascontiguousarray(array)
    if big:
        a = a.astype(a.dtype.newbyteorder(">"))
    h, w = a.shape[:2]
    rows = a.reshape(h, -1).view(np.uint8)
    rows = np.concatenate([rows, np.full((h, pad), 0xAB, np.uint8)], axis=1)
    return decode_raw(encoding, w, h, rows.shape[1], big, rows.tobytes())


images = hnp.arrays(np.uint8, st.tuples(st.integers(1, 9), st.integers(1, 9), st.just(3)))


@settings(max_examples=60, deadline=None)
@given(img=images, pad=st.integers(0, 5))
def test_colour_orders_and_padding_agree(img: np.ndarray, pad: int) -> None:
    rgb = _raw("rgb8", img, pad).image
    np.testing.assert_array_equal(rgb, img)
    np.testing.assert_array_equal(_raw("bgr8", img[:, :, ::-1], pad).image, img)
    alpha = np.dstack([img, np.full(img.shape[:2], 9, np.uint8)])
    np.testing.assert_array_equal(_raw("rgba8", alpha, pad).image, img)
    np.testing.assert_array_equal(_raw("bgra8", alpha[:, :, [2, 1, 0, 3]], pad).image, img)


@settings(max_examples=60, deadline=None)
@given(depth=hnp.arrays(np.uint16, st.tuples(st.integers(1, 8), st.integers(1, 8))),
       pad=st.integers(0, 3), big=st.booleans())
def test_16uc1_is_millimetres_in_either_byte_order(depth: np.ndarray, pad: int, big: bool) -> None:
    out = _raw("16UC1", depth, 2 * pad, big).depth
    assert out is not None and out.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(out), depth == 0)
    np.testing.assert_allclose(out[depth > 0], depth[depth > 0] * np.float32(0.001), rtol=1e-6)


def test_32fc1_and_mono16_byte_order() -> None:
    depth = np.array([[1.5, 0.0], [np.inf, 2.25]], np.float32)
    for big in (False, True):
        out = _raw("32FC1", depth, big=big).depth
        assert out is not None
        np.testing.assert_array_equal(out, [[1.5, np.nan], [np.nan, 2.25]])
        mono = np.array([[0x1234, 0xFF00]], np.uint16)
        np.testing.assert_array_equal(_raw("mono16", mono, big=big).image, [[0x12, 0xFF]])


SIXTEEN_BIT = {"rgb16": ("rgb8", 3), "bgr16": ("bgr8", 3), "rgba16": ("rgba8", 4),
               "bgra16": ("bgra8", 4), "bayer_rggb16": ("bayer_rggb8", 1),
               "bayer_bggr16": ("bayer_bggr8", 1), "bayer_gbrg16": ("bayer_gbrg8", 1),
               "bayer_grbg16": ("bayer_grbg8", 1)}


@pytest.mark.parametrize("encoding", list(SIXTEEN_BIT))
@settings(max_examples=25, deadline=None)
@given(data=st.data(), pad=st.integers(0, 3), big=st.booleans(), gray=st.booleans())
def test_16_bit_colour_and_bayer_decode_as_their_high_bytes(
    encoding: str, data: st.DataObject, pad: int, big: bool, gray: bool
) -> None:
    """Like mono16: the 8-bit image of each sample's high byte, whatever its low byte."""
    eight, channels = SIXTEEN_BIT[encoding]
    h, w = data.draw(st.integers(2, 8)), data.draw(st.integers(1, 4)) * 2  # Bayer: even sizes
    shape = (h, w, channels) if channels > 1 else (h, w)
    high = data.draw(hnp.arrays(np.uint8, shape))
    low = data.draw(hnp.arrays(np.uint8, shape))
    samples = (high.astype(np.uint16) << 8) | low
    a = samples.astype(samples.dtype.newbyteorder(">")) if big else samples
    rows = np.ascontiguousarray(a).reshape(h, -1).view(np.uint8)
    rows = np.concatenate([rows, np.full((h, 2 * pad), 0xAB, np.uint8)], axis=1)
    got = decode_raw(encoding, w, h, rows.shape[1], big, rows.tobytes(), gray=gray).image
    want = decode_raw(eight, w, h, w * channels, False, high.tobytes(), gray=gray).image
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("pattern", ["rggb", "bggr", "gbrg", "grbg"])
def test_bayer_patterns_recover_a_flat_colour(pattern: str) -> None:
    colour = {"r": 200, "g": 120, "b": 40}
    mosaic = np.zeros((8, 8), np.uint8)
    for (dy, dx), c in zip([(0, 0), (0, 1), (1, 0), (1, 1)], pattern, strict=True):
        mosaic[dy::2, dx::2] = colour[c]
    image = _raw(f"bayer_{pattern}8", mosaic).image
    assert image is not None and image.shape == (8, 8, 3)
    np.testing.assert_array_equal(image[3:5, 3:5].reshape(-1, 3)[0], [200, 120, 40])


@pytest.mark.parametrize(("encoding", "order"), [("uyvy", "uyvy"), ("yuv422", "uyvy"),
                                                 ("yuyv", "yuyv"), ("yuv422_yuy2", "yuyv")])
def test_yuv422_neutral_chroma_gives_gray(encoding: str, order: str) -> None:
    y = np.arange(16, 48, dtype=np.uint8).reshape(4, 8)
    packed = np.zeros((4, 8, 2), np.uint8)
    luma, chroma = (1, 0) if order == "uyvy" else (0, 1)
    packed[:, :, luma] = y
    packed[:, :, chroma] = 128
    image = _raw(encoding, packed).image
    assert image is not None
    expected = cv2.cvtColor(packed, cv2.COLOR_YUV2RGB_UYVY if order == "uyvy"
                            else cv2.COLOR_YUV2RGB_YUYV)
    np.testing.assert_array_equal(image, expected)
    assert np.abs(image[:, :, 0].astype(int) - image[:, :, 2]).max() <= 1  # gray: R == B


def _semi_planar(rgb: np.ndarray, encoding: str, pad: int = 0) -> tuple[int, bytes]:
    """``rgb`` as ``nv12``, ``nv21`` or ``nv24`` (4:4:4 chroma repeated over 2x2), rows padded."""
    h, w = rgb.shape[:2]
    i420 = cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420)
    y = i420[:h]
    u = i420[h:h + h // 4].reshape(h // 2, w // 2)
    v = i420[h + h // 4:].reshape(h // 2, w // 2)
    first, second = (v, u) if encoding == "nv21" else (u, v)
    chroma = np.dstack([first, second])  # (h/2, w/2, 2) interleaved pairs
    if encoding == "nv24":
        chroma = chroma.repeat(2, axis=0).repeat(2, axis=1)
    step = w + pad
    luma = np.pad(y, ((0, 0), (0, pad)), constant_values=0xAB)
    rows = chroma.reshape(chroma.shape[0], -1)
    chroma_step = 2 * step if encoding == "nv24" else step
    rows = np.pad(rows, ((0, 0), (0, chroma_step - rows.shape[1])), constant_values=0xAB)
    return step, luma.tobytes() + rows.tobytes()


@pytest.mark.parametrize("pad", [0, 6])
def test_semi_planar_yuv_decodes_as_opencv_converts_it_and_gray_is_the_luma(pad: int) -> None:
    """nv12 (Foxglove, Jetson), nv21 and nv24 (ROS 2): one picture, one image, padded or not."""
    bgr = cv2.imread(str(FIXTURES / "real" / "rtabmap" / "samples" / "1.jpg"))
    rgb = cv2.cvtColor(cv2.resize(bgr, (96, 72), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    step, data = _semi_planar(rgb, "nv12")
    expected = cv2.cvtColor(np.frombuffer(data, np.uint8).reshape(108, 96), cv2.COLOR_YUV2RGB_NV12)
    assert np.abs(expected.astype(int) - rgb).mean() < 4  # the conversion is the usual one
    y = np.frombuffer(data, np.uint8)[: 96 * 72].reshape(72, 96)
    for encoding in ("nv12", "nv21", "nv24"):
        step, data = _semi_planar(rgb, encoding, pad)
        colour = decode_raw(encoding, 96, 72, step, False, data).image
        assert colour is not None and colour.shape == (72, 96, 3)
        # nv24 converts 4:4:4 with OpenCV's 4:2:0 coefficients: the same picture within rounding
        assert np.abs(colour.astype(int) - expected).max() <= (1 if encoding == "nv24" else 0)
        gray = decode_raw(encoding, 96, 72, step, False, data, gray=True).image
        assert gray is not None and gray.shape == (72, 96)
        studio = np.clip(np.round((y.astype(float) - 16) * 255 / 219), 0, 255)
        np.testing.assert_array_equal(gray, studio)
        assert np.abs(gray.astype(int) - cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)).mean() < 2
        reduced = decode_raw(encoding, 96, 72, step, False, data, reduce=4).image
        assert reduced is not None and reduced.shape == (18, 24, 3)
        # the last row's padding may be missing, as for any raw image
        short = data[: len(data) - (2 * pad if encoding == "nv24" else pad)]
        np.testing.assert_array_equal(decode_raw(encoding, 96, 72, step, False, short).image,
                                      colour)


def test_semi_planar_yuv_refuses_odd_sides_and_short_buffers() -> None:
    with pytest.raises(DecodeError, match="nv12 image width and height must be even, got 95x72"):
        decode_raw("nv12", 95, 72, 96, False, bytes(96 * 108))
    with pytest.raises(DecodeError, match="nv21 image width and height must be even, got 96x71"):
        decode_raw("nv21", 96, 71, 96, False, bytes(96 * 108))
    with pytest.raises(DecodeError, match="nv12 96x72 image needs 10368 bytes of data, message "
                                          "has 10367"):
        decode_raw("nv12", 96, 72, 96, False, bytes(10367))
    with pytest.raises(DecodeError, match="nv24 image row step 90 is shorter than 96 pixels"):
        decode_raw("nv24", 96, 72, 90, False, bytes(96 * 72 * 3))
    # 4:4:4 has a chroma pair per pixel: any size, and twice the luma's bytes of chroma
    image = decode_raw("nv24", 5, 3, 0, False, bytes([16] * 15 + [128] * 30)).image
    assert image is not None and image.shape == (3, 5, 3) and int(image.max()) == 0
    with pytest.raises(DecodeError, match="nv24 5x3 image needs 45 bytes"):
        decode_raw("nv24", 5, 3, 0, False, bytes(44))


def test_reduce_matches_reduced_jpeg_decode_size() -> None:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (37, 50, 3), dtype=np.uint8)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    for r in (2, 4, 8):
        raw = _raw("rgb8", img)
        reduced = decode_raw("rgb8", 50, 37, 150, False, img.tobytes(), reduce=r).image
        comp = decode_compressed("jpeg", jpeg, reduce=r).image
        assert raw.image is not None and reduced is not None and comp is not None
        assert reduced.shape == comp.shape, r
        depth = decode_raw("16UC1", 50, 37, 100, False, bytes(37 * 100), reduce=r).depth
        assert depth is not None and depth.shape == reduced.shape[:2]


def test_sizes_are_checked_before_allocating() -> None:
    with pytest.raises(DecodeError, match="pixel cap"):
        decode_raw("rgb8", 20_000, 20_000, 60_000, False, b"\x00" * 10)
    with pytest.raises(DecodeError, match="needs"):
        decode_raw("mono8", 10, 10, 10, False, b"\x00" * 99)
    with pytest.raises(DecodeError, match="step"):
        decode_raw("rgb8", 10, 10, 20, False, b"\x00" * 300)
    with pytest.raises(DecodeError, match="unsupported"):
        decode_raw("64FC1", 4, 4, 32, False, b"\x00" * 128)
    # a PNG header claiming 10^5 x 10^5 is refused without decoding
    png = bytearray(cv2.imencode(".png", np.zeros((2, 2), np.uint8))[1].tobytes())
    png[16:24] = (100_000).to_bytes(4, "big") * 2
    assert compressed_size(bytes(png)) == (100_000, 100_000)
    assert 100_000 * 100_000 > MAX_PIXELS
    with pytest.raises(DecodeError, match="pixel cap"):
        decode_compressed("png", bytes(png))


@pytest.mark.parametrize(("fmt", "codec", "source", "depth", "ok"), [
    ("jpeg", "jpeg", "", False, True),
    ("rgb8; jpeg compressed bgr8", "jpeg", "rgb8", False, True),
    ("mono8; jpeg compressed ", "jpeg", "mono8", False, True),
    ("16UC1; png compressed ", "png", "16UC1", True, True),
    ("16UC1; compressedDepth png", "compressedDepth", "16UC1", True, True),
    ("32FC1; compressedDepth", "compressedDepth", "32FC1", True, True),
    ("h264", "h264", "", False, False),
    ("16UC1; jpeg compressed ", "jpeg", "16UC1", True, False),
])
def test_format_strings(fmt: str, codec: str, source: str, depth: bool, ok: bool) -> None:
    parsed = parse_format(fmt)
    assert (parsed.codec, parsed.source_encoding, parsed.is_depth, parsed.supported) == (
        codec, source, depth, ok)


def test_compressed_depth_32fc1_inverse_quantisation() -> None:
    # compressed_depth_image_transport stores q = A / d + B for 32FC1; 0 means no measurement
    a, b = 100.0, -10.0
    depth = np.array([[0.5, 1.0], [2.0, 4.0]], np.float32)
    q = np.round(a / depth + b).astype(np.uint16)
    q[1, 1] = 0
    header = np.array([0], "<i4").tobytes() + np.array([a, b], "<f4").tobytes()
    payload = header + cv2.imencode(".png", q)[1].tobytes()
    out = decode_compressed("32FC1; compressedDepth png", payload).depth
    assert out is not None
    np.testing.assert_allclose(out[~np.isnan(out)], depth.ravel()[:3], rtol=1e-5)
    assert np.isnan(out[1, 1])
