"""Procedural, seeded textures whose *structure* differs: orientation and spatial frequency.

Descriptors such as GIST respond to the dominant orientations and spatial frequencies of an image,
not to its exact pixels, so every texture kind here has a distinct signature: vertical book spines
(shelves), horizontal courses with staggered joints (bricks), a square grid (tiles), large framed
rectangles (panels), near-flat paint, bright window grids, isotropic blobs (vegetation)... A texture
is a tile of ``(TEX_H, TEX_W, 3)`` texels that repeats with a period of ``TEX_W * scale`` metres.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from topolog.errors import ParameterError

#: Texels per tile; powers of two so that wrapping is a bit mask in the renderer.
TEX_H = 128
TEX_W = 256


@dataclass(frozen=True)
class TextureSpec:
    """What a surface looks like.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    color : tuple of 3 float
        Base RGB colour in [0, 1].
    scale : float
        Metres per texel (the tile repeats every ``TEX_W * scale`` metres along a wall).
    params : dict
        Kind-specific numbers (``period`` in texels, ``angle`` in degrees...).
    """

    kind: str
    color: tuple[float, float, float] = (0.7, 0.7, 0.7)
    scale: float = 0.025
    params: dict[str, float] = field(default_factory=dict, hash=False)


def blur_wrap(image: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur that wraps around both edges (OpenCV has no wrapping border for it).

    Parameters
    ----------
    image : (H, W) or (H, W, C) float32
    sigma : float
        Standard deviation in pixels.

    Returns
    -------
    same shape and dtype as ``image``
    """
    pad = min(int(4 * sigma) + 2, image.shape[0], image.shape[1])
    widths = [(pad, pad), (pad, pad)] + [(0, 0)] * (image.ndim - 2)
    padded = np.pad(image, widths, mode="wrap")
    out = cv2.GaussianBlur(padded, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)
    return np.ascontiguousarray(out[pad:-pad, pad:-pad])


def _noise(rng: np.random.Generator, shape: tuple[int, int], blur: float) -> np.ndarray:
    """Draw smooth noise in [-1, 1] that wraps around both edges, so its tiles repeat seamlessly.

    Parameters
    ----------
    rng : numpy.random.Generator
        The texture's generator.
    shape : tuple of int
        ``(H, W)``.
    blur : float
        Gaussian blur sigma in pixels (0 = white noise).

    Returns
    -------
    (H, W) float32
        The noise, scaled so its largest magnitude is 1.
    """
    n = rng.standard_normal(shape).astype(np.float32)
    if blur > 0:
        n = blur_wrap(n, blur)
    peak = float(np.abs(n).max()) or 1.0
    return n / peak


def _stripes(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    period = p.get("period", 16.0)
    angle = np.deg2rad(p.get("angle", 90.0))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W].astype(np.float32)
    # A period that divides TEX_W keeps vertical stripes seamless at the tile border.
    phase = (x * np.cos(angle) + y * np.sin(angle)) * (2 * np.pi / period)
    return 0.5 + 0.5 * np.sign(np.sin(phase)) * p.get("contrast", 0.35)


def _bricks(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    bh, bw = int(p.get("height", 8)), int(p.get("width", 32))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    row = y // bh
    shifted = x + (row % 2) * (bw // 2)
    mortar = (y % bh == 0) | (shifted % bw == 0)
    brick_id = row * 97 + shifted // bw
    tone = rng.uniform(0.75, 1.0, size=int(brick_id.max()) + 1)[brick_id]
    return np.where(mortar, 1.25, tone).astype(np.float32) * 0.8


def _tiles(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    t = int(p.get("size", 16))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    grout = (y % t == 0) | (x % t == 0)
    checker = ((y // t + x // t) % 2) * p.get("checker", 0.0)
    return np.where(grout, 0.55, 0.95 - checker).astype(np.float32)


def _panels(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    pw, ph = int(p.get("width", 64)), int(p.get("height", 96))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    frame = (x % pw < 3) | (y % ph < 3) | (y < 14)
    inner = ((x % pw) > 8) & ((x % pw) < pw - 6) & ((y % ph) > 20) & ((y % ph) < ph - 8)
    out = np.full((TEX_H, TEX_W), 0.85, np.float32)
    out[inner] = 0.95
    out[frame] = 0.5
    return out


def _plain(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    return 0.9 + 0.05 * _noise(rng, (TEX_H, TEX_W), 6.0)


def _windows(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    ww, wh = int(p.get("width", 48)), int(p.get("height", 56))
    gap = int(p.get("gap", 16))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    cell_x = x % (ww + gap)
    win = (cell_x >= gap) & (y > 40) & (y < 40 + wh)
    mullion = win & ((cell_x - gap) % (ww // 2) < 2)
    out = np.full((TEX_H, TEX_W), 0.8, np.float32)
    out[win] = 1.3 + 0.2 * _noise(rng, (TEX_H, TEX_W), 3.0)[win]  # bright sky/daylight
    out[mullion] = 0.3
    return out


def _shelves(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    board = int(p.get("board", 24))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    # Book spines: thin vertical strips of random width and tone; boards: horizontal lines.
    widths = rng.integers(2, 6, size=TEX_W)
    edges = np.cumsum(widths)
    spine = np.searchsorted(edges, x, side="right")
    tone = rng.uniform(0.25, 1.1, size=TEX_W + 1)[spine]
    height_frac = rng.uniform(0.6, 0.95, size=TEX_W + 1)[spine]
    in_book = (y % board) > board * (1 - height_frac)
    out = np.where(in_book, tone, 0.15).astype(np.float32)
    out[(y % board) < 3] = 0.7
    out[y < 10] = 0.85
    return out


def _furniture(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    out = np.full((TEX_H, TEX_W), 0.9, np.float32)
    x0 = 0
    while x0 < TEX_W - 20:
        w = int(rng.integers(30, 70))
        h = int(rng.integers(25, 45))
        tone = float(rng.uniform(0.2, 0.5))
        # Texture rows grow with height above the floor, so a block "sits" on row 0.
        out[0:h, x0 : x0 + w] = tone
        out[h - 3 : h, x0 : x0 + w] = tone + 0.3
        x0 += w + int(rng.integers(8, 30))
    return out


def _vegetation(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    fine = _noise(rng, (TEX_H, TEX_W), 1.0)
    coarse = _noise(rng, (TEX_H, TEX_W), 5.0)
    return (0.6 + 0.25 * fine + 0.3 * coarse).astype(np.float32)


def _facade(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    fw, fh = int(p.get("width", 32)), int(p.get("height", 32))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    win = ((x % fw) > fw * 0.3) & ((y % fh) > fh * 0.35) & ((y % fh) < fh * 0.85) & (y > fh)
    out = np.full((TEX_H, TEX_W), 0.85, np.float32)
    out += 0.05 * _noise(rng, (TEX_H, TEX_W), 2.0)
    out[win] = 0.3
    out[(y % fh) < 2] = 0.65
    return out


def _planks(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    pw = int(p.get("width", 8))
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    plank = y // pw
    grain = 0.08 * _noise(rng, (TEX_H, TEX_W), 0.8)
    tone = rng.uniform(0.8, 1.0, size=TEX_H // pw + 1)[plank]
    joint = (y % pw == 0) | (((x + plank * 53) % 96) == 0)
    return np.where(joint, 0.5, tone + grain).astype(np.float32)


def _carpet(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    return (0.8 + 0.15 * _noise(rng, (TEX_H, TEX_W), 0.7)).astype(np.float32)


def _concrete(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    n = 0.08 * _noise(rng, (TEX_H, TEX_W), 1.5) + 0.1 * _noise(rng, (TEX_H, TEX_W), 12.0)
    y, x = np.mgrid[0:TEX_H, 0:TEX_W]
    seams = (x % 128 == 0) | (y % 64 == 0)
    return np.where(seams, 0.6, 0.85 + n).astype(np.float32)


def _sky(rng: np.random.Generator, p: dict[str, float]) -> np.ndarray:
    clouds = np.clip(_noise(rng, (TEX_H, TEX_W), 8.0), 0, 1)
    return (1.0 + 0.25 * clouds).astype(np.float32)


_KIND_FUNCS: dict[str, Callable[[np.random.Generator, dict[str, float]], np.ndarray]] = {
    "stripes": _stripes,
    "bricks": _bricks,
    "tiles": _tiles,
    "panels": _panels,
    "plain": _plain,
    "windows": _windows,
    "shelves": _shelves,
    "furniture": _furniture,
    "vegetation": _vegetation,
    "facade": _facade,
    "planks": _planks,
    "carpet": _carpet,
    "concrete": _concrete,
    "sky": _sky,
}

#: Texture kinds a world file may name.
KINDS: tuple[str, ...] = tuple(sorted(_KIND_FUNCS))


def make_texture(spec: TextureSpec, seed: int) -> np.ndarray:
    """Generate one texture tile.

    Parameters
    ----------
    spec : TextureSpec
    seed : int
        Seed of the texture's own random generator (same seed, same texels).

    Returns
    -------
    (TEX_H, TEX_W, 3) float32
        Linear RGB, roughly in [0, 1.3]; row 0 is at floor level (or at ``x = 0`` for floor tiles).
    """
    func = _KIND_FUNCS.get(spec.kind)
    if func is None:
        raise ParameterError(f"unknown texture kind {spec.kind!r}; use one of {', '.join(KINDS)}")
    rng = np.random.default_rng(seed)
    lum = np.asarray(func(rng, dict(spec.params)), dtype=np.float32)
    color = np.asarray(spec.color, np.float32)
    tint = 1.0 + 0.04 * np.stack([_noise(rng, (TEX_H, TEX_W), 4.0)] * 3, axis=-1)
    return lum[:, :, None] * color[None, None, :] * tint


def mip_levels(texture: np.ndarray, levels: int) -> list[np.ndarray]:
    """Low-passed copies of a tile at the same size, for distance-dependent sampling.

    Nearest-texel sampling of a far wall aliases into spurious high frequencies; level ``l`` is
    blurred to about ``2**l`` texels so that the renderer can pick the level matching a pixel's
    footprint without changing its index arithmetic.

    Parameters
    ----------
    texture : (H, W, 3) float32
    levels : int

    Returns
    -------
    list of (H, W, 3) float32
    """
    out = [texture]
    for level in range(1, levels):
        sigma = 0.5 * 2**level
        out.append(blur_wrap(texture, sigma))
    return out


def to_uint8(texture: np.ndarray, gain: float = 1.0) -> np.ndarray:
    """Convert a linear tile to display ``uint8`` (simple gamma 1/2.2, clipped).

    Parameters
    ----------
    texture : (..., 3) float32
    gain : float
        Multiplier applied before gamma (wall shading, light level).

    Returns
    -------
    (..., 3) uint8
    """
    # A 4096-entry table instead of a per-texel power: the same curve within one grey level, faster.
    idx = np.clip(texture * (gain * (_GAMMA_SIZE - 1)), 0, _GAMMA_SIZE - 1).astype(np.uint16)
    return _GAMMA_LUT[idx]


_GAMMA_SIZE = 4096
_GAMMA_LUT = np.rint(255.0 * np.linspace(0.0, 1.0, _GAMMA_SIZE) ** (1 / 2.2)).astype(np.uint8)
