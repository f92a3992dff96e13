"""The ``place`` method on real frames: metamorphic checks and hard negatives (issue 14).

The real sequence is the bundled rtabmap corridor (``fixtures/real/rtabmap``, 84 frames, imported
at 1 Hz: about RTAB-Map's sample rate), with its hand-written truth
(``bench/accuracy/truth/rtabmap_samples.csv``). GIST is computed once per frame by the pipeline;
a variant (every 2nd frame, a pause, the reversed log) is the same frames' GIST at the variant's
log times, which is what the pipeline would compute on the variant's log.

The hard negatives are made from one real corridor frame: a camera panning or rolling in place,
lights changing, blur bursts, sensor noise, a person walking past (the generators of
``bench/accuracy/peer_variants.py``). Each is one place: the method
must stay silent (the ``gist`` method fires on every one of them: 1 to 10 change points).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from tests.paths import FIXTURES, ROOT
from topolog.evaluation.metrics import change_point_scores
from topolog.evaluation.truth import read_truth_csv
from topolog.pipeline import RunSpec, StreamResult, detect, run_stream
from topolog.pipeline.results import MethodResult
from topolog.recording import open_recording
from topolog.recording.importer import import_folder

sys.path.insert(0, str(ROOT / "bench" / "accuracy"))
from peer_variants import HARD_NEGATIVES  # noqa: E402 - a bench helper, found on its folder

RTABMAP = FIXTURES / "real" / "rtabmap" / "samples"
TRUTH = ROOT / "bench" / "accuracy" / "truth" / "rtabmap_samples.csv"
NS = 1_000_000_000
#: the matching margin of the corridor (sparse frames, as the accuracy bench scores it)
MARGIN = 3


def _annotate(folder: Path, rate_hz: float, spec: RunSpec | None = None) -> StreamResult:
    log = folder.with_suffix(".mcap")
    import_folder(folder, log, rate_hz=rate_hz, compressed=True)
    with open_recording(log) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        return run_stream(recording, info, spec=spec, methods=["place"])


@pytest.fixture(scope="module")
def corridor(tmp_path_factory: pytest.TempPathFactory) -> StreamResult:
    folder = tmp_path_factory.mktemp("corridor") / "samples"
    shutil.copytree(RTABMAP, folder)
    return _annotate(folder, 1.0)


def _place(gist: np.ndarray, times: np.ndarray) -> MethodResult:
    return detect(times, place=gist)["place"]


def _cps(method: MethodResult) -> list[int]:
    return [c.index for c in method.change_points]


def agreement(found: list[int], reference: list[int], margin: int) -> float:
    """F1 of ``found`` against ``reference`` change points, one-to-one within ``margin`` frames."""
    if not found and not reference:
        return 1.0
    free = list(reference)
    hits = 0
    for f in found:
        near = [r for r in free if abs(r - f) <= margin]
        if near:
            free.remove(min(near, key=lambda r: abs(r - f)))
            hits += 1
    return 2 * hits / (len(found) + len(reference))


# ---------------------------------------------------------------------- the corridor, full rate
def test_the_corridor_at_the_defaults(corridor: StreamResult) -> None:
    place = corridor.methods["place"]
    assert corridor.n_frames == 84
    truth = read_truth_csv(TRUTH).at(corridor.log_times)
    scores = change_point_scores(np.array(_cps(place)), truth, margin_frames=MARGIN)
    # issue 14's research measured P 0.80 R 0.67 F1 0.73 here (target 4 asks R >= 0.8: not met)
    assert scores.precision >= 0.75 and scores.recall >= 0.6, scores
    # the second lap merges into the first: few nodes, revisits
    assert len(place.graph.nodes) <= 4 and place.graph.revisits


def test_the_reversed_corridor_gives_the_same_change_points(corridor: StreamResult) -> None:
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    forward = _cps(_place(gist, t))
    backward = _cps(_place(gist[::-1], t[-1] - t[::-1]))
    assert sorted(gist.shape[0] - c for c in backward) == forward


def test_a_10_s_pause_leaves_the_places_as_they_were(corridor: StreamResult) -> None:
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    at = 30  # the robot stands still for 10 s at frame 29: the frame repeated at 1 Hz
    paused_gist = np.concatenate([gist[:at], np.repeat(gist[at - 1 : at], 10, axis=0), gist[at:]])
    paused_t = np.concatenate([t[:at], t[at - 1] + np.arange(1, 11) * NS, t[at:] + 10 * NS])
    full, paused = _place(gist, t), _place(paused_gist, paused_t)
    back = [c if c < at else c - 10 for c in _cps(paused)]
    assert back == _cps(full)
    # the same places: the frames outside the pause carry the same node
    outside = np.r_[np.arange(at), np.arange(at + 10, at + 10 + gist.shape[0] - at)]
    np.testing.assert_array_equal(paused.labels[outside], full.labels)


def test_the_camera_off_for_a_minute_leaves_the_places_as_they_were(
    corridor: StreamResult,
) -> None:
    # the clock jumps 60 s at frame 30 (the camera off while the robot stands still): the gap is
    # cut from the clock, and the boundary across it is judged like any other
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    gapped_t = np.r_[t[:30], t[30:] + 60 * NS]
    full, gapped = _place(gist, t), _place(gist, gapped_t)
    assert _cps(gapped) == _cps(full)
    np.testing.assert_array_equal(gapped.labels, full.labels)


@pytest.mark.parametrize("name", ["office_pano", "campus_pano"])
def test_a_rate_dropping_to_a_quarter_mid_log_keeps_the_change_points(name: str) -> None:
    # The simulated tours (3 and 2 Hz): every frame for the first third, then every 4th. The
    # windows are judged at the rate where they lie; measured once at the log's start, the rate
    # left every window after the drop short of frames and the detector silent.
    with open_recording(FIXTURES / f"{name}.mcap") as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        result = run_stream(recording, info, methods=["place"])
    gist, t = result.methods["place"].descriptors, result.log_times
    n = t.size
    kept = np.r_[np.arange(n // 3), np.arange(n // 3, n, 4)]
    full = _cps(_place(gist, t))
    dropped = [int(kept[c]) for c in _cps(_place(gist[kept], t[kept]))]
    assert len(full) >= 3 and max(full) > n // 3  # changes after the drop to find
    assert agreement(dropped, full, 4) == 1.0, (dropped, full)


@pytest.mark.parametrize(("step", "floor"), [(2, 0.85), (4, 0.7)])
def test_subsampled_corridor_keeps_most_change_points(
    corridor: StreamResult, step: int, floor: float
) -> None:
    # The frame floors of the windows take over at 0.5 and 0.25 Hz, and the blur gate skips
    # some of the corridor's blank-wall views at one rate and not at the other: agreement 0.89
    # and 0.75 here (bench/accuracy/peers.py --variants; 0.57 and 0.57 with the root mean square
    # over all 18 dimensions). Issue 14 asks for the same places: see the xfail.
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    full = _cps(_place(gist, t))
    sub = [c * step for c in _cps(_place(gist[::step], t[::step]))]
    assert agreement(sub, full, MARGIN * step) >= floor, (sub, full)


@pytest.mark.parametrize("copies", [2, 4])
def test_every_frame_delivered_several_times_gives_the_same_change_points(
    corridor: StreamResult, copies: int
) -> None:
    # A driver that publishes each picture several times (a 4 Hz stream of a 1 Hz camera):
    # the copies are repeats, each run shorter than the hold, so the clock keeps real time.
    # Cutting every repeat's interval ran it 2 or 4 times slower (agreement 0.33 and 0.00).
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    interval = int(np.median(np.diff(t)))
    many = np.repeat(gist, copies, axis=0)
    t_many = np.repeat(t, copies) + np.tile(np.arange(copies) * (interval // copies), t.size)
    full = _cps(_place(gist, t))
    assert len(full) >= 4
    assert [c // copies for c in _cps(_place(many, t_many))] == full


@pytest.mark.xfail(
    strict=True,
    reason="issue 14 target 3 not met on the corridor: every 2nd frame agrees 0.89, every 4th "
    "0.75 (README, 'Where topolog loses')",
)
@pytest.mark.parametrize("step", [2, 4])
def test_subsampled_corridor_gives_the_same_change_points(
    corridor: StreamResult, step: int
) -> None:
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    full = _cps(_place(gist, t))
    sub = [c * step for c in _cps(_place(gist[::step], t[::step]))]
    assert agreement(sub, full, MARGIN * step) == 1.0


def test_real_time_equals_offline(corridor: StreamResult, tmp_path: Path) -> None:
    folder = tmp_path / "samples"
    shutil.copytree(RTABMAP, folder)
    live = _annotate(folder, 1.0, RunSpec(realtime=True, speed=1000.0))
    assert live.realtime is not None
    offline = corridor.methods["place"]
    assert live.methods["place"].events == offline.events
    np.testing.assert_array_equal(live.methods["place"].labels, offline.labels)
    # The causal graph (built as segments close, what a live viewer is shown) is the offline one:
    # same nodes, same segments, same revisits.
    def nodes(graph: object) -> list[list[tuple[int, int]]]:
        return [[(s.start, s.end) for s in n.segments] for n in graph.nodes]  # type: ignore[attr-defined]

    assert nodes(live.methods["place"].graph) == nodes(offline.graph)


@pytest.mark.parametrize(
    ("first", "last"),
    [
        (0, 15),
        (25, 40),
        (40, 55),
        (65, 80),
    ],
)
def test_one_corridor_cut_out_of_the_loop_is_one_place(
    corridor: StreamResult, first: int, last: int
) -> None:
    gist, t = corridor.methods["place"].descriptors, corridor.log_times
    place = _place(gist[first:last], t[first:last] - t[first])
    assert _cps(place) == [] and len(place.graph.nodes) == 1 and not place.graph.revisits


def test_a_log_shorter_than_two_windows_judges_nothing_and_says_why(
    corridor: StreamResult,
) -> None:
    gist, t = corridor.methods["place"].descriptors, corridor.log_times

    def said(place: MethodResult) -> bool:
        return any(note.startswith("no boundary judged") for note in place.notes)

    short = _place(gist[40:55], t[40:55] - t[40])  # 14 s at 1 Hz
    assert _cps(short) == [] and said(short)
    assert not any("median_shift" in row for row in short.traces)
    judged = _place(gist[40:57], t[40:57] - t[40])  # 16 s: the two middle boundaries are judged
    assert not said(judged)
    # midpoints 7.5 s and 8.5 s: 8 s on either side, to the half interval each end frame stands for
    assert [i for i, row in enumerate(judged.traces) if "median_shift" in row] == [8, 9]


# ---------------------------------------------------------------- hard negatives of real frames
# made by the accuracy bench's generators (bench/accuracy/peer_variants.py), so that the bench
# measures what the tests check
@pytest.mark.parametrize(
    "kind",
    [
        # held_roll (30 degrees, held) fired at 1.02x the bar until the statistic left out the
        # two dimensions that moved most: 0.83x now
        kind for kind in sorted(HARD_NEGATIVES)
    ],
)
def test_a_hard_negative_of_real_frames_is_one_place(kind: str, tmp_path: Path) -> None:
    make = HARD_NEGATIVES[kind]
    base = cv2.resize(cv2.imread(str(RTABMAP / "30.jpg")), (256, 192))  # GIST works at 128 x 256
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(200):  # 20 s at 10 Hz
        cv2.imwrite(str(folder / f"{i:04d}.jpg"), make(base, i / 10.0))
    place = _annotate(folder, 10.0).methods["place"]
    # the detector had boundaries to judge (a camera standing still would give it none)
    judged = sum(np.isfinite(trace.get("median_shift", np.nan)) for trace in place.traces)
    assert judged >= 15
    assert _cps(place) == []
    assert len(place.graph.nodes) == 1 and not place.graph.revisits
