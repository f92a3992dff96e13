"""What is known of the camera that took an image: :class:`CameraModel`.

It sits below both the recording readers (which fill it from ``CameraInfo`` messages and image
sizes) and the descriptors (which use it to tell a panorama from a perspective image and to project
viewing directions), so that neither depends on the other.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CameraModel:
    """What is known of the camera that took a frame.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    K : (3, 3) float64 or None
        Intrinsic matrix of a perspective camera (``sensor_msgs/CameraInfo.k``), None when unknown.
    D : (N,) float64 or None
        Distortion coefficients, None when unknown.
    distortion_model : str
        ``plumb_bob``, ``equidistant``... or ``""`` when unknown.
    panoramic : bool
        True for an equirectangular panorama (columns span 360 degrees of azimuth, rows 180 of
        elevation).
    """

    width: int
    height: int
    K: np.ndarray | None = None
    D: np.ndarray | None = None
    distortion_model: str = ""
    panoramic: bool = False
