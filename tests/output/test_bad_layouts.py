"""Issue 11, output side: layouts the appender cannot index as they are, and lies in its own record.

Each test builds its bad input here (tests/output/badlogs.py: the mcap Writer and byte edits) and
checks the promise of docs/design.md, "Never lose the user's data": an in-place append either
indexes every original record or refuses with the log untouched; a copy keeps every readable
message, indexed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import struct
from pathlib import Path

import pytest
from mcap.reader import NonSeekingReader, SeekingReader

from tests.output.badlogs import (
    camera_log,
    insert_record,
    records,
    replace_value,
    set_length,
    summary_records,
    unknown_record,
)
from topolog.errors import OutputError
from topolog.output import AnnotationSink, read_topolog_metadata
from topolog.output.append_base import TOPOLOG_METADATA

T0 = 1_700_000_000_000_000_000
SCHEMA = b'{"title": "t", "type": "object"}'


def annotate(
    path: Path, output: Path | None = None, *, lie: dict[str, object] | None = None
) -> Path:
    """Append a small annotation; ``lie`` overrides its record (identity keys, ``first_*`` ids)."""
    with AnnotationSink.open(path, output=output, force=True) as sink:
        a = sink.add_channel("/topolog/cam/place", schema_name="t", schema_data=SCHEMA)
        b = sink.add_channel("/topolog/cam/gist", schema_name="g", schema_data=SCHEMA + b" ")
        for i in range(12):
            sink.write(a, T0 + i * 10**8, b'{"place_id": 1}')
            sink.write(b, T0 + i * 10**8, b'{"values": [1]}')
        sink.set_metadata(TOPOLOG_METADATA, {"version": "test"})
        for key, value in (lie or {}).items():
            if key.startswith("first_"):
                sink._base = dataclasses.replace(sink._base, **{key: value})
            else:
                sink._base.identity[key] = str(value)
    return sink.path


def originals(data: bytes) -> tuple[set[tuple[str, int, str]], set[tuple[str, int, str]]]:
    """Original (non-topolog) messages through the index and by a linear scan."""

    def collect(it: object) -> set[tuple[str, int, str]]:
        out = set()
        try:
            for _, c, m in it:  # type: ignore[attr-defined]
                if not c.topic.startswith("/topolog/"):
                    out.add((c.topic, m.log_time, hashlib.sha1(m.data).hexdigest()))
        except Exception:  # noqa: BLE001 - keep what was read before the damage
            pass
        return out

    try:
        indexed = collect(SeekingReader(io.BytesIO(data), validate_crcs=False).iter_messages(
            log_time_order=False))
    except Exception:  # noqa: BLE001
        indexed = set()
    linear = collect(NonSeekingReader(io.BytesIO(data), validate_crcs=False).iter_messages(
        log_time_order=False))
    return indexed, linear


def indexed_by_summary(path: Path) -> set[tuple[str, int, str]]:
    """Original messages reachable through the chunk indexes alone (no fallback to a scan)."""
    with open(path, "rb") as f:
        reader = SeekingReader(f, validate_crcs=False)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes, "no chunk index at all"
        return {
            (c.topic, m.log_time, hashlib.sha1(m.data).hexdigest())
            for _, c, m in reader.iter_messages(log_time_order=False)
            if not c.topic.startswith("/topolog/")
        }


def no_leftovers(folder: Path) -> None:
    left = [p.name for p in folder.iterdir() if ".topolog-journal" in p.name or
            ".topolog-tmp" in p.name]
    assert not left, left


def refused_in_place(path: Path, match: str) -> None:
    before = path.read_bytes()
    with pytest.raises(OutputError, match=match):
        annotate(path)
    assert path.read_bytes() == before
    no_leftovers(path.parent)


# ------------------------------------------------------------------------- 1. valid but unindexed
def test_messages_outside_chunks_are_refused_in_place_and_rewritten_into_a_working_copy(
    tmp_path: Path,
) -> None:
    path = camera_log(tmp_path / "unchunked.mcap", chunking=False)
    before = originals(path.read_bytes())
    assert len(before[1]) >= 40
    refused_in_place(path, "outside any chunk.*never cuts such a log in place.*--output")
    out = annotate(path, output=tmp_path / "out.mcap")
    # every original message is indexed in the copy (through chunk indexes, not a fallback)
    assert indexed_by_summary(out) == before[1]
    assert originals(out.read_bytes())[1] == before[1]
    assert read_topolog_metadata(out) is not None
    once = out.read_bytes()
    annotate(out)  # and the copy is an ordinary log: re-annotation gives the same bytes
    assert out.read_bytes() == once
    no_leftovers(tmp_path)


@pytest.mark.parametrize("chunking", [False, True])
def test_a_record_whose_opcode_was_zeroed_is_skipped_and_the_records_after_it_kept(
    tmp_path: Path, chunking: bool
) -> None:
    # (fuzz seed 4, case 247: one zeroed byte made the copy stop there and lose the 12 messages
    # after it, which the mcap readers skip to as a record of unknown type)
    # (chunked: without a summary, so that the walk is what finds the chunks)
    path = camera_log(tmp_path / "run.mcap", chunking=chunking, summary=not chunking)
    data = bytearray(path.read_bytes())
    kind = 0x05 if not chunking else 0x06  # a message, or a whole chunk
    hit = [pos for pos, op, _ in records(bytes(data)) if op == kind][1]
    data[hit] = 0
    path.write_bytes(bytes(data))
    before = originals(bytes(data))
    assert len(before[1]) >= 20
    refused_in_place(path, "opcode 0" if chunking else "outside any chunk")
    out = annotate(path, output=tmp_path / "out.mcap")
    assert indexed_by_summary(out) == before[1]  # every message a reader finds, after it too
    no_leftovers(tmp_path)


def test_a_chunk_whose_crc_fails_is_left_out_of_a_rewritten_copy_and_said_so(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # (fuzz seed 83, case 129: the warnings said the copy rewrites the messages, then that the
    # chunk was skipped.) Foxglove's reader refuses a chunk whose CRC fails, and the copy of a
    # log without a summary leaves it out, saying so; every other message is kept, indexed.
    path = camera_log(tmp_path / "run.mcap", summary=False)
    data = bytearray(path.read_bytes())
    hit = [pos for pos, op, _ in records(bytes(data)) if op == 0x06][1]
    without = bytearray(data)
    without[hit] = 0  # the same log with that chunk an unknown record: what should be kept
    data[hit + 9 + 24] ^= 0xFF  # its uncompressed CRC (after start, end and size)
    path.write_bytes(bytes(data))
    kept = originals(bytes(without))[1]
    assert 0 < len(kept) < len(originals(bytes(data))[1])
    with caplog.at_level("WARNING"):
        out = annotate(path, output=tmp_path / "out.mcap")
    assert indexed_by_summary(out) == kept
    said = [r.getMessage() for r in caplog.records]
    assert any(f"skipping the corrupt chunk at offset {hit} (its CRC does not match its "
               "records): its messages are left out of the copy" in m for m in said), said
    no_leftovers(tmp_path)


def test_chunks_missing_from_the_summary_are_indexed_by_a_scan(tmp_path: Path) -> None:
    path = camera_log(tmp_path / "no_chunk_index.mcap", chunk_index=False)
    before = originals(path.read_bytes())
    annotate(path)
    assert indexed_by_summary(path) == before[1]
    assert originals(path.read_bytes())[1] == before[1]


# ------------------------------------------------------------- 2. never trust our own metadata
@pytest.fixture
def annotated(tmp_path: Path) -> Path:
    return annotate(camera_log(tmp_path / "a.mcap"))


def _digit_lie(path: Path, key: str, delta: int) -> None:
    meta = read_topolog_metadata(path)
    assert meta is not None
    old = meta[key]
    new = str(int(old) + delta)
    path.write_bytes(replace_value(path.read_bytes(), key, old, new.rjust(len(old), "0")))


@pytest.mark.parametrize(
    ("key", "delta"),
    [("first_channel_id", -2), ("first_channel_id", 1), ("first_schema_id", -1),
     ("original_data_end", -1), ("original_data_end", 1)],
)
def test_a_flipped_digit_in_the_topolog_record_is_refused(
    tmp_path: Path, key: str, delta: int
) -> None:
    path = camera_log(tmp_path / "a.mcap")
    original = originals(path.read_bytes())
    annotate(path)
    _digit_lie(path, key, delta)
    refused_in_place(path, "topolog metadata")
    with pytest.raises(OutputError, match="topolog metadata"):
        annotate(path, output=tmp_path / "out.mcap")
    assert originals(path.read_bytes()) == original  # nothing lost either way


@pytest.mark.parametrize(
    ("lie", "match"),
    [
        ({"first_schema_id": -1}, "first_schema_id is '-1'"),
        ({"first_channel_id": 70000}, "first_channel_id is '70000'"),
        ({"original_statistics": "[1e400]"}, "original_statistics is unusable"),
        ({"original_statistics": '[1,1,1,1,1,1,1,1,[["x",1]]]'}, "original_statistics"),
        ({"original_data_crc": 12345}, "data CRC"),
        ({"original_tail_sha256": "zz"}, "SHA-256"),
        ({"original_data_end": "6.0"}, "original_data_end is '6.0'"),
    ],
)
def test_a_topolog_record_that_lies_is_refused_with_the_field_named(
    tmp_path: Path, lie: dict[str, object], match: str
) -> None:
    path = camera_log(tmp_path / "a.mcap")
    annotate(path)
    annotate(path, lie=lie)  # the second run writes the lie (its data is honest)
    refused_in_place(path, match)


def test_an_original_chunk_that_moved_is_never_cut_at_the_recorded_offset(
    annotated: Path,
) -> None:
    data = annotated.read_bytes()
    first_chunk = next(off for off, op, _ in records(data) if op == 0x06)
    # Another tool rewrote the log with one record more before the first chunk: every later
    # offset moved, the recorded original data end did not.
    annotated.write_bytes(insert_record(data, first_chunk, unknown_record()))
    before = originals(annotated.read_bytes())
    refused_in_place(annotated, "does not match its layout")
    assert originals(annotated.read_bytes()) == before


def test_reannotation_still_replaces_the_previous_run(annotated: Path) -> None:
    once = annotated.read_bytes()
    annotate(annotated)
    assert annotated.read_bytes() == once


# --------------------------------------------------------- 3. a length that lies, a corrupt chunk
def _message_index_offsets(data: bytes) -> list[int]:
    return [off for off, op, _ in records(data) if op == 0x07]


def test_a_message_index_whose_length_lies_is_never_cut_and_the_copy_keeps_everything(
    tmp_path: Path,
) -> None:
    path = camera_log(tmp_path / "no_summary.mcap", summary=False)
    data = path.read_bytes()
    all_before = originals(data)[1]
    path.write_bytes(set_length(data, _message_index_offsets(data)[3], 0))
    refused_in_place(path, "longer than its length field says.*never cuts")
    out = annotate(path, output=tmp_path / "out.mcap")
    assert indexed_by_summary(out) == all_before


def test_a_message_index_whose_array_length_is_damaged_loses_nothing_after_it(
    tmp_path: Path,
) -> None:
    # (fuzz seed 131, case 85: one byte of a message index's array length made the walk read on
    # from the array's supposed end, in the next chunk's bytes, and the copy kept nothing after
    # it; the record's own length still lands on the next record, and an index is rebuilt)
    path = camera_log(tmp_path / "no_summary.mcap", summary=False)
    data = bytearray(path.read_bytes())
    all_before = originals(bytes(data))[1]
    hit = _message_index_offsets(bytes(data))[3]
    struct.pack_into("<I", data, hit + 9 + 2, 0xC820)  # the records' byte length, after the id
    path.write_bytes(bytes(data))
    refused_in_place(path, "longer than its length field says.*never cuts")
    out = annotate(path, output=tmp_path / "out.mcap")
    assert indexed_by_summary(out) == all_before
    no_leftovers(tmp_path)


@pytest.mark.parametrize("damage", ["gzip", "zeros"])
def test_a_corrupt_chunk_in_a_log_without_summary_is_never_cut_and_never_indexed(
    tmp_path: Path, damage: str
) -> None:
    path = camera_log(tmp_path / "no_summary.mcap", summary=False)
    data = bytearray(path.read_bytes())
    chunks = [off for off, op, _ in records(bytes(data)) if op == 0x06]
    bad = chunks[1]
    name_at = bad + 9 + 28 + 4
    if damage == "gzip":
        data[name_at : name_at + 4] = b"gzip"
    else:
        (packed,) = struct.unpack_from("<Q", data, name_at + 4)
        data[name_at + 12 : name_at + 12 + packed] = bytes(packed)
    path.write_bytes(bytes(data))
    readable = originals(bytes(data))[1]
    refused_in_place(path, f"chunk at offset {bad} is corrupt.*never cuts")
    out = annotate(path, output=tmp_path / "out.mcap")
    assert readable <= indexed_by_summary(out)  # all that was readable, now through the index


# ------------------------------------------------------------------------------- 6. tracebacks
def _overrun_channel_topic(data: bytes) -> bytes:
    channel = next(off for off, op, _ in summary_records(data) if op == 0x04)
    out = bytearray(data)
    struct.pack_into("<I", out, channel + 9 + 4, 0xFFFF_FFF0)  # topic length past the record
    return bytes(out)


def test_a_summary_whose_inner_length_overruns_is_rebuilt_by_a_scan(tmp_path: Path) -> None:
    path = camera_log(tmp_path / "a.mcap")
    before = originals(path.read_bytes())
    path.write_bytes(_overrun_channel_topic(path.read_bytes()))
    with pytest.raises(OutputError, match="corrupt summary section .*length field runs past"):
        read_topolog_metadata(path)
    annotate(path)
    assert indexed_by_summary(path) == before[1]


def test_a_topolog_record_whose_inner_length_overruns_is_a_clean_error(annotated: Path) -> None:
    data = bytearray(annotated.read_bytes())
    at = data.rfind(struct.pack("<I", len("version")) + b"version")
    struct.pack_into("<I", data, at, 0)  # a key of length 0: the rest no longer parses
    annotated.write_bytes(bytes(data))
    refused_in_place(annotated, "metadata 'topolog' at offset .* is unreadable")


def test_statistics_near_two_to_the_64_saturate(tmp_path: Path) -> None:
    path = camera_log(tmp_path / "a.mcap")
    data = bytearray(path.read_bytes())
    stats = next(off for off, op, _ in summary_records(bytes(data)) if op == 0x0B)
    struct.pack_into("<Q", data, stats + 9, (1 << 64) - 2)
    path.write_bytes(bytes(data))
    annotate(path)
    with open(path, "rb") as f:
        summary = SeekingReader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == (1 << 64) - 1


# ---------------------------------------------------------------------------- 7. salvage
def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(start, end of its message indexes) of each chunk of a log written by the Writer."""
    recs = records(data)
    out = []
    for k, (off, op, length) in enumerate(recs):
        if op == 0x06:
            end = off + 9 + length
            for off2, op2, length2 in recs[k + 1 :]:
                if op2 != 0x07:
                    break
                end = off2 + 9 + length2
            out.append((off, end))
    return out


@pytest.mark.parametrize("where", ["first_chunk_indexes", "middle_indexes", "padded"])
def test_a_cut_log_copy_keeps_every_complete_chunk(tmp_path: Path, where: str) -> None:
    full = camera_log(tmp_path / "full.mcap").read_bytes()
    start, end = _chunks(full)[0 if where == "first_chunk_indexes" else 1]
    chunk_end = start + 9 + struct.unpack_from("<Q", full, start + 1)[0]
    cut = (chunk_end + end) // 2  # inside the chunk's message indexes: the chunk is complete
    data = full[:cut] + (bytes(4096) if where == "padded" else b"")
    path = tmp_path / "cut.mcap"
    path.write_bytes(data)
    expected = originals(full[:end])[1]  # every message of the chunks up to the cut one
    out = annotate(path, output=tmp_path / "out.mcap")
    assert path.read_bytes() == data
    assert indexed_by_summary(out) == expected and expected
    refused_in_place(path, "--output")
