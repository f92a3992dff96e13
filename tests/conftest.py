"""Fixtures shared by the end-to-end tests: copies of the bundled recordings, and the validator."""

from __future__ import annotations

import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.paths import FIXTURES, ROOT

VALIDATOR = ROOT.parent / "shared" / "tools" / "mcap-validate" / "run.sh"


@pytest.fixture
def fixture_copy(tmp_path: Path) -> Callable[[str], Path]:
    """Copy a bundled fixture (file or rosbag2 folder) into tmp_path; never annotate originals."""

    def copy(name: str) -> Path:
        source = FIXTURES / name
        target = tmp_path / source.name
        if source.is_dir():
            shutil.copytree(source, target)
        else:
            shutil.copy2(source, target)
        return target

    return copy


@pytest.fixture
def validate_mcap() -> Callable[[Path], str]:
    """Run the reader Foxglove uses (@mcap/core) on a file; skip when node/npm are missing."""
    if shutil.which("node") is None or shutil.which("npm") is None or not VALIDATOR.exists():
        pytest.skip("the MCAP validator needs node, npm and ../shared/tools/mcap-validate")

    def validate(path: Path) -> str:
        result = subprocess.run(
            ["bash", str(VALIDATOR), str(path), "--json-schemas"],
            capture_output=True, text=True, timeout=300,
        )
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
        return result.stdout

    return validate


def _first_difference(left: Any, right: Any) -> int:
    for i, (a, b) in enumerate(zip(left, right, strict=False)):
        if a != b:
            return i
    return min(len(left), len(right))


def _short(value: object, limit: int = 160) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def pytest_assertrepr_compare(op: str, left: Any, right: Any) -> list[str] | None:
    """Short explanations for large operands.

    pytest's default explanation runs difflib over both sides' reprs: on two multi-megabyte MCAP
    files that takes longer than the whole suite. Say where they first differ instead.
    """
    if op != "==":
        return None
    if isinstance(left, (bytes, bytearray)) and isinstance(right, (bytes, bytearray)):
        if max(len(left), len(right)) <= 256:
            return None
        i = _first_difference(left, right)
        return [
            f"{len(left)} bytes == {len(right)} bytes",
            f"first difference at offset {i}: {bytes(left[i:i + 16])!r} vs "
            f"{bytes(right[i:i + 16])!r}",
        ]
    if isinstance(left, (list, tuple)) and isinstance(right, (list, tuple)):
        if max(len(left), len(right)) <= 50:
            return None
        i = _first_difference(left, right)
        lines = [f"sequences of {len(left)} and {len(right)} items; first difference at [{i}]:"]
        if i < len(left):
            lines.append(f"  left:  {_short(left[i])}")
        if i < len(right):
            lines.append(f"  right: {_short(right[i])}")
        return lines
    if isinstance(left, (set, frozenset)) and isinstance(right, (set, frozenset)):
        if max(len(left), len(right)) <= 50:
            return None
        only_left, only_right = left - right, right - left
        return [
            f"sets of {len(left)} and {len(right)} items",
            f"only left ({len(only_left)}): {_short(sorted(map(repr, only_left))[:3])}",
            f"only right ({len(only_right)}): {_short(sorted(map(repr, only_right))[:3])}",
        ]
    if isinstance(left, dict) and isinstance(right, dict):
        big = any(
            isinstance(v, (bytes, list, tuple, set, dict)) and len(v) > 50
            for v in (*left.values(), *right.values())
        )
        if not big:
            return None
        keys = sorted(set(left) | set(right), key=repr)
        differing = [k for k in keys if left.get(k) != right.get(k)]
        lines = [f"dicts differ at keys {_short(differing)}"]
        for k in differing[:3]:
            explanation = pytest_assertrepr_compare("==", left.get(k), right.get(k))
            lines += [f"  [{k!r}] " + line for line in (explanation or [_short(left.get(k))])]
        return lines
    return None
