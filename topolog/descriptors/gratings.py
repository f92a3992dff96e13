"""Cartesian and hyperbolic grating filters (after Gallant, Braun & Van Essen, Science 1993).

The bubble-space papers use "Cartesian and hyperbolic grating" responses without giving the filters.
Our choice: complex (quadrature) kernels with a Gaussian envelope, whose magnitude is the local
energy of the grating pattern, independent of its phase:

* Cartesian: ``exp(-r^2 / (2 sigma^2)) exp(2 pi i u / wavelength)`` with ``u`` the coordinate along
  0 degrees (``cart0``, stripes varying along columns) or 90 degrees (``cart1``);
* hyperbolic: ``exp(-r^2 / (2 sigma^2)) exp(2 pi i u v / wavelength^2)`` with ``(u, v)`` the pixel
  coordinates rotated by 0, 30 and 60 degrees (``hyp0..hyp2``). A hyperbolic grating repeats every
  90 degrees of rotation, so three evenly spaced orientations cover it.

``sigma = wavelength / 2`` for the Cartesian kernels (about one period under the envelope) and
``sigma = wavelength`` for the hyperbolic ones (their phase grows as ``u v``: a narrower envelope
holds less than a period and is mostly DC), each kernel made zero-mean (a uniform patch answers 0)
and normalised so that the envelope sums to 1. The responses are computed as circular convolutions
through the DFT: exact wrap-around along the azimuth of a panorama, which keeps the yaw invariance
of the bubble descriptor exact; the rows wrap too (a kernel-wide artefact at the poles of a
panorama, or at the top and bottom edges of a perspective image).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

GRATING_NAMES = ("cart0", "cart1", "hyp0", "hyp1", "hyp2")


def grating_kernels(wavelength: float) -> list[np.ndarray]:
    """Build the five complex kernels, in :data:`GRATING_NAMES` order.

    Parameters
    ----------
    wavelength : float
        Period of the Cartesian gratings in pixels (and the length scale of the hyperbolic ones).

    Returns
    -------
    list of (K, K) complex128
    """
    # The hyperbolic phase grows as u * v: its envelope must be twice as wide to hold one period.
    sigma_hyp = wavelength
    radius = int(np.ceil(3.0 * sigma_hyp))
    y, x = np.mgrid[-radius : radius + 1, -radius : radius + 1].astype(np.float64)
    phases = [2.0 * np.pi * x / wavelength, 2.0 * np.pi * y / wavelength]
    sigmas = [wavelength / 2.0] * 2
    for degrees in (0.0, 30.0, 60.0):
        a = np.deg2rad(degrees)
        u = np.cos(a) * x + np.sin(a) * y
        v = -np.sin(a) * x + np.cos(a) * y
        phases.append(2.0 * np.pi * u * v / wavelength**2)
        sigmas.append(sigma_hyp)
    kernels = []
    for phase, sigma in zip(phases, sigmas, strict=True):
        envelope = np.exp(-(x**2 + y**2) / (2.0 * sigma**2))
        envelope /= envelope.sum()
        carrier = np.exp(1j * phase)
        # Zero-mean under the envelope: a uniform patch gives no response.
        carrier -= (envelope * carrier).sum()
        kernels.append(envelope * carrier)
    return kernels


@functools.lru_cache(maxsize=16)
def _kernel_spectra(rows: int, cols: int, wavelength: float) -> np.ndarray:
    """Conjugate DFTs of the kernels, centred at pixel (0, 0) of a ``rows x cols`` array.

    Returns
    -------
    (5, rows, cols) complex64
        Read-only; ``.view(np.float32)`` gives OpenCV's (real, imaginary) layout.
    """
    spectra = []
    for kernel in grating_kernels(wavelength):
        radius = kernel.shape[0] // 2
        padded = np.zeros((rows, cols), np.complex128)
        # Centre the kernel at pixel (0, 0) (wrapping) so that the response is not shifted; on an
        # image smaller than the kernel the wrapped taps add up, as a circular filter should.
        ky, kx = np.mgrid[-radius : radius + 1, -radius : radius + 1]
        np.add.at(padded, (ky % rows, kx % cols), kernel)
        # Correlation with the kernel = product with the conjugate spectrum of the kernel.
        spectra.append(np.conj(np.fft.fft2(padded)))
    out = np.ascontiguousarray(np.stack(spectra), dtype=np.complex64)
    out.setflags(write=False)
    return out


def grating_energies(gray: np.ndarray, wavelength: float = 4.0) -> np.ndarray:
    """Local energy of the five grating patterns at every pixel.

    Parameters
    ----------
    gray : (H, W) float32
        Intensity in [0, 1].
    wavelength : float
        See :func:`grating_kernels`.

    Returns
    -------
    (5, H, W) float32
        Magnitude of the complex response, >= 0 (about 0.5 for a full-contrast grating of the
        matching kind).
    """
    rows, cols = gray.shape
    spectra = _kernel_spectra(rows, cols, float(wavelength))
    image_spectrum = cv2.dft(np.ascontiguousarray(gray, np.float32), flags=cv2.DFT_COMPLEX_OUTPUT)
    # The five products in one numpy operation (complex64 views of OpenCV's layout) instead of
    # five mulSpectrums calls: at bubble sizes the per-call overhead is most of the cost.
    products = spectra * image_spectrum.view(np.complex64)[..., 0]
    out = np.empty((len(GRATING_NAMES), rows, cols), np.float32)
    for i in range(len(GRATING_NAMES)):
        product = products[i].view(np.float32).reshape(rows, cols, 2)
        response = cv2.idft(product, flags=cv2.DFT_SCALE)
        # np.abs, not cv2.magnitude: OpenCV's multi-threaded magnitude rounds the last bit
        # differently from run to run (measured), which made re-annotating a log give other
        # bytes; numpy's complex abs is deterministic (and faster here).
        np.abs(response.view(np.complex64)[..., 0], out=out[i])
    return out
