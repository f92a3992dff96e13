"""The subset of JSON Schema that Foxglove supports for ``jsonschema`` channels, as a checker.

Foxglove turns a channel's JSON Schema into its own message definition (field names and types for
message paths, Plot and Raw Messages) and drops the channel when the schema uses something it
cannot map. The subset, as Foxglove documents it and as its parser (``parseJsonSchema`` in
``@foxglove/studio-base``'s ``mcap-support``) accepts:

* every field has one ``type``, a string: ``object``, ``array``, ``string``, ``number``,
  ``integer`` or ``boolean`` (no type arrays, no ``"null"``);
* an ``enum`` comes with its ``type``, and its values are of that type; Foxglove's own schemas
  write an enum as ``oneOf`` alternatives that each have a numeric ``const``, the only ``oneOf``
  there is;
* an ``array`` has one typed ``items`` schema;
* an ``object`` declares its fields in ``properties`` (``additionalProperties`` is never read: a
  field declared only there does not exist for Foxglove, so only ``false`` is allowed);
* a ``string`` may be ``contentEncoding: base64`` (bytes), nothing else;
* no references or combinations: ``$ref``, ``$defs``, ``definitions``, ``anyOf``, ``allOf``,
  ``not``, ``if``/``then``/``else``, ``patternProperties``, ``prefixItems``, ``nullable``.

This is stricter than the 1.48 parser in places (it would ignore an ``enum`` beside a ``type``
with values of another type, or a ``$ref``): a schema that passes here means the same thing to
Foxglove and to a validator. ``tools/viewer/check.py`` transcribes the 1.48 parser itself.
"""

from __future__ import annotations

from typing import Any

TYPES = ("object", "array", "string", "number", "integer", "boolean")
FORBIDDEN = (
    "$ref",
    "$defs",
    "definitions",
    "anyOf",
    "allOf",
    "not",
    "if",
    "then",
    "else",
    "patternProperties",
    "prefixItems",
    "nullable",
)
_PY = {
    "string": (str,),
    "number": (int, float),
    "integer": (int,),
    "boolean": (bool,),
}


def _enum_ok(values: list[Any], type_: str) -> bool:
    kinds = _PY.get(type_)
    if kinds is None:
        return False
    return all(
        isinstance(v, kinds) and (type_ == "boolean" or not isinstance(v, bool)) for v in values
    )


def subset_problems(schema: Any, where: str = "") -> list[str]:
    """Every place where ``schema`` leaves Foxglove's JSON Schema subset (empty when it fits).

    Parameters
    ----------
    schema : dict
        A channel's JSON Schema (the root must be an object schema).
    where : str
        Path prefix for the messages.
    """
    problems: list[str] = []

    def field(sch: Any, path: str) -> None:
        if not isinstance(sch, dict):
            problems.append(f"{path}: a schema must be a JSON object, got {sch!r}")
            return
        for key in FORBIDDEN:
            if key in sch:
                problems.append(f"{path}: {key!r} is not supported")
        if "oneOf" in sch:
            alts = sch["oneOf"]
            if not isinstance(alts, list) or not alts or not all(
                isinstance(a, dict)
                and isinstance(a.get("const"), int | float)
                and not isinstance(a.get("const"), bool)
                for a in alts
            ):
                problems.append(f"{path}: oneOf is only an enum of numeric consts")
            if "type" in sch:
                problems.append(f"{path}: oneOf enum beside a type")
            return
        type_ = sch.get("type")
        if not isinstance(type_, str):
            problems.append(f"{path}: needs one string type, got {type_!r}")
            return
        if type_ not in TYPES:
            problems.append(f"{path}: unsupported type {type_!r}")
            return
        if "enum" in sch:
            values = sch["enum"]
            if not isinstance(values, list) or not values or not _enum_ok(values, type_):
                problems.append(f"{path}: enum values must all be of type {type_!r}")
        if type_ == "object":
            obj(sch, path)
        elif type_ == "array":
            items = sch.get("items")
            if not isinstance(items, dict):
                problems.append(f"{path}: an array needs one items schema")
            elif not isinstance(items.get("type"), str) and "oneOf" not in items:
                problems.append(f"{path}: array items need a type")
            else:
                field(items, f"{path}[]")
        elif type_ == "string":
            encoding = sch.get("contentEncoding")
            if encoding is not None and encoding != "base64":
                problems.append(f"{path}: contentEncoding {encoding!r} (only base64)")

    def obj(sch: dict[str, Any], path: str) -> None:
        props = sch.get("properties")
        if not isinstance(props, dict) or not props:
            problems.append(f"{path or '<root>'}: an object must declare its properties")
            return
        extra = sch.get("additionalProperties", False)
        if extra is not False:
            problems.append(
                f"{path or '<root>'}: additionalProperties {extra!r}: fields must be declared"
            )
        for name, sub in props.items():
            field(sub, f"{path}.{name}" if path else name)

    if not isinstance(schema, dict) or schema.get("type") != "object":
        return [f"{where or '<root>'}: the root must be an object schema"]
    for key in FORBIDDEN:
        if key in schema:
            problems.append(f"{where or '<root>'}: {key!r} is not supported")
    obj(schema, where)
    return problems
