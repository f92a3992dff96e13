"""No command writes over what it reads, a folder, or (with text) a recording; devices stay devices.

(A probe of every command's options found five that replaced the user's log: `layout -o LOG`,
`evaluate --junit LOG`, `batch --summary LOG`, `report -o SIDECAR`, `merge -o LOG`, and with
`--force` an annotate sidecar or a bag's conversion written over the recording; `-o .` was a
traceback, and `-o /dev/null` turned the device into a plain file.)
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
import threading
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.cli import app
from topolog.errors import OutputError, RecordingError
from topolog.output.atomic import atomic_output
from topolog.output.targets import check_output, check_text_output

runner = CliRunner()
TRUTH = FIXTURES / "office_pano.truth.csv"


def test_no_file_name_a_folder_and_an_input_are_refused(tmp_path: Path) -> None:
    log = tmp_path / "run.mcap"
    log.write_bytes(b"x")
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag.db3").write_bytes(b"x")
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    loop = tmp_path / "loop1"
    loop.symlink_to(tmp_path / "loop2")
    (tmp_path / "loop2").symlink_to(loop)
    link = tmp_path / "link.mcap"
    link.symlink_to(log)
    for path, why in [(Path(""), "is not a file name"), (Path("."), "is not a file name"),
                      (tmp_path, "is a folder"), (log, "is what this command reads"),
                      (link, "is what this command reads"), (bag / "bag.db3", "reads"),
                      (tmp_path / "sub" / ".." / "run.mcap", "reads")]:
        with pytest.raises(OutputError, match=why):
            check_output(path, inputs=(log, bag, None, "s3://bucket/run.mcap"))
    check_output(tmp_path / "other.mcap", inputs=(log, bag))  # a new file is fine
    check_output(tmp_path / "junit.xml", inputs=(tmp_path,))  # beside logs of a folder too
    check_output(loop, inputs=(log,))  # a loop of links is no input (writing it will fail)


@pytest.mark.parametrize("magic", [b"\x89MCAP0\r\n", b"#ROSBAG V2.0\n", b"SQLite format 3\x00"])
def test_text_is_never_written_over_a_recording(tmp_path: Path, magic: bytes) -> None:
    victim = tmp_path / "named_like_a_report.html"
    victim.write_bytes(magic + b"\x00" * 64)
    with pytest.raises(OutputError, match="is a recording"):
        check_text_output(victim)
    old = tmp_path / "old.html"
    old.write_text("<html>an earlier report</html>")
    check_text_output(old)  # an earlier report is replaced, as a rerun should


def test_a_pipe_given_as_output_is_written_not_replaced(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    with atomic_output(fifo) as f:
        f.write(b"report")
    reader.join(timeout=30)
    assert got == [b"report"]
    assert stat.S_ISFIFO(fifo.stat().st_mode)  # renamed over, it was a plain file
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_a_link_given_as_output_is_written_through(tmp_path: Path) -> None:
    # (/dev/stdout is a link: renamed over, the link itself would become a plain file)
    real = tmp_path / "real.html"
    real.write_text("old")
    link = tmp_path / "link.html"
    link.symlink_to(real)
    with atomic_output(link) as f:
        f.write(b"new")
    assert link.is_symlink() and real.read_text() == "new"


@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("targets")
    log = folder / "office_pano.mcap"
    shutil.copy(FIXTURES / "office_pano.mcap", log)
    result = runner.invoke(app, ["annotate", str(log), "--no-progress", "--method", "gist"])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["annotate", str(log), "--no-progress", "--method", "gist",
                                 "--sidecar"])
    assert result.exit_code == 0, result.output
    return log


@pytest.mark.parametrize(
    ("args", "victim", "why"),
    [
        (["layout", "{log}", "-o", "{log}"], "{log}", "is a recording"),
        (["evaluate", "{log}", "--truth", str(TRUTH), "--junit", "{log}"], "{log}",
         "is what this command reads"),
        (["evaluate", "{log}", "--truth", "{truth}", "--junit", "{truth}"], "{truth}",
         "is what this command reads"),
        (["report", "{log}", "--truth", "{truth}", "-o", "{truth}"], "{truth}",
         "is what this command reads"),
        (["batch", "{log}", "--summary", "{log}"], "{log}", "is what this command reads"),
        (["batch", "{log}", "--summary", "{log}.topolog.mcap"], "{log}.topolog.mcap",
         "is a recording"),
        (["report", "{log}", "-o", "{log}.topolog.mcap"], "{log}.topolog.mcap", "is a recording"),
        (["merge", "{log}", "-o", "{log}"], "{log}", "is what this command reads"),
        (["merge", "{log}", "-o", "{log}.topolog.mcap", "--force"], "{log}.topolog.mcap",
         "is what this command reads"),
        (["annotate", "{log}", "--sidecar", "-o", "{log}", "--force"], "{log}",
         "is what this command reads"),
        (["annotate", "{log}", "-o", ".", "--force"], "{log}", "is not a file name"),
    ],
    ids=["layout", "junit", "junit-over-truth", "report-over-truth", "batch-summary",
         "batch-summary-over-a-recording",
         "report-over-sidecar", "merge", "merge-sidecar", "annotate-sidecar", "annotate-dot"],
)
def test_no_command_writes_over_the_log_it_reads(
    annotated: Path, args: list[str], victim: str, why: str
) -> None:
    truth = annotated.with_name("office_pano.truth.csv")
    if not truth.exists():
        shutil.copy(TRUTH, truth)
    target = Path(victim.format(log=annotated, truth=truth))
    before = target.read_bytes()
    result = runner.invoke(app, [a.format(log=annotated, truth=truth) for a in args])
    assert result.exit_code == 2, result.output
    assert why in result.output and "Traceback" not in result.output
    assert len([line for line in result.output.splitlines() if line.strip()]) == 1  # before work
    assert target.read_bytes() == before


@pytest.mark.parametrize("bag", ["office_ros1.bag", "office_rosbag2"])
def test_a_bags_conversion_is_never_written_over_the_bag(tmp_path: Path, bag: str) -> None:
    source = tmp_path / bag
    if (FIXTURES / bag).is_dir():
        shutil.copytree(FIXTURES / bag, source)
        victim = source / f"{bag}.db3"
    else:
        shutil.copy(FIXTURES / bag, source)
        victim = source
    before = victim.read_bytes()
    result = runner.invoke(app, ["annotate", str(source), "-o", str(victim), "--force",
                                 "--no-progress"])
    assert result.exit_code == 2, result.output
    assert "is what this command reads" in result.output
    assert victim.read_bytes() == before


def test_a_junit_file_or_a_report_never_replaces_the_truth_beside_the_log(
    tmp_path: Path, annotated: Path
) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    log = fleet / "a.mcap"
    shutil.copy(annotated, log)
    truth = fleet / "a.truth.csv"  # found beside the log, not named
    shutil.copy(TRUTH, truth)
    before = truth.read_bytes()
    for args in (["evaluate", str(log), "--junit", str(truth)],
                 ["evaluate", str(fleet), "--junit", str(truth)],
                 ["report", str(log), "-o", str(truth)]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, result.output
        assert "is what this command reads" in result.output
        assert truth.read_bytes() == before
    # a JUnit file beside the logs of a folder is the usual CI layout
    result = runner.invoke(app, ["evaluate", str(fleet), "--junit", str(fleet / "junit.xml")])
    assert result.exit_code == 0, result.output
    assert (fleet / "junit.xml").read_text().startswith("<?xml")


def test_a_batch_summary_never_replaces_a_file_of_a_bag_and_is_checked_first(
    tmp_path: Path,
) -> None:
    bag = tmp_path / "rb2"
    shutil.copytree(FIXTURES / "office_rosbag2", bag)
    before = (bag / "metadata.yaml").read_bytes()
    out = tmp_path / "out"
    result = runner.invoke(app, ["batch", str(bag), "--output-dir", str(out), "--summary",
                                 str(bag / "metadata.yaml"), "--jobs", "1", "--no-progress"])
    assert result.exit_code == 2, result.output
    assert "is what this command reads" in result.output
    assert (bag / "metadata.yaml").read_bytes() == before and not out.exists()


def test_import_never_writes_over_a_frame(tmp_path: Path) -> None:
    frames = tmp_path / "frames"
    shutil.copytree(FIXTURES / "real" / "rtabmap" / "samples", frames)
    first = sorted(frames.iterdir())[0]
    before = first.read_bytes()
    result = runner.invoke(app, ["import", str(frames), str(first), "--rate", "1", "--force"])
    assert result.exit_code == 2, result.output
    assert "is what this command reads" in result.output and first.read_bytes() == before


def test_report_to_stdout_writes_the_page_alone(tmp_path: Path, annotated: Path) -> None:
    # (the status line went into the page: over its first bytes with stdout in a file, after
    # its end in a pipe)
    import subprocess
    import sys

    page = tmp_path / "page.html"
    with open(page, "wb") as out:
        done = subprocess.run([sys.executable, "-m", "topolog.cli", "report", str(annotated),
                               "-o", "/dev/stdout"], stdout=out, stderr=subprocess.PIPE,
                              timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    text = page.read_text()
    assert text.startswith("<!DOCTYPE html>") and text.rstrip().endswith("</html>")
    assert b"report on" in done.stderr
    piped = subprocess.run([sys.executable, "-m", "topolog.cli", "report", str(annotated),
                            "-o", "/dev/stdout"], capture_output=True, timeout=300, check=False)
    assert piped.returncode == 0 and piped.stdout.rstrip().endswith(b"</html>")


def test_a_read_error_in_the_body_blames_the_file_read_and_writes_nothing(tmp_path: Path) -> None:
    # a conversion reads the bag while it writes: the bag's error is not the output's
    out = tmp_path / "out.mcap"
    source = tmp_path / "run.bag"
    with pytest.raises(RecordingError, match=r"run\.bag: cannot read: Input/output error"):
        with atomic_output(out) as f:
            f.write(b"half")
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(source))
    with pytest.raises(OutputError, match=r"out\.mcap: cannot write: No space left"):
        with atomic_output(out) as f:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))  # a write names no file
    assert list(tmp_path.iterdir()) == []


def test_a_file_of_the_users_at_the_old_temporary_name_is_never_touched(tmp_path: Path) -> None:
    # the temporary file was <dst>.tmp, opened "wb" and removed on failure: a user's own
    # report.xml.tmp was truncated, then gone
    theirs = tmp_path / "report.xml.tmp"
    theirs.write_text("the user's notes")
    with atomic_output(tmp_path / "report.xml") as f:
        f.write(b"<xml/>")
    with pytest.raises(RuntimeError):
        with atomic_output(tmp_path / "report.xml") as f:
            raise RuntimeError("the body fails")
    assert theirs.read_text() == "the user's notes"
    assert (tmp_path / "report.xml").read_bytes() == b"<xml/>"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.xml", "report.xml.tmp"]
