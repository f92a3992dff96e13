"""Single-room negatives and metamorphic variants of the real sequences, for ``peers.py``.

Imported by ``peers.py`` as ``peer_variants`` (see ``bench/README.md``: scripts run as files).

Every variant is a :class:`peer_data.Sequence` whose frames, descriptors and truth are those of a
base sequence re-indexed (no descriptor is computed again: GIST is per frame, so the frames of a
variant log would give the same vectors), with its own clock:

* ``<base>/every2``, ``/every4``: every 2nd / 4th frame, at half / a quarter of the rate;
* ``<base>/pause10s``: the frame at a third of the log repeated for 10 s (the robot stands still);
* ``<base>/reversed``: the frames backwards (offline the change points must mirror);
* ``<base>/ratedrop``: the first third at the full rate, then every 4th frame (a camera or a
  recorder throttled mid-log: a quarter of the rate from there on);
* ``<base>/gap60s``: every frame, with the clock jumping 60 s at a third of the log (the camera
  off for a minute while the robot stands still);
* ``<base>/repeat4``: every frame delivered 4 times, at 4 times the rate (a driver publishing
  each picture of a slower camera several times);
* ``<base>/rate4x``: 4 times the rate, three new frames between each two, their descriptors
  interpolated (GIST in log space, the others linearly): a faster camera on the same drive. A
  proxy (a blend of two frames' descriptors is not the descriptor of the frame between them),
  the one variant whose descriptors are not the base's;
* ``<base>/still_ends``, ``/pause_at_changes``, ``/stand_drive_stand@<frame>`` (labelled
  sequences, :func:`pauses`): the robot standing still (its frame repeated) for 30 s before the
  first and after the last frame; for 30 s at the middle frame of every true change (waiting at
  a door); and each true change alone, 4 s of frames on either side, standing 30 s before and
  after (a short log that stands, drives through a door and stands). Scored against the truth;
* ``cut:<base>:<label>@<first>``: one true place of a labelled sequence (a single room);
* ``patrol:<base>``: a long log in one place (:func:`patrols`): the frames of a one-place
  sequence (the kitchen, a cut) played forwards and backwards, turning at random, for
  :data:`PATROL_FRAMES` frames at its rate (a robot patrolling one room or corridor);
* ``neg:<kind>@<rate>Hz``: hard negatives made from one real frame (rtabmap corridor frame 30,
  20 s at 10 Hz and at 30 Hz): the camera swaying across the view, and on top of that rolling
  (swinging, or turned by 30 degrees at 10 s and held), lights changing, bursts of motion blur
  (15 and 31 pixels) or defocus, sensor noise, a person walking past, or a hand-held shake;
  and a hand-held camera turned about its three axes in turn (yaw, pitch, roll: ``rpy``).
  These go through ``topolog import`` and the pipeline like the others;
* ``photos:<base>#<k>``: a photo-stream proxy (a wearable camera's day, one photo every ~30 s):
  17 events, each a true place of ``<base>`` seen from its frames in a random order (a person
  looks around; no two events in a row in the same place), 20 to 89 photos long, the clock
  jumping 10 to 60 minutes between one event in five (the camera off). Labelled: each event
  start is a true change, matched within 3 photos;
* ``walk:<base>#<k>``: the same, with views that drift through the place (each photo at most 2
  frames of the place from the one before) instead of coming in no order;
* ``photos:pooled#<k>``, ``walk:pooled#<k>``: the same drawn from the places of every real
  sequence at once (:func:`pooled`: the Pepper office floor, the rtabmap corridor's building and
  the 7-Scenes kitchen), so that an event may follow one in another building, as a day's events
  do (home, a street, an office).

The clock of a sequence is its assumed real rate (:data:`peer_data.REAL_RATE_HZ`): the image
folders carry no time stamps, and the ``place`` method measures its windows in seconds.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import cv2
import numpy as np
from peer_data import CACHE, RTABMAP, Sequence, _imported, _load_log, _sequence

from topolog.evaluation.truth import truth_from_labels

NS = 1_000_000_000


def _labels(seq: Sequence) -> list[str]:
    """Per-frame truth labels of ``seq`` (``transition:`` prefixed), as the simulator writes."""
    assert seq.truth is not None
    return [
        ("transition:" + label if kind == "transition" else label)
        for label, kind in zip(seq.truth.labels, seq.truth.kinds, strict=True)
    ]


def derive(
    seq: Sequence, name: str, index: np.ndarray, clock: np.ndarray, margin: int | None = None
) -> Sequence:
    """Return ``seq`` re-indexed by ``index`` (frames of the base) with log times ``clock`` (ns)."""
    truth = None
    if seq.truth is not None:
        labels = _labels(seq)
        # distinct stamps for the truth rows: a repeated frame keeps its label
        stamps = np.arange(index.size, dtype=np.int64) * NS
        truth = truth_from_labels(stamps, [labels[i] for i in index]).at(stamps)
    return dataclasses.replace(
        seq,
        name=name,
        images=[seq.images[i] for i in index],
        log_times=np.asarray(clock, np.int64),
        gist=seq.gist[index],
        bubble=seq.bubble[index],
        eta00=seq.eta00[index],
        variance=seq.variance[index],
        truth=truth,
        margin=seq.margin if margin is None else margin,
        rate_hz=None,
    )


def metamorphic(seq: Sequence) -> list[Sequence]:
    """Return the every-2nd, every-4th, paused, reversed, rate-drop, 60 s gap and x4 variants."""
    t = seq.clock()
    n = seq.n
    out = []
    for step in (2, 4):
        index = np.arange(0, n, step)
        out.append(
            derive(seq, f"{seq.name}/every{step}", index, t[index], -(-seq.margin // step))
        )
    at = n // 3
    interval = int(np.median(np.diff(t)))
    repeats = max(1, round(10 * NS / interval))
    index = np.r_[np.arange(at), np.full(repeats, at - 1), np.arange(at, n)]
    clock = np.r_[t[:at], t[at - 1] + interval * np.arange(1, repeats + 1), t[at:] + 10 * NS]
    out.append(derive(seq, f"{seq.name}/pause10s", index, clock))
    out.append(derive(seq, f"{seq.name}/reversed", np.arange(n)[::-1], t[-1] - t[::-1]))
    index = np.r_[np.arange(at), np.arange(at, n, 4)]
    out.append(derive(seq, f"{seq.name}/ratedrop", index, t[index], -(-seq.margin // 4)))
    clock = np.r_[t[:at], t[at:] + 60 * NS]
    out.append(derive(seq, f"{seq.name}/gap60s", np.arange(n), clock))
    copies = np.tile(np.arange(4) * (interval // 4), n)
    out.append(derive(seq, f"{seq.name}/repeat4", np.repeat(np.arange(n), 4),
                      np.repeat(t, 4) + copies))
    out.append(faster(seq, RATE_FACTOR))
    return out


#: how many times the base's rate the ``rate4x`` variant runs at
RATE_FACTOR = 4


def faster(seq: Sequence, factor: int) -> Sequence:
    """Return ``seq`` at ``factor`` times its rate, descriptors interpolated between frames.

    Frame ``j`` lies at ``j / factor`` of the base's frames: its GIST is interpolated in log
    space (the ``place`` method's units), the bubble descriptors and their extras linearly; its
    image and truth label are those of the nearest base frame.
    """
    t = seq.clock().astype(np.float64)
    n = (seq.n - 1) * factor + 1
    at = np.arange(n) / factor
    lo = np.minimum(np.floor(at).astype(np.int64), seq.n - 2)
    w = (at - lo)[:, None]

    def blend(values: np.ndarray, log: bool = False) -> np.ndarray:
        v = np.log(values.astype(np.float64)) if log else values.astype(np.float64)
        out = (1 - w) * v[lo] + w * v[lo + 1]
        return (np.exp(out) if log else out).astype(values.dtype)

    nearest = np.rint(at).astype(np.int64)
    variant = derive(seq, f"{seq.name}/rate{factor}x", nearest,
                     np.rint((1 - w[:, 0]) * t[lo] + w[:, 0] * t[lo + 1]).astype(np.int64),
                     seq.margin * factor)
    return dataclasses.replace(
        variant, gist=blend(seq.gist, log=True), bubble=blend(seq.bubble),
        eta00=blend(seq.eta00), variance=blend(seq.variance),
    )


#: frames of a patrol variant (7 minutes of the kitchen at 7.5 Hz, 17 of a drive cut at 3 Hz)
PATROL_FRAMES = 3000
#: a patrol turns back at each frame with this probability (and at either end)
PATROL_TURN = 0.02


def patrols(places: list[Sequence]) -> list[Sequence]:
    """Return a patrol of each one-place sequence of at least 60 frames (module docstring).

    The frames are played at the sequence's own interval, one step a frame, forwards or
    backwards, so that neighbouring frames stay neighbours (no jump a real camera could not
    make) while the log lasts far longer than the place's own: every view of the place comes
    back many times, as in a robot's patrol. Seeded (the same every run).
    """
    out = []
    for k, place in enumerate(p for p in places if p.truth is None and p.n >= 60):
        rng = np.random.default_rng(2000 + k)
        index, at, step = [], 0, 1
        for _ in range(PATROL_FRAMES):
            index.append(at)
            if rng.random() < PATROL_TURN or not 0 <= at + step < place.n:
                step = -step
            at += step
        interval = int(np.median(np.diff(place.clock())))
        frames = np.asarray(index, np.int64)
        out.append(derive(place, f"patrol:{place.name.removeprefix('cut:')}", frames,
                          interval * np.arange(frames.size, dtype=np.int64)))
    return out


#: how long the robot stands still in the pause variants, and how much of the log either side
#: of a change the stand-drive-stand variants keep, seconds
PAUSE_S = 30.0
DRIVE_SIDE_S = 4.0


def pauses(seq: Sequence) -> list[Sequence]:
    """Return the pause variants of a labelled sequence (module docstring), scored on truth.

    A pause repeats one frame (label included) at the stream's interval. The robot standing
    still is the common case that the repeat rule cuts from the detector's clock; these check
    that no change is lost to it.
    """
    if seq.truth is None:
        return []
    t = seq.clock()
    n = seq.n
    interval = int(np.median(np.diff(t)))
    still = max(1, round(PAUSE_S * NS / interval))

    def stand(frame: int) -> tuple[np.ndarray, np.ndarray]:
        return np.full(still, frame), interval * np.arange(1, still + 1)

    def joined(pieces: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
        """Frames and clock of pieces played one after another (each clock starts at 0)."""
        index, clock, now = [], [], 0
        for frames, times in pieces:
            if not frames.size:
                continue
            index.append(frames)
            clock.append(now + times - times[0])
            now += int(times[-1] - times[0]) + interval
        return np.concatenate(index), np.concatenate(clock)

    every = (np.arange(n), t)
    out = [derive(seq, f"{seq.name}/still_ends", *joined([stand(0), every, stand(n - 1)]))]
    pieces, start = [], 0
    for first, last in seq.truth.regions:
        middle = int(first + last) // 2
        pieces += [(np.arange(start, middle), t[start:middle]), stand(middle)]
        start = middle
    pieces.append((np.arange(start, n), t[start:]))
    out.append(derive(seq, f"{seq.name}/pause_at_changes", *joined(pieces)))
    side = max(2, round(DRIVE_SIDE_S * NS / interval))
    for first, last in seq.truth.regions:
        a, b = max(0, int(first) - side), min(n - 1, int(last) + side)
        drive = (np.arange(a, b + 1), t[a : b + 1])
        out.append(derive(seq, f"{seq.name}/stand_drive_stand@{first}",
                          *joined([stand(a), drive, stand(b)])))
    return out


def cuts(seq: Sequence) -> list[Sequence]:
    """Return each true place of ``seq`` as a sequence of its own (a single room, no truth)."""
    if seq.truth is None:
        return []
    t = seq.clock()
    out = []
    segment = seq.truth.segment
    for row in np.unique(segment[segment >= 0]):
        frames = np.flatnonzero(segment == row)
        if seq.truth.kinds[frames[0]] != "place" or frames.size < 4:
            continue
        name = f"cut:{seq.name}:{seq.truth.labels[frames[0]]}@{frames[0]}"
        cut = derive(seq, name, frames, t[frames] - t[frames[0]])
        out.append(dataclasses.replace(cut, truth=None))
    return out


#: the photo-stream proxies: streams per labelled sequence, events per stream, seconds between
#: photos (each interval drawn within +-20 % of it)
PHOTO_STREAMS = 6
PHOTO_EVENTS = 17
PHOTO_INTERVAL_S = 30.0


#: the walking proxies' largest step through a place's frames from one photo to the next
PHOTO_WALK_STEP = 2


def pooled(seqs: list[Sequence]) -> Sequence:
    """Return the real sequences one after another as one labelled sequence (for photo streams).

    Each frame is labelled ``<sequence>:<its place>``, a one-place sequence's frames
    ``<sequence>:room``; transitions (and frames without truth) stay transitions, so no event is
    drawn from them. The clock is not meant to be run: :func:`photo_streams` gives its own.
    """
    labels: list[str] = []
    for seq in seqs:
        if seq.truth is None:
            labels += [f"{seq.name}:room"] * seq.n
            continue
        for label, kind in zip(seq.truth.labels, seq.truth.kinds, strict=True):
            labels.append(f"{seq.name}:{label}" if kind == "place" else f"transition:{seq.name}")
    stamps = np.arange(len(labels), dtype=np.int64) * NS
    return dataclasses.replace(
        seqs[0],
        name="pooled",
        images=[image for seq in seqs for image in seq.images],
        log_times=stamps,
        gist=np.concatenate([seq.gist for seq in seqs]),
        bubble=np.concatenate([seq.bubble for seq in seqs]),
        eta00=np.concatenate([seq.eta00 for seq in seqs]),
        variance=np.concatenate([seq.variance for seq in seqs]),
        truth=truth_from_labels(stamps, labels).at(stamps),
        rate_hz=None,
    )


def photo_streams(seq: Sequence, *, walk: bool = False) -> list[Sequence]:
    """Return photo-stream proxies of a labelled sequence (seeded: the same every run).

    A wearable camera's photos of one event are views of one place: each event draws its photos
    from one true place's frames, never the same frame twice in a row (a repeat would be a
    pause). Without ``walk`` they come in no order (a person looking around); with it, each
    photo is at most :data:`PHOTO_WALK_STEP` frames of the place from the one before (views that
    drift through the place, as when sitting or walking in it). The stream's truth is the places'
    labels, so each event start is a change.
    """
    if seq.truth is None:
        return []
    labels = np.asarray(seq.truth.labels)
    places = {
        label: np.flatnonzero((labels == label) & (np.asarray(seq.truth.kinds) == "place"))
        for label in dict.fromkeys(seq.truth.labels)
    }
    places = {label: frames for label, frames in places.items() if frames.size >= 4}
    if len(places) < 2:
        return []  # a day of one place has no change to find
    out = []
    for k in range(PHOTO_STREAMS):
        rng = np.random.default_rng(1000 + k)
        index: list[int] = []
        clock: list[float] = []
        now, previous = 0.0, None
        for event in range(PHOTO_EVENTS):
            label = str(rng.choice([p for p in places if p != previous]))
            previous = label
            if event and rng.random() < 0.2:
                now += rng.uniform(600.0, 3600.0)  # the camera off between two events
            frames = places[label]
            at, last = (int(rng.integers(frames.size)) if walk else 0), -1
            for _ in range(int(rng.integers(20, 90))):
                if walk:
                    at = int(np.clip(at + rng.integers(-PHOTO_WALK_STEP, PHOTO_WALK_STEP + 1),
                                     0, frames.size - 1))
                    if frames[at] == last:  # stood still: take the next frame instead
                        at = at + 1 if at + 1 < frames.size else at - 1
                    last = int(frames[at])
                else:
                    last = int(rng.choice(frames[frames != last]))
                index.append(last)
                clock.append(now)
                now += PHOTO_INTERVAL_S * rng.uniform(0.8, 1.2)
        times = np.round(np.asarray(clock) * NS).astype(np.int64)
        name = f"{'walk' if walk else 'photos'}:{seq.name}#{k}"
        out.append(derive(seq, name, np.asarray(index), times, margin=3))
    return out


# Each hard negative is a function of the base frame and the time in seconds, so that it is the
# same motion at every frame rate. The camera always moves (a slow sway across the corridor):
# on a camera that stands still the nuisances would be repeats of one view, which the detector
# takes as a pause and does not judge, and the negative would test nothing.
def _sway(base: np.ndarray, s: float) -> np.ndarray:
    h, w = base.shape[:2]
    width = int(0.8 * w)
    x = int((w - width) / 2 * (1 + np.sin(2 * np.pi * s / 10.0)))
    return cv2.resize(base[:, x : x + width], (w, h))


def _roll(base: np.ndarray, s: float) -> np.ndarray:
    h, w = base.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), 15 * np.sin(2 * np.pi * s / 8.0), 1.1)
    return cv2.warpAffine(_sway(base, s), turn, (w, h))


def _lights(base: np.ndarray, s: float) -> np.ndarray:
    gain = 0.6 + 0.25 * (1 + np.sin(2 * np.pi * s / 15.0))
    return np.clip(_sway(base, s) * gain, 0, 255).astype(np.uint8)


#: a horizontal motion blur 15 pixels long (6 % of the width: a fast pan within one exposure)
_SMEAR = np.full((1, 15), 1 / 15, np.float32)


def _blur(base: np.ndarray, s: float) -> np.ndarray:
    """Smear the swaying view 2 s of every 6 s (motion blur: the camera turning fast)."""
    frame = _sway(base, s)
    return cv2.filter2D(frame, -1, _SMEAR) if (s % 6.0) >= 4.0 else frame


_HEAVY_SMEAR = np.full((1, 31), 1 / 31, np.float32)


def _heavy_smear(base: np.ndarray, s: float) -> np.ndarray:
    """Smear the swaying view by 31 pixels (12 % of the width) 2 s of every 6 s."""
    frame = _sway(base, s)
    return cv2.filter2D(frame, -1, _HEAVY_SMEAR) if (s % 6.0) >= 4.0 else frame


def _defocus(base: np.ndarray, s: float) -> np.ndarray:
    """Defocus the swaying view heavily (Gaussian, sigma 8 pixels) 2 s of every 6 s."""
    frame = _sway(base, s)
    return cv2.GaussianBlur(frame, (21, 21), 8) if (s % 6.0) >= 4.0 else frame


def _held_roll(base: np.ndarray, s: float) -> np.ndarray:
    """Roll the swaying camera by 30 degrees at 10 s and hold it (mid-log: a judged boundary).

    Zoomed by 1.55 throughout, so that the rolled view has image content in its corners (no
    border fill) and the zoom does not change when it rolls.
    """
    h, w = base.shape[:2]
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), 30.0 if s >= 10.0 else 0.0, 1.55)
    return cv2.warpAffine(_sway(base, s), turn, (w, h))


def _noise(base: np.ndarray, s: float) -> np.ndarray:
    noise = np.random.default_rng(int(s * 1000)).normal(0, 6, base.shape)
    return np.clip(_sway(base, s) + noise, 0, 255).astype(np.uint8)


def _person(base: np.ndarray, s: float) -> np.ndarray:
    h, w = base.shape[:2]
    out = _sway(base, s)
    if 5.0 <= s < 15.0:
        x = int((s - 5.0) / 10.0 * w)
        cv2.rectangle(out, (x, int(0.2 * h)), (x + w // 6, h), (40, 40, 60), -1)
    return out


def _handheld(base: np.ndarray, s: float) -> np.ndarray:
    """Hold the camera by hand: the sway, a roll of a few degrees and a shake (smooth in time)."""
    h, w = base.shape[:2]
    shake = [sum(np.sin(2 * np.pi * s * f + p) for f, p in ((0.7, k), (1.9, 2 * k), (3.1, 3 * k)))
             for k in (1.0, 2.0, 3.0)]
    turn = cv2.getRotationMatrix2D(
        (w / 2 + 4 * shake[0], h / 2 + 4 * shake[1]), 4 * shake[2], 1.15
    )
    return cv2.warpAffine(_sway(base, s), turn, (w, h))


def _rpy(base: np.ndarray, s: float) -> np.ndarray:
    """Turn a hand-held camera about its three axes in turn, as at a desk (TUM's fr1/rpy).

    The view is a 2x zoom into the frame (the frame stands for the scene around the camera). It
    yaws across the whole frame for 7 s, pitches over its whole height for the next 7 s, then
    rolls by up to 35 degrees, each swing 3.5 s long: larger turns than the sway, and each
    window's views differ from the other window's (the medians of a yawing and of a pitching
    camera).
    """
    h, w = base.shape[:2]
    swing = np.sin(2 * np.pi * s / 3.5)
    yaw = swing if s < 7.0 else 0.0
    pitch = swing if 7.0 <= s < 14.0 else 0.0
    roll = 35.0 * swing if s >= 14.0 else 0.0
    cx, cy = w / 2 * (1 + yaw / 2), h / 2 * (1 + pitch / 2)
    turn = cv2.getRotationMatrix2D((cx, cy), roll, 2.0)  # 2x zoom about the view's centre
    turn[:, 2] += (w / 2 - cx, h / 2 - cy)
    return cv2.warpAffine(base, turn, (w, h), borderMode=cv2.BORDER_REFLECT)


HARD_NEGATIVES: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "pan": _sway,
    "roll": _roll,
    "held_roll": _held_roll,
    "lights": _lights,
    "blur_bursts": _blur,
    "heavy_smear_bursts": _heavy_smear,
    "defocus_bursts": _defocus,
    "noise": _noise,
    "person": _person,
    "handheld": _handheld,
    "rpy": _rpy,
}
#: the rates each hard negative is made at: the bench's import rate, and a camera's 30 Hz
HARD_NEGATIVE_RATES_HZ = (10.0, 30.0)
HARD_NEGATIVE_SECONDS = 20.0


def hard_negatives() -> list[Sequence]:
    """Return the hard negatives made from rtabmap corridor frame 30 (one place each)."""
    base = cv2.resize(cv2.imread(str(RTABMAP / "samples" / "30.jpg")), (256, 192))
    out = []
    for rate in HARD_NEGATIVE_RATES_HZ:
        for kind, make in HARD_NEGATIVES.items():
            name = f"neg_moving_{kind}_{rate:g}hz"
            folder = CACHE / name
            if not folder.is_dir():
                folder.mkdir(parents=True)
                for i in range(int(HARD_NEGATIVE_SECONDS * rate)):
                    cv2.imwrite(str(folder / f"{i:04d}.jpg"), make(base, i / rate))
            mcap = _imported(name, folder, image_glob="*.jpg")
            seq = _sequence(f"neg:{kind}@{rate:g}Hz", _load_log(name, mcap), None, 5, "real")
            out.append(dataclasses.replace(seq, rate_hz=rate))
    return out
