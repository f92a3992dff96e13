"""Trajectories: poses stay in the plan, labels follow the route, doors are short, revisits."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.errors import ParameterError
from topolog.sim import Motion, get_world, make_trajectory, world_from_dict


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["office", "campus"]))
def test_a_tour_follows_the_route_with_short_transitions(seed: int, name: str) -> None:
    world = get_world(name)
    motion = Motion(speed=1.0)
    traj = make_trajectory(world, rate=5.0, seed=seed, motion=motion)
    assert np.all(np.diff(traj.log_times) == traj.period_ns)
    assert "outside" not in traj.labels
    runs = [(k, len(list(g))) for k, g in itertools.groupby(traj.labels)]
    places = [k for k, _ in runs if not k.startswith("transition:")]
    # Place runs reproduce the route expanded through doors; every door crossing sits between.
    assert places[0] == world.route[0] and places[-1] == world.route[0]
    assert len(places) > len(set(places))  # revisits
    for (a, _), (t, n), (b, _) in zip(runs, runs[1:], runs[2:], strict=False):
        if t.startswith("transition:"):
            assert t == f"transition:{a}->{b}"
            zone = 1.5 if world.outdoor else 0.5
            assert n <= int(2 * zone / motion.speed * 5.0) + 2  # crossing the zone, no dawdling


def test_frames_option_gives_exactly_that_many_frames() -> None:
    traj = make_trajectory(get_world("office"), frames=777, rate=20.0, seed=3)
    assert len(traj) == 777 and len(traj.labels) == 777
    assert traj.log_times[1] - traj.log_times[0] == 50_000_000


@pytest.mark.parametrize("route", [["lab"], ["lab", "lab"]])
def test_a_route_of_one_place_wanders_in_it(route: list[str]) -> None:
    # (planning this drive looped for ever: the next place of a one-place route is no step)
    world = world_from_dict({"name": "room", "places": [
        {"name": "lab", "rect": [0, 0, 8, 6], "walls": "bricks", "floor": "planks"}],
        "route": route})
    traj = make_trajectory(world, frames=600, rate=10.0, seed=2)
    assert len(traj) == 600 and set(traj.labels) == {"lab"}
    assert np.ptp(traj.x) > 2 and np.ptp(traj.y) > 1  # it goes round the room
    assert len(make_trajectory(world, rate=10.0, seed=2)) > 1  # one pass: a wander


def test_same_seed_same_drive_other_seed_other_drive() -> None:
    world = get_world("office")
    a = make_trajectory(world, frames=200, seed=5)
    b = make_trajectory(world, frames=200, seed=5)
    c = make_trajectory(world, frames=200, seed=6)
    assert np.array_equal(a.x, b.x) and a.labels == b.labels
    assert not np.array_equal(a.x, c.x)


def test_turns_on_the_spot_and_pauses_happen() -> None:
    traj = make_trajectory(
        get_world("office"), rate=10.0, seed=1, motion=Motion(pause_prob=1.0, spin_prob=1.0)
    )
    still = (np.abs(np.diff(traj.x)) < 1e-12) & (np.abs(np.diff(traj.y)) < 1e-12)
    turning = still & (np.abs(np.diff(traj.yaw)) > 1e-6)
    paused = still & (np.abs(np.diff(traj.yaw)) < 1e-12)
    assert turning.sum() > 20 and paused.sum() > 10


def test_closeups_face_a_wall_at_close_range() -> None:
    from topolog.sim import CameraSpec, Renderer

    world = get_world("office")
    traj = make_trajectory(world, rate=10.0, seed=2, motion=Motion(closeup_prob=1.0))
    assert traj.closeup.any()
    r = Renderer(world, CameraSpec.rgbd(64, 48))
    k = int(np.flatnonzero(traj.closeup)[-1])
    _, depth = r.render(float(traj.x[k]), float(traj.y[k]), float(traj.yaw[k]))
    assert depth is not None and np.median(depth) < 0.5


def test_bad_parameters_are_refused() -> None:
    world = get_world("office")
    with pytest.raises(ParameterError, match="frame rate"):
        make_trajectory(world, rate=0.0)
    with pytest.raises(ParameterError, match="no place named"):
        make_trajectory(world, route=("lab", "roof"))
