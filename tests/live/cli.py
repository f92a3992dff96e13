"""The real ``topolog`` command line in a subprocess, for the live tests (serve, live)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from mcap.reader import make_reader

from tests.paths import ROOT

#: Seconds any one live command may take before a test gives up on it (a safety net, not a check).
TIMEOUT_S = 60.0


def command(*args: str) -> list[str]:
    return [sys.executable, "-m", "topolog", *args]


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


class Running:
    """A topolog command running in the background; :attr:`url` once it serves."""

    def __init__(self, args: list[str]) -> None:
        self.process = subprocess.Popen(command(*args), stdout=subprocess.PIPE,
                                        stderr=subprocess.PIPE, text=True, env=environment())
        self.stderr: list[str] = []
        self.stdout: list[str] = []
        self._url = threading.Event()
        self.url = ""
        # each pipe has its own reader: communicate() would race the stderr reader for lines
        self._readers = [threading.Thread(target=self._read_stderr, daemon=True),
                         threading.Thread(target=self._read_stdout, daemon=True)]
        for reader in self._readers:
            reader.start()

    def _read_stdout(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.stdout.append(line)

    def _read_stderr(self) -> None:
        assert self.process.stderr is not None
        for line in self.process.stderr:
            self.stderr.append(line)
            found = re.search(r"serving on (ws://\S+)", line)
            if found and not self.url:
                self.url = found.group(1)
                self._url.set()
        self._url.set()

    def wait_url(self) -> str:
        assert self._url.wait(TIMEOUT_S), "no 'serving on' line"
        assert self.url, "".join(self.stderr)
        return self.url

    def finish(self) -> tuple[int, str, str]:
        """Wait for the exit; ``(exit code, stdout, stderr)``."""
        self.process.wait(timeout=TIMEOUT_S)
        for reader in self._readers:
            reader.join(TIMEOUT_S)
        return self.process.returncode, "".join(self.stdout), "".join(self.stderr)

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


@contextmanager
def running(*args: str) -> Iterator[Running]:
    proc = Running(list(args))
    try:
        yield proc
    finally:
        proc.kill()


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(command(*args), capture_output=True, text=True, env=environment(),
                          timeout=TIMEOUT_S)


def file_messages(path: Path, topic: str, decode: bool = True) -> list[Any]:
    """Read the messages of ``topic`` in an MCAP file in log-time order (JSON-decoded)."""
    with open(path, "rb") as f:
        return [json.loads(m.data) if decode else m.data for _, _, m in
                make_reader(f).iter_messages(topics=[topic], log_time_order=True)]
