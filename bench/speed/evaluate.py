"""Cost of the evaluation metrics, and the random-detection floor on a Pepper-drive-shaped truth.

Prints one JSON object. Timings are ratios against a baseline measured in the same run (one
``np.searchsorted`` of the frame times into the truth rows, the irreducible step of ``Truth.at``),
so they survive the load on a shared machine. Run: ``python bench/speed/evaluate.py``.
"""

from __future__ import annotations

import json

import numpy as np
from common import best_of

from topolog.evaluation import Truth, TruthSegment, evaluate_method, random_baseline


def _long_truth(n_frames: int, n_places: int, rng: np.random.Generator) -> Truth:
    """Places of random length with 5-frame transitions between them, labels revisited."""
    # Evenly spread cuts with jitter, so that every place is longer than its 5-frame transition.
    step = n_frames // n_places
    cuts = step * np.arange(1, n_places) + rng.integers(-step // 4, step // 4, size=n_places - 1)
    edges = [0, *cuts.tolist(), n_frames]
    rows: list[TruthSegment] = []
    for k in range(n_places):
        start, end = edges[k], edges[k + 1]
        if k:
            rows.append(TruthSegment(start, start + 5, f"t{k}", "transition"))
            start += 5
        rows.append(TruthSegment(start, end, f"p{k % 7}", "place"))
    return Truth(tuple(rows), unit="frame")


def main() -> None:
    rng = np.random.default_rng(0)
    n = 5000
    truth = _long_truth(n, 60, rng)
    times = np.arange(n, dtype=np.int64) * 100_000_000
    starts = np.array([s.start for s in truth.segments])
    base, _ = best_of(lambda: np.searchsorted(starts, np.arange(n), side="right"), 50)
    frames = truth.at(times)
    detections = np.sort(rng.choice(np.arange(1, n), size=80, replace=False))
    nodes = np.repeat(np.arange(100) % 9, n // 100)
    t_at, _ = best_of(lambda: truth.at(times))
    t_eval, _ = best_of(
        lambda: evaluate_method(frames, change_points=detections, node_ids=nodes, margin_frames=5)
    )
    t_base, _ = best_of(lambda: random_baseline(n, 80, frames, margin=5, trials=1000), 2)

    # The Pepper office drive (322 frames), places judged by eye in the data's SOURCE.txt:
    # 0-69 desks, 70-141 window wall, 142-215 corridor, 216-261 partition, 262-321 second area.
    pepper = Truth(
        tuple(
            TruthSegment(s, e, label, "place")
            for s, e, label in [
                (0, 70, "desks"),
                (70, 142, "window"),
                (142, 216, "corridor"),
                (216, 262, "partition"),
                (262, 322, "second-area"),
            ]
        ),
        unit="frame",
    ).at(np.arange(322, dtype=np.int64))
    floors = {
        f"k{k}_m{m}": random_baseline(322, k, pepper, margin=m, trials=2000, seed=0).to_dict()
        for k in (4, 8)
        for m in (5, 10)
    }
    print(
        json.dumps(
            {
                "frames": n,
                "searchsorted_baseline_s": base,
                "truth_at_x_baseline": t_at / base,
                "evaluate_method_x_baseline": t_eval / base,
                "evaluate_method_ms": 1e3 * t_eval,
                "random_baseline_1000_trials_ms": 1e3 * t_base,
                "random_baseline_x_evaluate_method": t_base / t_eval,
                "pepper_drive_random_floor": floors,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
