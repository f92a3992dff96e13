"""Folders of the checkout the tests read, in one place (a test file can move without breaking)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIXTURES = ROOT / "fixtures"
