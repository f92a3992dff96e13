"""Check a legacy (``configById``) Foxglove layout against the published layout schema's types.

The types come from ``foxglove_layout_types.json`` (extracted from foxglove-sdk's
``foxglove.layouts`` by ``tools/foxglove_layout_types.py``; see FOXGLOVE_SDK_NOTICE.md). A panel
config may only use keys its schema class declares, with values of the declared types (literals,
nested classes, lists, dicts, tuples). Two things belong to the legacy layout format and not to a
panel config, and are allowed: ``foxglovePanelTitle`` (the title the new format keeps on the panel)
and the ``ImageViewPanel`` type, which is checked as the ``Image`` config Foxglove migrates it to
(``migrateLegacyToNewImagePanels``: ``cameraTopic`` -> ``imageMode.imageTopic``,
``enabledMarkerTopics`` -> ``imageMode.annotations``, ``synchronize`` -> ``imageMode.synchronize``).
"""

from __future__ import annotations

import ast
import json
from pathlib import Path
from typing import Any

TYPES = json.loads((Path(__file__).with_name("foxglove_layout_types.json")).read_text())
#: keys of the legacy layout format that are not part of a panel's config schema
LEGACY_KEYS = {"foxglovePanelTitle"}
#: the ImageViewPanel keys 1.48 reads; Foxglove's migration keeps cameraTopic,
#: enabledMarkerTopics, synchronize, rotation, flips and min/max values
IMAGE_VIEW_KEYS = {
    "cameraTopic", "enabledMarkerTopics", "synchronize", "transformMarkers", "mode", "zoom",
    "pan", "rotation", "flipHorizontal", "flipVertical", "minValue", "maxValue", "smooth",
}


def _split(text: str, sep: str) -> list[str]:
    """Split at top-level ``sep`` (outside brackets and quotes)."""
    parts, depth, quote, start = [], 0, "", 0
    i = 0
    while i < len(text):
        c = text[i]
        if quote:
            if c == quote:
                quote = ""
        elif c in "'\"":
            quote = c
        elif c == "[":
            depth += 1
        elif c == "]":
            depth -= 1
        elif depth == 0 and text.startswith(sep, i):
            parts.append(text[start:i].strip())
            start = i + len(sep)
            i += len(sep) - 1
        i += 1
    parts.append(text[start:].strip())
    return parts


def problems(value: Any, expression: str, where: str) -> list[str]:
    """Where ``value`` does not match the type ``expression`` (empty when it does)."""
    alternatives = _split(expression, "|")
    if len(alternatives) > 1:
        found = [problems(value, alt, where) for alt in alternatives]
        if any(not f for f in found):
            return []
        return [f"{where}: {value!r} matches none of {expression}"] if len(found) > 2 else (
            min(found, key=len))
    t = expression.strip().strip('"')
    if t == "None":
        return [] if value is None else [f"{where}: expected null, got {value!r}"]
    if t == "Any":
        return []
    if t == "bool":
        return [] if isinstance(value, bool) else [f"{where}: expected a boolean, got {value!r}"]
    if t in ("float", "int"):
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        return [] if ok else [f"{where}: expected a number, got {value!r}"]
    if t == "str":
        return [] if isinstance(value, str) else [f"{where}: expected a string, got {value!r}"]
    if t.startswith("Literal["):
        allowed = ast.literal_eval("[" + t[len("Literal["):-1] + "]")
        return [] if value in allowed else [f"{where}: {value!r} is not one of {allowed}"]
    if t.startswith("list["):
        if not isinstance(value, list):
            return [f"{where}: expected a list, got {value!r}"]
        inner = t[len("list["):-1]
        return [p for i, v in enumerate(value) for p in problems(v, inner, f"{where}[{i}]")]
    if t.startswith("tuple["):
        inner = _split(t[len("tuple["):-1], ",")
        if not isinstance(value, list) or len(value) != len(inner):
            return [f"{where}: expected {len(inner)} values, got {value!r}"]
        return [p for i, (v, e) in enumerate(zip(value, inner, strict=True))
                for p in problems(v, e, f"{where}[{i}]")]
    if t.startswith("dict["):
        if not isinstance(value, dict):
            return [f"{where}: expected an object, got {value!r}"]
        inner = _split(t[len("dict["):-1], ",")[1]
        return [p for k, v in value.items() for p in problems(v, inner, f"{where}.{k}")]
    if t in TYPES["aliases"]:
        return problems(value, TYPES["aliases"][t], where)
    if t in TYPES["classes"]:
        return check_class(value, t, where)
    return [f"{where}: unknown type {t!r} in the schema extract"]


def check_class(value: Any, name: str, where: str, extra: set[str] = frozenset()) -> list[str]:
    """Problems of an object against schema class ``name`` (keys in ``extra`` are allowed)."""
    if not isinstance(value, dict):
        return [f"{where}: expected an object ({name}), got {value!r}"]
    cls = TYPES["classes"][name]
    out = []
    for key, v in value.items():
        if key in extra:
            continue
        if key not in cls["fields"]:
            out.append(f"{where}: {key!r} is not a field of {name}")
            continue
        out += problems(v, cls["fields"][key], f"{where}.{key}")
    for key in cls["required"]:
        if key not in value:
            out.append(f"{where}: {name} needs {key!r}")
    for key, constant in cls["constant"].items():
        if key in value and value[key] != constant:
            out.append(f"{where}: {key!r} must be {constant!r}")
    return out


def migrated_image_config(legacy: dict[str, Any]) -> dict[str, Any]:
    """Return the ``Image`` config Foxglove migrates an ``ImageViewPanel`` config to."""
    mode: dict[str, Any] = {
        "imageTopic": legacy.get("cameraTopic"),
        "synchronize": legacy.get("synchronize"),
        "rotation": legacy.get("rotation", 0) if legacy.get("rotation") in (0, 90, 180, 270) else 0,
        "flipHorizontal": legacy.get("flipHorizontal"),
        "flipVertical": legacy.get("flipVertical"),
        "minValue": legacy.get("minValue"),
        "maxValue": legacy.get("maxValue"),
        "annotations": {t: {"visible": True} for t in legacy.get("enabledMarkerTopics") or []},
    }
    return {"imageMode": {k: v for k, v in mode.items() if v is not None}}


def layout_problems(layout: dict[str, Any]) -> list[str]:
    """Every panel config of a legacy layout that leaves the published layout schema."""
    out = []
    for pid, config in layout["configById"].items():
        kind = pid.split("!", 1)[0]
        if kind == "ImageViewPanel":
            unknown = set(config) - IMAGE_VIEW_KEYS - LEGACY_KEYS
            out += [f"{pid}: {k!r} is not an ImageViewPanel key" for k in sorted(unknown)]
            out += check_class(migrated_image_config(config), "ImageConfig", pid)
            continue
        cls = TYPES["panels"].get(kind)
        if cls is None:
            out.append(f"{pid}: panel type {kind!r} is not one the schema extract covers")
            continue
        out += check_class(config, cls, pid, LEGACY_KEYS)
    return out
