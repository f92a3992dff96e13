r"""A progress bar in recording time that log lines go through.

On a terminal the bar is redrawn in place on stderr (``\r``) and a log record first clears it,
prints its line and redraws the bar, so the two never interleave. When stderr is not a terminal, or
with ``--no-progress``, no bar is drawn at all and log lines are printed plainly: CI logs and batch
jobs stay clean.
"""

from __future__ import annotations

import logging
import sys
import time
from types import TracebackType
from typing import TextIO


class Progress:
    """Progress over a span of recording time.

    Parameters
    ----------
    total_ns : int
        Recording time covered when the work is done (last minus first log time).
    label : str
        Shown before the bar (e.g. the camera topic).
    enabled : bool or None
        Draw the bar; None means "when stderr is a terminal".
    stream : file, optional
        Where to draw (stderr by default).
    min_interval : float
        Seconds between redraws (drawing costs time on the hot path).
    """

    def __init__(
        self,
        total_ns: int,
        label: str = "",
        *,
        enabled: bool | None = None,
        stream: TextIO | None = None,
        min_interval: float = 0.1,
    ) -> None:
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.total_ns = max(int(total_ns), 1)
        self.label = label
        self.min_interval = min_interval
        self.frames = 0
        self.done_ns = 0
        self._started = time.perf_counter()
        self._last_draw = 0.0
        self._handler: _BarAwareHandler | None = None

    def __enter__(self) -> Progress:
        if self.enabled:
            self._handler = _BarAwareHandler(self)
            root = logging.getLogger()
            self._saved = root.handlers[:]
            root.handlers = [self._handler]
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self.enabled:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()
            logging.getLogger().handlers = self._saved

    def update(self, done_ns: int, frames: int = 1) -> None:
        """Record progress: ``done_ns`` of recording time processed, ``frames`` more frames."""
        self.done_ns = max(self.done_ns, int(done_ns))
        self.frames += frames
        if self.enabled:
            self._draw()

    def clear(self) -> None:
        """Erase the bar from the terminal line (nothing when no bar is drawn)."""
        if self.enabled:
            self.stream.write("\r\033[K")

    def _draw(self, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_draw < self.min_interval:
            return
        self._last_draw = now
        fraction = min(self.done_ns / self.total_ns, 1.0)
        width = 28
        filled = int(round(fraction * width))
        elapsed = max(now - self._started, 1e-9)
        self.stream.write(
            f"\r\033[K{self.label} [{'#' * filled}{'.' * (width - filled)}] "
            f"{self.done_ns / 1e9:7.1f}/{self.total_ns / 1e9:.1f} s  "
            f"{self.frames} frames  {self.frames / elapsed:6.1f} frames/s"
        )
        self.stream.flush()


class _BarAwareHandler(logging.Handler):
    def __init__(self, progress: Progress) -> None:
        super().__init__()
        self.progress = progress
        self.setFormatter(logging.Formatter("topolog: %(levelname)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        self.progress.clear()
        self.progress.stream.write(self.format(record) + "\n")
        self.progress._draw(force=True)
