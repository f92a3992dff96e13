"""The MCAP reader inside Foxglove (@mcap/core), run on our outputs by the tests that need it.

It is an optional tool: ``../shared/tools/mcap-validate/run.sh`` beside the checkout (or the
script named by ``$TOPOLOG_MCAP_VALIDATE``), with node and npm on the PATH. A test that reads a file
with it is a test of its own, marked ``@pytest.mark.foxglove_reader`` and taking the
``foxglove_reader`` fixture (tests/conftest.py), which skips it with the reason below when the tool
cannot run. No data-safety assertion may sit in such a test: those run everywhere.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

from tests.paths import ROOT

#: environment variable naming the validator's run.sh (set it to a missing path to run without it)
ENV = "TOPOLOG_MCAP_VALIDATE"
DEFAULT = ROOT.parent / "shared" / "tools" / "mcap-validate" / "run.sh"


def validator() -> Path:
    """Return the validator script the tests use."""
    return Path(os.environ.get(ENV) or DEFAULT)


def unavailable() -> str | None:
    """Why the reader cannot run here, or None when it can."""
    script = validator()
    if not script.is_file():
        return f"Foxglove reader check: no validator at {script} (set {ENV} to its run.sh)"
    missing = [tool for tool in ("node", "npm") if shutil.which(tool) is None]
    if missing:
        return f"Foxglove reader check: {' and '.join(missing)} not on PATH"
    return None


def npm_cache() -> Path:
    """Where run.sh installs its npm packages (its own rule: $MCAP_VALIDATE_CACHE or $TMPDIR)."""
    default = Path(os.environ.get("TMPDIR") or "/tmp") / "mcap-validate-cache"
    return Path(os.environ.get("MCAP_VALIDATE_CACHE") or default)


def read(path: Path, *, expect_valid: bool = True) -> subprocess.CompletedProcess[str]:
    """Read ``path`` as Foxglove does, with every JSON message checked against its schema.

    With ``expect_valid`` (the default) the reader must accept the file. The validator exits 0 for a
    valid file, 1 for errors, 2 when it could not run.
    """
    with one_at_a_time(npm_cache()):
        result = subprocess.run(
            ["bash", str(validator()), str(path), "--json-schemas"],
            capture_output=True, text=True, timeout=300,
        )
    assert result.returncode != 2, f"the validator could not run: {result.stderr[-2000:]}"
    if expect_valid:
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return result


@contextlib.contextmanager
def one_at_a_time(cache: Path) -> Iterator[None]:
    """Hold an exclusive lock beside an npm cache folder, across processes.

    The suite runs on several workers (pytest-xdist). A tool that installs its npm packages on
    first use, and copies its script into the cache at every run, must not be run twice at once
    against the same cache: two ``npm install`` in one folder break each other.
    """
    cache.parent.mkdir(parents=True, exist_ok=True)
    with open(cache.parent / f".{cache.name}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
