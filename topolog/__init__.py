"""topolog: topological places from robot recordings (MCAP, ROS1 bags, rosbag2).

The public API, as the README's "Python API" section documents it::

    from topolog import RunSpec, annotate_log
    result = annotate_log("run.mcap", RunSpec(method="gist"))     # what `topolog annotate` runs

    from topolog import open_recording, evaluate_log, read_results, run_batch, simulate

Names are imported on first use, so that ``topolog --version`` and the CLI start fast. Each
stage's own classes live in its package: :mod:`topolog.descriptors`, :mod:`topolog.detectors`,
:mod:`topolog.places`, :mod:`topolog.evaluation`.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the names' real types for type checkers (at run time: imported on use)
    from topolog.annotate import AnnotateResult, annotate_log
    from topolog.batch import run_batch
    from topolog.channels.read import read_results
    from topolog.evaluation.logs import evaluate_log
    from topolog.pipeline import Parameters, RunSpec
    from topolog.recording import open_recording
    from topolog.sim import simulate

try:
    __version__ = version("topolog")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

from topolog.errors import TopologError  # noqa: E402

#: public name -> module that defines it
_EXPORTS = {
    "open_recording": "topolog.recording",
    "RunSpec": "topolog.pipeline",
    "Parameters": "topolog.pipeline",
    "annotate_log": "topolog.annotate",
    "AnnotateResult": "topolog.annotate",
    "evaluate_log": "topolog.evaluation.logs",
    "read_results": "topolog.channels.read",
    "run_batch": "topolog.batch",
    "simulate": "topolog.sim",
}

# (a literal list: linters and type checkers read it; a test checks it against _EXPORTS)
__all__ = ["AnnotateResult", "Parameters", "RunSpec", "TopologError", "__version__",
           "annotate_log", "evaluate_log", "open_recording", "read_results", "run_batch",
           "simulate"]


def __getattr__(name: str) -> Any:
    """Import a public name from its module on first use."""
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'topolog' has no attribute {name!r}")


def __dir__() -> list[str]:
    """Return the public names, sorted."""
    return sorted(__all__)
