"""The figures of ``topolog report``, each rendered to PNG bytes.

Every function takes plain arrays (times in seconds from the first frame, for the axes only: the
data stays in integer nanoseconds upstream) and returns the PNG file's bytes, so the report embeds
them as base64 and the figures can be tested without a browser.

matplotlib is the ``report`` extra: it is imported inside :func:`matplotlib_figure`, never at module
import, and a missing install raises :class:`~topolog.errors.MissingExtraError`. Figures are built
on ``matplotlib.figure.Figure`` with the Agg canvas, not ``pyplot``: no global state, no GUI
backend, safe to call from batch workers.

Marks shared by the time plots: true transitions are grey bands (true place changes without a
transition row are grey dashed lines), detected change points red lines, bubble transition windows
orange bands.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from topolog.errors import MissingExtraError

TRUTH_COLOR = "0.55"
CHANGE_COLOR = "#d62728"
WINDOW_COLOR = "#ff7f0e"
DPI = 100
WIDTH_IN = 12.0


@dataclass(frozen=True)
class TruthMarks:
    """True change regions on the time axis.

    Attributes
    ----------
    spans : list of (float, float)
        Start and end (s) of each true transition region.
    points : list of float
        Times (s) of true place changes without a transition region.
    """

    spans: list[tuple[float, float]] = field(default_factory=list)
    points: list[float] = field(default_factory=list)


def matplotlib_figure(width: float, height: float, **margins: float) -> Any:
    """Make a new matplotlib ``Figure`` of ``width`` x ``height`` inches on the Agg canvas.

    ``margins`` go to ``subplots_adjust`` (fractions of the figure). Margins are fixed rather
    than computed by a layout engine: constrained layout took half of the report's time.

    Raises
    ------
    MissingExtraError
        When matplotlib is not installed (``pip install 'topolog[report]'``).
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MissingExtraError("matplotlib", "report") from None
    fig = Figure(figsize=(width, height), dpi=DPI)
    FigureCanvasAgg(fig)
    if margins:
        fig.subplots_adjust(**margins)
    return fig


#: left and right edges of the time axes (the same in every time plot, so they line up down the
#: page); room on the right for colour bars and a stacked legend
LEFT = 0.09
RIGHT = 0.85


def _colorbar(fig: Any, ax: Any, image: Any, label: str) -> None:
    """Add a colour bar in the right margin beside ``ax``.

    It is not taken from ``ax``, so stacked panels keep the same time axis.
    """
    box = ax.get_position()
    cax = fig.add_axes((RIGHT + 0.01, box.y0, 0.012, box.height))
    fig.colorbar(image, cax=cax, label=label)


def require_matplotlib() -> None:
    """Fail early, before any expensive work, when the ``report`` extra is missing."""
    matplotlib_figure(1.0, 1.0)


def figure_png(fig: Any) -> bytes:
    """Return the figure as PNG bytes (no metadata, so the bytes carry no URL or version text)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def _mark_truth(ax: Any, truth: TruthMarks | None, *, label: bool) -> None:
    if truth is None:
        return
    for k, (start, end) in enumerate(truth.spans):
        ax.axvspan(start, end, color=TRUTH_COLOR, alpha=0.35, lw=0,
                   label="true transition" if label and k == 0 else None)
    for k, t in enumerate(truth.points):
        ax.axvline(t, color=TRUTH_COLOR, ls="--", lw=1.2,
                   label="true place change" if label and k == 0 and not truth.spans else None)


def _mark_changes(ax: Any, change_times: Sequence[float], *, label: bool) -> None:
    for k, t in enumerate(change_times):
        ax.axvline(t, color=CHANGE_COLOR, lw=1.0, alpha=0.9,
                   label="change point" if label and k == 0 else None)


def _legend(ax: Any, *, right: bool = False) -> None:
    """Put the legend outside the axes, so it never hides a curve or a mark.

    It goes under them, or on the right (``right``) in a stack of panels.
    """
    handles, labels = ax.get_legend_handles_labels()
    if not handles:
        return
    if right:
        ax.legend(handles, labels, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
                  frameon=False)
    else:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.2), fontsize=8,
                  ncols=min(len(handles), 6), frameon=False)


def _span(times_s: np.ndarray) -> tuple[float, float]:
    """Return the time axis' ``(start, end)``, s, with ``end > start`` (frames at one time too)."""
    t0 = float(times_s[0]) if times_s.size else 0.0
    t1 = float(times_s[-1]) if times_s.size > 1 else t0
    return t0, (t1 if t1 > t0 else t0 + 1.0)


def _time_axis(ax: Any, times_s: np.ndarray) -> None:
    if times_s.size:
        ax.set_xlim(*_span(times_s))
    ax.set_xlabel("time since first frame (s)")


def signals_png(
    times_s: np.ndarray,
    gist_z: np.ndarray | None,
    *,
    bubble: np.ndarray | None = None,
    change_times: Sequence[float] = (),
    line_dims: Sequence[int] = (),
    truth: TruthMarks | None = None,
) -> bytes:
    """Descriptor signals over time: a heatmap per descriptor and a few GIST dimensions as lines.

    Parameters
    ----------
    times_s : (N,) float64
        Frame times, seconds from the first frame.
    gist_z : (N, 18) float64 or None
        Normalised GIST (log, robust z-score: what the change-point detector sees).
    bubble : (N, 700) float32 or None
        Raw bubble invariants (shown as log1p, z-scored per row).
    change_times : sequence of float
        Detected change points (s).
    line_dims : sequence of int
        GIST dimensions drawn as lines.
    truth : TruthMarks, optional

    Returns
    -------
    bytes
        PNG.
    """
    panels = [p for p in ("gist", "lines", "bubble") if (
        (p != "bubble" and gist_z is not None) or (p == "bubble" and bubble is not None))]
    heights = {"gist": 2.4, "lines": 2.2, "bubble": 2.0}
    total = max(1.5, sum(heights[p] for p in panels))
    fig = matplotlib_figure(WIDTH_IN, total + 0.9, left=LEFT, right=RIGHT, top=1 - 0.4 /
                            (total + 0.9), bottom=0.55 / (total + 0.9), hspace=0.35)
    if not panels:
        return figure_png(fig)
    axes = fig.subplots(len(panels), 1, sharex=True,
                        gridspec_kw={"height_ratios": [heights[p] for p in panels]})
    axes = np.atleast_1d(axes)
    t0, t1 = _span(times_s)
    for ax, panel in zip(axes, panels, strict=True):
        if panel == "gist" and gist_z is not None:
            image = ax.imshow(np.clip(gist_z.T, -3, 3), aspect="auto", cmap="viridis",
                              extent=(t0, t1, gist_z.shape[1] - 0.5, -0.5),
                              interpolation="nearest")
            _colorbar(fig, ax, image, "z")
            ax.set_ylabel("GIST dimension")
            ax.set_title("GIST-18 (log, robust z-score) with detected change points")
            _mark_changes(ax, change_times, label=False)
        elif panel == "lines" and gist_z is not None:
            for dim in line_dims:
                ax.plot(times_s, gist_z[:, dim], lw=1.0, label=f"dim {dim}")
            _mark_truth(ax, truth, label=True)
            _mark_changes(ax, change_times, label=True)
            ax.set_ylabel("z")
            ax.set_title("GIST dimensions that voted most for change points")
            _legend(ax, right=True)
        elif panel == "bubble" and bubble is not None:
            rows = np.log1p(np.maximum(bubble.astype(np.float64), 0.0)).T
            rows = (rows - rows.mean(axis=1, keepdims=True)) / (
                rows.std(axis=1, keepdims=True) + 1e-9)
            image = ax.imshow(np.clip(rows, -3, 3), aspect="auto", cmap="magma",
                              extent=(t0, t1, rows.shape[0] - 0.5, -0.5),
                              interpolation="nearest")
            _colorbar(fig, ax, image, "z")
            ax.set_ylabel("bubble invariant")
            ax.set_title("Bubble-space invariants (log1p, z-score per invariant)")
    _time_axis(axes[-1], times_s)
    return figure_png(fig)


def kalman_png(
    times_s: np.ndarray,
    k: np.ndarray,
    threshold: float,
    *,
    change_times: Sequence[float] = (),
    declared_times: Sequence[float] = (),
    truth: TruthMarks | None = None,
) -> bytes:
    """Plot the Kalman detector's ``k`` curves (``mu_0 - mu_1`` per dimension) with ``±nu``.

    Parameters
    ----------
    times_s : (N,) float64
    k : (N, D) float64
        NaN where the window was not full yet.
    threshold : float
        ``nu``: a change is voted where ``|k|`` peaks above it.
    change_times, declared_times : sequence of float
        When each change point is dated and when it was declared (s).
    truth : TruthMarks, optional

    Returns
    -------
    bytes
        PNG.
    """
    fig = matplotlib_figure(WIDTH_IN, 4.0, left=LEFT, right=RIGHT, top=0.92, bottom=0.24)
    ax = fig.subplots()
    if k.size:
        ax.plot(times_s, k, lw=0.7, alpha=0.75)
    if math.isfinite(threshold):
        ax.axhline(threshold, color="k", ls="--", lw=1.2, label=f"threshold ±nu = {threshold:g}")
        ax.axhline(-threshold, color="k", ls="--", lw=1.2)
    _mark_truth(ax, truth, label=True)
    top = float(np.nanmax(np.abs(k))) if k.size and np.isfinite(k).any() else 1.0
    _mark_detections(ax, change_times, declared_times, top)
    ax.set_ylabel("k = mu0 - mu1")
    ax.set_title("Kalman / Neyman-Pearson: k curves of the 18 GIST dimensions")
    _legend(ax)
    _time_axis(ax, times_s)
    return figure_png(fig)


def _mark_detections(
    ax: Any, change_times: Sequence[float], declared_times: Sequence[float], top: float
) -> None:
    """Mark change points (vertical lines) and when each was declared (triangles at ``top``)."""
    _mark_changes(ax, change_times, label=True)
    if declared_times:
        ax.plot(declared_times, [top] * len(declared_times), "v", color=CHANGE_COLOR, ms=6,
                label="declared at")


def meanshift_png(
    times_s: np.ndarray,
    shift: np.ndarray,
    bar: np.ndarray,
    *,
    change_times: Sequence[float] = (),
    declared_times: Sequence[float] = (),
    truth: TruthMarks | None = None,
) -> bytes:
    """Plot the place detector's median shift at each boundary beside its bar.

    Parameters
    ----------
    times_s : (N,) float64
    shift : (N,) float64
        The statistic at the boundary before each frame, reference units (NaN where none).
    bar : (N,) float64
        The bar it must exceed there.
    change_times, declared_times : sequence of float
        When each change point is dated and when it was declared (s).
    truth : TruthMarks, optional

    Returns
    -------
    bytes
        PNG.
    """
    fig = matplotlib_figure(WIDTH_IN, 4.0, left=LEFT, right=RIGHT, top=0.92, bottom=0.24)
    ax = fig.subplots()
    _mark_truth(ax, truth, label=True)
    known = np.isfinite(shift)
    ax.plot(times_s[known], shift[known], color="#1f77b4", lw=1.0, label="median shift")
    ax.plot(times_s[known], bar[known], color="k", ls="--", lw=1.2, label="bar")
    _mark_detections(ax, change_times, declared_times,
                     float(np.nanmax(shift)) if known.any() else 1.0)
    ax.set_ylim(bottom=0)
    ax.set_ylabel("median shift, trimmed RMS (reference units)")
    ax.set_title("Place detector: shift of the median GIST between the windows either side")
    _legend(ax)
    _time_axis(ax, times_s)
    return figure_png(fig)


def bubble_png(
    times_s: np.ndarray,
    distance: np.ndarray,
    tau_3: np.ndarray,
    *,
    windows: Sequence[tuple[float, float]] = (),
    uninformative: np.ndarray | None = None,
    incoherent: np.ndarray | None = None,
    truth: TruthMarks | None = None,
) -> bytes:
    """Plot the bubble detector's chi-square distance with ``tau_3`` and its transition windows.

    Parameters
    ----------
    times_s : (N,) float64
    distance : (N,) float64
        Scaled chi-square distance to the previous informative frame (NaN where not computed).
    tau_3 : (N,) float64
        Coherency threshold per frame.
    windows : sequence of (float, float)
        Detected transition windows (s).
    uninformative, incoherent : (N,) bool, optional
        Frames the detector flagged.
    truth : TruthMarks, optional

    Returns
    -------
    bytes
        PNG.
    """
    fig = matplotlib_figure(WIDTH_IN, 4.0, left=LEFT, right=RIGHT, top=0.92, bottom=0.24)
    ax = fig.subplots()
    for k, (start, end) in enumerate(windows):
        ax.axvspan(start, end, color=WINDOW_COLOR, alpha=0.22, lw=0,
                   label="transition window" if k == 0 else None)
    _mark_truth(ax, truth, label=True)
    ax.plot(times_s, distance, color="#1f77b4", lw=1.0, label="chi-square distance")
    ax.plot(times_s, tau_3, color="k", ls="--", lw=1.2, label="tau_3")
    finite = distance[np.isfinite(distance)]
    floor = float(finite.min()) if finite.size else 0.0
    for mask, color, name in ((uninformative, "#9467bd", "uninformative"),
                              (incoherent, "#8c564b", "incoherent")):
        if mask is not None and mask.any():
            ax.plot(times_s[mask], np.full(int(mask.sum()), floor), "|", color=color, ms=10,
                    label=f"{name} frame")
    # The distance spans decades (a door can be 100x tau_3): a log axis keeps tau_3 readable.
    if finite.size and float(finite.max()) > 0:
        ax.set_yscale("symlog", linthresh=max(float(np.nanmin(tau_3)) / 10, 1e-3)
                      if np.isfinite(tau_3).any() else 1.0)
    ax.set_ylabel("chi-square (symlog)")
    ax.set_title("Bubble space: chi-square distance between consecutive informative frames")
    _legend(ax)
    _time_axis(ax, times_s)
    return figure_png(fig)


def timeline_png(times_s: np.ndarray, rows: dict[str, np.ndarray]) -> bytes:
    """One strip per labelling (true place, each method's graph node): colour = id, white = none.

    Parameters
    ----------
    times_s : (N,) float64
    rows : dict of str to (N,) int64
        Label per frame, -1 for frames in no place; drawn top to bottom in order.

    Returns
    -------
    bytes
        PNG.
    """
    height = 1.3 + 0.35 * max(len(rows), 1)
    fig = matplotlib_figure(WIDTH_IN, height, left=LEFT, right=RIGHT, top=1 - 0.35 / height,
                            bottom=0.6 / height)
    ax = fig.subplots()
    if rows and times_s.size:
        labels = np.vstack([np.asarray(r, dtype=np.float64) for r in rows.values()])
        labels[labels < 0] = np.nan
        # Cyclic colours: ids beyond 20 repeat, which only matters for very long logs.
        shown = np.where(np.isnan(labels), np.nan, np.mod(labels, 20))
        t0, t1 = _span(times_s)
        ax.imshow(shown, aspect="auto", cmap="tab20", vmin=0, vmax=19, interpolation="nearest",
                  extent=(t0, t1, len(rows) - 0.5, -0.5))
        ax.set_yticks(range(len(rows)), list(rows))
    ax.set_title("Places over time (colour = place / graph node; white = transition or none)")
    _time_axis(ax, times_s)
    return figure_png(fig)


def graph_png(
    nodes: Sequence[tuple[int, int, int]],
    edges: Sequence[tuple[int, int, int]],
    *,
    title: str = "Place graph",
) -> bytes:
    """Draw the place graph on a circle, in order of node creation.

    Parameters
    ----------
    nodes : sequence of (node id, frames, visits)
    edges : sequence of (source, target, traversals)
        Directed; both directions of a pair are drawn as two arcs.
    title : str

    Returns
    -------
    bytes
        PNG.
    """
    from matplotlib.patches import FancyArrowPatch

    fig = matplotlib_figure(5.5, 5.5, left=0.02, right=0.98, top=0.93, bottom=0.02)
    ax = fig.subplots()
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(title)
    n = max(len(nodes), 1)
    # Start at the top and go clockwise, so the first place is where the eye starts.
    position = {
        node: (math.sin(2 * math.pi * i / n), math.cos(2 * math.pi * i / n))
        for i, (node, _, _) in enumerate(nodes)
    }
    most = max((frames for _, frames, _ in nodes), default=1) or 1
    # Disc area in points^2 grows with the place's frames; its radius in points is sqrt(area/pi).
    area = {node: 500 + 1500 * frames / most for node, frames, _ in nodes}
    radius = {node: math.sqrt(a / math.pi) for node, a in area.items()}
    for source, target, count in edges:
        if source not in position or target not in position:
            continue
        ax.add_patch(FancyArrowPatch(
            position[source], position[target], arrowstyle="-|>", mutation_scale=16,
            connectionstyle="arc3,rad=0.18", lw=0.8 + 0.7 * min(count, 5), color="0.35",
            shrinkA=radius[source] + 3, shrinkB=radius[target] + 3, zorder=1))
    for node, frames, visits in nodes:
        x, y = position[node]
        color = "#2ca02c" if visits > 1 else "#1f77b4"
        ax.scatter([x], [y], s=area[node], color=color, zorder=2, edgecolors="white",
                   linewidths=1.5)
        ax.text(x, y, f"P{node}", ha="center", va="center", color="white", fontsize=11,
                fontweight="bold", zorder=3)
        radius_pt = radius[node]
        ax.annotate(f"{frames} frame{'s' if frames != 1 else ''}"
                    + (f", {visits} visits" if visits > 1 else ""),
                    (x, y), xytext=(0, -radius_pt - 3), textcoords="offset points",
                    ha="center", va="top", fontsize=8, zorder=3,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    ax.set_xlim(-1.6, 1.6)
    ax.set_ylim(-1.6, 1.6)
    return figure_png(fig)


def thumbnail_png(image: np.ndarray, *, max_width: int = 256) -> bytes:
    """Encode a keyframe as PNG, shrunk to at most ``max_width`` pixels wide (never enlarged).

    Parameters
    ----------
    image : (H, W) or (H, W, 3) uint8
        RGB or grey.
    max_width : int

    Returns
    -------
    bytes
        PNG.
    """
    import cv2

    height, width = image.shape[:2]
    if width > max_width:
        size = (max_width, max(1, round(height * max_width / width)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:  # pragma: no cover - cv2 encodes any uint8 array
        raise ValueError("PNG encoding failed")
    return bytes(encoded)
