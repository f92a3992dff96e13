"""SIGKILL the real ``topolog annotate`` command at protocol steps and at random moments.

The same guarantee as test_append_faults.py, end to end: after recovery the log is byte-identical
to the original, or byte-identical to the log a run to the end gives (annotate is deterministic).
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.output.mcapgen import snapshot
from topolog.output import read_topolog_metadata, recover
from topolog.output.faults import KILL_AT_ENV, SLOW_ENV
from topolog.output.journal import journal_path, journal_temp_path

# A few steps end to end (test_append_faults.py covers every step with a light driver process).
STEPS = ["tail_piece:1", "journal_unlinked"]
#: random-time kills of a whole annotate (each costs up to a full run; raise it for a soak)
RANDOM_TRIALS = 8


def _topolog(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "topolog.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, bytes, float]:
    """(a small simulated log, the same log annotated to the end, seconds a slowed run takes)."""
    d = tmp_path_factory.mktemp("annotate_kill")
    made = _topolog("sim", str(d / "run.mcap"), "--frames", "40", "--size", "128x64", "--seed", "3")
    assert made.returncode == 0, made.stderr
    original = (d / "run.mcap").read_bytes()
    started = time.perf_counter()
    done = _topolog("annotate", str(d / "run.mcap"), "--no-progress", env={SLOW_ENV: "0.02"})
    seconds = time.perf_counter() - started
    assert done.returncode == 0, done.stderr
    return original, (d / "run.mcap").read_bytes(), seconds


def _topics(path: Path) -> Counter[str]:
    return Counter(str(m[0]) for m in snapshot(path).messages)


def _check(path: Path, original: bytes, annotated: bytes) -> str:
    """Recover, then say whether the log is the original or the complete annotated log."""
    recover(path)
    assert not journal_path(path).exists() and not journal_temp_path(path).exists()
    state = path.read_bytes()
    if state == original:
        return "original"
    meta = read_topolog_metadata(path)
    assert meta is not None
    cut = int(meta["original_data_end"])
    assert state[:cut] == original[:cut] and int(meta["original_size"]) == len(original)
    assert _topics(path) == Counter(str(m[0]) for m in snapshot_bytes(path, annotated).messages)
    assert state == annotated
    return "annotated"


def snapshot_bytes(path: Path, data: bytes) -> object:
    reference = path.with_name("reference.mcap")
    reference.write_bytes(data)
    try:
        return snapshot(reference)  # also checks every CRC
    finally:
        reference.unlink()


@pytest.mark.parametrize("step", STEPS)
def test_kill_annotate_at_a_protocol_step(
    tmp_path: Path, logs: tuple[bytes, bytes, float], step: str
) -> None:
    original, annotated, _ = logs
    path = tmp_path / "run.mcap"
    path.write_bytes(original)
    killed = _topolog("annotate", str(path), "--no-progress", env={KILL_AT_ENV: step})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    # Until the journal is gone, recovery restores the original; after, the new log stands.
    expected = "annotated" if step == "journal_unlinked" else "original"
    assert _check(path, original, annotated) == expected


def test_kill_annotate_at_a_random_moment(
    tmp_path: Path, logs: tuple[bytes, bytes, float]
) -> None:
    original, annotated, seconds = logs
    rng = random.Random(61)
    outcomes = Counter()
    for trial in range(RANDOM_TRIALS):
        d = tmp_path / str(trial)
        d.mkdir()
        path = d / "run.mcap"
        path.write_bytes(original)
        proc = subprocess.Popen(
            [sys.executable, "-m", "topolog.cli", "annotate", str(path), "--no-progress"],
            env={**os.environ, SLOW_ENV: "0.02"},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        # Anywhere in a run: start-up, reading and detecting, and the (slowed) commit.
        time.sleep(rng.uniform(0.2, 1.1) * seconds)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        outcomes[_check(path, original, annotated)] += 1
    assert sum(outcomes.values()) == RANDOM_TRIALS
    # The next annotate after any of these gives a complete log.
    assert _topolog("annotate", str(path), "--no-progress").returncode == 0
    assert _check(path, original, annotated) == "annotated"


@pytest.mark.foxglove_reader
def test_the_complete_annotated_log_passes_the_foxglove_reader(
    tmp_path: Path,
    logs: tuple[bytes, bytes, float],
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(logs[1])
    foxglove_reader(path)
