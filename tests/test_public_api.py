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


def test_the_lazy_names_are_the_listed_ones_and_type_checkers_see_them() -> None:
    # __all__ is a literal (linters read it); the TYPE_CHECKING imports give type checkers the
    # real signatures of the names __getattr__ imports on first use (they were Any)
    source = Path(topolog.__file__).read_text()
    checked = set(re.findall(r"^    from topolog\.[\w.]+ import (.+)$", source, re.MULTILINE))
    names = {n.strip() for line in checked for n in line.split(",")}
    assert names == set(topolog._EXPORTS) == set(topolog.__all__) - {"TopologError",
                                                                      "__version__"}
