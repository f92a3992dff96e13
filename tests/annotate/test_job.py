"""End to end: `topolog annotate` on the bundled recordings, through the CLI."""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest
from mcap.reader import make_reader
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.cli import app
from topolog.output import read_topolog_metadata
from topolog.pipeline.params import Parameters

runner = CliRunner()
Copy = Callable[[str], Path]


def _records(path: Path) -> dict[str, object]:
    """Every message (topic, log/publish time, sequence, bytes), schema, channel and metadata."""
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        messages = [
            (channel.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _, channel, m in reader.iter_messages(log_time_order=False)
        ]
        summary = reader.get_summary()
        assert summary is not None
        channels = {(c.topic, c.message_encoding, tuple(c.metadata.items()))
                    for c in summary.channels.values()}
        schemas = {(s.name, s.encoding, s.data) for s in summary.schemas.values()}
        metadata = {(m.name, tuple(sorted(m.metadata.items()))) for m in reader.iter_metadata()}
        attachments = {(a.name, a.data) for a in reader.iter_attachments()}
    return {"messages": messages, "channels": channels, "schemas": schemas,
            "metadata": metadata, "attachments": attachments}


def _originals(records: dict[str, object]) -> dict[str, object]:
    """Keep the records that are not topolog's own."""
    out = dict(records)
    out["messages"] = sorted(m for m in records["messages"] if not m[0].startswith("/topolog/"))
    out["channels"] = {c for c in records["channels"] if not c[0].startswith("/topolog/")}
    out["metadata"] = {m for m in records["metadata"] if m[0] != "topolog"}
    out["schemas"] = {s for s in records["schemas"]
                      if not s[0].startswith(("topolog.", "foxglove."))}
    return out


def _topics(path: Path) -> dict[str, int]:
    counts: dict[str, int] = {}
    for topic, *_ in _records(path)["messages"]:  # type: ignore[misc]
        counts[topic] = counts.get(topic, 0) + 1
    return counts


@pytest.fixture(scope="module")
def in_place(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, object], str]:
    """office_pano annotated in place once: (the log, its records before, the command's output)."""
    log = tmp_path_factory.mktemp("in_place") / "office_pano.mcap"
    shutil.copy2(FIXTURES / "office_pano.mcap", log)
    before = _records(log)
    result = runner.invoke(app, ["annotate", str(log), "--no-progress"])
    assert result.exit_code == 0, result.output
    return log, before, result.output


def test_in_place_keeps_every_original_record_and_is_idempotent(
    in_place: tuple[Path, dict[str, object], str], tmp_path: Path
) -> None:
    log, before, output = in_place
    assert "appended in place" in output
    after = _records(log)
    original = _originals(before)
    original["messages"] = sorted(original["messages"])  # type: ignore[type-var]
    assert _originals(after) == original
    assert before["schemas"] <= after["schemas"]  # type: ignore[operator]

    counts = _topics(log)
    camera = "/camera/image/compressed"
    frames = counts[camera]
    prefix = f"/topolog{camera}"
    for suffix in ("gist", "bubble", "detector", "place", "place_overlay"):
        assert counts[f"{prefix}/{suffix}"] == frames, suffix
    assert counts[f"{prefix}/change_points"] >= 1
    assert counts[f"{prefix}/place_graph"] >= 2

    # re-annotating replaces, it does not grow the file (on a copy: the module's log stays as is)
    once = log.read_bytes()
    again = tmp_path / log.name
    again.write_bytes(once)
    result = runner.invoke(app, ["annotate", str(again), "--no-progress"])
    assert result.exit_code == 0, result.output
    assert again.read_bytes() == once


@pytest.mark.foxglove_reader
def test_in_place_output_passes_the_foxglove_reader(
    in_place: tuple[Path, dict[str, object], str], foxglove_reader: Callable[..., object]
) -> None:
    log, _, _ = in_place
    foxglove_reader(log)


def test_output_copy_leaves_the_input_untouched_and_records_parameters(
    fixture_copy: Copy, tmp_path: Path
) -> None:
    log = fixture_copy("office_pano.mcap")
    original = log.read_bytes()
    out = tmp_path / "annotated.mcap"
    result = runner.invoke(
        app,
        ["annotate", str(log), "-o", str(out), "--method", "gist", "-p", "kalman.nu=0.8",
         "--json"],
    )
    assert result.exit_code == 0, result.output
    assert log.read_bytes() == original
    summary = json.loads(result.output)
    assert summary["output"] == str(out) and not summary["in_place"]
    assert set(summary["streams"][0]["methods"]) == {"gist"}
    stream = summary["streams"][0]
    assert stream["frames"] == 210 and stream["stats"]["frames_decoded"] == 210
    assert stream["stats"]["frames_skipped"] == 0
    meta = read_topolog_metadata(out)
    assert meta is not None
    parameters = json.loads(meta["parameters"])
    assert parameters["kalman"]["nu"] == 0.8
    defaults = Parameters().resolved()
    assert parameters["kalman"]["window"] == defaults["kalman"]["window"]  # defaults recorded too
    assert parameters["bubble_detector"] == defaults["bubble_detector"]
    assert int(meta["original_data_end"]) < len(original)
    # a second run into an existing output needs --force
    again = runner.invoke(app, ["annotate", str(log), "-o", str(out)])
    assert again.exit_code == 2 and "--force" in again.output


@pytest.fixture(scope="module", params=["office_ros1.bag", "office_rosbag2"])
def annotated_bag(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[Path, bytes], Path]:
    """Annotate a bag (ROS 1 file or rosbag2 folder) once: (bag, its files before, output)."""
    name = request.param
    source = FIXTURES / name
    log = tmp_path_factory.mktemp("bag") / name
    if source.is_dir():
        shutil.copytree(source, log)
    else:
        shutil.copy2(source, log)
    files_before = {p: p.read_bytes() for p in ([log] if log.is_file() else log.iterdir())}
    result = runner.invoke(app, ["annotate", str(log), "--no-progress"])
    assert result.exit_code == 0, result.output
    return log, files_before, log.parent / f"{Path(name).stem}.topolog.mcap"


def test_bags_are_never_modified_and_get_a_topolog_mcap(
    annotated_bag: tuple[Path, dict[Path, bytes], Path],
) -> None:
    log, files_before, out = annotated_bag
    assert {p: p.read_bytes() for p in files_before} == files_before
    assert sorted(log.parent.iterdir()) == sorted([log, out])  # no leftovers beside the bag
    if log.is_dir():
        assert sorted(log.iterdir()) == sorted(files_before)
    assert out.is_file()
    counts = _topics(out)
    assert "/ground_truth/place" in counts  # the converted recording is all there
    assert any(t.endswith("/gist") for t in counts)


def test_annotating_a_bag_again_replaces_its_own_conversion_only(
    annotated_bag: tuple[Path, dict[Path, bytes], Path], tmp_path: Path
) -> None:
    # as annotating an MCAP log again replaces its annotations: the same bytes, no --force
    log, files_before, out = annotated_bag
    first = out.read_bytes()
    again = runner.invoke(app, ["annotate", str(log), "--no-progress"])
    assert again.exit_code == 0, again.output
    assert out.read_bytes() == first
    # at another bag's default name it is another bag's conversion: kept without --force
    other = tmp_path / (f"other{log.suffix}" if log.is_file() else "other")
    if log.is_dir():
        shutil.copytree(log, other)
    else:
        shutil.copy2(log, other)
    theirs = tmp_path / "other.topolog.mcap"
    shutil.copy2(out, theirs)
    refused = runner.invoke(app, ["annotate", str(other), "--no-progress"])
    assert refused.exit_code == 2 and "pass --force" in refused.output
    assert theirs.read_bytes() == first
    theirs.write_text("a file of the user's")
    refused = runner.invoke(app, ["annotate", str(other), "--no-progress"])
    assert refused.exit_code == 2 and theirs.read_text() == "a file of the user's"


def test_commands_that_read_annotations_find_a_bags_conversion(
    annotated_bag: tuple[Path, dict[Path, bytes], Path], tmp_path: Path
) -> None:
    log, _, out = annotated_bag
    layout = runner.invoke(app, ["layout", str(log), "-o", str(tmp_path / "layout.json")])
    assert layout.exit_code == 0, layout.output
    scored = runner.invoke(app, ["evaluate", str(log)])
    assert scored.exit_code == 0 and "results channels" in scored.output  # read, not re-run
    # a bag not annotated: said so, with where its annotations would be
    bare = tmp_path / log.name
    if log.is_dir():
        shutil.copytree(log, bare)
    else:
        shutil.copy2(log, bare)
    for args in (["layout", str(bare)], ["diff", str(bare), str(log)]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2
        assert f"not annotated: 'topolog annotate' writes its annotations to {out.name}" in (
            result.output)


@pytest.mark.foxglove_reader
def test_bag_output_passes_the_foxglove_reader(
    annotated_bag: tuple[Path, dict[Path, bytes], Path], foxglove_reader: Callable[..., object]
) -> None:
    _, _, out = annotated_bag
    foxglove_reader(out)


def test_realtime_reports_latency_and_delays(fixture_copy: Copy) -> None:
    log = fixture_copy("office_pano.mcap")
    result = runner.invoke(
        app, ["annotate", str(log), "--method", "gist", "--realtime", "--speed", "200", "--json"]
    )
    assert result.exit_code == 0, result.output
    stream = json.loads(result.output)["streams"][0]
    realtime = stream["realtime"]
    assert realtime["latency_median_ms"] > 0
    assert realtime["latency_p99_ms"] >= realtime["latency_median_ms"]
    assert realtime["speed"] == 200 and isinstance(realtime["kept_up"], bool)
    for cp in stream["change_points"]:
        assert cp["delay_frames"] >= 0 and cp["delay_s"] >= 0


def test_bad_inputs_fail_with_one_line_and_write_nothing(
    fixture_copy: Copy, tmp_path: Path
) -> None:
    log = fixture_copy("office_pano.mcap")
    original = log.read_bytes()
    result = runner.invoke(app, ["annotate", str(log), "--camera", "/no/such/camera"])
    assert result.exit_code == 2
    assert "/no/such/camera" in result.output and "Traceback" not in result.output
    assert log.read_bytes() == original

    result = runner.invoke(app, ["annotate", str(log), "-p", "kalman.nu=wide"])
    assert result.exit_code == 2 and "kalman.nu" in result.output

    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(original[: len(original) // 2])
    cut = truncated.read_bytes()
    result = runner.invoke(app, ["annotate", str(truncated)])
    assert result.exit_code == 2, result.output
    assert str(truncated) in result.output
    assert truncated.read_bytes() == cut
    assert sorted(p.name for p in tmp_path.iterdir()) == ["office_pano.mcap", "truncated.mcap"]

    no_images = fixture_copy("real/rosbag2/talker_sqlite3")
    result = runner.invoke(app, ["annotate", str(no_images)])
    assert result.exit_code == 2 and "no image stream" in result.output
    assert not (tmp_path / "talker_sqlite3.topolog.mcap").exists()


def test_thread_count_changes_nothing_in_the_output(fixture_copy: Copy, tmp_path: Path) -> None:
    # decode_workers is an execution option: not recorded, and the bytes are the same.
    log = fixture_copy("office_pano.mcap")
    outs = []
    for workers in ("0", "2"):
        out = tmp_path / f"w{workers}.mcap"
        result = runner.invoke(
            app, ["annotate", str(log), "-o", str(out), "-p", f"pipeline.decode_workers={workers}"]
        )
        assert result.exit_code == 0, result.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_a_camera_named_twice_is_annotated_once(fixture_copy: Copy, tmp_path: Path) -> None:
    # With or without its leading slash, the same stream: its channels are written once (naming
    # it twice was a traceback, "channel ... was already added"), and the output is the one
    # of naming it once.
    log = fixture_copy("office_pano.mcap")
    outs = []
    for cameras in (["/camera/image/compressed"],
                    ["/camera/image/compressed", "camera/image/compressed"]):
        out = tmp_path / f"cameras{len(cameras)}.mcap"
        args = [a for camera in cameras for a in ("--camera", camera)]
        result = runner.invoke(app, ["annotate", str(log), "-o", str(out), "--method", "gist",
                                     *args])
        assert result.exit_code == 0, result.output
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_summary_counts_corrupt_frames(fixture_copy: Copy) -> None:
    # The RGB-D fixture has corrupt JPEGs (its nuisance CSV lists them): skipped and counted.
    log = fixture_copy("office_rgbd.mcap")
    result = runner.invoke(app, ["annotate", str(log), "--method", "gist", "--no-progress"])
    assert result.exit_code == 0, result.output
    corrupt = sum(
        1 for line in (FIXTURES / "office_rgbd.nuisance.csv").read_text().splitlines()
        if "corrupt" in line
    )
    assert corrupt > 0
    assert f"{corrupt} skipped as corrupt" in result.output


def test_summary_says_why_frames_were_ignored(fixture_copy: Copy) -> None:
    # The RGB-D fixture turns fast at times, and its frames are then motion-blurred: the place
    # detector's blur gate skips them, and the summary says that is the reason.
    log = fixture_copy("office_rgbd.mcap")
    args = ["annotate", str(log), "--method", "place", "--no-progress"]
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    place = json.loads(result.stdout)["streams"][0]["methods"]["place"]
    assert place["ignored"] > 0
    assert place["ignored_by_reason"] == {"blurred": place["ignored"]}
    again = runner.invoke(app, [*args, "--force"])
    frames = "frame" if place["ignored"] == 1 else "frames"
    assert f"{place['ignored']} ignored {frames} ({place['ignored']} blurred)" in again.output


def test_summary_counts_agree_with_their_nouns(fixture_copy: Copy) -> None:
    # "1 revisits" read wrong in every run with one of something
    result = runner.invoke(app, ["annotate", str(fixture_copy("office_pano.mcap")),
                                 "--no-progress"])
    assert result.exit_code == 0, result.output
    counts = [item for line in result.output.splitlines() if line.startswith("  ")
              for item in re.findall(r"(\d+) (place|revisit|change point|transition|ignored frame)"
                                     r"(s?)\b", line)]
    assert len(counts) == 15, result.output  # five counts for each of the three methods
    assert {n for n, _, _ in counts} >= {"0", "1"}, result.output  # both forms are checked
    for n, noun, plural in counts:
        assert (plural == "") == (n == "1"), f"{n} {noun}{plural}"


def test_leftovers_of_a_killed_bag_conversion_are_removed_and_no_one_elses(
    fixture_copy: Copy,
) -> None:
    # a conversion killed (SIGKILL, the out-of-memory killer) leaves a copy as large as the bag
    import os
    import subprocess
    import sys

    from topolog.fileio import _host
    from topolog.output.journal import journal_path

    log = fixture_copy("office_ros1.bag")
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    name = ".office_ros1.topolog.mcap.topolog-{}@{}-0123abcd.tmp"
    killed = log.parent / name.format(dead, _host())
    left = [killed, journal_path(killed), log.parent / f".{killed.name}.topolog-{dead}@x-1.tmp"]
    for path in left:
        path.write_bytes(b"half a conversion")
    kept = [log.parent / name.format(os.getpid(), _host()),  # a run still going
            log.parent / name.format(dead, "another-machine"),  # a pid means nothing here
            log.parent / "office_ros1.topolog.mcap.tmp"]  # the user's own file
    for path in kept:
        path.write_bytes(b"not ours to remove")
    result = runner.invoke(app, ["annotate", str(log), "--no-progress", "--method", "gist"])
    assert result.exit_code == 0, result.output
    assert (log.parent / "office_ros1.topolog.mcap").is_file()
    assert not killed.exists() and not journal_path(killed).exists()
    assert all(p.read_bytes() == b"not ours to remove" for p in kept)
    assert "office_ros1.topolog.mcap.tmp" not in result.output  # the final name is said
    hidden = {p.name for p in log.parent.iterdir() if p.name.startswith(".")}
    assert hidden == {p.name for p in kept if p.name.startswith(".")}  # left[2] went too


@pytest.mark.parametrize("method", ["gist", "place"])
def test_a_depth_topic_that_is_not_one_is_refused_whichever_method_runs(
    fixture_copy: Copy, method: str
) -> None:
    # only the bubble detector pairs depth: with gist or place alone it was taken, and went
    # into the run digest, so the log differed from one annotated without it
    log = fixture_copy("office_pano.mcap")
    before = log.read_bytes()
    result = runner.invoke(app, ["annotate", str(log), "--depth", "/bogus", "--method", method,
                                 "--no-progress"])
    assert result.exit_code == 2 and "'/bogus' is not a depth stream" in result.output
    assert log.read_bytes() == before


def test_an_output_that_is_the_log_itself_says_how_to_annotate_in_place(
    fixture_copy: Copy,
) -> None:
    # it said "exists; pass --force to overwrite it", and --force appends in place
    log = fixture_copy("office_pano.mcap")
    before = log.read_bytes()
    result = runner.invoke(app, ["annotate", str(log), "-o", str(log), "--no-progress"])
    assert result.exit_code == 2 and "is the log itself" in result.output
    assert log.read_bytes() == before
