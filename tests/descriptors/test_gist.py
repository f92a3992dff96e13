"""Panoramic GIST-18: the formula, yaw-roll invariance, normalisation and the descriptor class."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from topolog.camera import CameraModel
from topolog.descriptors import GIST_DIMENSION_BANDS, Descriptor, PanoramicGist, panoramic_gist
from topolog.descriptors.gist import _padded_shape
from topolog.errors import DescriptorError


def _reference_gist(gray: np.ndarray, *, pad_rows: int, pad_cols: int, energy: bool) -> np.ndarray:
    """Straight float64 transcription of the formula: full spectrum, full filters, mean."""
    x = gray.astype(np.float64)
    x = (x - x.mean()) / x.std()
    padded = np.zeros((pad_rows, pad_cols))
    padded[: x.shape[0], : x.shape[1]] = x
    mag = np.abs(np.fft.fft2(padded)) / np.sqrt(x.size)
    if energy:
        mag = mag**2
    fy = np.fft.fftfreq(pad_rows)[:, None] * np.ones((1, pad_cols))
    fx = np.fft.fftfreq(pad_cols)[None, :] * np.ones((pad_rows, 1))
    f = np.hypot(fx, fy)
    theta = np.arctan2(fy, fx)
    values = []
    for f0 in (0.3, 0.3 / 1.85, 0.3 / 1.85**2):
        for j in range(6):
            d = np.angle(np.exp(1j * (theta + np.pi * j / 6)))  # wrap to [-pi, pi]
            g = np.exp(-3.5 * (f / f0 - 1) ** 2 - 2 * np.pi * (36 / 64) * d**2)
            values.append((g * mag).mean())
    return np.array(values)


def _smooth_image(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    import cv2

    noise = rng.integers(0, 256, shape).astype(np.uint8)
    return cv2.GaussianBlur(noise, (0, 0), 1.2)


def _smallest_even_5_smooth(n: int) -> int:
    """By search, not by cv2: the smallest even m >= n whose only prime factors are 2, 3 and 5."""
    m = n + n % 2
    while True:
        rest = m
        for p in (2, 3, 5):
            while rest % p == 0:
                rest //= p
        if rest == 1:
            return m
        m += 2


# Padded sizes at pad_factor 2, by hand: rows (and the columns of a perspective image) go to the
# smallest even 2^a 3^b 5^c >= twice the size; a panorama's columns are never padded.
#   64 rows -> 128 = 2^7;  48 -> 96 = 2^5 * 3;  80 columns -> 160 = 2^5 * 5;  40 -> 80 = 2^4 * 5;
#   37 -> 74 = 2 * 37, not 5-smooth; 75 = 3 * 5^2 is odd; 76 = 4 * 19, 77, 78 = 2 * 3 * 13 and 79
#   are not; 80 = 2^4 * 5.  53 columns -> 106 = 2 * 53; 107 is prime; 108 = 2^2 * 3^3.
# float32 spectrum and sums against a float64 reference: within 3.3e-7 (measured)
@pytest.mark.parametrize("energy", [False, True])
@pytest.mark.parametrize(
    ("shape", "panoramic", "padded"),
    [
        ((64, 128), True, (128, 128)),
        ((48, 80), False, (96, 160)),
        ((40, 99), True, (80, 99)),
        ((37, 53), False, (80, 108)),
    ],
)
def test_matches_full_spectrum_formula(
    shape: tuple[int, int], panoramic: bool, padded: tuple[int, int], energy: bool,
) -> None:
    rng = np.random.default_rng(1)
    gray = _smooth_image(rng, shape)
    got = panoramic_gist(
        gray, panoramic=panoramic, integration="energy" if energy else "amplitude", pad_factor=2
    )
    want = _reference_gist(gray, pad_rows=padded[0], pad_cols=padded[1], energy=energy)
    assert got.shape == (18,) and got.dtype == np.float32
    np.testing.assert_allclose(got, want, rtol=2e-6)
    assert np.all(got > 0)


@settings(max_examples=60, deadline=None)
@given(
    height=st.integers(1, 700),
    width=st.integers(1, 700),
    pad_factor=st.sampled_from([1.0, 1.5, 2.0]),
    panoramic=st.booleans(),
)
def test_padded_sizes_are_the_smallest_even_fast_dft_sizes(
    height: int, width: int, pad_factor: float, panoramic: bool
) -> None:
    rows, cols = _padded_shape(height, width, panoramic=panoramic, pad_factor=pad_factor)
    assert rows == _smallest_even_5_smooth(math.ceil(pad_factor * height))
    assert cols == (width if panoramic else _smallest_even_5_smooth(math.ceil(pad_factor * width)))


@settings(max_examples=40, deadline=None)
@given(
    image=hnp.arrays(np.uint8, st.tuples(st.integers(8, 40), st.integers(8, 72))),
    shift=st.integers(1, 1000),
    integration=st.sampled_from(["amplitude", "energy"]),
)
def test_yaw_roll_leaves_panoramic_gist_unchanged(
    image: np.ndarray, shift: int, integration: str
) -> None:
    base = panoramic_gist(image, integration=integration)
    rolled = panoramic_gist(np.roll(image, shift, axis=1), integration=integration)
    scale = float(np.abs(base).max())
    if scale == 0.0:  # uniform image: no spectrum, zeros both ways
        assert not np.any(rolled)
        return
    assert float(np.abs(rolled - base).max()) / scale <= 1e-6


def test_perspective_padding_is_not_roll_invariant() -> None:
    # Padding the columns puts the image/zero boundary in a different place relative to the content:
    # the descriptor changes, which is what tells the two modes apart.
    gray = np.zeros((64, 128), np.uint8)
    gray[:, 100:128] = 255
    a = panoramic_gist(gray, panoramic=False)
    b = panoramic_gist(np.roll(gray, 40, axis=1), panoramic=False)
    assert np.abs(a - b).max() / a.max() > 1e-2
    c = panoramic_gist(gray, panoramic=True)
    d = panoramic_gist(np.roll(gray, 40, axis=1), panoramic=True)
    np.testing.assert_allclose(c, d, rtol=1e-6)


def test_bands_and_orientations_respond_where_expected() -> None:
    rows, cols = np.mgrid[0:128, 0:256].astype(np.float64)
    for f0, band in ((0.3, "high"), (0.3 / 1.85, "medium"), (0.3 / 1.85**2, "low")):
        # Stripes varying along columns: frequency vector at theta = 0 -> orientation index 0.
        vertical = (127.5 + 100 * np.cos(2 * np.pi * f0 * cols)).astype(np.uint8)
        g = panoramic_gist(vertical)
        assert GIST_DIMENSION_BANDS[int(np.argmax(g))] == band
        assert int(np.argmax(g)) % 6 == 0
        # Stripes varying along rows: theta = +-90 degrees -> orientation index 3.
        horizontal = (127.5 + 100 * np.cos(2 * np.pi * f0 * rows)).astype(np.uint8)
        g = panoramic_gist(horizontal)
        assert GIST_DIMENSION_BANDS[int(np.argmax(g))] == band
        assert int(np.argmax(g)) % 6 == 3


def test_band_table_is_scale_major_high_first() -> None:
    assert GIST_DIMENSION_BANDS == ("high",) * 6 + ("medium",) * 6 + ("low",) * 6


def test_values_do_not_grow_with_image_size() -> None:
    rng = np.random.default_rng(2)
    means = []
    for shape in ((64, 128), (128, 256), (256, 512)):
        gray = rng.integers(0, 256, shape).astype(np.uint8)
        means.append(panoramic_gist(gray))
    # White noise has the same spectrum density at every size: same values within sampling noise.
    for g in means[1:]:
        np.testing.assert_allclose(g, means[0], rtol=0.05)


def test_brightness_and_contrast_do_not_move_it() -> None:
    rng = np.random.default_rng(3)
    gray = _smooth_image(rng, (64, 128)).astype(np.float32)
    changed = 0.5 * gray + 60.0
    np.testing.assert_allclose(panoramic_gist(changed), panoramic_gist(gray), rtol=1e-5)
    # Without standardisation a gain scales every value (energy by gain^2) and an offset leaks into
    # all bands through the image/zero-padding step: both move all 18 values together.
    for integration, power in (("amplitude", 1), ("energy", 2)):
        raw = panoramic_gist(gray, normalize=False, integration=integration)
        np.testing.assert_allclose(
            panoramic_gist(0.5 * gray, normalize=False, integration=integration),
            0.5**power * raw,
            rtol=1e-5,
        )
        offset = panoramic_gist(gray + 60.0, normalize=False, integration=integration)
        assert np.all(offset > raw)


def test_uniform_image_gives_zeros() -> None:
    g = panoramic_gist(np.full((32, 64), 77, np.uint8))
    assert g.shape == (18,) and not np.any(g)


@pytest.mark.parametrize("dtype", [bool, np.int64, np.uint32, np.float16, ">f4", ">u2"])
def test_pixel_types_opencv_does_not_take_give_the_gist_of_their_values(dtype: object) -> None:
    values = (np.random.default_rng(2).random((32, 64)) > 0.5) * (1 if dtype is bool else 200)
    gray = values.astype(dtype)
    for normalize in (True, False):
        np.testing.assert_allclose(
            panoramic_gist(gray, normalize=normalize),
            panoramic_gist(values.astype(np.float64), normalize=normalize), rtol=1e-6,
        )


@pytest.mark.parametrize(
    ("image", "kwargs"),
    [
        (np.zeros((32, 64, 3), np.uint8), {}),
        (np.zeros((4, 64), np.uint8), {}),
        (np.zeros((32, 64), np.uint8), {"integration": "sum"}),
        (np.zeros((32, 64), np.uint8), {"pad_factor": 0}),
        (np.zeros((32, 64), np.complex64), {}),
        (np.zeros((32, 64), object), {}),
    ],
)
def test_bad_input_is_a_descriptor_error(image: np.ndarray, kwargs: dict[str, object]) -> None:
    with pytest.raises(DescriptorError):
        panoramic_gist(image, **kwargs)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"size": (20_000, 40_000)},  # 3.9 GB of filter bank: refused at construction
        {"size": (513, 1024)},
        {"size": (512, 1024), "pad_factor": 8.0},
        {"size": (4, 64)},
    ],
)
def test_absurd_working_sizes_are_refused(kwargs: dict[str, object]) -> None:
    with pytest.raises(DescriptorError, match="GIST"):
        PanoramicGist(**kwargs)  # type: ignore[arg-type]


def test_class_follows_protocol() -> None:
    rng = np.random.default_rng(4)
    descriptor = PanoramicGist()
    assert isinstance(descriptor, Descriptor)
    assert (descriptor.name, descriptor.dim) == ("gist", 18)
    for _ in range(4):
        vector = descriptor.compute(rng.integers(0, 256, (240, 480)).astype(np.uint8))
        assert vector.shape == (18,) and vector.dtype == np.float32


def test_class_uses_camera_model_then_aspect_ratio() -> None:
    descriptor = PanoramicGist()
    shape = (100, 200)
    assert descriptor.is_panoramic(shape)
    assert not descriptor.is_panoramic((120, 160))
    perspective = CameraModel(width=200, height=100, K=np.eye(3))
    assert not descriptor.is_panoramic(shape, perspective)
    pano = CameraModel(width=160, height=120, panoramic=True)
    assert descriptor.is_panoramic((120, 160), pano)


def test_class_tests_the_aspect_ratio_of_the_image_as_received() -> None:
    # A reduced decode of a 2:1 panorama need not be 2:1 itself (241 x 482 halves to 121 x 241).
    rng = np.random.default_rng(6)
    small = _smooth_image(rng, (121, 241))
    descriptor = PanoramicGist(size=(64, 128))
    want = panoramic_gist(descriptor.working_image(small), panoramic=True)
    np.testing.assert_array_equal(descriptor.compute(small, image_shape=(241, 482, 3)), want)
    assert not np.array_equal(descriptor.compute(small), want)


def test_class_resizes_to_working_size_then_applies_the_function() -> None:
    rng = np.random.default_rng(5)
    image = _smooth_image(rng, (480, 640))
    descriptor = PanoramicGist(size=(64, 128), integration="energy")
    small = descriptor.working_image(image)
    assert small.shape == (64, 128)
    want = panoramic_gist(small, panoramic=False, integration="energy")
    np.testing.assert_array_equal(descriptor.compute(image), want)


@pytest.mark.parametrize(
    "image", [np.zeros((64, 128), np.float32), np.zeros((64, 128, 3), np.uint8)]
)
def test_class_rejects_anything_but_a_uint8_gray_image(image: np.ndarray) -> None:
    with pytest.raises(DescriptorError, match="uint8 \\(H, W\\) gray"):
        PanoramicGist().compute(image)
