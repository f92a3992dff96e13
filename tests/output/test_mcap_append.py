"""AnnotationSink: original records survive, re-annotation is idempotent, failures roll back."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import Writer

from tests.output.mcapgen import (
    T0,
    make_plain_mcap,
    make_ros2_mcap,
    make_unindexed_mcap,
    snapshot,
)
from topolog.errors import OutputError
from topolog.output import AnnotationSink, faults, read_topolog_metadata, recover
from topolog.output.journal import journal_path, journal_temp_path

GIST_SCHEMA = json.dumps(
    {
        "title": "topolog.Test",
        "type": "object",
        "properties": {"values": {"type": "array", "items": {"type": "number"}}},
        "required": ["values"],
    }
).encode()

MAKERS: dict[str, Callable[[Path], Path]] = {
    "ros2": lambda p: make_ros2_mcap(p),
    "zstd": lambda p: make_plain_mcap(p, compression="zstd"),
    "lz4-datacrc": lambda p: make_plain_mcap(p, compression="lz4", data_crcs=True),
    "uncompressed": lambda p: make_plain_mcap(p, compression="none"),
}


def annotate(
    path: Path,
    *,
    n: int = 40,
    scale: float = 1.0,
    output: Path | None = None,
    force: bool = False,
    topics: tuple[str, ...] = ("gist", "place"),
) -> Path:
    """Append a few JSON channels for real, as the pipeline does it."""
    with AnnotationSink.open(path, output=output, force=force) as sink:
        ids = [
            sink.add_channel(
                f"/topolog/cam/{t}", schema_name="topolog.Test", schema_data=GIST_SCHEMA
            )
            for t in topics
        ]
        for i in range(n):
            for k, cid in enumerate(ids):
                values = [i * scale, k, -1.5]
                sink.write(cid, T0 + i * 100_000_000 + k, json.dumps({"values": values}).encode())
        sink.set_metadata(
            "topolog", {"version": "test", "parameters": json.dumps({"scale": scale})}
        )
    return sink.path


def _original_part(snap_messages: list[tuple[object, ...]]) -> list[tuple[object, ...]]:
    return [m for m in snap_messages if not str(m[0]).startswith("/topolog/")]


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_every_original_record_survives(tmp_path: Path, kind: str) -> None:
    path = MAKERS[kind](tmp_path / f"{kind}.mcap")
    original = path.read_bytes()
    before = snapshot(path)
    annotate(path)
    after = snapshot(path)
    meta = read_topolog_metadata(path)
    assert meta is not None
    cut = int(meta["original_data_end"])
    # The original data section is untouched byte for byte; only the tail changed.
    assert path.read_bytes()[:cut] == original[:cut]
    assert int(meta["original_size"]) == len(original)
    assert _original_part(after.messages) == before.messages
    assert sorted(m for m in after.streamed_messages if m[0] in before.channels) == sorted(
        before.streamed_messages
    )
    for cid, channel in before.channels.items():
        assert after.channels[cid] == channel
    for sid, schema in before.schemas.items():
        assert after.schemas[sid] == schema
    new_ids = set(after.channels) - set(before.channels)
    assert {after.channels[c][0] for c in new_ids} == {"/topolog/cam/gist", "/topolog/cam/place"}
    assert after.attachments == before.attachments
    assert [m for m in after.metadata if m[0] != "topolog"] == before.metadata
    assert sum(1 for m in after.messages if m[0] == "/topolog/cam/gist") == 40


@pytest.mark.foxglove_reader
@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_output_passes_the_foxglove_reader(
    tmp_path: Path, kind: str, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    path = annotate(MAKERS[kind](tmp_path / f"{kind}.mcap"))
    assert "/topolog/cam/gist" in foxglove_reader(path).stdout


def test_reannotating_twice_gives_the_same_bytes_as_once(tmp_path: Path) -> None:
    path = make_ros2_mcap(tmp_path / "a.mcap")
    annotate(path)
    once = path.read_bytes()
    annotate(path)
    assert path.read_bytes() == once
    # A different run in between is replaced, not accumulated.
    annotate(path, n=90, scale=3.0, topics=("gist", "place", "detector", "bubble"))
    assert len(path.read_bytes()) > len(once)
    annotate(path)
    assert path.read_bytes() == once


def test_reannotation_with_fewer_channels_drops_the_old_ones(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    before = snapshot(path)
    annotate(path, topics=("gist", "place", "detector"))
    annotate(path, topics=("gist",))
    after = snapshot(path)
    topics = {c[0] for c in after.channels.values()}
    assert "/topolog/cam/detector" not in topics and "/topolog/cam/gist" in topics
    assert _original_part(after.messages) == before.messages
    assert [m[0] for m in after.metadata].count("topolog") == 1


def test_output_copy_leaves_the_input_untouched(tmp_path: Path) -> None:
    path = make_ros2_mcap(tmp_path / "in.mcap")
    original = path.read_bytes()
    stat = os.stat(path)
    out = annotate(path, output=tmp_path / "out.mcap")
    assert out == tmp_path / "out.mcap"
    assert path.read_bytes() == original
    assert os.stat(path).st_mtime_ns == stat.st_mtime_ns
    # The copy is exactly what an in-place append gives.
    annotate(path)
    assert out.read_bytes() == path.read_bytes()
    with pytest.raises(OutputError, match="exists; pass --force"):
        annotate(tmp_path / "in.mcap", output=out)
    annotate(tmp_path / "in.mcap", output=out, force=True, n=3)
    assert len(out.read_bytes()) < len(path.read_bytes())
    assert not list(tmp_path.glob(".*topolog-tmp"))


def test_copy_of_an_annotated_log_holds_the_original_plus_new_data(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "in.mcap")
    annotate(path, topics=("detector",))
    out = annotate(path, output=tmp_path / "out.mcap")
    topics = {c[0] for c in snapshot(out).channels.values()}
    assert "/topolog/cam/detector" not in topics and "/topolog/cam/gist" in topics


def test_exception_inside_the_block_leaves_the_file_untouched(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    original = path.read_bytes()
    with pytest.raises(RuntimeError, match="pipeline failed"):
        with AnnotationSink.open(path) as sink:
            cid = sink.add_channel("/topolog/x", schema_name="t", schema_data=GIST_SCHEMA)
            sink.write(cid, T0, b'{"values": []}')
            raise RuntimeError("pipeline failed")
    assert path.read_bytes() == original
    annotate(path)  # the lock was released


def test_interrupt_during_commit_restores_the_original(tmp_path: Path, monkeypatch) -> None:
    path = make_ros2_mcap(tmp_path / "a.mcap")
    annotate(path)
    annotated = path.read_bytes()

    def interrupt(step: str) -> None:
        if step == "tail_written":
            raise KeyboardInterrupt

    for module in ("topolog.output.mcap_append", "topolog.output.journal"):
        monkeypatch.setattr(f"{module}.checkpoint", interrupt)
    with pytest.raises(KeyboardInterrupt):
        annotate(path, n=80, scale=2.0)
    assert path.read_bytes() == annotated
    assert not journal_path(path).exists()


def test_failure_while_writing_the_journal_leaves_the_log_untouched(
    tmp_path: Path, monkeypatch
) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    original = path.read_bytes()

    def disk_full(step: str) -> None:
        if step == "journal_header":
            raise OSError(28, "No space left on device")

    monkeypatch.setattr("topolog.output.journal.checkpoint", disk_full)
    with pytest.raises(OutputError, match="No space left on device"):
        annotate(path)
    assert path.read_bytes() == original
    assert not journal_temp_path(path).exists() and not journal_path(path).exists()


def test_second_writer_is_refused_while_the_first_holds_the_lock(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    sink = AnnotationSink.open(path)
    try:
        with pytest.raises(
            OutputError, match=rf"being annotated by another process \(pid {os.getpid()}\?\)"
        ):
            AnnotationSink.open(path)
        assert recover(path) == "nothing to recover"  # no journal yet: nothing to do, no lock
        journal_temp_path(path).write_bytes(b"TPLGJNL1 half")  # the appender's, being written
        with pytest.raises(OutputError, match="being annotated"):
            recover(path)
        assert journal_temp_path(path).exists()
    finally:
        sink.rollback()
        journal_temp_path(path).unlink(missing_ok=True)
    assert recover(path) == "nothing to recover"


def test_recover_outcomes(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    original = path.read_bytes()
    assert recover(path) == "nothing to recover"
    journal_temp_path(path).write_bytes(b"TPLGJNL1 half")
    assert recover(path) == "discarded incomplete journal"
    assert path.read_bytes() == original
    # A damaged journal over a complete log: the log is the good copy.
    journal_path(path).write_bytes(b"TPLGJNL1" + b"\0" * 200)
    assert recover(path) == "discarded incomplete journal"
    assert path.read_bytes() == original and not journal_path(path).exists()


def test_damaged_journal_over_a_broken_log_is_refused(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    with open(path, "r+b") as f:
        f.truncate(os.path.getsize(path) - 100)
    journal_path(path).write_bytes(b"garbage")
    with pytest.raises(OutputError, match="damaged journal"):
        recover(path)
    assert journal_path(path).exists()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.write_bytes(b"not an mcap at all, just text" * 10) and p, "not an MCAP"),
        (lambda p: p.write_bytes(b"") and p, "too small"),
    ],
    ids=["not-mcap", "empty"],
)
def test_unusable_inputs_are_refused_and_never_written(tmp_path: Path, make, message: str) -> None:
    path = tmp_path / "bad.mcap"
    make(path)
    original = path.read_bytes()
    with pytest.raises(OutputError, match=message):
        annotate(path)
    with pytest.raises(OutputError, match=message):
        annotate(path, output=tmp_path / "out.mcap")
    assert path.read_bytes() == original
    assert not (tmp_path / "out.mcap").exists()


def test_chunks_without_message_indexes_are_refused_in_place_and_rewritten_in_a_copy(
    tmp_path: Path,
) -> None:
    path = make_unindexed_mcap(tmp_path / "bad.mcap")
    original = path.read_bytes()
    with pytest.raises(OutputError, match="has no message index.*never cuts"):
        annotate(path)
    assert path.read_bytes() == original
    out = annotate(path, output=tmp_path / "out.mcap")
    assert path.read_bytes() == original
    snap = snapshot(out)  # through the new chunk and message indexes
    assert [(m[0], m[2], m[5]) for m in snap.messages if m[0] == "/x"] == [
        ("/x", T0 + i, b"{}") for i in range(5)
    ]


def _metadata_only(path: Path) -> Path:
    """Append one channel without messages, and the metadata record."""
    with AnnotationSink.open(path) as sink:
        sink.add_channel("/topolog/empty", schema_name="t", schema_data=GIST_SCHEMA)
        sink.set_metadata("topolog", {"version": "x"})
    return path


def test_metadata_only_append_keeps_the_log_and_adds_the_channel(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    before = snapshot(path)
    after = snapshot(_metadata_only(path))
    assert after.messages == before.messages and after.streamed_messages == before.streamed_messages
    assert {c[0] for c in after.channels.values()} == {
        *(c[0] for c in before.channels.values()), "/topolog/empty"
    }
    assert read_topolog_metadata(path)["version"] == "x"  # type: ignore[index]


@pytest.mark.foxglove_reader
def test_metadata_only_append_passes_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    foxglove_reader(_metadata_only(make_plain_mcap(tmp_path / "a.mcap")))


def test_reserved_metadata_keys_and_unknown_channels_are_rejected(tmp_path: Path) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    with AnnotationSink.open(path) as sink:
        with pytest.raises(ValueError, match="written by the sink"):
            sink.set_metadata("topolog", {"original_data_end": "0"})
        with pytest.raises(ValueError, match="unknown channel"):
            sink.write(1, T0, b"{}")  # an original channel id, not ours
        cid = sink.add_channel("/topolog/a", schema_name="t", schema_data=GIST_SCHEMA)
        with pytest.raises(ValueError, match="already added"):
            sink.add_channel("/topolog/a", schema_name="t", schema_data=GIST_SCHEMA)
        sink.write(cid, T0, b'{"values": [1]}')
    assert read_topolog_metadata(make_plain_mcap(tmp_path / "b.mcap")) is None


# Every checkpoint once, printing each step it got past. In a process of its own: a hook that
# misfired would SIGKILL whatever runs it, and here that is not pytest.
_EVERY_CHECKPOINT = """
from topolog.output import faults
for step in faults.STEPS:
    faults.checkpoint(step)
    print(step, flush=True)
"""


def _run_every_checkpoint(**env: str) -> subprocess.subprocess.CompletedProcess[str]:
    base = {k: v for k, v in os.environ.items() if k not in (faults.KILL_AT_ENV, faults.SLOW_ENV)}
    return subprocess.run(
        [sys.executable, "-c", _EVERY_CHECKPOINT],
        env={**base, **env}, capture_output=True, text=True, timeout=60,
    )


def test_fault_hook_is_inert_without_the_environment_variable() -> None:
    done = _run_every_checkpoint()
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == list(faults.STEPS)


def test_fault_hook_kills_at_the_named_step_and_not_before() -> None:
    # The other half of the contract, so that a hook that never fires cannot pass the test above.
    killed = _run_every_checkpoint(**{faults.KILL_AT_ENV: "truncated"})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    steps = list(faults.STEPS)
    assert killed.stdout.split() == steps[: steps.index("truncated")]


messages_strategy = st.lists(
    st.tuples(st.integers(0, 2), st.integers(0, 10**12), st.binary(max_size=40)),
    min_size=0,
    max_size=60,
    unique_by=lambda m: (m[0], m[1]),
)


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(messages=messages_strategy, chunk_size=st.sampled_from([64, 1000, 1 << 20]))
def test_messages_read_back_in_time_order_whatever_the_write_order(
    tmp_path_factory: pytest.TempPathFactory,
    messages: list[tuple[int, int, bytes]],
    chunk_size: int,
) -> None:
    base = make_plain_mcap(tmp_path_factory.mktemp("h") / "a.mcap", n=20)
    results = []
    for order in (messages, messages[::-1]):
        path = base.with_name(f"x{len(results)}.mcap")
        path.write_bytes(base.read_bytes())
        with AnnotationSink.open(path, chunk_size=chunk_size) as sink:
            ids = [
                sink.add_channel(
                    f"/topolog/c{k}",
                    schema_name="",
                    schema_data=b"",
                    message_encoding="application/octet-stream",
                )
                for k in range(3)
            ]
            for k, t, data in order:
                sink.write(ids[k], T0 + t, data)
        results.append(path.read_bytes())
        got = [
            (m[1] - ids[0], m[2] - T0, m[5])
            for m in snapshot(path).messages
            if str(m[0]).startswith("/topolog/")
        ]
        assert sorted(got, key=lambda m: (m[1], m[0])) == sorted(
            messages, key=lambda m: (m[1], m[0])
        )
    assert results[0] == results[1]


def test_a_topolog_record_not_written_by_the_sink_is_kept_as_original_data(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        ch = w.register_channel("/x", "json", 0)
        w.add_message(ch, T0, b"{}", T0)
        w.add_metadata("topolog", {"note": "a user's own record"})
        w.finish()
    before = snapshot(path)
    annotate(path)
    after = snapshot(path)
    assert after.metadata[0] == ("topolog", (("note", "a user's own record"),))
    assert _original_part(after.messages) == before.messages
    annotate(path)  # and re-annotation finds the sink's own record, not the user's
    assert [m[0] for m in snapshot(path).metadata] == ["topolog", "topolog"]


def test_an_annotated_log_rewritten_by_another_tool_is_not_cut(tmp_path: Path) -> None:
    path = annotate(make_plain_mcap(tmp_path / "a.mcap"))
    rewritten = tmp_path / "rewritten.mcap"
    with open(path, "rb") as src, open(rewritten, "wb") as dst:
        reader = make_reader(src)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(dst, chunk_size=2048)
        w.start()
        ids = {}
        for cid, c in sorted(summary.channels.items()):
            sid = 0
            if c.schema_id:
                s = summary.schemas[c.schema_id]
                sid = w.register_schema(s.name, s.encoding, s.data)
            ids[cid] = w.register_channel(c.topic, c.message_encoding, sid, c.metadata)
        for _, c, m in reader.iter_messages():
            w.add_message(ids[c.id], m.log_time, m.data, m.publish_time, m.sequence)
        for md in reader.iter_metadata():
            w.add_metadata(md.name, md.metadata)
        w.finish()
    original = rewritten.read_bytes()
    with pytest.raises(OutputError, match="does not match its layout"):
        annotate(rewritten)
    assert rewritten.read_bytes() == original
