"""Shared helpers for the recording tests."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from tests.paths import FIXTURES, ROOT

CTU = FIXTURES / "real" / "ctu"
SHARED = ROOT.parent / "shared" / "data"
VALIDATOR = ROOT.parent / "shared" / "tools" / "mcap-validate" / "run.sh"


def shared(*parts: str) -> Path:
    """A path under ../shared/data, skipping the test when it is absent."""
    path = SHARED.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data {path} is not available on this machine")
    return path


def validate(path: Path) -> None:
    """Run the MCAP validator Foxglove uses; skip when node or the validator is missing."""
    if shutil.which("node") is None or not VALIDATOR.exists():
        pytest.skip("MCAP validator needs node and ../shared/tools/mcap-validate")
    result = subprocess.run(["bash", str(VALIDATOR), str(path), "--json-schemas"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
