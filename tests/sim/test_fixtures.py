"""The committed fixtures are what ``python -m topolog.sim.fixtures`` makes, and stay small."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.paths import FIXTURES as COMMITTED
from topolog.recording import open_recording
from topolog.sim.fixtures import FIXTURES, generate, outputs


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def test_fixtures_fit_the_budget() -> None:
    assert _size(COMMITTED) <= 15 * 1024 * 1024


@pytest.mark.parametrize("name", sorted(FIXTURES))
def test_regeneration_gives_the_committed_frames_and_truth(tmp_path: Path, name: str) -> None:
    # The tests run from the checkout: a fixture the generator knows must be committed there.
    committed = COMMITTED / name
    assert committed.exists(), f"{committed} is not committed"
    generate(tmp_path, [name])
    for ours, theirs in zip(outputs(name, tmp_path), outputs(name, COMMITTED), strict=True):
        assert ours.exists() == theirs.exists()
        if ours.is_file() and ours.suffix == ".csv":
            assert ours.read_text() == theirs.read_text()
    with open_recording(tmp_path / name) as fresh, open_recording(committed) as old:
        topics = [s.topic for s in old.streams() if not s.is_depth]
        assert topics == [s.topic for s in fresh.streams() if not s.is_depth]
        for topic in topics:
            a, b = list(fresh.frames(topic)), list(old.frames(topic))
            assert len(a) == len(b) > 0
            for x, y in zip(a, b, strict=True):
                assert x.log_time == y.log_time
                assert np.array_equal(x.image, y.image)
                assert (x.depth is None) == (y.depth is None)
                if x.depth is not None:
                    assert np.array_equal(x.depth, y.depth, equal_nan=True)
