"""Run the real command line on a bad input and describe what it did, for the bad-input corpus.

Each corpus case builds its input in the test (no large files committed), runs ``topolog`` in a
subprocess with a timeout (a hang fails the case instead of the suite), and checks the outcome
with :func:`assert_clean_error` or :func:`assert_nothing_lost`.
"""

from __future__ import annotations

import hashlib
import io
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mcap.reader import NonSeekingReader, SeekingReader

#: seconds a corpus case may take before it counts as a hang (generous: CI machines are shared)
BUDGET_S = 120.0

Message = tuple[str, int, str]  # (topic, log time, sha1 of the data)


@dataclass(frozen=True)
class Outcome:
    """What one ``topolog`` run did.

    Attributes
    ----------
    exit_code : int
    stdout, stderr : str
    seconds : float
        Wall time of the run.
    """

    exit_code: int
    stdout: str
    stderr: str
    seconds: float

    @property
    def error_lines(self) -> list[str]:
        """The non-empty lines of stderr."""
        return [line for line in self.stderr.splitlines() if line.strip()]

    @property
    def traceback(self) -> bool:
        """True when the run printed a Python traceback."""
        return "Traceback (most recent call last)" in self.stderr + self.stdout


def run(*args: str | Path, timeout: float = BUDGET_S, cwd: Path | None = None) -> Outcome:
    """Run ``python -m topolog ARGS`` (the installed command line) and return its outcome.

    Raises
    ------
    AssertionError
        When the run does not end within ``timeout`` seconds (a hang); it is killed.
    """
    started = time.monotonic()
    env = {**os.environ, "COLUMNS": "200"}
    try:
        done = subprocess.run(
            [sys.executable, "-m", "topolog", *map(str, args)],
            capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env, check=False,
        )
    except subprocess.TimeoutExpired:
        raise AssertionError(f"topolog {' '.join(map(str, args))} hung past {timeout} s") from None
    return Outcome(done.returncode, done.stdout, done.stderr, time.monotonic() - started)


def assert_clean_error(outcome: Outcome, names: str | Path | None = None) -> None:
    """Exit code 2, one line on stderr naming ``names`` (a file name), and no traceback."""
    assert outcome.exit_code == 2, (outcome.exit_code, outcome.stderr[-2000:])
    assert not outcome.traceback, outcome.stderr[-2000:]
    assert len(outcome.error_lines) == 1, outcome.error_lines
    if names is not None:
        assert Path(names).name in outcome.error_lines[0], outcome.error_lines


def messages(path: Path) -> tuple[set[Message], set[Message]]:
    """Return the messages readable through the index (``SeekingReader``) and by a linear scan.

    A reader that fails part-way keeps what it read before the failure.
    """
    data = path.read_bytes()

    def collect(reader_messages: object) -> set[Message]:
        out: set[Message] = set()
        try:
            for _, channel, message in reader_messages:  # type: ignore[attr-defined]
                out.add((channel.topic, message.log_time, hashlib.sha1(message.data).hexdigest()))
        except Exception:  # noqa: BLE001 - a damaged file: keep what was read before
            pass
        return out

    try:
        indexed = collect(SeekingReader(io.BytesIO(data), validate_crcs=False).iter_messages(
            log_time_order=False))
    except Exception:  # noqa: BLE001 - no usable index at all
        indexed = set()
    try:
        linear = collect(NonSeekingReader(_NoSeek(data), validate_crcs=False).iter_messages())
    except Exception:  # noqa: BLE001
        linear = set()
    return indexed, linear


def assert_nothing_lost(
    before: tuple[set[Message], set[Message]], path: Path
) -> None:
    """Every original message readable before a run (either way) is still readable both ways."""
    indexed, linear = messages(path)
    original = {m for m in before[0] | before[1] if not m[0].startswith("/topolog/")}
    assert original <= indexed, f"{len(original - indexed)} original messages lost to the index"
    assert original <= linear, f"{len(original - linear)} original messages lost to a scan"


class _NoSeek(io.RawIOBase):
    """A read-only, non-seekable view of bytes (forces the mcap reader to scan)."""

    def __init__(self, data: bytes) -> None:
        self._view = io.BytesIO(data)

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: bytearray) -> int:  # type: ignore[override]
        chunk = self._view.read(len(buffer))
        buffer[: len(chunk)] = chunk
        return len(chunk)
