"""Where the bubble detector's tau_3 sits on topolog's bubble descriptor, on real sequences.

It measures the chi-square distances between consecutive frames.

Usage::

    python bench/accuracy/bubble_scale.py [--data DIR]

Sequences: the bundled rtabmap corridor, and with ``--data DIR`` the Pepper drive and the 7-Scenes
kitchen (with depth) under it. Prints JSON: per sequence, quantiles of the chi-square distance
between consecutive frames' bubble invariants (:func:`topolog.detectors.chi_square_distance`,
unscaled), and the share of frames the bubble detector marks incoherent at its defaults (tau_3 =
10 times ``DISTANCE_SCALE``), with the transitions and places it finds on each sequence.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
from peer_data import (
    KITCHEN,
    PEPPER,
    add_data_argument,
    cache_key,
    data_folder,
    fail,
    images,
    read_rgb,
    rtabmap_images,
)

from topolog.camera import CameraModel
from topolog.descriptors.bubble import FEATURE_NAMES, BubbleSpace
from topolog.detectors import (
    BubblePlaceDetector,
    PlaceStarted,
    Transition,
    chi_square_distance,
)
from topolog.detectors.bubble import DISTANCE_SCALE

CACHE = Path("/tmp/topolog-bench-bubble")


def bubble_of(
    paths: list[Path], key: str, depth_suffix: str | None = None
) -> dict[str, np.ndarray]:
    """Compute invariants, eta00 and variance of image files.

    They are cached under /tmp by ``key`` and the files' state.
    """
    CACHE.mkdir(exist_ok=True)
    cache = CACHE / f"{key}-{cache_key(*paths)}.npz"
    if cache.exists():
        return dict(np.load(cache))
    space = BubbleSpace()
    inv, eta, var = [], [], []
    for path in paths:
        rgb = read_rgb(path)
        depth = None
        camera = None
        if depth_suffix is not None:
            depth_path = str(path).replace(".color.jpg", depth_suffix)
            raw = cv2.imread(depth_path, cv2.IMREAD_UNCHANGED)
            if raw is None:
                fail(f"{depth_path}: cannot decode")
            depth = raw.astype(np.float32) / 1000.0
            depth[(raw == 0) | (raw == 65535)] = np.nan
            k = np.array([[585.0, 0, 320], [0, 585.0, 240], [0, 0, 1]])
            camera = CameraModel(640, 480, K=k)
        result = space.compute_result(rgb, depth, camera)
        inv.append(result.invariants)
        eta.append(result.eta00)
        var.append(result.variance)
    out = {"invariants": np.array(inv), "eta00": np.array(eta), "variance": np.array(var)}
    np.savez(cache, **out)  # type: ignore[arg-type]  # numpy's stub: ** taken for allow_pickle
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_argument(parser)
    data = data_folder(parser.parse_args().data)
    seqs: dict[str, tuple[list[Path], str | None]] = {
        "pepper_drive": ([] if data is None else images(data / PEPPER / "imgs", "*.png"), None),
        "rtabmap_samples": (rtabmap_images(), None),
        "7scenes_redkitchen": (
            [] if data is None else images(data / KITCHEN / "frames", "*.color.jpg"),
            ".depth.png",
        ),
    }
    report: dict[str, object] = {"distance_scale": DISTANCE_SCALE}
    for name, (paths, depth) in seqs.items():
        if not paths:
            continue
        b = bubble_of(paths, name, depth)
        inv = b["invariants"].astype(np.float64)
        d = np.array([chi_square_distance(inv[i], inv[i - 1]) for i in range(1, len(inv))])
        detector = BubblePlaceDetector(feature_names=FEATURE_NAMES)
        events = []
        incoherent = 0
        for i in range(len(inv)):
            events += detector.update(i, i, inv[i], eta00=b["eta00"][i], variance=b["variance"][i])
            incoherent += not detector.trace()["coherent"]
        events += detector.finish()
        report[name] = {
            "frames": len(inv),
            "chi2_quantiles": {
                q: round(float(np.quantile(d, float(q))), 4) for q in ("0.5", "0.9", "0.95", "0.99")
            },
            "incoherent_share": round(incoherent / len(inv), 3),
            "transitions": [[e.start, e.end] for e in events if isinstance(e, Transition)],
            "place_starts": [e.index for e in events if isinstance(e, PlaceStarted)],
            "eta00_median": np.round(np.median(b["eta00"], axis=0), 4).tolist(),
            "variance_median": np.round(np.median(b["variance"], axis=0), 5).tolist(),
        }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
