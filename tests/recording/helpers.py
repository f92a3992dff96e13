"""Shared helpers for the recording tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.paths import ROOT

#: environment variable naming the shared data folder (default ../shared/data beside the checkout)
SHARED_ENV = "TOPOLOG_SHARED_DATA"


def shared(*parts: str) -> Path:
    """Return a path under the shared data folder, skipping the test when it is absent."""
    path = Path(os.environ.get(SHARED_ENV) or ROOT.parent / "shared" / "data").joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared data {path} is not on this machine (set {SHARED_ENV} to its folder)")
    return path
