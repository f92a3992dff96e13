"""The per-log task both engines run: :func:`topolog.annotate.annotate_log`, isolated.

:func:`run_log` is a top-level function taking and returning plain dicts, so that it pickles by
reference for a spawned process pool and for Ray. It never raises: a :class:`TopologError` becomes a
failed row with its one-line message, any other exception a failed row with the exception type and
message (the traceback travels in the row for the driver to log at debug level). A worker process
that dies outright is the engine's business (retries; see :mod:`topolog.batch.engines`).
"""

from __future__ import annotations

import importlib
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from topolog.errors import TopologError
from topolog.pipeline.options import RunSpec
from topolog.pipeline.params import Parameters
from topolog.recording.remote import is_url, local_or_url

#: The per-log function, as ``module:name``. The same function behind ``topolog annotate``; tests
#: swap in a fake only to provoke worker crashes, which the real function cannot be made to do.
DEFAULT_TASK = "topolog.annotate.job:annotate_log"


def make_job(
    path: Path | str,
    *,
    output: Path | str | None,
    spec: RunSpec,
    reannotate: bool,
    task: str = DEFAULT_TASK,
    threads: bool = True,
    sidecar: bool = False,
) -> dict[str, Any]:
    """Build a job as a plain dict (paths as absolute strings: Ray workers run in another folder).

    A log in object storage travels as its URL (and its output too, when it is one): each worker
    reads the object itself, by range requests, wherever it runs.

    The run specification travels as its fields with the parameter overrides (plain data, so a
    job pickles the same way for a process pool and for Ray). ``threads=False`` runs the log
    without decode/descriptor threads (``pipeline.decode_workers`` 0), for workers that share the
    cores with other workers. It is an execution option: the output is the same bytes either way.

    Parameters
    ----------
    path : Path or str
        The log as the inputs named it (its summary row shows this; the worker opens it resolved),
        or its URL.
    output : Path, str or None
        Where to write the annotated copy or the sidecar (a URL stays one); None leaves it to
        :func:`~topolog.annotate.annotate_log`.
    spec : RunSpec
        Cameras, depth, method and parameter overrides (its ``realtime`` and ``speed`` stay behind).
    reannotate : bool
        Annotate again a log already annotated with this version and these parameters.
    task : str
        The per-log function, as ``module:name``.
    threads : bool
        Let the log use decode/descriptor threads.
    sidecar : bool
        Write the log's sidecar instead of appending to it or copying it.

    Returns
    -------
    dict
        The job, for :func:`run_log`.
    """
    return {
        "path": str(path),
        "abspath": _absolute(path),
        "output": None if output is None else _absolute(output),
        "sidecar": sidecar,
        "cameras": list(spec.cameras),
        "depth": spec.depth,
        "method": spec.method,
        "overrides": spec.params.overrides,
        "reannotate": reannotate,
        "task": task,
        "threads": threads,
    }


def _absolute(location: Path | str) -> str:
    """Return a local path resolved, as a string; a URL as it is."""
    return location if isinstance(location, str) and is_url(location) else str(
        Path(location).resolve())


def job_spec(job: dict[str, Any]) -> RunSpec:
    """Rebuild the job's :class:`~topolog.pipeline.RunSpec` from its plain fields.

    With ``threads`` off, ``pipeline.decode_workers`` is 0 unless the overrides set it.
    """
    params = Parameters(job["overrides"])
    if not job.get("threads", True) and "decode_workers" not in job["overrides"].get(
        "pipeline", {}
    ):
        params = params.with_values({"pipeline": {"decode_workers": 0}})
    return RunSpec(
        cameras=tuple(job["cameras"]), depth=job["depth"], method=job["method"], params=params
    )


def empty_row(job: dict[str, Any]) -> dict[str, Any]:
    """Return a row with every field, status ``failed`` and counts at zero (every row's shape)."""
    return {
        "path": job["path"],
        "status": "failed",
        "output": job["output"],
        "frames": 0,
        "places": 0,
        "change_points": 0,
        "transitions": 0,
        "revisits": 0,
        "frames_skipped": 0,
        "seconds": 0.0,
        "error": None,
    }


def _resolve(task: str) -> Callable[..., Any]:
    module, _, name = task.partition(":")
    return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]


#: seconds between two progress reports of one log (each report is a message to the driver)
REPORT_INTERVAL_S = 0.25


def _throttled(path: str, report: Callable[[str, int], None]) -> Callable[[int], None]:
    """Wrap ``report(path, frames)`` into an ``on_frame`` callback called at most every 0.25 s."""
    last = [0.0]

    def on_frame(frames: int) -> None:
        now = time.monotonic()
        if now - last[0] >= REPORT_INTERVAL_S:
            last[0] = now
            report(path, frames)

    return on_frame


def run_log(
    job: dict[str, Any], report: Callable[[str, int], None] | None = None
) -> dict[str, Any]:
    """Annotate one log as :func:`topolog.annotate.annotate_log` does and describe the outcome.

    Parameters
    ----------
    job : dict
        From :func:`make_job`.
    report : callable(path, frames), optional
        Told the log's frames done so far while it runs (at most every
        :data:`REPORT_INTERVAL_S`), for a progress bar that moves per frame.

    Returns
    -------
    dict
        A summary row: path, status (``ok``, ``skipped`` or ``failed``), output, frames, places,
        change_points, transitions, revisits, frames_skipped, seconds, error; and ``traceback`` for
        an unexpected exception.
    """
    started = time.perf_counter()
    row = empty_row(job)
    try:
        annotate_log = _resolve(job["task"])
        extra: dict[str, Any] = {} if report is None else {
            "on_frame": _throttled(job["path"], report)}
        if job.get("sidecar"):
            extra["sidecar"] = True
        result = annotate_log(
            local_or_url(job["abspath"]),
            job_spec(job),
            output=None if job["output"] is None else local_or_url(job["output"]),
            progress=False,
            # The batch owns the names it writes (DIR/<stem>.topolog.mcap, <bag>.topolog.mcap): an
            # existing one that is not current (other parameters, older version) is replaced, as an
            # in-place re-annotation replaces its previous topolog data. A sidecar replaces an
            # earlier sidecar anyway, and a file of another kind at its name is never replaced.
            overwrite=not job.get("sidecar"),
            skip_if_current=not job["reannotate"],
            **extra,
        )
        totals = result.totals()
        row.update({k: totals[k] for k in
                    ("frames", "places", "change_points", "transitions", "revisits",
                     "frames_skipped")})
        row["output"] = str(result.output)
        row["status"] = "skipped" if result.skipped else "ok"
    except TopologError as error:
        row["error"] = str(error)
    except Exception as error:  # one bad log never stops the batch
        row["error"] = f"{type(error).__name__}: {error}"
        row["traceback"] = traceback.format_exc()
    row["seconds"] = round(time.perf_counter() - started, 3)
    return row
