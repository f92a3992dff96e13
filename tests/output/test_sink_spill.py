"""The sink spills messages to disk past its threshold: same bytes, log intact when killed."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.output.mcapgen import T0, make_ros2_mcap
from topolog.errors import OutputError
from topolog.output import AnnotationSink, mcap_append
from topolog.output.faults import KILL_AT_ENV
from topolog.output.journal import journal_path, journal_temp_path
from topolog.output.spill import MessageSpill

SCHEMA = b'{"title": "topolog.Test", "type": "object"}'


def _annotate(path: Path, spill_bytes: int, seed: int = 0) -> AnnotationSink:
    """Append three channels of out-of-order and in-order messages; return the committed sink."""
    rng = random.Random(seed)
    sink = AnnotationSink.open(path, spill_bytes=spill_bytes)
    blob = sink.add_channel("/topolog/cam/blob", message_encoding="application/octet-stream",
                            schema_name="", schema_data=b"")
    gist = sink.add_channel("/topolog/cam/gist", schema_name="topolog.Test", schema_data=SCHEMA)
    events = sink.add_channel("/topolog/cam/events", schema_name="topolog.Test",
                              schema_data=SCHEMA)
    for i in range(300):
        t = T0 + i * 10_000_000
        sink.write(blob, t, rng.randbytes(rng.randrange(0, 3000)))
        sink.write(gist, t, b'{"values": [%d]}' % i)
        if i % 7 == 0:  # declared later than the frame it names: an out-of-order run
            sink.write(events, T0 + rng.randrange(0, i + 1) * 10_000_000, b'{"e": %d}' % i)
    sink.set_metadata("topolog", {"version": "test"})
    return sink


def test_spilled_sink_writes_the_bytes_of_the_in_memory_one(tmp_path: Path) -> None:
    memory, disk = tmp_path / "memory.mcap", tmp_path / "disk.mcap"
    make_ros2_mcap(memory)
    shutil.copyfile(memory, disk)
    kept = _annotate(memory, spill_bytes=1 << 30)
    assert kept.spilled == 0  # everything stayed in memory
    kept.commit()
    spilled = _annotate(disk, spill_bytes=2000)
    assert spilled.spilled > 500  # nearly every message went to disk ...
    assert len(spilled._pending) < 5  # ... and not kept in memory
    spilled.commit()
    assert memory.read_bytes() == disk.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["disk.mcap", "memory.mcap"]


_KILLED_DRIVER = """
import sys
from tests.output.test_sink_spill import _annotate
_annotate(__import__("pathlib").Path(sys.argv[1]), spill_bytes=2000).commit()
"""


@pytest.mark.parametrize("step", ["spill_flushed:3", "tail_piece_built:1", "tail_built"])
def test_a_kill_while_spilling_or_building_the_tail_leaves_the_log_as_it_was(
    tmp_path: Path, step: str
) -> None:
    log = make_ros2_mcap(tmp_path / "log.mcap")
    before = log.read_bytes()
    done = subprocess.run(
        [sys.executable, "-c", _KILLED_DRIVER, str(log)],
        env={**os.environ, KILL_AT_ENV: step}, capture_output=True, text=True, timeout=60,
        cwd=Path(__file__).parents[2],
    )
    assert done.returncode == -signal.SIGKILL, done.stderr  # it got there and was killed
    assert log.read_bytes() == before
    assert not journal_path(log).exists() and not journal_temp_path(log).exists()
    assert [p.name for p in tmp_path.iterdir()] == ["log.mcap"]  # spill files were unlinked


def _no_space(*args: object, **kwargs: object) -> None:
    raise OSError(28, os.strerror(28))


@pytest.mark.parametrize("full_at", ["spill", "tail"])
@pytest.mark.parametrize("copy", [False, True], ids=["in-place", "output"])
def test_a_full_disk_is_one_clear_error_and_nothing_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, full_at: str, copy: bool
) -> None:
    path = make_ros2_mcap(tmp_path / "log.mcap")
    before = path.read_bytes()
    out = tmp_path / "out.mcap" if copy else None
    if full_at == "spill":
        monkeypatch.setattr(MessageSpill, "add", _no_space)
    else:
        monkeypatch.setattr(mcap_append, "write_tail", _no_space)
    shown = "out.mcap" if copy else "log.mcap"
    with pytest.raises(OutputError, match=rf"{shown}: cannot write temporary files in "
                                          r".*\(No space left on device\); nothing written"):
        with AnnotationSink.open(path, output=out, spill_bytes=2000) as sink:
            blob = sink.add_channel("/topolog/cam/blob", schema_name="", schema_data=b"",
                                    message_encoding="application/octet-stream")
            for i in range(10):
                sink.write(blob, T0 + i, bytes(1000))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.mcap"]
