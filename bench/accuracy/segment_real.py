"""Change-point F1 of the Kalman detector on the real sequences, fixed defaults.

Usage (``--data DIR``: the folder holding ``pepper-qut-offlinetest/``, whose two sequences carry
the F1, and ``7scenes-redkitchen-every4th/``; the rtabmap corridor is bundled)::

    python bench/accuracy/segment_real.py --data DIR [--nu 1.4] [--sweep]

Prints one JSON object: per sequence and per normalisation (offline = whole-sequence median/MAD,
causal = :class:`~topolog.detectors.CausalNormalizer`), the detected change points, precision,
recall and F1 within the margin, plus false alarms on the 7-Scenes single-room negative control.
``--sweep`` adds F1 over a range of nu (to document where the working value comes from; the
defaults are not tuned per sequence).
"""

from __future__ import annotations

import argparse
import json
from itertools import accumulate
from pathlib import Path

import cv2
import numpy as np
from peer_data import (
    KITCHEN,
    PEPPER,
    add_data_argument,
    cache_key,
    data_folder,
    images,
    read_rgb,
    rtabmap_images,
    tmap_loop_edges,
)

from topolog.descriptors import GIST_DIMENSION_BANDS, PanoramicGist
from topolog.detectors import (
    NORMALIZED_NU,
    CausalNormalizer,
    ChangePoint,
    KalmanChangeDetector,
    NormalizedDetector,
    OfflineNormalizer,
    run_detector,
)

CACHE = Path("/tmp/topolog-bench-gist")


def gist_of(paths: list[Path], name: str) -> np.ndarray:
    """(N, 18) GIST of image files, cached under /tmp by name and the files' state."""
    CACHE.mkdir(exist_ok=True)
    cache = CACHE / f"{name}-{cache_key(*paths)}.npy"
    if cache.exists():
        return np.load(cache)
    gist = PanoramicGist()
    rows = []
    for path in paths:
        rows.append(gist.compute(cv2.cvtColor(read_rgb(path), cv2.COLOR_RGB2GRAY)))
    values = np.asarray(rows, dtype=np.float64)
    np.save(cache, values)
    return values


def sequences(data: Path) -> dict[str, tuple[np.ndarray, list[int] | None, int]]:
    """Return the sequences under ``data`` as ``name -> (descriptors, true changes, margin)``.

    The true change frames are None for a negative control.
    """
    out: dict[str, tuple[np.ndarray, list[int] | None, int]] = {}
    imgs = images(data / PEPPER / "imgs", "*.png")
    if imgs:
        # By-eye truth from SOURCE.txt: strong changes ~70, ~142, ~262, weak ~216 (+-5 frames).
        out["pepper_drive"] = (gist_of(imgs, "pepper_drive"), [70, 142, 216, 262], 10)
    edges = tmap_loop_edges(data)
    if edges:
        keyframes = [f for edge in edges for f in edge]
        bounds = list(accumulate(len(edge) for edge in edges[:-1]))  # where edges 2..7 start
        # Keyframes are ~5-10 source frames apart: a margin of 3 keyframes is ~20-30 frames.
        out["pepper_tmap_loop"] = (gist_of(keyframes, "pepper_tmap_loop"), bounds, 3)
    kitchen = images(data / KITCHEN / "frames", "*.color.jpg")
    if kitchen:
        out["7scenes_redkitchen"] = (gist_of(kitchen, "7scenes_redkitchen"), None, 0)
    out["rtabmap_samples"] = (gist_of(rtabmap_images(), "rtabmap_samples"), None, 0)
    return out


def match(found: list[int], truth: list[int], margin: int) -> dict[str, float]:
    """Greedy one-to-one matching within the margin; precision, recall, F1."""
    unused = list(truth)
    hits = 0
    for f in sorted(found):
        near = [t for t in unused if abs(t - f) <= margin]
        if near:
            unused.remove(min(near, key=lambda t: abs(t - f)))
            hits += 1
    precision = hits / len(found) if found else 0.0
    recall = hits / len(truth) if truth else 0.0
    f1 = 2 * precision * recall / (precision + recall) if hits else 0.0
    return {"precision": round(precision, 3), "recall": round(recall, 3), "f1": round(f1, 3)}


def detect(values: np.ndarray, mode: str, nu: float) -> list[ChangePoint]:
    detector = KalmanChangeDetector(nu=nu, bands=GIST_DIMENSION_BANDS)
    if mode == "offline":
        events = run_detector(detector, OfflineNormalizer().fit_transform(values))
    else:
        events = run_detector(NormalizedDetector(detector, CausalNormalizer()), values)
    return [e for e in events if isinstance(e, ChangePoint)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_argument(parser, required=True)
    parser.add_argument("--nu", type=float, default=NORMALIZED_NU)
    parser.add_argument("--sweep", action="store_true")
    args = parser.parse_args()
    data = data_folder(args.data, required=True)
    assert data is not None
    report: dict[str, object] = {"nu": args.nu, "window": 20, "sequences": {}}
    for name, (values, truth, margin) in sequences(data).items():
        entry: dict[str, object] = {"frames": int(values.shape[0])}
        for mode in ("offline", "causal"):
            found = detect(values, mode, args.nu)
            row: dict[str, object] = {
                "change_points": [c.index for c in found],
                "delays": [c.delay for c in found],
            }
            if truth is not None:
                row.update(match([c.index for c in found], truth, margin))
                if args.sweep:
                    sweep = {}
                    for nu in np.arange(0.3, 1.61, 0.1):
                        cps = [c.index for c in detect(values, mode, float(nu))]
                        sweep[f"{nu:.1f}"] = match(cps, truth, margin)["f1"]
                    row["f1_by_nu"] = sweep
            else:
                row["false_alarms_per_100_frames"] = round(100 * len(found) / values.shape[0], 2)
            entry[mode] = row
        if truth is not None:
            entry["truth"] = truth
            entry["margin"] = margin
        report["sequences"][name] = entry  # type: ignore[index]
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
