"""Global image descriptors: one vector per frame.

* :func:`panoramic_gist` / :class:`PanoramicGist` — the 18-value GIST of Chapoulie et al.
  (IROS 2012), exactly invariant to a yaw roll of an equirectangular panorama (``name="gist"``,
  ``dim=18``).
* :func:`lear_gist`, :func:`lmgist` — the classic GIST of the LEAR C code and of Torralba's
  LMgist.m.
* :func:`bubble_descriptor` / :class:`BubbleSpace` — bubble-space invariants (Erkent & Bozma)
  (``name="bubble"``, ``dim=700``).

Every descriptor class follows :class:`Descriptor`: its filter banks are built once per image size
and cached, and ``compute_batch`` returns the same rows as ``compute`` one frame at a time.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from topolog.descriptors.bubble import BubbleResult, BubbleSpace, bubble_descriptor
from topolog.descriptors.classic import lear_gist, lmgist
from topolog.descriptors.gist import GIST_DIMENSION_BANDS, PanoramicGist, panoramic_gist
from topolog.recording.frames import Frame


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

    def compute(self, frame: Frame) -> np.ndarray:
        """``(dim,) float32`` descriptor of one frame."""
        ...

    def compute_batch(self, frames: Sequence[Frame]) -> np.ndarray:
        """``(N, dim) float32`` descriptors of several frames, equal to ``compute`` row by row."""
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
