"""The peers of ``peers.py``: PySceneDetect's four detectors and ruptures on topolog's GIST.

Each peer is a function ``(sequence, setting) -> change frames`` plus its default setting and a
sweep grid. Settings are plain dicts so that results can be cached and printed.

* PySceneDetect (``scenedetect``): AdaptiveDetector, ContentDetector, HashDetector and
  HistogramDetector, fed the decoded frames (BGR, as its video backends give them) one by one via
  ``process_frame`` and flushed with ``post_process``; a cut at frame ``c`` starts a new scene, i.e.
  is a change point at ``c``. Defaults are the constructors' (``min_scene_len`` 15 frames included).
* ruptures: Pelt (``model="l2"``, its defaults ``min_size=2, jump=5``) and KernelCPD
  (``kernel="linear"`` and ``"rbf"``, ``min_size=2``) on the GIST signal after topolog's offline
  normaliser (log + median/MAD z-score: the signal topolog's Kalman detector sees). ruptures has no
  default penalty; "defaults" use the BIC penalty ``pen = d * log(n)`` for a unit-variance l2 cost
  (``d`` = 18 dimensions; the textbook choice) and ``pen = log(n)`` for the rbf kernel, whose
  per-frame cost is at most 1. A change at breakpoint ``b`` (ruptures' end of a segment, exclusive)
  is a change point at ``b``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from topolog.detectors import OfflineNormalizer

Setting = dict[str, Any]
Runner = Callable[[Any, Setting], list[int]]


def _scenedetect(name: str) -> Runner:
    def run(seq: Any, setting: Setting) -> list[int]:
        from scenedetect import detectors
        from scenedetect.common import FrameTimecode

        detector = getattr(detectors, name)(**setting)
        cuts: list[Any] = []
        for i, image in enumerate(seq.images):
            bgr = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR if image.ndim == 2 else cv2.COLOR_RGB2BGR)
            cuts += detector.process_frame(FrameTimecode(i, fps=10.0), bgr)
        cuts += detector.post_process(FrameTimecode(seq.n - 1, fps=10.0))
        return sorted({int(c.frame_num) for c in cuts if 0 < int(c.frame_num) < seq.n})

    return run


def _signal(seq: Any) -> np.ndarray:
    return OfflineNormalizer().fit_transform(seq.gist)


def _ruptures(algo: str, kernel: str) -> Runner:
    def run(seq: Any, setting: Setting) -> list[int]:
        import ruptures as rpt

        signal = _signal(seq)
        n, d = signal.shape
        if algo == "pelt":
            model = rpt.Pelt(model=kernel, min_size=2, jump=5)
        else:
            model = rpt.KernelCPD(kernel=kernel, min_size=2)
        model.fit(signal)
        if "n_bkps" in setting:
            count = setting["n_bkps"]
            if count == "true" and seq.truth is not None:
                count = len(seq.truth.regions)
            if not isinstance(count, int) or count < 1:
                return []
            bkps = model.predict(n_bkps=count)
        else:
            pen = setting.get("pen")
            if pen is None:  # the default: BIC
                pen = (1 if kernel == "rbf" else d) * math.log(n)
            bkps = model.predict(pen=float(pen))
        return [int(b) for b in bkps if 0 < b < n]

    return run


SCENEDETECT: dict[str, tuple[Setting, list[Setting]]] = {
    "AdaptiveDetector": (
        {},
        [
            {"adaptive_threshold": a, "min_content_val": m, "min_scene_len": s}
            for a in (1.5, 2.0, 3.0, 4.0)
            for m in (5.0, 15.0)
            for s in (3, 15)
        ],
    ),
    "ContentDetector": (
        {},
        [{"threshold": t, "min_scene_len": s} for t in (5, 8, 12, 17, 22, 27) for s in (3, 15)],
    ),
    "HashDetector": (
        {},
        [
            {"threshold": t, "min_scene_len": s}
            for t in (0.15, 0.2, 0.25, 0.3, 0.35, 0.45)
            for s in (3, 15)
        ],
    ),
    "HistogramDetector": (
        {},
        [
            {"threshold": t, "min_scene_len": s}
            for t in (0.02, 0.05, 0.1, 0.15, 0.2, 0.3)
            for s in (3, 15)
        ],
    ),
}

_PENALTIES = [0.5, 1, 2, 5, 10, 20, 50, 100, 200, 500]
RUPTURES: dict[str, tuple[tuple[str, str], Setting, list[Setting]]] = {
    "ruptures_Pelt_l2": (
        ("pelt", "l2"),
        {},
        [{"pen": p} for p in _PENALTIES],  # Pelt takes a penalty only
    ),
    "ruptures_KernelCPD_linear": (
        ("kernel", "linear"),
        {},
        [{"pen": p} for p in _PENALTIES] + [{"n_bkps": "true"}],
    ),
    "ruptures_KernelCPD_rbf": (
        ("kernel", "rbf"),
        {},
        [{"pen": p} for p in (0.1, 0.2, 0.5, 1, 2, 5, 10, 20)] + [{"n_bkps": "true"}],
    ),
}


def peers() -> dict[str, tuple[Runner, Setting, list[Setting]]]:
    """Return the peer methods: ``name -> (runner, default setting, sweep grid)``."""
    out: dict[str, tuple[Runner, Setting, list[Setting]]] = {}
    for name, (default, grid) in SCENEDETECT.items():
        out[f"scenedetect_{name}"] = (_scenedetect(name), default, grid)
    for name, ((algo, kernel), default, grid) in RUPTURES.items():
        out[name] = (_ruptures(algo, kernel), default, grid)
    return out
