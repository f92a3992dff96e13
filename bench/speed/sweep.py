"""Cost of `topolog sweep`: 100 settings on a synthetic 5,000-frame descriptor set.

Prints one JSON object. A sweep re-runs only the detection stage (``topolog.pipeline.detect``) on
stored descriptors, once per distinct value of the parameters each method depends on. Measured:

* ``grid_10x10``: ``nu`` x ``tau_3``, 10 values each (100 settings; 10 GIST and 10 bubble runs);
* ``one_run_*``: one uncached detection of each method, so a 100-setting sweep in which every
  setting changes both methods (e.g. ``graph.match_threshold``) costs about 100 x their sum.

Times are also given as ratios to a baseline measured in the same run (a per-column median of the
(5000, 700) bubble descriptors, one memory pass of the data), since the machine is shared.
Run: ``python bench/speed/sweep.py [--frames 5000]``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from topolog.channels.read import CameraResults
from topolog.evaluation import Truth, TruthSegment
from topolog.evaluation.sweep import parse_axis, sweep_results
from topolog.pipeline import detect
from topolog.pipeline.params import Parameters


def synthetic(n_frames: int, length: int = 100) -> tuple[CameraResults, Truth]:
    """Places of ``length`` frames (labels revisited), descriptors that jump between places."""
    rng = np.random.default_rng(0)
    n_places = n_frames // length
    place = np.arange(n_frames) // length
    label = place % 7  # seven places, revisited
    gist = np.exp(rng.normal(size=(7, 18))[label] + 0.1 * rng.normal(size=(n_frames, 18)))
    bubble = rng.random((7, 700))[label] + 0.01 * rng.random((n_frames, 700))
    times = 1_000_000_000 + np.arange(n_frames, dtype=np.int64) * 100_000_000
    rows = tuple(
        TruthSegment(
            int(times[k * length]),
            int(times[k * length]) + length * 100_000_000,
            f"p{k % 7}",
            "place",
        )
        for k in range(n_places)
    )
    results = CameraResults(
        camera="/bench",
        frame_indices=np.arange(n_frames, dtype=np.int64),
        log_times=times,
        stamps=times,
        descriptors={"gist": gist.astype(np.float32), "bubble": bubble.astype(np.float32)},
        eta00=np.full((n_frames, 8), 0.5, np.float32),
        variance=np.full((n_frames, 8), 1.0, np.float32),
        events={"gist": [], "bubble": []},
        primary=None,
    )
    return results, Truth(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    args = parser.parse_args()
    results, truth = synthetic(args.frames)
    frame_truth = truth.at(results.log_times)

    start = time.perf_counter()
    np.median(results.descriptors["bubble"], axis=0)
    baseline = time.perf_counter() - start

    one: dict[str, float] = {}
    for method in ("gist", "bubble"):
        arrays = {method: results.descriptors[method]}
        if method == "bubble":
            arrays.update(eta00=results.eta00, variance=results.variance)  # type: ignore[dict-item]
        start = time.perf_counter()
        # What a sweep runs per setting when nothing is cached: the whole-array detectors.
        detect(results.log_times, params=Parameters(), keep_traces=False, **arrays)
        one[method] = time.perf_counter() - start

    nu = ",".join(f"{v:.2f}" for v in np.linspace(0.3, 1.5, 10))
    tau = ",".join(f"{v:g}" for v in np.linspace(2, 11, 10))
    axes = [parse_axis(f"nu={nu}"), parse_axis(f"tau_3={tau}")]
    start = time.perf_counter()
    sweep = sweep_results(results, frame_truth, axes)
    grid = time.perf_counter() - start
    best = sweep.best()
    print(
        json.dumps(
            {
                "frames": args.frames,
                "baseline_s": round(baseline, 4),
                "grid_10x10": {
                    "settings": len(sweep.rows) // 2,
                    "detector_runs": sweep.detections,
                    "seconds": round(grid, 2),
                    "ratio_to_baseline": round(grid / baseline, 1),
                    "best_f1": {m: round(r.metrics.f1, 3) for m, r in best.items()},
                },
                "one_run_s": {m: round(t, 3) for m, t in one.items()},
                "one_run_ratio_to_baseline": {m: round(t / baseline, 1) for m, t in one.items()},
                "estimated_100_uncached_settings_s": round(100 * sum(one.values()), 1),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
