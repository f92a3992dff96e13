"""Fault injection: SIGKILL a real appending process at every protocol step and at random moments.

After each kill, recovery (``recover`` or the next ``AnnotationSink.open``) must leave the log
byte-identical to what it was before the killed run, or to the complete result of that run.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.output.mcapgen import make_ros2_mcap, snapshot
from topolog.errors import OutputError
from topolog.output import AnnotationSink, recover
from topolog.output.faults import KILL_AT_ENV, SLOW_ENV
from topolog.output.journal import journal_path, journal_temp_path

DRIVER = Path(__file__).with_name("append_driver.py")

COMMON_STEPS = [
    "journal_header",
    "journal_payload",
    "journal_fsynced",
    "journal_renamed",
    "journal_dir_fsynced",
    "truncated",
    "tail_piece:1",
    "tail_piece:2",
    "tail_piece:3",
    "tail_written",
    "tail_fsynced",
    "journal_unlinked",
    "committed",
]
# Re-annotation backs up the previous run's ~750 KB of data: the journal itself spans pieces.
REANNOTATE_STEPS = [*COMMON_STEPS, "journal_payload:2", "journal_payload:3"]


def run_driver(path: Path, seed: int, env: dict[str, str] | None = None) -> int:
    result = subprocess.run(
        [sys.executable, str(DRIVER), str(path), str(seed)],
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode in (0, -signal.SIGKILL), result.stderr
    return result.returncode


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[bytes, bytes]]:
    """(bytes before the run, bytes of the complete run) for a fresh and a re-annotated log."""
    d = tmp_path_factory.mktemp("faults")
    fresh = make_ros2_mcap(d / "fresh.mcap", n_images=40)
    before_fresh = fresh.read_bytes()
    assert run_driver(fresh, seed=1) == 0
    after_fresh = fresh.read_bytes()
    assert run_driver(fresh, seed=2) == 0
    after_re = fresh.read_bytes()
    for data in (after_fresh, after_re):
        check = d / "check.mcap"
        check.write_bytes(data)
        snap = snapshot(check)
        assert [m for m in snap.messages if not m[0].startswith("/topolog/")] == snapshot(
            make_ros2_mcap(d / "orig.mcap", n_images=40)
        ).messages
    return {"fresh": (before_fresh, after_fresh), "reannotate": (after_fresh, after_re)}


@pytest.mark.foxglove_reader
@pytest.mark.parametrize("scenario", ["fresh", "reannotate"])
def test_the_complete_runs_pass_the_foxglove_reader(
    tmp_path: Path,
    scenarios: dict[str, tuple[bytes, bytes]],
    scenario: str,
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    path = tmp_path / "log.mcap"
    path.write_bytes(scenarios[scenario][1])
    foxglove_reader(path)


def check_recovered(path: Path, before: bytes, after: bytes, *, via_open: bool) -> bytes:
    """Recover; the log must be one of the two complete states, with no journal left. The state."""
    if via_open:
        AnnotationSink.open(path).rollback()  # recovers an interrupted append first
    else:
        outcome = recover(path)
        assert outcome in (
            "nothing to recover",
            "restored original from journal",
            "discarded incomplete journal",
        )
    state = path.read_bytes()
    assert state == before or state == after
    assert not journal_path(path).exists() and not journal_temp_path(path).exists()
    return state


def _cases() -> list[tuple[str, str]]:
    return [("fresh", s) for s in COMMON_STEPS] + [("reannotate", s) for s in REANNOTATE_STEPS]


@pytest.mark.parametrize(("scenario", "step"), _cases())
def test_kill_at_each_protocol_step_recovers(
    tmp_path: Path, scenarios: dict[str, tuple[bytes, bytes]], scenario: str, step: str
) -> None:
    before, after = scenarios[scenario]
    path = tmp_path / "log.mcap"
    path.write_bytes(before)
    seed = 1 if scenario == "fresh" else 2
    assert run_driver(path, seed, {KILL_AT_ENV: step}) == -signal.SIGKILL
    raw = path.read_bytes()
    if step.split(":")[0].startswith("journal_") and step != "journal_unlinked":
        assert raw == before  # the log is not touched until its journal is durable
    elif step in ("truncated", "tail_piece:1", "tail_piece:2"):
        assert raw not in (before, after)  # a broken log: only the journal can save it
    elif step != "tail_piece:3":
        assert raw == after  # the tail is complete (a kill is not a power cut)
    via_open = _cases().index((scenario, step)) % 2 == 1
    # Until the journal is unlinked the run is undone; from then on it stands.
    expected = after if step in ("journal_unlinked", "committed") else before
    assert check_recovered(path, before, after, via_open=via_open) == expected
    if _cases().index((scenario, step)) % 4 == 0:
        # The killed run changed nothing for good: running it again gives the complete result
        # (checked on a quarter of the cases: each check is one more interpreter start).
        assert run_driver(path, seed) == 0
        assert path.read_bytes() == after


def test_kill_at_random_moments_of_the_commit(
    tmp_path: Path, scenarios: dict[str, tuple[bytes, bytes]]
) -> None:
    # Where in the protocol each kill lands depends on the machine's load (the named-step test
    # above pins every step); what must hold whatever the moment is the recovery.
    rng = random.Random(6)
    for trial in range(4):
        scenario = ("fresh", "reannotate")[trial % 2]
        before, after = scenarios[scenario]
        path = tmp_path / f"log{trial}.mcap"
        path.write_bytes(before)
        proc = subprocess.Popen(
            [sys.executable, str(DRIVER), str(path), str(1 if scenario == "fresh" else 2)],
            env={**os.environ, SLOW_ENV: "0.01"},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "commit"
        time.sleep(rng.uniform(0.0, 0.25))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
        if proc.stderr is not None:
            proc.stderr.close()
        check_recovered(path, before, after, via_open=trial % 3 == 0)


@pytest.mark.parametrize("step", ["restore_piece:1", "restore_piece:2", "restored"])
def test_kill_during_recovery_is_recovered_again(
    tmp_path: Path, scenarios: dict[str, tuple[bytes, bytes]], step: str
) -> None:
    before, after = scenarios["reannotate"]
    path = tmp_path / "log.mcap"
    path.write_bytes(before)
    assert run_driver(path, 2, {KILL_AT_ENV: "tail_piece:2"}) == -signal.SIGKILL
    code = "import sys; from topolog.output import recover; print(recover(sys.argv[1]))"
    killed = subprocess.run(
        [sys.executable, "-c", code, str(path)],
        env={**os.environ, KILL_AT_ENV: step},
        capture_output=True,
        timeout=60,
    )
    assert killed.returncode == -signal.SIGKILL
    assert journal_path(path).exists()
    assert recover(path) == "restored original from journal"
    assert path.read_bytes() == before


def test_lock_is_refused_across_processes_and_freed_when_the_holder_dies(tmp_path: Path) -> None:
    path = make_ros2_mcap(tmp_path / "log.mcap", n_images=5)
    proc = subprocess.Popen(
        [sys.executable, str(DRIVER), str(path), "0", "hold"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        with pytest.raises(OutputError, match=rf"another process \(pid {proc.pid}\?\)"):
            AnnotationSink.open(path)
    finally:
        proc.kill()
        proc.wait(timeout=30)
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                stream.close()
    AnnotationSink.open(path).rollback()  # the kernel released the dead holder's lock
