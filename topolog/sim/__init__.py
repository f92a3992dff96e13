"""topolog.sim: a deterministic virtual robot that drives through places and writes recordings.

>>> from topolog.sim import SimConfig, simulate
>>> config = SimConfig(world="office", frames=300, compressed=True)
>>> simulate("office.mcap", config)  # doctest: +SKIP
"""

from __future__ import annotations

from topolog.sim.nuisance import Nuisances
from topolog.sim.render import CameraSpec, Renderer
from topolog.sim.simulate import EQUIRECTANGULAR, SimConfig, SimResult, simulate
from topolog.sim.trajectory import Motion, Trajectory, make_trajectory
from topolog.sim.world import World, get_world, load_world, world_from_dict

__all__ = [
    "EQUIRECTANGULAR",
    "CameraSpec",
    "Motion",
    "Nuisances",
    "Renderer",
    "SimConfig",
    "SimResult",
    "Trajectory",
    "World",
    "get_world",
    "load_world",
    "make_trajectory",
    "simulate",
    "world_from_dict",
]
