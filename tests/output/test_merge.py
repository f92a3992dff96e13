"""``topolog merge``: a log and its sidecar joined into the copy ``annotate --output`` writes."""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.output.badlogs import camera_log
from tests.paths import FIXTURES
from topolog.annotate.job import annotate_log
from topolog.cli import app
from topolog.errors import OutputError
from topolog.output.merge import merge_sidecar
from topolog.output.sidecar import sidecar_path
from topolog.pipeline import RunSpec

runner = CliRunner()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("method", ["place", "all"])
def test_merge_writes_the_annotate_output_copy_byte_for_byte(
    fixture_copy: Callable[[str], Path], tmp_path: Path, method: str
) -> None:
    log = fixture_copy("office_rgbd.mcap")  # depth, corrupt frames: every channel kind
    before = _sha(log)
    spec = RunSpec(method=method)
    annotate_log(log, spec, sidecar=True, progress=False)
    expected = tmp_path / "expected.mcap"
    annotate_log(log, spec, output=expected, progress=False)
    merged = merge_sidecar(log, tmp_path / "merged.mcap")
    assert merged.read_bytes() == expected.read_bytes()
    assert _sha(log) == before  # the log is only read


def test_merge_of_a_log_annotated_in_place_before(tmp_path: Path) -> None:
    # the sidecar and the copy both replace the earlier annotations (the same cut)
    log = camera_log(tmp_path / "run.mcap", frames=24)
    annotate_log(log, RunSpec(method="gist"), progress=False)
    annotate_log(log, sidecar=True, progress=False)
    expected = tmp_path / "expected.mcap"
    annotate_log(log, output=expected, progress=False)
    result = runner.invoke(app, ["merge", str(log), "-o", str(tmp_path / "merged.mcap")])
    assert result.exit_code == 0, result.output
    assert (tmp_path / "merged.mcap").read_bytes() == expected.read_bytes()


def test_merge_refuses_the_sidecar_of_another_log_and_names_it(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=24)
    annotate_log(log, sidecar=True, progress=False)
    other = camera_log(tmp_path / "other.mcap", frames=30)
    shutil.copy(sidecar_path(log), tmp_path / "stale.topolog.mcap")
    out = tmp_path / "merged.mcap"
    stale = str(tmp_path / "stale.topolog.mcap")
    result = runner.invoke(app, ["merge", str(other), "--sidecar", stale, "-o", str(out)])
    assert result.exit_code == 2
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.output
    assert "is the topolog sidecar of another log (run.mcap), not of" in lines[0]
    assert not out.exists()


def test_merge_without_a_sidecar_or_of_a_url_is_a_clear_error(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    with pytest.raises(OutputError, match="has no sidecar"):
        merge_sidecar(log, tmp_path / "merged.mcap")
    with pytest.raises(OutputError, match="local files"):
        merge_sidecar("s3://bucket/run.mcap", tmp_path / "merged.mcap")
    with pytest.raises(OutputError, match="nope.mcap: no such file"):
        merge_sidecar(tmp_path / "nope.mcap", tmp_path / "merged.mcap")
    bag = shutil.copy(FIXTURES / "office_ros1.bag", tmp_path / "run.bag")
    with pytest.raises(OutputError, match="is a ROS 1 bag, not an MCAP log"):
        merge_sidecar(bag, tmp_path / "merged.mcap")
    assert not (tmp_path / "merged.mcap").exists()


def test_merge_keeps_an_existing_output_unless_forced(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    annotate_log(log, sidecar=True, progress=False)
    out = tmp_path / "merged.mcap"
    out.write_bytes(b"mine")
    result = runner.invoke(app, ["merge", str(log), "-o", str(out)])
    assert result.exit_code == 2 and out.read_bytes() == b"mine"
    result = runner.invoke(app, ["merge", str(log), "-o", str(out), "--force"])
    assert result.exit_code == 0 and out.read_bytes()[:8] == b"\x89MCAP0\r\n"


@pytest.mark.parametrize("command", ["merge", "annotate", "live"])
def test_a_pipe_is_never_replaced_by_an_mcap_output_even_with_force(tmp_path: Path,
                                                                     command: str) -> None:
    # written beside it and renamed over it, a device or a pipe would become a plain file
    import os
    import stat

    from topolog.live.run import check_record

    log = camera_log(tmp_path / "run.mcap", frames=12)
    annotate_log(log, sidecar=True, progress=False)
    pipe = tmp_path / "pipe.mcap"
    os.mkfifo(pipe)
    if command == "live":
        with pytest.raises(OutputError, match="no regular file"):
            check_record(pipe, overwrite=True)
    else:
        args = ["merge", str(log), "-o"] if command == "merge" else ["annotate", str(log),
                                                                     "--output"]
        result = runner.invoke(app, [*args, str(pipe), "--force"])
        assert result.exit_code == 2 and "no regular file (a device or a pipe)" in result.output
    assert stat.S_ISFIFO(os.lstat(pipe).st_mode)


def test_an_output_through_a_symbolic_link_replaces_the_file_and_keeps_the_link(
    tmp_path: Path,
) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    annotate_log(log, sidecar=True, progress=False)
    (tmp_path / "kept").mkdir()
    real, link = tmp_path / "kept" / "merged.mcap", tmp_path / "latest.mcap"
    real.write_bytes(b"an older merge")
    link.symlink_to(real)
    result = runner.invoke(app, ["merge", str(log), "-o", str(link), "--force"])
    assert result.exit_code == 0, result.output
    assert link.is_symlink() and real.read_bytes()[:8] == b"\x89MCAP0\r\n"
