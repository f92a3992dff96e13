"""Classic block GIST: the LEAR C implementation (exact) and Torralba's LMgist.m variant.

Both compute the same pipeline: prefilter (``log(x + 1)``, whitening by ``1 - exp(-f^2 / s1^2)``
with ``s1 = fc / sqrt(log 2)``, local contrast normalisation ``x / (0.2 + localstd)`` where
``localstd`` is the low-passed square of the channel *mean*, as in both codes), a bank of
frequency-domain Gabor filters (:mod:`topolog.descriptors.gabor`), the magnitude of each response
averaged over ``nblocks x nblocks`` blocks. Output order: filter-major (scale 0 = highest frequency,
orientations in order), and within each filter the blocks in column-major order (the row-block index
varies fastest); a colour image concatenates the channels (R, G, B), channel-major. No final
normalisation (raw values, as both reference codes).

How the two variants differ (LEAR ``gist.c`` v1.1 = :func:`lear_gist`; LMgist.m = :func:`lmgist`):

* input: LEAR takes the image as given (any size, colour per channel; LEAR itself is only exact for
  square images). LMgist averages the channels to gray, resizes (bilinear) and centre-crops to
  ``image_size``, subtracts the minimum and scales by ``255 / max(1, max)`` as LMgist.m does
  (values already in [0, 255] are stretched to 255; a float image in [0, 1] is not stretched,
  so it gives other values than the same image as uint8: pass 0-255 values);
* prefilter padding: LEAR 5 px symmetric; LMgist 5 px symmetric, then symmetric 'post' padding to
  an even square;
* Gabor grid: LEAR at the image size, no boundary extension; LMgist on the image plus a 32 px
  symmetric extension on each side, cropped after filtering;
* radial term: LEAR ``(fr/h/f0 - 1)(fr/w/f0 - 1)``, LMgist ``(fr/w/f0 - 1)^2`` (``fr`` in bins);
* defaults: LEAR nblocks 4, orientations (8, 8, 4): 960 values in colour, 320 gray; LMgist
  image_size 256, orientations (8, 8, 8, 8), nblocks 4: 512 values.

For square images the radial terms agree. :func:`lear_gist` reproduces LEAR's ``compute_gist``
outputs to 1e-4 (the published reference files are rounded to 4 decimals). The LMgist resize uses
OpenCV ``INTER_AREA`` when shrinking (MATLAB's ``imresize(..., 'bilinear')`` antialiases when
shrinking; ``INTER_LINEAR`` does not) and ``INTER_LINEAR`` when enlarging, so :func:`lmgist` is
LMgist up to that interpolation difference.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from topolog.descriptors.gabor import gabor_bank
from topolog.errors import DescriptorError

#: Width of the symmetric padding of the prefilter, and LMgist's boundary extension.
PREFILTER_PADDING = 5
LMGIST_BOUNDARY = 32


def _whitening_filter(rows: int, cols: int, fc: float) -> np.ndarray:
    """``exp(-(fx^2 + fy^2) / s1^2)`` in bins, unshifted DFT order, ``s1 = fc / sqrt(log 2)``."""
    s1 = fc / np.sqrt(np.log(2.0))
    fy = np.fft.fftfreq(rows, d=1.0 / rows)[:, None]
    fx = np.fft.fftfreq(cols, d=1.0 / cols)[None, :]
    return np.exp(-(fx**2 + fy**2) / s1**2)


def prefilter(channels: np.ndarray, fc: float = 4.0, *, square: bool = False) -> np.ndarray:
    """Log, whitening and local contrast normalisation of GIST.

    Parameters
    ----------
    channels : (C, H, W) float64
        Image channels with values in [0, 255].
    fc : float
        Cut-off of the whitening filter in DFT bins (4 in both reference codes).
    square : bool
        Also pad ('post', symmetric) to an even square before filtering, as LMgist's ``prefilt.m``.

    Returns
    -------
    (C, H, W) float64
    """
    w = PREFILTER_PADDING
    x = np.log(channels + 1.0)
    x = np.pad(x, ((0, 0), (w, w), (w, w)), mode="symmetric")
    sn, sm = x.shape[1:]
    if square:
        n = max(sn, sm)
        n += n % 2
        x = np.pad(x, ((0, 0), (0, n - sn), (0, n - sm)), mode="symmetric")
    gf = _whitening_filter(x.shape[1], x.shape[2], fc)
    out = x - np.real(np.fft.ifft2(np.fft.fft2(x) * gf))
    # The square of the channel mean, not the mean of squares (prefilt.m: mean(output, 3).^2).
    local_std = np.sqrt(np.abs(np.fft.ifft2(np.fft.fft2(np.mean(out, axis=0) ** 2) * gf)))
    out = out / (0.2 + local_std)
    return out[:, w : sn - w, w : sm - w]


def block_means(image: np.ndarray, nblocks: int) -> np.ndarray:
    """Means over ``nblocks x nblocks`` blocks, column-major (row-block index fastest).

    Block edges are ``floor(i * size / nblocks)`` (LEAR's ``down_N``, LMgist's ``fix(linspace)``).

    Parameters
    ----------
    image : (H, W) float64
    nblocks : int

    Returns
    -------
    (nblocks * nblocks,) float64
    """
    rows = [i * image.shape[0] // nblocks for i in range(nblocks + 1)]
    cols = [i * image.shape[1] // nblocks for i in range(nblocks + 1)]
    out = np.empty(nblocks * nblocks)
    for k in range(nblocks):  # column block
        for m in range(nblocks):  # row block
            out[k * nblocks + m] = image[rows[m] : rows[m + 1], cols[k] : cols[k + 1]].mean()
    return out


def _gabor_blocks(
    channels: np.ndarray, bank: np.ndarray, nblocks: int, boundary: int = 0
) -> np.ndarray:
    """Block means of ``|ifft2(fft2(channel) * G)|`` for every channel and filter, channel-major."""
    out = []
    for channel in channels:
        spectrum = np.fft.fft2(channel)
        for g in bank:
            response = np.abs(np.fft.ifft2(spectrum * g))
            if boundary:
                response = response[boundary:-boundary, boundary:-boundary]
            out.append(block_means(response, nblocks))
    return np.concatenate(out)


def _check_options(nblocks: int, orientations: Sequence[int]) -> None:
    if not isinstance(nblocks, int) or nblocks < 1:
        raise DescriptorError(f"GIST nblocks must be a positive integer, got {nblocks!r}")
    if len(orientations) < 1 or any(int(o) < 1 for o in orientations):
        raise DescriptorError(f"GIST orientations must be positive integers, got {orientations!r}")


def _channels(image: np.ndarray, name: str) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.ndim not in (2, 3):
        shape = getattr(image, "shape", None)
        raise DescriptorError(f"{name} needs an (H, W) or (H, W, C) image, got shape {shape}")
    x = image.astype(np.float64)
    return x[None] if x.ndim == 2 else np.moveaxis(x, 2, 0)


def lear_gist(
    rgb: np.ndarray, nblocks: int = 4, orientations: Sequence[int] = (8, 8, 4)
) -> np.ndarray:
    """GIST exactly as LEAR's ``compute_gist`` (``gist.c`` v1.1, Douze et al., INRIA).

    Parameters
    ----------
    rgb : (H, W, 3) uint8, or (H, W) uint8 for the gray descriptor
        Pixel values 0-255 (no resize: LEAR computes at the image size; it is only exact for square
        images, where this function and LEAR agree).
    nblocks : int
        Blocks per side (``-nblocks``).
    orientations : sequence of int
        Orientations per scale, highest frequency first (``-orientationsPerScale``).

    Returns
    -------
    (C * sum(orientations) * nblocks**2,) float32
        960 values for a colour image at the defaults, 320 for gray.
    """
    _check_options(nblocks, orientations)
    channels = _channels(rgb, "LEAR GIST")
    if min(channels.shape[1:]) < 2 * nblocks:
        raise DescriptorError(
            f"LEAR GIST image {channels.shape[1:]} too small for {nblocks} blocks"
        )
    filtered = prefilter(channels, 4.0)
    rows, cols = filtered.shape[1:]
    bank = gabor_bank(rows, cols, tuple(int(o) for o in orientations), radial="lear")
    return _gabor_blocks(filtered, bank, nblocks).astype(np.float32)


def lmgist(
    img: np.ndarray,
    image_size: int = 256,
    orientations: Sequence[int] = (8, 8, 8, 8),
    nblocks: int = 4,
    fc_prefilt: float = 4.0,
) -> np.ndarray:
    """GIST as Torralba's ``LMgist.m`` (gray, resized and cropped to a square, 32 px extension).

    Parameters
    ----------
    img : (H, W) or (H, W, 3) uint8 or float
        Any size and aspect ratio; colour is averaged to gray.
    image_size : int
        Side of the square the image is resized (the shorter side) and centre-cropped to.
    orientations : sequence of int
        Orientations per scale, highest frequency first.
    nblocks : int
        Blocks per side.
    fc_prefilt : float
        Prefilter cut-off in DFT bins.

    Returns
    -------
    (sum(orientations) * nblocks**2,) float32
        512 values at the defaults.
    """
    _check_options(nblocks, orientations)
    if not isinstance(image_size, int) or image_size < 2 * nblocks:
        raise DescriptorError(f"LMgist image_size must be an integer >= {2 * nblocks}")
    gray = _channels(img, "LMgist").mean(axis=0)
    gray = _resize_crop(gray, image_size)
    gray = gray - gray.min()
    gray = 255.0 * gray / max(1.0, float(gray.max()))
    filtered = prefilter(gray[None], fc_prefilt, square=True)
    b = LMGIST_BOUNDARY
    extended = np.pad(filtered, ((0, 0), (b, b), (b, b)), mode="symmetric")
    n = image_size + 2 * b
    bank = gabor_bank(n, n, tuple(int(o) for o in orientations), radial="cycles")
    return _gabor_blocks(extended, bank, nblocks, boundary=b).astype(np.float32)


def _resize_crop(gray: np.ndarray, size: int) -> np.ndarray:
    """LMgist's ``imresizecrop``: scale so that both sides are >= size, then centre crop."""
    rows, cols = gray.shape
    scaling = max(size / rows, size / cols)
    new_rows, new_cols = max(size, round(rows * scaling)), max(size, round(cols * scaling))
    if (new_rows, new_cols) != (rows, cols):
        shrinking = scaling < 1.0
        interpolation = cv2.INTER_AREA if shrinking else cv2.INTER_LINEAR
        gray = cv2.resize(gray, (new_cols, new_rows), interpolation=interpolation)
    top = (new_rows - size) // 2
    left = (new_cols - size) // 2
    return gray[top : top + size, left : left + size]
