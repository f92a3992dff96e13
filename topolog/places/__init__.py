"""Places: segments from detector events, and the place graph with revisits."""

from __future__ import annotations

from topolog.places.graph import (
    PlaceGraph,
    PlaceGraphBuilder,
    Segment,
    segments_from_events,
)
from topolog.places.keyframes import KeyframeGraphBuilder

__all__ = [
    "KeyframeGraphBuilder",
    "PlaceGraph",
    "PlaceGraphBuilder",
    "Segment",
    "segments_from_events",
]
