"""The committed fixture recordings: ``python -m topolog.sim.fixtures [DIR]`` regenerates them.

Each entry of :data:`FIXTURES` is a file name and the :class:`SimConfig` that makes it; the truth
CSV (and nuisance CSV when there is one) lands beside it. Regeneration is deterministic, so the
committed files can be checked against a fresh run (``tests/sim/test_fixtures.py`` does).
"""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from pathlib import Path

from topolog.sim.nuisance import Nuisances
from topolog.sim.simulate import SimConfig, SimResult, sidecar, simulate
from topolog.sim.trajectory import Motion

log = logging.getLogger(__name__)

#: Where the fixtures live in a checkout.
FIXTURES_DIR = Path(__file__).resolve().parents[2] / "fixtures"

_BRISK = Motion(speed=1.0, turn_rate=1.5, pause_prob=0.3, spin_prob=0.2)
_SHORT_TOUR = ("lab", "corridor", "meeting", "corridor", "lab")

#: File name -> configuration of every generated fixture.
FIXTURES: dict[str, SimConfig] = {
    # The README's main-job fixture: a panoramic office loop that revisits the corridor and the lab.
    "office_pano.mcap": SimConfig(
        world="office",
        rate=3.0,
        camera_model="panoramic",
        width=256,
        height=128,
        compressed=True,
        jpeg_quality=80,
        seed=1,
        motion=_BRISK,
        route=_SHORT_TOUR,
        nuisances=Nuisances(lighting=True, noise=1.5),
    ),
    # RGB-D (Kinect-like, half resolution) with every unreliable-frame nuisance switched on.
    "office_rgbd.mcap": SimConfig(
        world="office",
        frames=120,
        rate=4.0,
        camera_model="rgbd",
        width=160,
        height=120,
        compressed=True,
        jpeg_quality=80,
        seed=2,
        motion=_BRISK,
        nuisances=Nuisances(True, True, True, 3, 3, True, 3.0),
    ),
    "campus_pano.mcap": SimConfig(
        world="campus",
        frames=200,
        rate=2.0,
        camera_model="panoramic",
        width=256,
        height=128,
        compressed=True,
        jpeg_quality=75,
        depth=False,
        seed=3,
        motion=Motion(speed=1.5, turn_rate=1.5, pause_prob=0.2, spin_prob=0.1),
    ),
    "office_ros1.bag": SimConfig(
        world="office",
        frames=60,
        rate=4.0,
        camera_model="panoramic",
        width=256,
        height=128,
        compressed=True,
        jpeg_quality=80,
        format="bag",
        seed=4,
        motion=_BRISK,
    ),
    "office_rosbag2": SimConfig(
        world="office",
        frames=40,
        rate=4.0,
        camera_model="rgbd",
        width=80,
        height=60,
        format="rosbag2",
        seed=5,
        motion=_BRISK,
        nuisances=Nuisances(corrupt=1, dropped=1),
    ),
}


def outputs(name: str, directory: Path) -> list[Path]:
    """Every path the fixture ``name`` occupies in ``directory`` (recording and CSVs)."""
    rec = directory / name
    return [rec, sidecar(rec, ".truth.csv"), sidecar(rec, ".nuisance.csv")]


def generate(directory: Path, names: list[str] | None = None) -> list[SimResult]:
    """(Re)generate fixtures into ``directory``, replacing what is there.

    Parameters
    ----------
    directory : Path
    names : list of str or None
        Keys of :data:`FIXTURES`; None = all.

    Returns
    -------
    list of SimResult
    """
    directory.mkdir(parents=True, exist_ok=True)
    results = []
    for name in names or list(FIXTURES):
        for path in outputs(name, directory):
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        results.append(simulate(directory / name, FIXTURES[name]))
    return results


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: ``python -m topolog.sim.fixtures [DIR] [--only NAME ...]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", nargs="?", type=Path, default=FIXTURES_DIR)
    parser.add_argument("--only", nargs="*", choices=sorted(FIXTURES), default=None)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    generate(args.directory, args.only)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
