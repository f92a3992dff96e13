"""Which logs a batch takes from paths, folders and globs, and the --output-dir names."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from topolog.batch.inputs import expand_inputs, log_stem, output_paths
from topolog.errors import ParameterError


def _touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def _tree(root: Path) -> dict[str, Path]:
    files = {
        "a": _touch(root / "robot1" / "run.mcap"),
        "b": _touch(root / "robot2" / "run.mcap"),
        "bag": _touch(root / "robot2" / "drive.bag"),
        "db3": _touch(root / "loose.db3"),
        "out": _touch(root / "robot2" / "drive.topolog.mcap"),
        "csv": _touch(root / "robot1" / "run.truth.csv"),
        "hidden": _touch(root / "robot1" / ".run.mcap.topolog-tmp"),
        "journal": _touch(root / "robot1" / "run.mcap.topolog-journal"),
    }
    bag2 = root / "robot3" / "rosbag2_2024"
    _touch(bag2 / "metadata.yaml")
    _touch(bag2 / "rosbag2_2024_0.mcap")
    files["rosbag2"] = bag2
    return files


def test_folder_scan_takes_recordings_once_and_leaves_out_topolog_files(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    logs = expand_inputs([tmp_path])
    assert sorted(logs) == sorted([f["a"], f["b"], f["bag"], f["db3"], f["rosbag2"]])
    # the rosbag2 folder is one log: its own .mcap file is never taken on its own
    assert not any(p.parent == f["rosbag2"] for p in logs)


def test_globs_paths_and_duplicates(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    logs = expand_inputs([str(tmp_path / "**" / "*.mcap"), f["a"], str(f["a"])])
    # the output and the rosbag2's inner file are left out of the glob; a repeated log counts once
    assert logs == [f["a"], f["b"]]
    # a glob that matches a rosbag2 folder takes it as one log
    assert expand_inputs([str(tmp_path / "robot3" / "*")]) == [f["rosbag2"]]


def test_glob_does_not_descend_into_rosbag2_inner_files(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    logs = expand_inputs([str(tmp_path / "robot*" / "*.mcap")])
    assert sorted(logs) == sorted([f["a"], f["b"]])


def test_outputs_named_on_purpose_are_taken(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    assert expand_inputs([str(tmp_path / "**" / "*.topolog.mcap")]) == [f["out"]]
    assert expand_inputs([f["out"]]) == [f["out"]]
    # an explicit file is taken whatever its name (its content decides later)
    assert expand_inputs([f["csv"]]) == [f["csv"]]


def test_output_folder_is_never_an_input(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    out = tmp_path / "robot2"
    assert sorted(expand_inputs([tmp_path], exclude=[out])) == sorted(
        [f["a"], f["db3"], f["rosbag2"]]
    )


def test_usage_errors(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="no such file"):
        expand_inputs([tmp_path / "missing.mcap"])
    with pytest.raises(ParameterError, match="no logs matched"):
        expand_inputs([str(tmp_path / "*.mcap")])
    _touch(tmp_path / "notes.txt")
    with pytest.raises(ParameterError, match="no logs matched"):
        expand_inputs([tmp_path])


def test_output_names_mirror_the_input_and_never_clash(tmp_path: Path) -> None:
    f = _tree(tmp_path)
    logs = [f["a"], f["b"], f["bag"], f["db3"], f["rosbag2"]]
    outs = output_paths(logs, tmp_path / "out")
    assert len(set(outs)) == len(outs)
    assert outs[2] == tmp_path / "out" / "drive.topolog.mcap"
    assert outs[3] == tmp_path / "out" / "loose.topolog.mcap"
    assert outs[4] == tmp_path / "out" / "rosbag2_2024.topolog.mcap"
    # the two run.mcap get a digest of their own path: distinct, and the same on a rerun
    assert outs[0].name.startswith("run-") and outs[1].name.startswith("run-")
    assert output_paths(logs, tmp_path / "out") == outs
    assert output_paths([f["a"]], tmp_path / "out") == [tmp_path / "out" / "run.topolog.mcap"]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from(["a", "b", "c/d"]), st.sampled_from(["run", "x", "run.v2"]),
                  st.sampled_from([".mcap", ".bag", ".db3", ""])),
        min_size=1, max_size=12, unique=True,
    )
)
def test_output_names_are_distinct_for_distinct_logs(parts: list[tuple[str, str, str]]) -> None:
    logs = [Path("/fleet") / folder / (stem + suffix) for folder, stem, suffix in parts]
    outs = output_paths(logs, Path("/out"))
    assert len(set(outs)) == len(logs)
    for log, out in zip(logs, outs, strict=True):
        assert out.parent == Path("/out") and out.name.endswith(".topolog.mcap")
        assert out.name.startswith(log_stem(log))


@pytest.mark.parametrize("command", ["batch", "evaluate"])
def test_an_empty_path_is_refused_not_taken_for_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    # `topolog batch "$LOGS"` with LOGS unset would annotate every log under the current folder
    from typer.testing import CliRunner

    from topolog.cli import app

    files = _tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = {p: p.read_bytes() for p in files.values() if p.is_file()}
    result = CliRunner().invoke(app, [command, ""])
    assert result.exit_code == 2 and "an empty path was given" in result.output
    assert {p: p.read_bytes() for p in before} == before
    assert expand_inputs(["."])  # the current folder, when named, is still taken


def test_a_glob_that_matches_nothing_beside_others_that_do_is_said(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    files = _tree(tmp_path)
    with caplog.at_level("WARNING"):
        found = expand_inputs([files["a"], str(tmp_path / "robot9" / "*.mcap")])
    assert found == [files["a"]]
    assert f"{tmp_path / 'robot9' / '*.mcap'} matched no logs" in caplog.text
