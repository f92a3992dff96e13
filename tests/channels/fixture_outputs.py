"""Every bundled fixture annotated once per test session (MCAP, bag- and rosbag2-converted, RGB-D).

Import the ``fixture_output`` fixture into a test module to use it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from topolog.annotate.job import annotate_log

FIXTURES = Path(__file__).resolve().parents[2] / "fixtures"
#: fixture -> name of its annotated output (bags are converted: ``<name>.topolog.mcap``)
OUTPUTS = {
    "office_pano.mcap": "office_pano.mcap",
    "office_rgbd.mcap": "office_rgbd.mcap",
    "campus_pano.mcap": "campus_pano.mcap",
    "office_ros1.bag": "office_ros1.topolog.mcap",
    "office_rosbag2": "office_rosbag2.topolog.mcap",
}


def annotate_fixtures(out_dir: Path, names: list[str] | None = None) -> dict[str, Path]:
    """Annotate fixtures (default: all of :data:`OUTPUTS`) into ``out_dir``; name -> output."""
    out_dir.mkdir(parents=True, exist_ok=True)
    done = {}
    for name in names or list(OUTPUTS):
        out = out_dir / OUTPUTS[name]
        annotate_log(FIXTURES / name, output=out, overwrite=True, progress=False)
        done[name] = out
    return done


@pytest.fixture(scope="session")
def fixture_output(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], Path]:
    """``get(name)``: the annotated output of fixture ``name``, annotated on first use."""
    folder = tmp_path_factory.mktemp("fixture_outputs")
    cache: dict[str, Path] = {}

    def get(name: str) -> Path:
        if not (FIXTURES / name).exists():
            pytest.skip(f"fixture {name} is not in this checkout")
        if name not in cache:
            cache.update(annotate_fixtures(folder, [name]))
        return cache[name]

    return get
