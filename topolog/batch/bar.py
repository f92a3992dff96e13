"""One progress bar over the logs of a batch (and the frames they held).

It is :class:`topolog.annotate.progress.Progress` counting logs instead of recording time, so it
draws only on a terminal (or when asked) and log lines pass through it the same way. Frames are
counted when a log completes: the per-log function reports its totals at the end, not frame by
frame.
"""

from __future__ import annotations

import time
from typing import Any, TextIO

from topolog.annotate.progress import Progress


class BatchProgress(Progress):
    """Progress over ``total`` logs.

    Parameters
    ----------
    total : int
        Number of logs in the batch.
    enabled : bool or None
        Draw the bar; None means "when stderr is a terminal".
    stream : file, optional
        Where to draw (stderr by default).
    """

    def __init__(self, total: int, *, enabled: bool | None = None,
                 stream: TextIO | None = None) -> None:
        super().__init__(total, "batch", enabled=enabled, stream=stream)
        self.logs = 0
        self.failed = 0
        self.skipped = 0

    def __enter__(self) -> BatchProgress:
        super().__enter__()
        return self

    def log_done(self, row: dict[str, Any]) -> None:
        """Count one finished log (a summary row)."""
        self.logs += 1
        self.failed += row["status"] == "failed"
        self.skipped += row["status"] == "skipped"
        self.update(self.logs, frames=int(row["frames"]))

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_draw < self.min_interval:
            return
        self._last_draw = now
        width = 28
        filled = int(round(min(self.logs / self.total_ns, 1.0) * width))
        elapsed = max(now - self._started, 1e-9)
        self.stream.write(
            f"\r\033[K{self.label} [{'#' * filled}{'.' * (width - filled)}] "
            f"{self.logs}/{self.total_ns} logs ({self.skipped} skipped, {self.failed} failed)  "
            f"{self.frames} frames  {self.frames / elapsed:6.1f} frames/s"
        )
        self.stream.flush()
