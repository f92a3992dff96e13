"""topolog against its peers on the same frames: F1 and transition detection rate per sequence.

Usage::

    python bench/accuracy/peers.py [--data DIR] [--no-sim] [--json out.json] [--method NAME]...

Sequences (see ``peer_data.py`` and ``truth/`` beside this file): bundled, the sim fixtures with
their truth CSVs and the rtabmap corridor (revisits; truth from the images and ``samples_GT.bmp``);
under ``--data DIR``, the Pepper drive (by-eye truth), the Pepper topological-map loop (7 edges = 7
true segments) and the 7-Scenes kitchen (one room: false alarms per 100 frames only). Real
sequences are imported with ``topolog import`` and read back with topolog's reader.

Methods: each peer (``peer_methods.py``) and each topolog method at its defaults and at its
best swept setting on that sequence (an oracle: what tuning on the test sequence itself would buy),
plus the setting with the best mean F1 over the real sequences with truth ("best common"). Next to
every default row: what the same number of random change points scores (mean and 80th percentile
F1 of :func:`topolog.evaluation.baseline.random_baseline`). One set of defaults for all sequences.

``--variants`` adds topolog's single-room negatives, the metamorphic variants and the revisits:
pairs against the corridor's loop-closure truth, and on every labelled sequence the revisits
claimed and right by truth label (:func:`label_revisits`), with the nodes of the one-place ones.

Prints a table, then (with ``--json``) writes every number to a JSON file. Slow peer runs are
cached in /tmp/topolog-peers (keyed by sequence content and setting).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from peer_data import CACHE, Sequence, add_data_argument, data_folder, load_sequences
from peer_methods import Setting, peers

from topolog.detectors import ChangePoint
from topolog.evaluation.baseline import random_baseline
from topolog.evaluation.outputs import method_output
from topolog.evaluation.scores import evaluate_method
from topolog.pipeline import detect
from topolog.pipeline.params import Parameters
from topolog.pipeline.results import MethodResult

# (change points or None, windows or None)
Output = tuple[np.ndarray | None, np.ndarray | None]


#: the stage each topolog method's swept setting belongs to
STAGE = {"gist": "kalman", "bubble": "bubble_detector", "place": "place"}


def topolog_result(
    method: str,
    seq: Sequence,
    setting: Setting,
    normalization: str = "offline",
    clock: str = "real",
) -> MethodResult:
    """Run one topolog method on a sequence's stored descriptors (``clock``: ``real`` or ``log``).

    The ``place`` method measures durations in seconds: it gets the sequence's real clock
    (``Sequence.clock``), unless ``clock="log"`` (the bench's 10 Hz import times).
    """
    params = Parameters().with_values({STAGE[method]: setting}) if setting else Parameters()
    arrays: dict[str, np.ndarray] = {
        "gist": {"gist": seq.gist},
        "place": {"place": seq.gist},
        "bubble": {"bubble": seq.bubble, "eta00": seq.eta00, "variance": seq.variance},
    }[method]
    times = seq.clock() if clock == "real" else seq.log_times
    return detect(times, params=params, normalization=normalization, **arrays)[method]


def _topolog(method: str, normalization: str = "offline", clock: str = "real") -> Any:
    def run(seq: Sequence, setting: Setting) -> Output:
        result = topolog_result(method, seq, setting, normalization, clock)
        out = method_output(result.events, seq.n)
        return out.change_points, out.windows

    return run


#: around the place method's defaults (threshold 1.15, window_s 8): what a per-sequence tuning buys
PLACE_GRID = [{"threshold": t, "window_s": w} for w in (6.0, 8.0, 12.0) for t in (1.0, 1.15, 1.3)]
KALMAN_GRID = [{"nu": nu, "window": w} for w in (10, 20) for nu in (0.3, 0.45, 0.6, 0.8, 1.0, 1.4)]
#: the earlier defaults, kept for comparison: the paper's 20-frame window with nu 0.6
PAPER_WINDOW_KALMAN: Setting = {"window": 20, "nu": 0.6}
BUBBLE_GRID = [
    {"tau_3": t, "tau_w": w, "tau_n": n}
    for t in (3.0, 5.0, 7.0, 10.0, 20.0)
    for w in (1, 3)
    for n in (2, 5)
]
#: the earlier bubble defaults: a fixed chi-square scale measured on perspective cameras and the
#: paper's tau_3 / tau_w
FIXED_SCALE_BUBBLE: Setting = {"distance_scale": 10_000.0, "tau_3": 10.0, "tau_w": 3}


def methods() -> dict[str, tuple[Any, Setting, list[Setting]]]:
    """Return the methods: ``name -> (runner returning an Output, default setting, sweep grid)``."""
    out: dict[str, tuple[Any, Setting, list[Setting]]] = {
        # the default primary method; "causal" is what --realtime runs (the same computation)
        "topolog_place": (_topolog("place"), {}, PLACE_GRID),
        "topolog_place_causal": (_topolog("place", "causal"), {}, []),
        # the place method fed the bench's 10 Hz import times instead of the real rate
        "topolog_place_10hz": (_topolog("place", clock="log"), {}, []),
        "topolog_gist": (_topolog("gist"), {}, KALMAN_GRID),
        "topolog_gist_causal": (_topolog("gist", "causal"), {}, KALMAN_GRID),
        "topolog_bubble": (_topolog("bubble"), {}, BUBBLE_GRID),
        # The earlier defaults, for comparison (the grids are the same).
        "topolog_gist_w20": (_topolog("gist"), PAPER_WINDOW_KALMAN, KALMAN_GRID),
        "topolog_bubble_fixed": (
            _topolog("bubble"),
            FIXED_SCALE_BUBBLE,
            [{**FIXED_SCALE_BUBBLE, **g, "tau_3": g["tau_3"] * 2} for g in BUBBLE_GRID],
        ),
    }
    for name, (runner, default, grid) in peers().items():

        def as_output(seq: Sequence, setting: Setting, runner: Any = runner) -> Output:
            return np.asarray(runner(seq, setting), np.int64), None

        out[name] = (as_output, default, grid)
    return out


def _cache_key(seq: Sequence, name: str, setting: Setting) -> str:
    digest = hashlib.sha1(seq.gist.tobytes() + seq.log_times.tobytes()).hexdigest()[:10]
    return f"{seq.name}:{digest}:{name}:{json.dumps(setting, sort_keys=True)}"


class PeerCache:
    """Outputs of the (slow) peers, cached on disk; topolog's own methods are always re-run."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data: dict[str, list[int]] = json.loads(path.read_text()) if path.exists() else {}

    def run(self, seq: Sequence, name: str, runner: Any, setting: Setting) -> Output:
        if name.startswith("topolog"):
            return runner(seq, setting)  # type: ignore[no-any-return]
        key = _cache_key(seq, name, setting)
        if key not in self.data:
            points, _ = runner(seq, setting)
            self.data[key] = [int(p) for p in points]
        return np.asarray(self.data[key], np.int64), None

    def save(self) -> None:
        self.path.write_text(json.dumps(self.data))


def score(seq: Sequence, output: Output) -> dict[str, Any]:
    """F1 / transition rate (sequences with truth) or false alarms (negative control)."""
    points, windows = output
    n_det = (0 if points is None else len(points)) + (0 if windows is None else len(windows))
    if seq.truth is None:
        return {"detections": n_det, "false_alarms_per_100": round(100.0 * n_det / seq.n, 2)}
    if points is None and windows is None:
        points = np.zeros(0, np.int64)  # nothing detected: still scored
    metrics = evaluate_method(
        seq.truth, change_points=points, windows=windows, margin_frames=seq.margin
    )
    return {
        "detections": metrics.n_detections,
        "f1": round(metrics.f1, 3),
        "tdr": None
        if metrics.transition_detection_rate is None
        else round(metrics.transition_detection_rate, 3),
    }


def _random(seq: Sequence, n_det: int) -> dict[str, float] | None:
    if seq.truth is None:
        return None
    n_det = min(n_det, seq.n - 1)
    base = random_baseline(seq.n, n_det, seq.truth, margin=seq.margin, trials=500)
    return {"mean_f1": round(base.mean_f1, 3), "p80_f1": round(base.p80_f1, 3)}


def _goodness(row: dict[str, Any]) -> tuple[float, float]:
    if "f1" in row:
        return (row["f1"], row["tdr"] or 0.0)
    return (-row["false_alarms_per_100"], 0.0)


def run_all(
    seqs: list[Sequence], names: list[str] | None = None, *, cache_path: Path | None = None
) -> dict[str, Any]:
    """Every method at defaults and over its grid on every sequence."""
    cache = PeerCache(cache_path or CACHE / "peer_outputs.json")
    report: dict[str, Any] = {"sequences": {}, "methods": {}}
    for seq in seqs:
        report["sequences"][seq.name] = {
            "frames": seq.n,
            "kind": seq.kind,
            "true_changes": None if seq.truth is None else len(seq.truth.regions),
            "margin": seq.margin,
        }
    for name, (runner, default, grid) in methods().items():
        if names and name not in names:
            continue
        started = time.perf_counter()
        entry: dict[str, Any] = {"default": default, "per_sequence": {}}
        sweep_rows: list[dict[str, dict[str, Any]]] = [{} for _ in grid]
        for seq in seqs:
            row = score(seq, cache.run(seq, name, runner, default))
            row["random"] = _random(seq, row["detections"])
            rows = [score(seq, cache.run(seq, name, runner, s)) for s in grid]
            for k, r in enumerate(rows):
                sweep_rows[k][seq.name] = r
            # The best sweep includes the default itself.
            options = [(default, row), *zip(grid, rows, strict=True)]
            setting, best = max(options, key=lambda o: _goodness(o[1]))
            entry["per_sequence"][seq.name] = {
                "default": row,
                "best": {"setting": setting, **{k: v for k, v in best.items() if k != "random"}},
            }
        real = [s.name for s in seqs if s.kind == "real" and s.truth is not None]
        if grid and real:
            k = max(
                range(len(grid)),
                key=lambda k: float(np.mean([sweep_rows[k][n]["f1"] for n in real])),
            )
            entry["best_common"] = {
                "setting": grid[k],
                "mean_real_f1": round(float(np.mean([sweep_rows[k][n]["f1"] for n in real])), 3),
                "per_sequence": sweep_rows[k],
            }
            # Leave one out: the setting with the best mean F1 on the *other* real sequences,
            # scored on the held-out one (what a default chosen on other data would give).
            loo = {}
            for held in real if len(real) > 1 else []:
                others = [n for n in real if n != held]
                k = max(
                    range(len(grid)),
                    key=lambda k: float(np.mean([sweep_rows[k][n]["f1"] for n in others])),
                )
                loo[held] = {"setting": grid[k], "f1": sweep_rows[k][held]["f1"]}
            entry["leave_one_out"] = loo
        entry["seconds"] = round(time.perf_counter() - started, 1)
        report["methods"][name] = entry
        cache.save()
        logging.info("%s done in %.1f s", name, entry["seconds"])
    return report


def table(report: dict[str, Any]) -> str:
    """One row per method: default F1/TDR (random mean F1) and best sweep F1 per sequence."""
    names = list(report["sequences"])
    head = ["method".ljust(28)] + [n[:18].rjust(18) for n in names]
    lines = [
        " ".join(head),
        " ".join(
            ["".ljust(28)]
            + [
                (
                    "FA/100 dflt|best"
                    if report["sequences"][n]["true_changes"] is None
                    else "F1 TDR (rnd)|best"
                ).rjust(18)
                for n in names
            ]
        ),
    ]
    for method, entry in report["methods"].items():
        cells = [method[:28].ljust(28)]
        for n in names:
            cell = entry["per_sequence"].get(n)
            if cell is None:
                cells.append("-".rjust(18))
                continue
            d, b = cell["default"], cell["best"]
            if "f1" in d:
                tdr = "-" if d["tdr"] is None else f"{d['tdr']:.2f}"
                rnd = d["random"]["mean_f1"] if d["random"] else float("nan")
                text = f"{d['f1']:.2f} {tdr} ({rnd:.2f})|{b['f1']:.2f}" if b else f"{d['f1']:.2f}"
            else:
                text = f"{d['false_alarms_per_100']:.1f}|{b['false_alarms_per_100']:.1f}"
            cells.append(text.rjust(18))
        lines.append(" ".join(cells))
    real = [n for n, v in report["sequences"].items() if v["kind"] == "real" and v["true_changes"]]
    lines += [
        "",
        "mean F1 over " + ", ".join(real) + ":",
        "method".ljust(28) + "    default  best-common  leave-one-out",
    ]
    for method, entry in report["methods"].items():
        default = np.mean([entry["per_sequence"][n]["default"]["f1"] for n in real])
        common = entry.get("best_common", {}).get("mean_real_f1", float("nan"))
        loo = entry.get("leave_one_out", {})
        held = np.mean([v["f1"] for v in loo.values()]) if loo else float("nan")
        lines.append(f"{method[:28].ljust(28)} {default:10.3f} {common:12.3f} {held:14.3f}")
    return "\n".join(lines)


#: the methods the variants are run with (the peers' grids on every variant would take hours)
VARIANT_METHODS = ("topolog_place", "topolog_gist", "topolog_gist_causal", "topolog_bubble")


def agreement(found: np.ndarray, reference: np.ndarray, margin: int) -> float:
    """F1 of ``found`` against ``reference`` change points, matched one-to-one within ``margin``."""
    if not len(found) and not len(reference):
        return 1.0
    free = [int(r) for r in reference]
    hits = 0
    for f in (int(x) for x in found):
        near = [r for r in free if abs(r - f) <= margin]
        if near:
            free.remove(min(near, key=lambda r: abs(r - f)))
            hits += 1
    return 2 * hits / (len(found) + len(reference))


def _points(output: Output) -> np.ndarray:
    points, windows = output
    if windows is not None and len(windows):
        return np.asarray([w[0] for w in windows], np.int64)
    return np.zeros(0, np.int64) if points is None else np.asarray(points, np.int64)


def _to_base(name: str, points: np.ndarray, n_base: int, n_variant: int) -> np.ndarray:
    """Map a variant's change points back to its base's frames (see peer_variants)."""
    kind = name.rsplit("/", 1)[1]
    if kind.startswith("every"):
        return points * int(kind[len("every") :])
    at = n_base // 3
    if kind == "pause10s":
        return np.where(points < at, points, points - (n_variant - n_base))
    if kind == "ratedrop":
        return np.where(points < at, points, at + 4 * (points - at))
    if kind == "gap60s":
        return points
    if kind == "repeat4":
        return points // 4
    if kind.startswith("rate") and kind.endswith("x"):
        factor = int(kind[len("rate") : -1])
        return np.unique((points + factor // 2) // factor)  # the nearest base frame
    return np.sort(n_base - points)  # reversed: the first frame after a boundary, mirrored


def run_variants(seqs: list[Sequence], names: list[str] | None) -> dict[str, Any]:
    """Run the single-room negatives, metamorphic variants and photo streams at the defaults."""
    from peer_variants import (
        cuts,
        hard_negatives,
        metamorphic,
        patrols,
        pauses,
        photo_streams,
        pooled,
    )

    real = [s for s in seqs if s.kind == "real"]
    negatives = [s for s in real if s.truth is None]
    for seq in real:
        negatives += cuts(seq)
        if seq.truth is None:
            negatives += [v for v in metamorphic(seq) if not v.name.endswith("/reversed")]
    negatives += hard_negatives()
    chosen = [m for m in VARIANT_METHODS if not names or m in names]
    table = methods()
    out: dict[str, Any] = {
        "negatives": {},
        # boundaries the place detector judged on each negative: one with none tests nothing
        "negatives_judged_by_place": {seq.name: _place_judged(seq) for seq in negatives},
        "metamorphic": {},
        "pauses": {},
        "revisits": corridor_revisits(),
        "revisits_by_label": revisit_rows([s for s in real if s.truth is not None], negatives),
        "photo_streams": {},
        "patrols": patrol_rows(patrols([s for s in negatives if s.name.startswith("cut:")]
                                       + [s for s in real if s.truth is None])),
    }
    # per labelled sequence, then from all of them at once (events in several buildings)
    bases = real + [pooled(real)] if len(real) > 1 else real
    photos = [p for seq in bases for walk in (False, True) for p in photo_streams(seq, walk=walk)]
    for name in chosen:
        runner = table[name][0]
        rows = {}
        for seq in negatives:
            rows[seq.name] = {"frames": seq.n, "detections": int(len(_points(runner(seq, {}))))}
        total = sum(r["detections"] for r in rows.values())
        frames = sum(r["frames"] for r in rows.values())
        worst = max((500 * r["detections"] / r["frames"] for r in rows.values()), default=0.0)
        out["negatives"][name] = {
            "sequences": len(rows),
            "firing": sum(r["detections"] > 0 for r in rows.values()),
            "detections": total,
            "per_500_frames": round(500.0 * total / max(frames, 1), 2),
            "worst_per_500": round(worst, 1),
            "per_sequence": rows,
        }
        meta = {}
        for seq in (s for s in real if s.truth is not None):
            base = _points(runner(seq, {}))
            for variant in metamorphic(seq):
                got = _points(runner(variant, {}))
                kind = variant.name.rsplit("/", 1)[1]
                step = int(kind[len("every"):]) if kind.startswith("every") else (
                    4 if kind == "ratedrop" else 1)
                mapped = _to_base(variant.name, got, seq.n, variant.n)
                meta[variant.name] = {
                    "agreement": round(agreement(mapped, base, seq.margin * step), 3),
                    "f1": score(variant, (got, None))["f1"],
                    "same": bool(np.array_equal(np.sort(mapped), np.sort(base))),
                }
        out["metamorphic"][name] = meta
        out["pauses"][name] = pause_rows(
            [v for seq in real for v in pauses(seq)], runner)
        out["photo_streams"][name] = photo_stream_rows(photos, runner)
        logging.info("variants: %s done", name)
    return out


def patrol_rows(variants: list[Sequence]) -> dict[str, Any]:
    """Change points and place-graph nodes of each method on the patrols (long one-place logs)."""
    out: dict[str, Any] = {}
    for name, (method, normalization) in GRAPH_METHODS.items():
        rows = {}
        for seq in variants:
            result = topolog_result(method, seq, {}, normalization)
            found = int(sum(isinstance(e, ChangePoint) for e in result.events))
            rows[seq.name] = {"frames": seq.n, "detections": found,
                              "nodes": len(result.graph.nodes),
                              "revisits": len(result.graph.revisits)}
        out[name] = rows
    return out


def pause_rows(variants: list[Sequence], runner: Any) -> dict[str, Any]:
    """F1 against truth on the pause variants: ``<base>/<kind>`` (mean over the changes alone)."""
    scores: dict[str, list[float]] = {}
    for seq in variants:
        key = seq.name.split("@")[0]  # the stand-drive-stand variants: one per true change
        scores.setdefault(key, []).append(score(seq, runner(seq, {}))["f1"])
    return {key: {"variants": len(f1), "mean_f1": round(float(np.mean(f1)), 3)}
            for key, f1 in scores.items()}


def photo_stream_rows(photos: list[Sequence], runner: Any) -> dict[str, Any]:
    """F1 on the photo-stream proxies, by the sequence they were drawn from (mean over streams)."""
    by_base: dict[str, list[dict[str, Any]]] = {}
    for seq in photos:
        row = score(seq, runner(seq, {}))
        row["random"] = _random(seq, row["detections"])
        by_base.setdefault(seq.name.split("#")[0], []).append(row)  # "photos:<base>"
    rows = {
        base: {
            "streams": len(scores),
            "mean_f1": round(float(np.mean([r["f1"] for r in scores])), 3),
            # as many change points at random: mean F1
            "random_f1": round(float(np.mean([r["random"]["mean_f1"] for r in scores])), 3),
            "detections": sum(r["detections"] for r in scores),
        }
        for base, scores in by_base.items()
    }
    for kind in ("photos", "walk"):
        # the streams of each labelled sequence (the pooled ones have their own row)
        every = [r["f1"] for base, scores in by_base.items()
                 if base.startswith(kind + ":") and base != f"{kind}:pooled" for r in scores]
        rows[f"all {kind}"] = {"streams": len(every),
                               "mean_f1": round(float(np.mean(every)), 3) if every else None}
    return rows


def _place_judged(seq: Sequence) -> int:
    """Return how many boundaries of ``seq`` the place detector judged (had a statistic for)."""
    result = topolog_result("place", seq, {})
    return int(sum(np.isfinite(trace.get("median_shift", np.nan)) for trace in result.traces))


#: the topolog methods whose place graphs the revisit rows report: name -> (method, normalisation)
GRAPH_METHODS = {
    "topolog_place": ("place", "offline"),
    "topolog_gist": ("gist", "offline"),
    "topolog_gist_causal": ("gist", "causal"),
}


def label_revisits(graph: Any, truth: Any) -> tuple[int, int]:
    """Return the revisits a graph claims and how many join a node of the same truth place.

    A segment's place is the most common truth label of its frames that are in a place (not a
    transition); a revisit is right when its segment's place is that of the node's first visit.
    """

    def place_of(segment: Any) -> str | None:
        labels = [truth.labels[i] for i in range(segment.start, segment.end + 1)
                  if truth.kinds[i] == "place"]
        return Counter(labels).most_common(1)[0][0] if labels else None

    nodes = {node.id: node for node in graph.nodes}
    right = 0
    for revisit in graph.revisits:
        here, there = place_of(revisit.segment), place_of(nodes[revisit.node].segments[0])
        right += here is not None and here == there
    return len(graph.revisits), right


def revisit_rows(labelled: list[Sequence], one_place: list[Sequence]) -> dict[str, Any]:
    """Revisits claimed and right (by truth label) per labelled sequence; one-place nodes."""
    out: dict[str, Any] = {}
    for name, (method, normalization) in GRAPH_METHODS.items():
        row: dict[str, Any] = {}
        for seq in labelled:
            graph = topolog_result(method, seq, {}, normalization).graph
            claimed, right = label_revisits(graph, seq.truth)
            row[seq.name] = {
                "nodes": len(graph.nodes),
                "revisits": claimed,
                "right": right,
                "precision": round(right / claimed, 3) if claimed else None,
            }
        graphs = [topolog_result(method, seq, {}, normalization).graph for seq in one_place]
        row["one_place"] = {
            "sequences": len(graphs),
            "more_than_one_node": sum(len(g.nodes) > 1 for g in graphs),
            "revisits": sum(len(g.revisits) for g in graphs),
        }
        out[name] = row
    return out


def corridor_revisits() -> dict[str, dict[str, float]]:
    """Revisit pair precision / recall on the rtabmap loop (samples_GT.bmp) of gist and place."""
    from peer_data import RTABMAP, rtabmap_images
    from places_real import revisit_pairs

    seq = next(
        (s for s in load_sequences(None, sim=False) if s.name == "rtabmap_samples"), None
    )
    if seq is None or not rtabmap_images() or not (RTABMAP / "samples_GT.bmp").exists():
        return {}
    out = {}
    for method in ("place", "gist"):
        result = topolog_result(method, seq, {})
        precision, recall = revisit_pairs(result.graph.frame_labels(seq.n))
        out[f"topolog_{method}"] = {
            "pair_precision": precision,
            "pair_recall": recall,
            "nodes": len(result.graph.nodes),
            "revisits": len(result.graph.revisits),
        }
    return out


def _column_table(rows_by_method: dict[str, dict[str, Any]], cell: Any) -> list[str]:
    """Lines of a table: a row per method, a column per sequence name, ``cell(row)`` in each."""
    names = sorted({v for rows in rows_by_method.values() for v in rows})
    lines = ["method".ljust(28) + "".join(v[-30:].rjust(32) for v in names)]
    for name, rows in rows_by_method.items():
        lines.append(name[:28].ljust(28) + "".join(
            (cell(rows[v]) if v in rows else "-").rjust(32) for v in names))
    return lines


def variants_table(report: dict[str, Any]) -> str:
    """Format the negatives (change points) and the metamorphic agreement, a row per method."""
    lines = ["", "single-room negatives (kitchen and variants, one-place cuts, hard negatives):"]
    lines.append("method".ljust(28) + " seqs firing  cps  per500  worst/500")
    for name, row in report["negatives"].items():
        lines.append(
            f"{name[:28].ljust(28)} {row['sequences']:4d} {row['firing']:6d} "
            f"{row['detections']:4d} {row['per_500_frames']:7.2f} {row['worst_per_500']:10.1f}"
        )
    judged = report.get("negatives_judged_by_place", {})
    if judged:
        hard = {name: n for name, n in judged.items() if name.startswith("neg:")}
        lines.append(
            f"boundaries the place detector judged: {sum(n == 0 for n in judged.values())} of "
            f"{len(judged)} negatives none; hard negatives "
            + ", ".join(f"{name[4:]} {n}" for name, n in hard.items())
        )
    lines += ["", "metamorphic variants: agreement with the full-rate change points (F1 vs truth):"]
    variants = sorted({v for rows in report["metamorphic"].values() for v in rows})
    lines.append("method".ljust(28) + "".join(v[-22:].rjust(24) for v in variants))
    for name, rows in report["metamorphic"].items():
        cells = [
            (f"{rows[v]['agreement']:.2f} ({rows[v]['f1']:.2f})" if v in rows else "-").rjust(24)
            for v in variants
        ]
        lines.append(name[:28].ljust(28) + "".join(cells))
    patrol = report.get("patrols", {})
    if patrol:
        lines += ["", "patrols (a one-place sequence played back and forth for 3000 frames): "
                  "change points / place nodes:"]
        lines += _column_table(patrol, lambda row: f"{row['detections']} / {row['nodes']}")
    pause = report.get("pauses", {})
    if pause:
        lines += ["", "pauses (F1 vs truth; stand_drive_stand: mean over the true changes, each "
                  "alone with 4 s of frames either side and 30 s standing before and after):"]
        lines += _column_table(pause, lambda row: f"{row['mean_f1']:.2f}")
    photos = report.get("photo_streams", {})
    if photos:
        lines += ["", "photo-stream proxies (events of one place's frames, a photo every ~30 s, in "
                  "random order (photos:) or drifting through the place (walk:); mean F1 over the "
                  "streams drawn from each sequence, and of as many change points at random):"]
        for name, rows in photos.items():
            cells = [f"{base}: {r['mean_f1']:.2f} (rnd {r['random_f1']:.2f})"
                     for base, r in rows.items() if not base.startswith("all")]
            means = [
                f"{key} {r['streams']}: " + ("-" if r["mean_f1"] is None else f"{r['mean_f1']:.2f}")
                for key, r in rows.items() if key.startswith("all")
            ]
            lines.append(name[:28].ljust(28) + " | ".join(cells + means))
    lines += ["", "revisits right by truth label (claimed / right / precision; nodes):"]
    for name, rows in report.get("revisits_by_label", {}).items():
        cells = [
            f"{seq}: {r['revisits']}/{r['right']}/"
            + ("-" if r["precision"] is None else f"{r['precision']:.2f}") + f"; {r['nodes']}"
            for seq, r in rows.items() if seq != "one_place"
        ]
        one = rows["one_place"]
        cells.append(
            f"one-place: {one['more_than_one_node']} of {one['sequences']} with >1 node, "
            f"{one['revisits']} revisits"
        )
        lines.append(name[:28].ljust(28) + " | ".join(cells))
    lines += ["", "corridor revisits (pairs vs samples_GT.bmp):"]
    for name, row in report["revisits"].items():
        lines.append(
            f"{name[:28].ljust(28)} precision {row['pair_precision']:.2f} recall "
            f"{row['pair_recall']:.2f}, {row['nodes']} nodes, {row['revisits']} revisits"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_data_argument(parser)
    parser.add_argument("--no-sim", action="store_true", help="real sequences only")
    parser.add_argument("--json", type=Path, help="write every number to this file")
    parser.add_argument("--method", action="append", help="only these methods (repeatable)")
    parser.add_argument(
        "--variants",
        action="store_true",
        help="also the single-room negatives and metamorphic variants (topolog's methods only)",
    )
    args = parser.parse_args()
    data = data_folder(args.data)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    # The readers warn about every corrupt fixture frame (skipped and counted, as designed).
    logging.getLogger("topolog").setLevel(logging.ERROR)
    started = time.perf_counter()
    seqs = load_sequences(data, sim=not args.no_sim)
    report = run_all(seqs, args.method)
    if args.variants:
        report["variants"] = run_variants(seqs, args.method)
    report["seconds"] = round(time.perf_counter() - started, 1)
    print(table(report))
    if args.variants:
        print(variants_table(report["variants"]))
    if args.json:
        args.json.write_text(json.dumps(report, indent=1))
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
