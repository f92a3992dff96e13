"""Fixtures shared by the tests: copies of the bundled recordings, the Foxglove reader."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess
from typing import Any

import pytest
from hypothesis import settings

from tests import foxglove_reader as reader
from tests.paths import FIXTURES

# Property tests check values, never time: on a loaded 2-core CI machine hypothesis' 200 ms
# per-example deadline failed tests whose code was correct.
settings.register_profile("topolog", deadline=None)
settings.load_profile("topolog")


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
def foxglove_reader() -> Callable[..., CompletedProcess[str]]:
    """:func:`tests.foxglove_reader.read`, for the tests marked ``foxglove_reader``."""
    return reader.read


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Skip the ``foxglove_reader`` tests, before their fixtures are built, where it cannot run.

    The marker and the fixture go together: ``-m "not foxglove_reader"`` deselects exactly the
    tests that need the optional tool, and no other test can skip on it.
    """
    reason = reader.unavailable()
    for item in items:
        uses = "foxglove_reader" in getattr(item, "fixturenames", ())
        marked = item.get_closest_marker("foxglove_reader") is not None
        if uses != marked:
            raise pytest.UsageError(
                f"{item.nodeid}: the foxglove_reader fixture and @pytest.mark.foxglove_reader "
                "go together (keep data assertions in a test that needs neither)"
            )
        if marked and reason:
            item.add_marker(pytest.mark.skip(reason=reason))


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
