"""The causal file run the live tests compare what they receive with (made once per session)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.live.cli import run
from tests.paths import FIXTURES


@pytest.fixture(scope="session")
def causal_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``annotate --realtime`` (GIST) of office_pano, the reference of every live run."""
    out = tmp_path_factory.mktemp("causal") / "causal.mcap"
    done = run("annotate", str(FIXTURES / "office_pano.mcap"), "--method", "gist", "--realtime",
               "--speed", "1000", "-o", str(out))
    assert done.returncode == 0, done.stderr
    return out
