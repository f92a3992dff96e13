"""A robot drive through a world, with its per-frame truth.

The drive is made of straight legs, turns on the spot, pauses and revisits. The robot visits the
world's route (consecutive places joined through the door graph), wandering to one or two random
points in each place, and crosses every door straight along its normal. Every visit of a place draws
new random points, so a revisit sees the same surfaces from a slightly different pose. Frames are
sampled at a fixed rate on integer-nanosecond log times; each frame gets the name of the place the
robot is in, or ``transition:<from>-><to>`` while it is within ``door_zone`` metres of a door line
it crosses.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from topolog.errors import ParameterError
from topolog.sim.world import Door, World

#: Log time of the first frame: 2023-11-14T22:13:20Z, a fixed epoch so files never depend on the
#: clock.
START_NS = 1_700_000_000_000_000_000


@dataclass(frozen=True)
class Motion:
    """How the robot drives.

    Attributes
    ----------
    speed : float
        Forward speed, m/s.
    turn_rate : float
        Rotation speed of turns on the spot, rad/s.
    pause_prob : float
        Probability of a pause (1-3 s) at a wander point.
    spin_prob : float
        Probability of a full turn on the spot at a wander point.
    closeup_prob : float
        Probability of driving up to a wall and facing it at close range (a nuisance for reliability
        checks) at a wander point.
    """

    speed: float = 0.6
    turn_rate: float = 1.2
    pause_prob: float = 0.35
    spin_prob: float = 0.25
    closeup_prob: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    """Sampled poses and truth, one row per frame.

    Attributes
    ----------
    log_times : (N,) int64
        Nanoseconds.
    x, y, yaw : (N,) float64
        Metres, metres, radians (unwrapped).
    omega : (N,) float64
        Yaw rate, rad/s (drives the motion-blur nuisance).
    labels : tuple of str
        Place name or ``transition:<from>-><to>`` per frame.
    closeup : (N,) bool
        Frames where the robot faces a wall at close range.
    period_ns : int
    """

    log_times: np.ndarray
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    omega: np.ndarray
    labels: tuple[str, ...]
    closeup: np.ndarray
    period_ns: int = field(default=100_000_000)

    def __len__(self) -> int:
        return len(self.log_times)


def _door_between(world: World, a: str, b: str) -> Door:
    for d in world.doors:
        if (d.a, d.b) in ((a, b), (b, a)):
            return d
    raise ParameterError(f"world {world.name!r}: no door between {a!r} and {b!r}")


def _path(world: World, a: str, b: str) -> list[str]:
    """Places from ``a`` to ``b`` (both included) through the door graph, shortest first."""
    if a == b:
        return [a]
    nbrs: dict[str, list[str]] = {p.name: [] for p in world.places}
    for d in world.doors:
        nbrs[d.a].append(d.b)
        nbrs[d.b].append(d.a)
    prev: dict[str, str | None] = {a: None}
    queue = deque([a])
    while queue:
        cur = queue.popleft()
        if cur == b:
            break
        for n in nbrs[cur]:
            if n not in prev:
                prev[n] = cur
                queue.append(n)
    if b not in prev:
        raise ParameterError(f"world {world.name!r}: no way through doors from {a!r} to {b!r}")
    out = [b]
    while out[-1] != a:
        step = prev[out[-1]]
        assert step is not None
        out.append(step)
    return out[::-1]


def _visits(world: World, route: tuple[str, ...]) -> Iterator[str]:
    """Yield the places visited along ``route``, through the door graph, for ever.

    Parameters
    ----------
    world : World
        The world whose doors join the places.
    route : tuple of str
        Place names; consecutive ones need not share a door (the shortest way between them is
        taken), and after the last the drive goes on to the first and starts over.

    Yields
    ------
    str
        The name of each place entered, starting with ``route[0]``; on a route of one place,
        that place again and again (the robot stays in it).

    Raises
    ------
    ParameterError
        For an empty route or places with no way through doors between them.
    """
    if not route:
        raise ParameterError(f"world {world.name!r}: empty route")
    current = route[0]
    yield current
    while True:
        moved = False
        for target in route[1:] + route[:1]:
            for step in _path(world, current, target)[1:]:
                yield step
                current, moved = step, True
        if not moved:  # a route of one place: the robot stays and wanders in it
            yield current


class _Planner:
    """Builds the piecewise-linear timeline ``(t, x, y, yaw, closeup)`` of key poses."""

    def __init__(self, x: float, y: float, yaw: float, motion: Motion) -> None:
        self.keys: list[tuple[float, float, float, float, bool]] = [(0.0, x, y, yaw, False)]
        self.motion = motion

    @property
    def t(self) -> float:
        return self.keys[-1][0]

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.keys[-1][1:4]

    def turn_to(self, yaw: float, closeup: bool = False) -> None:
        x, y, cur = self.pose
        # Shortest way round; the stored yaw stays unwrapped so interpolation never jumps.
        delta = (yaw - cur + math.pi) % (2 * math.pi) - math.pi
        if abs(delta) > 1e-3:
            self.keys.append(
                (self.t + abs(delta) / self.motion.turn_rate, x, y, cur + delta, closeup)
            )

    def spin(self) -> None:
        x, y, cur = self.pose
        self.keys.append(
            (self.t + 2 * math.pi / self.motion.turn_rate, x, y, cur + 2 * math.pi, False)
        )

    def wait(self, seconds: float, closeup: bool = False) -> None:
        x, y, cur = self.pose
        self.keys.append((self.t + seconds, x, y, cur, closeup))

    def drive(self, x1: float, y1: float, *, reverse: bool = False, closeup: bool = False) -> None:
        x, y, _ = self.pose
        dist = math.hypot(x1 - x, y1 - y)
        if dist < 1e-6:
            return
        heading = math.atan2(y1 - y, x1 - x) + (math.pi if reverse else 0.0)
        self.turn_to(heading, closeup)
        yaw = self.pose[2]
        self.keys.append((self.t + dist / self.motion.speed, x1, y1, yaw, closeup))


def _interior(world: World, name: str, rng: np.random.Generator) -> tuple[float, float]:
    x0, y0, x1, y1 = world.place(name).rect
    mx = min(1.0 if not world.outdoor else 3.0, 0.3 * (x1 - x0))
    my = min(1.0 if not world.outdoor else 3.0, 0.3 * (y1 - y0))
    return float(rng.uniform(x0 + mx, x1 - mx)), float(rng.uniform(y0 + my, y1 - my))


def _closeup(plan: _Planner, world: World, name: str, rng: np.random.Generator) -> None:
    """Drive to 0.3 m from a wall of the place, face it for 2 s, back off."""
    x, y, _ = plan.pose
    x0, y0, x1, y1 = world.place(name).rect
    half = world.wall_thickness / 2
    side = int(rng.integers(4))
    gap = 0.3 + half
    target = [(x, y1 - gap), (x1 - gap, y), (x, y0 + gap), (x0 + gap, y)][side]
    facing = [math.pi / 2, 0.0, -math.pi / 2, math.pi][side]
    plan.drive(*target)
    plan.turn_to(facing, closeup=True)
    plan.wait(2.0, closeup=True)
    plan.drive(x, y, reverse=True)


def make_trajectory(
    world: World,
    *,
    frames: int | None = None,
    rate: float = 10.0,
    motion: Motion | None = None,
    route: tuple[str, ...] | None = None,
    seed: int = 0,
    door_zone: float | None = None,
) -> Trajectory:
    """Plan a drive and sample it at ``rate``.

    Parameters
    ----------
    world : World
    frames : int or None
        Number of frames; None = one pass over the route (ending where it started).
    rate : float
        Frame rate, Hz.
    motion : Motion or None
        Driving parameters (defaults of :class:`Motion`).
    route : tuple of str or None
        Places to visit; None = the world's route.
    seed : int
    door_zone : float or None
        Half-depth of the transition zone around a door line, metres; None = 0.5 indoors, 1.5
        outdoors.

    Returns
    -------
    Trajectory
    """
    if not 0.1 <= rate <= 1000:
        raise ParameterError(f"frame rate {rate} Hz is outside 0.1..1000")
    if frames is not None and not 1 <= frames <= 10_000_000:
        raise ParameterError(f"frame count {frames} is outside 1..10000000")
    motion = motion or Motion()
    route = tuple(route) if route else world.route
    for name in route:
        world.place(name)  # an unknown name fails here, with the world's name in the message
    zone = door_zone if door_zone is not None else (1.5 if world.outdoor else 0.5)
    rng = np.random.default_rng(seed)
    period_ns = int(round(1e9 / rate))
    visits = _visits(world, route)
    current = next(visits)
    start = _interior(world, current, rng)
    plan = _Planner(*start, float(rng.uniform(-math.pi, math.pi)), motion)
    # Budget: one pass over the route when frames is None, otherwise until the duration is covered.
    needed = None if frames is None else (frames - 1) * period_ns / 1e9
    passes = _pass_length(world, route)
    steps = 0
    while True:
        for _ in range(int(rng.integers(1, 3))):
            plan.drive(*_interior(world, current, rng))
            roll = rng.random(3)
            if roll[0] < motion.pause_prob:
                plan.wait(float(rng.uniform(1.0, 3.0)))
            if roll[1] < motion.spin_prob:
                plan.spin()
            if roll[2] < motion.closeup_prob:
                _closeup(plan, world, current, rng)
        steps += 1
        if (plan.t >= needed) if needed is not None else (steps >= passes):
            break
        nxt = next(visits)
        if nxt == current:  # one place: wander on (no door to cross)
            continue
        door = _door_between(world, current, nxt)
        n = np.array(door.normal) * (1.0 if door.a == current else -1.0)
        at = np.array(door.at)
        plan.drive(*(at - n * (zone + 0.3)))
        plan.drive(*(at + n * (zone + 0.3)))
        current = nxt
    return _sample(world, plan, frames, period_ns, zone)


def _pass_length(world: World, route: tuple[str, ...]) -> int:
    """Count the place visits in one pass over ``route``, from its first place to its last.

    Parameters
    ----------
    world : World
        The world whose doors join the places.
    route : tuple of str
        Place names (a world's route usually ends where it started).

    Returns
    -------
    int
        The route's places plus those crossed on the way between them.
    """
    count = 1
    cur = route[0]
    for target in route[1:]:
        count += len(_path(world, cur, target)) - 1
        cur = target
    return count


def _sample(
    world: World, plan: _Planner, frames: int | None, period_ns: int, zone: float
) -> Trajectory:
    keys = np.array([k[:4] for k in plan.keys], dtype=np.float64)
    close_keys = np.array([k[4] for k in plan.keys], dtype=bool)
    total = keys[-1, 0]
    n = frames if frames is not None else int(total * 1e9 // period_ns) + 1
    ticks = np.arange(n, dtype=np.int64) * period_ns
    t = ticks / 1e9
    x = np.interp(t, keys[:, 0], keys[:, 1])
    y = np.interp(t, keys[:, 0], keys[:, 2])
    yaw = np.interp(t, keys[:, 0], keys[:, 3])
    omega = np.gradient(yaw, t) if n > 1 else np.zeros(n)
    # A frame belongs to a close-up when the key segment it lies in ends in a close-up key.
    seg = np.clip(np.searchsorted(keys[:, 0], t, side="right"), 1, len(keys) - 1)
    closeup = close_keys[seg] & (t <= total)
    labels = _labels(world, x, y, zone)
    return Trajectory(START_NS + ticks, x, y, yaw, omega, labels, closeup, period_ns)


def _labels(world: World, x: np.ndarray, y: np.ndarray, zone: float) -> tuple[str, ...]:
    places = [world.place_at(float(a), float(b)) or "outside" for a, b in zip(x, y, strict=True)]
    labels = list(places)
    for d in world.doors:
        nx, ny = d.normal
        s = (x - d.at[0]) * nx + (y - d.at[1]) * ny
        along = -(x - d.at[0]) * ny + (y - d.at[1]) * nx
        inside = (np.abs(s) < zone) & (np.abs(along) <= d.width / 2 + 0.5)
        idx = np.flatnonzero(inside)
        if len(idx) == 0:
            continue
        runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
        for run in runs:
            first, last = int(run[0]), int(run[-1])
            if (s[first] < 0) == (s[last] < 0):
                continue  # entered the zone and turned back: no crossing
            src, dst = (d.a, d.b) if s[first] < 0 else (d.b, d.a)
            for i in run:
                labels[int(i)] = f"transition:{src}->{dst}"
    return tuple(labels)
