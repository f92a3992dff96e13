"""What changed between two annotation runs of the same recording (``topolog diff A B``).

A and B are annotated MCAPs (or the files :func:`~topolog.evaluation.logs.annotations_of` names
for two logs: an annotated copy, a sidecar). They must be annotations of the same recording: the
``topolog`` metadata's identity of the original file (its size, data end, data CRC and the SHA-256
of its tail, which ``annotate`` records before appending) is the same in both; failing that
(another writer, a converted bag written twice, a record without these keys), every frame time of
every camera both annotated is the same. Otherwise the diff is refused.

Per camera and method the detections are compared: a gist change point at its frame, a bubble
transition at its middle frame (as F1 scores it). Detections at the same frame are unchanged; the
rest are matched one to one within the margin (``--margin-frames``/``--margin-s``, as
``evaluate``: frames count in the recording's frame numbers, ``Frame.index``) and reported as
shifted; what is left is removed (only in A) or added (only in B). Per camera the place graph the
log stores (the primary method's) is compared by its places (distinct nodes), visits (runs of one
node) and revisits (visits to a node already visited), and revisits are matched by the frame they
start at, within the same margin. The stored parameters are compared key by key, and the versions.

A run has *changed* when a detection was added or removed, a revisit gained or lost, the number of
places differs, or a camera or method is in one run only. Shifts within the margin, parameter and
version differences are reported and are not changes by themselves: a new parameter that leaves
every place where it was is not a regression.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from topolog.channels.read import CameraResults, LogResults, read_results
from topolog.errors import EvaluationError
from topolog.evaluation.logs import DEFAULT_MARGINS, Margins, annotated_mcap
from topolog.evaluation.outputs import method_output
from topolog.evaluation.scores import margin_text

#: ``topolog`` metadata keys that identify the original file (written by the append sink)
IDENTITY_KEYS = ("original_size", "original_data_end", "original_data_crc", "original_tail_sha256")
#: what each method's detections are called
DETECTION_NAMES = {"gist": "change points", "bubble": "transitions"}


@dataclass(frozen=True)
class Detection:
    """One detection, placed in the recording.

    Attributes
    ----------
    frame : int
        ``Frame.index`` of the change point, or of a transition's middle frame.
    log_time : int
        Nanoseconds.
    window : (int, int) or None
        A transition's first and last ``Frame.index``.
    """

    frame: int
    log_time: int
    window: tuple[int, int] | None = None

    def to_dict(self, t0: int) -> dict[str, Any]:
        """Return the detection as a JSON-ready dict, its time in seconds from ``t0``."""
        out: dict[str, Any] = {"frame": self.frame, "time_s": round((self.log_time - t0) / 1e9, 3)}
        if self.window is not None:
            out["window"] = list(self.window)
        return out

    def text(self, t0: int) -> str:
        """Say where it is: ``frame 41 (20.5 s)``, ``frames 40-42 (20.5 s)``."""
        w = self.window
        where = f"frames {w[0]}-{w[1]}" if w else f"frame {self.frame}"
        return f"{where} ({(self.log_time - t0) / 1e9:.1f} s)"


def detections(results: CameraResults, method: str) -> list[Detection]:
    """Return one method's detections on a camera, sorted by frame.

    Parameters
    ----------
    results : CameraResults
    method : str

    Returns
    -------
    list of Detection
    """
    output = method_output(results.events.get(method, []), results.n_frames)
    frames, times = results.frame_indices, results.log_times
    found: list[Detection] = []
    if output.change_points is not None:
        found += [Detection(int(frames[p]), int(times[p])) for p in output.change_points]
    if output.windows is not None:
        for start, end in output.windows:
            middle = (int(start) + int(end)) // 2
            found.append(Detection(int(frames[middle]), int(times[middle]),
                                   (int(frames[start]), int(frames[end]))))
    return sorted(found, key=lambda d: (d.frame, d.window or (0, 0)))


def _within(a: Detection, b: Detection, margins: Margins) -> bool:
    if margins.frames is not None and abs(a.frame - b.frame) > margins.frames:
        return False
    return margins.seconds is None or abs(a.log_time - b.log_time) <= margins.seconds * 1e9


def match(
    a: Sequence[Detection], b: Sequence[Detection], margins: Margins
) -> tuple[list[Detection], list[Detection], list[tuple[Detection, Detection]]]:
    """Match two sorted detection lists: same frame first, then one to one within the margin.

    Parameters
    ----------
    a, b : sequence of Detection
        Sorted by frame.
    margins : Margins

    Returns
    -------
    removed : list of Detection
        In ``a`` only.
    added : list of Detection
        In ``b`` only.
    shifted : list of (Detection, Detection)
        Pairs matched within the margin at different frames.
    """
    b_frames = [d.frame for d in b]
    used_b: set[int] = set()
    rest_a: list[Detection] = []
    for d in a:
        j = next((j for j, f in enumerate(b_frames) if f == d.frame and j not in used_b), None)
        if j is None:
            rest_a.append(d)
        else:
            used_b.add(j)
    rest_b = [d for j, d in enumerate(b) if j not in used_b]
    # On a line, taking the earliest pair in reach maximises the number of matched pairs.
    removed: list[Detection] = []
    added: list[Detection] = []
    shifted: list[tuple[Detection, Detection]] = []
    i = j = 0
    while i < len(rest_a) and j < len(rest_b):
        x, y = rest_a[i], rest_b[j]
        if _within(x, y, margins):
            shifted.append((x, y))
            i, j = i + 1, j + 1
        elif x.frame < y.frame:
            removed.append(x)
            i += 1
        else:
            added.append(y)
            j += 1
    return removed + rest_a[i:], added + rest_b[j:], shifted


@dataclass(frozen=True)
class MethodDiff:
    """One method's detections on one camera, A against B.

    Attributes
    ----------
    method : str
    a, b : tuple of Detection
        Every detection of each run (empty for a run without the method).
    removed, added : tuple of Detection
    shifted : tuple of (Detection, Detection)
    only_in : {"A", "B"} or None
        The run the method ran in, when it ran in one only.
    """

    method: str
    a: tuple[Detection, ...]
    b: tuple[Detection, ...]
    removed: tuple[Detection, ...]
    added: tuple[Detection, ...]
    shifted: tuple[tuple[Detection, Detection], ...]
    only_in: str | None = None

    @property
    def changed(self) -> bool:
        """Whether a detection was added or removed, or the method ran in one run only."""
        return bool(self.removed or self.added or self.only_in)

    def changes(self) -> list[str]:
        """Say what changed, one phrase each (empty when nothing did)."""
        name = DETECTION_NAMES.get(self.method, "detections")
        if self.only_in:
            return [f"{self.method} ran in {self.only_in} only"]
        out = []
        if self.removed:
            out.append(f"{self.method}: {len(self.removed)} {name} removed")
        if self.added:
            out.append(f"{self.method}: {len(self.added)} {name} added")
        return out

    def to_dict(self, t0: int) -> dict[str, Any]:
        """Return the comparison as a JSON-ready dict."""
        return {
            "only_in": self.only_in,
            "a": len(self.a),
            "b": len(self.b),
            "removed": [d.to_dict(t0) for d in self.removed],
            "added": [d.to_dict(t0) for d in self.added],
            "shifted": [{"a": x.to_dict(t0), "b": y.to_dict(t0)} for x, y in self.shifted],
            "changed": self.changed,
        }

    def text(self, t0: int) -> str:
        """Summarise the comparison on one line."""
        name = DETECTION_NAMES.get(self.method, "detections")
        if self.only_in:
            return f"{self.method}: in {self.only_in} only"
        parts = []
        for what, items in (("removed", self.removed), ("added", self.added)):
            if items:
                parts.append(f"{len(items)} {what} ({', '.join(d.text(t0) for d in items)})")
        if self.shifted:
            moves = ", ".join(f"{x.frame}->{y.frame}" for x, y in self.shifted)
            parts.append(f"{len(self.shifted)} shifted within the margin ({moves})")
        return (f"{self.method}: {len(self.a)} {name} in A, {len(self.b)} in B: "
                + ("; ".join(parts) if parts else "the same"))


@dataclass(frozen=True)
class Graph:
    """The place graph a run stores for one camera, summarised.

    Attributes
    ----------
    method : str or None
        The method whose graph it is (None: no place channel).
    places : int
        Distinct nodes.
    visits : int
        Runs of frames in one node (frames in no place do not end a visit).
    revisits : tuple of Detection
        Visits to a node visited before, at their first frame.
    """

    method: str | None
    places: int
    visits: int
    revisits: tuple[Detection, ...]


def graph_of(results: CameraResults) -> Graph:
    """Summarise a camera's stored place graph (:class:`Graph`)."""
    nodes: npt.NDArray[np.int64] | None = results.node_ids
    if nodes is None:
        return Graph(None, 0, 0, ())
    seen: set[int] = set()
    visits = 0
    previous = -1
    revisits: list[Detection] = []
    for position, node in enumerate(nodes.tolist()):
        if node < 0 or node == previous:
            continue
        visits += 1
        if node in seen:
            revisits.append(Detection(int(results.frame_indices[position]),
                                      int(results.log_times[position])))
        seen.add(node)
        previous = node
    return Graph(results.primary, len(seen), visits, tuple(revisits))


@dataclass(frozen=True)
class GraphDiff:
    """The stored place graphs of one camera, A against B.

    Attributes
    ----------
    a, b : Graph
    revisits_lost, revisits_gained : tuple of Detection
        Revisits of one run with no revisit of the other within the margin.
    """

    a: Graph
    b: Graph
    revisits_lost: tuple[Detection, ...]
    revisits_gained: tuple[Detection, ...]

    @property
    def changed(self) -> bool:
        """Whether places or revisits were gained or lost, or the graph's method differs."""
        return (self.a.places != self.b.places or bool(self.revisits_lost or self.revisits_gained)
                or self.a.method != self.b.method)

    def changes(self) -> list[str]:
        """Say what changed, one phrase each."""
        out = []
        if self.a.method != self.b.method:
            out.append(f"place graph from {self.a.method} in A, {self.b.method} in B")
        if self.a.places != self.b.places:
            out.append(f"{self.a.places} places in A, {self.b.places} in B")
        if self.revisits_lost:
            out.append(f"{len(self.revisits_lost)} revisits lost")
        if self.revisits_gained:
            out.append(f"{len(self.revisits_gained)} revisits gained")
        return out

    def to_dict(self, t0: int) -> dict[str, Any]:
        """Return the comparison as a JSON-ready dict."""
        return {
            "method": [self.a.method, self.b.method],
            "places": [self.a.places, self.b.places],
            "visits": [self.a.visits, self.b.visits],
            "revisits": [len(self.a.revisits), len(self.b.revisits)],
            "revisits_lost": [d.to_dict(t0) for d in self.revisits_lost],
            "revisits_gained": [d.to_dict(t0) for d in self.revisits_gained],
            "changed": self.changed,
        }

    def text(self, t0: int) -> str:
        """Summarise the comparison on one line."""
        method = self.a.method if self.a.method == self.b.method else (
            f"{self.a.method} in A, {self.b.method} in B")
        line = (f"places ({method} graph): {self.a.places} -> {self.b.places} places, "
                f"{self.a.visits} -> {self.b.visits} visits, "
                f"{len(self.a.revisits)} -> {len(self.b.revisits)} revisits")
        for what, items in (("lost", self.revisits_lost), ("gained", self.revisits_gained)):
            if items:
                line += f"; revisits {what}: {', '.join(d.text(t0) for d in items)}"
        return line


@dataclass(frozen=True)
class CameraDiff:
    """One camera, A against B.

    Attributes
    ----------
    camera : str
    frames : (int, int)
        Frames in A and in B.
    t0 : int
        The first frame's log time, times are shown from it.
    methods : dict of str to MethodDiff
    graph : GraphDiff or None
    only_in : {"A", "B"} or None
    """

    camera: str
    frames: tuple[int, int]
    t0: int
    methods: dict[str, MethodDiff]
    graph: GraphDiff | None
    only_in: str | None = None

    @property
    def changed(self) -> bool:
        """Whether anything of this camera changed (module docstring)."""
        return bool(self.only_in) or any(m.changed for m in self.methods.values()) or (
            self.graph is not None and self.graph.changed)

    def changes(self) -> list[str]:
        """Say what changed, one phrase each, prefixed with the camera."""
        if self.only_in:
            return [f"{self.camera}: annotated in {self.only_in} only"]
        phrases = [p for m in self.methods.values() for p in m.changes()]
        if self.graph is not None:
            phrases += self.graph.changes()
        return [f"{self.camera}: {p}" for p in phrases]

    def to_dict(self) -> dict[str, Any]:
        """Return the comparison as a JSON-ready dict."""
        return {
            "only_in": self.only_in,
            "frames": list(self.frames),
            "methods": {m: d.to_dict(self.t0) for m, d in self.methods.items()},
            "places": None if self.graph is None else self.graph.to_dict(self.t0),
            "changed": self.changed,
        }

    def format(self) -> str:
        """Describe the camera's comparison, a line per method and one for the places."""
        if self.only_in:
            return f"{self.camera}: annotated in {self.only_in} only"
        lines = [f"{self.camera} ({self.frames[0]} frames in A, {self.frames[1]} in B)"]
        lines += [f"  {m.text(self.t0)}" for m in self.methods.values()]
        if self.graph is not None:
            lines.append(f"  {self.graph.text(self.t0)}")
        return "\n".join(lines)


def _flat(parameters_json: str) -> dict[str, Any]:
    """``{stage: {name: value}}`` as JSON → ``{"stage.name": value}`` (empty if unreadable)."""
    try:
        resolved = json.loads(parameters_json)
    except json.JSONDecodeError:
        return {}
    if not isinstance(resolved, dict):
        return {}
    return {
        f"{stage}.{name}": value
        for stage, items in resolved.items() if isinstance(items, dict)
        for name, value in items.items()
    }


@dataclass(frozen=True)
class RunDiff:
    """Two annotation runs of one recording, compared (module docstring).

    Attributes
    ----------
    a, b : Path
        The files compared.
    metadata : (dict, dict)
        Their ``topolog`` metadata records.
    same_recording : (str, str)
        How they were found to be the same recording (``identity`` or ``frame_times``) and why.
    parameters : tuple of (str, Any, Any)
        ``stage.name`` and its value in A and in B, for every parameter that differs (None: not
        recorded in that run).
    cameras : dict of str to CameraDiff
    margins : Margins
    """

    a: Path
    b: Path
    metadata: tuple[dict[str, str], dict[str, str]]
    same_recording: tuple[str, str]
    parameters: tuple[tuple[str, Any, Any], ...]
    cameras: dict[str, CameraDiff]
    margins: Margins

    @property
    def versions(self) -> tuple[str, str]:
        """The topolog versions that wrote A and B."""
        return (self.metadata[0].get("version", "?"), self.metadata[1].get("version", "?"))

    @property
    def changed(self) -> bool:
        """Whether any camera's results changed beyond the margin (module docstring)."""
        return any(c.changed for c in self.cameras.values())

    def changes(self) -> list[str]:
        """Say every change, one line each."""
        return [line for c in self.cameras.values() for line in c.changes()]

    def to_dict(self) -> dict[str, Any]:
        """Return the comparison as a JSON-ready dict (what ``diff --json`` prints)."""
        va, vb = self.versions
        return {
            "a": {"path": str(self.a), "version": va, "input": self.metadata[0].get("input")},
            "b": {"path": str(self.b), "version": vb, "input": self.metadata[1].get("input")},
            "same_recording": {"by": self.same_recording[0], "detail": self.same_recording[1]},
            "version_changed": va != vb,
            "parameters": [{"name": n, "a": x, "b": y} for n, x, y in self.parameters],
            "margin_frames": self.margins.frames,
            "margin_s": self.margins.seconds,
            "cameras": {c: d.to_dict() for c, d in self.cameras.items()},
            "changed": self.changed,
            "changes": self.changes(),
        }

    def format(self) -> str:
        """Describe the comparison: the runs, the parameters, each camera, the verdict."""
        va, vb = self.versions
        lines = [f"A: {self.a} (topolog {va})", f"B: {self.b} (topolog {vb})",
                 f"same recording: {self.same_recording[1]}",
                 f"version: {va} in both" if va == vb else f"version: {va} -> {vb}"]
        if self.parameters:
            lines.append(f"parameters: {len(self.parameters)} differ")
            lines += [f"  {n}: {_show(x)} -> {_show(y)}" for n, x, y in self.parameters]
        else:
            lines.append("parameters: the same")
        lines.append(f"margin: {margin_text(self.margins.frames, self.margins.seconds)}")
        lines += ["", *[c.format() for c in self.cameras.values()], ""]
        changes = self.changes()
        if changes:
            plural = "s" if len(changes) > 1 else ""
            lines.append(f"changed: {len(changes)} change{plural} beyond the margin")
            lines += [f"  {line}" for line in changes]
        else:
            lines.append("changed: nothing beyond the margin")
        return "\n".join(lines)


def _show(value: Any) -> str:
    return "(not recorded)" if value is None else json.dumps(value)


def check_same_recording(a: LogResults, b: LogResults) -> tuple[str, str]:
    """Establish that two annotated files annotate the same recording (module docstring).

    Parameters
    ----------
    a, b : LogResults

    Returns
    -------
    by : {"identity", "frame_times"}
    detail : str

    Raises
    ------
    EvaluationError
        They do not.
    """
    ida = {k: a.metadata.get(k) for k in IDENTITY_KEYS}
    idb = {k: b.metadata.get(k) for k in IDENTITY_KEYS}
    complete = all(v for v in (*ida.values(), *idb.values()))
    if complete and ida == idb:
        return "identity", (
            f"the same original file ({ida['original_size']} bytes, tail sha256 "
            f"{str(ida['original_tail_sha256'])[:12]}...)"
        )
    if complete:
        differ = [k.removeprefix("original_") for k in IDENTITY_KEYS if ida[k] != idb[k]]
        why = f"the original files differ ({', '.join(differ)})"
    else:
        why = "the original file's identity is not recorded in both"
    common = [c for c in a.cameras if c in b.cameras]
    if not common:
        raise EvaluationError(
            f"is not an annotation of the same recording as {a.path}: {why}, and they share no "
            "annotated camera",
            b.path,
        )
    moved = [c for c in common
             if not np.array_equal(a.cameras[c].log_times, b.cameras[c].log_times)]
    if moved:
        raise EvaluationError(
            f"is not an annotation of the same recording as {a.path}: {why}, and the frame "
            f"times of {', '.join(moved)} differ",
            b.path,
        )
    return "frame_times", f"{why}, but every frame time of {', '.join(common)} matches"


def diff_runs(
    a: str | Path,
    b: str | Path,
    *,
    cameras: Sequence[str] = (),
    margins: Margins = DEFAULT_MARGINS,
) -> RunDiff:
    """Compare two annotation runs of the same recording.

    Parameters
    ----------
    a, b : str or Path
        Annotated MCAPs, or logs whose annotations :func:`annotations_of` finds.
    cameras : sequence of str
        Cameras to compare (all when empty); each must be annotated in both.
    margins : Margins
        Within these, a detection that moved is "shifted", not removed and added.

    Returns
    -------
    RunDiff

    Raises
    ------
    RecordingError
        A file is missing, not annotated, or lacks a requested camera.
    EvaluationError
        They are not annotations of the same recording.
    """
    from topolog.errors import RecordingError

    runs = []
    for path in (Path(a), Path(b)):
        if not path.exists():
            raise RecordingError("no such file or folder", path)
        runs.append(read_results(annotated_mcap(path), cameras))
    ra, rb = runs
    same = check_same_recording(ra, rb)
    pa, pb = _flat(ra.metadata.get("parameters", "{}")), _flat(rb.metadata.get("parameters", "{}"))
    parameters = tuple(
        (name, pa.get(name), pb.get(name))
        for name in sorted(set(pa) | set(pb)) if pa.get(name) != pb.get(name)
    )
    out: dict[str, CameraDiff] = {}
    for camera in [*ra.cameras, *(c for c in rb.cameras if c not in ra.cameras)]:
        ca, cb = ra.cameras.get(camera), rb.cameras.get(camera)
        if ca is None or cb is None:
            here = ca if ca is not None else cb
            assert here is not None
            t0 = int(here.log_times[0]) if here.n_frames else 0
            frames = (here.n_frames if ca else 0, here.n_frames if cb else 0)
            out[camera] = CameraDiff(camera, frames, t0, {}, None, "A" if ca else "B")
            continue
        out[camera] = _camera_diff(camera, ca, cb, margins)
    return RunDiff(Path(a), Path(b), (ra.metadata, rb.metadata), same, parameters, out, margins)


def _camera_diff(camera: str, a: CameraResults, b: CameraResults, margins: Margins) -> CameraDiff:
    firsts = [int(r.log_times[0]) for r in (a, b) if r.n_frames]
    t0 = min(firsts) if firsts else 0
    methods: dict[str, MethodDiff] = {}
    for method in [*a.methods, *(m for m in b.methods if m not in a.methods)]:
        da = detections(a, method) if method in a.methods else []
        db = detections(b, method) if method in b.methods else []
        only = None if (method in a.methods) == (method in b.methods) else (
            "A" if method in a.methods else "B")
        removed, added, shifted = match(da, db, margins) if only is None else ([], [], [])
        methods[method] = MethodDiff(method, tuple(da), tuple(db), tuple(removed), tuple(added),
                                     tuple(shifted), only)
    ga, gb = graph_of(a), graph_of(b)
    graph = None
    if ga.method is not None or gb.method is not None:
        lost, gained, _ = match(ga.revisits, gb.revisits, margins)
        graph = GraphDiff(ga, gb, tuple(lost), tuple(gained))
    return CameraDiff(camera, (a.n_frames, b.n_frames), t0, methods, graph)
