"""The bad-input corpus, output side (issue 11): the real command line on logs it must not damage.

Every case builds its input here (tests/output/badlogs.py), runs ``topolog`` in a subprocess
under a timeout (tests/corpus/runner.py), and checks the exit code, a one-line error without a
traceback, and the data: after an in-place run every original message is readable through the
index and by a linear scan, a refused run leaves the input byte-identical, and no journal or
temporary file is left behind. The cases are the output-side failures of the fuzz catalogue
(bench/fuzz.py, seed 1: the ids in the comments).
"""

from __future__ import annotations

import hashlib
import os
import signal
import struct
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.corpus.runner import (
    Outcome,
    assert_clean_error,
    assert_nothing_lost,
    messages,
    run,
)
from tests.output.badlogs import (
    camera_log,
    insert_record,
    records,
    replace_value,
    set_length,
    summary_records,
    unknown_record,
)
from tests.output.test_bad_layouts import annotate as sink_annotate
from tests.output.test_bad_layouts import indexed_by_summary, originals
from topolog.output.faults import KILL_AT_ENV
from topolog.output.journal import journal_path

ANNOTATE = ("annotate", "--no-progress")


@dataclass(frozen=True)
class Case:
    """A bad input and what the command line must do with it."""

    make: Callable[[Path, bytes, bytes], bytes]  # (folder, plain log, annotated log) -> input
    args: tuple[str, ...]  # LOG stands for the input's path, OUT for a copy beside it
    expect: str  # "refused" | "in_place" | "copy" | "salvage" | "error" | "ok"
    words: str = ""  # the one-line error (or the stderr) must contain this


def _no_summary(folder: Path, plain: bytes, annotated: bytes) -> bytes:
    return camera_log(folder / "src.mcap", summary=False).read_bytes()


def _lying_message_index(folder: Path, plain: bytes, annotated: bytes) -> bytes:
    data = _no_summary(folder, plain, annotated)  # case 148
    return set_length(data, [o for o, op, _ in records(data) if op == 0x07][3], 0)


def _bad_chunk(how: str) -> Callable[[Path, bytes, bytes], bytes]:
    def make(folder: Path, plain: bytes, annotated: bytes) -> bytes:
        data = bytearray(_no_summary(folder, plain, annotated))  # cases 514, 1717
        bad = [o for o, op, _ in records(bytes(data)) if op == 0x06][1]
        name = bad + 9 + 28 + 4
        if how == "gzip":
            data[name : name + 4] = b"gzip"
        else:
            (packed,) = struct.unpack_from("<Q", data, name + 4)
            data[name + 12 : name + 12 + packed] = bytes(packed)
        return bytes(data)

    return make


def _digit(key: str, delta: int) -> Callable[[Path, bytes, bytes], bytes]:
    def make(folder: Path, plain: bytes, annotated: bytes) -> bytes:  # cases 139, 333
        s = annotated.decode("latin-1")
        at = s.rindex(key) + len(key)
        (n,) = struct.unpack_from("<I", annotated, at)
        old = s[at + 4 : at + 4 + n]
        return replace_value(annotated, key, old, str(int(old) + delta).rjust(len(old), "0"))

    return make


def _lie(**lie: object) -> Callable[[Path, bytes, bytes], bytes]:
    def make(folder: Path, plain: bytes, annotated: bytes) -> bytes:  # cases 754, 1669
        path = folder / "lie.mcap"
        path.write_bytes(annotated)
        return sink_annotate(path, lie=lie).read_bytes()

    return make


def _moved(folder: Path, plain: bytes, annotated: bytes) -> bytes:  # cases 900, 445, 1211
    first_chunk = next(o for o, op, _ in records(annotated) if op == 0x06)
    return insert_record(annotated, first_chunk, unknown_record())


def _overrun_summary(folder: Path, plain: bytes, annotated: bytes) -> bytes:  # cases 8, 22
    channel = next(o for o, op, _ in summary_records(plain) if op == 0x04)
    out = bytearray(plain)
    struct.pack_into("<I", out, channel + 9 + 4, 0xFFFF_FFF0)
    return bytes(out)


def _huge_statistics(folder: Path, plain: bytes, annotated: bytes) -> bytes:  # case 41
    stats = next(o for o, op, _ in summary_records(plain) if op == 0x0B)
    out = bytearray(plain)
    struct.pack_into("<Q", out, stats + 9, (1 << 64) - 1)
    return bytes(out)


def _cut_in_indexes(pad: int) -> Callable[[Path, bytes, bytes], bytes]:
    def make(folder: Path, plain: bytes, annotated: bytes) -> bytes:
        chunk = [(o, n) for o, op, n in records(plain) if op == 0x06][1]
        index = next(o for o, op, _ in records(plain) if op == 0x07 and o > chunk[0])
        return plain[: index + 12] + bytes(pad)

    return make


CASES = {
    # 1. valid layouts the old appender hid behind its new summary (case 117 and its --output)
    "unchunked-in-place": Case(
        lambda d, p, a: camera_log(d / "src.mcap", chunking=False).read_bytes(),
        (*ANNOTATE, "LOG"), "refused", "outside any chunk"),
    "unchunked-copy": Case(
        lambda d, p, a: camera_log(d / "src.mcap", chunking=False).read_bytes(),
        (*ANNOTATE, "LOG", "--output", "OUT"), "copy"),
    "no-chunk-index-in-place": Case(
        lambda d, p, a: camera_log(d / "src.mcap", chunk_index=False).read_bytes(),
        (*ANNOTATE, "LOG"), "in_place"),
    # 2. our own metadata record, lying (139, 333, 754, 1669, 900)
    "first-channel-id-minus-2": Case(_digit("first_channel_id", -2), (*ANNOTATE, "LOG"),
                                     "refused", "topolog metadata"),
    "original-data-end-minus-1": Case(_digit("original_data_end", -1), (*ANNOTATE, "LOG"),
                                      "refused", "topolog metadata"),
    "first-schema-id-negative": Case(_lie(first_schema_id=-1), (*ANNOTATE, "LOG"), "refused",
                                     "first_schema_id is '-1'"),
    "statistics-1e400": Case(_lie(original_statistics="[1e400]"), (*ANNOTATE, "LOG"),
                             "refused", "original_statistics"),
    "original-chunk-moved": Case(_moved, (*ANNOTATE, "LOG"), "refused", "does not match"),
    # 3. a length that lies, corrupt chunks, in a log without summary (148, 514, 1717)
    "lying-message-index-in-place": Case(_lying_message_index, (*ANNOTATE, "LOG"), "refused",
                                         "length field"),
    "lying-message-index-copy": Case(_lying_message_index,
                                     (*ANNOTATE, "LOG", "--output", "OUT"), "copy"),
    "gzip-chunk-in-place": Case(_bad_chunk("gzip"), (*ANNOTATE, "LOG"), "refused", "corrupt"),
    "zeroed-chunk-copy": Case(_bad_chunk("zeros"), (*ANNOTATE, "LOG", "--output", "OUT"),
                              "copy"),
    # 6. tracebacks (8, 41): a summary that does not parse is rebuilt; counts saturate
    "summary-overrun-in-place": Case(_overrun_summary, (*ANNOTATE, "LOG"), "in_place"),
    "summary-overrun-layout": Case(_overrun_summary, ("layout", "LOG"), "error",
                                   "corrupt summary section"),
    "statistics-near-2-64": Case(_huge_statistics, (*ANNOTATE, "LOG"), "in_place"),
    # 7. salvage of a cut log: the chunk whose message indexes were cut off is kept
    "cut-in-message-index-copy": Case(_cut_in_indexes(0), (*ANNOTATE, "LOG", "--output", "OUT"),
                                      "salvage"),
    "cut-and-zero-padded-copy": Case(_cut_in_indexes(8192),
                                     (*ANNOTATE, "LOG", "--output", "OUT"), "salvage"),
    "cut-in-place": Case(_cut_in_indexes(0), (*ANNOTATE, "LOG"), "refused", "--output"),
    # 8. misleading words
    "recover-a-folder": Case(lambda d, p, a: b"", ("recover", "DIR"), "error", "not a file"),
    "recover-a-toml-file": Case(lambda d, p, a: b"[gist]\nwindow = 10\n", ("recover", "LOG"),
                                "error", "not an MCAP log"),
}


@pytest.fixture(scope="module")
def seeds(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, bytes]:
    """Return the bytes of a small camera log and of the same log annotated by the command line."""
    d = tmp_path_factory.mktemp("seeds")
    plain = camera_log(d / "plain.mcap").read_bytes()
    done = run(*ANNOTATE, d / "plain.mcap")
    assert done.exit_code == 0, done.stderr
    return plain, (d / "plain.mcap").read_bytes()


def assert_one_line_error(outcome: Outcome, name: str | None) -> None:
    """Assert exit 2 and one error line naming ``name``, besides the readers' own warnings.

    Those say what the readers skipped while reading, before the error.
    """
    lines = [x for x in outcome.error_lines
             if not x.startswith(("topolog: WARNING: ", "topolog: INFO: "))]
    assert_clean_error(Outcome(outcome.exit_code, outcome.stdout, "\n".join(lines),
                               outcome.seconds), name)


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.rglob("*") if ".topolog-journal" in p.name
            or ".topolog-tmp" in p.name]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("name", sorted(CASES))
def test_output_corpus(name: str, tmp_path: Path, seeds: tuple[bytes, bytes]) -> None:
    case = CASES[name]
    data = case.make(tmp_path, *seeds)
    (tmp_path / "src.mcap").unlink(missing_ok=True)
    log = tmp_path / ("params.toml" if name.endswith("toml-file") else "log.mcap")
    log.write_bytes(data)
    out = tmp_path / "out.mcap"
    args = [str(log) if a == "LOG" else str(out) if a == "OUT" else str(tmp_path) if a == "DIR"
            else a for a in case.args]
    before = messages(log)
    digest = _digest(log)
    outcome = run(*args, cwd=tmp_path)
    assert not outcome.traceback, outcome.stderr[-2000:]
    if case.expect in ("refused", "error"):
        assert_one_line_error(outcome, log.name if case.expect == "refused" else None)
        assert case.words in outcome.error_lines[-1], outcome.error_lines
        assert _digest(log) == digest  # byte-identical
    else:
        assert outcome.exit_code == 0, outcome.stderr[-2000:]
    if case.expect == "in_place":
        assert_nothing_lost(before, log)
        assert indexed_by_summary(log) >= originals(data)[1]
    if case.expect in ("copy", "salvage"):
        assert _digest(log) == digest
        assert_nothing_lost(before, out)
        # everything a linear reader got from the input, now through the copy's chunk indexes
        assert originals(data)[1] <= indexed_by_summary(out)
    assert not _leftovers(tmp_path), _leftovers(tmp_path)


def _kill_through_link(tmp_path: Path, plain: bytes) -> tuple[Path, Path, Outcome]:
    (tmp_path / "real").mkdir()
    real = tmp_path / "real" / "log.mcap"
    real.write_bytes(plain)
    link = tmp_path / "log.mcap"
    link.symlink_to(real)
    env = {**os.environ, KILL_AT_ENV: "truncated"}
    done = subprocess.run([sys.executable, "-m", "topolog", *ANNOTATE, str(link)], env=env,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == -signal.SIGKILL, done.stderr
    assert journal_path(real).exists() and real.read_bytes() != plain
    return real, link, Outcome(done.returncode, done.stdout, done.stderr, 0.0)


@pytest.mark.parametrize("then", ["recover-real", "recover-link", "annotate-real"])
def test_an_append_killed_through_a_symlink_is_restored_from_either_name(
    tmp_path: Path, seeds: tuple[bytes, bytes], then: str
) -> None:  # cases 315, 1482
    plain = seeds[0]
    real, link, _ = _kill_through_link(tmp_path, plain)
    if then == "annotate-real":
        info = run("info", real)  # it says how to fix it before anything is done
        assert "topolog recover" in info.stderr, info.stderr
        assert run(*ANNOTATE, real).exit_code == 0
        assert_nothing_lost(messages(tmp_path / "real" / "log.mcap"), real)
        assert originals(plain)[1] <= indexed_by_summary(real)
    else:
        outcome = run("recover", real if then == "recover-real" else link)
        assert outcome.exit_code == 0 and "restored original from journal" in outcome.stdout
        assert real.read_bytes() == plain and link.is_symlink()
    assert not _leftovers(tmp_path)


def test_a_read_only_log_is_refused_even_for_root(
    tmp_path: Path, seeds: tuple[bytes, bytes]
) -> None:  # case 101
    log = tmp_path / "log.mcap"
    log.write_bytes(seeds[0])
    log.chmod(0o444)
    outcome = run(*ANNOTATE, log)
    assert_one_line_error(outcome, log.name)
    assert "read-only" in outcome.error_lines[-1] and "--output" in outcome.error_lines[-1]
    assert log.read_bytes() == seeds[0] and (log.stat().st_mode & 0o777) == 0o444
