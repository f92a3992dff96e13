"""Floor plans of rectangular places joined by doors: built-in worlds and JSON/TOML world files.

A world is a set of axis-aligned rectangular *places* (rooms, corridors, outdoor areas). Two places
that share an edge are joined by *doors*: a gap of a given width in that edge (a door as wide as the
edge leaves it fully open, which is how outdoor areas meet). Each place has one texture per wall
side (north, east, south, west), a floor texture and a ceiling texture (``null`` = open sky). Walls
are built inset by half a wall thickness, so the two faces of a shared wall belong to the two rooms
and never coincide (no texture fighting), and the door jambs are short segments across that
thickness.

World file (JSON, or TOML on Python >= 3.11)::

    {"name": "flat", "outdoor": false, "wall_height": 2.6, "ceiling_height": 2.6,
     "places": [{"name": "hall", "rect": [0, 0, 6, 4], "walls": "bricks", "floor": "planks",
                 "ceiling": "tiles"},
                {"name": "den", "rect": [6, 0, 10, 4],
                 "walls": ["shelves", "plain", "windows", "plain"], "floor": "carpet"}],
     "doors": [{"between": ["hall", "den"], "at": [6, 2], "width": 0.9}],
     "route": ["hall", "den", "hall"]}

A texture is a kind name (see :data:`topolog.sim.textures.KINDS`) or a table
``{"kind": "stripes", "color": [0.8, 0.3, 0.2], "scale": 0.025, "params": {"period": 16}}``.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from topolog.errors import ParameterError
from topolog.sim.textures import KINDS, TextureSpec

log = logging.getLogger(__name__)

#: Wall sides in the order of a place's ``walls`` list.
SIDES = ("north", "east", "south", "west")

#: Default colours per kind, so a world file may just name a kind.
_DEFAULT_COLORS: dict[str, tuple[float, float, float]] = {
    "stripes": (0.75, 0.7, 0.6),
    "bricks": (0.72, 0.38, 0.28),
    "tiles": (0.85, 0.85, 0.82),
    "panels": (0.8, 0.72, 0.55),
    "plain": (0.88, 0.86, 0.8),
    "windows": (0.7, 0.75, 0.8),
    "shelves": (0.7, 0.55, 0.4),
    "furniture": (0.8, 0.8, 0.78),
    "vegetation": (0.25, 0.5, 0.2),
    "facade": (0.75, 0.7, 0.62),
    "planks": (0.65, 0.45, 0.28),
    "carpet": (0.35, 0.4, 0.55),
    "concrete": (0.6, 0.6, 0.6),
    "sky": (0.55, 0.7, 0.95),
}


@dataclass(frozen=True)
class Place:
    """One rectangular place.

    Attributes
    ----------
    name : str
    rect : tuple of 4 float
        ``(x0, y0, x1, y1)`` in metres, ``x0 < x1``, ``y0 < y1``; north is +y, east is +x.
    walls : tuple of 4 TextureSpec or None
        North, east, south, west wall textures; None = no wall on that side (open outdoor edge).
    floor : TextureSpec
    ceiling : TextureSpec or None
        None = open sky.
    wall_height : float
        Height of this place's walls in metres.
    """

    name: str
    rect: tuple[float, float, float, float]
    walls: tuple[TextureSpec | None, TextureSpec | None, TextureSpec | None, TextureSpec | None]
    floor: TextureSpec
    ceiling: TextureSpec | None
    wall_height: float

    @property
    def center(self) -> tuple[float, float]:
        """``(x, y)`` centre of :attr:`rect`, metres."""
        x0, y0, x1, y1 = self.rect
        return (0.5 * (x0 + x1), 0.5 * (y0 + y1))

    def contains(self, x: float, y: float) -> bool:
        """Return whether the point ``(x, y)``, in metres, lies in the place (edges included).

        Parameters
        ----------
        x, y : float
            World coordinates in metres.

        Returns
        -------
        bool
        """
        x0, y0, x1, y1 = self.rect
        return x0 <= x <= x1 and y0 <= y <= y1


@dataclass(frozen=True)
class Door:
    """A gap joining two places, centred at ``at`` on their shared edge.

    Attributes
    ----------
    a, b : str
        The two place names.
    at : tuple of 2 float
        Centre of the gap on the shared edge, metres.
    width : float
        Gap width in metres.
    normal : tuple of 2 float
        Unit vector across the door, pointing from ``a`` into ``b``.
    """

    a: str
    b: str
    at: tuple[float, float]
    width: float
    normal: tuple[float, float]


@dataclass(frozen=True)
class Wall:
    """A vertical wall segment as the renderer sees it.

    Attributes
    ----------
    p0, p1 : tuple of 2 float
        End points in metres.
    texture : TextureSpec
    height : float
    place : str
        Name of the place whose face this is (jambs belong to the door's first place).
    """

    p0: tuple[float, float]
    p1: tuple[float, float]
    texture: TextureSpec
    height: float
    place: str


@dataclass(frozen=True)
class World:
    """A floor plan ready to render.

    Attributes
    ----------
    name : str
    places : tuple of Place
    doors : tuple of Door
    outdoor : bool
        True adds a distant tree line around the plan and an open sky.
    ceiling_height : float
        Height of every ceiling, metres (one plane, so the renderer's ceiling lookup is one per
        pixel).
    camera_height : float
        Height of the camera above the floor, metres.
    route : tuple of str
        Default order of places the robot visits (consecutive places need not be adjacent: the path
        goes through the door graph).
    wall_thickness : float
    """

    name: str
    places: tuple[Place, ...]
    doors: tuple[Door, ...]
    outdoor: bool = False
    ceiling_height: float = 2.7
    camera_height: float = 1.0
    route: tuple[str, ...] = ()
    wall_thickness: float = 0.1
    walls: tuple[Wall, ...] = field(default=(), compare=False)

    def place(self, name: str) -> Place:
        """Return the place named ``name``.

        Parameters
        ----------
        name : str
            A place name.

        Returns
        -------
        Place

        Raises
        ------
        ParameterError
            For a name no place of this world has; the message names the world.
        """
        for p in self.places:
            if p.name == name:
                return p
        raise ParameterError(f"world {self.name!r}: no place named {name!r}")

    def place_at(self, x: float, y: float) -> str | None:
        """Name of the place containing ``(x, y)`` (first in file order on a shared edge)."""
        for p in self.places:
            if p.contains(x, y):
                return p.name
        return None

    def bounds(self, margin: float = 1.0) -> tuple[float, float, float, float]:
        """Return the bounding box of all walls, grown by ``margin``.

        Parameters
        ----------
        margin : float
            Metres added on every side.

        Returns
        -------
        tuple of 4 float
            ``(x0, y0, x1, y1)`` in metres.
        """
        xs = [c for w in self.walls for c in (w.p0[0], w.p1[0])]
        ys = [c for w in self.walls for c in (w.p0[1], w.p1[1])]
        return (min(xs) - margin, min(ys) - margin, max(xs) + margin, max(ys) + margin)


# ------------------------------------------------------------------------------------ construction
def _number(value: Any, where: str, what: str, *, low: float = -math.inf,
            above: float | None = None) -> float:
    """Return ``value`` as a finite float of at least ``low`` (above ``above``), else say so."""
    try:
        number = float(value) if not isinstance(value, bool) else math.nan
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or number < low or (above is not None and number <= above):
        bound = f" > {above:g}" if above is not None else (f" >= {low:g}" if low > -math.inf
                                                           else "")
        raise ParameterError(f"{where}: {what} must be a finite number{bound}, got {value!r}")
    return number


def _texture(value: Any, where: str) -> TextureSpec:
    if isinstance(value, TextureSpec):
        return value
    if isinstance(value, str):
        value = {"kind": value}
    if not isinstance(value, dict) or "kind" not in value:
        raise ParameterError(f"{where}: a texture is a kind name or a table with 'kind'")
    kind = str(value["kind"])
    if kind not in KINDS:
        raise ParameterError(
            f"{where}: unknown texture kind {kind!r}; use one of {', '.join(KINDS)}"
        )
    color = value.get("color", _DEFAULT_COLORS[kind])
    if not (isinstance(color, list | tuple) and len(color) == 3):
        raise ParameterError(f"{where}: 'color' must be three numbers in [0, 1]")
    params = value.get("params", {})
    if not isinstance(params, dict):
        raise ParameterError(f"{where}: 'params' must be a table of numbers")
    scale = _number(value.get("scale", 0.025), where, "'scale'")
    if not 0.001 <= scale <= 1.0:
        raise ParameterError(f"{where}: 'scale' must be between 0.001 and 1 metre per texel")
    rgb = tuple(_number(c, where, "'color'", low=0.0) for c in color)
    return TextureSpec(
        kind=kind,
        color=(rgb[0], rgb[1], rgb[2]),
        scale=scale,
        params={str(k): _number(v, where, f"'params' {k!r}") for k, v in params.items()},
    )


def _edge_of(place: Place, at: tuple[float, float], tol: float = 1e-6) -> int | None:
    """Index into :data:`SIDES` of the edge of ``place`` that contains ``at``."""
    x0, y0, x1, y1 = place.rect
    x, y = at
    if abs(y - y1) < tol and x0 - tol <= x <= x1 + tol:
        return 0
    if abs(x - x1) < tol and y0 - tol <= y <= y1 + tol:
        return 1
    if abs(y - y0) < tol and x0 - tol <= x <= x1 + tol:
        return 2
    if abs(x - x0) < tol and y0 - tol <= y <= y1 + tol:
        return 3
    return None


_OUTWARD = ((0.0, 1.0), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0))


def _build_walls(
    places: tuple[Place, ...], doors: tuple[Door, ...], thickness: float, outdoor: bool
) -> tuple[Wall, ...]:
    half = thickness / 2
    walls: list[Wall] = []
    for p in places:
        x0, y0, x1, y1 = p.rect
        x0, y0, x1, y1 = x0 + half, y0 + half, x1 - half, y1 - half
        # Edge k runs along a fixed line; the parameter is x (north/south) or y (east/west).
        edges = (
            ((x0, y1), (x1, y1)),
            ((x1, y1), (x1, y0)),
            ((x1, y0), (x0, y0)),
            ((x0, y0), (x0, y1)),
        )
        for k, ((ax, ay), (bx, by)) in enumerate(edges):
            tex = p.walls[k]
            if tex is None:
                continue
            horizontal = k in (0, 2)
            lo, hi = (min(ax, bx), max(ax, bx)) if horizontal else (min(ay, by), max(ay, by))
            gaps = []
            for d in doors:
                if p.name not in (d.a, d.b) or _edge_of(p, d.at) != k:
                    continue
                c = d.at[0] if horizontal else d.at[1]
                gaps.append((c - d.width / 2, c + d.width / 2))
            pieces = [(lo, hi)]
            for g0, g1 in sorted(gaps):
                nxt = []
                for s0, s1 in pieces:
                    if g1 <= s0 or g0 >= s1:
                        nxt.append((s0, s1))
                        continue
                    if g0 > s0:
                        nxt.append((s0, g0))
                    if g1 < s1:
                        nxt.append((g1, s1))
                pieces = nxt
            fixed = ay if horizontal else ax
            for s0, s1 in pieces:
                if s1 - s0 < 1e-3:
                    continue
                if horizontal:
                    q0, q1 = (s0, fixed), (s1, fixed)
                else:
                    q0, q1 = (fixed, s0), (fixed, s1)
                walls.append(Wall(q0, q1, tex, p.wall_height, p.name))
    # Jambs: the short faces across the wall thickness at both sides of each door.
    by_name = {p.name: p for p in places}
    for d in doors:
        pa, pb = by_name[d.a], by_name[d.b]
        ka, kb = _edge_of(pa, d.at), _edge_of(pb, d.at)
        # Open outdoor edges have no wall thickness to show.
        if ka is None or kb is None or pa.walls[ka] is None or pb.walls[kb] is None:
            continue
        nx, ny = d.normal
        tx, ty = -ny, nx
        tex = TextureSpec("plain", (0.35, 0.25, 0.18), 0.025)
        for side in (-1.0, 1.0):
            cx = d.at[0] + side * tx * d.width / 2
            cy = d.at[1] + side * ty * d.width / 2
            walls.append(
                Wall(
                    (cx - nx * half, cy - ny * half),
                    (cx + nx * half, cy + ny * half),
                    tex,
                    min(pa.wall_height, pb.wall_height),
                    d.a,
                )
            )
    # Outdoors, and wherever a side is left open, a distant tree line closes the plan so that every
    # ray hits something and every floor point seen lies on the world map.
    if outdoor or any(w is None for p in places for w in p.walls):
        xs = [c for p in places for c in (p.rect[0], p.rect[2])]
        ys = [c for p in places for c in (p.rect[1], p.rect[3])]
        m = 15.0
        bx0, by0, bx1, by1 = min(xs) - m, min(ys) - m, max(xs) + m, max(ys) + m
        trees = TextureSpec("vegetation", (0.2, 0.4, 0.18), 0.08)
        corners = ((bx0, by1), (bx1, by1), (bx1, by0), (bx0, by0))
        for i in range(4):
            walls.append(Wall(corners[i], corners[(i + 1) % 4], trees, 9.0, "horizon"))
    return tuple(walls)


def _edge_length(place: Place, at: tuple[float, float]) -> float:
    k = _edge_of(place, at)
    x0, y0, x1, y1 = place.rect
    return (x1 - x0) if k in (0, 2) else (y1 - y0)


def world_from_dict(data: dict[str, Any], source: str = "world") -> World:
    """Build a :class:`World` from the table described in the module docstring.

    Parameters
    ----------
    data : dict
        Parsed JSON/TOML.
    source : str
        Name used in error messages (the file path).

    Returns
    -------
    World
    """
    if not isinstance(data, dict) or not isinstance(data.get("places"), list) or not data["places"]:
        raise ParameterError(f"{source}: a world needs a non-empty 'places' list")
    outdoor = bool(data.get("outdoor", False))
    wall_height = _number(data.get("wall_height", 12.0 if outdoor else 2.7), source,
                          "wall_height", above=0)
    ceiling_height = _number(data.get("ceiling_height", 4.0 if outdoor else wall_height), source,
                             "ceiling_height", above=0)
    camera_height = _number(data.get("camera_height", 1.0), source, "camera_height")
    if not 0.1 <= camera_height < ceiling_height:
        raise ParameterError(f"{source}: camera_height must be above 0.1 m and below the ceiling")
    places: list[Place] = []
    for i, raw in enumerate(data["places"]):
        where = f"{source}: places[{i}]"
        if not isinstance(raw, dict) or "name" not in raw or "rect" not in raw:
            raise ParameterError(f"{where}: a place needs 'name' and 'rect'")
        if not isinstance(raw["rect"], list | tuple):
            raise ParameterError(f"{where}: 'rect' must be [x0, y0, x1, y1], got {raw['rect']!r}")
        rect = tuple(_number(v, where, "'rect'") for v in raw["rect"])
        if len(rect) != 4 or not (rect[0] < rect[2] and rect[1] < rect[3]):
            raise ParameterError(f"{where}: 'rect' must be [x0, y0, x1, y1] with x0 < x1, y0 < y1")
        walls_raw = raw.get("walls", "plain")
        if not isinstance(walls_raw, list):
            walls_raw = [walls_raw] * 4
        if len(walls_raw) != 4:
            raise ParameterError(f"{where}: 'walls' is one texture or a list of 4 (N, E, S, W)")
        walls = tuple(None if w is None else _texture(w, where) for w in walls_raw)
        ceiling_raw = raw.get("ceiling", None if outdoor else "plain")
        places.append(
            Place(
                name=str(raw["name"]),
                rect=(rect[0], rect[1], rect[2], rect[3]),
                walls=(walls[0], walls[1], walls[2], walls[3]),
                floor=_texture(raw.get("floor", "concrete"), where),
                ceiling=None if ceiling_raw is None else _texture(ceiling_raw, where),
                wall_height=_number(raw.get("wall_height", wall_height), where, "wall_height",
                                    above=0),
            )
        )
    names = [p.name for p in places]
    if len(set(names)) != len(names):
        raise ParameterError(f"{source}: place names must be unique")
    by_name = {p.name: p for p in places}
    doors: list[Door] = []
    if not isinstance(data.get("doors", []), list):
        raise ParameterError(f"{source}: 'doors' must be a list of doors")
    for i, raw in enumerate(data.get("doors", [])):
        where = f"{source}: doors[{i}]"
        try:
            a, b = (str(v) for v in raw["between"])
            at = (float(raw["at"][0]), float(raw["at"][1]))
        except (KeyError, TypeError, ValueError, IndexError):
            raise ParameterError(
                f"{where}: a door needs 'between': [a, b] and 'at': [x, y]"
            ) from None
        if a not in by_name or b not in by_name:
            raise ParameterError(f"{where}: unknown place in {[a, b]}")
        ka, kb = _edge_of(by_name[a], at), _edge_of(by_name[b], at)
        if ka is None or kb is None or (ka + 2) % 4 != kb:
            raise ParameterError(f"{where}: {at} is not on an edge shared by {a!r} and {b!r}")
        width = _number(raw.get("width", 1.0), where, "width", above=0)
        width = min(width, _edge_length(by_name[a], at), _edge_length(by_name[b], at))
        doors.append(Door(a, b, at, width, _OUTWARD[ka]))
    route = tuple(str(r) for r in data.get("route", names))
    for r in route:
        if r not in by_name:
            raise ParameterError(f"{source}: route names unknown place {r!r}")
    thickness = _number(data.get("wall_thickness", 0.1), source, "wall_thickness", above=0)
    narrowest = min(min(p.rect[2] - p.rect[0], p.rect[3] - p.rect[1]) for p in places)
    if thickness >= narrowest / 2:
        raise ParameterError(f"{source}: wall_thickness {thickness:g} m fills the narrowest place "
                             f"({narrowest:g} m across)")
    ptuple, dtuple = tuple(places), tuple(doors)
    return World(
        name=str(data.get("name", Path(source).stem)),
        places=ptuple,
        doors=dtuple,
        outdoor=outdoor,
        ceiling_height=ceiling_height,
        camera_height=camera_height,
        route=route,
        wall_thickness=thickness,
        walls=_build_walls(ptuple, dtuple, thickness, outdoor),
    )


def load_world(path: str | Path) -> World:
    """Read a world from a ``.json`` or ``.toml`` file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    World
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as error:
        raise ParameterError(f"cannot read world file: {error.strerror}", path=str(path)) from None
    except UnicodeDecodeError:
        raise ParameterError("cannot read world file: not UTF-8 text (JSON or TOML)",
                             path=str(path)) from None
    if path.suffix.lower() == ".toml":
        from topolog.compat import tomllib

        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise ParameterError(f"not valid TOML: {error}", path=str(path)) from None
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise ParameterError(f"not valid JSON: {error}", path=str(path)) from None
    return world_from_dict(data, source=str(path))


# ------------------------------------------------------------------------------------ built-ins
def _c(kind: str, color: tuple[float, float, float], **params: float) -> dict[str, Any]:
    return {"kind": kind, "color": list(color), "params": params}


OFFICE: dict[str, Any] = {
    "name": "office",
    "wall_height": 2.7,
    "places": [
        {
            "name": "lab",
            "rect": [0, 0, 7, 6],
            "walls": [
                _c("shelves", (0.75, 0.6, 0.45)),
                _c("furniture", (0.85, 0.85, 0.8)),
                _c("windows", (0.75, 0.78, 0.82)),
                _c("shelves", (0.7, 0.55, 0.45)),
            ],
            "floor": _c("tiles", (0.7, 0.72, 0.7), size=16, checker=0.2),
            "ceiling": _c("tiles", (0.9, 0.9, 0.9), size=24),
        },
        {
            "name": "corridor",
            "rect": [7, 2, 23, 4.2],
            "walls": [
                _c("stripes", (0.6, 0.65, 0.8), period=32, angle=0, contrast=0.25),
                _c("plain", (0.85, 0.85, 0.8)),
                _c("stripes", (0.6, 0.65, 0.8), period=32, angle=0, contrast=0.25),
                _c("plain", (0.85, 0.85, 0.8)),
            ],
            "floor": _c("carpet", (0.35, 0.35, 0.45)),
            "ceiling": _c("panels", (0.9, 0.9, 0.88), width=32, height=128),
        },
        {
            "name": "kitchen",
            "rect": [23, 0, 29, 6],
            "walls": [
                _c("tiles", (0.9, 0.9, 0.92), size=8),
                _c("windows", (0.8, 0.8, 0.75)),
                _c("tiles", (0.85, 0.9, 0.85), size=8),
                _c("furniture", (0.9, 0.85, 0.75)),
            ],
            "floor": _c("tiles", (0.55, 0.35, 0.3), size=24, checker=0.35),
            "ceiling": _c("plain", (0.92, 0.92, 0.9)),
        },
        {
            "name": "meeting",
            "rect": [10, 4.2, 17, 10],
            "walls": [
                _c("panels", (0.75, 0.6, 0.4), width=64, height=96),
                _c("stripes", (0.7, 0.5, 0.4), period=8, angle=90, contrast=0.3),
                _c("panels", (0.75, 0.6, 0.4), width=64, height=96),
                _c("windows", (0.7, 0.75, 0.8), width=64, height=72, gap=8),
            ],
            "floor": _c("planks", (0.65, 0.45, 0.28), width=8),
            "ceiling": _c("panels", (0.85, 0.8, 0.7), width=64, height=64),
        },
        {
            "name": "storage",
            "rect": [14, -4, 21, 2],
            "walls": [_c("bricks", (0.7, 0.35, 0.25), height=8, width=32)] * 4,
            "floor": _c("concrete", (0.55, 0.55, 0.55)),
            "ceiling": _c("stripes", (0.6, 0.6, 0.6), period=16, angle=0, contrast=0.4),
        },
    ],
    "doors": [
        {"between": ["lab", "corridor"], "at": [7, 3.1], "width": 1.0},
        {"between": ["corridor", "kitchen"], "at": [23, 3.1], "width": 1.0},
        {"between": ["corridor", "meeting"], "at": [13.5, 4.2], "width": 1.0},
        {"between": ["corridor", "storage"], "at": [17.5, 2], "width": 1.0},
    ],
    "route": [
        "lab",
        "corridor",
        "meeting",
        "corridor",
        "kitchen",
        "corridor",
        "storage",
        "corridor",
        "lab",
    ],
}

CAMPUS: dict[str, Any] = {
    "name": "campus",
    "outdoor": True,
    "wall_height": 12.0,
    "ceiling_height": 4.0,
    "places": [
        {
            "name": "plaza",
            "rect": [0, 0, 30, 24],
            "walls": [
                _c("facade", (0.8, 0.72, 0.6), width=32, height=32),
                None,
                _c("facade", (0.6, 0.6, 0.65), width=16, height=24),
                None,
            ],
            "floor": _c("tiles", (0.7, 0.65, 0.6), size=32),
            "ceiling": None,
        },
        {
            "name": "street",
            "rect": [30, 8, 60, 16],
            "walls": [
                _c("bricks", (0.65, 0.35, 0.28), height=6, width=24),
                None,
                _c("facade", (0.75, 0.75, 0.8), width=24, height=40),
                None,
            ],
            "floor": _c("concrete", (0.35, 0.35, 0.37)),
            "ceiling": None,
        },
        {
            "name": "underpass",
            "rect": [60, 9, 72, 15],
            "wall_height": 4.0,
            "walls": [
                _c("concrete", (0.6, 0.6, 0.58)),
                None,
                _c("concrete", (0.6, 0.6, 0.58)),
                None,
            ],
            "floor": _c("concrete", (0.4, 0.4, 0.4)),
            "ceiling": _c("stripes", (0.5, 0.5, 0.5), period=16, angle=90, contrast=0.4),
        },
        {
            "name": "park",
            "rect": [72, 0, 100, 26],
            "wall_height": 2.5,
            "walls": [_c("vegetation", (0.25, 0.5, 0.2))] * 4,
            "floor": _c("vegetation", (0.3, 0.55, 0.25)),
            "ceiling": None,
        },
    ],
    "doors": [
        {"between": ["plaza", "street"], "at": [30, 12], "width": 8},
        {"between": ["street", "underpass"], "at": [60, 12], "width": 6},
        {"between": ["underpass", "park"], "at": [72, 12], "width": 6},
    ],
    "route": ["plaza", "street", "underpass", "park", "underpass", "street", "plaza"],
}

BUILTIN_WORLDS: dict[str, dict[str, Any]] = {"office": OFFICE, "campus": CAMPUS}


def get_world(name_or_path: str | Path) -> World:
    """Return a built-in world by name, or read a world file.

    Parameters
    ----------
    name_or_path : str or Path
        A key of :data:`BUILTIN_WORLDS` (``office``, ``campus``), else a ``.json`` or ``.toml``
        world file (see :func:`load_world`).

    Returns
    -------
    World

    Raises
    ------
    ParameterError
        When ``name_or_path`` is neither a built-in world nor an existing file.
    """
    key = str(name_or_path)
    if key in BUILTIN_WORLDS:
        return world_from_dict(BUILTIN_WORLDS[key], source=key)
    path = Path(key)
    if not path.exists():
        raise ParameterError(
            f"no built-in world or world file {key!r}; "
            f"use {', '.join(BUILTIN_WORLDS)} or a .json file"
        )
    return load_world(path)
