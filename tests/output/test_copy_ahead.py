"""Annotated copies (``--output``): the original part copied while annotating, never half a copy.

The kills run the real sink in a subprocess (``append_driver.py`` with an output path) and stop
it at the copy's named steps; the fallbacks (no anonymous files, no linking through /proc, no
kernel copy) run in this process with the system calls refused.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from tests.output.mcapgen import make_ros2_mcap, snapshot
from topolog.errors import OutputError
from topolog.output import AnnotationSink, copy_ahead
from topolog.output.faults import KILL_AT_ENV

DRIVER = Path(__file__).with_name("append_driver.py")


def run_driver(log: Path, output: Path, kill_at: str | None = None) -> int:
    env = {**os.environ, **({KILL_AT_ENV: kill_at} if kill_at else {})}
    done = subprocess.run([sys.executable, str(DRIVER), str(log), "1", str(output)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode in (0, -signal.SIGKILL), done.stderr
    return done.returncode


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, bytes]:
    """Make a log; return its bytes and those of it annotated in place by the driver."""
    d = tmp_path_factory.mktemp("copy")
    log = make_ros2_mcap(d / "log.mcap", n_images=40)
    before = log.read_bytes()
    done = subprocess.run([sys.executable, str(DRIVER), str(log), "1"], capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return before, log.read_bytes()


def hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_the_copy_is_the_in_place_result_and_the_log_keeps_its_bytes(
    tmp_path: Path, logs: tuple[bytes, bytes]
) -> None:
    before, after = logs
    log, out = tmp_path / "log.mcap", tmp_path / "out.mcap"
    log.write_bytes(before)
    assert run_driver(log, out) == 0
    assert out.read_bytes() == after and log.read_bytes() == before
    out.write_bytes(b"an older copy")
    assert run_driver(log, out) == 0  # over an existing file (the driver forces)
    assert out.read_bytes() == after
    assert hidden(tmp_path) == []


@pytest.mark.parametrize(
    ("step", "existing"),
    [
        ("copy_piece:1", False),  # the background copy under way
        ("copy_prefix_synced", False),  # the original part copied and flushed
        ("tail_built", False),  # the new tail written, the copy not finished
        ("copy_built", False),  # the copy complete in its anonymous file
        ("copy_built", True),
        ("copy_linked", True),  # linked beside an existing target, not yet renamed over it
    ],
)
def test_a_kill_leaves_the_log_and_the_target_as_they_were(
    tmp_path: Path, logs: tuple[bytes, bytes], step: str, existing: bool
) -> None:
    before, after = logs
    log, out = tmp_path / "log.mcap", tmp_path / "out.mcap"
    log.write_bytes(before)
    if existing:
        out.write_bytes(b"an older copy")
    assert run_driver(log, out, kill_at=step) == -signal.SIGKILL
    assert log.read_bytes() == before
    assert out.read_bytes() == b"an older copy" if existing else not out.exists()
    if step == "copy_linked":
        # The one moment a kill leaves a file behind: the complete copy, under the hidden name.
        assert hidden(tmp_path) == [".out.mcap.topolog-tmp"]
        assert (tmp_path / ".out.mcap.topolog-tmp").read_bytes() == after
    else:
        assert hidden(tmp_path) == []  # the kernel freed the anonymous file
    assert run_driver(log, out) == 0  # a run after the kill gives the complete copy
    assert out.read_bytes() == after and hidden(tmp_path) == []


def annotate_copy(log: Path, out: Path | None, *, during: object = None) -> Path:
    """Append one small channel into a copy (None: in place); ``during(sink)`` before commit."""
    with AnnotationSink.open(log, output=out, force=True) as sink:
        cid = sink.add_channel("/topolog/cam/x", schema_name="t",
                               schema_data=b'{"type": "object"}')
        for i in range(20):
            sink.write(cid, 1_700_000_000_000_000_000 + i, b'{"i": %d}' % i)
        if callable(during):
            during(sink)
    return out or log


def _refuse(code: int):  # type: ignore[no-untyped-def]
    def refused(*args: object, **kwargs: object) -> None:
        raise OSError(code, os.strerror(code))

    return refused


@pytest.mark.parametrize("refused", ["anonymous", "link", "kernel_copy"])
def test_without_anonymous_files_linking_or_kernel_copies_the_copy_is_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, refused: str
) -> None:
    log = make_ros2_mcap(tmp_path / "log.mcap", n_images=40)
    expected = annotate_copy(log, tmp_path / "expected.mcap").read_bytes()
    seen: list[list[str]] = []
    monkeypatch.setattr(copy_ahead, "COPY_PIECE", 4096)  # several pieces, each path
    if refused == "anonymous":
        monkeypatch.setattr(copy_ahead, "_open_anonymous", lambda folder: None)
    elif refused == "link":
        monkeypatch.setattr(copy_ahead.os, "link", _refuse(errno.EPERM))
    else:
        monkeypatch.setattr(copy_ahead.os, "copy_file_range", _refuse(errno.EXDEV))
    out = annotate_copy(log, tmp_path / "out.mcap",
                        during=lambda sink: seen.append(hidden(tmp_path)))
    assert out.read_bytes() == expected
    # Without anonymous files the copy is made under its temporary name from the start.
    assert seen == [[".out.mcap.topolog-tmp"] if refused == "anonymous" else []]
    assert hidden(tmp_path) == []


def test_a_temporary_name_another_run_holds_is_not_written_over(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The target exists (--force) and, after a stale copy is removed, the temporary name is
    # taken again at once: another run is placing its copy. This run fails and leaves it alone.
    log = make_ros2_mcap(tmp_path / "log.mcap", n_images=40)
    out = tmp_path / "out.mcap"
    out.write_bytes(b"the previous output")
    theirs = copy_ahead.copy_temp(out)
    linked: list[str] = []

    def link(src: str, dst: str, **kwargs: object) -> None:
        linked.append(dst)
        if dst == theirs.name:
            theirs.write_bytes(b"another run's copy")
        raise FileExistsError(errno.EEXIST, os.strerror(errno.EEXIST))

    monkeypatch.setattr(copy_ahead.os, "link", link)
    with pytest.raises(OutputError, match="another run is writing it"):
        annotate_copy(log, out)
    assert linked == [out.name, theirs.name]
    assert out.read_bytes() == b"the previous output"
    assert theirs.read_bytes() == b"another run's copy"


@pytest.mark.parametrize("change", ["grown", "touched"])
def test_a_log_changed_while_it_is_annotated_is_not_copied(
    tmp_path: Path, change: str
) -> None:
    log = make_ros2_mcap(tmp_path / "log.mcap", n_images=10)

    def modify(sink: AnnotationSink) -> None:
        if change == "grown":
            with open(log, "ab") as f:
                f.write(b"more")
        else:
            info = os.stat(log)
            os.utime(log, ns=(info.st_atime_ns, info.st_mtime_ns + 1_000_000_000))

    message = "changed size" if change == "grown" else "was modified"
    with pytest.raises(OutputError, match=rf"log\.mcap: {message} while it was being annotated"):
        annotate_copy(log, tmp_path / "out.mcap", during=modify)
    assert not (tmp_path / "out.mcap").exists() and hidden(tmp_path) == []


def test_a_failed_run_drops_the_copy_and_stops_its_thread(tmp_path: Path) -> None:
    log = make_ros2_mcap(tmp_path / "log.mcap", n_images=10)
    before = log.read_bytes()

    def fail(sink: AnnotationSink) -> None:
        raise RuntimeError("pipeline failed")

    with pytest.raises(RuntimeError, match="pipeline failed"):
        annotate_copy(log, tmp_path / "out.mcap", during=fail)
    assert not [t for t in threading.enumerate() if t.name == "topolog-copy"]
    assert log.read_bytes() == before
    assert not (tmp_path / "out.mcap").exists() and hidden(tmp_path) == []
    snapshot(annotate_copy(log, tmp_path / "out.mcap"))  # the lock was released


def test_copy_range_stops_when_told_and_at_a_short_source(tmp_path: Path) -> None:
    src, dst = tmp_path / "src", tmp_path / "dst"
    src.write_bytes(bytes(range(256)) * 64)
    stop = threading.Event()
    with open(src, "rb") as s, open(dst, "wb") as d:
        copy_ahead.copy_range(s.fileno(), d.fileno(), 16000, src_offset=384, dst_offset=10,
                              piece=4096, stop=stop)
    assert dst.read_bytes() == bytes(10) + src.read_bytes()[384:16384]
    stop.set()
    with open(src, "rb") as s, open(dst, "wb") as d:
        copy_ahead.copy_range(s.fileno(), d.fileno(), 16384, stop=stop)
    assert dst.read_bytes() == b""
    with open(src, "rb") as s, open(dst, "wb") as d:
        with pytest.raises(EOFError, match="ended early while being copied"):
            copy_ahead.copy_range(s.fileno(), d.fileno(), 16385)


def test_without_copy_file_range_at_all_the_copy_is_the_same(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # macOS has no os.copy_file_range: every copy is read and written instead.
    log = make_ros2_mcap(tmp_path / "log.mcap", n_images=40)
    expected = annotate_copy(log, tmp_path / "expected.mcap").read_bytes()
    monkeypatch.delattr(os, "copy_file_range")
    assert annotate_copy(log, tmp_path / "out.mcap").read_bytes() == expected
    annotate_copy(log, None)  # in place: the tail is copied in the same way
    assert log.read_bytes() == expected
