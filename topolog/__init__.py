"""topolog: topological places from robot recordings (MCAP, ROS1 bags, rosbag2).

Public API (re-exports only; imported on first use so that ``topolog --version`` and the CLI start
fast)::

    from topolog import open_recording, annotate_log, run_stream, detect, Parameters
    from topolog import PanoramicGist, BubbleSpace, KalmanChangeDetector, BubblePlaceDetector
    from topolog import PlaceGraph, evaluate_log, sweep_log, read_results, TopologError
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("topolog")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from topolog.errors import TopologError  # noqa: E402

#: public name -> module that defines it
_EXPORTS = {
    "open_recording": "topolog.recording",
    "Frame": "topolog.recording.frames",
    "CameraModel": "topolog.camera",
    "StreamInfo": "topolog.recording.frames",
    "annotate_log": "topolog.annotate.job",
    "AnnotateResult": "topolog.annotate.job",
    "run_stream": "topolog.pipeline",
    "detect": "topolog.pipeline",
    "StreamResult": "topolog.pipeline",
    "Parameters": "topolog.pipeline.params",
    "PanoramicGist": "topolog.descriptors",
    "BubbleSpace": "topolog.descriptors",
    "panoramic_gist": "topolog.descriptors",
    "lear_gist": "topolog.descriptors",
    "lmgist": "topolog.descriptors",
    "bubble_descriptor": "topolog.descriptors",
    "KalmanChangeDetector": "topolog.detectors",
    "BubblePlaceDetector": "topolog.detectors",
    "coherency_places": "topolog.detectors",
    "PlaceGraph": "topolog.places.graph",
    "PlaceGraphBuilder": "topolog.places.graph",
    "read_results": "topolog.channels.read",
    "evaluate_log": "topolog.evaluation.logs",
    "sweep_log": "topolog.evaluation.sweep",
    "AnnotationSink": "topolog.output",
    "recover": "topolog.output",
}

__all__ = ["TopologError", "__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'topolog' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
