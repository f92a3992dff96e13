"""The ``place`` method's detector: a median shift on the GIST reference scale, durations in s.

Descriptors here are raw GIST-like vectors built on the reference scale: ``exp(z * scale)`` with
``z`` in reference units, so a step of ``a`` in ``z`` is a change of size ``a`` to the detector.
"""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from topolog.descriptors import GIST_DIMENSION_BANDS
from topolog.descriptors.gist import GIST_REFERENCE_SCALE, PanoramicGist
from topolog.detectors import ChangePoint, Ignored, MeanShiftPlaceDetector, run_detector
from topolog.detectors.meanshift import (
    REASON_BLURRED,
    REASON_NONFINITE,
    RECENT_INTERVALS,
    sharpness_weights,
)
from topolog.detectors.meanshift_rule import trimmed_rms
from topolog.errors import DetectorError

SCALE = np.asarray(GIST_REFERENCE_SCALE)
#: real corridor frames (bundled: fixtures/THIRD_PARTY.md)
RTABMAP = Path(__file__).resolve().parents[2] / "fixtures" / "real" / "rtabmap" / "samples"
NS = 1_000_000_000


def detector(**options: object) -> MeanShiftPlaceDetector:
    settings: dict[str, object] = {
        "reference_scale": GIST_REFERENCE_SCALE,
        "bands": GIST_DIMENSION_BANDS,
    }
    settings.update(options)
    return MeanShiftPlaceDetector(**settings)  # type: ignore[arg-type]


def raw(z: np.ndarray) -> np.ndarray:
    """Raw GIST whose reference-unit vector is ``z``."""
    return np.exp(z * SCALE)


def times(n: int, rate_hz: float) -> np.ndarray:
    return np.round(np.arange(n) / rate_hz * NS).astype(np.int64)


def change_points(events: list) -> list[ChangePoint]:
    return [e for e in events if isinstance(e, ChangePoint)]


def steps(seconds: float, rate_hz: float, at_s: list[float], amplitude: float, seed: int = 0):
    """Noise of 0.5 reference units per dimension with steps of ``amplitude`` at ``at_s``."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds * rate_hz))
    z = rng.normal(0.0, 0.5, (n, 18))
    for k, at in enumerate(at_s):
        sign = 1.0 if k % 2 == 0 else -1.0  # alternate, so the steps do not add up
        z[int(round(at * rate_hz)) :, :] += sign * amplitude
    return z, times(n, rate_hz)


# ------------------------------------------------------------------------------------ behaviour
@pytest.mark.parametrize("spread", [0.5, 1.0, 2.0])
def test_quiet_on_noise_at_the_reference_scale(spread: float) -> None:
    # Stationary noise as wide as (or twice) a whole recording's spread: no change. A per-log
    # z-score would stretch it to unit size and find changes in it.
    rng = np.random.default_rng(1)
    z = rng.normal(0.0, spread, (600, 18))
    assert change_points(run_detector(detector(), raw(z), times(600, 10.0))) == []


def test_a_step_below_the_absolute_threshold_is_not_a_change() -> None:
    z, t = steps(120, 10.0, [60], 1.0)
    assert change_points(run_detector(detector(), raw(z), t)) == []


@pytest.mark.parametrize("rate_hz", [2.0, 10.0, 30.0])
def test_a_real_step_fires_once_at_its_time_at_any_rate(rate_hz: float) -> None:
    z, t = steps(60, rate_hz, [30], 2.0)
    (cp,) = change_points(run_detector(detector(), raw(z), t))
    assert abs(cp.log_time / NS - 30.0) <= max(0.25, 1.0 / rate_hz)
    assert cp.score > 1.3
    # declared once the windows after it have arrived: about latency_s later, never before
    assert cp.declared_at > cp.index
    assert (cp.declared_at - cp.index) / rate_hz >= 8.0


def test_a_shift_of_two_dimensions_alone_is_not_a_change_of_place() -> None:
    # A camera rolled and held moves energy between neighbouring orientations: few of GIST's
    # values. Two dimensions stepping by 6 reference units have a root mean square of 2.0 over
    # all 18, above the bar; the statistic leaves out the two that moved most, and sees noise.
    rng = np.random.default_rng(4)
    z = rng.normal(0.0, 0.3, (600, 18))
    few = z.copy()
    few[300:, [3, 4]] += 6.0
    t = times(600, 10.0)
    assert change_points(run_detector(detector(), raw(few), t)) == []
    (cp,) = change_points(run_detector(detector(trim_dimensions=0), raw(few), t))
    assert abs(cp.index - 300) <= 10 and set(cp.dimensions) == {3, 4}  # within 1 s
    # the same root mean square over every dimension is a change
    every = z.copy()
    every[300:] += 2.0
    (cp,) = change_points(run_detector(detector(), raw(every), t))
    assert abs(cp.index - 300) <= 2


def test_the_trimmed_root_mean_square_leaves_out_the_largest_magnitudes() -> None:
    shift = np.array([0.5, -9.0, 1.0, 7.0, -1.0, 0.5])
    assert trimmed_rms(shift, 0) == pytest.approx(float(np.sqrt(np.mean(shift**2))))
    assert trimmed_rms(shift, 2) == pytest.approx(float(np.sqrt((0.25 + 1 + 1 + 0.25) / 4)))
    assert trimmed_rms(-shift, 2) == trimmed_rms(shift, 2)  # a reversed log: the same
    assert trimmed_rms(shift[::-1], 2) == trimmed_rms(shift, 2)  # not the dimensions' order


@pytest.mark.parametrize("rate_hz", [3.0, 30.0])
def test_the_ends_of_a_log_are_not_judged_on_a_partial_window(rate_hz: float) -> None:
    # the first (last) 3 s of a log unlike the rest: a window of 4 s (half of 8 s, enough frames
    # by count) would judge them against a full window and call it a change; windows within the
    # log see no change there. A change 10 s from either end is found.
    det = detector()
    window = det.window_s
    for at_s, found in ((3.0, False), (57.0, False), (10.0, True), (50.0, True)):
        z, t = steps(60, rate_hz, [at_s], 3.0)
        events = change_points(run_detector(detector(), raw(z), t))
        assert bool(events) is found, (at_s, events)
    # the first statistic is the first boundary whose left window lies within the log
    z, t = steps(60, rate_hz, [], 0.0)
    det.update(0, int(t[0]), raw(z[0]))
    first = None
    for i in range(1, t.size):
        det.update(i, int(t[i]), raw(z[i]))
        if det.last_statistics and first is None:
            first = det.last_statistics[0][0]
    assert first is not None
    midpoint_s = 0.5 * (t[first - 1] + t[first]) / NS
    assert window - 0.5 / rate_hz <= midpoint_s < window + 0.5 / rate_hz


def test_two_steps_closer_than_the_shortest_place_give_one_change() -> None:
    z, t = steps(60, 10.0, [30, 32], 2.0)
    assert len(change_points(run_detector(detector(), raw(z), t))) <= 1
    z, t = steps(60, 5.0, [20, 40], 2.0)
    assert len(change_points(run_detector(detector(), raw(z), t))) == 2


@pytest.mark.parametrize("rate_hz", [1.0, 3.0, 10.0, 30.0])
@pytest.mark.parametrize("views", [2, 3, 5])
def test_a_step_between_views_that_repeat_exactly_is_one_change_at_the_step(
    views: int, rate_hz: float
) -> None:
    # A simulator, or a camera cycling between presets, repeats a few views exactly: the medians
    # then equal the new place's over about a window around the step, and every boundary of
    # that run has the same statistic. Each was taken as a change (up to 105 change points at
    # 30 Hz); the run is one change, at its middle.
    rng = np.random.default_rng(views)
    cycle = rng.normal(0.0, 0.3, (views, 18))
    n = int(60 * rate_hz)
    z = np.where(np.arange(n)[:, None] < n // 2, 0.0, 2.0) + cycle[np.arange(n) % views]
    (cp,) = change_points(run_detector(detector(), raw(z), times(n, rate_hz)))
    # within a frame: at 1 Hz a window of 8 frames does not hold whole cycles of 5 views
    assert abs(cp.index - n // 2) <= 1


def test_the_reversed_log_gives_the_same_change_points() -> None:
    z, t = steps(180, 5.0, [40, 90, 130], 1.8, seed=3)
    forward = [c.index for c in change_points(run_detector(detector(), raw(z), t))]
    backward = change_points(run_detector(detector(), raw(z[::-1]), t[-1] - t[::-1]))
    assert len(forward) == 3
    # a change at the first frame after a boundary maps to the first frame after it reversed
    assert sorted(z.shape[0] - c.index for c in backward) == forward


@pytest.mark.parametrize("rate_hz", [1.0, 3.0, 10.0, 30.0])
@pytest.mark.parametrize("seconds", [58.0, 70.0])
def test_a_pause_over_a_change_gives_the_same_change_points_reversed(
    rate_hz: float, seconds: float
) -> None:
    # The view at 30 s repeated until 55 s (a camera whose driver republished its last picture
    # while the robot drove on), hiding the change at 40 s: the view changes at 55 s. Where the
    # log goes on for a window after that, the change point is there in either direction of
    # time; where it ends sooner, that boundary cannot be judged, and the change is found
    # across the pause, at its start, in either direction too. The repeats kept of a run are
    # its first ones as the log is read (its start forwards, its end reversed): when the
    # boundaries between them could be change points, 5 of these 8 logs gave other change
    # points reversed (forwards one at the pause's first repeat where its end was judged).
    z, t = steps(seconds, rate_hz, [12, 40], 2.0, seed=7)
    start, end = int(30 * rate_hz), int(55 * rate_hz)
    z[start:end] = z[start - 1]
    forward = [c.index for c in change_points(run_detector(detector(), raw(z), t))]
    backward = change_points(run_detector(detector(), raw(z[::-1]), t[-1] - t[::-1]))
    assert sorted(z.shape[0] - c.index for c in backward) == forward
    assert len(forward) == 2 and abs(forward[0] - 12 * rate_hz) <= 0.2 * rate_hz + 1
    if seconds - 55 >= 8:  # a window of frames after the pause
        assert abs(forward[1] - end) <= 0.1 * rate_hz
    else:  # the boundary before the run (whose first frame is start - 1)
        assert start - 1 - 0.3 * rate_hz <= forward[1] <= start


@pytest.mark.parametrize("rate_hz", [0.3, 0.5])
def test_a_sparse_log_that_ends_standing_still_gives_the_same_change_points_reversed(
    rate_hz: float,
) -> None:
    # 16 keyframes, a change at the 9th, the last 6 repeating the 10th: reversed, the log starts
    # standing still, before any interval between views is known. The hold then fell back to
    # static_hold (1 s), under the stream's interval, so reversed the pause kept one frame fewer
    # than forwards, and at the windows' frame floor the change was lost.
    z, t = steps(16 / rate_hz, rate_hz, [8 / rate_hz], 2.0, seed=0)
    z[10:] = z[9]
    forward = [c.index for c in change_points(run_detector(detector(), raw(z), t))]
    backward = change_points(run_detector(detector(), raw(z[::-1]), t[-1] - t[::-1]))
    assert len(forward) == 1 and abs(forward[0] - 8) <= 1
    assert sorted(z.shape[0] - c.index for c in backward) == forward


@pytest.mark.parametrize("rate_hz", [3.0, 10.0, 30.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_camera_off_while_the_robot_stands_still_changes_nothing(
    rate_hz: float, seed: int
) -> None:
    # A pause from 30 s to 55 s over a change, and the same pause with the camera off for an
    # hour in its first second or so: the gap is cut as a gap (to one stream interval), not
    # counted as time of the pause, whose first second of repeats stays frames. Counted as
    # pause time, it used up the hold at once and moved the change point of one of these logs
    # from the pause's end to its start, and others by a frame.
    z, t = steps(70, rate_hz, [12, 40], 2.0, seed=seed)
    start, end = int(30 * rate_hz), int(55 * rate_hz)
    z[start:end] = z[start - 1]
    off = t.copy()
    off[start + int(rate_hz * (0.2 + 0.5 * seed)) :] += 3600 * NS
    plain = [c.index for c in change_points(run_detector(detector(), raw(z), t))]
    assert len(plain) == 2 and abs(plain[1] - end) <= 0.5 * rate_hz  # where the view changes
    assert [c.index for c in change_points(run_detector(detector(), raw(z), off))] == plain


def test_a_camera_that_sweeps_widely_raises_its_own_bar() -> None:
    # Windows whose frames are spread wide (a camera sweeping a room) judge a moderate shift
    # against that spread; the same shift between two steady views is a change.
    rng = np.random.default_rng(4)
    n = 600
    shift = np.zeros((n, 18))
    shift[n // 2 :] += 1.5
    wide = shift + rng.normal(0.0, 1.5, (n, 18)) * rng.uniform(0.8, 1.2, (n, 1))
    steady = shift + rng.normal(0.0, 0.3, (n, 18))
    assert change_points(run_detector(detector(), raw(wide), times(n, 10.0))) == []
    assert len(change_points(run_detector(detector(), raw(steady), times(n, 10.0)))) == 1
    # the refinement off: the absolute bar alone fires on the wide sweep too
    assert change_points(run_detector(detector(spread_ratio=0.0), raw(wide), times(n, 10.0)))


def test_a_pause_of_repeated_frames_leaves_the_changes_where_they_were() -> None:
    z, t = steps(120, 5.0, [40, 80], 2.0, seed=5)
    base = [c.log_time for c in change_points(run_detector(detector(), raw(z), t))]
    # insert 10 s of the frame at 60 s, repeated (the robot stands still)
    at = 300
    paused = np.concatenate([z[:at], np.repeat(z[at - 1 : at], 50, axis=0), z[at:]])
    t_paused = np.concatenate([t[:at], t[at - 1] + np.arange(1, 51) * NS // 5, t[at:] + 10 * NS])
    got = [c.log_time for c in change_points(run_detector(detector(), raw(paused), t_paused))]
    assert len(base) == 2
    assert got[0] == base[0] and got[1] == base[1] + 10 * NS


@pytest.mark.parametrize("rate_hz", [3.0, 10.0, 30.0])
def test_a_log_that_stands_drives_through_a_door_and_stands_has_the_change(
    rate_hz: float
) -> None:
    # 30 s standing in one room, 6 s driving (through a door at its middle), 30 s standing in
    # the next. A pause lasts a second of the detector's clock, so the 66 s log lasted 8 s
    # there, and with the log's ends judged on that clock no boundary was inside it: the
    # change went unseen. The ends are judged with pauses left in.
    rng = np.random.default_rng(4)
    still, drive = int(30 * rate_hz), int(6 * rate_hz)
    room = rng.normal(0.0, 0.3, 18)
    moving = room + rng.normal(0.0, 0.3, (drive, 18)) + np.where(
        np.arange(drive)[:, None] < drive // 2, 0.0, 2.0)
    z = np.vstack([np.tile(room, (still, 1)), moving, np.tile(room + 2.0, (still, 1))])
    (cp,) = change_points(run_detector(detector(), raw(z), times(z.shape[0], rate_hz)))
    assert abs(cp.index - (still + drive // 2)) <= max(1, rate_hz / 4)


def _statistics(vectors: np.ndarray, log_times: np.ndarray) -> dict[int, float]:
    """Return the detector's statistic at each judged boundary: first frame after it -> value."""
    det = detector()
    out: dict[int, float] = {}
    for i, (v, t) in enumerate(zip(vectors, log_times, strict=True)):
        det.update(i, int(t), v)
        out.update({k: s for k, s, _ in det.last_statistics})
    det.finish()
    out.update({k: s for k, s, _ in det.last_statistics})
    return out


@pytest.mark.parametrize("rate_hz", [0.5, 1.0, 3.0])
def test_a_slow_camera_whose_frames_are_each_delivered_four_times_is_judged_the_same(
    rate_hz: float
) -> None:
    # A driver publishing each picture of a slow camera 4 times (keyframes every 2 s sent at
    # 2 Hz): a run of copies shorter than the stream takes to show a new view is no pause. At
    # 0.5 Hz a run lasts 1.5 s, past the 1 s hold, and its last half second was cut from the
    # clock, so 8 s windows spanned 10.7 s of frames. Between the copies of two frames the
    # windows hold the same frames 4 times, so the statistics are the ones without copies.
    z, t = steps(300, rate_hz, [150], 1.6, seed=9)
    base = _statistics(raw(z), t)
    interval = int(NS / rate_hz)
    many = np.repeat(z, 4, axis=0)
    t_many = np.repeat(t, 4) + np.tile(np.arange(4) * (interval // 4), t.size)
    copies = _statistics(raw(many), t_many)
    firsts = {k // 4: v for k, v in copies.items() if k % 4 == 0}  # before a frame's first copy
    # the first and last judged boundaries of the two logs may differ: the copies of the last
    # frame make that log 1.5 s longer at 0.5 Hz
    inner = sorted(base)[1:-1]
    assert len(inner) > 100 * rate_hz
    np.testing.assert_allclose([firsts[k] for k in inner], [base[k] for k in inner])


@pytest.mark.parametrize("rate_hz", [7.5, 30.0])
def test_a_slowly_moving_view_keeps_its_clock_at_any_rate(rate_hz: float) -> None:
    # a camera swaying slowly: frames closer than static_distance for a frame or two at a time
    # at 30 Hz (none at 7.5 Hz), and a step at 30 s. Cutting each of those intervals from the
    # clock would run it slower at 30 Hz: the first boundary judged late, the step misplaced.
    n = int(60 * rate_hz)
    t = times(n, rate_hz)
    s = t / NS
    phase = np.linspace(0.0, np.pi, 18)
    z = 0.2 * np.sin(2 * np.pi * s[:, None] / 4.0 + phase)
    z[s >= 30.0] += 2.0
    det = detector()
    first_judged = None
    events = []
    for i in range(n):
        events += det.update(i, int(t[i]), raw(z[i]))
        if first_judged is None and det.last_statistics:
            first_judged = det.last_statistics[0][0]
    events += det.finish()
    found = [c.log_time / NS for c in change_points(events)]
    assert first_judged is not None and abs(s[first_judged] - det.window_s) <= 0.5
    assert len(found) == 1 and abs(found[0] - 30.0) <= 0.5


def test_a_long_gap_is_cut_from_the_clock() -> None:
    # photos every 30 s with a 2 h gap inside one place: no change; a change at the gap is found
    rng = np.random.default_rng(6)
    z = rng.normal(0.0, 0.3, (40, 18))
    t = times(40, 1 / 30)
    t[20:] += 7200 * NS
    assert change_points(run_detector(detector(), raw(z), t)) == []
    z[20:] += 2.0
    (cp,) = change_points(run_detector(detector(), raw(z), t))
    assert cp.index == 20


@pytest.mark.parametrize("moved", [False, True])
def test_a_camera_throttled_mid_log_keeps_its_detector(moved: bool) -> None:
    # 60 s at 30 Hz, then 120 s at 5 Hz (a recorder throttled): a window needs half the frames
    # of the other, not half of what 8 s held at the log's first rate (120 frames; 8 s at 5 Hz
    # holds 40); a change in the slow part is found, and none where nothing changed.
    fast, t_fast = steps(60, 30.0, [], 0.0, seed=9)
    slow, t_slow = steps(120, 5.0, [60.0] if moved else [], 2.0, seed=10)
    z = np.concatenate([fast, slow])
    t = np.concatenate([t_fast, t_fast[-1] + NS // 5 + t_slow])
    found = change_points(run_detector(detector(), raw(z), t))
    if not moved:
        assert found == []
        return
    (cp,) = found
    assert abs(cp.log_time / NS - 120.2) <= 0.25


def test_a_camera_whose_frames_come_in_bursts_keeps_its_detector() -> None:
    # bursts of 10 frames at 30 Hz every 2 s: a rate from the intervals (33 ms) would ask each
    # 8 s window for 120 frames, and it holds 40
    z, _ = steps(120, 5.0, [60.0], 2.0, seed=12)
    t = np.asarray([2 * (i // 10) * NS + (i % 10) * NS // 30 for i in range(z.shape[0])])
    (cp,) = change_points(run_detector(detector(), raw(z), t))
    assert abs(cp.index - 300) <= 10  # within the burst where the change is


@pytest.mark.parametrize("moved", [False, True])
def test_a_camera_dropout_longer_than_a_window_is_judged_across(moved: bool) -> None:
    # 30 Hz with the camera off for 40 s: the gap is cut to one interval, so the views on either
    # side are compared (the robot may have gone into another room while it was off).
    z, t = steps(80, 30.0, [40.0] if moved else [], 2.0, seed=11)
    t[1200:] += 40 * NS
    found = change_points(run_detector(detector(), raw(z), t))
    if not moved:
        assert found == []
        return
    (cp,) = found
    assert abs(cp.index - 1200) <= 3  # within 0.1 s of the first frame after the gap


def test_the_gap_rule_judges_an_interval_against_the_latest_ones() -> None:
    rule = detector(gap_s=8.0, gap_ratio=5.0).rule
    assert rule.gap_cut(60 * NS, []) == 0  # no interval known yet: no gap
    assert rule.gap_cut(60 * NS, [NS // 10] * 16) == 60 * NS - NS // 10
    assert rule.gap_cut(7 * NS, [NS // 10] * 16) == 0  # shorter than gap_s
    assert rule.gap_cut(60 * NS, [30 * NS] * 16) == 0  # photos every 30 s: 60 s is no gap
    assert rule.gap_cut(200 * NS, [30 * NS] * 16) == 170 * NS


def test_blurred_frames_are_skipped_and_said_so() -> None:
    rng = np.random.default_rng(7)
    logs = rng.normal(0.0, 0.05, (200, 18))
    blurred = np.arange(100, 106)
    # blur lowers every value of a standardised image's GIST, the high band most
    band_drop = {"high": 0.8, "medium": 0.6, "low": 0.4}
    logs[blurred] -= np.array([band_drop[b] for b in GIST_DIMENSION_BANDS])
    events = run_detector(detector(), np.exp(logs), times(200, 10.0))
    ignored = sorted(e.index for e in events if isinstance(e, Ignored))
    assert ignored == list(blurred)
    assert all(e.reason == REASON_BLURRED for e in events if isinstance(e, Ignored))
    assert change_points(events) == []
    # without the gate, the same frames are plain frames
    plain = run_detector(detector(blur_drop=None), np.exp(logs), times(200, 10.0))
    assert not [e for e in plain if isinstance(e, Ignored)]


@pytest.mark.parametrize("blur", ["smear", "defocus"])
def test_the_blur_gate_skips_real_blurred_views(blur: str) -> None:
    # a real corridor view swaying at 10 Hz, blurred 2 s of every 6 s: with half of a window
    # blurred its median would move, so the blurred frames must be skipped. The earlier
    # sharpness (high band minus low band) fell by only 0.16 under the defocus and let them in.
    view = cv2.resize(cv2.imread(str(RTABMAP / "30.jpg"), cv2.IMREAD_GRAYSCALE), (256, 192))
    gist = PanoramicGist()
    smear = np.full((1, 15), 1 / 15, np.float32)
    vectors, blurred = [], []
    for i in range(200):
        s = i / 10.0
        x = int(26 * (1 + np.sin(2 * np.pi * s / 10.0)))
        frame = cv2.resize(view[:, x : x + 204], (256, 192))
        if s % 6.0 >= 4.0:
            blurred.append(i)
            frame = (cv2.filter2D(frame, -1, smear) if blur == "smear"
                     else cv2.GaussianBlur(frame, (21, 21), 8))
        vectors.append(gist.compute(frame))
    events = run_detector(detector(), np.array(vectors), times(200, 10.0))
    skipped = {e.index for e in events if isinstance(e, Ignored)}
    assert skipped == set(blurred)
    assert change_points(events) == []


def test_a_vector_that_is_not_positive_and_finite_is_ignored() -> None:
    z, t = steps(60, 10.0, [], 0.0)
    g = raw(z)
    g[10] = 0.0  # the GIST of a uniform image
    g[20, 3] = np.nan
    events = run_detector(detector(), g, t)
    assert [(e.index, e.reason) for e in events if isinstance(e, Ignored)] == [
        (10, REASON_NONFINITE),
        (20, REASON_NONFINITE),
    ]


# --------------------------------------------------------------------- online = whole-array rule
def whole_array(det: MeanShiftPlaceDetector, vectors: np.ndarray, log_times: np.ndarray):
    """Apply the detector's rule to the whole log at once (the offline form): its change points."""
    rule = det.rule
    logs = np.log(np.asarray(vectors, np.float64))
    ok = np.flatnonzero(np.all(np.isfinite(logs), axis=1))
    t = np.maximum.accumulate(log_times[ok] - log_times[ok[0]])
    z = logs[ok] / SCALE
    h = logs[ok] @ sharpness_weights(GIST_DIMENSION_BANDS)
    kept, clock, held, held_until, gap, repeat = [], [], [], [], [], []
    cut, gaps_cut, prev, last, repeating = 0, 0, 0, None, 0
    views: list[int] = []  # intervals between frames that were not repeats
    intervals: list[int] = []  # of the frames past the blur gate
    for i in range(t.size):
        if not rule.sharp_enough(h, t, i):
            continue
        dt = int(t[i]) - prev
        recent = intervals[-RECENT_INTERVALS:]
        if last is not None and dt > 0:
            intervals.append(dt)
        if last is not None and rule.static_distance is not None:
            d = z[i] - z[last]
            if math.sqrt(float(d @ d) / d.size) < rule.static_distance:
                g = rule.gap_cut(dt, recent)  # the camera off during a pause: a gap
                cut += g
                gaps_cut += g
                repeating += dt - g
                prev = int(t[i])
                # a frame like any other (the stream's intervals so far: this one's too)
                if repeating <= rule.hold(views[-RECENT_INTERVALS:], intervals[-RECENT_INTERVALS:]):
                    kept.append(i)
                    clock.append(int(t[i]) - cut)
                    held.append(int(t[i]) - gaps_cut)
                    held_until.append(int(t[i]) - gaps_cut)
                    gap.append(False)
                    repeat.append(True)
                else:  # skipped: the last kept frame stands for it on the ends' clock
                    held_until[-1] = int(t[i]) - gaps_cut
                continue
        g = rule.gap_cut(dt, recent) if last is not None else 0
        cut += g + max(0, repeating - rule.hold(views[-RECENT_INTERVALS:], recent))
        gaps_cut += g
        if last is not None and int(t[i]) > int(t[last]):
            views.append(int(t[i]) - int(t[last]))
        repeating = 0
        prev, last = int(t[i]), i
        kept.append(i)
        clock.append(int(t[i]) - cut)
        held.append(int(t[i]) - gaps_cut)
        held_until.append(int(t[i]) - gaps_cut)
        gap.append(g > 0)
        repeat.append(False)
    zk, tk, hk = z[kept], np.asarray(clock, np.int64), np.asarray(held, np.int64)
    hu = np.asarray(held_until, np.int64)
    ends = (int(hk[0]), prev - gaps_cut)  # a pause at the end counts for the log's end
    stat = np.full(len(kept), np.nan)
    bar = np.full(len(kept), np.nan)
    for c in range(1, len(kept)):
        found = rule.statistic(zk, tk, c, gap[c], ends, hk, hu)
        if found is not None:
            stat[c], bar[c] = found[0], found[1]
    mid2 = np.r_[2 * tk[:1], tk[1:] + tk[:-1]]
    out = []
    for c in range(1, len(kept)):
        lo, hi = rule.peak_span(mid2, c)
        if rule.is_change(stat, bar, lo, hi, c, np.asarray(repeat)):
            out.append(int(ok[kept[c]]))
    return out


@pytest.mark.parametrize("decide_every_s", [0.0, 0.5, 7.0])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_online_decisions_equal_the_whole_array_rule(decide_every_s: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    rate = [3.0, 10.0, 0.5][seed]
    z, t = steps(400 / rate, rate, list(rng.uniform(5, 400 / rate - 5, 5)), 1.7, seed=seed)
    t = t + rng.integers(0, NS // (4 * int(rate + 1)), t.size)  # jittered stamps
    t.sort()
    # a few blurred frames: the high band down by 0.6
    blur = 0.6 * (np.asarray(GIST_DIMENSION_BANDS) == "high") / SCALE
    z[rng.integers(0, z.shape[0], 8)] -= blur
    z[50:60] = z[49]  # a pause
    # a slow drift: runs of a few repeats, shorter than the hold
    z[100:160] = z[99] + np.cumsum(np.full((60, 18), 0.006), axis=0)
    t[200:] += 3600 * NS  # a gap
    slow = np.r_[np.arange(300), np.arange(300, t.size, 4)]  # a quarter of the rate from 300 on
    z, t = z[slow], t[slow]
    events = run_detector(detector(decide_every_s=decide_every_s), raw(z), t)
    online = [c.index for c in change_points(events)]
    assert online == whole_array(detector(), raw(z), t)
    # changes are found (the test compares something): 1 for seed 1, whose slow drift replaces
    # frames 100-160, one step among them, and whose steps at 33.5 s cancel
    assert len(online) >= (1 if seed == 1 else 2)


def test_memory_is_bounded_whatever_the_log_length() -> None:
    det = detector()
    rng = np.random.default_rng(8)
    held = []
    for i in range(3000):  # 100 s at 30 Hz
        det.update(i, i * NS // 30, raw(rng.normal(0.0, 0.5, 18)))
        if i in (1500, 2999):
            held.append(det.buffered_frames)
    # about 2 x (blur reference + window + shortest place) of frames, not the whole log
    assert held[1] <= held[0] + 30
    assert held[1] < 2 * (det.latency_s + det.window_s) * 30


# ----------------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    "options",
    [
        {"window_s": 0.0},
        {"threshold": -1.0},
        {"min_window_frames": 0},
        {"spread_ratio": -0.5},
        {"min_place_s": -1.0},
        {"blur_ref_s": 0.0},
        {"max_window_frames": 1},
        {"gap_s": 0.0},
        {"gap_ratio": 0.5},
        {"gap_factor": 0.0},
        {"decide_every_s": -1.0},
        {"window_s": 1e300},  # durations overflowing int64 ns once doubled (a traceback before)
        {"min_place_s": 1e20},
        {"blur_ref_s": 1e30},
        {"gap_s": 1e30},
        {"decide_every_s": 1e30},
        {"static_distance": -0.1},
        {"static_hold_s": -1.0},
        {"reference_scale": (0.2,) * 17 + (0.0,)},
        {"reference_scale": (0.2,) * 17 + (float("nan"),)},
        {"bands": ("high",) * 17 + ("ultra",)},
        {"bands": ("high", "low")},
        {"trim_dimensions": -1},
        {"trim_dimensions": 1.5},
    ],
)
def test_bad_parameters_are_refused_at_construction(options: dict[str, object]) -> None:
    with pytest.raises(DetectorError):
        detector(**options)


def test_the_descriptor_must_fit_the_reference_scale() -> None:
    with pytest.raises(DetectorError, match="reference scale"):
        MeanShiftPlaceDetector(blur_drop=None).update(0, 0, np.ones(18))
    with pytest.raises(DetectorError, match="18"):
        detector().update(0, 0, np.ones(12))
    with pytest.raises(DetectorError, match="trim_dimensions is 18 but the descriptor has 18"):
        detector(trim_dimensions=18).update(0, 0, np.ones(18))
    det = detector()
    det.update(0, 0, np.ones(18))
    with pytest.raises(DetectorError, match="increase"):
        det.update(0, NS, np.ones(18))
    with pytest.raises(DetectorError):
        det.update(1, NS, np.ones(17))
