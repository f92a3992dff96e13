"""Worlds: built-ins and files build, every plan is closed, bad files fail with one clear error."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.errors import ParameterError
from topolog.sim import CameraSpec, Renderer, get_world, load_world

SMALL = {
    "name": "flat",
    "places": [
        {"name": "hall", "rect": [0, 0, 6, 4], "walls": "bricks", "floor": "planks"},
        {"name": "den", "rect": [6, 0, 10, 4], "walls": ["shelves", "plain", "windows", "plain"]},
    ],
    "doors": [{"between": ["hall", "den"], "at": [6, 2], "width": 0.9}],
    "route": ["hall", "den", "hall"],
}


@pytest.fixture(scope="module")
def office_renderer() -> Renderer:
    return Renderer(get_world("office"), CameraSpec.panoramic(128, 64))


@pytest.mark.parametrize("name", ["office", "campus"])
def test_builtin_worlds_have_places_doors_and_a_route_with_revisits(name: str) -> None:
    world = get_world(name)
    assert len(world.places) >= 4
    assert len(world.doors) >= len(world.places) - 1
    # The default route returns to places it has already visited.
    assert len(world.route) > len(set(world.route))


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 4), st.floats(0.05, 0.95), st.floats(0.05, 0.95), st.floats(-3.14, 3.14))
def test_every_ray_from_inside_the_office_hits_a_wall_within_the_plan(
    office_renderer: Renderer, place: int, fx: float, fy: float, yaw: float
) -> None:
    p = office_renderer.world.places[place]
    x0, y0, x1, y1 = p.rect
    x, y = x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)
    dist, wall, _ = office_renderer.cast(x, y, yaw)
    bx0, by0, bx1, by1 = office_renderer.world.bounds(margin=0.0)
    assert np.all(dist > 0)
    assert np.all(dist < np.hypot(bx1 - bx0, by1 - by0))  # no ray escapes (1e3 would mark one)


def test_json_world_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "flat.json"
    path.write_text(json.dumps(SMALL))
    world = load_world(path)
    assert [p.name for p in world.places] == ["hall", "den"]
    assert world.route == ("hall", "den", "hall")
    # The door leaves a gap: a ray through it from the hall centre reaches the den's far wall.
    r = Renderer(world, CameraSpec.panoramic(64, 32))
    dist, _, _ = r.cast(3.0, 2.0, 0.0)
    azimuth = np.pi - 2 * np.pi * 32.5 / 64  # column 32 looks just right of straight ahead
    assert dist[32] == pytest.approx((10 - 0.05 - 3.0) / np.cos(azimuth), rel=1e-9)


def test_toml_world_file_loads(tmp_path: Path) -> None:
    path = tmp_path / "flat.toml"
    path.write_text(
        'name = "t"\n[[places]]\nname = "a"\nrect = [0, 0, 4, 4]\n'
        '[[places]]\nname = "b"\nrect = [4, 0, 8, 4]\n'
        '[[doors]]\nbetween = ["a", "b"]\nat = [4, 2]\n'
    )
    assert [p.name for p in load_world(path).places] == ["a", "b"]


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"doors": [{"between": ["hall", "den"], "at": [3, 2]}]}, "not on an edge shared"),
        ({"doors": [{"between": ["hall", "attic"], "at": [6, 2]}]}, "unknown place"),
        ({"route": ["hall", "garden"]}, "unknown place 'garden'"),
        ({"places": []}, "non-empty 'places'"),
    ],
)
def test_bad_world_files_fail_with_one_line(tmp_path: Path, patch: dict, message: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**SMALL, **patch}))
    with pytest.raises(ParameterError, match=message) as info:
        load_world(path)
    assert "\n" not in str(info.value)


def test_unknown_texture_and_unreadable_files(tmp_path: Path) -> None:
    bad = dict(SMALL)
    bad["places"] = [{**SMALL["places"][0], "floor": "marble"}, SMALL["places"][1]]
    (tmp_path / "tex.json").write_text(json.dumps(bad))
    with pytest.raises(ParameterError, match="unknown texture kind 'marble'"):
        load_world(tmp_path / "tex.json")
    (tmp_path / "junk.json").write_text("{not json")
    with pytest.raises(ParameterError, match="not valid JSON"):
        load_world(tmp_path / "junk.json")
    with pytest.raises(ParameterError, match="no built-in world"):
        get_world(str(tmp_path / "missing.json"))


def _with(change: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    world = copy.deepcopy(SMALL)
    change(world)
    return world


@pytest.mark.parametrize(("change", "problem"), [
    (lambda w: w["places"][0].update(rect="abc"), "'rect' must be \\[x0, y0, x1, y1\\]"),
    (lambda w: w["places"][0].update(rect=["a", 0, 6, 4]), "'rect' must be a finite number"),
    (lambda w: w["places"][1].update(rect=[6, 0, 1e400, 4]), "'rect' must be a finite number"),
    (lambda w: w["places"][0].update(walls={"kind": "bricks", "color": ["x", 0, 0]}), "'color'"),
    (lambda w: w["places"][0].update(walls={"kind": "bricks", "params": {"p": "x"}}),
     "'params' 'p' must be a finite number"),
    (lambda w: w.update(doors=5), "'doors' must be a list"),
    (lambda w: w.update(wall_height=-3), "wall_height must be a finite number > 0"),
    (lambda w: w["doors"][0].update(width=-1), "width must be a finite number > 0"),
    (lambda w: w.update(wall_thickness=20), "wall_thickness 20 m fills the narrowest place"),
])
def test_a_world_file_with_a_wrong_value_is_one_line_naming_it(
    tmp_path: Path, change: Callable[[dict[str, Any]], None], problem: str
) -> None:
    # these were tracebacks (a string where a number goes), or worlds a robot cannot be in (a
    # wall -3 m high, a door -1 m wide that closed the way its truth still went through)
    path = tmp_path / "world.json"
    path.write_text(json.dumps(_with(change)))
    with pytest.raises(ParameterError, match=problem) as error:
        load_world(path)
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def test_a_world_file_that_is_not_text_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "world.json"
    path.write_bytes(b"\xff\xfe\x00{")
    with pytest.raises(ParameterError, match="not UTF-8 text"):
        load_world(path)
