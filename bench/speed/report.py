"""Cost of `topolog report` on the bundled fixtures.

Prints one JSON object per log. For each log (copied to a temporary folder first):

* ``decode_all_s``: decoding every frame of the camera once (the baseline: what any viewer of the
  log pays), measured in the same run because the machine is shared;
* ``annotate_s``: ``topolog annotate`` of the copy;
* ``report_annotated_s``: the report of the annotated copy (channels read back, detectors re-run
  on the stored descriptors, the keyframes decoded, every figure drawn);
* ``report_in_memory_s``: the report of the unannotated log (the pipeline runs in memory);
* ``read_back_s``: reading the annotated copy's channels and re-running its detectors alone;
* the three costs as ratios to ``decode_all_s`` (``*_x_decode``).

All times are CPU seconds of this process (``time.process_time``): on a loaded two-core machine
the wall clock mostly measures the other jobs. Run:
``python bench/speed/report.py [LOG ...]`` (default: the bundled ``fixtures/office_pano.mcap`` and
``fixtures/office_rgbd.mcap``).
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from common import FIXTURES, REPO, fail

DEFAULT_LOGS = (FIXTURES / "office_pano.mcap", FIXTURES / "office_rgbd.mcap")


def _cpu(func: object, *args: object, **kwargs: object) -> tuple[float, object]:
    start = time.process_time()
    value = func(*args, **kwargs)  # type: ignore[operator]
    return time.process_time() - start, value


def bench_log(log: Path, folder: Path) -> dict[str, object]:
    from topolog.annotate.job import annotate_log
    from topolog.pipeline import RunSpec
    from topolog.recording import open_recording, select_cameras
    from topolog.report.html import load_stream, write_report

    copy = folder / log.name
    shutil.copy2(log, copy)
    csv = log.with_suffix(".truth.csv")  # beside each fixture
    truth = csv if csv.exists() else None  # a log of your own: a report without metrics
    with open_recording(copy) as recording:
        info = select_cameras(recording.streams(), (), copy)[0]
        decode_s, frames = _cpu(lambda: sum(1 for _ in recording.frames(info.topic, depth=None)))
    in_memory_s, _ = _cpu(write_report, copy, folder / "memory.html", truth=truth)
    annotated = folder / f"annotated-{log.name}"
    annotate_s, _ = _cpu(annotate_log, copy, output=annotated, progress=False)
    report_s, result = _cpu(write_report, annotated, folder / "annotated.html", truth=truth)
    load_s, _ = _cpu(load_stream, annotated, RunSpec())
    out: dict[str, object] = {
        "log": str(log.relative_to(REPO) if log.is_relative_to(REPO) else log),
        "frames": frames,
        "decode_all_s": round(decode_s, 3),
        "annotate_s": round(annotate_s, 3),
        "report_annotated_s": round(report_s, 3),
        "report_in_memory_s": round(in_memory_s, 3),
        "read_back_s": round(load_s, 3),
        "images": result.images,  # type: ignore[attr-defined]
        "html_bytes": (folder / "annotated.html").stat().st_size,
    }
    for key in ("annotate_s", "report_annotated_s", "report_in_memory_s"):
        seconds = float(out[key])  # type: ignore[arg-type]
        out[key[: -len("_s")] + "_x_decode"] = round(seconds / max(decode_s, 1e-9), 2)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", type=Path, default=list(DEFAULT_LOGS))
    args = parser.parse_args()
    for log in args.logs:
        if not log.exists():
            fail(f"{log}: no such log")
    # Import matplotlib outside the timings: a one-off cost of the process, not of a report.
    import matplotlib.figure  # noqa: F401

    with tempfile.TemporaryDirectory() as tmp:
        for log in args.logs:
            print(json.dumps(bench_log(log.resolve(), Path(tmp))), flush=True)


if __name__ == "__main__":
    main()
