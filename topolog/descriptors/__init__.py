"""Global image descriptors: one vector per frame.

* :func:`panoramic_gist` / :class:`PanoramicGist` — the 18-value GIST of Chapoulie et al.
  (IROS 2012), exactly invariant to a yaw roll of an equirectangular panorama (``name="gist"``,
  ``dim=18``).
* :func:`lear_gist`, :func:`lmgist` — the classic GIST of the LEAR C code and of Torralba's
  LMgist.m.
* :func:`bubble_descriptor` / :class:`BubbleSpace` — bubble-space invariants (Erkent & Bozma)
  (``name="bubble"``, ``dim=700``).

Every descriptor class follows :class:`Descriptor`: it takes arrays (an image, and a
:class:`~topolog.camera.CameraModel` when known), never a recording's frame, and its filter banks
are built once per image size and cached. The pipeline hands each frame's arrays to the descriptors
(:func:`topolog.pipeline.run._descriptors_of`).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from topolog.camera import CameraModel
from topolog.descriptors.bubble import BubbleResult, BubbleSpace, bubble_descriptor
from topolog.descriptors.classic import lear_gist, lmgist
from topolog.descriptors.gist import GIST_DIMENSION_BANDS, PanoramicGist, panoramic_gist


@runtime_checkable
class Descriptor(Protocol):
    """What the pipeline needs of a descriptor.

    Attributes
    ----------
    name : str
        Short name, used in output topics (``/topolog/<camera>/<name>``).
    dim : int
        Length of the vector.
    """

    name: str
    dim: int

    def compute(
        self, image: np.ndarray, /, *, camera: CameraModel | None = None
    ) -> np.ndarray:
        """``(dim,) float32`` descriptor of one image.

        ``image`` is what the descriptor works on (GIST: a ``(H, W) uint8`` gray image; bubble
        space: a ``(H, W, 3)`` or ``(H, W) uint8`` image, with an optional depth image as its
        second argument); ``camera`` tells a panorama from a perspective image. A bad image raises
        :class:`~topolog.errors.DescriptorError` with a message about the image alone: the caller
        adds where it comes from.
        """
        ...


__all__ = [
    "GIST_DIMENSION_BANDS",
    "BubbleResult",
    "BubbleSpace",
    "Descriptor",
    "PanoramicGist",
    "bubble_descriptor",
    "lear_gist",
    "lmgist",
    "panoramic_gist",
]
