"""Places: segments from detector events, and the place graph with revisits."""

from __future__ import annotations

from topolog.places.graph import (
    PlaceGraph,
    PlaceGraphBuilder,
    Segment,
    segments_from_events,
)

__all__ = ["PlaceGraph", "PlaceGraphBuilder", "Segment", "segments_from_events"]
