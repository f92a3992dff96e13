"""Bubble-space descriptor: yaw invariance, Fourier invariants, features, no-depth behaviour."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.camera import CameraModel
from topolog.descriptors import BubbleSpace, Descriptor, bubble_descriptor
from topolog.descriptors.bubble import FEATURE_NAMES, fourier_invariants
from topolog.descriptors.gratings import GRATING_NAMES, grating_energies
from topolog.detectors import chi_square_distance
from topolog.errors import DescriptorError

PANO = CameraModel(width=128, height=64, panoramic=True)
K = np.array([[585.0, 0.0, 320.0], [0.0, 585.0, 240.0], [0.0, 0.0, 1.0]])
PINHOLE = CameraModel(width=640, height=480, K=K)


def _scene(seed: int, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    rgb = cv2.GaussianBlur(rng.integers(0, 256, (*shape, 3)).astype(np.uint8), (0, 0), 1.0)
    depth = cv2.GaussianBlur(rng.uniform(0.5, 6.0, shape).astype(np.float32), (0, 0), 2.0)
    depth[rng.random(shape) < 0.05] = np.nan
    return rgb, depth


def _yaw_error(a: np.ndarray, b: np.ndarray) -> float:
    """Largest change relative to the largest invariant of the same feature, (0, 0) left out."""
    a7, b7 = a.reshape(-1, 100)[:, 1:], b.reshape(-1, 100)[:, 1:]
    return float((np.abs(a7 - b7) / a7.max(axis=1, keepdims=True)).max())


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**16), shift=st.integers(1, 127))
def test_yaw_roll_of_panorama_and_depth_leaves_invariants_unchanged(seed: int, shift: int) -> None:
    rgb, depth = _scene(seed, (64, 128))
    descriptor = BubbleSpace()
    a = descriptor.compute_result(rgb, depth, PANO)
    b = descriptor.compute_result(np.roll(rgb, shift, axis=1), np.roll(depth, shift, axis=1), PANO)
    assert _yaw_error(a.invariants, b.invariants) <= 1e-6
    np.testing.assert_allclose(a.invariants[::100], b.invariants[::100], rtol=1e-6)
    np.testing.assert_allclose(a.eta00, b.eta00, rtol=1e-5, atol=1e-7)


def test_larger_panorama_rolled_by_whole_cells_is_invariant() -> None:
    rgb, depth = _scene(7, (128, 256))
    descriptor = BubbleSpace()
    a = descriptor.compute(rgb, depth, PANO)
    b = descriptor.compute(np.roll(rgb, 38, axis=1), np.roll(depth, 38, axis=1), PANO)
    assert _yaw_error(a, b) <= 1e-6


def test_fourier_invariants_of_known_surfaces() -> None:
    rows, cols = 64, 128
    f2 = np.pi * (np.arange(rows) + 0.5) / rows
    f1 = 2 * np.pi * np.arange(cols) / cols
    polar, azim = np.meshgrid(f2, f1, indexing="ij")
    # Functions on the sphere pair odd azimuth harmonics with sines of the polar angle (and even
    # with cosines): 1.5 + 0.2 cos(3 f1 + 0.4) sin(2 f2) + 0.1 sin(2 f1) cos(4 f2).
    surface = (
        1.5
        + 0.2 * np.cos(3 * azim + 0.4) * np.sin(2 * polar)
        + 0.1 * np.sin(2 * azim) * np.cos(4 * polar)
    )
    inv = fourier_invariants(surface[None], harmonics=9)[0]
    assert inv[0] == pytest.approx(2.25, rel=1e-12)
    assert inv[10 * 3 + 2] == pytest.approx(0.04, rel=1e-9)
    assert inv[10 * 2 + 4] == pytest.approx(0.01, rel=1e-9)
    others = np.delete(inv, [0, 32, 24])
    assert others.max() < 1e-20


def test_result_layout_and_feature_order() -> None:
    rgb, depth = _scene(1, (64, 128))
    result = bubble_descriptor(rgb, depth, PANO)
    assert result.feature_names == FEATURE_NAMES
    assert FEATURE_NAMES == ("depth", "hue", *GRATING_NAMES, "intensity")
    assert result.invariant_features == FEATURE_NAMES[:7]
    assert result.invariants.shape == (700,) and result.invariants.dtype == np.float32
    assert result.eta00.shape == (8,) and result.variance.shape == (8,)
    assert result.depth_used
    assert np.all(result.invariants >= 0)
    # Deformations of observed features are within [0, rho_max - rho_min].
    assert np.all(result.eta00 >= 0) and np.all(result.eta00 <= 1)
    # Intensity surface: mean deformation is the mean gray level / 255.
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    assert result.eta00[7] == pytest.approx(gray.mean() / 255.0, rel=1e-4)
    chosen = bubble_descriptor(rgb, depth, PANO, invariant_features=("intensity", "depth"))
    assert chosen.invariants.shape == (200,)
    np.testing.assert_allclose(
        chosen.invariants[100:], result.invariants[:100], rtol=1e-6, atol=1e-12
    )


def test_without_depth_the_depth_surface_is_undeformed() -> None:
    rgb, depth = _scene(2, (64, 128))
    with_depth = bubble_descriptor(rgb, depth, PANO)
    without = bubble_descriptor(rgb, None, PANO)
    assert not without.depth_used
    depth_block = without.invariants[:100]
    assert depth_block[0] == pytest.approx(1.0)  # rho_0^2
    assert np.all(depth_block[1:] < 1e-12)
    assert without.eta00[0] == 0 and without.variance[0] == 0
    # The visual features do not depend on depth.
    np.testing.assert_array_equal(without.invariants[100:], with_depth.invariants[100:])


def test_perspective_camera_observes_only_its_field_of_view() -> None:
    rgb, depth = _scene(3, (480, 640))
    result = bubble_descriptor(rgb, depth, PINHOLE)
    space = BubbleSpace()
    rho, used = space._surfaces(rgb, depth, PINHOLE)
    assert used
    observed = rho[7] != 1.0
    # A 57 x 45 degree field of view covers about 20 x 16 cells of the 128 x 64 grid, at the centre.
    cols = np.flatnonzero(observed.any(axis=0))
    rows = np.flatnonzero(observed.any(axis=1))
    assert 17 <= cols.size <= 23 and 13 <= rows.size <= 19
    assert abs(cols.mean() - 64) < 2 and abs(rows.mean() - 31.5) < 2
    assert result.eta00[7] > 0
    # Without intrinsics a 60 degree field of view is assumed: a few more columns.
    no_k = CameraModel(width=640, height=480)
    rho2, _ = space._surfaces(rgb, depth, no_k)
    assert np.flatnonzero((rho2[7] != 1.0).any(axis=0)).size >= cols.size


def test_gratings_respond_to_their_own_pattern() -> None:
    y, x = np.mgrid[0:64, 0:128].astype(np.float64)
    stripes = (0.5 + 0.5 * np.cos(2 * np.pi * x / 4.0)).astype(np.float32)
    energy = grating_energies(stripes, 4.0).mean(axis=(1, 2))
    assert int(np.argmax(energy)) == GRATING_NAMES.index("cart0")
    for k, degrees in enumerate((0.0, 30.0, 60.0)):
        a = np.deg2rad(degrees)
        u = np.cos(a) * (x - 64) + np.sin(a) * (y - 32)
        v = -np.sin(a) * (x - 64) + np.cos(a) * (y - 32)
        hyper = (0.5 + 0.5 * np.cos(2 * np.pi * u * v / 16.0)).astype(np.float32)
        # A hyperbolic pattern is not stationary: the matching filter wins at its centre.
        centre = grating_energies(hyper, 4.0)[:, 32, 64]
        assert int(np.argmax(centre)) == GRATING_NAMES.index(f"hyp{k}")
    flat = grating_energies(np.full((32, 64), 0.7, np.float32), 4.0)
    assert flat.max() < 1e-5


def test_chi_square_scale() -> None:
    a = np.array([1.0, 0.0, 2.0])
    assert chi_square_distance(a, a) == 0.0
    assert chi_square_distance(a, np.array([0.0, 0.0, 2.0])) == pytest.approx(1.0)
    rgb1, d1 = _scene(4, (64, 128))
    rgb2, d2 = _scene(5, (64, 128))
    same = chi_square_distance(
        bubble_descriptor(rgb1, d1, PANO).invariants, bubble_descriptor(rgb1, d1, PANO).invariants
    )
    other = chi_square_distance(
        bubble_descriptor(rgb1, d1, PANO).invariants, bubble_descriptor(rgb2, d2, PANO).invariants
    )
    assert same == 0.0 and other > 0.0


def test_class_protocol() -> None:
    descriptor = BubbleSpace()
    assert isinstance(descriptor, Descriptor)
    assert (descriptor.name, descriptor.dim) == ("bubble", 700)
    for i in range(3):
        rgb, depth = _scene(10 + i, (64, 128))
        vector = descriptor.compute(rgb, depth, camera=PANO)
        assert vector.shape == (700,) and vector.dtype == np.float32
        result = descriptor.compute_result(rgb, depth, PANO)
        np.testing.assert_array_equal(vector, result.invariants)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"invariant_features": ("colour",)},
        {"grid": (8, 16)},
        {"rho_min": 2.0, "rho_max": 1.0},
        # issue 11: a traceback (reshape), nonsense accepted, and an absurd cost
        {"harmonics": -3},
        {"harmonics": 0},
        {"harmonics": 33, "grid": (128, 256)},
        {"grid": (64, 127)},
        {"grid": (4000, 8000)},
        # a grating kernel wider than memory (a traceback from numpy), or none at all
        {"grating_wavelength": 1e30},
        {"grating_wavelength": 0.0},
    ],
)
def test_bad_parameters(kwargs: dict[str, object]) -> None:
    with pytest.raises(DescriptorError):
        BubbleSpace(**kwargs)  # type: ignore[arg-type]


def test_the_largest_grid_and_harmonics_are_accepted() -> None:
    from topolog.descriptors.bubble import MAX_GRID, MAX_HARMONICS

    assert BubbleSpace(grid=MAX_GRID, harmonics=MAX_HARMONICS).dim == 33 * 33 * 7
    assert BubbleSpace(harmonics=1).dim == 4 * 7


def test_bad_image_is_a_descriptor_error() -> None:
    with pytest.raises(DescriptorError, match="uint8"):
        BubbleSpace().compute(np.zeros((64, 128), np.float32), None, PANO)
    with pytest.raises(DescriptorError, match="3 colour channels"):
        BubbleSpace().compute(np.zeros((64, 128, 4), np.uint8), None, PANO)


def test_depth_of_the_wrong_shape_is_ignored() -> None:
    rgb, _ = _scene(8, (64, 128))
    result = BubbleSpace().compute_result(rgb, np.zeros((0, 0), np.float32), PANO)
    assert not result.depth_used
    np.testing.assert_array_equal(result.invariants, bubble_descriptor(rgb, None, PANO).invariants)
