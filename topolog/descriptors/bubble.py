"""Bubble-space descriptor (after Erkent & Bozma, IJRR 2013, and the papers that followed).

The reference is Erkent & Bozma, "Bubble space and place representation in topological maps", IJRR
2013, with the bubble-descriptor papers that followed it.

For every viewing direction ``f = (f1, f2)`` (``f1`` azimuth in [0, 2 pi), ``f2`` polar angle from
the zenith in [0, pi]) eight features are measured. Each feature deforms a unit "bubble" sphere: the
radius is ``rho = rho_min + (rho_max - rho_min) x`` for a feature value ``x`` in [0, 1], and
``rho_0`` for a direction the camera did not observe. Each surface is expanded in a double Fourier
series with ``H1 = H2 = 9`` harmonics,

    rho(f1, f2) ~ sum_{m, n = 0..9} a_mn cos(m f1) cos(n f2) + b_mn sin(m f1) cos(n f2)
                                   + c_mn cos(m f1) sin(n f2) + d_mn sin(m f1) sin(n f2),

and the invariants ``I_mn = z^T z`` with ``z = (a_mn, b_mn, c_mn, d_mn)`` do not change under a yaw
rotation (``f1 -> f1 + phi`` rotates ``(a, b)`` and ``(c, d)`` by ``m phi``).

Layout: ``invariants[100 * k + 10 * m + n]`` for the ``k``-th feature of ``invariant_features``
(azimuth harmonic ``m`` major). The defaults keep the paper's 7 features (all but intensity): 700
values. :data:`FEATURE_NAMES` fixes the order of all 8 features in ``eta00`` and ``variance``.

Choices the papers leave open (each is a parameter):

* **grid** ``(64, 128)`` directions: rows ``f2_i = pi (i + 1/2) / 64``, columns
  ``f1_j = 2 pi j / 128`` (2.8 degrees per cell; the 9th harmonic needs more than 19 samples per
  turn). A panorama is resized to the grid (row 0 = zenith, column 0 = azimuth 0). For a
  perspective camera each direction is projected through ``K`` (distortion ignored) into the image
  resampled at one pixel per grid cell; directions outside the image are unobserved. The forward
  axis sits at azimuth pi. Without ``K`` a 60 degree horizontal field of view is assumed.
* **polar extension**: ``f2`` is extended to [0, 2 pi) by ``rho(f1, 2 pi - f2) = rho(f1 + pi, f2)``
  (the double Fourier sphere of Merilees 1973), so that the sines and cosines in ``f2`` are
  orthogonal and the series is a true expansion (on [0, pi] alone a uniform sphere would have
  non-zero ``sin(n f2)`` coefficients).
* **lambda_mn**: Fourier-series normalisation, ``a_mn = eps_m eps_n / (R C) sum rho cos cos ...``
  with ``eps_0 = 1``, ``eps_k = 2`` (coefficients are amplitudes of the series; ``a_00`` is the mean
  radius). The sum is over the grid without ``sin(f2)`` area weights, as a plain 2-D Fourier series.
* **rho bounds** ``rho_min = rho_0 = 1``, ``rho_max = 2``: the bubble starts as the unit sphere and
  a
  feature can at most double its radius; an unobserved direction is not deformed. A feature value
  of 0 is then indistinguishable from "not seen", which suits the features below (no depth, no
  colour, no grating energy, black).
* **features** ``x`` in [0, 1]: ``depth`` = range along the ray / ``depth_max`` (8 m), clipped;
  invalid depth (NaN, <= 0) is unobserved. ``hue`` = HSV hue (OpenCV full range) / 256 (red wraps
  from 1 to 0). ``cart0, cart1, hyp0, hyp1, hyp2`` = grating energies ``e`` (see
  :mod:`topolog.descriptors.gratings`, wavelength 4 pixels of the grid-resolution image) mapped by
  ``e / (e + grating_saturation)`` (0.05). ``intensity`` = gray / 255.
* **without depth** (``depth is None``): every direction of the depth surface is unobserved,
  so
  the depth surface is the undeformed sphere ``rho = rho_0``: its invariants are ``rho_0^2`` at
  ``(0, 0)`` and 0 elsewhere, identical for every frame, and add nothing to a chi-square distance
  between frames; ``BubbleResult.depth_used`` is False.
* **eta00** = mean deformation ``mean(rho) - rho_0`` over the grid; **variance** = variance of
  ``rho`` over the grid (the informativeness check uses both).

Scale, for the coherency threshold (chi-square distance ``chi2(I, J) = sum (I - J)^2 / (I + J)``
between invariant vectors, the ``(0, 0)`` terms included: the bubble detector's
``chi_square_distance``), measured with the defaults on real frames:

* 7-Scenes redkitchen (640x480 RGB-D, K known): frames 8 apart (same view, slight motion) median
  0.0009 (90th percentile 0.003); frames half the sequence apart (other side of the kitchen) median
  0.0094 (10th percentile 0.005). Without depth: 0.0008 / 0.0080;
* rtabmap corridor (512x384, no depth, no K -> 60 degrees): consecutive frames median 0.0046 (90th
  percentile 0.012); ground-truth revisits 0.0045; non-matching pairs median 0.0072.

A perspective camera deforms only ~2% of the sphere, so distances are ~1e-3 to 1e-2, far below the
paper's ``tau_3 = 10``: the detector must rescale ``tau_3`` to these figures (e.g. a threshold
between the consecutive 90th percentile and the different-place median).

Speed (``bench/speed/descriptors.py``, one core): a 64x128 panorama with depth costs ~0.4-0.6x a
640x480 JPEG colour decode, a 640x480 RGB-D perspective frame ~0.75-1.0x (it was 2.6x: the NaN-aware
depth resize did a copy, a 2-channel merge and a 2-channel resize at full resolution). The faster
code computes the same arithmetic in another rounding order: invariants within 2e-6 relative of the
earlier ones on every entry above 1e-6 of the largest (chi-square between old and new < 1e-15,
against ~1e-3 between consecutive frames).
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from topolog.camera import CameraModel
from topolog.descriptors.gist import cheap_resize, treat_as_panorama
from topolog.descriptors.gratings import GRATING_NAMES, grating_energies
from topolog.errors import DescriptorError

logger = logging.getLogger(__name__)

#: All features, in the fixed order of ``eta00`` and ``variance``.
FEATURE_NAMES: tuple[str, ...] = ("depth", "hue", *GRATING_NAMES, "intensity")
#: The features of the paper's 700-value descriptor (all but intensity).
PAPER_FEATURES: tuple[str, ...] = FEATURE_NAMES[:7]
#: Field of view assumed for a perspective camera without intrinsics.
DEFAULT_HFOV_DEG = 60.0
#: Largest grid, (rows, cols): 8x the default per axis, 0.35 degrees per cell, far finer than the
#: 9 harmonics of the papers (or :data:`MAX_HARMONICS`) can resolve; the cost of a frame grows with
#: the cells.
MAX_GRID = (512, 1024)
#: Most harmonics ``H1 = H2`` (the papers use 9): (H + 1)^2 invariants per feature, 7,623 values
#: per frame for the paper's 7 features at 32.
MAX_HARMONICS = 32


@dataclass(frozen=True)
class BubbleResult:
    """Bubble descriptor of one frame.

    Attributes
    ----------
    invariants : (100 * F,) float32
        ``I_mn`` of each feature in ``invariant_features`` (``100 * k + 10 * m + n``).
    eta00 : (8,) float32
        Mean deformation of each surface, :data:`FEATURE_NAMES` order.
    variance : (8,) float32
        Variance of each surface's radius over the grid, :data:`FEATURE_NAMES` order.
    feature_names : tuple of str
        :data:`FEATURE_NAMES`.
    invariant_features : tuple of str
        The features in ``invariants``, in order.
    depth_used : bool
        False when no usable depth was given (the depth surface is then undeformed).
    """

    invariants: np.ndarray
    eta00: np.ndarray
    variance: np.ndarray
    feature_names: tuple[str, ...]
    invariant_features: tuple[str, ...]
    depth_used: bool


@functools.lru_cache(maxsize=8)
def _fourier_bases(rows: int, cols: int, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """Basis matrices with the ``lambda_mn`` normalisation folded in.

    Returns
    -------
    elevation : (2 (H + 1), 2 rows) float64
        ``eps_n / (2 rows) * [cos(n f2); sin(n f2)]`` over the extended polar angle [0, 2 pi).
    azimuth : (cols, 2 (H + 1)) float64
        ``eps_m / cols * [cos(m f1), sin(m f1)]``.
    """
    n = np.arange(harmonics + 1)
    eps = np.tile(np.where(n == 0, 1.0, 2.0), 2)
    f2 = np.pi * (np.arange(2 * rows) + 0.5) / rows
    f1 = 2.0 * np.pi * np.arange(cols) / cols
    elevation = np.concatenate([np.cos(np.outer(n, f2)), np.sin(np.outer(n, f2))])
    azimuth = np.concatenate([np.cos(np.outer(f1, n)), np.sin(np.outer(f1, n))], axis=1)
    elevation *= eps[:, None] / (2 * rows)
    azimuth *= eps[None, :] / cols
    for basis in (elevation, azimuth):
        basis.setflags(write=False)
    return elevation, azimuth


def fourier_invariants(surfaces: np.ndarray, harmonics: int = 9) -> np.ndarray:
    """``I_mn = a^2 + b^2 + c^2 + d^2`` of each surface's double Fourier series.

    The polar angle is extended to [0, 2 pi) by the double-Fourier-sphere identity
    ``rho(f1, 2 pi - f2) = rho(f1 + pi, f2)`` (Merilees 1973): the extended surface is periodic in
    both angles, so cosines and sines are orthogonal (a uniform sphere has only ``I_00``), and a
    yaw rotation still only shifts ``f1``.

    Parameters
    ----------
    surfaces : (F, R, C) float
        Radius over the grid (rows = polar angle, columns = azimuth; ``C`` even).
    harmonics : int
        ``H1 = H2``.

    Returns
    -------
    (F, (H + 1)**2) float64
        Index ``(H + 1) * m + n`` (``m`` azimuth harmonic).
    """
    count, rows, cols = surfaces.shape
    if cols % 2:
        raise DescriptorError(f"bubble grid needs an even number of azimuth columns, got {cols}")
    elevation, azimuth = _fourier_bases(rows, cols, harmonics)
    h = harmonics + 1
    # Small matrix products (float64: the yaw invariance is then exact to ~1e-12), one per surface:
    # a single (F R) x C product is large enough for OpenBLAS to split it over every core, and on
    # a loaded machine its threads wait on each other (measured 3 ms instead of 0.2 ms per frame);
    # per surface each product stays under OpenBLAS's threading threshold.
    along = surfaces.astype(np.float64) @ azimuth  # (F, rows, 2h)
    # The mirrored half: rows reversed, azimuth shifted by pi = coefficient of harmonic m times
    # (-1)^m.
    sign = np.tile(np.where(np.arange(h) % 2 == 0, 1.0, -1.0), 2)
    extended = np.concatenate([along, along[:, ::-1, :] * sign], axis=1)
    coefficients = elevation @ extended  # (F, 2h [n], 2h [m])
    squared = coefficients**2
    # (cos n, cos m) + (cos n, sin m) + (sin n, cos m) + (sin n, sin m), indexed [n, m].
    invariant = squared[:, :h, :h] + squared[:, :h, h:] + squared[:, h:, :h] + squared[:, h:, h:]
    return invariant.transpose(0, 2, 1).reshape(count, h * h)


@functools.lru_cache(maxsize=8)
def _perspective_geometry(
    width: int, height: int, k_key: tuple[float, ...] | None, grid: tuple[int, int], scale: float
) -> tuple[tuple[int, int], np.ndarray, np.ndarray, np.ndarray]:
    """Resampled image size, grid -> resampled-pixel maps and per-pixel ray length of a camera.

    Returns
    -------
    size : (rows, cols)
        Size of the image resampled to ``scale`` pixels per grid cell at the image centre.
    map_x, map_y : (R, C) float32
        Position of each grid direction in the resampled image (-1 when behind the camera).
    ray_norm : (rows, cols) float32
        ``|K^-1 (u, v, 1)|`` at each resampled pixel (range = depth * ray_norm).
    """
    if k_key is None:
        fx = (width / 2.0) / np.tan(np.deg2rad(DEFAULT_HFOV_DEG) / 2.0)
        k = np.array([[fx, 0.0, width / 2.0], [0.0, fx, height / 2.0], [0.0, 0.0, 1.0]])
    else:
        k = np.array(k_key, np.float64).reshape(3, 3)
    rows, cols = grid
    cell = 2.0 * np.pi / cols
    # Original pixels per resampled pixel so that one resampled pixel spans ``cell / scale``.
    step = max(1.0, cell * k[0, 0] / scale)
    size = (max(8, round(height / step)), max(8, round(width / step)))
    f2 = np.pi * (np.arange(rows) + 0.5) / rows
    f1 = 2.0 * np.pi * np.arange(cols) / cols - np.pi  # forward axis at azimuth pi
    polar, azim = np.meshgrid(f2, f1, indexing="ij")
    elevation = np.pi / 2.0 - polar
    d = np.stack(
        [np.cos(elevation) * np.sin(azim), -np.sin(elevation), np.cos(elevation) * np.cos(azim)]
    )
    in_front = d[2] > 1e-6
    z = np.where(in_front, d[2], 1.0)
    u = k[0, 0] * d[0] / z + k[0, 1] * d[1] / z + k[0, 2]
    v = k[1, 1] * d[1] / z + k[1, 2]
    # Pixel centres: original u in [0, W) -> resampled (u / W) * cols_r - 0.5.
    map_x = np.where(in_front, u / width * size[1] - 0.5, -10.0).astype(np.float32)
    map_y = np.where(in_front, v / height * size[0] - 0.5, -10.0).astype(np.float32)
    uu, vv = np.meshgrid(
        (np.arange(size[1]) + 0.5) * width / size[1], (np.arange(size[0]) + 0.5) * height / size[0]
    )
    rays = np.linalg.solve(k, np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)]))
    ray_norm = (np.linalg.norm(rays, axis=0) / rays[2]).reshape(size).astype(np.float32)
    for a in (map_x, map_y, ray_norm):
        a.setflags(write=False)
    return size, map_x, map_y, ray_norm


def _resize_depth(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Area-average the valid depths only; NaN where under half of a cell has valid depth.

    Parameters
    ----------
    depth : (H, W) float
        Metres, NaN or <= 0 where invalid.
    size : (rows, cols)

    Returns
    -------
    (rows, cols) float32
    """
    d = np.asarray(depth, np.float32)
    # Light in-place passes at full resolution and two 1-channel area resizes instead of a copy,
    # a 2-channel merge and a 2-channel resize: about a third of the cost at 640x480, where these
    # passes were most of the descriptor's time. Same arithmetic; the 1-channel resize rounds the
    # last bit differently from the 2-channel one (results within 1e-6 relative of before).
    weight = cv2.threshold(d, 0.0, 1.0, cv2.THRESH_BINARY)[1]  # NaN > 0 is false: weight 0
    values = cv2.threshold(d, 0.0, 0.0, cv2.THRESH_TOZERO)[1]  # keeps NaN, zeroes <= 0
    cv2.patchNaNs(values, 0.0)
    cv2.threshold(values, 1e6, 1e6, cv2.THRESH_TRUNC, dst=values)  # +inf would poison averages
    values = cheap_resize(values, size)
    weight = cheap_resize(weight, size)
    out = np.full(size, np.nan, np.float32)
    ok = weight > 0.5
    out[ok] = values[ok] / weight[ok]
    return out


def _resize_rgb(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    return cheap_resize(rgb, size)


def _feature_maps(
    rgb: np.ndarray,
    depth_range: np.ndarray | None,
    *,
    depth_max: float,
    wavelength: float,
    saturation: float,
) -> np.ndarray:
    """Feature values ``x`` in [0, 1] (NaN = unobserved), :data:`FEATURE_NAMES` order.

    Parameters
    ----------
    rgb : (R, C, 3) uint8
    depth_range : (R, C) float32 or None
        Range along the ray in metres, NaN where invalid.

    Returns
    -------
    (8, R, C) float32
    """
    rows, cols = rgb.shape[:2]
    out = np.empty((len(FEATURE_NAMES), rows, cols), np.float32)
    if depth_range is None:
        out[0] = np.nan
    else:
        np.clip(depth_range / np.float32(depth_max), 0.0, 1.0, out=out[0])
        out[0][~np.isfinite(depth_range)] = np.nan
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV_FULL)
    np.multiply(hsv[..., 0], np.float32(1.0 / 256.0), out=out[1], casting="unsafe")
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32) * np.float32(1.0 / 255.0)
    energies = grating_energies(gray, wavelength)
    out[2:7] = energies / (energies + np.float32(saturation))
    out[7] = gray
    return out


class BubbleSpace:
    """Bubble-space invariants as a :class:`~topolog.descriptors.Descriptor` (``name="bubble"``).

    Parameters
    ----------
    grid : (rows, cols)
        Viewing directions (polar angle x azimuth); see the module docstring.
    harmonics : int
        ``H1 = H2`` (9 in the papers).
    rho_min, rho_max, rho_0 : float
        Radius for a feature value of 0 and 1, and for an unobserved direction.
    depth_max : float
        Range in metres mapped to the full deformation.
    grating_wavelength : float
        Grating period in pixels of the grid-resolution image.
    grating_saturation : float
        Energy giving half the full deformation.
    invariant_features : sequence of str
        Features kept in the invariants (the paper's 7 by default).
    panoramic : bool or None
        None: ``camera.panoramic`` when the camera is known, else a 2:1 image is taken as a
        panorama.
    """

    name = "bubble"

    def __init__(
        self,
        *,
        grid: tuple[int, int] = (64, 128),
        harmonics: int = 9,
        rho_min: float = 1.0,
        rho_max: float = 2.0,
        rho_0: float = 1.0,
        depth_max: float = 8.0,
        grating_wavelength: float = 4.0,
        grating_saturation: float = 0.05,
        invariant_features: Sequence[str] = PAPER_FEATURES,
        panoramic: bool | None = None,
    ) -> None:
        unknown = [f for f in invariant_features if f not in FEATURE_NAMES]
        if unknown or not invariant_features:
            raise DescriptorError(
                f"bubble invariant_features must be a non-empty subset of {FEATURE_NAMES}, "
                f"got {tuple(invariant_features)!r}"
            )
        if not 1 <= harmonics <= MAX_HARMONICS:
            raise DescriptorError(
                f"bubble harmonics must be between 1 and {MAX_HARMONICS}, got {harmonics!r}"
            )
        if len(grid) != 2 or grid[0] < 2 * harmonics + 2 or grid[1] < 2 * harmonics + 2:
            raise DescriptorError(f"bubble grid {grid!r} too coarse for {harmonics} harmonics")
        if grid[0] > MAX_GRID[0] or grid[1] > MAX_GRID[1]:
            raise DescriptorError(
                f"bubble grid {tuple(grid)!r} is above the largest, {MAX_GRID!r} (rows, cols)"
            )
        if grid[1] % 2:
            raise DescriptorError(
                f"bubble grid needs an even number of azimuth columns, got {grid[1]}"
            )
        if not rho_max > rho_min > 0 or rho_0 <= 0 or depth_max <= 0 or grating_saturation <= 0:
            raise DescriptorError(
                "bubble parameters need rho_max > rho_min > 0, rho_0 > 0, depth_max > 0 and "
                "grating_saturation > 0"
            )
        if not 0 < grating_wavelength <= min(grid):
            # the kernels span a few wavelengths: longer than the grid they are all padding, and
            # a huge one would not fit in memory
            raise DescriptorError(
                f"bubble grating_wavelength must be > 0 and at most the grid's {min(grid)} "
                f"pixels, got {grating_wavelength!r}"
            )
        self.grid = (int(grid[0]), int(grid[1]))
        self.harmonics = int(harmonics)
        self.rho_min, self.rho_max, self.rho_0 = float(rho_min), float(rho_max), float(rho_0)
        self.depth_max = float(depth_max)
        self.grating_wavelength = float(grating_wavelength)
        self.grating_saturation = float(grating_saturation)
        self.invariant_features = tuple(invariant_features)
        self._selected = [FEATURE_NAMES.index(f) for f in self.invariant_features]
        self.panoramic = panoramic
        self.dim = (self.harmonics + 1) ** 2 * len(self.invariant_features)

    def is_panoramic(self, shape: tuple[int, ...], camera: CameraModel | None = None) -> bool:
        """Return whether an image of ``shape`` from ``camera`` is taken as a panorama.

        An equirectangular one; see ``panoramic``.
        """
        return treat_as_panorama(shape, camera, self.panoramic)

    def _surfaces(
        self, image: np.ndarray, depth: np.ndarray | None, camera: CameraModel | None
    ) -> tuple[np.ndarray, bool]:
        """Radius of every feature surface over the grid, ``(8, R, C) float32``, and depth use."""
        if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
            got = getattr(image, "dtype", type(image).__name__), getattr(image, "shape", None)
            raise DescriptorError(
                f"bubble needs a uint8 (H, W) or (H, W, 3) image, got dtype {got[0]} and shape "
                f"{got[1]}"
            )
        if image.size == 0:
            raise DescriptorError(f"bubble needs a non-empty image, got shape {image.shape}")
        rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
        if rgb.shape[2] != 3:
            raise DescriptorError(
                f"bubble needs 3 colour channels, got an image of shape {image.shape}"
            )
        if depth is not None and not isinstance(depth, np.ndarray):
            raise DescriptorError(f"bubble depth must be a (H', W') float array in metres, got "
                                  f"{type(depth).__name__}")
        if depth is not None and depth.dtype.kind != "f":
            # a 16UC1 image in millimetres read as metres saturates every range: refused
            raise DescriptorError(f"bubble depth must be float metres, got dtype {depth.dtype} "
                                  "(a 16UC1 image in millimetres: divide it by 1000)")
        if depth is not None and (depth.ndim != 2 or depth.size == 0):
            # Reported by depth_used = False; the caller knows which frame it was (the pipeline
            # warns, naming it).
            logger.debug("depth of shape %s ignored", depth.shape)
            depth = None
        if self.is_panoramic(image.shape, camera):
            x = self._panorama_features(rgb, depth)
        else:
            x = self._perspective_features(rgb, depth, camera)
        rho = np.float32(self.rho_min) + np.float32(self.rho_max - self.rho_min) * x
        rho[np.isnan(x)] = self.rho_0
        return rho, depth is not None

    def _panorama_features(self, rgb: np.ndarray, depth: np.ndarray | None) -> np.ndarray:
        small = _resize_rgb(rgb, self.grid)
        depth_range = None if depth is None else _resize_depth(depth, self.grid)
        return _feature_maps(
            small,
            depth_range,
            depth_max=self.depth_max,
            wavelength=self.grating_wavelength,
            saturation=self.grating_saturation,
        )

    def _perspective_features(
        self, rgb: np.ndarray, depth: np.ndarray | None, camera: CameraModel | None
    ) -> np.ndarray:
        height, width = rgb.shape[:2]
        k_key = None
        if camera is not None and camera.K is not None:
            k = np.asarray(camera.K, np.float64).reshape(3, 3)
            # Intrinsics are for the calibrated size; rescale to the image actually received.
            sx, sy = width / max(camera.width, 1), height / max(camera.height, 1)
            k = np.diag([sx, sy, 1.0]) @ k
            k_key = tuple(float(v) for v in k.ravel())
        size, map_x, map_y, ray_norm = _perspective_geometry(width, height, k_key, self.grid, 1.0)
        small = _resize_rgb(rgb, size)
        depth_range = None
        if depth is not None:
            depth_range = _resize_depth(depth, size) * ray_norm
        x = _feature_maps(
            small,
            depth_range,
            depth_max=self.depth_max,
            wavelength=self.grating_wavelength,
            saturation=self.grating_saturation,
        )
        out = np.empty((x.shape[0], *self.grid), np.float32)
        for i in range(x.shape[0]):
            out[i] = cv2.remap(
                x[i],
                map_x,
                map_y,
                cv2.INTER_LINEAR,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=float("nan"),
            )
        return out

    def compute_result(
        self,
        image: np.ndarray,
        depth: np.ndarray | None = None,
        camera: CameraModel | None = None,
    ) -> BubbleResult:
        """Invariants, mean deformations and variances of one image.

        Parameters
        ----------
        image : (H, W, 3) or (H, W) uint8
            RGB image (a gray one is used as RGB with equal channels); an equirectangular panorama
            when ``camera.panoramic`` (or 2:1 without camera, see ``panoramic``).
        depth : (H', W') float32 or None
            Depth in metres (perspective: along the optical axis; panorama: range), NaN = invalid.
            An array that is not a non-empty ``(H', W')`` is ignored (``depth_used`` is then
            False).
        camera : CameraModel or None

        Returns
        -------
        BubbleResult

        Raises
        ------
        DescriptorError
            ``image`` is not a uint8 gray or RGB array. The message describes the image only: the
            caller knows where it comes from (the pipeline adds the topic and frame).
        """
        rho, depth_used = self._surfaces(image, depth, camera)
        invariants = fourier_invariants(rho[self._selected], self.harmonics)
        flat = rho.reshape(rho.shape[0], -1)
        mean = flat.mean(axis=1, dtype=np.float64)
        # rho is in [rho_min, rho_max]: E[rho^2] - E[rho]^2 loses nothing in float64.
        variance = np.maximum(
            np.einsum("ij,ij->i", flat, flat, dtype=np.float64) / flat.shape[1] - mean**2, 0.0
        )
        return BubbleResult(
            invariants=invariants.reshape(-1).astype(np.float32),
            eta00=(mean - self.rho_0).astype(np.float32),
            variance=variance.astype(np.float32),
            feature_names=FEATURE_NAMES,
            invariant_features=self.invariant_features,
            depth_used=depth_used,
        )

    def compute(
        self,
        image: np.ndarray,
        depth: np.ndarray | None = None,
        camera: CameraModel | None = None,
    ) -> np.ndarray:
        """``(dim,) float32`` invariants of one image (see :meth:`compute_result`)."""
        return self.compute_result(image, depth, camera).invariants


def bubble_descriptor(
    image: np.ndarray,
    depth: np.ndarray | None = None,
    camera: CameraModel | None = None,
    **options: object,
) -> BubbleResult:
    """Bubble descriptor of one image (and its depth) with a one-off :class:`BubbleSpace`.

    Parameters
    ----------
    image : (H, W, 3) or (H, W) uint8
        RGB image; an equirectangular panorama when ``camera.panoramic`` (or 2:1 without camera).
    depth : (H', W') float32 or None
        Depth in metres (perspective: along the optical axis; panorama: range), NaN = invalid.
    camera : CameraModel or None
    **options
        Keyword parameters of :class:`BubbleSpace`.

    Returns
    -------
    BubbleResult
    """
    return BubbleSpace(**options).compute_result(image, depth, camera)  # type: ignore[arg-type]
