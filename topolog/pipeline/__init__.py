"""The pipeline: recording -> descriptors -> detectors -> places, for one camera stream."""

from __future__ import annotations

from topolog.pipeline.run import (
    MethodResult,
    PipelineOptions,
    StreamResult,
    choose_methods,
    detect,
    run_stream,
)

__all__ = [
    "MethodResult",
    "PipelineOptions",
    "StreamResult",
    "choose_methods",
    "detect",
    "run_stream",
]
