"""Seeded image and depth nuisances: the conditions that bubble-space reliability checks exist for.

Every decision (which frames are dark, corrupt or dropped, how the light drifts) is drawn up front
from the seed, so the same seed gives the same frames. Per-frame work is cheap: a 256-entry lookup
table for light, a box blur for yaw-induced motion blur, and noise taken from a small pre-drawn bank
with a random offset instead of a fresh normal draw per pixel.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from topolog.errors import ParameterError

#: Names accepted by :meth:`Nuisances.from_names` besides the presets ``none``, ``mild``, ``all``.
NAMES = ("dark", "closeup", "blur", "corrupt", "dropped", "lighting", "noise")


@dataclass(frozen=True)
class Nuisances:
    """Which nuisances to simulate.

    Attributes
    ----------
    dark : bool
        Short runs of nearly black frames (lights off, lens covered), about one run per 150 frames.
    closeup : bool
        The robot drives up to a wall and faces it at 0.3 m (see
        :class:`topolog.sim.trajectory.Motion`).
    blur : bool
        Horizontal motion blur proportional to the yaw rate during the exposure.
    corrupt : int
        Number of image messages whose payload is garbage (undecodable); they are still written.
    dropped : int
        Number of frames whose image, depth and camera info are not written at all.
    lighting : bool
        Slow light drift per frame plus abrupt light-level switches.
    noise : float
        Standard deviation of additive sensor noise, in 8-bit grey levels (0 = off); depth gets the
        Kinect-like axial noise ``0.0012 + 0.0019 (d - 0.4)^2`` metres when this is on.
    exposure : float
        Exposure as a fraction of the frame period, for motion blur.
    """

    dark: bool = False
    closeup: bool = False
    blur: bool = False
    corrupt: int = 0
    dropped: int = 0
    lighting: bool = False
    noise: float = 0.0
    exposure: float = 0.5

    @staticmethod
    def from_names(text: str) -> Nuisances:
        """Parse a nuisance selection from the command line.

        Parameters
        ----------
        text : str
            ``none`` (or empty), ``mild`` (blur, lighting, light noise), ``all``, or a comma list
            of :data:`NAMES` such as ``dark,blur,noise``; case and spaces are ignored.

        Returns
        -------
        Nuisances
            The selection; a listed ``corrupt`` or ``dropped`` means 3 frames, ``noise`` 3 grey
            levels.

        Raises
        ------
        ParameterError
            For a name not in :data:`NAMES`.
        """
        text = text.strip().lower()
        if text in ("", "none"):
            return Nuisances()
        if text == "mild":
            return Nuisances(blur=True, lighting=True, noise=2.0)
        if text == "all":
            return Nuisances(True, True, True, 3, 3, True, 3.0)
        names = [t.strip() for t in text.split(",") if t.strip()]
        bad = [n for n in names if n not in NAMES]
        if bad:
            raise ParameterError(
                f"unknown nuisance {bad[0]!r}; use none, mild, all or a list of {', '.join(NAMES)}"
            )
        return Nuisances(
            dark="dark" in names,
            closeup="closeup" in names,
            blur="blur" in names,
            corrupt=3 if "corrupt" in names else 0,
            dropped=3 if "dropped" in names else 0,
            lighting="lighting" in names,
            noise=3.0 if "noise" in names else 0.0,
        )


@dataclass(frozen=True)
class FramePlan:
    """What happens to each frame, drawn from the seed before rendering.

    Attributes
    ----------
    gain : (N,) float64
        Light level multiplier.
    dark : (N,) bool
    corrupt : (N,) bool
    dropped : (N,) bool
    switch : (N,) bool
        First frame of an abrupt light switch.
    """

    gain: np.ndarray
    dark: np.ndarray
    corrupt: np.ndarray
    dropped: np.ndarray
    switch: np.ndarray


def plan_frames(config: Nuisances, n: int, seed: int) -> FramePlan:
    """Draw the per-frame nuisance schedule.

    Parameters
    ----------
    config : Nuisances
    n : int
        Number of frames.
    seed : int

    Returns
    -------
    FramePlan
    """
    rng = np.random.default_rng([seed, 7])
    gain = np.ones(n)
    dark = np.zeros(n, bool)
    switch = np.zeros(n, bool)
    k = np.arange(n)
    if config.lighting and n:
        period = float(rng.uniform(200, 400))
        gain *= 1.0 + 0.12 * np.sin(2 * np.pi * k / period + rng.uniform(0, 2 * np.pi))
        for _ in range(max(1, n // 300)):
            s = int(rng.integers(0, n))
            length = int(rng.integers(20, 60))
            gain[s : s + length] *= float(rng.choice([0.55, 1.35]))
            switch[s] = True
    if config.dark and n:
        for _ in range(max(1, n // 150)):
            s = int(rng.integers(0, n))
            dark[s : s + int(rng.integers(2, 6))] = True
        gain[dark] = 0.06
    # Corrupt and dropped frames never hit the first frame, so every stream has a decodable start.
    picks = rng.permutation(np.arange(1, n)) if n > 1 else np.array([], int)
    corrupt = np.zeros(n, bool)
    dropped = np.zeros(n, bool)
    corrupt[picks[: config.corrupt]] = True
    dropped[picks[config.corrupt : config.corrupt + config.dropped]] = True
    return FramePlan(gain, dark, corrupt, dropped, switch)


class NuisanceApplier:
    """Applies light, blur and noise to rendered frames.

    Parameters
    ----------
    config : Nuisances
    shape : tuple of int
        ``(H, W)`` of the images.
    angular_step : float
        Radians per image column at the centre (for blur length).
    seed : int
    """

    def __init__(
        self, config: Nuisances, shape: tuple[int, int], angular_step: float, seed: int
    ) -> None:
        self.config = config
        self.step = angular_step
        rng = np.random.default_rng([seed, 11])
        h, w = shape
        self._bank: list[tuple[np.ndarray, np.ndarray]] = []
        if config.noise > 0:
            for _ in range(4):
                noise = rng.normal(0.0, config.noise, (h, w, 3))
                pos = np.clip(noise, 0, 255).astype(np.uint8)
                neg = np.clip(-noise, 0, 255).astype(np.uint8)
                self._bank.append((pos, neg))
            self._depth_bank = rng.standard_normal((4, h, w)).astype(np.float32)
        self._rng = np.random.default_rng([seed, 13])

    def image(self, image: np.ndarray, *, gain: float, omega: float, period_s: float) -> np.ndarray:
        """Apply the nuisances to one image.

        Parameters
        ----------
        image : (H, W, 3) uint8
        gain : float
            Light multiplier from the :class:`FramePlan`.
        omega : float
            Yaw rate, rad/s.
        period_s : float
            Frame period, seconds.

        Returns
        -------
        (H, W, 3) uint8
        """
        if gain != 1.0:
            lut = np.clip(np.arange(256) * gain, 0, 255).astype(np.uint8)
            image = cv2.LUT(image, lut)
        if self.config.blur:
            length = abs(omega) * period_s * self.config.exposure / self.step
            if length >= 1.5:
                k = int(min(length, 64))
                image = cv2.blur(image, (k, 1), borderType=cv2.BORDER_REFLECT_101)
        if self._bank:
            pos, neg = self._bank[int(self._rng.integers(len(self._bank)))]
            shift = int(self._rng.integers(image.shape[1]))
            image = cv2.add(image, np.roll(pos, shift, axis=1))
            image = cv2.subtract(image, np.roll(neg, shift, axis=1))
        return image

    def depth(self, depth: np.ndarray) -> np.ndarray:
        """Add axial depth noise (Kinect model) when noise is on.

        Parameters
        ----------
        depth : (H, W) float32
            Metres, 0 = invalid.

        Returns
        -------
        (H, W) float32
        """
        if not self._bank:
            return depth
        n = self._depth_bank[int(self._rng.integers(len(self._depth_bank)))]
        sigma = 0.0012 + 0.0019 * (depth - 0.4) ** 2
        out = depth + sigma * n
        out[depth <= 0] = 0.0
        return out.astype(np.float32)
