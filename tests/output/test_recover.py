"""The ``recover`` command: finishes or undoes an interrupted append, refuses a log in use."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.output.mcapgen import make_plain_mcap
from tests.paths import FIXTURES
from topolog.cli import app
from topolog.errors import OutputError
from topolog.output import AnnotationSink, recover
from topolog.output.faults import KILL_AT_ENV
from topolog.output.journal import journal_path, write_journal

DRIVER = Path(__file__).with_name("append_driver.py")

runner = CliRunner()


def test_recover_command(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    original = path.read_bytes()
    result = runner.invoke(app, ["recover", str(path)])
    assert result.exit_code == 0 and "nothing to recover" in result.stdout
    # An interrupted append: journal written, log cut back.
    fd = os.open(path, os.O_RDWR)
    try:
        write_journal(path, fd, original_size=len(original), cut=len(original) - 300)
        os.ftruncate(fd, len(original) - 300)
    finally:
        os.close(fd)
    result = runner.invoke(app, ["recover", str(path)])
    assert result.exit_code == 0 and "restored original from journal" in result.stdout
    assert path.read_bytes() == original and not journal_path(path).exists()
    result = runner.invoke(app, ["recover", str(tmp_path / "missing.mcap")])
    assert result.exit_code == 2 and "does not exist" in result.output


def test_recover_command_refuses_a_log_being_annotated(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    original = path.read_bytes()
    sink = AnnotationSink.open(path)
    try:
        # Before the appender writes its journal there is nothing to restore, and no lock is taken.
        result = runner.invoke(app, ["recover", str(path)])
        assert result.exit_code == 0 and "nothing to recover" in result.stdout
        # Once it has a journal, the journal is the appender's: recover refuses to touch it.
        fd = os.open(path, os.O_RDWR)
        try:
            write_journal(path, fd, original_size=len(original), cut=len(original) - 300)
        finally:
            os.close(fd)
        result = runner.invoke(app, ["recover", str(path)])
        assert result.exit_code == 2 and "being annotated by another process" in result.output
        assert journal_path(path).exists() and path.read_bytes() == original
    finally:
        sink.rollback()
        journal_path(path).unlink(missing_ok=True)


def test_copies_of_one_log_share_it_and_exclude_an_in_place_append(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    first = AnnotationSink.open(path, output=tmp_path / "one.mcap")
    try:
        # Two copies of one log at once: both only read it (a fleet job and a CI job, say).
        second = AnnotationSink.open(path, output=tmp_path / "two.mcap")
        second.rollback()
        with pytest.raises(OutputError, match="being annotated by another process"):
            AnnotationSink.open(path)  # an in-place append would cut what the copies read
    finally:
        first.rollback()
    in_place = AnnotationSink.open(path)
    try:
        with pytest.raises(OutputError, match="being annotated in place by another process"):
            AnnotationSink.open(path, output=tmp_path / "three.mcap")
    finally:
        in_place.rollback()


def _interrupted(path: Path, tail: int = 300) -> bytes:
    """Leave ``path`` as a killed append does: journal written, log cut back."""
    original = path.read_bytes()
    fd = os.open(path, os.O_RDWR)
    try:
        write_journal(path, fd, original_size=len(original), cut=len(original) - tail)
        os.ftruncate(fd, len(original) - tail)
    finally:
        os.close(fd)
    return original


def test_recover_refuses_what_is_not_an_mcap_log(tmp_path: Path) -> None:
    toml = tmp_path / "params.toml"
    toml.write_text("[gist]\nwindow = 10\n")
    for target, words in [(tmp_path, "is not a file"), (toml, "is not an MCAP log")]:
        result = runner.invoke(app, ["recover", str(target)])
        assert result.exit_code == 2, result.output
        assert words in result.output and "nothing to recover" not in result.output


@pytest.mark.parametrize("through", ["link", "real"])
def test_a_journal_written_through_a_symlink_belongs_to_the_real_file(
    tmp_path: Path, through: str
) -> None:
    (tmp_path / "data").mkdir()
    real = make_plain_mcap(tmp_path / "data" / "a.mcap", n=5)
    link = tmp_path / "a.mcap"
    link.symlink_to(real)
    original = real.read_bytes()
    # an append through the link, SIGKILLed after cutting the log
    killed = subprocess.run(
        [sys.executable, str(DRIVER), str(link), "1"],
        env={**os.environ, KILL_AT_ENV: "truncated"}, capture_output=True, timeout=120,
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert journal_path(real).exists() and not journal_path(link).exists()
    assert real.read_bytes() != original  # cut short until recovered
    assert recover(link if through == "link" else real) == "restored original from journal"
    assert real.read_bytes() == original and link.is_symlink()
    assert not journal_path(real).exists()


def test_info_on_a_log_cut_short_by_an_interrupted_append_says_how_to_restore_it(
    tmp_path: Path,
) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    _interrupted(path)
    result = runner.invoke(app, ["info", str(path)])
    assert "a.mcap.topolog-journal" in result.output and "topolog recover" in result.output


def test_info_on_a_log_being_appended_to_says_wait_not_recover(tmp_path: Path) -> None:
    from topolog.output.lock import LogLock

    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    fd = os.open(path, os.O_RDWR)
    try:  # a journal on disk, the log whole yet: an append in its first steps
        write_journal(path, fd, original_size=path.stat().st_size, cut=path.stat().st_size - 300)
    finally:
        os.close(fd)
    lock = LogLock(path)  # what the appending process holds
    try:
        result = runner.invoke(app, ["info", str(path)])
    finally:
        lock.release()
    assert result.exit_code == 0, result.output
    assert f"pid {os.getpid()}?" in result.output and "wait for it to finish" in result.output
    assert "topolog recover" not in result.output


@pytest.mark.parametrize("command", ["layout", "serve"])
def test_layout_and_serve_say_that_an_append_was_interrupted(tmp_path: Path,
                                                             command: str) -> None:
    from topolog.annotate.job import annotate_log

    log = tmp_path / "run.mcap"
    log.write_bytes((FIXTURES / "office_pano.mcap").read_bytes())
    annotate_log(log, progress=False)
    _interrupted(log, tail=10)  # (the summary cut into: the layout still reads the channels)
    args = (["layout", str(log), "-o", str(tmp_path / "l.json")] if command == "layout" else
            ["serve", str(log), "--port", "0", "--speed", "1000", "--linger", "0"])
    result = runner.invoke(app, args)
    assert "run.mcap.topolog-journal" in result.output and "topolog recover" in result.output


def test_a_read_only_log_is_never_modified_even_by_root(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    original = path.read_bytes()
    path.chmod(0o444)  # (the tests often run as root, for whom os.access says writable)
    with pytest.raises(OutputError, match=r"is read-only \(mode 0444\).*--output"):
        AnnotationSink.open(path)
    assert path.read_bytes() == original and (path.stat().st_mode & 0o777) == 0o444
    with AnnotationSink.open(path, output=tmp_path / "out.mcap") as sink:
        sink.set_metadata("topolog", {"version": "x"})
    assert (tmp_path / "out.mcap").exists() and path.read_bytes() == original


def test_a_restore_through_short_writes_puts_every_byte_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a nearly full disk: pwrite writes less than asked; an unchecked one left holes of zeros
    from topolog.output import journal as journal_module

    log = tmp_path / "run.mcap"
    original = bytes(range(256)) * 64
    log.write_bytes(original)
    fd = os.open(log, os.O_RDWR)
    try:
        path = write_journal(log, fd, original_size=len(original), cut=1000)
        os.ftruncate(fd, 1000)
        os.pwrite(fd, b"topolog's tail" * 100, 1000)  # what the interrupted append wrote
        real_pwrite = os.pwrite
        monkeypatch.setattr(os, "pwrite", lambda f, data, at: real_pwrite(f, bytes(data)[:7], at))
        found = journal_module.read_journal(path)
        assert found is not None
        journal_module.restore(log, fd, found)
    finally:
        os.close(fd)
    assert log.read_bytes() == original


def test_a_write_that_writes_nothing_is_an_error_not_a_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from topolog.fileio import pwrite_all

    fd = os.open(tmp_path / "f", os.O_RDWR | os.O_CREAT)
    try:
        monkeypatch.setattr(os, "pwrite", lambda f, data, at: 0)
        with pytest.raises(OSError, match="No space left"):
            pwrite_all(fd, b"data", 0)
    finally:
        os.close(fd)


def test_a_file_system_without_locks_is_a_clear_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno
    import fcntl

    from topolog.output.lock import LogLock

    log = make_plain_mcap(tmp_path / "run.mcap")

    def no_locks(fd: int, operation: int) -> None:
        raise OSError(errno.ENOLCK, os.strerror(errno.ENOLCK))

    monkeypatch.setattr(fcntl, "flock", no_locks)
    with pytest.raises(OutputError, match="cannot be locked .*copy it to a local disk"):
        LogLock(log)
