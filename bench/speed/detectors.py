"""Per-frame update cost of the online detectors, and evidence that it does not grow with length.

Usage::

    python bench/speed/detectors.py [--short 5000] [--long 50000]

Prints JSON: microseconds per ``update`` for D = 18 (GIST) and D = 700 (bubble invariants) over a
short and a long synthetic sequence with place changes every 200 frames, the long/short ratio of
the per-frame cost (about 1 when the cost is constant), and the detector's retained state size at
the end of each run (equal for both lengths when memory is constant). Timings on a shared machine
drift 30-50%: compare only the ratios within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from topolog.detectors import (
    BubblePlaceDetector,
    CausalNormalizer,
    KalmanChangeDetector,
    NormalizedDetector,
)


def signal(n: int, dim: int, seed: int = 0) -> np.ndarray:
    """Positive descriptors with a new place every 200 frames."""
    rng = np.random.default_rng(seed)
    levels = rng.uniform(1.0, 3.0, (n // 200 + 1, dim))
    return np.repeat(levels, 200, axis=0)[:n] * np.exp(rng.normal(0.0, 0.05, (n, dim)))


def state_size(obj: object) -> int:
    """Bytes held by the numpy arrays and lists of a detector (recursively, one level deep)."""
    total = 0
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            total += value.nbytes
        elif isinstance(value, list):
            total += sys.getsizeof(value) + sum(
                v.nbytes if isinstance(v, np.ndarray) else sys.getsizeof(v) for v in value
            )
        elif hasattr(value, "__dict__") and not isinstance(value, type):
            total += state_size(value)
    return total


def run(kind: str, n: int, dim: int) -> dict[str, float]:
    """Feed one synthetic sequence to a fresh detector; timings and final state size."""
    x = signal(n, dim)
    if kind == "kalman":
        detector: object = KalmanChangeDetector(measurement_std=3.2, nu=0.6)
    elif kind == "kalman+causal":
        kalman = KalmanChangeDetector(measurement_std=3.2, nu=0.6)
        detector = NormalizedDetector(kalman, CausalNormalizer())
    else:
        detector = BubblePlaceDetector(tau_3=0.05)
    events = 0
    tail_start = n - max(n // 10, 1)
    start = time.perf_counter()
    tail_time = start
    for i in range(n):
        if i == tail_start:
            tail_time = time.perf_counter()
        events += len(detector.update(i, i, x[i]))  # type: ignore[attr-defined]
    end = time.perf_counter()
    size = state_size(detector)
    events += len(detector.finish())  # type: ignore[attr-defined]
    return {
        "us_per_frame": round(1e6 * (end - start) / n, 2),
        # The last 10% of the frames alone: a cost that grew with length would show here.
        "us_per_frame_last_10pct": round(1e6 * (end - tail_time) / (n - tail_start), 2),
        "events": events,
        "state_bytes": size,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=int, default=5_000)
    parser.add_argument("--long", type=int, default=50_000)
    args = parser.parse_args()
    results: dict[str, object] = {}
    for kind, dims in (("kalman", (18, 700)), ("kalman+causal", (18,)), ("bubble", (700,))):
        for dim in dims:
            short = run(kind, args.short, dim)
            long = run(kind, args.long, dim)
            ratio = long["us_per_frame"] / short["us_per_frame"]
            results[f"{kind}/D={dim}"] = {
                f"n={args.short}": short,
                f"n={args.long}": long,
                "cost_ratio_long_over_short": round(ratio, 3),
                "state_ratio_long_over_short": round(long["state_bytes"] / short["state_bytes"], 3),
            }
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
