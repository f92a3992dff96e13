"""Every schema topolog writes is one Foxglove can parse, and every message matches its schema.

The subset is in ``foxglove_subset.py``; the Foxglove Studio 1.48 parser's own rules (transcribed in
``tools/viewer/check.py``) are checked too. ``python tools/viewer/fixtures.py`` opens the same
outputs in the real viewer: where it runs, it is the final word.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.channels.fixture_outputs import OUTPUTS, fixture_output  # noqa: F401 - the fixture
from tests.channels.foxglove_subset import subset_problems
from tests.foxglove_reader import npm_cache, one_at_a_time
from topolog.channels import schemas
from topolog.channels.messages import CHANNELS

ROOT = Path(__file__).resolve().parents[2]
NPM_SCHEMAS = npm_cache() / "node_modules" / "@foxglove" / "schemas"


def _viewer_lint() -> Callable[[Any, str], list[str]]:
    spec = importlib.util.spec_from_file_location(
        "topolog_viewer_check", ROOT / "tools" / "viewer" / "check.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.lint_json_schema  # type: ignore[no-any-return]


def _summary_schemas(path: Path) -> list[tuple[str, str, str, dict[str, Any]]]:
    """(topic, schema name, schema encoding, parsed schema) of every JSON channel."""
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    out = []
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        if channel.message_encoding == "json" and schema is not None:
            out.append((channel.topic, schema.name, schema.encoding, json.loads(schema.data)))
    return out


@pytest.mark.parametrize("suffix", sorted(CHANNELS))
def test_every_topolog_schema_fits_foxgloves_subset(suffix: str) -> None:
    spec = CHANNELS[suffix]
    schema = json.loads(spec.schema_data)
    assert subset_problems(schema) == []
    assert _viewer_lint()(schema, spec.schema_name) == []


def test_the_checker_refuses_what_foxglove_cannot_parse() -> None:
    def problems(field: dict[str, Any]) -> list[str]:
        return subset_problems({"type": "object", "properties": {"f": field}})

    assert problems({"type": ["number", "null"]})  # type array
    assert problems({"type": "array", "items": {"type": ["number", "null"]}})
    assert problems({"enum": ["a", "b"]})  # enum without its type
    assert problems({"type": "integer", "enum": ["a"]})  # enum of another type
    assert problems({"type": "object"})  # no declared properties
    assert problems({"type": "object", "properties": {"a": {"type": "number"}},
                     "additionalProperties": {"type": "number"}})
    assert problems({"type": "array"})  # untyped items
    assert problems({"type": "array", "items": {}})
    assert problems({"oneOf": [{"type": "number"}, {"type": "string"}]})
    assert problems({"$ref": "#/$defs/x"})
    assert problems({"type": "string", "contentEncoding": "hex"})
    assert subset_problems({"type": "object", "properties": {}}) != []
    assert problems({"type": "string", "enum": ["a", "b"]}) == []
    assert problems({"oneOf": [{"const": 0}, {"const": 1}]}) == []  # Foxglove's enums
    assert problems({"type": "array", "items": {"type": "number"}}) == []


def test_the_old_schemas_are_refused() -> None:
    # What topolog wrote before: the viewer dropped the gist, bubble and event channels.
    old_descriptor = {"type": "object", "properties": {
        "values": {"type": "array", "items": {"type": ["number", "null"]}}}}
    old_detector = {"type": "object", "properties": {"frame": {"type": "integer"}},
                    "additionalProperties": {"oneOf": [{"type": ["number", "null"]}]}}
    old_event = {"type": "object", "properties": {
        "kind": {"enum": ["change_point"]}, "info": {"type": "object"}}}
    for schema in (old_descriptor, old_detector, old_event):
        assert subset_problems(schema)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_every_schema_of_every_fixture_output_fits(
    name: str, fixture_output: Callable[[str], Path]  # noqa: F811
) -> None:
    path = fixture_output(name)
    lint = _viewer_lint()
    found = _summary_schemas(path)
    topolog = [row for row in found if row[0].startswith("/topolog/")]
    assert {row[0].rsplit("/", 1)[1] for row in topolog} == set(CHANNELS)
    for topic, schema_name, encoding, schema in found:
        assert encoding == "jsonschema", topic
        assert subset_problems(schema) == [], (topic, schema_name)
        assert lint(schema, schema_name) == [], (topic, schema_name)


@pytest.mark.foxglove_reader
@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_every_message_of_every_fixture_output_matches_its_schema(
    name: str,
    fixture_output: Callable[[str], Path],  # noqa: F811
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    # @mcap/core (Foxglove's reader) and ajv: each message against its channel's schema, which for
    # foxglove.* channels is @foxglove/schemas' own (test below).
    out = foxglove_reader(fixture_output(name)).stdout
    assert "/place_frame" in out and "/place_overlay" in out


def test_vendored_foxglove_schemas_match_the_npm_package() -> None:
    names = {"Log": schemas.LOG, "ImageAnnotations": schemas.IMAGE_ANNOTATIONS,
             "SceneUpdate": schemas.SCENE_UPDATE, "FrameTransform": schemas.FRAME_TRANSFORM}
    script = (
        "const s=require('@foxglove/schemas/jsonschema');"
        f"console.log(JSON.stringify(Object.fromEntries({json.dumps(list(names))}"
        ".map(n=>[n,JSON.stringify(s[n])]))))"
    )
    with one_at_a_time(npm_cache()):  # not while another worker's validator installs
        if not (NPM_SCHEMAS / "package.json").exists() or shutil.which("node") is None:
            pytest.skip("@foxglove/schemas not installed (run the mcap validator once) or no node")
        out = subprocess.run(
            ["node", "-e", script],
            cwd=NPM_SCHEMAS.parent.parent.parent,
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        ).stdout
    npm = json.loads(out)
    for name, ours in names.items():
        assert ours == npm[name].encode(), name
    for spec in CHANNELS.values():
        if spec.schema_name.startswith("foxglove."):
            assert spec.schema_data == npm[spec.schema_name.split(".", 1)[1]].encode()
