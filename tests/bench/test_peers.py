"""bench/accuracy/peers.py: its hand-written truth files, and every method run on a made-up log."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.paths import ROOT
from topolog.evaluation.truth import Truth, TruthSegment, read_truth_csv

BENCH = ROOT / "bench" / "accuracy"
sys.path.insert(0, str(BENCH))

# Frames of each real sequence (SOURCE.txt of each data folder) and its true change regions.
EXPECTED = {
    "pepper_drive.csv": (322, 4),
    "pepper_tmap_loop.csv": (162, 6),
    "rtabmap_samples.csv": (84, 6),
    "7scenes_redkitchen.csv": (250, 0),
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_truth_file_covers_its_sequence(name: str) -> None:
    frames, changes = EXPECTED[name]
    truth = read_truth_csv(BENCH / "truth" / name)
    assert truth.unit == "frame"
    assert truth.segments[0].start == 0 and truth.segments[-1].end == frames
    # Rows tile the sequence: no frame without truth.
    rows = truth.segments
    assert all(a.end == b.start for a, b in zip(rows[:-1], rows[1:], strict=True))
    at = truth.at(np.arange(frames, dtype=np.int64) * 100_000_000)
    assert bool(at.has_truth.all())
    assert len(at.regions) == changes


def _made_up_sequence() -> object:
    from peer_data import Sequence

    rng = np.random.default_rng(3)
    n, cut = 80, 41
    dark = rng.integers(20, 60, size=(n, 24, 32, 3), dtype=np.uint8)
    bright = rng.integers(150, 230, size=(n, 24, 32, 3), dtype=np.uint8)
    images = [dark[i] if i < cut else bright[i] for i in range(n)]
    gist = np.where(np.arange(n)[:, None] < cut, 1.0, 3.0) * np.ones((n, 18))
    gist = (gist * np.exp(0.05 * rng.standard_normal((n, 18)))).astype(np.float32)
    times = np.arange(n, dtype=np.int64) * 100_000_000
    truth = Truth(
        (TruthSegment(0, cut, "a", "place"), TruthSegment(cut, n, "b", "place")), unit="frame"
    ).at(times)
    return Sequence(
        name="made_up",
        images=images,
        log_times=times,
        gist=gist,
        bubble=np.abs(rng.standard_normal((n, 700))).astype(np.float32),
        eta00=np.full((n, 8), 0.02, np.float32),
        variance=np.full((n, 8), 0.01, np.float32),
        truth=truth,
        margin=3,
        kind="real",
    )


@pytest.mark.skipif(
    importlib.util.find_spec("scenedetect") is None or importlib.util.find_spec("ruptures") is None,
    reason="bench-only dependencies (bench/requirements.txt) not installed",
)
def test_every_method_runs_and_the_obvious_cut_is_found(tmp_path: Path) -> None:
    import peers

    seq = _made_up_sequence()
    names = ["topolog_gist", "scenedetect_HistogramDetector", "ruptures_KernelCPD_linear"]
    report = peers.run_all([seq], names, cache_path=tmp_path / "cache.json")  # type: ignore[list-item]
    for name in names:
        cell = report["methods"][name]["per_sequence"]["made_up"]
        # One clean step in every dimension and every pixel: each method's best setting finds it.
        assert cell["best"]["f1"] == 1.0, name
        assert 0.0 <= cell["default"]["f1"] <= 1.0
        assert cell["default"]["random"]["mean_f1"] < 1.0
    assert "topolog_gist" in peers.table(report)


def test_photo_stream_proxies_are_events_of_one_place_each() -> None:
    import dataclasses

    from peer_variants import (
        PHOTO_EVENTS,
        PHOTO_INTERVAL_S,
        PHOTO_STREAMS,
        PHOTO_WALK_STEP,
        photo_streams,
    )

    seq = _made_up_sequence()
    # three places, so that which place follows which is drawn, not forced
    rows = (TruthSegment(0, 27, "a", "place"), TruthSegment(27, 54, "b", "place"),
            TruthSegment(54, 80, "c", "place"))
    seq = dataclasses.replace(seq, truth=Truth(rows, unit="frame").at(seq.log_times))  # type: ignore[attr-defined]
    one = Truth((TruthSegment(0, 80, "a", "place"),), unit="frame").at(seq.log_times)  # type: ignore[attr-defined]
    assert photo_streams(dataclasses.replace(seq, truth=one)) == []  # one place: nothing to find
    streams = photo_streams(seq)  # type: ignore[arg-type]
    assert len(streams) == PHOTO_STREAMS
    assert len({s.gist.tobytes() for s in streams}) == PHOTO_STREAMS  # each its own draw
    again = photo_streams(seq)  # type: ignore[arg-type]
    pairs = zip(streams, again, strict=True)
    assert all(np.array_equal(a.log_times, b.log_times) for a, b in pairs)  # seeded
    base_labels = np.asarray(seq.truth.labels)  # type: ignore[attr-defined]
    gaps = 0
    orders = set()
    for s in streams:
        assert s.truth is not None and len(s.truth.regions) == PHOTO_EVENTS - 1
        assert s.margin == 3
        # every photo is a frame of the place its truth names (GIST rows identify the frame)
        gist = seq.gist  # type: ignore[attr-defined]
        rows = [int(np.flatnonzero((gist == g).all(axis=1))[0]) for g in s.gist]
        assert list(base_labels[rows]) == list(s.truth.labels)
        assert all(a != b for a, b in zip(rows[:-1], rows[1:], strict=True))  # never a repeat
        steps = np.diff(s.log_times) / 1e9
        photo = (steps >= 0.8 * PHOTO_INTERVAL_S - 1e-6) & (steps <= 1.2 * PHOTO_INTERVAL_S + 1e-6)
        off = steps >= 600.0
        assert bool((photo | off).all())
        gaps += int(off.sum())
        # the camera is off only between two events
        starts = {int(r[0]) for r in s.truth.regions}
        assert all(int(i) + 1 in starts for i in np.flatnonzero(off))
        events = [s.truth.labels[0]] + [s.truth.labels[i] for i in sorted(starts)]
        orders.add(tuple(events))
    assert 1 <= gaps < PHOTO_STREAMS * (PHOTO_EVENTS - 1)  # between some events, not all
    assert len(orders) > 1  # the places' order is drawn
    # in random order, a photo may be anywhere in its place; walking, near the one before
    assert max(_largest_step(s, gist, base_labels) for s in streams) > PHOTO_WALK_STEP + 1
    for s in photo_streams(seq, walk=True):  # type: ignore[arg-type]
        assert s.name.startswith("walk:") and len(s.truth.regions) == PHOTO_EVENTS - 1
        assert 1 <= _largest_step(s, gist, base_labels) <= PHOTO_WALK_STEP + 1


def _largest_step(stream: object, gist: np.ndarray, labels: np.ndarray) -> int:
    """Largest move, in positions among its place's frames, between two photos of one event."""
    rows = [int(np.flatnonzero((gist == g).all(axis=1))[0]) for g in stream.gist]  # type: ignore[attr-defined]
    largest = 0
    for a, b in zip(rows[:-1], rows[1:], strict=True):
        if labels[a] == labels[b]:
            frames = np.flatnonzero(labels == labels[a])
            step = int(np.searchsorted(frames, b) - np.searchsorted(frames, a))
            largest = max(largest, abs(step))
    return largest


def test_the_pooled_sequence_keeps_each_frame_and_names_its_sequence() -> None:
    import dataclasses

    from peer_variants import photo_streams, pooled

    first = _made_up_sequence()
    rows = (TruthSegment(0, 30, "a", "place"), TruthSegment(30, 40, "a", "transition"),
            TruthSegment(40, 80, "b", "place"))
    first = dataclasses.replace(first, truth=Truth(rows, unit="frame").at(first.log_times))  # type: ignore[attr-defined]
    room = dataclasses.replace(_made_up_sequence(), name="room_only", truth=None)
    room = dataclasses.replace(room, gist=room.gist * 7.0)  # other frames than the first's
    both = pooled([first, room])  # type: ignore[list-item]
    assert both.n == 160 and both.truth is not None
    assert np.array_equal(both.gist, np.concatenate([first.gist, room.gist]))  # type: ignore[attr-defined]
    labels, kinds = both.truth.labels, both.truth.kinds
    assert labels[0] == "made_up:a" and labels[45] == "made_up:b"
    assert list(kinds[30:40]) == ["transition"] * 10  # no event is drawn from a transition
    assert set(labels[80:]) == {"room_only:room"} and set(kinds[80:]) == {"place"}
    # a place of the same label in two sequences stays two places
    twin = dataclasses.replace(first, name="twin", gist=first.gist * 3.0)  # type: ignore[attr-defined]
    assert len(set(pooled([first, twin]).truth.place_ids) - {-1}) == 4  # type: ignore[list-item, union-attr]
    # its photo streams draw events from the places of both sequences
    drawn = {label.split(":")[0] for s in photo_streams(both) for label in s.truth.labels}  # type: ignore[union-attr]
    assert drawn == {"made_up", "room_only"}


def test_the_pause_variants_repeat_one_frame_with_its_label_and_keep_the_change() -> None:
    import peers
    from peer_variants import PAUSE_S, pauses

    seq = _made_up_sequence()  # 80 frames at 10 Hz, a change at frame 41
    still_ends, at_changes, alone = pauses(seq)  # type: ignore[arg-type]
    still = int(PAUSE_S * 10)
    assert still_ends.n == seq.n + 2 * still
    assert np.array_equal(still_ends.gist[:still], np.repeat(seq.gist[:1], still, axis=0))  # type: ignore[attr-defined]
    assert set(still_ends.truth.labels[:still]) == {"a"}  # type: ignore[union-attr]
    assert set(still_ends.truth.labels[-still:]) == {"b"}  # type: ignore[union-attr]
    # the pause is at the change: 30 s of its first frame, then the rest of the log
    assert at_changes.n == seq.n + still
    assert np.array_equal(at_changes.gist[41 : 41 + still], np.repeat(seq.gist[41:42], still, 0))  # type: ignore[attr-defined]
    # the change alone: 4 s of frames either side (frames 1 to 79), standing 30 s before, after
    assert alone.name == "made_up/stand_drive_stand@41"
    assert alone.n == still + 79 + still
    assert np.all(np.diff(alone.log_times) == 100_000_000)  # one clock, no jump
    # each is scored against its truth: the clean step is found in every one (the made-up
    # change is 4 s from the log's start, too near it to be judged: paused at the change, the
    # log standing still at its ends is)
    runner = peers.methods()["topolog_place"][0]
    for variant in (still_ends, pauses(still_ends)[1], alone):  # type: ignore[arg-type]
        assert peers.score(variant, runner(variant, {}))["f1"] == 1.0, variant.name


def test_the_faster_variant_keeps_the_base_frames_and_blends_between_them() -> None:
    import peers
    from peer_variants import faster

    seq = _made_up_sequence()  # 80 frames at 10 Hz, a change at frame 41
    quick = faster(seq, 4)  # type: ignore[arg-type]
    assert quick.name == "made_up/rate4x" and quick.n == 79 * 4 + 1
    assert np.all(np.diff(quick.log_times) == 25_000_000)  # 40 Hz, one clock
    # every 4th frame is a base frame; the ones between lie between their neighbours (log space)
    assert np.allclose(quick.gist[::4], seq.gist, rtol=1e-6)  # type: ignore[attr-defined]
    low = np.minimum(np.log(seq.gist[:-1]), np.log(seq.gist[1:]))  # type: ignore[attr-defined]
    high = np.maximum(np.log(seq.gist[:-1]), np.log(seq.gist[1:]))  # type: ignore[attr-defined]
    middle = np.log(quick.gist[2::4].astype(np.float64))
    assert np.all((middle >= low - 1e-6) & (middle <= high + 1e-6))
    # the truth is the nearest base frame's, and the step is found where it is at the base rate
    assert quick.truth.labels[4 * 41 - 1] == "b" and quick.truth.labels[4 * 41 - 3] == "a"  # type: ignore[union-attr]
    runner = peers.methods()["topolog_place"][0]
    found = peers._points(runner(quick, {}))
    assert list(peers._to_base(quick.name, found, seq.n, quick.n)) == list(  # type: ignore[attr-defined]
        peers._points(runner(seq, {})))


def test_a_patrol_walks_a_place_back_and_forth_one_frame_a_step() -> None:
    import dataclasses

    from peer_variants import PATROL_FRAMES, patrols

    room = dataclasses.replace(_made_up_sequence(), name="cut:made_up:a@0", truth=None)
    short = dataclasses.replace(room, name="cut:short", truth=None, gist=room.gist[:59],  # type: ignore[attr-defined]
                                log_times=room.log_times[:59])  # type: ignore[attr-defined]
    labelled = _made_up_sequence()
    (patrol,) = patrols([room, short, labelled])  # type: ignore[list-item]
    assert patrol.name == "patrol:made_up:a@0" and patrol.n == PATROL_FRAMES
    # which frame each step shows: the rows of the base's descriptors, one step apart
    index = [int(np.flatnonzero((room.gist == row).all(axis=1))[0]) for row in patrol.gist]  # type: ignore[attr-defined]
    assert set(np.abs(np.diff(index))) == {1}
    assert min(index) == 0 and max(index) == room.n - 1  # type: ignore[attr-defined]
    assert np.sum(np.diff(np.sign(np.diff(index))) != 0) > 10  # it turns back, many times
    assert np.all(np.diff(patrol.log_times) == 100_000_000) and patrol.truth is None
