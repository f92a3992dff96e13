"""Panoramic GIST-18 (Chapoulie, Rives & Filliat, IROS 2012) and its cached descriptor class.

The descriptor of a grayscale image is 18 positive numbers: the response of 18 frequency-domain
Gabor filters (3 scales x 6 orientations) integrated over the whole spectrum, with no spatial blocks
and no colour. On an equirectangular panorama the horizontal axis is periodic, so the image is
zero-padded along the vertical axis only; the magnitude of a DFT is then exactly invariant to a
circular shift of the columns, i.e. to a yaw rotation of the robot. A perspective image
(``panoramic=False``) is padded along both axes.

Order of the 18 values (scale-major, HIGH to LOW frequency, as in LMgist)::

    index = 6 * s + o,   s = 0: f0 = 0.3    cycles/pixel  ("high")
                         s = 1: f0 = 0.162  cycles/pixel  ("medium")
                         s = 2: f0 = 0.0877 cycles/pixel  ("low")
                         o = 0..5: filter orientation 0, 30, ..., 150 degrees

:data:`GIST_DIMENSION_BANDS` gives the band of each index.

Normalisation (chosen so that the detector's log + robust z-score sees a stable, positive signal):

* the image is first standardised to zero mean and unit standard deviation (``normalize=True``). A
  global brightness offset or contrast gain (``a * image + b``, ``a > 0``) then leaves the
  descriptor unchanged up to rounding and 8-bit saturation. Without it a gain ``a`` multiplies every
  amplitude value by ``a`` (energy by ``a^2``), and the mean brightness leaks into every band
  through the step between the image and its zero padding, so a lighting change would move all 18
  values together. Measured on rtabmap corridor frames resized to 128 x 256: ``0.6 * image + 40``
  changes the log of the standardised descriptor by at most 0.006, against 0.51 (all 18 values)
  without standardisation. A uniform image (standard deviation 0, e.g. a lens cap) has no spectrum:
  its descriptor is all zeros, which the detector must treat as missing (log of 0);
* the DFT is scaled by ``1 / sqrt(H * W)`` (``H, W`` the unpadded size), so that by Parseval the
  mean of ``|F|^2`` over the padded spectrum is the image variance (1) whatever the size and
  padding;
* each value is the *mean* over the padded spectrum of ``G_k(f) |F(f)|``
  (``integration="amplitude"``) or ``G_k(f) |F(f)|^2`` (``"energy"``), not the sum, so values do
  not grow with the image size. The filters are defined in cycles/pixel on the true frequency grid
  of the padded array, so the fraction of the spectrum a filter covers does not depend on the size
  either. Amplitude values measured on rtabmap corridor frames at 128 x 256: 0.009-0.017; on
  white noise 0.02-0.035.
"""

from __future__ import annotations

import functools
import logging
import math

import cv2
import numpy as np

from topolog.camera import CameraModel
from topolog.descriptors.gabor import gabor_bank
from topolog.errors import DescriptorError

logger = logging.getLogger(__name__)

#: Number of scales and orientations of the panoramic GIST (Chapoulie et al. 2012).
N_SCALES = 3
N_ORIENTATIONS = 6
GIST_DIMENSION = N_SCALES * N_ORIENTATIONS
#: Band of each of the 18 values, in descriptor order (scale-major, high frequency first).
GIST_DIMENSION_BANDS: tuple[str, ...] = tuple(
    band for band in ("high", "medium", "low") for _ in range(N_ORIENTATIONS)
)
#: Reference scale of the log of each GIST value (descriptor order): how much ``log(GIST)`` of one
#: dimension typically moves within a recording. Measured once, not per log: for each of four real
#: sequences (the Pepper drive, the Pepper topological-map keyframes, the rtabmap corridor and the
#: 7-Scenes kitchen, as ``bench/accuracy/peers.py`` imports them and this class describes them),
#: the robust spread ``1.4826 * MAD`` of ``log(GIST)`` per dimension; the constant is the median
#: over the four, rounded to 4 digits (issue 14's research, ``calibrate.py`` of its round 1). One
#: sequence left out moves a value by up to 24 %. The ``place`` method's detector
#: (:class:`topolog.detectors.MeanShiftPlaceDetector`) measures a change in these units, so a log
#: without a change keeps small statistics instead of being rescaled by its own spread; the pipeline
#: passes it as ``place.reference_scale`` and every annotated log records it.
GIST_REFERENCE_SCALE: tuple[float, ...] = (
    0.2078, 0.1902, 0.1981, 0.1719, 0.1653, 0.2219,
    0.1652, 0.1946, 0.2102, 0.1607, 0.1661, 0.2010,
    0.1457, 0.1680, 0.1946, 0.1533, 0.1622, 0.1662,
)
_INTEGRATIONS = ("amplitude", "energy")
#: Largest working size, (rows, cols): 4x the default per axis, 0.35 degrees per pixel on a
#: panorama. The 18 filters are global; a larger working image only samples finer detail than any
#: scene-level change needs, at a cost that grows with its pixels.
MAX_SIZE = (512, 1024)
#: Largest zero-padded DFT (rows x cols) of a working image: ``size`` and ``pad_factor`` together
#: must stay under it (the cached filter bank of that size holds 18 float32 values per bin, 150 MB
#: here; the default 128 x 256 at 1.5 pads to 192 x 384).
MAX_DFT_CELLS = 1 << 22


def _padded_shape(
    height: int, width: int, *, panoramic: bool, pad_factor: float
) -> tuple[int, int]:
    """Size of the zero-padded array: rows times ``pad_factor``, columns too unless panoramic."""
    rows = _even_dft_size(math.ceil(pad_factor * height))
    # A panorama's columns are periodic: padding them would break the exact shift invariance.
    cols = width if panoramic else _even_dft_size(math.ceil(pad_factor * width))
    return rows, cols


def _even_dft_size(n: int) -> int:
    """Return the smallest fast (2^a 3^b 5^c) even DFT length >= n (even: a simpler CCS layout)."""
    size = cv2.getOptimalDFTSize(n)
    while size % 2:
        size = cv2.getOptimalDFTSize(size + 1)
    return size


def _ccs_layout(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which DFT bins the packed magnitude vector holds, and the mirror bin of each.

    ``cv2.dft`` of a real ``rows x cols`` array (``rows`` even) returns the CCS packing: columns
    ``2k-1, 2k`` hold the complex column ``kx = k`` for every ``ky`` (``k = 1 .. (cols-1)//2``), and
    columns 0 (and ``cols-1`` when ``cols`` is even) hold the real 1D CCS of ``kx = 0`` (and
    ``kx = cols/2``) for ``ky = 0 .. rows/2``. Every other bin is the complex conjugate of one of
    these.

    Returns
    -------
    ky, kx : (P,) int64
        Bin of each entry of the packed magnitude vector (interior block row-major, then the edge
        columns).
    paired : (P,) bool
        True when the bin stands for itself and its distinct mirror ``(-ky, -kx)``.
    """
    n_pairs = (cols - 1) // 2
    ky_i, kx_i = np.meshgrid(np.arange(rows), np.arange(1, n_pairs + 1), indexing="ij")
    ky_parts = [ky_i.ravel()]
    kx_parts = [kx_i.ravel()]
    paired_parts = [np.ones(ky_i.size, bool)]
    edge_cols = [0] + ([cols // 2] if cols % 2 == 0 else [])
    for kx in edge_cols:
        ky = np.arange(rows // 2 + 1)
        ky_parts.append(ky)
        kx_parts.append(np.full(ky.size, kx))
        paired_parts.append((ky != 0) & (ky != rows // 2))
    return np.concatenate(ky_parts), np.concatenate(kx_parts), np.concatenate(paired_parts)


#: Length of the pieces the filter sums are taken in. OpenBLAS spreads a dot product longer than
#: 10000 over every core on some CPUs (its arm64 kernels), where its threads would wait on the
#: pipeline's; pieces of 8192 stay in the calling thread everywhere, and are summed in a fixed
#: order (the same bits whatever the thread count).
DOT_CHUNK = 8192


def _n_chunks(n_bins: int) -> int:
    return -(-n_bins // DOT_CHUNK)


@functools.lru_cache(maxsize=16)
def _packed_bank(rows: int, cols: int) -> np.ndarray:
    """Fold the 18 filters onto the packed (CCS) half-spectrum, divided by ``rows * cols``.

    A real image has ``|F(-k)| = |F(k)|``, so ``sum_k G(k) |F(k)|`` over the full spectrum equals
    ``sum`` over the packed bins of ``(G(k) + G(-k)) |F(k)|`` (``G(k)`` alone for self-conjugate
    bins): exact, and half the work of the full spectrum.

    Returns
    -------
    (18, C, DOT_CHUNK) float32, read-only
        The ``P`` packed bins in ``C = ceil(P / DOT_CHUNK)`` pieces, zeros after the last bin.
    """
    full = gabor_bank(rows, cols, (N_ORIENTATIONS,) * N_SCALES)
    ky, kx, paired = _ccs_layout(rows, cols)
    bank = full[:, ky, kx] + paired * full[:, (-ky) % rows, (-kx) % cols]
    bank = bank / (rows * cols)
    # Far tails of exp() underflow to float32 denormals, which make the product ~4x slower; their
    # contribution is below 1e-20 of a pixel's weight, so drop them.
    bank[bank < 1e-20 * bank.max()] = 0.0
    pieces = np.zeros((bank.shape[0], _n_chunks(bank.shape[1]) * DOT_CHUNK), np.float32)
    pieces[:, : bank.shape[1]] = bank
    pieces = pieces.reshape(bank.shape[0], -1, DOT_CHUNK)
    pieces.setflags(write=False)
    return pieces


def _filter_sums(bank: np.ndarray, magnitude: np.ndarray) -> np.ndarray:
    """``sum_k bank[i, k] magnitude[k]`` for each filter ``i``: ``(18, C, L)``, ``(C, L)`` -> (18,).

    Not ``bank @ magnitude`` on the whole spectrum: OpenBLAS runs a matrix-vector product that
    large on every core it finds, and on a loaded machine (or beside other workers of a batch)
    its threads wait on each other: measured 3-30 ms instead of 0.3-0.6 ms. ``np.vecdot`` (numpy
    2) makes one BLAS dot product per filter and piece: 2.5x faster than ``einsum``'s loop, with a
    tenth of its float32 rounding.
    """
    return np.vecdot(bank, magnitude).sum(axis=1)  # type: ignore[no-any-return]


#: pixel types that every OpenCV 4 takes in its statistics and arithmetic (others, e.g.
#: bool, int64, float16 or big-endian, are converted to float64 first)
_OPENCV_PIXEL_TYPES = tuple(
    np.dtype(t) for t in (np.uint8, np.int8, np.uint16, np.int16, np.int32, np.float32, np.float64)
)


def _check_gray(gray: np.ndarray) -> None:
    if not isinstance(gray, np.ndarray) or gray.ndim != 2:
        shape = getattr(gray, "shape", None)
        raise DescriptorError(f"panoramic GIST needs a (H, W) grayscale image, got shape {shape}")
    if gray.dtype.kind not in "biuf":
        raise DescriptorError(f"panoramic GIST needs real pixel values, got dtype {gray.dtype}")
    if min(gray.shape) < 8:
        raise DescriptorError(
            f"panoramic GIST needs an image of at least 8x8 pixels, got {gray.shape}"
        )
    if gray.dtype.kind == "f" and not np.isfinite(gray).all():  # (one NaN: every value NaN)
        raise DescriptorError("panoramic GIST needs finite pixel values, got NaN or inf")


def _packed_magnitude(
    gray: np.ndarray, *, panoramic: bool, normalize: bool, pad_factor: float
) -> tuple[np.ndarray, tuple[int, int]]:
    """Return ``|F| / sqrt(H W)`` of the standardised, zero-padded image, and the padded shape.

    ``|F|`` is taken on the packed bins of :func:`_ccs_layout`, in ``(C, DOT_CHUNK)`` float32
    pieces as :func:`_packed_bank` holds the filters (zeros after the last bin). Returns an empty
    array for a uniform image when ``normalize`` (it has no spectrum left).
    """
    height, width = gray.shape
    rows, cols = _padded_shape(height, width, panoramic=panoramic, pad_factor=pad_factor)
    if gray.dtype not in _OPENCV_PIXEL_TYPES:
        gray = gray.astype(np.float64)
    # Fold the 1/sqrt(H W) DFT scaling into the standardisation: one OpenCV pass makes the
    # float image, another pads it (with the DFT, 18 % faster than numpy's zeros, copy,
    # subtract and scale at 128 x 256).
    gain, offset = 1.0 / np.sqrt(height * width), 0.0
    if normalize:
        # Statistics in float64 by OpenCV: the same whatever the column order (shift invariance).
        mean, std = cv2.meanStdDev(gray)
        std_v = float(std[0, 0])
        if std_v <= 0.0:
            return np.zeros(0, np.float32), (rows, cols)
        gain /= std_v
        offset = -float(mean[0, 0]) * gain
    scaled = cv2.addWeighted(gray, gain, gray, 0.0, offset, dtype=cv2.CV_32F)
    padded = cv2.copyMakeBorder(scaled, 0, rows - height, 0, cols - width,
                                cv2.BORDER_CONSTANT, value=0)
    # the rows below the image are zeros: the first pass of the 2D DFT skips them
    ccs = cv2.dft(padded, nonzeroRows=height)
    n_pairs = (cols - 1) // 2
    n_edge = rows // 2 + 1
    n_interior = rows * n_pairs
    n_bins = n_interior + n_edge * (2 - cols % 2)
    out = np.empty(_n_chunks(n_bins) * DOT_CHUNK, np.float32)
    out[n_bins:] = 0.0  # the last piece's padding (the bank is zero there too)
    # Columns 2k-1, 2k are (real, imaginary) pairs: a complex view of them, and numpy's complex
    # abs (40% faster than cv2.magnitude on the strided halves, and the same bits every run).
    np.abs(
        ccs[:, 1 : 2 * n_pairs + 1].view(np.complex64),
        out=out[:n_interior].reshape(rows, n_pairs),
    )
    for i, col in enumerate([0] + ([cols - 1] if cols % 2 == 0 else [])):
        line = ccs[:, col]
        edge = out[n_interior + i * n_edge : n_interior + (i + 1) * n_edge]
        edge[0] = abs(line[0])
        edge[1:-1] = np.hypot(line[1 : rows - 1 : 2], line[2 : rows - 1 : 2])
        edge[-1] = abs(line[rows - 1])
    return out.reshape(-1, DOT_CHUNK), (rows, cols)


def panoramic_gist(
    gray: np.ndarray,
    *,
    panoramic: bool = True,
    integration: str = "amplitude",
    normalize: bool = True,
    pad_factor: float = 1.5,
) -> np.ndarray:
    """Compute the 18-value GIST of a grayscale (panoramic) image.

    Parameters
    ----------
    gray : (H, W) real (uint8, or any integer, float or bool type)
        Grayscale image; an equirectangular panorama when ``panoramic``.
    panoramic : bool
        True: zero-pad rows only (the columns wrap around). False: pad rows and columns.
    integration : {"amplitude", "energy"}
        Integrate ``G |F|`` (Chapoulie et al.) or ``G |F|^2`` over the spectrum.
    normalize : bool
        Standardise the image to zero mean, unit standard deviation first (see the module
        docstring).
    pad_factor : float
        Padded size is the next even fast DFT size of ``pad_factor`` times the image size, per
        padded axis. Any factor > 1 moves the wrap-around edge of the DFT to an image/zero boundary;
        1.5 costs 25% less than 2 and changes the values by under 1% (the spectrum is only sampled
        more finely, and the filters are smooth).

    Returns
    -------
    (18,) float32
        Scale-major, high frequency first (see :data:`GIST_DIMENSION_BANDS`); all zeros for a
        uniform image.
    """
    _check_gray(gray)
    _check_options(integration, pad_factor)
    magnitude, (rows, cols) = _packed_magnitude(
        gray, panoramic=panoramic, normalize=normalize, pad_factor=pad_factor
    )
    if magnitude.size == 0:
        logger.debug("uniform image: GIST is all zeros")
        return np.zeros(GIST_DIMENSION, np.float32)
    if integration == "energy":
        magnitude = magnitude * magnitude
    return _filter_sums(_packed_bank(rows, cols), magnitude)


def _check_options(integration: str, pad_factor: float) -> None:
    if integration not in _INTEGRATIONS:
        raise DescriptorError(
            f"GIST integration must be one of {_INTEGRATIONS}, got {integration!r}"
        )
    if not isinstance(pad_factor, (int, float)) or not 1.0 <= pad_factor <= 8.0:
        raise DescriptorError(f"GIST pad_factor must be a number in [1, 8], got {pad_factor!r}")


def cheap_resize(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize an image to ``size = (rows, cols)`` cheaply but without gross aliasing.

    Halves with ``INTER_AREA`` while the image is at least twice the target (the integer-ratio
    path of ``INTER_AREA`` is fast), then finishes with ``INTER_AREA`` (shrinking) or
    ``INTER_LINEAR`` (enlarging). A non-integer ``INTER_AREA`` from full size is ~8x slower (see
    the measurement notes).

    Parameters
    ----------
    image : (H, W) or (H, W, C) uint8 or float32
    size : (rows, cols)

    Returns
    -------
    (rows, cols) or (rows, cols, C), same dtype
    """
    rows, cols = size
    while image.shape[0] >= 2 * rows and image.shape[1] >= 2 * cols:
        h, w = image.shape[:2]
        image = cv2.resize(image, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
    if image.shape[:2] == (rows, cols):
        return image
    shrinking = image.shape[0] >= rows and image.shape[1] >= cols
    interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
    return cv2.resize(image, (cols, rows), interpolation=interpolation)


def treat_as_panorama(
    shape: tuple[int, ...], camera: CameraModel | None = None, override: bool | None = None
) -> bool:
    """Whether an image of ``shape`` from ``camera`` is an equirectangular panorama.

    ``override`` when given; else ``camera.panoramic`` when the camera is known (a panorama flag
    or intrinsics); else True for a 2:1 image (the equirectangular aspect ratio).

    Parameters
    ----------
    shape : (H, W) or (H, W, C)
        Shape of the image as received (the full image, not a reduced decode of it).
    camera : CameraModel or None
    override : bool or None
    """
    if override is not None:
        return override
    if camera is not None and (camera.panoramic or camera.K is not None):
        return camera.panoramic
    height, width = shape[:2]
    return width == 2 * height


class PanoramicGist:
    """The panoramic GIST-18 as a :class:`~topolog.descriptors.Descriptor`.

    Parameters
    ----------
    size : (rows, cols)
        Working resolution the gray image is resized to (default 128 x 256, an equirectangular 1:2).
    integration : {"amplitude", "energy"}
        See :func:`panoramic_gist`.
    panoramic : bool or None
        None: use ``camera.panoramic`` when the camera is known, otherwise treat a 2:1 image as an
        equirectangular panorama and anything else as perspective.
    normalize : bool
        Standardise each image first (see the module docstring).
    pad_factor : float
        See :func:`panoramic_gist`.
    """

    name = "gist"
    dim = GIST_DIMENSION

    def __init__(
        self,
        *,
        size: tuple[int, int] = (128, 256),
        integration: str = "amplitude",
        panoramic: bool | None = None,
        normalize: bool = True,
        pad_factor: float = 1.5,
    ) -> None:
        _check_options(integration, pad_factor)
        if len(size) != 2 or min(size) < 8:
            raise DescriptorError(f"GIST working size must be (rows, cols) >= 8, got {size!r}")
        if size[0] > MAX_SIZE[0] or size[1] > MAX_SIZE[1]:
            raise DescriptorError(
                f"GIST working size {tuple(size)!r} is above the largest, {MAX_SIZE!r} "
                "(rows, cols): the descriptor is global and needs no more"
            )
        rows, cols = _padded_shape(int(size[0]), int(size[1]), panoramic=False,
                                   pad_factor=pad_factor)
        if rows * cols > MAX_DFT_CELLS:
            raise DescriptorError(
                f"GIST size {tuple(size)!r} with pad_factor {pad_factor} pads to a {rows}x{cols} "
                f"DFT, above {MAX_DFT_CELLS} cells: lower the size or the pad_factor"
            )
        self.size = (int(size[0]), int(size[1]))
        self.integration = integration
        self.panoramic = panoramic
        self.normalize = normalize
        self.pad_factor = pad_factor

    def is_panoramic(self, shape: tuple[int, ...], camera: CameraModel | None = None) -> bool:
        """Return whether an image of ``shape`` from ``camera`` is taken as a panorama.

        An equirectangular one; see ``panoramic`` and :func:`treat_as_panorama`.
        """
        return treat_as_panorama(shape, camera, self.panoramic)

    def working_image(self, gray: np.ndarray) -> np.ndarray:
        """Return the gray image at the working size, ``(rows, cols) uint8``.

        Raises
        ------
        DescriptorError
            ``gray`` is not a ``(H, W) uint8`` array.
        """
        if (not isinstance(gray, np.ndarray) or gray.dtype != np.uint8 or gray.ndim != 2
                or gray.size == 0):
            got = getattr(gray, "dtype", type(gray).__name__), getattr(gray, "shape", None)
            raise DescriptorError(
                f"GIST needs a non-empty uint8 (H, W) gray image, got dtype {got[0]} and shape "
                f"{got[1]}"
            )
        return cheap_resize(gray, self.size)

    def compute(
        self,
        gray: np.ndarray,
        *,
        camera: CameraModel | None = None,
        image_shape: tuple[int, ...] | None = None,
    ) -> np.ndarray:
        """GIST of one gray image.

        Parameters
        ----------
        gray : (H, W) uint8
            The image in gray levels (for a colour frame, its luma: ``Frame.gray``).
        camera : CameraModel, optional
            The camera that took it: decides panorama or perspective (see ``panoramic``).
        image_shape : (H, W) or (H, W, C), optional
            Shape of the image as received when ``gray`` is a reduced decode of it (the 2:1
            panorama test uses it); default ``gray.shape``.

        Returns
        -------
        (18,) float32

        Raises
        ------
        DescriptorError
            ``gray`` is not a ``(H, W) uint8`` array. The message describes the image only: the
            caller knows where it comes from (the pipeline adds the topic and frame).
        """
        small = self.working_image(gray)
        shape = gray.shape if image_shape is None else image_shape
        return panoramic_gist(
            small,
            panoramic=self.is_panoramic(shape, camera),
            integration=self.integration,
            normalize=self.normalize,
            pad_factor=self.pad_factor,
        )
