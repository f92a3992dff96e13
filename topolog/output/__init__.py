"""topolog.output: write MCAP files safely: journaled in-place append, recovery, atomic files."""

from __future__ import annotations

from topolog.output.append_base import read_topolog_metadata
from topolog.output.mcap_append import AnnotationSink, recover

__all__ = ["AnnotationSink", "read_topolog_metadata", "recover"]
