"""Release frames to a live pipeline through a queue that says how far behind it is.

A reader thread decodes the frames and releases each one at its log-time pace (a replayed log), or
as it arrives (a live source), into a queue the pipeline takes from. So the queue is real: its
length is how many released frames wait for the pipeline, and a frame's latency is measured from
its release to the end of its detection, waiting included.

Nothing is dropped unless asked: with ``drop_when_late`` the pipeline, when frames wait, skips to
the newest one and counts the others in :attr:`FrameQueue.skipped`; otherwise the queue holds every
frame (up to ``max_queue``, beyond which the reader waits: a replayed log then falls behind its
pace, which the latencies show, and a live source's own buffer takes the excess, counting what it
loses).
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from topolog.output.interrupt import Terminated
from topolog.pipeline.run import PaceClock
from topolog.recording.frames import Frame

log = logging.getLogger(__name__)

_END = object()


class FrameQueue:
    """The pacer of a live run (a :class:`~topolog.pipeline.run.StreamObserver`'s ``paced``).

    Parameters
    ----------
    pace : bool
        Release each frame at its log time divided by the run's speed (a replayed log); False:
        as soon as it is decoded (a live source, already paced by the robot).
    drop_when_late : bool
        Skip to the newest waiting frame instead of processing every one.
    max_queue : int
        Frames held before the reader waits.
    on_release : callable(frame), optional
        Called in the reader thread as each frame is released (e.g. publish its raw image).
    idle_timeout : float, optional
        End the stream when no frame came for this many seconds (a live source that went quiet);
        None: wait for ever.
    end_on_interrupt : bool
        Ctrl-C, SIGTERM or SIGHUP while waiting for a frame ends the stream (its places are
        finished and written) instead of the run.

    Attributes
    ----------
    queued : int
        Frames waiting after the one being processed was taken.
    max_queued : int
    skipped : int
        Frames skipped by ``drop_when_late``.
    release : float
        Release time (``time.perf_counter``) of the frame being processed.
    """

    def __init__(self, *, pace: bool = True, drop_when_late: bool = False, max_queue: int = 512,
                 on_release: Callable[[Frame], None] | None = None,
                 idle_timeout: float | None = None, end_on_interrupt: bool = False) -> None:
        self.pace = pace
        self.idle_timeout = idle_timeout
        self.end_on_interrupt = end_on_interrupt
        #: Why the stream ended early ("idle", "interrupted"), "" when its frames ran out.
        self.ended = ""
        self.drop_when_late = drop_when_late
        self.max_queue = max(1, max_queue)
        self.on_release = on_release
        self.queued = 0
        self.max_queued = 0
        self.skipped = 0
        self.release = 0.0

    def paced(
        self, frames: Iterator[Frame], speed: float, report: dict[str, Any],
        max_gap_s: float = 5.0,
    ) -> Iterator[tuple[Frame, float]]:
        """Yield ``(frame, release time)`` as the pipeline takes them; see the module docstring.

        ``report`` gets ``decode_s`` (0: decoding is the reader's) and ``released_at`` (when the
        pipeline took the frame), as ``topolog.pipeline.run`` expects of a pacer; a paced replay
        cuts a gap longer than ``max_gap_s`` wall seconds to it, as a file run does
        (``gaps_cut``, ``gap_skipped_ns``).

        Raises
        ------
        Exception
            Whatever reading or decoding the frames raised, at the frame it failed on.
        """
        items: queue.Queue[Any] = queue.Queue(maxsize=self.max_queue)
        stop = threading.Event()
        clock = PaceClock(speed, max_gap_s)
        report.setdefault("gaps_cut", 0)
        reader = threading.Thread(target=self._read, args=(frames, clock, items, stop),
                                  name="topolog-live-reader", daemon=True)
        reader.start()
        try:
            while True:
                try:
                    item = items.get(timeout=self.idle_timeout)
                except queue.Empty:
                    self.ended = "idle"
                    return
                except (KeyboardInterrupt, Terminated) as interrupt:
                    if not self.end_on_interrupt:
                        raise
                    self.ended = ("interrupted" if isinstance(interrupt, KeyboardInterrupt)
                                  else f"stopped by {interrupt.name}")
                    log.warning("stream %s: finishing its places and what is recorded (a second "
                                "interrupt stops at once, writing nothing)", self.ended)
                    return
                if self.drop_when_late:
                    while item is not _END and not isinstance(item, BaseException):
                        try:
                            newer = items.get_nowait()
                        except queue.Empty:
                            break
                        if newer is _END or isinstance(newer, BaseException):
                            items.put(newer)  # handled after this frame
                            break
                        self.skipped += 1
                        item = newer
                if item is _END:
                    return
                if isinstance(item, BaseException):
                    raise item
                frame, self.release = item
                self.queued = items.qsize()
                self.max_queued = max(self.max_queued, self.queued)
                report["decode_s"] = 0.0
                report["released_at"] = time.perf_counter()
                report["gaps_cut"], report["gap_skipped_ns"] = clock.gaps_cut, clock.skipped_ns
                yield frame, self.release
        finally:
            stop.set()
            try:
                while True:  # unblock a reader waiting for room
                    items.get_nowait()
            except queue.Empty:
                pass
            # A reader blocked on a live source ends when the source is closed (daemon thread).
            reader.join(timeout=1.0)

    def _read(self, frames: Iterator[Frame], clock: PaceClock, items: queue.Queue[Any],
              stop: threading.Event) -> None:
        try:
            for frame in frames:
                now = time.perf_counter()
                release = now
                if self.pace:
                    release = clock.due(frame.log_time, now)
                    if stop.wait(max(0.0, release - now)):
                        return
                if self.on_release is not None:
                    self.on_release(frame)
                if not _put(items, (frame, release), stop):
                    return
        except BaseException as error:  # noqa: BLE001 - raised again in the pipeline's thread
            _put(items, error, stop)
            return
        _put(items, _END, stop)


def _put(items: queue.Queue[Any], item: object, stop: threading.Event) -> bool:
    """Put ``item``, waiting for room until ``stop``; False when stopped first."""
    while not stop.is_set():
        try:
            items.put(item, timeout=0.1)
            return True
        except queue.Full:
            continue
    return False
