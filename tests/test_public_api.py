"""The public API is what the README documents, and every documented name imports."""

from __future__ import annotations

import re
from pathlib import Path

import topolog

README = Path(__file__).resolve().parents[1] / "README.md"


def _documented() -> set[str]:
    section = README.read_text().split("## Python API", 1)[1].split("\n## ", 1)[0]
    return {m.group(1) for m in re.finditer(r"^\| `(\w+)", section, re.MULTILINE)}


def test_every_documented_name_is_exported_and_nothing_else() -> None:
    exported = {name for name in topolog.__all__ if not name.startswith("_")}
    assert _documented() == exported


def test_every_exported_name_resolves() -> None:
    for name in topolog.__all__:
        assert getattr(topolog, name) is not None
    assert topolog.RunSpec is topolog.pipeline.RunSpec
