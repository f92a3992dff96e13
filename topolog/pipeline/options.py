"""What a run computes: the methods, the pipeline's own options, and the choice of methods per
stream.

Methods
-------
``gist``
    Panoramic GIST-18 + the Kalman / Neyman-Pearson change-point detector (Chapoulie et al. 2012).
``bubble``
    Bubble-space descriptor + informativeness / coherency / plenitude checks (Erkent & Bozma).
"""

from __future__ import annotations

from dataclasses import dataclass

from topolog.errors import ParameterError
from topolog.recording.frames import StreamInfo

#: every method, in pipeline order
METHODS = ("gist", "bubble")


@dataclass(frozen=True, kw_only=True)
class PipelineOptions:
    """Options of the pipeline itself (stage ``pipeline`` in parameter files).

    Parameters
    ----------
    normalization : {"offline", "causal"}
        How the GIST signal is normalised before the change-point detector: ``offline`` fits a
        robust per-dimension scale on the whole sequence (best accuracy, needs every frame
        first); ``causal`` uses running statistics (what a robot can do live). ``--realtime``
        always uses ``causal``.
    depth_tolerance_ms : float
        Largest stamp difference for pairing a depth frame with a camera frame.
    decode_workers : int
        Decode threads (OpenCV releases the GIL while decoding); 0 decodes in the calling thread.
    reduce : int
        Decode at 1/reduce size (1, 2, 4 or 8); 0 picks the largest factor that keeps the decoded
        image at least the GIST working size (a reduced JPEG decode scales in the DCT domain, as
        good an anti-aliasing filter as the area-average halving it replaces).
    primary : {"gist", "bubble"}
        Which method's places drive the place channel, overlay and graph when both run.
    """

    normalization: str = "offline"
    depth_tolerance_ms: float = 20.0
    decode_workers: int = 1
    reduce: int = 0
    primary: str = "gist"

    def __post_init__(self) -> None:
        if self.normalization not in ("offline", "causal"):
            raise ParameterError(
                f"pipeline.normalization must be 'offline' or 'causal', got {self.normalization!r}"
            )
        if self.reduce not in (0, 1, 2, 4, 8):
            raise ParameterError(f"pipeline.reduce must be 0, 1, 2, 4 or 8, got {self.reduce}")
        if self.primary not in METHODS:
            raise ParameterError(f"pipeline.primary must be one of {METHODS}, got {self.primary!r}")


def choose_methods(info: StreamInfo, requested: str) -> tuple[list[str], list[str]]:
    """Methods to run on a stream, and notes on what its data does not allow.

    Parameters
    ----------
    info : StreamInfo
        The camera stream.
    requested : {"gist", "bubble", "all"}

    Returns
    -------
    methods : list of str
    notes : list of str
    """
    if requested not in ("gist", "bubble", "all"):
        raise ParameterError(f"--method must be gist, bubble or all, got {requested!r}")
    methods = list(METHODS) if requested == "all" else [requested]
    notes = []
    if "bubble" in methods and info.depth_topic is None:
        notes.append(
            f"{info.topic}: no depth stream paired; bubble space runs on the visual features only"
        )
    return methods, notes
