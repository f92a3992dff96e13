"""Whole-array detectors against the online ones, on the same 5,000 synthetic frames in one run.

Usage::

    python bench/speed/detect_arrays.py [--frames 5000] [--repeat 5]

Prints one JSON object. For each method (Kalman on D = 18 normalised GIST-like values, bubble on
D = 700 invariants with informativeness values), with the pipeline's default parameters:

* ``online_ms``: feeding the online detector row by row (``run_detector``), what
  ``topolog.pipeline.detect`` does today;
* ``batch_ms``: one whole-array run from scratch (:func:`kalman_events` / :func:`bubble_events`);
* ``precompute_ms`` and ``batch_reuse_ms``: the part that a sweep can share between settings
  (Kalman: the filter's k curves, for settings of nu / min_dimensions / agreement / hold; bubble:
  the consecutive chi-square distances, for every setting) and one run given it;
* ``sweep_100_ms``: 100 settings (10 x 10 grid) through the batch form with the shared part
  computed once;
* ``equal``: the batch events equal the online events (checked on every timed run);
* ``kalman_d18_causal``: the same behind the causal normaliser, whose output
  (``causal_feed``, independent of every detector parameter) is the shared part.

Timings are the best of ``--repeat`` runs (online: best of 2); ``*_per_baseline`` divide by a
baseline measured in the same run (a per-column median of the (N, 700) bubble array, one memory
pass of the data), since the machine is shared and absolute times drift.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

import numpy as np
from common import best_of

from topolog.detectors import (
    BubblePlaceDetector,
    CausalNormalizer,
    KalmanChangeDetector,
    NormalizedDetector,
    OfflineNormalizer,
    run_detector,
)
from topolog.detectors.arrays.bubble import bubble_distances, bubble_events
from topolog.detectors.arrays.kalman import kalman_curves, kalman_events
from topolog.detectors.arrays.normalized import causal_feed, normalized_kalman_events
from topolog.pipeline.detection import bubble_detector_kwargs, kalman_kwargs
from topolog.pipeline.params import Parameters


def synthetic(n: int, length: int = 100) -> dict[str, np.ndarray]:
    """Places of ``length`` frames (seven, revisited), descriptors that jump between places."""
    rng = np.random.default_rng(0)
    label = (np.arange(n) // length) % 7
    gist = np.exp(rng.normal(size=(7, 18))[label] + 0.1 * rng.normal(size=(n, 18)))
    # Frame-to-frame jitter of ~0.1% (scaled chi-square ~4, under the default tau_3 = 10, as on
    # real frames), and isolated frames 5% off (incoherent: noise windows).
    bubble = rng.random((7, 700))[label] * (1.0 + 0.001 * rng.normal(size=(n, 700)))
    bubble[rng.random(n) < 0.02] *= 1.05
    return {
        "gist_raw": gist,
        "gist": OfflineNormalizer().fit_transform(gist),
        "bubble": bubble,
        "eta00": np.full((n, 8), 0.5),
        "variance": np.full((n, 8), 1.0),
        "times": 1_000_000_000 + np.arange(n, dtype=np.int64) * 100_000_000,
    }


def best_ms(run: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    seconds, result = best_of(run, repeat)
    return round(1e3 * seconds, 2), result


def online_bubble(options: dict[str, Any], data: dict[str, np.ndarray]) -> list[Any]:
    detector = BubblePlaceDetector(**options)
    events: list[Any] = []
    for i in range(data["times"].size):
        events += detector.update(
            i,
            int(data["times"][i]),
            data["bubble"][i],
            eta00=data["eta00"][i],
            variance=data["variance"][i],
        )
    return events + detector.finish()


def compare(
    online: Callable[[], list[Any]],
    batch: Callable[[], list[Any]],
    precompute: Callable[[], Any],
    reuse: Callable[[Any], list[Any]],
    sweep: Callable[[], int],
    repeat: int,
) -> dict[str, Any]:
    """Time one detector's online, whole-array and sweep runs; compare the events of three runs.

    In order: the online run (best of 2), the whole-array run, the shared part, the run given the
    shared part, and the 100-setting sweep (once).
    """
    online_ms, expected = best_ms(online, 2)
    batch_ms, got = best_ms(batch, repeat)
    pre_ms, shared = best_ms(precompute, repeat)
    reuse_ms, again = best_ms(lambda: reuse(shared), repeat)
    sweep_ms, _ = best_ms(sweep, 1)
    return {
        "events": len(expected),
        "equal": got == expected and again == expected,
        "online_ms": online_ms,
        "batch_ms": batch_ms,
        "precompute_ms": pre_ms,
        "batch_reuse_ms": reuse_ms,
        "speedup": round(online_ms / batch_ms, 1),
        "sweep_100_ms": sweep_ms,
        "sweep_100_online_estimate_ms": round(100 * online_ms, 1),
    }


def bench_kalman(data: dict[str, np.ndarray], repeat: int) -> dict[str, Any]:
    options = kalman_kwargs(Parameters())  # the pipeline's settings, with the GIST bands
    z, times = data["gist"], data["times"]
    nus = np.linspace(0.3, 1.2, 10)
    holds = range(1, 11)

    def sweep() -> int:
        shared = kalman_curves(KalmanChangeDetector(**options), z)
        found = 0
        for nu in nus:
            for hold in holds:
                setting = {**options, "nu": float(nu), "hold": hold}
                found += len(
                    kalman_events(KalmanChangeDetector(**setting), z, times, curves=shared)
                )
        return found

    return {
        "options": Parameters().kwargs("kalman"),  # as recorded (the bands come from the pipeline)
        **compare(
            lambda: run_detector(KalmanChangeDetector(**options), z, times),
            lambda: kalman_events(KalmanChangeDetector(**options), z, times),
            lambda: kalman_curves(KalmanChangeDetector(**options), z),
            lambda curves: kalman_events(KalmanChangeDetector(**options), z, times, curves=curves),
            sweep,
            repeat,
        ),
    }


def bench_bubble(data: dict[str, np.ndarray], repeat: int) -> dict[str, Any]:
    options = bubble_detector_kwargs(Parameters())  # with the bubble feature names
    x, times = data["bubble"], data["times"]
    extras: dict[str, Any] = {"eta00": data["eta00"], "variance": data["variance"]}

    def sweep() -> int:
        shared = bubble_distances(x)
        found = 0
        for tau_3 in np.geomspace(2.0, 200.0, 10):
            for tau_n in range(10):
                setting = {**options, "tau_3": float(tau_3), "tau_n": tau_n}
                found += len(
                    bubble_events(
                        BubblePlaceDetector(**setting), x, times, distances=shared, **extras
                    )
                )
        return found

    return {
        "options": {
            k: repr(v) if isinstance(v, dict) else v
            for k, v in Parameters().kwargs("bubble_detector").items()
        },
        **compare(
            lambda: online_bubble(options, data),
            lambda: bubble_events(BubblePlaceDetector(**options), x, times, **extras),
            lambda: bubble_distances(x),
            lambda distances: bubble_events(
                BubblePlaceDetector(**options), x, times, distances=distances, **extras
            ),
            sweep,
            repeat,
        ),
    }


def bench_causal(data: dict[str, np.ndarray], repeat: int) -> dict[str, Any]:
    """Kalman behind the causal normaliser (``--realtime`` / ``normalization=causal``)."""
    options = kalman_kwargs(Parameters())
    norm = Parameters().kwargs("normalizer")
    x, times = data["gist_raw"], data["times"]

    def online() -> list[Any]:
        pair = NormalizedDetector(KalmanChangeDetector(**options), CausalNormalizer(**norm))
        return run_detector(pair, x, times)

    online_ms, expected = best_ms(online, 2)
    pre_ms, feed = best_ms(lambda: causal_feed(CausalNormalizer(**norm), x, times), 2)
    curves = kalman_curves(KalmanChangeDetector(**options), feed.rows)
    batch_ms, got = best_ms(
        lambda: normalized_kalman_events(KalmanChangeDetector(**options), feed), repeat
    )
    reuse_ms, again = best_ms(
        lambda: normalized_kalman_events(KalmanChangeDetector(**options), feed, curves=curves),
        repeat,
    )
    return {
        "events": len(expected),
        "equal": got == expected and again == expected,
        "online_ms": online_ms,
        "normaliser_precompute_ms": pre_ms,
        "batch_ms": batch_ms,
        "batch_reuse_ms": reuse_ms,
        "speedup_given_normaliser": round(online_ms / batch_ms, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    data = synthetic(args.frames)
    baseline_ms, _ = best_ms(lambda: np.median(data["bubble"], axis=0), args.repeat)
    result: dict[str, Any] = {
        "frames": args.frames,
        "baseline_ms": baseline_ms,
        "kalman_d18": bench_kalman(data, args.repeat),
        "bubble_d700": bench_bubble(data, args.repeat),
        "kalman_d18_causal": bench_causal(data, args.repeat),
    }
    for name in ("kalman_d18", "bubble_d700"):
        for key in ("online_ms", "batch_ms", "batch_reuse_ms", "sweep_100_ms"):
            result[name][key.replace("_ms", "_per_baseline")] = round(
                result[name][key] / baseline_ms, 2
            )
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
