"""Classic GIST: LEAR reference outputs (fixtures copy), block order, the LMgist variant."""

from __future__ import annotations

import numpy as np
import pytest

from tests.paths import FIXTURES
from topolog.descriptors import lear_gist, lmgist
from topolog.descriptors.classic import block_means
from topolog.errors import DescriptorError

LEAR = FIXTURES / "real" / "lear-gist"

VARIANTS = {
    "no_arg": {},
    "nblocks2": {"nblocks": 2},
    "nblocks4": {"nblocks": 4},
    "ops_4_4_4": {"orientations": (4, 4, 4)},
    "ops_8_8_8": {"orientations": (8, 8, 8)},
}


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return np.load(LEAR / "scene.npy", allow_pickle=False)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_lear_reference_outputs(scene: np.ndarray, variant: str) -> None:
    want = np.loadtxt(LEAR / f"scene.{variant}.result")
    got = lear_gist(scene, **VARIANTS[variant])  # type: ignore[arg-type]
    assert got.dtype == np.float32 and got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-4)


def test_lear_gray_is_one_third_of_colour_layout(scene: np.ndarray) -> None:
    gray = scene[..., 1]
    g = lear_gist(gray)
    assert g.shape == (320,)
    # A colour image whose three channels are equal gives the gray descriptor three times
    # (channel-major concatenation; the local contrast uses the channel mean, equal here).
    colour = lear_gist(np.repeat(gray[..., None], 3, axis=2))
    np.testing.assert_allclose(colour.reshape(3, 320), np.tile(g, (3, 1)), rtol=1e-6)


def test_block_means_are_column_major() -> None:
    image = np.arange(16, dtype=np.float64).reshape(4, 4)
    # Blocks of 2x2: top-left 2.5, bottom-left 10.5, top-right 4.5, bottom-right 12.5.
    np.testing.assert_allclose(block_means(image, 2), [2.5, 10.5, 4.5, 12.5])
    uneven = np.arange(15, dtype=np.float64).reshape(3, 5)
    # Edges floor(i * n / N): rows [0, 1), [1, 3); columns [0, 2), [2, 5).
    np.testing.assert_allclose(
        block_means(uneven, 2), [0.5, (5.5 + 10.5) / 2, 3.0, (8.0 + 13.0) / 2]
    )


def test_lmgist_shape_and_gray_average(scene: np.ndarray) -> None:
    g = lmgist(scene, image_size=64)
    assert g.shape == (512,) and g.dtype == np.float32 and np.all(g >= 0)
    # LMgist averages the channels first.
    mean = scene.astype(np.float64).mean(axis=2)
    np.testing.assert_allclose(lmgist(mean, image_size=64), g, rtol=1e-6)


def test_lmgist_ignores_affine_intensity_changes(scene: np.ndarray) -> None:
    # LMgist rescales the image to [0, 255] before the prefilter.
    base = scene.astype(np.float64).mean(axis=2)
    np.testing.assert_allclose(
        lmgist(0.3 * base + 17.0, image_size=64), lmgist(base, image_size=64), rtol=1e-6
    )


def test_lmgist_non_square_uses_the_centre_crop() -> None:
    rng = np.random.default_rng(0)
    wide = rng.integers(0, 256, (64, 160)).astype(np.uint8)
    # Height already equals image_size: no resize, the centre 64x64 is kept.
    np.testing.assert_allclose(
        lmgist(wide, image_size=64), lmgist(wide[:, 48:112], image_size=64), rtol=1e-6
    )


def test_lmgist_and_lear_agree_in_shape_not_in_values(scene: np.ndarray) -> None:
    gray = scene.astype(np.float64).mean(axis=2)
    a = lmgist(gray, image_size=96, orientations=(8, 8, 4))
    b = lear_gist(np.clip(gray, 0, 255).astype(np.uint8), orientations=(8, 8, 4))
    assert a.shape == b.shape
    # Same filters and prefilter; the boundary extension and [0, 255] rescale change values only
    # a little: strongly correlated, not equal.
    assert np.corrcoef(a, b)[0, 1] > 0.9
    assert np.abs(a - b).max() > 1e-3


@pytest.mark.parametrize(
    "call",
    [
        lambda: lear_gist(np.zeros((4, 4, 3, 1), np.uint8)),
        lambda: lear_gist(np.zeros((32, 32, 3), np.uint8), nblocks=0),
        lambda: lear_gist(np.zeros((32, 32, 3), np.uint8), orientations=()),
        lambda: lear_gist(np.zeros((4, 4), np.uint8), nblocks=4),
        lambda: lmgist(np.zeros((32, 32), np.uint8), image_size=3),
    ],
)
def test_bad_input_is_a_descriptor_error(call: object) -> None:
    with pytest.raises(DescriptorError):
        call()  # type: ignore[operator]
