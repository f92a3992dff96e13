"""Logs without a summary: the index is rebuilt by scanning; truncated logs are copied, not cut."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.stream_reader import StreamReader
from mcap.writer import IndexType, Writer

from tests.output.mcapgen import T0, make_ros2_mcap, snapshot
from topolog.errors import OutputError
from topolog.output import AnnotationSink, read_topolog_metadata


def make_summaryless(path: Path, *, chunked: bool = True) -> Path:
    """Chunks and message indexes, but no summary section (as some recorders write)."""
    with open(path, "wb") as f:
        w = Writer(
            f,
            index_types=IndexType.MESSAGE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
            chunk_size=1500,
            use_chunking=chunked,
        )
        w.start()
        sid = w.register_schema("S", "jsonschema", b'{"title": "S", "type": "object"}')
        a = w.register_channel("/a", "json", sid)
        b = w.register_channel("/b", "json", sid)
        for i in range(120):
            w.add_message(a, T0 + i * 1000, json.dumps({"i": i}).encode(), T0 + i * 1000, i)
            if i % 5 == 0:
                w.add_message(b, T0 + i * 1000 + 1, b'{"b": true}', T0 + i * 1000 + 2, i)
        w.add_attachment(T0, T0 + 1, "a.txt", "text/plain", b"attached")
        w.add_metadata("m", {"k": "v"})
        w.finish()
    return path


def streamed(path: Path) -> list[tuple[object, ...]]:
    """Messages in file order by a linear read (stops quietly at a truncation)."""
    out: list[tuple[object, ...]] = []
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if type(rec).__name__ == "Message":
                    out.append(
                        (rec.channel_id, rec.log_time, rec.publish_time, rec.sequence, rec.data)
                    )
        except Exception:  # noqa: BLE001 - the truncation point of a cut file
            pass
    return out


def _annotate(path: Path, output: Path | None = None) -> Path:
    with AnnotationSink.open(path, output=output, force=True) as sink:
        cid = sink.add_channel(
            "/topolog/a/place", schema_name="t", schema_data=b'{"title": "t", "type": "object"}'
        )
        for i in range(10):
            sink.write(cid, T0 + i * 7, b'{"place_id": 1}')
    return sink.path


def test_a_log_without_summary_is_indexed_and_annotated_in_place(tmp_path: Path) -> None:
    path = make_summaryless(tmp_path / "a.mcap")
    original = path.read_bytes()
    before = streamed(path)
    _annotate(path)
    meta = read_topolog_metadata(path)
    assert meta is not None
    cut = int(meta["original_data_end"])
    assert path.read_bytes()[:cut] == original[:cut]
    after = snapshot(path)  # through the rebuilt indexes
    assert [m[1:] for m in after.messages if m[0] in ("/a", "/b")] == before
    assert [a[0] for a in after.attachments] == ["a.txt"]
    assert ("m", (("k", "v"),)) in after.metadata
    once = path.read_bytes()
    _annotate(path)
    assert path.read_bytes() == once


@pytest.mark.foxglove_reader
def test_a_log_indexed_by_scanning_passes_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    foxglove_reader(_annotate(make_summaryless(tmp_path / "a.mcap")))


def test_messages_outside_chunks_are_refused(tmp_path: Path) -> None:
    path = make_summaryless(tmp_path / "a.mcap", chunked=False)
    original = path.read_bytes()
    with pytest.raises(OutputError, match="outside any chunk"):
        _annotate(path)
    assert path.read_bytes() == original


def test_a_truncated_log_is_refused_in_place(tmp_path: Path) -> None:
    full = make_ros2_mcap(tmp_path / "full.mcap").read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(full[: len(full) // 2])
    with pytest.raises(OutputError, match="--output"):
        _annotate(path)
    assert path.read_bytes() == full[: len(full) // 2]


@settings(
    max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(fraction=st.floats(0.05, 1.0))
def test_a_truncated_log_is_copied_with_every_complete_chunk(
    tmp_path_factory: pytest.TempPathFactory, fraction: float
) -> None:
    d = tmp_path_factory.mktemp("cut")
    full = make_ros2_mcap(d / "full.mcap")
    data = full.read_bytes()
    everything = streamed(full)
    cut = d / "cut.mcap"
    cut.write_bytes(data[: max(64, int(len(data) * fraction) - 1)])
    before = cut.read_bytes()
    out = _annotate(cut, output=d / "out.mcap")
    assert cut.read_bytes() == before
    snap = snapshot(out)
    original_ids = {cid for cid, ch in snap.channels.items() if not ch[0].startswith("/topolog/")}
    kept = [m for m in streamed(out) if m[0] in original_ids]
    assert kept == everything[: len(kept)]  # a prefix: nothing reordered, nothing invented
    readable = streamed(cut)
    # Everything a linear reader gets from the cut file is kept, except at most its last chunk
    # (whose message indexes may be cut short).
    assert len(kept) >= len(readable) - 30
    if fraction > 0.999:
        assert len(kept) == len(everything)


@pytest.mark.foxglove_reader
def test_a_truncated_log_copy_passes_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    data = make_ros2_mcap(tmp_path / "full.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])
    out = _annotate(cut, output=tmp_path / "out.mcap")
    assert "/cam/image/compressed" in foxglove_reader(out).stdout


def _without_repeated_channels(path: Path) -> tuple[Path, list[int]]:
    """Write a log whose summary has no channel or schema records.

    The writer does not repeat them there.
    """
    with open(path, "wb") as f:
        w = Writer(f, repeat_channels=False, repeat_schemas=False, chunk_size=1000)
        w.start()
        sid = w.register_schema("S", "jsonschema", b'{"title": "S", "type": "object"}')
        ids = [w.register_channel(f"/c{k}", "json", sid) for k in range(3)]
        for i in range(60):
            w.add_message(ids[i % 3], T0 + i, b'{"v": 1}', T0 + i, i)
        w.finish()
    return path, ids


def test_a_summary_without_channel_records_is_rebuilt_so_ids_never_clash(tmp_path: Path) -> None:
    path, ids = _without_repeated_channels(tmp_path / "norepeat.mcap")
    before = streamed(path)
    _annotate(path)
    snap = snapshot(path)
    topics = {cid: ch[0] for cid, ch in snap.channels.items()}
    assert {topics[k] for k in ids} == {"/c0", "/c1", "/c2"}  # originals, not ours
    assert "/topolog/a/place" in topics.values()
    assert [m[1:] for m in snap.messages if not m[0].startswith("/topolog/")] == before


@pytest.mark.foxglove_reader
def test_a_rebuilt_summary_passes_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    path, _ = _without_repeated_channels(tmp_path / "norepeat.mcap")
    foxglove_reader(_annotate(path))


@pytest.mark.parametrize("compression", ["zstd", "lz4", ""])
def test_the_copy_takes_a_chunk_as_sound_exactly_when_the_reader_does(compression: str) -> None:
    # the scan refused chunks claiming over 1 GiB that the reader (2 GiB) read: a copy left
    # their messages out
    import lz4.frame
    import zstandard

    from topolog.output.mcap_scan import CorruptChunk, decompress
    from topolog.recording.mcap import _CorruptChunk, _decompress

    records = b"records " * 64
    data = {"zstd": zstandard.ZstdCompressor().compress(records),
            "lz4": lz4.frame.compress(records), "": records}[compression]
    def outcome(function, error, claim):  # type: ignore[no-untyped-def]
        try:
            return function(compression, data, claim)
        except error as refused:
            return f"refused: {str(refused).removeprefix('it ')}"  # (the scan's sentence)

    # (claiming fewer than the records: zstd and none refuse it, lz4 stops at the claim and the
    # chunk's CRC refuses it)
    for claim in (len(records), len(records) - 1, (1 << 30) + 10, 1 << 31, (1 << 31) + 1):
        copied = outcome(decompress, CorruptChunk, claim)
        assert copied == outcome(_decompress, _CorruptChunk, claim)
        assert (copied == records) == (claim >= len(records) and claim <= 1 << 31)
