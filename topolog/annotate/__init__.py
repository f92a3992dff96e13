"""The annotate job: run the pipeline on one log and write the results where they belong."""

from __future__ import annotations

from topolog.annotate.job import AnnotateResult, annotate_log

__all__ = ["AnnotateResult", "annotate_log"]
