"""Engines that run :func:`topolog.batch.task.run_log` over many jobs and yield rows as they finish.

``local``
    A :class:`concurrent.futures.ProcessPoolExecutor` of N spawned workers (spawn: the same on every
    platform, and no fork of a driver that holds threads). At most N jobs are in flight, so a batch
    of thousands of logs holds N jobs in memory, not thousands. Worker log records are sent back
    through a queue and handled by the driver's logging (so they pass through the progress bar).

    A worker that dies outright (a crash in native code, the kernel's out-of-memory killer) breaks
    the whole pool, and every job then in flight is a suspect. The pool is restarted; each suspect
    is rerun *alone* (nothing else in flight), so a second crash names the culprit exactly, and
    innocent neighbours finish normally. A job that took down its worker more than ``max_retries``
    times is a failed row.

``ray``
    One Ray task per log, ``ray.remote(max_retries=...)``: Ray reruns a task whose worker died (node
    lost, worker killed); after that the task is a failed row. ``ray.init(address=...)`` joins a
    cluster, or a local Ray with ``num_cpus=jobs`` starts (and is shut down at the end). Ray is an
    optional extra, imported only here.

Frame progress: each worker reports its log's frames done so far, a few times a second
(:data:`topolog.batch.task.REPORT_INTERVAL_S`), through a queue (``local``) or a small Ray actor
(``ray``); the driver hands them to ``on_progress``, so a bar moves per frame, not per log.
"""

from __future__ import annotations

import logging
import logging.handlers
import multiprocessing
import os
import sys
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from topolog.batch.task import empty_row, run_log
from topolog.errors import MissingExtraError, TopologError

log = logging.getLogger(__name__)

ENGINES = ("local", "ray")


def _crash_row(job: dict[str, Any], attempts: int) -> dict[str, Any]:
    row = empty_row(job)
    row["error"] = (
        f"{job['path']}: the worker process died while annotating it ({attempts} attempts; a "
        "crash in native code or out of memory)"
    )
    return row


# ---------------------------------------------------------------------------------------- local
class _Relay(logging.Handler):
    """Driver side: hand a worker's log record to the driver's logger of the same name."""

    def emit(self, record: logging.LogRecord) -> None:
        logging.getLogger(record.name).handle(record)


#: Math libraries' thread pools, one thread per worker unless the user set them: N workers already
#: fill N cores (more threads only contend), and it is what Ray does for a one-CPU task, so both
#: engines compute the same bits (BLAS reductions round differently with another thread count).
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


#: Called with ``(path, frames done so far)`` while a log runs.
ProgressCallback = Callable[[str, int], None]

#: worker side: where this worker's progress reports go (set by :func:`_init_worker`)
_progress_queue: Any = None


def _init_worker(queue: Any, level: int, progress: Any = None) -> None:
    """Set up a worker: one math thread; log records and progress reports go to the driver."""
    global _progress_queue
    _progress_queue = progress
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")  # read when numpy loads, which is after this (lazily)
    root = logging.getLogger()
    root.handlers = [logging.handlers.QueueHandler(queue)]
    root.setLevel(level)
    if "numpy" in sys.modules:
        logging.getLogger(__name__).debug("numpy loaded before the worker set its thread count")


def _report(path: str, frames: int) -> None:
    _progress_queue.put((path, frames))


def _run_reporting(job: dict[str, Any]) -> dict[str, Any]:
    """Worker side: :func:`run_log` with its progress sent to the driver's queue."""
    return run_log(job, _report if _progress_queue is not None else None)


def _relay_progress(progress: Any, on_progress: ProgressCallback) -> None:
    """Driver side: hand the workers' progress reports to ``on_progress`` until told to stop."""
    while True:
        item = progress.get()
        if item is None:
            return
        on_progress(*item)


def run_local(
    jobs: list[dict[str, Any]],
    *,
    workers: int,
    max_retries: int = 2,
    on_progress: ProgressCallback | None = None,
) -> Iterator[dict[str, Any]]:
    """Run jobs on a pool of ``workers`` spawned processes; yield each row when it completes.

    Parameters
    ----------
    jobs : list of dict
        From :func:`topolog.batch.task.make_job`.
    workers : int
        Number of worker processes (at least 1).
    max_retries : int
        Reruns of a job whose worker process died, before it is a failed row.
    on_progress : callable(path, frames), optional
        Called (from a driver thread) with each log's frames done so far while it runs.

    Yields
    ------
    dict
        Rows of :func:`topolog.batch.task.run_log`, in completion order.
    """
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    listener = logging.handlers.QueueListener(queue, _Relay())
    listener.start()
    progress = context.Queue() if on_progress is not None else None
    relay = None
    if progress is not None and on_progress is not None:
        relay = threading.Thread(target=_relay_progress, args=(progress, on_progress),
                                 name="topolog-batch-progress", daemon=True)
        relay.start()
    level = logging.getLogger().getEffectiveLevel()
    pending = deque(range(len(jobs)))
    suspects: deque[int] = deque()
    crashes = [0] * len(jobs)
    running: dict[Future[dict[str, Any]], int] = {}
    executor: ProcessPoolExecutor | None = None
    try:
        while pending or suspects or running:
            if executor is None:
                executor = ProcessPoolExecutor(
                    max_workers=workers, mp_context=context, initializer=_init_worker,
                    initargs=(queue, level, progress),
                )
            while len(running) < workers:
                if suspects:
                    if running:  # a suspect runs alone
                        break
                    index = suspects.popleft()
                elif pending:
                    index = pending.popleft()
                else:
                    break
                try:
                    running[executor.submit(_run_reporting, jobs[index])] = index
                except BrokenProcessPool:  # a worker died while idle: not this job's doing
                    (suspects if crashes[index] else pending).appendleft(index)
                    if not running:
                        executor.shutdown(wait=True)
                        executor = None
                    break
                if suspects or crashes[index]:
                    break
            if executor is None:
                continue
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                index = running.pop(future)
                try:
                    yield future.result()
                except BrokenProcessPool:
                    broken = True
                    running[future] = index  # settled with the others below
            if not broken:
                continue
            # Every job in flight went down with the pool; finished ones keep their result.
            for future, index in list(running.items()):
                if future.done() and future.exception() is None:
                    yield future.result()
                    continue
                crashes[index] += 1
                if crashes[index] > max_retries:
                    yield _crash_row(jobs[index], crashes[index])
                else:
                    log.debug("%s: worker died; rerunning it alone", jobs[index]["path"])
                    suspects.append(index)
            running.clear()
            executor.shutdown(wait=True)
            executor = None
    finally:
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
        listener.stop()
        queue.close()
        if progress is not None and relay is not None:
            progress.put(None)
            relay.join(timeout=5)
            progress.close()


# ------------------------------------------------------------------------------------------ ray
def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise MissingExtraError("ray", "ray") from None
    return ray


class _ProgressBox:
    """A Ray actor holding each running log's latest frame count (newest report wins)."""

    def __init__(self) -> None:
        self.latest: dict[str, int] = {}

    def report(self, path: str, frames: int) -> None:
        """Store a log's frames done so far."""
        self.latest[path] = frames

    def take(self) -> dict[str, int]:
        """Return the reports since the last call and forget them."""
        out, self.latest = self.latest, {}
        return out


def _run_ray_job(job: dict[str, Any], box: Any) -> dict[str, Any]:
    """Ray task side: :func:`run_log` with its progress sent to the driver's actor."""
    report = None if box is None else (lambda path, frames: box.report.remote(path, frames))
    return run_log(job, report)


def run_ray(
    jobs: list[dict[str, Any]],
    *,
    workers: int,
    address: str | None = None,
    max_retries: int = 2,
    on_progress: ProgressCallback | None = None,
) -> Iterator[dict[str, Any]]:
    """Run one Ray task per job; yield each row when it completes.

    Parameters
    ----------
    jobs : list of dict
        From :func:`topolog.batch.task.make_job`; the paths must be readable at the same absolute
        path on every node (shared storage).
    workers : int
        ``num_cpus`` of a local Ray (no address); with an address, the most tasks in flight.
    address : str, optional
        A Ray cluster (``ray://head:10001`` or ``auto``); a local Ray is started when None.
    max_retries : int
        Ray reruns of a task whose worker died.
    on_progress : callable(path, frames), optional
        Called with each log's frames done so far while it runs (polled twice a second).

    Yields
    ------
    dict
        Rows of :func:`topolog.batch.task.run_log`, in completion order.

    Raises
    ------
    MissingExtraError
        Ray is not installed.
    TopologError
        The cluster cannot be reached.
    """
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        try:
            if address:
                ray.init(address=address, logging_level=logging.WARNING)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.WARNING)
        except Exception as error:
            where = f"the Ray cluster at {address}" if address else "a local Ray"
            raise TopologError(f"cannot start {where}: {type(error).__name__}: {error}") from None
    task = ray.remote(num_cpus=1, max_retries=max_retries)(_run_ray_job)
    box = ray.remote(num_cpus=0)(_ProgressBox).remote() if on_progress is not None else None
    pending = deque(range(len(jobs)))
    running: dict[Any, int] = {}
    try:
        while pending or running:
            while pending and len(running) < workers:
                index = pending.popleft()
                running[task.remote(jobs[index], box)] = index
            ready, _ = ray.wait(list(running), num_returns=1, timeout=0.5)
            if box is not None and on_progress is not None:
                for path, frames in ray.get(box.take.remote()).items():
                    on_progress(path, frames)
            for ref in ready:
                index = running.pop(ref)
                try:
                    yield ray.get(ref)
                except ray.exceptions.WorkerCrashedError:
                    yield _crash_row(jobs[index], max_retries + 1)
                except Exception as error:  # a task Ray could not run; the batch carries on
                    row = empty_row(jobs[index])
                    first = (str(error).splitlines() or [""])[0]
                    row["error"] = f"{type(error).__name__}: {first}"
                    yield row
    finally:
        for ref in running:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
