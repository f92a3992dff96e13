"""Sidecar output (issue 15 item 2): the log untouched, topolog's channels in a file of its own."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from subprocess import CompletedProcess

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from tests.output.badlogs import camera_log
from topolog.annotate.job import annotate_log
from topolog.batch import run_batch
from topolog.channels.read import read_results
from topolog.cli import app
from topolog.errors import OutputError
from topolog.evaluation.logs import annotations_of, load_results
from topolog.output import read_topolog_metadata
from topolog.output.journal import journal_path
from topolog.output.sidecar import IDENTITY_KEYS, sidecar_path
from topolog.pipeline import RunSpec

runner = CliRunner()


def topolog_messages(path: Path) -> dict[str, list[tuple[int, int, int, bytes]]]:
    """Every message of a /topolog/ channel: (channel id, log time, publish time, data) by topic."""
    out: dict[str, list[tuple[int, int, int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic.startswith("/topolog/"):
                out.setdefault(channel.topic, []).append(
                    (channel.id, message.log_time, message.publish_time, bytes(message.data)))
    return out


def one_line(output: str) -> str:
    lines = [line for line in output.splitlines() if line.strip()]
    assert len(lines) == 1, output
    assert "Traceback" not in output
    return lines[0]


@pytest.fixture(scope="module")
def annotated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """One small log annotated twice: with a sidecar, and (a copy of it) in place."""
    folder = tmp_path_factory.mktemp("sidecar")
    log = camera_log(folder / "run.mcap", frames=24)
    in_place = folder / "in_place.mcap"
    shutil.copy(log, in_place)
    before = folder / "before.bin"
    shutil.copy(log, before)
    result = annotate_log(log, sidecar=True, progress=False)
    annotate_log(in_place, progress=False)
    return {"log": log, "sidecar": Path(result.output), "in_place": in_place, "before": before}


def test_the_log_is_untouched_and_the_sidecar_is_named_after_its_whole_name(
    annotated: dict[str, Path],
) -> None:
    assert annotated["log"].read_bytes() == annotated["before"].read_bytes()
    assert annotated["sidecar"] == annotated["log"].parent / "run.mcap.topolog.mcap"
    assert annotated["sidecar"] == sidecar_path(annotated["log"])
    assert not list(annotated["log"].parent.glob("*.tmp"))


def test_the_sidecar_holds_only_topolog_channels_and_the_in_place_messages_byte_for_byte(
    annotated: dict[str, Path],
) -> None:
    with open(annotated["sidecar"], "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    assert summary.channels and all(c.topic.startswith("/topolog/")
                                    for c in summary.channels.values())
    ours, theirs = topolog_messages(annotated["sidecar"]), topolog_messages(annotated["in_place"])
    assert sorted(ours) == sorted(theirs)
    assert sum(len(v) for v in ours.values()) > 100
    assert ours == theirs  # same channel ids, times and bytes


def test_the_sidecar_record_is_the_in_place_one_plus_what_it_is_of(
    annotated: dict[str, Path],
) -> None:
    side = read_topolog_metadata(annotated["sidecar"])
    place = read_topolog_metadata(annotated["in_place"])
    assert side is not None and place is not None
    extra = {k: side[k] for k in set(side) - set(place)}
    assert sorted(extra) == sorted(IDENTITY_KEYS)
    assert extra["kind"] == "sidecar" and extra["log"] == "run.mcap"
    assert int(extra["log_size"]) == annotated["log"].stat().st_size
    assert {k: side[k] for k in place if k != "input"} == {k: v for k, v in place.items()
                                                           if k != "input"}


def test_evaluate_reads_the_sidecar_beside_the_log(annotated: dict[str, Path]) -> None:
    assert annotations_of(annotated["log"]) == annotated["sidecar"]
    side = read_results(annotations_of(annotated["log"]))
    place = read_results(annotated["in_place"])
    for camera, results in side.cameras.items():
        assert results.events == place.cameras[camera].events
    loaded = load_results(annotated["log"])
    assert loaded.source == "channels"  # read back, not computed: the log itself has no channels
    assert read_topolog_metadata(annotated["log"]) is None


def test_a_sidecar_of_another_version_of_the_log_is_refused(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    annotate_log(log, sidecar=True, progress=False, spec=None)
    annotate_log(log, progress=False)  # in place: the log's tail (and digest) change
    with pytest.raises(OutputError, match="sidecar of another version"):
        annotations_of(log)
    (tmp_path / "run.truth.csv").write_text("start_ns,end_ns,label,kind\n"
                                            "0,2000000000000000000,yard,place\n")
    result = runner.invoke(app, ["evaluate", str(log)])
    assert result.exit_code == 2
    line = one_line(result.output)
    assert "run.mcap.topolog.mcap" in line and "another version" in line


def test_annotating_again_replaces_the_sidecar_and_a_stale_one_is_redone(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    first = annotate_log(log, sidecar=True, progress=False)
    data = Path(first.output).read_bytes()
    again = annotate_log(log, sidecar=True, progress=False, skip_if_current=True)
    assert again.skipped
    annotate_log(log, sidecar=True, progress=False)  # replaced without --force, same bytes
    assert Path(first.output).read_bytes() == data
    with open(log, "ab") as f:  # the log changes: its sidecar is no longer current
        f.write(b"\0")
    redone = annotate_log(log, sidecar=True, progress=False, skip_if_current=True)
    assert not redone.skipped
    assert annotations_of(log) == Path(first.output)


def test_a_run_with_another_depth_pairing_is_not_skipped(tmp_path: Path) -> None:
    # batch resumes with skip_if_current: a log annotated with depth must be redone when the
    # run asks for none (bubble space reads the depth), and skipped when asked the same again
    log = camera_log(tmp_path / "run.mcap", frames=12)
    annotate_log(log, sidecar=True, progress=False)
    assert annotate_log(log, sidecar=True, progress=False, skip_if_current=True).skipped
    other = RunSpec(depth=None)
    assert not annotate_log(log, other, sidecar=True, progress=False, skip_if_current=True).skipped
    assert annotate_log(log, other, sidecar=True, progress=False, skip_if_current=True).skipped


def test_a_file_of_another_kind_at_the_sidecar_name_is_kept_without_force(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    other = sidecar_path(log)
    assert isinstance(other, Path)
    shutil.copy(log, other)  # an MCAP that is not a sidecar (a copy, a converted bag, ...)
    kept = other.read_bytes()
    result = runner.invoke(app, ["annotate", str(log), "--sidecar", "--no-progress"])
    assert result.exit_code == 2
    assert "is not a topolog sidecar" in one_line(result.output)
    assert other.read_bytes() == kept
    result = runner.invoke(app, ["annotate", str(log), "--sidecar", "--force", "--no-progress"])
    assert result.exit_code == 0, result.output
    assert (read_topolog_metadata(other) or {}).get("kind") == "sidecar"


def test_another_logs_sidecar_is_kept_without_force(tmp_path: Path) -> None:
    ours, theirs = (camera_log(tmp_path / n, frames=12) for n in ("ours.mcap", "theirs.mcap"))
    first = runner.invoke(app, ["annotate", str(theirs), "--sidecar", "--no-progress"])
    assert first.exit_code == 0, first.output
    side = sidecar_path(theirs)
    assert isinstance(side, Path)
    kept = side.read_bytes()
    args = ["annotate", str(ours), "--sidecar", "-o", str(side), "--no-progress"]
    result = runner.invoke(app, args)
    assert result.exit_code == 2
    assert "is the topolog sidecar of another log (theirs.mcap)" in one_line(result.output)
    assert side.read_bytes() == kept
    assert runner.invoke(app, [*args, "--force"]).exit_code == 0


def test_a_copy_is_never_written_at_the_logs_sidecar_name(tmp_path: Path) -> None:
    # evaluate and merge would then read a whole copy as the sidecar, and refuse it
    log = camera_log(tmp_path / "run.mcap", frames=12)
    side = sidecar_path(log)
    result = runner.invoke(app, ["annotate", str(log), "-o", str(side), "--force",
                                 "--no-progress"])
    assert result.exit_code == 2 and "is the name of the log's sidecar" in one_line(result.output)
    assert not Path(side).exists()


def test_annotate_json_says_sidecar(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    result = runner.invoke(app, ["annotate", str(log), "--sidecar", "--json", "--no-progress",
                                 "--method", "gist"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output[result.output.index("{"):])
    assert summary["sidecar"] and not summary["in_place"]
    assert summary["output"].endswith("run.mcap.topolog.mcap")


@pytest.mark.foxglove_reader
def test_the_sidecar_passes_the_foxglove_reader(
    annotated: dict[str, Path], foxglove_reader: Callable[..., CompletedProcess[str]],
) -> None:
    foxglove_reader(annotated["sidecar"])


def test_batch_sidecars_into_an_output_folder_and_resume(tmp_path: Path) -> None:
    fleet = tmp_path / "fleet"
    fleet.mkdir()
    for name in ("a", "b"):
        camera_log(fleet / f"{name}.mcap", frames=12)
    before = {p.name: p.read_bytes() for p in fleet.iterdir()}
    out = tmp_path / "out"
    first = run_batch([fleet], RunSpec(method="gist"), jobs=1, sidecar=True, output_dir=out,
                      progress=False)
    assert [r.status for r in first.rows] == ["ok", "ok"]
    assert sorted(p.name for p in out.iterdir()) == ["a.mcap.topolog.mcap",
                                                    "b.mcap.topolog.mcap"]
    assert {p.name: p.read_bytes() for p in fleet.iterdir()} == before  # logs untouched
    again = run_batch([fleet], RunSpec(method="gist"), jobs=1, sidecar=True, output_dir=out,
                      progress=False)
    assert [r.status for r in again.rows] == ["skipped", "skipped"]


def test_a_log_with_an_unfinished_append_is_refused_and_left_as_it_is(tmp_path: Path) -> None:
    log = camera_log(tmp_path / "run.mcap", frames=12)
    journal = journal_path(log)
    journal.write_bytes(b"an interrupted append's journal")
    before = log.read_bytes()
    result = runner.invoke(app, ["annotate", str(log), "--sidecar", "--no-progress"])
    assert result.exit_code == 2
    assert "topolog recover" in one_line(result.output)
    assert log.read_bytes() == before and journal.exists()  # a sidecar run never writes the log
    assert not Path(sidecar_path(log)).exists()

