"""A stand-in per-log function for the engine tests that need what the real one cannot do on cue.

Imported by spawned workers and Ray workers through ``task="tests.batch.fakes:annotate_log"`` (the
checkout is on ``sys.path``, which spawned children inherit). Behaviour by file name:

* ``crash`` in the name: the worker process dies (``os._exit``), as on a segfault or the OOM
  killer.
* ``boom``: an unexpected ``ValueError``.
* ``bad``: a ``RecordingError`` (what a corrupt log raises).
* ``interrupt``: ``KeyboardInterrupt`` (the user stopping the batch while this log runs).
* otherwise: success, with a frame count read from the file's size; when the batch asks for
  progress (``on_frame``), it first reports 100, 200 and 300 frames, 0.3 s apart.

Every call is appended to ``<log>.calls`` as one JSON line of its arguments, so tests can check what
the batch asked for and how often a log was attempted.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from topolog.errors import RecordingError


@dataclass
class FakeResult:
    input: Path
    output: Path
    frames: int
    skipped: bool = False

    def totals(self) -> dict[str, Any]:
        return {"frames": self.frames, "places": 2, "change_points": 1, "transitions": 1,
                "revisits": 0, "frames_skipped": 0, "ignored": 0, "seconds": 0.0, "streams": 1}


def annotate_log(path: Path, spec: Any, **kwargs: Any) -> FakeResult:
    on_frame = kwargs.pop("on_frame", None)
    record = {k: (str(v) if isinstance(v, Path) else v) for k, v in kwargs.items()}
    record["reports_progress"] = on_frame is not None
    record.update(cameras=list(spec.cameras), depth=spec.depth, method=spec.method,
                  params=spec.params.overrides)
    with open(str(path) + ".calls", "a", encoding="utf-8") as handle:
        handle.write(json.dumps(record) + "\n")
    name = path.name
    if "crash" in name:
        os._exit(3)
    if "boom" in name:
        raise ValueError("something unexpected")
    if "interrupt" in name:
        raise KeyboardInterrupt
    if "bad" in name:
        raise RecordingError("is corrupt", path)
    output = Path(kwargs["output"]) if kwargs.get("output") else path
    if on_frame is not None:
        for frames in (100, 200, 300):
            on_frame(frames)
            time.sleep(0.3)
    return FakeResult(path, output, frames=path.stat().st_size)


def calls(path: Path) -> list[dict[str, Any]]:
    """Return the recorded calls for one log."""
    target = Path(str(path) + ".calls")
    if not target.exists():
        return []
    return [json.loads(line) for line in target.read_text().splitlines()]
