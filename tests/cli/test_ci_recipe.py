"""The README's "Use in CI" recipe, run as written on copies of the bundled fixtures.

The commands are read from README.md (the indented line after each ``<!-- ci:NAME -->`` marker,
as ``.ci/run`` reads the set-up commands) and run with bash, not through a YAML runner; the GitHub
and GitLab blocks must hold the very same command lines. ``topolog`` on the PATH is this
interpreter's ``python -m topolog``, so the code under test is what runs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.paths import FIXTURES, ROOT

README = ROOT / "README.md"
#: the fixture set of the recipe's repository: two bundled simulated MCAPs with their truth CSVs,
#: a panoramic loop and an RGB-D drive with depth and corrupt frames (the third, campus_pano, would
#: add a third of the time, most of it in its report, and nothing the other two do not exercise)
FIXTURE_SET = ("office_pano", "office_rgbd")
STEPS = ("annotate", "report", "gate", "diff")


def readme_block(name: str) -> list[str]:
    """Return the indented lines that follow ``<!-- ci:NAME -->`` in the README, unindented."""
    lines = README.read_text().splitlines()
    marker = f"<!-- ci:{name} -->"
    assert marker in lines, f"README.md has no {marker} marker"
    out: list[str] = []
    for line in lines[lines.index(marker) + 1:]:
        if line.startswith("    "):
            out.append(line[4:])
        elif out or line.strip():
            break
    assert out, f"no indented block after {marker}"
    return out


def yaml_block(name: str) -> str:
    """Return the fenced YAML block that follows ``<!-- ci:NAME -->``."""
    text = README.read_text()
    after = text.split(f"<!-- ci:{name} -->\n```yaml\n", 1)[1]
    return after.split("\n```", 1)[0]


def test_the_workflows_run_exactly_the_recipe() -> None:
    for ci in ("github", "gitlab"):
        workflow = yaml_block(ci)
        for step in STEPS:
            (command,) = readme_block(step)
            assert command in workflow, (ci, step)
        assert "topolog-junit.xml" in workflow and "reports/" in workflow


Shell = Callable[[str], "subprocess.CompletedProcess[str]"]


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    """Lay out a team's repository: fixtures with their truth, and the README's topolog.toml."""
    root = tmp_path / "repo"
    (root / "fixtures").mkdir(parents=True)
    for name in FIXTURE_SET:
        shutil.copy2(FIXTURES / f"{name}.mcap", root / "fixtures")
        shutil.copy2(FIXTURES / f"{name}.truth.csv", root / "fixtures")
    (root / "topolog.toml").write_text("\n".join(readme_block("params")) + "\n")
    return root


@pytest.fixture
def shell(repo: Path, tmp_path: Path) -> Shell:
    """Run one README command with bash in the repository, ``topolog`` being the code under test."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shim = bin_dir / "topolog"
    shim.write_text(f'#!/bin/sh\nexec "{sys.executable}" -m topolog "$@"\n')
    shim.chmod(0o755)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}")

    def run(command: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", command],
            cwd=repo, env=env, capture_output=True, text=True, timeout=900, check=False,
        )

    return run


def _step(name: str) -> str:
    (command,) = readme_block(name)
    return command


def _junit(repo: Path) -> tuple[int, list[str]]:
    root = ET.parse(repo / "topolog-junit.xml").getroot()
    cases = list(root.iter("testcase"))
    return len(cases), [f.get("message", "") for f in root.iter("failure")]


def test_the_recipe_passes_then_fails_on_a_changed_parameter(repo: Path, shell: Shell) -> None:
    pytest.importorskip("matplotlib")  # the report step needs the report extra
    baseline = shell(_step("baseline"))
    assert baseline.returncode == 0, baseline.stderr
    assert sorted(p.name for p in (repo / "baseline").iterdir()) == [
        f"{name}.topolog.mcap" for name in FIXTURE_SET]

    # A build with the accepted parameters: every step passes.
    for step in STEPS:
        result = shell(_step(step))
        assert result.returncode == 0, (step, result.stdout, result.stderr)
        if step == "gate":
            assert "gates on bubble: f1 >= 0.6, recall >= 0.9: passed" in result.stdout
        if step == "diff":
            assert result.stdout.count("changed: nothing beyond the margin") == len(FIXTURE_SET)
    assert sorted(p.name for p in (repo / "reports").iterdir()) == [
        f"{name}.html" for name in FIXTURE_SET]
    assert _junit(repo) == (len(FIXTURE_SET), [])

    # A change that makes bubble space miss most transitions: the gate names the metric, the diff
    # the parameter. (The report step would run the same command again: left out for time.)
    params = repo / "topolog.toml"
    assert "tau_3 = 5.0" in params.read_text()
    params.write_text(params.read_text().replace("tau_3 = 5.0", "tau_3 = 20.0"))
    annotate = shell(_step("annotate"))
    assert annotate.returncode == 0, annotate.stderr
    gate = shell(_step("gate"))
    assert gate.returncode == 1, (gate.stdout, gate.stderr)
    assert "FAILED" in gate.stdout
    assert "office_pano.mcap /camera/image/compressed bubble: f1 = 0 < 0.6 (floor)" in gate.stdout
    assert "office_rgbd.mcap /camera/image/compressed bubble: recall = 0.5 < 0.9 (floor)" in \
        gate.stdout
    cases, failures = _junit(repo)
    assert cases == len(FIXTURE_SET) and "f1 = 0 < 0.6 (floor)" in failures
    diff = shell(_step("diff"))
    assert diff.returncode == 1, (diff.stdout, diff.stderr)
    assert "bubble_detector.tau_3: 5.0 -> 20.0" in diff.stdout
    assert "transitions removed" in diff.stdout
