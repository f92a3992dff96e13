"""Renderer: geometry of depth, rotation behaviour of panoramas, places that look different."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.sim import CameraSpec, Renderer, get_world

W, H = 128, 64


@pytest.fixture(scope="module")
def pano() -> Renderer:
    return Renderer(get_world("office"), CameraSpec.panoramic(W, H))


@pytest.fixture(scope="module")
def rgbd() -> Renderer:
    return Renderer(get_world("office"), CameraSpec.rgbd(160, 120))


def test_panorama_depth_at_the_horizon_is_the_distance_to_the_wall(pano: Renderer) -> None:
    # Lab is [0, 7] x [0, 6] with walls inset 5 cm; the centre column looks along +x at yaw 0.
    image, depth = pano.render(3.5, 1.5, 0.0)  # y = 1.5: clear of the door at y 2.6..3.6
    assert image.shape == (H, W, 3) and image.dtype == np.uint8
    assert depth is not None and depth.shape == (H, W)
    az = np.pi - 2 * np.pi * (W // 2 + 0.5) / W
    elev = np.pi / 2 - np.pi * (H // 2 + 0.5) / H
    expected = (6.95 - 3.5) / np.cos(az) / np.cos(elev)
    assert depth[H // 2, W // 2] == pytest.approx(expected, rel=1e-4)
    # Straight down the range is the camera height; nothing indoors is sky.
    assert depth[-1].min() == pytest.approx(1.0, rel=0.01)
    assert np.all(depth > 0)


def test_perspective_depth_of_a_facing_wall_is_constant(rgbd: Renderer) -> None:
    _, depth = rgbd.render(3.5, 1.2, 0.0)
    assert depth is not None
    row = depth[60, 40:120]  # the wall at x = 6.95 fills the middle of the view
    assert np.allclose(row, 6.95 - 3.5, rtol=1e-4)


@settings(max_examples=15, deadline=None)
@given(st.integers(1, W - 1))
def test_turning_a_panorama_by_whole_columns_rolls_the_image(pano: Renderer, k: int) -> None:
    a, da = pano.render(2.0, 2.5, 0.3)
    b, db = pano.render(2.0, 2.5, 0.3 + 2 * np.pi * k / W)
    # Column j of the turned view looks where column j - k looked: same pixels up to rounding.
    same = np.all(np.roll(a, k, axis=1) == b, axis=2)
    assert same.mean() > 0.97
    assert np.allclose(np.roll(da, k, axis=1), db, rtol=1e-3, atol=1e-3)


def _orientation_signature(image: np.ndarray) -> np.ndarray:
    """Compute a small GIST-like statistic: gradient energy by orientation and image band."""
    g = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx, gy = cv2.Sobel(g, cv2.CV_32F, 1, 0), cv2.Sobel(g, cv2.CV_32F, 0, 1)
    mag, ang = np.hypot(gx, gy), np.mod(np.arctan2(gy, gx), np.pi)
    bins = np.minimum((ang / np.pi * 6).astype(int), 5)
    out = []
    for band in np.array_split(np.arange(g.shape[0]), 4):
        out.append(np.bincount(bins[band].ravel(), mag[band].ravel(), minlength=6))
    v = np.concatenate(out)
    return v / (np.linalg.norm(v) + 1e-9)


def test_revisits_look_alike_and_places_differ() -> None:
    world = get_world("office")
    r = Renderer(world, CameraSpec.panoramic(256, 128))
    rng = np.random.default_rng(0)
    sigs: dict[str, list[np.ndarray]] = {}
    for p in world.places:
        x0, y0, x1, y1 = p.rect
        for _ in range(2):
            x = rng.uniform(x0 + 0.3 * (x1 - x0), x1 - 0.3 * (x1 - x0))
            y = rng.uniform(y0 + 0.3 * (y1 - y0), y1 - 0.3 * (y1 - y0))
            sigs.setdefault(p.name, []).append(
                _orientation_signature(r.render(x, y, rng.uniform(-np.pi, np.pi), depth=False)[0])
            )
    names = list(sigs)
    for name in names:
        within = np.linalg.norm(sigs[name][0] - sigs[name][1])
        between = [np.linalg.norm(sigs[name][0] - sigs[o][0]) for o in names if o != name]
        assert within < np.median(between), name


def test_same_seed_same_texels_other_seed_other_texels() -> None:
    world = get_world("office")
    a = Renderer(world, CameraSpec.panoramic(64, 32), seed=1).render(3, 3, 0, depth=False)[0]
    b = Renderer(world, CameraSpec.panoramic(64, 32), seed=1).render(3, 3, 0, depth=False)[0]
    c = Renderer(world, CameraSpec.panoramic(64, 32), seed=2).render(3, 3, 0, depth=False)[0]
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_campus_has_sky_with_no_depth_and_the_underpass_has_a_ceiling() -> None:
    r = Renderer(get_world("campus"), CameraSpec.panoramic(W, H))
    _, open_air = r.render(15.0, 12.0, 0.0)
    _, under = r.render(66.0, 12.0, np.pi / 2)
    assert open_air is not None and under is not None
    assert np.all(open_air[0] == 0)  # straight up in the plaza: sky
    assert np.all(under[0] > 0)  # straight up in the underpass: the deck, 3 m above the camera
    assert under[0].mean() == pytest.approx(3.0, rel=0.02)
