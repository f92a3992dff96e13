"""The pipeline: recording -> descriptors -> detectors -> places, for one camera stream.

``options`` says what a run computes, ``params`` holds every stage's parameters, ``run`` runs one
camera stream, ``detection`` is the detection stage (also fed from stored arrays), ``results``
holds what a run produced.
"""

from __future__ import annotations

from topolog.pipeline.detection import detect
from topolog.pipeline.options import (
    DESCRIPTOR_OF,
    METHOD_CHOICES,
    METHODS,
    PipelineOptions,
    RunSpec,
    choose_methods,
)
from topolog.pipeline.params import Parameters
from topolog.pipeline.results import MethodResult, RealtimeReport, StreamResult
from topolog.pipeline.run import run_stream

__all__ = [
    "DESCRIPTOR_OF",
    "METHODS",
    "METHOD_CHOICES",
    "MethodResult",
    "Parameters",
    "PipelineOptions",
    "RealtimeReport",
    "RunSpec",
    "StreamResult",
    "choose_methods",
    "detect",
    "run_stream",
]
