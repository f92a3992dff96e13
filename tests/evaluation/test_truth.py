"""Ground-truth readers and the mapping of truth onto frames (topolog.evaluation.truth)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from topolog.errors import EvaluationError
from topolog.evaluation import Truth, TruthSegment, read_truth, read_truth_csv, truth_from_labels

MS = 1_000_000  # ns


def _write(tmp_path: Path, text: str, name: str = "truth.csv") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_sim_csv_maps_onto_frames(tmp_path: Path) -> None:
    # 10 Hz frames at 0, 100, ..., 1900 ms. kitchen [0, 800) ms = frames 0..7; the door
    # [800, 1100) ms = frames 8..10; corridor [1100, 2000) ms = frames 11..19.
    path = _write(
        tmp_path,
        "start_ns,end_ns,label,kind\n"
        f"0,{800 * MS},kitchen,place\n"
        f"{800 * MS},{1100 * MS},kitchen->corridor,transition\n"
        f"{1100 * MS},{2000 * MS},corridor,place\n",
    )
    truth = read_truth_csv(path)
    assert truth.unit == "ns"
    assert [s.kind for s in truth.segments] == ["place", "transition", "place"]
    frames = truth.at(np.arange(20, dtype=np.int64) * 100 * MS)
    assert frames.n_frames == 20
    assert list(frames.kinds[:8]) == ["place"] * 8
    assert list(frames.kinds[8:11]) == ["transition"] * 3
    assert frames.labels[7] == "kitchen" and frames.labels[11] == "corridor"
    assert frames.labels[9] == "kitchen->corridor"
    assert frames.place_ids.tolist() == [0] * 8 + [-1] * 3 + [1] * 9
    assert frames.regions.tolist() == [[8, 10]]
    assert frames.region_times.tolist() == [[800 * MS, 1000 * MS]]


def test_frame_csv_and_revisits(tmp_path: Path) -> None:
    # End exclusive: a [0, 5) is frames 0..4; touching rows a/b make a zero-width change at frame 5;
    # the transition [8, 10) is frames 8, 9; the return to a shares a's place id.
    path = _write(
        tmp_path,
        "start_frame,end_frame,label,kind\n0,5,a,place\n5,8,b,place\n8,10,b->a,transition\n"
        "10,14,a,place\n",
    )
    truth = read_truth(path)
    assert truth.unit == "frame"
    # Times do not drive the lookup of a frame truth: irregular times give the same mapping.
    frames = truth.at(np.array([0, 1, 5, 6, 50, 51, 52, 60, 61, 70, 71, 72, 80, 90], np.int64))
    assert frames.regions.tolist() == [[5, 5], [8, 9]]
    assert frames.place_ids.tolist() == [0] * 5 + [1] * 3 + [-1] * 2 + [0] * 4
    assert frames.segment.tolist() == [0] * 5 + [1] * 3 + [2] * 2 + [3] * 4


def test_same_label_touching_is_no_change_and_gaps_are_unknown() -> None:
    segments = (
        TruthSegment(0, 4, "a", "place"),
        TruthSegment(4, 6, "a", "place"),  # same place split in two rows: no change
        TruthSegment(8, 12, "b", "place"),  # after a gap (frames 6, 7 have no truth): a change at 8
    )
    frames = Truth(segments, unit="frame").at(np.arange(12, dtype=np.int64))
    assert frames.regions.tolist() == [[8, 8]]
    assert list(frames.kinds[6:8]) == ["none", "none"]
    assert frames.labels[6] == "" and frames.segment[6] == -1
    assert not frames.has_truth[6] and frames.has_truth[8]


def test_transition_shorter_than_a_frame_period_is_a_boundary() -> None:
    # Frames every 100 ns; the transition [450, 480) holds no frame: the change is at the first
    # frame of the next place (frame 5, at 500), and only one region is made for it.
    segments = (
        TruthSegment(0, 450, "a", "place"),
        TruthSegment(450, 480, "a->b", "transition"),
        TruthSegment(480, 1000, "b", "place"),
    )
    frames = Truth(segments).at(np.arange(10, dtype=np.int64) * 100)
    assert frames.regions.tolist() == [[5, 5]]


def test_labels_channel_runs() -> None:
    times = np.arange(7, dtype=np.int64) * 100
    labels = ["a", "a", "transition:a->b", "transition:a->b", "b", "b", "a"]
    truth = truth_from_labels(times, labels)
    assert truth.segments == (
        TruthSegment(0, 200, "a", "place"),
        TruthSegment(200, 400, "a->b", "transition"),
        TruthSegment(400, 600, "b", "place"),
        TruthSegment(600, 700, "a", "place"),  # last run: one median period after its message
    )
    frames = truth.at(times)
    assert frames.regions.tolist() == [[2, 3], [6, 6]]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("", "empty truth file"),
        ("0,10,a,place\n", "line 1: header must be"),
        ("start_ns,end_ns,label,kind\n", "no rows"),
        ("start_ns,end_ns,label,kind\n0,10,a,place\n10,20,b\n", "line 3: expected 4 fields"),
        ("start_ns,end_ns,label,kind\n0,1e9,a,place\n", "line 2: end_ns must be an integer"),
        ("start_ns,end_ns,label,kind\n0,10,a,place\n10,10,b,place\n", "line 3: end_ns 10 must be"),
        ("start_ns,end_ns,label,kind\n0,10,a,room\n", "line 2: kind must be place or transition"),
        ("start_ns,end_ns,label,kind\n0,10, ,place\n", "line 2: empty label"),
        ("start_ns,end_ns,label,kind\n-5,10,a,place\n", "line 2: start_ns must be >= 0"),
        ("start_ns,end_ns,label,kind\n0,10,a,place\n5,20,b,place\n", "line 3: starts at 5"),
        ("start_frame,end_frame,label,kind\n10,20,a,place\n0,5,b,place\n", "line 3: starts at 0"),
    ],
)
def test_bad_csv_names_file_and_line(tmp_path: Path, text: str, needle: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(EvaluationError) as error:
        read_truth_csv(path)
    message = str(error.value)
    assert needle in message
    assert str(path) in message and "\n" not in message


def test_missing_file_and_log_given_as_truth(tmp_path: Path) -> None:
    with pytest.raises(EvaluationError, match="cannot read"):
        read_truth_csv(tmp_path / "absent.csv")
    # say what to pass, not which library function to call
    with pytest.raises(EvaluationError, match="pass that log and --truth channel"):
        read_truth(tmp_path / "run.mcap")
    with pytest.raises(EvaluationError, match="is a folder; the truth is a CSV file with the "
                       "header start_ns,end_ns,label,kind or start_frame"):
        read_truth(tmp_path)


def test_header_with_bom_spaces_and_quoted_labels(tmp_path: Path) -> None:
    path = _write(tmp_path, '\ufeffstart_ns, end_ns, label, kind\n0,10,"room, north",Place\n')
    truth = read_truth_csv(path)
    assert truth.segments == (TruthSegment(0, 10, "room, north", "place"),)


def test_truth_for_another_log_is_refused() -> None:
    truth = Truth((TruthSegment(0, 1000, "a", "place"),), source="t.csv")
    with pytest.raises(EvaluationError, match="none of the 3 frames"):
        truth.at(np.array([5000, 6000, 7000], np.int64))
    with pytest.raises(EvaluationError, match="non-decreasing"):
        truth.at(np.array([5, 3], np.int64))
    with pytest.raises(EvaluationError, match="integer ns"):
        truth.at(np.array([0.5, 1.0]))


def test_bad_label_channels() -> None:
    with pytest.raises(EvaluationError, match="2 labels for 3"):
        truth_from_labels(np.arange(3, dtype=np.int64), ["a", "b"])
    with pytest.raises(EvaluationError, match="empty label"):
        truth_from_labels(np.arange(2, dtype=np.int64), ["a", "transition:"])
    with pytest.raises(EvaluationError, match="no ground-truth"):
        truth_from_labels(np.zeros(0, np.int64), [])
    with pytest.raises(EvaluationError, match="non-decreasing"):
        truth_from_labels(np.array([2, 1], np.int64), ["a", "b"])


def test_truth_record_refuses_overlap() -> None:
    with pytest.raises(EvaluationError, match="must not overlap"):
        Truth((TruthSegment(0, 10, "a", "place"), TruthSegment(5, 20, "b", "place")))
    with pytest.raises(EvaluationError, match="no rows"):
        Truth(())
