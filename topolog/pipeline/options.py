"""What a run computes: the run specification, the pipeline's own options, the methods per stream.

:class:`RunSpec` is what every command that runs the pipeline (``annotate``, ``batch``,
``evaluate``, ``report``, ``sweep``) passes down unchanged, from the command line to each stream.

Methods
-------
``gist``
    Panoramic GIST-18 + the Kalman / Neyman-Pearson change-point detector (Chapoulie et al. 2012).
``bubble``
    Bubble-space descriptor + informativeness / coherency / plenitude checks (Erkent & Bozma).
``place``
    topolog's own (issue 14): the same GIST-18 (computed once per frame for ``gist`` and
    ``place``) on a reference scale calibrated once, a median-shift detector with every duration
    in seconds (:class:`~topolog.detectors.MeanShiftPlaceDetector`: causal, the same offline and in
    real time) and a keyframe place model for revisits
    (:class:`~topolog.places.keyframes.KeyframeGraphBuilder`). The default primary method: it is
    silent in one room, where the two published methods keep finding changes (README,
    "Accuracy").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from topolog.errors import ParameterError
from topolog.pipeline.params import Parameters
from topolog.recording.frames import StreamInfo

#: every method, in pipeline order
METHODS = ("gist", "bubble", "place")
#: the descriptor each method works on (its channel ``/topolog/<camera>/<descriptor>``): ``place``
#: reuses the GIST of ``gist``, computed once per frame
DESCRIPTOR_OF = {"gist": "gist", "bubble": "bubble", "place": "gist"}
#: what ``--method`` accepts: one method, or ``all`` of them
METHOD_CHOICES = ("all", *METHODS)
#: bubble space's values per frame as the pipeline writes and reads them (9 harmonics, 7 features)
BUBBLE_DIM = 700
#: the most decode threads (each queues frames ahead: a few per core is all they can use)
MAX_DECODE_WORKERS = 64
#: the slowest real-time replay accepted (1/1000 of the recorded pace)
MIN_SPEED = 1e-3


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
    primary : {"place", "gist", "bubble"}
        Which method's places drive the place channel, overlay and graph when several run
        (``place``: the one that stays silent in one room; when it does not run, the first
        method that does).
    max_gap_s : float
        Real time only: the longest a run waits, in wall seconds, for the next frame across a gap
        in the log (the recorder paused; a clock jumped: a 10-year gap at ``--speed 1000`` would
        be 3.65 days of silence). A longer gap is cut to this, and the real-time report counts the
        gaps cut and the log time skipped. It changes when frames are released, never what is
        computed, so it is not recorded with the results.
    """

    normalization: str = "offline"
    depth_tolerance_ms: float = 20.0
    decode_workers: int = 1
    reduce: int = 0
    primary: str = "place"
    max_gap_s: float = 5.0

    def __post_init__(self) -> None:
        if self.normalization not in ("offline", "causal"):
            raise ParameterError(
                f"pipeline.normalization must be 'offline' or 'causal', got {self.normalization!r}"
            )
        if self.reduce not in (0, 1, 2, 4, 8):
            raise ParameterError(f"pipeline.reduce must be 0, 1, 2, 4 or 8, got {self.reduce}")
        if self.primary not in METHODS:
            raise ParameterError(f"pipeline.primary must be one of {METHODS}, got {self.primary!r}")
        if not 0 <= self.decode_workers <= MAX_DECODE_WORKERS:
            raise ParameterError(
                f"pipeline.decode_workers must be 0 to {MAX_DECODE_WORKERS} threads, got "
                f"{self.decode_workers}"
            )
        if not (math.isfinite(self.depth_tolerance_ms) and self.depth_tolerance_ms >= 0):
            raise ParameterError("pipeline.depth_tolerance_ms must be a number of milliseconds "
                                 f">= 0, got {self.depth_tolerance_ms!r}")
        if not (math.isfinite(self.max_gap_s) and self.max_gap_s > 0):
            raise ParameterError(
                f"pipeline.max_gap_s must be a positive number of seconds, got {self.max_gap_s!r}"
            )


def _choices() -> str:
    return ", ".join(METHODS) + " or all"


def choose_methods(info: StreamInfo, requested: str) -> tuple[list[str], list[str]]:
    """Methods to run on a stream, and notes on what its data does not allow.

    Parameters
    ----------
    info : StreamInfo
        The camera stream.
    requested : {"all", "gist", "bubble", "place"}

    Returns
    -------
    methods : list of str
        Empty when the stream allows none of the requested methods (the caller skips it).
    notes : list of str

    Notes
    -----
    A depth-only camera (a depth stream no image stream pairs with, read on its own:
    :func:`topolog.recording.select_cameras`) runs bubble space only, on its depth surface. GIST
    is not run on it: the spectrum of a depth image (:func:`topolog.recording.images.depth_image`)
    describes range edges, not the texture and lighting the GIST-18 and its Kalman detector were
    designed and tuned on, so its change points would not mean what they mean on a camera. The
    ``place`` method works on that same GIST, against a reference scale calibrated on camera
    images, so it is not run either.
    """
    if requested not in METHOD_CHOICES:
        raise ParameterError(f"--method must be {_choices()}, got {requested!r}")
    methods = list(METHODS) if requested == "all" else [requested]
    notes = []
    if info.is_depth:
        on_gist = [m for m in methods if DESCRIPTOR_OF[m] == "gist"]
        if on_gist:
            methods = [m for m in methods if m not in on_gist]
            notes.append(
                f"{info.topic}: a depth-only camera: GIST is not computed on depth images"
                + ("; bubble space runs on its depth" if methods else "; nothing to run")
            )
        return methods, notes
    if "bubble" in methods and info.depth_topic is None:
        notes.append(
            f"{info.topic}: no depth stream paired; bubble space runs on the visual features only"
        )
    return methods, notes


@dataclass(frozen=True, kw_only=True)
class RunSpec:
    """What a run computes on a log, passed unchanged from a command to every stream it runs.

    Parameters
    ----------
    cameras : sequence of str
        Image topics to process (a leading ``/`` is optional); every supported image stream when
        empty (:func:`topolog.recording.select_cameras`).
    depth : str or None
        Depth pairing: ``"auto"`` (the camera's own depth stream), a depth topic, or None (or
        ``"none"``) for no depth.
    method : {"all", "gist", "bubble", "place"}
    params : Parameters
        Every stage's parameters.
    realtime : bool
        Release frames at their log-time pace, normalise causally, and measure latency.
    speed : float
        Real-time speed factor (2 = twice as fast as recorded), at least :data:`MIN_SPEED`.

    Raises
    ------
    ParameterError
        An unknown method, a speed that is not a positive finite number, or a parameter that a
        stage refuses.
    """

    cameras: Sequence[str] = ()
    depth: str | None = "auto"
    method: str = "all"
    params: Parameters = field(default_factory=Parameters)
    realtime: bool = False
    speed: float = 1.0

    def __post_init__(self) -> None:
        # one topic given as a string is that topic (tuple() would split it into characters)
        cameras = (self.cameras,) if isinstance(self.cameras, str) else tuple(self.cameras)
        if not all(isinstance(c, str) for c in cameras):
            raise ParameterError(f"cameras must be topic names, got {cameras!r}")
        object.__setattr__(self, "cameras", cameras)
        if self.depth is not None and not isinstance(self.depth, str):
            raise ParameterError(f"depth must be a topic, 'auto' or None, got {self.depth!r}")
        if self.depth is not None and self.depth.lower() == "none":
            object.__setattr__(self, "depth", None)
        if self.method not in METHOD_CHOICES:
            raise ParameterError(f"--method must be {_choices()}, got {self.method!r}")
        if not (math.isfinite(self.speed) and self.speed >= MIN_SPEED):
            raise ParameterError(
                f"--speed must be a number of at least {MIN_SPEED:g}, got {self.speed!r}"
            )
        self.params.validate()  # a bad value fails here, before any file is opened
        _check_as_built(self.params)

    @property
    def parameters(self) -> Parameters:
        """The parameters in force: a real-time run can only normalise causally, and says so."""
        if self.realtime:
            return self.params.with_values({"pipeline": {"normalization": "causal"}})
        return self.params


def _check_as_built(params: Parameters) -> None:
    """Build the detectors as the pipeline does, so that a bad value fails before a log is opened.

    They are built with what they know of the descriptors (the 18 GIST bands, the bubble feature
    names: :mod:`topolog.pipeline.detection`) and checked against the size of what they will be
    fed, so a value that only fails against them (``kalman.min_dimensions=100`` on 18
    dimensions, ``place.trim_dimensions=18``, a ``kalman.measurement_std`` missing a band) fails
    here, not at a log's first frame.

    Raises
    ------
    ParameterError
        Naming the stage and what its constructor refused.
    """
    from topolog.descriptors.bubble import FEATURE_NAMES, BubbleSpace
    from topolog.descriptors.gist import GIST_DIMENSION
    from topolog.detectors import (
        BubblePlaceDetector,
        KalmanChangeDetector,
        MeanShiftPlaceDetector,
    )
    from topolog.errors import TopologError
    from topolog.pipeline.detection import (
        bubble_detector_kwargs,
        kalman_kwargs,
        meanshift_kwargs,
    )

    try:
        dim = BubbleSpace(**params.kwargs("bubble")).dim
    except (TopologError, TypeError, ValueError):
        dim = BUBBLE_DIM  # (Parameters.validate names that)
    if dim != BUBBLE_DIM:
        # its channel, the read-back and the detectors are laid out for the papers' 700 values
        raise ParameterError(
            f"[bubble] the pipeline writes bubble space's {BUBBLE_DIM} values (9 harmonics of 7 "
            f"features); these parameters give {dim} (BubbleSpace takes them in the Python API)"
        )
    # Each is also given the size of what it will be fed: some values only fail against it
    # (a per-band measurement_std missing a band, a threshold naming an unknown feature).
    for stage, build in (
        ("kalman", lambda: KalmanChangeDetector(**kalman_kwargs(params)).filter_setting(
            GIST_DIMENSION)),
        ("bubble_detector", lambda: BubblePlaceDetector(
            **bubble_detector_kwargs(params)).informativeness_limits(len(FEATURE_NAMES))),
        ("place", lambda: MeanShiftPlaceDetector(**meanshift_kwargs(params)).check_dimension(
            GIST_DIMENSION)),
    ):
        try:
            build()
        except TopologError as error:
            raise ParameterError(f"[{stage}] {error.message}") from None
        except (TypeError, ValueError) as error:
            raise ParameterError(f"[{stage}] {error}") from None
