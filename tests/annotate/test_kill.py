"""SIGKILL the real ``topolog annotate`` at protocol steps and at random moments of its commit.

The same guarantee as tests/output/test_faults.py, end to end: after recovery the log is
byte-identical to the original, or to the log a run to the end gives (annotate is deterministic).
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

# A few steps end to end (tests/output/test_faults.py covers every step with a light driver).
STEPS = ["tail_piece:1", "journal_unlinked"]
#: random-time kills during the commit of a whole annotate (each costs a run; raise it for a soak)
RANDOM_TRIALS = 6
#: the kills that must be seen to land inside the commit (journal on disk at the kill); the rest may
#: come late on a loaded machine, after the journal is gone
IN_COMMIT_AT_LEAST = 3
#: seconds each checkpoint sleeps in the random trials: the commit passes ~12 of them, so the
#: journal is on disk for at least ~0.24 s however fast the machine
SLOW = 0.02


def _topolog(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "topolog.cli", *args],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, **(env or {})},
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, bytes]:
    """Make a small simulated log and annotate it to the end: (original bytes, annotated bytes)."""
    d = tmp_path_factory.mktemp("annotate_kill")
    made = _topolog("sim", str(d / "run.mcap"), "--frames", "40", "--size", "128x64", "--seed", "3")
    assert made.returncode == 0, made.stderr
    original = (d / "run.mcap").read_bytes()
    done = _topolog("annotate", str(d / "run.mcap"), "--no-progress")
    assert done.returncode == 0, done.stderr
    return original, (d / "run.mcap").read_bytes()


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
    tmp_path: Path, logs: tuple[bytes, bytes], step: str
) -> None:
    original, annotated = logs
    path = tmp_path / "run.mcap"
    path.write_bytes(original)
    killed = _topolog("annotate", str(path), "--no-progress", env={KILL_AT_ENV: step})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    # Until the journal is gone, recovery restores the original; after, the new log stands.
    expected = "annotated" if step == "journal_unlinked" else "original"
    assert _check(path, original, annotated) == expected


def _journal_on_disk(path: Path) -> bool:
    return journal_temp_path(path).exists() or journal_path(path).exists()


def test_kill_annotate_at_a_random_moment_of_its_commit(
    tmp_path: Path, logs: tuple[bytes, bytes]
) -> None:
    # A kill at a random moment of the whole run would almost never land in the commit (a fraction
    # of a second of several): wait for the journal to appear, then kill at a random moment after.
    original, annotated = logs
    rng = random.Random(61)
    in_commit = 0
    outcomes: Counter[str] = Counter()
    for trial in range(RANDOM_TRIALS):
        d = tmp_path / str(trial)
        d.mkdir()
        path = d / "run.mcap"
        path.write_bytes(original)
        proc = subprocess.Popen(
            [sys.executable, "-m", "topolog.cli", "annotate", str(path), "--no-progress"],
            env={**os.environ, SLOW_ENV: str(SLOW)},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        while not _journal_on_disk(path) and proc.poll() is None:
            time.sleep(0.003)
        time.sleep(rng.uniform(0.0, 12 * SLOW))
        proc.send_signal(signal.SIGKILL)  # (a no-op if this machine was too slow to see the commit)
        assert proc.wait(timeout=60) in (0, -signal.SIGKILL)
        # What the kill left, before recovery: a journal means the commit was under way (and the
        # log may be cut short); without one the commit had finished.
        journal = _journal_on_disk(path)
        raw = path.read_bytes()
        outcome = _check(path, original, annotated)
        outcomes[outcome] += 1
        if journal:
            in_commit += 1
            assert outcome == "original", "a kill while the journal existed must undo the run"
        else:
            assert raw == annotated and outcome == "annotated"
    assert in_commit >= IN_COMMIT_AT_LEAST, outcomes
    # The next annotate after any of these gives a complete log.
    assert _topolog("annotate", str(path), "--no-progress").returncode == 0
    assert _check(path, original, annotated) == "annotated"


@pytest.mark.foxglove_reader
def test_the_complete_annotated_log_passes_the_foxglove_reader(
    tmp_path: Path,
    logs: tuple[bytes, bytes],
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(logs[1])
    foxglove_reader(path)


@pytest.mark.parametrize(
    ("signals", "code"),
    [
        ([signal.SIGTERM], 128 + signal.SIGTERM),
        ([signal.SIGHUP], 128 + signal.SIGHUP),
        ([signal.SIGINT], 128 + signal.SIGINT),
        ([signal.SIGTERM, signal.SIGTERM], 128 + signal.SIGTERM),  # the second during the restore
    ],
    ids=["SIGTERM", "SIGHUP", "SIGINT", "SIGTERM-twice"],
)
def test_a_signal_while_the_log_is_cut_restores_it_at_once(
    tmp_path: Path, logs: tuple[bytes, bytes], signals: list[int], code: int
) -> None:
    original, _ = logs
    path = tmp_path / "run.mcap"
    path.write_bytes(original)
    proc = subprocess.Popen(
        [sys.executable, "-m", "topolog.cli", "annotate", str(path), "--no-progress"],
        env={**os.environ, SLOW_ENV: "0.25"},  # every checkpoint of the commit sleeps
        # SIGINT at its default, whatever this test's parent ignored (a background job of a
        # shell without job control starts with it ignored, and topolog keeps it so, as nohup)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    # wait until the log is cut short (the commit sleeps at its 'truncated' checkpoint)
    while not (journal_path(path).exists() and path.stat().st_size < len(original)):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr
        time.sleep(0.005)
    for sig in signals:
        proc.send_signal(sig)
        time.sleep(0.1)  # (the second one lands in the restore's slowed checkpoints)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert "original bytes restored" in err
    assert path.read_bytes() == original  # without `recover`
    assert not journal_path(path).exists() and not journal_temp_path(path).exists()
    assert "Traceback" not in err
    # the last line says why it stopped, Ctrl-C too (typer exited 130 without a word)
    name = signal.Signals(code - 128).name
    assert err.strip().splitlines()[-1] == f"topolog: interrupted by {name}"
