"""One progress bar over the logs of a batch and their frames.

It is :class:`topolog.annotate.progress.Progress` counting logs instead of recording time, so it
draws only on a terminal (or when asked) and log lines pass through it the same way. Frames move
while logs run: the workers report each log's frames done so far (:mod:`topolog.batch.engines`),
and a log's final count replaces its running one when it completes.
"""

from __future__ import annotations

import threading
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
        self.running: dict[str, int] = {}
        self._lock = threading.Lock()  # progress reports arrive on another thread

    def __enter__(self) -> BatchProgress:
        super().__enter__()
        return self

    def log_progress(self, path: str, frames: int) -> None:
        """Record a running log's frames done so far (a worker's report)."""
        with self._lock:
            self.running[path] = max(self.running.get(path, 0), int(frames))
            if self.enabled:
                self._draw()

    def log_done(self, row: dict[str, Any]) -> None:
        """Count one finished log (a summary row); its final count replaces its running one."""
        with self._lock:
            self.running.pop(str(row.get("path")), None)
            self.logs += 1
            self.failed += row["status"] == "failed"
            self.skipped += row["status"] == "skipped"
            self.update(self.logs, frames=int(row["frames"]))

    @property
    def frames_so_far(self) -> int:
        """Frames of finished logs plus the running logs' reported frames."""
        return self.frames + sum(self.running.values())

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
            f"{self.frames_so_far} frames  {self.frames_so_far / elapsed:6.1f} frames/s"
        )
        self.stream.flush()
