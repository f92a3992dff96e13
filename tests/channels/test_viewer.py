"""The real-viewer check on every fixture output (``python tools/viewer/fixtures.py``).

Not part of the default run: it opens five logs in Foxglove Studio 1.48 under headless Chromium,
1-3 minutes each. ``TOPOLOG_VIEWER_CHECK=1 pytest tests/channels/test_viewer.py`` runs it; it is
skipped, saying why, where Chromium or node are missing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")


@pytest.mark.skipif(
    os.environ.get("TOPOLOG_VIEWER_CHECK") != "1",
    reason="the real-viewer check takes minutes: set TOPOLOG_VIEWER_CHECK=1 or run "
    "python tools/viewer/fixtures.py",
)
def test_every_fixture_output_opens_cleanly_in_foxglove(tmp_path: Path) -> None:
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} not found (apt-get install chromium)")
    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("node and npm are needed to install Foxglove Studio's core")
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "viewer" / "fixtures.py"), "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=3600, check=False,
    )
    if done.returncode == 2:
        pytest.skip(f"the viewer check cannot run here: {done.stderr.strip()[-300:]}")
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert len(rows) == 5, done.stdout + done.stderr
    for row in rows:
        assert "error" not in row, row
        assert row["alerts_topolog"] == 0 and row["console_errors_topolog"] == 0, row
        assert row["page_errors"] == 0, row
        assert row["panels_with_data"] == row["panels"] and not row["series_without_data"], row
        assert row["passed"], row["failures"]
