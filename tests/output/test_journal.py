"""The append journal, byte for byte: pieces in and out, damage found, memory flat."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from topolog.errors import OutputError
from topolog.output import journal as journal_module
from topolog.output.journal import PIECE, read_journal, restore, write_journal

#: a payload of several pieces and a part piece (a re-annotation's journal: the earlier tail)
ORIGINAL = os.urandom(3 * PIECE + 12345 + 5000)
CUT = 5000


def interrupted_append(tmp_path: Path) -> tuple[Path, int, Path]:
    """Return a log cut back and overwritten after its journal was written, its fd and journal."""
    log = tmp_path / "run.mcap"
    log.write_bytes(ORIGINAL)
    fd = os.open(log, os.O_RDWR)
    path = write_journal(log, fd, original_size=len(ORIGINAL), cut=CUT)
    os.ftruncate(fd, CUT)
    os.pwrite(fd, b"new tail" * 1000, CUT)
    return log, fd, path


def test_a_journal_of_many_pieces_puts_every_byte_back(tmp_path: Path) -> None:
    log, fd, path = interrupted_append(tmp_path)
    try:
        found = read_journal(path)
        assert found is not None and found.payload_size == len(ORIGINAL) - CUT
        restore(log, fd, found)
    finally:
        os.close(fd)
    assert log.read_bytes() == ORIGINAL


def test_no_read_or_write_of_the_journal_holds_more_than_a_piece(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    asked: list[int] = []
    real_pread = os.pread

    def pread(fd: int, n: int, at: int) -> bytes:
        asked.append(n)
        return real_pread(fd, n, at)

    monkeypatch.setattr(os, "pread", pread)
    log, fd, path = interrupted_append(tmp_path)
    try:
        found = read_journal(path)
        assert found is not None
        restore(log, fd, found)
    finally:
        os.close(fd)
    assert log.read_bytes() == ORIGINAL
    assert asked and max(asked) <= PIECE


@pytest.mark.parametrize("where", [40, 80, journal_module.HEADER_LEN + PIECE + 7, -1])
def test_a_journal_with_one_byte_changed_is_not_trusted(tmp_path: Path, where: int) -> None:
    log, fd, path = interrupted_append(tmp_path)
    os.close(fd)
    data = bytearray(path.read_bytes())
    data[where] ^= 0x01
    path.write_bytes(bytes(data))
    assert read_journal(path) is None


def test_a_journal_cut_short_is_not_trusted(tmp_path: Path) -> None:
    log, fd, path = interrupted_append(tmp_path)
    os.close(fd)
    os.truncate(path, path.stat().st_size - 1)
    assert read_journal(path) is None


def test_a_journal_that_shrinks_before_the_restore_is_a_clear_error_and_stays(
    tmp_path: Path,
) -> None:
    log, fd, path = interrupted_append(tmp_path)
    try:
        found = read_journal(path)
        assert found is not None
        os.truncate(path, journal_module.HEADER_LEN + PIECE)  # (disk damage, between the two)
        with pytest.raises(OutputError, match="cannot read the journal .* bytes short.*recover"):
            restore(log, fd, found)
    finally:
        os.close(fd)
    assert path.exists()
