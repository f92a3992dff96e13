"""Benchmark: ``annotate`` throughput against the decode-only floor, and the write phase.

Makes a long log of 640x480 JPEG ``sensor_msgs/msg/CompressedImage`` frames (the bundled rtabmap
JPEGs resized, or the 7-Scenes kitchen's under ``--data DIR``, cycled) in a temporary folder, then
measures in the same run:

* ``floor``: read + decode + resize the same frames with the plain ``mcap`` reader,
  ``cv2.imdecode`` and ``cv2.resize`` to the GIST working size (128 x 256), on one thread. Two
  variants: ``full`` (``IMREAD_GRAYSCALE`` then ``INTER_AREA``) and ``reduced``
  (``IMREAD_REDUCED_GRAYSCALE_2`` then ``INTER_AREA``, the cheapest path to the working image);
  the ratio uses the faster of the two (the stricter floor);
* ``annotate``: ``annotate_log(log, RunSpec(method=METHOD), output=...)`` into a temporary file,
  ``--method`` ``place`` by default (GIST and the default primary method's detector; ``gist``:
  GIST and the Kalman detector), default parameters (one decode thread and one descriptor thread
  beside the calling thread),
  and ``annotate_one_thread`` with ``pipeline.decode_workers = 0`` (everything in one thread:
  what it costs above the floor per frame);
* ``annotate_in_place``: the same annotate in place (what ``topolog annotate LOG`` does: the
  annotations replace the previous run's at the log's end), on a copy of the log annotated once
  before the timing; ``--output`` also copies the whole log to the new file and fsyncs it (a
  thread does it while the frames decode); ``output_to_in_place`` is the ``--output`` run's speed
  over the in-place run's of the same repeat (median), what the copy costs, which a drifting
  floor does not blur;
* ``write phase``: the time inside ``AnnotationSink.commit`` of an in-place annotate (journal,
  truncate, append, fsync), on the short log and on a long variant (``--big``: 2 GB, default
  256 MB) that holds the same camera frames plus filler messages on another topic, in their own
  chunks. It must not grow with the log's size (``write_ratio`` ~ 1).

Each measurement is repeated (``--repeat``, default 3) interleaved, and the median is reported;
absolute figures drift with machine load, so read the ratios. Each run's ratio is to the reduced
floor timed just before and just after it (their mean), so that a drift between rounds does not
enter it; ``ratio_spread`` gives the lowest and highest of the repeats. Everything is deleted
afterwards.

``--long N[,N...]`` measures memory instead (issue 15): for each N it writes a log of N real
frames (the same JPEGs cycled, streamed to the file, ``--size WxH`` to shrink them so that 100k
frames fit in the time), runs ``topolog annotate --output`` on it in a subprocess per method
(``gist``, ``bubble``, ``all``) and reports the child's peak RSS (``RUSAGE_CHILDREN``) and the
seconds inside ``AnnotationSink.commit``, with each N's peak RSS as a ratio to the smallest N's
(target: within 1.3x). ``--long-realtime`` runs them ``--realtime`` (the causal detectors and the
causal place graph, which a live session runs too).

SIGINT, SIGTERM and SIGHUP stop the bench and its annotate subprocess and delete the temporary
folder.

    python bench/speed/annotate.py [--frames 3000] [--big] [--repeat 3] [--profile] [--data DIR]
                                   [--method place|gist] [--compare place|gist]
    python bench/speed/annotate.py --long 3000,30000,100000 [--size 160x120] [--data DIR]
                                   [--long-methods M,...] [--long-realtime]
"""

from __future__ import annotations

# No OMP/OpenBLAS thread variables here: annotate is measured as a user runs it.
import argparse
import json
import logging
import os
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from common import JPEG_TOPIC as TOPIC
from common import add_data_argument, jpeg_sources, write_jpeg_log
from mcap.reader import make_reader

from topolog.annotate.job import annotate_log
from topolog.output import AnnotationSink
from topolog.pipeline import Parameters, RunSpec

GIST_SIZE = (128, 256)  # rows, cols: PanoramicGist's default working size


def jpeg_of(cdr: bytes) -> memoryview:
    """Return the ``data`` field of a CDR ``sensor_msgs/msg/CompressedImage``.

    The message holds a header, a format and the data.
    """
    mv = memoryview(cdr)
    offset = 4 + 8  # encapsulation header, stamp
    (n,) = struct.unpack_from("<I", mv, offset)  # frame_id
    offset = (offset + 4 + n + 3) & ~3
    (n,) = struct.unpack_from("<I", mv, offset)  # format
    offset = (offset + 4 + n + 3) & ~3
    (n,) = struct.unpack_from("<I", mv, offset)
    return mv[offset + 4 : offset + 4 + n]


def floor(path: Path, mode: str) -> tuple[int, float]:
    """Frames and seconds to read, decode to gray and resize every frame to the GIST size."""
    flag = cv2.IMREAD_GRAYSCALE if mode == "full" else cv2.IMREAD_REDUCED_GRAYSCALE_2
    rows, cols = GIST_SIZE
    n = 0
    start = time.perf_counter()
    with open(path, "rb") as f:
        for _, _, message in make_reader(f).iter_messages(topics=[TOPIC]):
            gray = cv2.imdecode(np.frombuffer(jpeg_of(message.data), np.uint8), flag)
            assert gray is not None
            cv2.resize(gray, (cols, rows), interpolation=cv2.INTER_AREA)
            n += 1
    return n, time.perf_counter() - start


def annotate(
    path: Path, out: Path | None, workers: int | None = None, method: str = "place"
) -> tuple[int, float]:
    """Time ``annotate_log(method=method)`` into ``out``; return frames and seconds.

    ``out`` None annotates ``path`` in place. ``workers`` sets ``pipeline.decode_workers`` (0:
    everything in the calling thread).
    """
    params = Parameters()
    if workers is not None:
        params = params.with_values({"pipeline": {"decode_workers": workers}})
    start = time.perf_counter()
    result = annotate_log(
        path, RunSpec(method=method, params=params), output=out, progress=False,
        overwrite=out is not None,
    )
    return result.frames, time.perf_counter() - start


class CommitTimer:
    """Times every ``AnnotationSink.commit`` while installed."""

    def __init__(self) -> None:
        self.seconds: list[float] = []
        self._original: Callable[..., Any] = AnnotationSink.commit

    def __enter__(self) -> CommitTimer:
        original = self._original
        seconds = self.seconds

        def timed(sink: AnnotationSink) -> Path:
            start = time.perf_counter()
            try:
                return original(sink)  # type: ignore[no-any-return]
            finally:
                seconds.append(time.perf_counter() - start)

        AnnotationSink.commit = timed  # type: ignore[method-assign,assignment]
        return self

    def __exit__(self, *exc: object) -> None:
        AnnotationSink.commit = self._original  # type: ignore[method-assign]


def write_phase(path: Path, repeat: int) -> dict[str, float]:
    """Commit seconds of in-place annotates: the first, then re-annotations (median)."""
    with CommitTimer() as timer:
        for _ in range(1 + repeat):
            annotate_log(path, RunSpec(method="gist"), progress=False)
    return {
        "size_bytes": os.path.getsize(path),
        "commit_first_s": round(timer.seconds[0], 4),
        "commit_again_s": round(statistics.median(timer.seconds[1:]), 4),
    }


#: the child of ``--long``: one annotate, then its commit seconds as the last line on stdout
_CHILD = """
import sys, time
from topolog.cli import app
from topolog.output import AnnotationSink
original = AnnotationSink.commit
spent = []
def timed(sink):
    start = time.perf_counter()
    try:
        return original(sink)
    finally:
        spent.append(time.perf_counter() - start)
AnnotationSink.commit = timed
try:
    app(sys.argv[1:], standalone_mode=False)
finally:
    print(f"commit_s={sum(spent):.4f}")
"""


def resized(jpegs: list[bytes], size: str | None) -> list[bytes]:
    """Re-encode the JPEGs at ``size`` (``WxH``); without a size, return them as they are."""
    if not size:
        return jpegs
    width, height = (int(v) for v in size.lower().split("x"))
    out = []
    for raw in jpegs:
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
        out.append(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
    return out


def annotate_child(
    log: Path, out: Path, method: str, realtime: bool = False
) -> dict[str, float]:
    """Peak RSS (MB) and commit seconds of one ``topolog annotate`` in a fresh subprocess.

    ``realtime``: ``--realtime --speed 10000`` (the causal run, as fast as it computes).

    ``RUSAGE_CHILDREN``'s ``ru_maxrss`` is the largest of the children waited for, so each run
    goes through a short-lived intermediate process whose only child is the annotate.
    """
    wrapper = (
        "import resource, subprocess, sys\n"
        "done = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "sys.stderr.write(done.stderr[-2000:])\n"
        "print(done.stdout.strip().splitlines()[-1] if done.stdout.strip() else '')\n"
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
        "sys.exit(done.returncode)\n"
    )
    command = [sys.executable, "-c", _CHILD, "annotate", str(log), "--method", method,
               "--output", str(out), "--force"]
    if realtime:
        command += ["--realtime", "--speed", "10000"]
    start = time.perf_counter()
    # In a session of its own, so that an interrupted bench stops the annotate too (the
    # intermediate process alone would leave it writing into the folder being deleted).
    child = subprocess.Popen([sys.executable, "-c", wrapper, *command], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = child.communicate()
    except BaseException:
        _stop_group(child)
        raise
    wall = time.perf_counter() - start
    if child.returncode != 0:
        raise SystemExit(f"annotate --method {method} failed:\n{stderr}")
    commit_line, rss_kb = stdout.strip().splitlines()[-2:]
    out.unlink(missing_ok=True)
    return {
        "peak_rss_mb": round(int(rss_kb) / 1024, 1),
        "commit_s": float(commit_line.split("=")[1]),
        "wall_s": round(wall, 1),
    }


def _stop_group(child: subprocess.Popen[str]) -> None:
    """SIGTERM the child's process group (annotate restores and cleans up on it), then SIGKILL."""
    try:
        os.killpg(child.pid, signal.SIGTERM)
        child.wait(timeout=30)
    except ProcessLookupError:
        return
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait()


def _interrupt_on_termination() -> None:
    """Make SIGTERM and SIGHUP raise KeyboardInterrupt, so the temporary folder is deleted.

    Without it a terminated bench leaves its long logs in ``/tmp`` (135 MB at 30k small frames).
    """

    def interrupt(signum: int, _frame: object) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    for sig in (signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, interrupt)


LONG_METHODS = ("place", "gist", "bubble", "all")


def long_logs(
    counts: list[int],
    jpegs: list[bytes],
    origin: str,
    size: str | None,
    methods: tuple[str, ...] = LONG_METHODS,
    realtime: bool = False,
) -> None:
    """``--long``: peak RSS and commit seconds per method at each frame count (JSON on stdout)."""
    figures: dict[str, dict[str, dict[str, float]]] = {m: {} for m in methods}
    with tempfile.TemporaryDirectory(prefix="topolog-bench-long-", dir="/tmp") as name:
        tmp = Path(name)
        for n in counts:
            log_path = tmp / f"long-{n}.mcap"
            write_jpeg_log(log_path, jpegs, n)  # (streams: one frame in memory at a time)
            for method in methods:
                figures[method][str(n)] = annotate_child(
                    log_path, tmp / "out.mcap", method, realtime
                )
                print(f"{n} frames, {method}: {figures[method][str(n)]}", file=sys.stderr)
            log_path.unlink()
    base = str(min(counts))
    ratios = {
        m: {n: round(f["peak_rss_mb"] / figures[m][base]["peak_rss_mb"], 3) for n, f in fig.items()}
        for m, fig in figures.items()
    }
    print(json.dumps({
        "benchmark": "annotate_memory_vs_log_length",
        "source": origin,
        "frame_size": size or "640x480",
        "realtime": realtime,
        "frames": counts,
        "figures": figures,
        "peak_rss_ratio_to_smallest": ratios,
        "target_ratio": 1.3,
        "python": sys.version.split()[0],
    }, indent=2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=3000, help="camera frames (default 3000)")
    parser.add_argument("--big", action="store_true", help="long log of 2 GB (default 256 MB)")
    parser.add_argument("--repeat", type=int, default=3, help="repeats (median reported)")
    parser.add_argument("--profile", action="store_true", help="cProfile one annotate (stderr)")
    parser.add_argument("--long", metavar="N[,N...]",
                        help="peak RSS and commit seconds per method at each frame count")
    parser.add_argument("--size", metavar="WxH", help="with --long: frames re-encoded at this size")
    parser.add_argument("--long-methods", metavar="M[,M...]", default=",".join(LONG_METHODS),
                        help="with --long: the methods to run (default: all four)")
    parser.add_argument("--long-realtime", action="store_true",
                        help="with --long: run annotate --realtime (the causal run and graph)")
    parser.add_argument(
        "--method", choices=("place", "gist"), default="place", help="what annotate runs"
    )
    parser.add_argument(
        "--compare",
        choices=("place", "gist"),
        help="also time annotate with this method, interleaved in the same repeats (on a loaded "
        "machine the only fair comparison)",
    )
    add_data_argument(parser)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cv2.setNumThreads(1)
    _interrupt_on_termination()
    if args.long:
        jpegs, origin = jpeg_sources(args.data)
        counts = sorted(int(v) for v in args.long.split(","))
        methods = tuple(m for m in args.long_methods.split(",") if m)
        unknown = sorted(set(methods) - set(LONG_METHODS))
        if unknown:
            parser.error(f"--long-methods: unknown {unknown}; choose from {list(LONG_METHODS)}")
        long_logs(counts, resized(jpegs, args.size), origin, args.size, methods,
                  args.long_realtime)
        return
    with tempfile.TemporaryDirectory(prefix="topolog-bench-annotate-", dir="/tmp") as name:
        tmp = Path(name)
        jpegs, origin = jpeg_sources(args.data)
        log_path = tmp / "long.mcap"
        write_jpeg_log(log_path, jpegs, args.frames)
        if args.profile:
            import cProfile
            import pstats

            profiler = cProfile.Profile()
            profiler.enable()
            annotate(log_path, tmp / "profiled.mcap", method=args.method)
            profiler.disable()
            pstats.Stats(profiler, stream=sys.stderr).sort_stats("cumulative").print_stats(40)
            pstats.Stats(profiler, stream=sys.stderr).sort_stats("tottime").print_stats(30)
        floor(log_path, "full")  # warm the page cache and OpenCV
        # in-place runs re-annotate copies annotated once: each timed run does the same work
        in_place = {m: tmp / f"in_place_{m}.mcap" for m in (args.method, args.compare) if m}
        for method, path in in_place.items():
            shutil.copyfile(log_path, path)
            annotate(path, None, None, method)
        runs: dict[str, tuple[Path, Path | None, int | None, str]] = {
            "annotate": (log_path, tmp / "out.mcap", None, args.method),
            # the same run with no thread at all: the per-frame cost above the floor
            "annotate_one_thread": (log_path, tmp / "out.mcap", 0, args.method),
            "annotate_in_place": (in_place[args.method], None, None, args.method),
        }
        if args.compare:
            runs["compare"] = (log_path, tmp / "out.mcap", None, args.compare)
            runs["compare_one_thread"] = (log_path, tmp / "out.mcap", 0, args.compare)
            runs["compare_in_place"] = (in_place[args.compare], None, None, args.compare)
        times: dict[str, list[float]] = {"full": [], "reduced": [], **{k: [] for k in runs}}
        # Each run's ratio is taken against the reduced floor timed just before and just after
        # it: the machine's speed drifts by tens of percent within a minute (other tenants), and
        # a floor timed once per round left the ratios of one build 0.61-0.89 in one hour.
        ratios: dict[str, list[float]] = {k: [] for k in runs}
        frames: dict[str, int] = {}
        for _ in range(args.repeat):
            frames["full"], seconds = floor(log_path, "full")
            times["full"].append(seconds)
            frames["reduced"], before = floor(log_path, "reduced")
            times["reduced"].append(before)
            for key, (path, out, workers, method) in runs.items():
                frames[key], seconds = annotate(path, out, workers, method)
                times[key].append(seconds)
                _, after = floor(log_path, "reduced")
                times["reduced"].append(after)
                floor_rate = frames["reduced"] / (0.5 * (before + after))
                ratios[key].append(frames[key] / seconds / floor_rate)
                before = after
        fps = {k: frames[k] / statistics.median(v) for k, v in times.items()}
        floor_fps = max(fps["full"], fps["reduced"])
        ratio = {k: round(statistics.median(v), 3) for k, v in ratios.items()}
        # The copy's cost as the in-place run's speed over the same repeat's: the two runs are
        # seconds apart, so this holds where the floor drifts too much to read the target.
        output_to_in_place = {
            key: round(statistics.median(t / o for t, o in zip(
                times[f"{key}_in_place"], times[key], strict=True)), 3)
            for key in ("annotate", "compare") if key in runs
        }

        for path in in_place.values():
            path.unlink()
        short = write_phase(log_path, args.repeat)
        log_path.unlink()
        (tmp / "out.mcap").unlink(missing_ok=True)
        big_path = tmp / "big.mcap"
        big_bytes = (2 << 30) if args.big else (256 << 20)
        write_jpeg_log(big_path, jpegs, args.frames, filler_bytes=big_bytes)
        long = write_phase(big_path, args.repeat)
        big_path.unlink()

    print(
        json.dumps(
            {
                "benchmark": "annotate_throughput",
                "method": args.method,
                "source": origin,
                "frames": frames["annotate"],
                "repeat": args.repeat,
                "frames_per_s": {k: round(v, 1) for k, v in fps.items()},
                "floor_frames_per_s": round(floor_fps, 1),
                "ratio_to_floor": ratio["annotate"],
                "ratio_to_full_decode_floor": round(fps["annotate"] / fps["full"], 3),
                "one_thread_ratio_to_floor": ratio["annotate_one_thread"],
                "in_place_ratio_to_floor": ratio["annotate_in_place"],
                "output_to_in_place": output_to_in_place["annotate"],
                "ratio_spread": {k: [round(min(v), 3), round(max(v), 3)]
                                 for k, v in ratios.items()},
                "compare": None
                if not args.compare
                else {
                    "method": args.compare,
                    "ratio_to_floor": ratio["compare"],
                    "one_thread_ratio_to_floor": ratio["compare_one_thread"],
                    "in_place_ratio_to_floor": ratio["compare_in_place"],
                    "output_to_in_place": output_to_in_place["compare"],
                },
                "target_ratio": 0.85,
                "write_phase": {"short": short, "long": long},
                "write_ratio": {
                    "first": round(long["commit_first_s"] / short["commit_first_s"], 3),
                    "again": round(long["commit_again_s"] / short["commit_again_s"], 3),
                },
                "python": sys.version.split()[0],
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
