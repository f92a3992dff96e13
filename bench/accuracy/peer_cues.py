"""Whether histogram cues help topolog's GIST change points: the README "Accuracy" experiment.

Usage::

    python bench/accuracy/peer_cues.py [--data DIR]

Same real sequences and cached descriptors as ``peers.py`` (without ``--data``: the bundled rtabmap
corridor alone). Variants, each over a small grid of Kalman
window / nu / min_dimensions:

* ``gist``: the normalised GIST alone (the pipeline's input);
* ``gist+hist`` / ``gist+histc``: GIST plus a 16-bin luma histogram (plus a 6x3 hue/saturation
  histogram), square-rooted (Hellinger: variance-stabilising for proportions) and median/MAD
  z-scored, fed to the same Kalman detector;
* ``fusion``: Kalman change points on GIST, plus cuts where the frame-to-frame Hellinger distance
  of luma histograms exceeds ``k`` robust standard deviations, a cut replacing any change point
  within half a window.

Prints one JSON line per variant and setting: F1 per sequence with truth, false alarms per 100
frames on 7-Scenes, and the mean F1 over the real sequences.
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging

import cv2
import numpy as np
from peer_data import Sequence, add_data_argument, data_folder, load_sequences

from topolog.descriptors import GIST_DIMENSION_BANDS
from topolog.detectors import (
    ChangePoint,
    KalmanChangeDetector,
    OfflineNormalizer,
    run_detector,
)
from topolog.evaluation.scores import evaluate_method


def histogram(image: np.ndarray, *, bins: int = 16, colour: bool = False) -> np.ndarray:
    """Luma histogram (fractions, ``(bins,)``), with a 6x3 hue/saturation one appended."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    h = cv2.calcHist([gray], [0], None, [bins], [0, 256]).ravel()
    h = h / h.sum()
    if colour and image.ndim == 3:
        hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
        c = cv2.calcHist([hsv], [0, 1], None, [6, 3], [0, 180, 0, 256]).ravel()
        h = np.r_[h, c / c.sum()]
    return h


def kalman(x: np.ndarray, bands: list[str], **kw: object) -> list[int]:
    events = run_detector(KalmanChangeDetector(bands=bands, **kw), x)  # type: ignore[arg-type]
    return [e.index for e in events if isinstance(e, ChangePoint)]


def cuts(seq: Sequence, k: float, separation: int) -> list[int]:
    """Frames whose luma-histogram distance to the previous frame is > k robust stds."""
    h = np.sqrt(np.array([histogram(im) for im in seq.images]))
    d = np.r_[0.0, np.sqrt(0.5 * ((h[1:] - h[:-1]) ** 2).sum(1))]
    med = np.median(d[1:])
    z = (d - med) / max(1.4826 * float(np.median(np.abs(d[1:] - med))), 1e-6)
    out: list[int] = []
    for t in np.flatnonzero(z > k):
        if out and t - out[-1] < separation:
            out[-1] = int(t) if z[t] > z[out[-1]] else out[-1]
        else:
            out.append(int(t))
    return out


def score(seq: Sequence, found: list[int]) -> float:
    points = np.array(sorted(found), np.int64)
    if seq.truth is None:
        return round(100 * len(points) / seq.n, 1)
    return round(evaluate_method(seq.truth, change_points=points, margin_frames=seq.margin).f1, 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_argument(parser)
    args = parser.parse_args()
    data = data_folder(args.data)
    logging.getLogger("topolog").setLevel(logging.ERROR)
    seqs = load_sequences(data, sim=False)
    real = [s.name for s in seqs if s.truth is not None]
    gist = {s.name: OfflineNormalizer().fit_transform(s.gist) for s in seqs}
    hists = {
        colour: {
            s.name: OfflineNormalizer(log=False, min_scale=1e-3).fit_transform(
                np.sqrt(np.array([histogram(im, colour=colour) for im in s.images]))
            )
            for s in seqs
        }
        for colour in (False, True)
    }

    def emit(variant: str, setting: dict[str, object], results: dict[str, float]) -> None:
        mean = round(float(np.mean([results[n] for n in real])), 3)
        print(json.dumps({"variant": variant, **setting, **results, "mean_real_f1": mean}))

    grid = list(itertools.product((10, 20), (0.45, 0.6, 0.8), (6, 8)))
    for variant in ("gist", "gist+hist", "gist+histc"):
        for w, nu, md in grid:
            results = {}
            for s in seqs:
                parts, bands = [gist[s.name]], list(GIST_DIMENSION_BANDS)
                if variant != "gist":
                    h = hists[variant == "gist+histc"][s.name]
                    parts.append(h)
                    bands += ["medium"] * h.shape[1]
                found = kalman(np.hstack(parts), bands, window=w, nu=nu, min_dimensions=md)
                results[s.name] = score(s, found)
            emit(variant, {"window": w, "nu": nu, "min_dimensions": md}, results)
    for (w, nu), k in itertools.product(((10, 0.45), (20, 0.6)), (6, 8, 10, 14, 20)):
        results = {}
        for s in seqs:
            points = kalman(gist[s.name], list(GIST_DIMENSION_BANDS), window=w, nu=nu)
            hard = cuts(s, k, w // 2)
            fused = hard + [c for c in points if all(abs(c - x) >= w // 2 for x in hard)]
            results[s.name] = score(s, fused)
        emit("fusion", {"window": w, "nu": nu, "k": k}, results)


if __name__ == "__main__":
    main()
