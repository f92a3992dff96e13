"""``topolog batch``: annotate many logs, resumably, on this machine or a Ray cluster.

:func:`run_batch` expands the inputs, builds one job per log, runs them on an engine
(:mod:`topolog.batch.engines`) and writes one summary row per log as it completes (flushed, so an
interrupted batch keeps the rows it had). A rerun skips every log whose ``topolog`` metadata records
the same version and parameters (unless ``reannotate``), so an interrupted batch rerun does only the
rest.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

from topolog.batch.bar import BatchProgress
from topolog.batch.engines import ENGINES, run_local, run_ray
from topolog.batch.inputs import expand_inputs, output_paths
from topolog.batch.task import DEFAULT_TASK, make_job
from topolog.errors import OutputError, ParameterError
from topolog.pipeline.options import RunSpec
from topolog.recording.remote import is_url, local_or_url

log = logging.getLogger(__name__)

STATUSES = ("ok", "skipped", "failed")


@dataclass(frozen=True)
class LogRow:
    """The outcome of one log: a line of the summary JSONL.

    Attributes
    ----------
    path : str
        The log as the inputs named it.
    status : {"ok", "skipped", "failed"}
        ``skipped``: already annotated with this version and these parameters.
    output : str or None
        The file holding the annotations (the log itself when appended in place).
    frames, places, change_points, transitions, revisits, frames_skipped : int
        Totals over the log's camera streams and methods (when skipped: those of the run that
        annotated it, as its ``topolog`` metadata records them; 0 when failed).
    seconds : float
        Wall time of the log in its worker.
    error : str or None
        One line saying why it failed.
    """

    path: str
    status: str
    output: str | None
    frames: int
    places: int
    change_points: int
    transitions: int
    revisits: int
    frames_skipped: int
    seconds: float
    error: str | None

    @classmethod
    def from_dict(cls, row: dict[str, Any]) -> LogRow:
        """Build a row from a parsed summary line.

        Parameters
        ----------
        row : dict
            One line of the summary JSONL, parsed; keys that are not fields are ignored.

        Raises
        ------
        KeyError
            A field is missing from ``row``.
        """
        return cls(**{name: row[name] for name in cls.__dataclass_fields__})

    def to_json(self) -> str:
        """Return the row as one line of JSON, fields in declaration order."""
        return json.dumps(asdict(self), sort_keys=False)


@dataclass(frozen=True)
class BatchResult:
    """What a batch did.

    Attributes
    ----------
    rows : tuple of LogRow
        One per log, in input order.
    engine : str
    workers : int
    wall_seconds : float
    summary : Path or None
        The JSONL written.
    """

    rows: tuple[LogRow, ...]
    engine: str
    workers: int
    wall_seconds: float
    summary: Path | None = None

    def count(self, status: str) -> int:
        """Return how many logs ended with ``status`` (one of :data:`STATUSES`)."""
        return sum(r.status == status for r in self.rows)

    @property
    def exit_code(self) -> int:
        """0 when every log is ok or skipped, 1 when any failed."""
        return 1 if self.count("failed") else 0

    def totals(self) -> dict[str, Any]:
        """Return counts over the batch (JSON-able): logs by status, summed totals, rates."""
        frames = sum(r.frames for r in self.rows)
        wall = max(self.wall_seconds, 1e-9)
        out: dict[str, Any] = {"logs": len(self.rows)}
        out.update({status: self.count(status) for status in STATUSES})
        for name in ("frames", "places", "change_points", "transitions", "revisits",
                     "frames_skipped"):
            out[name] = sum(getattr(r, name) for r in self.rows)
        out.update(
            engine=self.engine,
            workers=self.workers,
            seconds=round(self.wall_seconds, 3),
            logs_per_s=round(len(self.rows) / wall, 3),
            frames_per_s=round(frames / wall, 1),
        )
        return out


def format_totals(result: BatchResult) -> str:
    """Return the end-of-batch lines for people: totals, each failed log and its error."""
    t = result.totals()
    lines = [
        f"{t['logs']} logs: {t['ok']} ok, {t['skipped']} skipped, {t['failed']} failed; "
        f"{t['frames']} frames, {t['places']} places, {t['change_points']} change points, "
        f"{t['transitions']} transitions, {t['revisits']} revisits; {t['seconds']:.1f} s "
        f"({t['logs_per_s']:.2f} logs/s, {t['frames_per_s']:.0f} frames/s, {t['engine']} x"
        f"{t['workers']})"
    ]
    lines += [f"failed: {_failure_line(r)}" for r in result.rows if r.status == "failed"]
    if result.summary is not None:
        lines.append(f"summary: {result.summary}")
    return "\n".join(lines)


def _failure_line(row: LogRow) -> str:
    """One line naming the log and its error (TopologError messages already start with the file)."""
    error = row.error or "failed"
    named = error.startswith((row.path, str(Path(row.path).resolve())))
    return error if named else f"{row.path}: {error}"


#: retries of a worker that died, per log: each is a whole run of the log again
MAX_RETRIES = 100


class _SummaryFile:
    """The batch's JSON-lines summary, made (and an earlier one replaced) at the first row.

    A batch that fails before any log ran (the engine does not start) leaves an earlier summary
    as it was. A summary that cannot be written midway (a disk full) is said once; the runs go
    on.
    """

    def __init__(self, path: Path | None) -> None:
        self.path = path
        self._handle: IO[str] | None = None
        self._failed = False
        if path is None:
            return
        folder = next((f for f in (path.parent, *path.parent.parents) if f.exists()), Path("."))
        if not os.access(folder, os.W_OK) or (path.exists() and not os.access(path, os.W_OK)):
            raise OutputError("cannot write the summary: Permission denied", path)

    def write(self, row: LogRow) -> None:
        """Add one row (the file is flushed after each: a killed batch keeps its rows)."""
        if self.path is None or self._failed:
            return
        try:
            if self._handle is None:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                # A batch's summary describes that batch: a rerun rewrites it, and its skipped
                # rows stand for the logs an earlier run finished.
                self._handle = open(self.path, "w", encoding="utf-8")  # noqa: SIM115 - close()
            self._handle.write(row.to_json() + "\n")
            self._handle.flush()
        except OSError as error:
            log.warning("%s: cannot write the summary (%s)", self.path, error.strerror or error)
            self._failed = True

    def close(self) -> None:
        """Close the file (its last write may have failed: said then)."""
        if self._handle is not None:
            with contextlib.suppress(OSError):
                self._handle.close()


def run_batch(
    inputs: Sequence[str | Path],
    spec: RunSpec | None = None,
    *,
    jobs: int | None = None,
    engine: str = "local",
    address: str | None = None,
    output_dir: str | Path | None = None,
    reannotate: bool = False,
    summary: str | Path | None = None,
    progress: bool | None = None,
    max_retries: int = 2,
    task: str = DEFAULT_TASK,
    sidecar: bool = False,
) -> BatchResult:
    """Annotate every log the inputs name, each isolated from the others.

    The local engine spawns its workers, and a spawned worker imports the caller's main script: a
    script that calls this needs the usual ``if __name__ == "__main__":`` guard.

    Parameters
    ----------
    inputs : sequence of str or Path
        Log files, rosbag2 folders, folders to search, globs, and URLs of MCAP objects, prefixes
        or globs in object storage (see :func:`expand_inputs`).
    spec : RunSpec, optional
        What to compute on every log, as for :func:`topolog.annotate.annotate_log`.
    jobs : int, optional
        Workers (``local``) or CPUs of a local Ray; default ``os.cpu_count()``. With a Ray
        ``address``, the most tasks in flight (default: all, Ray schedules them).
    engine : {"local", "ray"}
    address : str, optional
        Ray cluster address (``engine="ray"`` only).
    output_dir : str or Path, optional
        Write ``<stem>.topolog.mcap`` copies there (see :func:`output_paths`) instead of appending
        to MCAP logs in place (ROS1 and rosbag2 logs otherwise get ``<name>.topolog.mcap``
        beside them); with ``sidecar``, and for logs in object storage, their sidecars. A local
        folder or a URL prefix.
    reannotate : bool
        Annotate again the logs already annotated with this version and these parameters.
    summary : str or Path, optional
        JSONL file, one :class:`LogRow` per line, written as logs complete.
    progress : bool or None
        Draw the progress bar (None: when stderr is a terminal).
    max_retries : int
        Reruns of a log whose worker process died (local) or whose Ray task failed.
    task : str
        ``module:function`` of the per-log function; the default is the only production value.
    sidecar : bool
        Leave MCAP logs untouched: write each one's sidecar (:mod:`topolog.output.sidecar`)
        beside it, or into ``output_dir``. Logs in object storage always get a sidecar (there is
        no in-place append there, and a copy would fetch the whole log).

    Returns
    -------
    BatchResult

    Raises
    ------
    ParameterError
        No inputs matched, a missing path, bad ``jobs``, ``engine``, ``method`` or ``address``;
        a URL input with neither ``sidecar`` nor ``output_dir``.
    RecordingError
        A URL input that cannot be listed (no such bucket, no credentials, ...).
    MissingExtraError
        ``engine="ray"`` without Ray installed.
    """
    if isinstance(inputs, (str, Path)):  # one log or pattern (iterating a str splits it)
        inputs = [inputs]
    if engine not in ENGINES:
        raise ParameterError(f"--engine must be {' or '.join(ENGINES)}, got {engine!r}")
    if jobs is not None and jobs < 1:
        raise ParameterError(f"--jobs must be at least 1, got {jobs}")
    if not 0 <= max_retries <= MAX_RETRIES:  # (Ray's task options hold a C int)
        raise ParameterError(f"--max-retries must be 0 to {MAX_RETRIES}, got {max_retries}")
    if address and engine != "ray":
        raise ParameterError("--address is for --engine ray")
    out_dir = None if output_dir is None else local_or_url(output_dir)
    remote = [str(p) for p in inputs if is_url(p)]
    if remote and not sidecar and out_dir is None:
        raise ParameterError("is in object storage, where nothing is annotated in place: pass "
                             "--sidecar (beside each log) or --output-dir (local or a URL)",
                             remote[0])
    if isinstance(out_dir, Path) and os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise OutputError("is a file, not a folder: give --output-dir a folder", out_dir)
    logs = expand_inputs(inputs, exclude=[out_dir] if out_dir is not None else [])
    sidecars = [sidecar or is_url(p) for p in logs]
    outputs: list[Path | str | None] = (
        list(output_paths(logs, out_dir, sidecars=sidecars)) if out_dir is not None
        else [None] * len(logs)
    )
    summary_path = None if summary is None else Path(summary)
    if summary_path is not None:  # before anything is made: never over a log of the batch
        from topolog.output.sidecar import sidecar_path
        from topolog.output.targets import check_text_output

        beside = [sidecar_path(p) for p, o, s in zip(logs, outputs, sidecars, strict=True)
                  if s and o is None and not is_url(p)]
        check_text_output(summary_path, inputs=[*logs, *outputs, *beside])
    made_folder = isinstance(out_dir, Path) and not out_dir.exists()
    if isinstance(out_dir, Path):
        try:
            out_dir.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise OutputError(f"cannot create the output folder: {error.strerror}",
                              out_dir) from None
    spec = spec or RunSpec()
    cpus = jobs or os.cpu_count() or 1
    # Several logs at once already use every core: threads inside each worker only contend.
    threads = cpus == 1
    job_list = [
        make_job(p, output=o, spec=spec, reannotate=reannotate, task=task, threads=threads,
                 sidecar=s)
        for p, o, s in zip(logs, outputs, sidecars, strict=True)
    ]
    summary_file = _SummaryFile(summary_path)
    done: dict[str, LogRow] = {}
    started = time.perf_counter()
    try:
        with BatchProgress(len(job_list), enabled=progress) as bar:
            # Workers report frames only when a bar shows them (each report is a message).
            on_progress = bar.log_progress if bar.enabled else None
            if engine == "local":
                workers = min(cpus, len(job_list))
                rows_iter = run_local(job_list, workers=workers, max_retries=max_retries,
                                      on_progress=on_progress)
            else:
                # On a cluster Ray knows the CPUs; without --jobs every task is submitted at once.
                workers = cpus if (jobs or not address) else len(job_list)
                rows_iter = run_ray(job_list, workers=workers, address=address,
                                    max_retries=max_retries, on_progress=on_progress)
            for raw in rows_iter:
                if "traceback" in raw:
                    log.debug("%s:\n%s", raw["path"], raw["traceback"])
                row = LogRow.from_dict(raw)
                summary_file.write(row)
                if row.status == "failed":
                    log.warning("%s", _failure_line(row))
                else:
                    log.debug("%s: %s in %.1f s", row.path, row.status, row.seconds)
                done[row.path] = row
                bar.log_done(raw)
    except BaseException:
        if made_folder and not done and isinstance(out_dir, Path):  # (the engine did not start)
            with contextlib.suppress(OSError):
                out_dir.rmdir()  # only if empty
        raise
    finally:
        summary_file.close()
    wall = time.perf_counter() - started
    rows = tuple(done[str(p)] for p in logs if str(p) in done)
    return BatchResult(rows=rows, engine=engine, workers=workers, wall_seconds=wall,
                       summary=summary_path)
