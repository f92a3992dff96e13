"""Batch throughput: logs/s and frames/s for 1 and 2 workers on each engine, and Ray's per-log cost.

    python bench/speed/batch.py [--logs 8] [--fixture F] [--method all] [--repeat 2] [--no-ray]
                                [--no-s3]

Every figure is measured in this run: copies of one fixture are annotated by ``run_batch`` with 1
and then 2 workers (``force``, so each run does the full work), the speed-up is the ratio of the
two wall times, and Ray's overhead per log is a no-op Ray task against a local call of the same
function. A local Ray is started before timing its runs (its start-up is reported apart: a cluster
pays it once).

Object storage (``s3``, unless ``--no-s3`` or moto/s3fs are missing): the same copies in a bucket
of a loopback S3 server (moto's server mode on 127.0.0.1, ``loopback_s3.py``), annotated by URL
into sidecars beside them, against the local files annotated into local sidecars
(``local_sidecar``): the ratio ``s3_vs_local_sidecar`` (per engine and worker count) is what
reading by range requests over HTTP and uploading the sidecar cost, everything else being equal.
Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import loopback_s3
from common import FIXTURES, fail

from topolog.batch import run_batch
from topolog.pipeline import RunSpec


def noop(job: dict[str, Any]) -> dict[str, Any]:
    """Stands for the per-log function: returns at once."""
    return job


class _Nothing:
    skipped = False

    def __init__(self, path: Path) -> None:
        self.output = path

    def totals(self) -> dict[str, int]:
        return dict.fromkeys(("frames", "places", "change_points", "transitions", "revisits",
                              "frames_skipped"), 0)


def annotate_nothing(path: Path, *_: Any, **__: Any) -> _Nothing:
    """Do no work for a log: what is left of a batch is the local engine's own cost."""
    return _Nothing(path)


def _local_overhead(folder: Path, workers: int) -> dict[str, Any]:
    """Wall time of a local batch whose logs cost nothing: pool start-up plus per-log dispatch."""
    started = time.perf_counter()
    # spawned workers import this script as __main__, so the function is found there
    result = run_batch([folder], jobs=workers, task="__main__:annotate_nothing", progress=False)
    wall = time.perf_counter() - started
    return {"workers": workers, "logs": len(result.rows), "seconds": round(wall, 3)}


def _copies(fixture: Path, folder: Path, n: int) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        shutil.copy(fixture, folder / f"log{i:03d}{fixture.suffix}")
    return folder


def _once(folder: Path | str, engine: str, workers: int, method: str,
          sidecar: bool = False) -> tuple[float, int, int]:
    started = time.perf_counter()
    result = run_batch([folder], RunSpec(method=method), engine=engine, jobs=workers,
                       reannotate=True, progress=False, sidecar=sidecar)
    wall = time.perf_counter() - started
    totals = result.totals()
    if totals["failed"]:
        raise SystemExit(f"bench: {totals['failed']} logs failed: {result.rows[0].error}")
    return wall, totals["logs"], totals["frames"]


def _runs(folder: Path | str, engine: str, repeat: int, method: str,
          sidecar: bool = False) -> dict[str, Any]:
    """Time a batch on 1 and 2 workers, ``repeat`` times each; the fastest run of each is its cost.

    The two are alternated so that both see the same load on the shared machine.
    """
    walls: dict[int, list[float]] = {1: [], 2: []}
    counts = (0, 0)
    for _ in range(repeat):
        for workers in (1, 2):
            wall, logs, frames = _once(folder, engine, workers, method, sidecar)
            walls[workers].append(wall)
            counts = (logs, frames)
    runs: list[dict[str, Any]] = []
    for workers, seen in walls.items():
        best = min(seen)
        runs.append({
            "workers": workers,
            "seconds": round(best, 3),
            "all_seconds": [round(w, 3) for w in seen],
            "logs_per_s": round(counts[0] / best, 3),
            "frames_per_s": round(counts[1] / best, 1),
            "frames": counts[1],
        })
    return {"runs": runs, "speedup_2_vs_1": round(runs[0]["seconds"] / runs[1]["seconds"], 3)}


def _ray_overhead(ray: Any, n: int) -> dict[str, Any]:
    """Per-call cost of a no-op as a Ray task (one at a time, and all at once) vs a local call."""
    job = {"path": "x"}
    remote = ray.remote(num_cpus=1)(noop)
    ray.get(remote.remote(job))  # warm a worker
    started = time.perf_counter()
    for _ in range(n):
        noop(job)
    local = (time.perf_counter() - started) / n
    started = time.perf_counter()
    for _ in range(n):
        ray.get(remote.remote(job))
    serial = (time.perf_counter() - started) / n
    started = time.perf_counter()
    ray.get([remote.remote(job) for _ in range(n)])
    bulk = (time.perf_counter() - started) / n
    return {
        "tasks": n,
        "local_call_us": round(local * 1e6, 2),
        "ray_task_serial_ms": round(serial * 1e3, 3),
        "ray_task_bulk_ms": round(bulk * 1e3, 3),
        "overhead_per_log_ms": round((serial - local) * 1e3, 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--logs", type=int, default=8)
    parser.add_argument("--fixture", type=Path, default=FIXTURES / "campus_pano.mcap",
                        help="the log to copy (default: the bundled fixtures/campus_pano.mcap)")
    parser.add_argument("--no-ray", action="store_true")
    parser.add_argument("--overhead-tasks", type=int, default=200)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--method", default="all")
    parser.add_argument("--no-s3", action="store_true",
                        help="leave out the loopback S3 server's runs")
    args = parser.parse_args(argv)
    if not args.fixture.is_file():
        fail(f"--fixture {args.fixture}: no such file")
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    out: dict[str, Any] = {"logs": args.logs, "fixture": args.fixture.name,
                           "fixture_bytes": args.fixture.stat().st_size,
                           "cpu_count": os.cpu_count()}
    server = None
    why_no_s3 = "--no-s3" if args.no_s3 else loopback_s3.available()
    if why_no_s3:
        out["s3"] = f"not run: {why_no_s3}"
    else:  # before any worker or Ray starts: they inherit the server's endpoint
        server, fs = loopback_s3.start()
    with tempfile.TemporaryDirectory(prefix="topolog-bench-batch-") as tmp:
        folder = _copies(args.fixture, Path(tmp) / "fleet", args.logs)
        bucket = None
        if server is not None:
            # the pristine copies go up before the first in-place annotation
            bucket = loopback_s3.upload(fs, sorted(folder.iterdir()), "bench/fleet")
            sidecars = _copies(args.fixture, Path(tmp) / "sidecar-fleet", args.logs)
        # the first annotation (in place) off the clock
        run_batch([folder], RunSpec(method=args.method), jobs=2, progress=False)
        engines: dict[str, Any] = {}
        engines["local_fixed_cost"] = _local_overhead(folder, 2)
        engines["local"] = _runs(folder, "local", args.repeat, args.method)
        local = engines["local"]["runs"]
        if bucket is not None:
            engines.update(_s3_runs(sidecars, bucket, "local", args))
        if not args.no_ray:
            import ray

            # One local Ray with 2 CPUs; one worker = one task in flight (--jobs caps it).
            started = time.perf_counter()
            ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING)
            startup = time.perf_counter() - started
            run_batch([folder], RunSpec(method=args.method), engine="ray", jobs=2,
                      reannotate=True, progress=False)  # warm the workers' imports off the clock
            engines["ray"] = _runs(folder, "ray", args.repeat, args.method)
            runs = engines["ray"]["runs"]
            if bucket is not None:
                engines.update({f"ray_{k}": v for k, v in
                                _s3_runs(sidecars, bucket, "ray", args).items()})
            engines["ray_overhead"] = _ray_overhead(ray, args.overhead_tasks)
            ray.shutdown()
            engines["ray_start_s"] = round(startup, 3)
            per_log_local = local[0]["seconds"] / args.logs
            overhead = engines["ray_overhead"]["overhead_per_log_ms"] / 1e3
            engines["ray_overhead"]["fraction_of_a_log"] = round(overhead / per_log_local, 5)
            engines["ray_vs_local_1_worker"] = round(local[0]["seconds"] / runs[0]["seconds"], 3)
        out.update(engines)
    if server is not None:
        server.stop()
    print(json.dumps(out, indent=2))
    return 0


def _s3_runs(local: Path, bucket: str, engine: str, args: argparse.Namespace) -> dict[str, Any]:
    """Sidecars of the local copies against sidecars of the same logs in the bucket, alternated."""
    found: dict[str, Any] = {"local_sidecar": {"runs": []}, "s3_sidecar": {"runs": []}}
    for _ in range(args.repeat):
        found["local_sidecar"]["runs"].append(
            _runs(local, engine, 1, args.method, sidecar=True)["runs"])
        found["s3_sidecar"]["runs"].append(
            _runs(bucket, engine, 1, args.method, sidecar=True)["runs"])
    out: dict[str, Any] = {}
    for name, value in found.items():
        best = [min((r[w] for r in value["runs"]), key=lambda run: run["seconds"])
                for w in (0, 1)]
        out[name] = {"runs": best,
                     "speedup_2_vs_1": round(best[0]["seconds"] / best[1]["seconds"], 3)}
    out["s3_vs_local_sidecar"] = {
        f"{w + 1}_workers": round(out["s3_sidecar"]["runs"][w]["seconds"]
                                  / out["local_sidecar"]["runs"][w]["seconds"], 3)
        for w in (0, 1)}
    return out


if __name__ == "__main__":
    sys.exit(main())
