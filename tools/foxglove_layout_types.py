#!/usr/bin/env python3
"""Extract the panel config types of Foxglove's published layout schema from foxglove-sdk.

``foxglove-sdk`` (PyPI, MIT licence) ships ``foxglove.layouts``: dataclasses generated from
Foxglove's layout schema, one per panel config, with the JSON key of every field. This script
writes, for the panels ``topolog layout`` uses (Plot, State Transitions, 3D, Image, Log) and every
type they reach, each JSON key with its type expression, to
``tests/channels/foxglove_layout_types.json``; the tests check ``topolog layout`` against it
without the SDK installed (see ``tests/channels/FOXGLOVE_SDK_NOTICE.md``).

    python3 -m venv /tmp/fxvenv && /tmp/fxvenv/bin/pip install foxglove-sdk
    /tmp/fxvenv/bin/python tools/foxglove_layout_types.py            # rewrite the JSON
    /tmp/fxvenv/bin/python tools/foxglove_layout_types.py --check    # exit 1 when it differs
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import json
import re
import sys
from importlib import metadata
from pathlib import Path
from typing import Any

OUT = Path(__file__).resolve().parents[1] / "tests" / "channels" / "foxglove_layout_types.json"
#: panel type in a legacy (configById) layout -> the SDK's config class
PANELS = {
    "Plot": "PlotConfig",
    "StateTransitions": "StateTransitionsConfig",
    "3D": "ThreeDeeConfig",
    "Image": "ImageConfig",
    "RosOut": "LogConfig",
}


def _keys(cls: type) -> dict[str, str]:
    """JSON key -> field name, from ``_to_dict`` of the class and of its bases."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        method = klass.__dict__.get("_to_dict")
        if method is None:
            continue
        source = inspect.getsource(method)
        out.update(dict(re.findall(r'"(\w+)":\s*self\.(\w+)', source)))
    return out


def _names(expression: str) -> set[str]:
    return set(re.findall(r"\b([A-Z]\w+)\b", re.sub(r"Literal\[[^\]]*\]", "", expression)))


def extract() -> dict[str, Any]:
    """Walk ``foxglove.layouts`` from the panel configs in `PANELS` to every type they reach.

    Returns
    -------
    dict
        ``source`` (SDK and layout-schema versions), ``panels`` (`PANELS`), ``classes`` (per
        dataclass: ``fields``, JSON key -> type expression; ``required``, the JSON keys without a
        default; ``constant``, the keys ``_to_dict`` writes as a literal) and ``aliases`` (per
        type alias, its expression), both sorted by name.

    Raises
    ------
    ImportError
        When foxglove-sdk is not installed.
    """
    import foxglove.layouts as fl

    classes: dict[str, Any] = {}
    aliases: dict[str, str] = {}
    todo = list(PANELS.values())
    while todo:
        name = todo.pop()
        if name in classes or name in aliases or name in ("Any", "Literal", "None"):
            continue
        obj = getattr(fl, name, None)
        if obj is None:
            continue
        if dataclasses.is_dataclass(obj) and isinstance(obj, type):
            keys = _keys(obj)
            types = {f.name: str(f.type) for f in dataclasses.fields(obj)}
            required = [
                f.name
                for f in dataclasses.fields(obj)
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            ]
            fields = {key: types[field] for key, field in keys.items() if field in types}
            constant = {
                key: value
                for key, value in re.findall(
                    r'"(\w+)":\s*("[^"]*"|\d+)', inspect.getsource(obj._to_dict)
                )
            }
            classes[name] = {
                "fields": fields,
                "required": [k for k, f in keys.items() if f in required],
                "constant": {k: json.loads(v) for k, v in constant.items()},
            }
            for expression in fields.values():
                todo += sorted(_names(expression))
        else:
            # A type alias: its source line, e.g. "A | B | C" or a Literal.
            source = inspect.getsource(fl)
            match = re.search(rf"^{name} = \(?\s*(.*?)\s*\)?\n\n", source, re.M | re.S)
            if match is None:
                continue
            expression = " ".join(match.group(1).split()).replace("( | ", "").strip("()")
            aliases[name] = expression.lstrip("| ").strip()
            todo += sorted(_names(aliases[name]))
    version = re.search(r"# Version: (\S+)", inspect.getsource(fl))
    return {
        "source": f"foxglove-sdk {metadata.version('foxglove-sdk')} (foxglove.layouts, layout "
        f"schema {version.group(1) if version else '?'}), MIT licence, Foxglove Technologies Inc",
        "panels": PANELS,
        "classes": dict(sorted(classes.items())),
        "aliases": dict(sorted(aliases.items())),
    }


def main(argv: list[str] | None = None) -> int:
    """Write the extracted types to ``--out``, or with ``--check`` compare them with it.

    Parameters
    ----------
    argv
        Command-line arguments; None reads ``sys.argv``.

    Returns
    -------
    int
        Exit status: 0 written or matching, 1 differs (``--check``; the ``source`` entry is not
        compared), 2 foxglove-sdk is not installed.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    try:
        data = extract()
    except ImportError:
        print("foxglove-sdk is not installed (pip install foxglove-sdk)", file=sys.stderr)
        return 2
    text = json.dumps(data, indent=1, sort_keys=False) + "\n"
    if args.check:
        current = json.loads(args.out.read_text()) if args.out.exists() else None
        same = current is not None and {k: v for k, v in current.items() if k != "source"} == {
            k: v for k, v in data.items() if k != "source"
        }
        print(f"{args.out}: {'matches' if same else 'differs from'} {data['source']}")
        return 0 if same else 1
    args.out.write_text(text)
    print(f"wrote {args.out} from {data['source']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
