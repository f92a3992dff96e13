"""A Foxglove layout that shows what ``topolog annotate`` wrote for one camera stream.

The layout is the JSON Foxglove imports from "Layouts > Import from file": ``configById`` (one
config per panel id ``<Type>!<name>``), and ``layout``, the mosaic tree splitting the window.
Panels (each titled through ``foxglovePanelTitle``, the key Foxglove reads for a panel title):

* Image (``ImageViewPanel``): the camera with the ``place_overlay`` corner label, synchronised
  (one annotation message per image, so it never waits);
* Plot "GIST descriptor": ``…/gist.values[i]`` (all of one scale, ~0.005-0.05);
* Plot "bubble descriptor": ``…/bubble.values[100 k]``, the ``I_00`` invariant (mean radius
  squared, ~1-2.5) of each of the seven bubble features: comparable scales, unlike the raw
  700 values, whose higher harmonics are 1e-3 to 1e-30;
* Plot "place detector": the ``place`` method's decision variable ``…/detector.median_shift``
  beside its bar ``…/detector.median_shift_bar``;
* Plot "GIST detector": its decision variable ``…/detector.abs_k_max`` (max ``|k|``) beside its
  threshold ``…/detector.threshold`` (nu);
* Plot "bubble detector": ``…/detector.distance`` beside ``…/detector.tau_3``;
* Log (``RosOut``): the change points (``foxglove.Log`` on ``…/change_points``);
* State Transitions: the place and graph node of each frame (``…/place.place_id``, ``node_id``);
* 3D: the place graph (``foxglove.SceneUpdate`` on ``…/place_graph``), following the graph's frame
  when it is known (from an annotated log), seen from above.

Panel types and keys are those of Foxglove Studio 1.48 (the last open-source Studio) and match the
panel configs of Foxglove's published layout schema (``foxglove-sdk``'s ``foxglove.layouts``;
``tests/channels/test_foxglove_layout.py``). The image panel is the one exception: its type is
``ImageViewPanel`` with the legacy keys (``cameraTopic``, ``enabledMarkerTopics``,
``synchronize``), which 1.48 renders and which later Foxglove versions turn into their ``Image``
panel on load (``migrateLegacyToNewImagePanels``: ``imageMode.imageTopic``,
``imageMode.annotations``). 1.48 only renders the ``Image`` type with an experimental setting.

The layout names topics only, so it can be written before (or without) annotating a log; given
an annotated log, the 3D panel follows the graph's frame recorded in it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from topolog.channels.messages import topic_for
from topolog.errors import OutputError
from topolog.pipeline.options import DESCRIPTOR_OF, METHODS

#: the bubble features whose ``I_00`` invariant (``values[100 k]``) the layout plots, in the
#: descriptor's order (``topolog.descriptors.bubble.PAPER_FEATURES``)
BUBBLE_FEATURES = ("depth", "hue", "cart0", "cart1", "hyp0", "hyp1", "hyp2")


def _paths(values: Sequence[str], labels: Sequence[str] | None = None) -> list[dict[str, Any]]:
    # Plot paths are used wholesale by Foxglove: each needs enabled and a timestamp method.
    out = []
    for k, v in enumerate(values):
        path: dict[str, Any] = {"value": v, "enabled": True, "timestampMethod": "receiveTime"}
        if labels is not None:
            path["label"] = labels[k]
        out.append(path)
    return out


def _slug(topic: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in topic.strip("/")) or "camera"


def _plot(title: str, paths: list[dict[str, Any]], *, min_y: float | None = None) -> dict[str, Any]:
    config: dict[str, Any] = {
        "foxglovePanelTitle": title,
        "paths": paths,
        "showLegend": True,
        # labels in a narrow column left of the chart: a floating legend hides the data, one on
        # top leaves no room for the chart in a small panel
        "legendDisplay": "left",
        "sidebarDimension": 112,
        "xAxisVal": "timestamp",
        "isSynced": True,
    }
    if min_y is not None:
        config["minYValue"] = min_y
    return config


def _camera_state(extent: Sequence[float] | None) -> dict[str, Any]:
    """Build a view from straight above (x to the right, y up), centred on the graph and holding it.

    Foxglove's top-down (orthographic) view shows ``distance`` metres vertically and ``distance``
    times the panel's aspect ratio horizontally; the panel is assumed at least 1.3 times as wide as
    high.

    Parameters
    ----------
    extent : (4,) sequence of float or None
        ``x0, y0, x1, y1`` of the graph in metres; None for a fixed 30 m view of the origin.

    Returns
    -------
    dict of str to Any
        The 3D panel's camera state.
    """
    if extent is None:
        return {"perspective": False, "phi": 0.0, "thetaOffset": 0.0, "distance": 30.0,
                "targetOffset": [0.0, 0.0, 0.0]}
    x0, y0, x1, y1 = (float(v) for v in extent)
    distance = 1.25 * max(y1 - y0, (x1 - x0) / 1.3, 2.0)
    return {
        "perspective": False,
        "phi": 0.0,
        "thetaOffset": 0.0,
        "distance": round(distance, 3),
        "targetOffset": [round((x0 + x1) / 2, 3), round((y0 + y1) / 2, 3), 0.0],
    }


def _grid(extent: Sequence[float] | None) -> dict[str, Any]:
    """Build a 1 m grid under the graph (in the followed frame), a little larger than the graph.

    Parameters
    ----------
    extent : (4,) sequence of float or None
        ``x0, y0, x1, y1`` of the graph in metres; None for a 20 m grid at the origin.

    Returns
    -------
    dict of str to Any
        The 3D panel's grid layer: 1.3 times the graph's larger span rounded up to 10 m (at least
        10 m, at most 200 m), centred on the graph to the nearest metre.
    """
    size, centre = 20, [0.0, 0.0, 0.0]
    if extent is not None:
        x0, y0, x1, y1 = (float(v) for v in extent)
        span = max(x1 - x0, y1 - y0, 2.0)
        size = min(200, max(10, 10 * int(-(-1.3 * span // 10))))
        centre = [round((x0 + x1) / 2), round((y0 + y1) / 2), 0.0]
    return {
        "visible": True,
        "layerId": "foxglove.Grid",
        "instanceId": "grid",
        "label": "Grid (1 m)",
        "size": size,
        "divisions": size,
        "lineWidth": 1,
        "color": "#248eff40",
        "position": centre,
        "rotation": [0.0, 0.0, 0.0],
        "order": 1,
    }


def foxglove_layout(
    camera_topic: str = "/camera/image",
    *,
    methods: Sequence[str] = METHODS,
    descriptor_dims: int = 6,
    graph_frame: str | None = None,
    graph_extent: Sequence[float] | None = None,
    place_statistic: bool = True,
) -> dict[str, Any]:
    """Build the layout for one camera stream.

    Parameters
    ----------
    camera_topic : str
        The image topic that was annotated.
    methods : sequence of str
        Methods whose descriptor and detector are plotted (``gist``, ``bubble``, ``place``).
    descriptor_dims : int
        How many GIST values to plot (Foxglove plots one path per line; at most 18).
    graph_frame : str, optional
        The frame of the place graph (the poses' frame, or ``topolog_graph``); the 3D panel
        follows it. None: the 3D panel picks the root frame itself (the graph's frame, which the
        ``place_frame`` transform makes the root of topolog's frames).
    graph_extent : (x0, y0, x1, y1), optional
        The graph's bounding box in that frame, to frame the 3D view.
    place_statistic : bool, default True
        Plot the ``place`` detector's statistic (False for a log too short for it to have any:
        :func:`judges_place`).

    Returns
    -------
    dict
        The layout, ready for ``json.dump``.
    """
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}: expected one of {', '.join(METHODS)}")
    descriptors = {DESCRIPTOR_OF[m] for m in methods}
    if not 0 <= descriptor_dims <= 18:
        raise ValueError("descriptor_dims must be 0..18")
    name = _slug(camera_topic)
    t = {
        s: topic_for(camera_topic, s)
        for s in ("gist", "bubble", "detector", "change_points", "place", "place_overlay",
                  "place_graph")
    }
    config: dict[str, Any] = {}
    image = f"ImageViewPanel!topolog_{name}_image"
    config[image] = {
        "foxglovePanelTitle": "camera + place",
        "cameraTopic": "/" + camera_topic.strip("/"),
        "enabledMarkerTopics": [t["place_overlay"]],
        "synchronize": True,
        "transformMarkers": False,
        "mode": "fit",
    }
    plots = []
    if "gist" in descriptors and descriptor_dims:
        plots.append(("gist_descriptor", _plot("GIST descriptor", _paths(
            [f"{t['gist']}.values[{i}]" for i in range(descriptor_dims)],
            [f"GIST {i}" for i in range(descriptor_dims)]))))
    if "bubble" in methods:
        plots.append(("bubble_descriptor", _plot("bubble descriptor: I00 of each feature", _paths(
            [f"{t['bubble']}.values[{100 * k}]" for k in range(len(BUBBLE_FEATURES))],
            [f"{f} I00" for f in BUBBLE_FEATURES]))))
    if "place" in methods and place_statistic:
        plots.append(("place_detector", _plot("place detector: median shift vs bar", _paths(
            [f"{t['detector']}.median_shift", f"{t['detector']}.median_shift_bar"],
            ["median shift", "bar"]), min_y=0)))
    if "gist" in methods:
        plots.append(("gist_detector", _plot("GIST detector: max |k| vs nu", _paths(
            [f"{t['detector']}.abs_k_max", f"{t['detector']}.threshold"],
            ["max |k|", "threshold nu"]), min_y=0)))
    if "bubble" in methods:
        plots.append(("bubble_detector", _plot("bubble detector: distance vs tau_3", _paths(
            [f"{t['detector']}.distance", f"{t['detector']}.tau_3"],
            ["distance", "threshold tau_3"]), min_y=0)))
    plot_ids = []
    for key, plot in plots:
        pid = f"Plot!topolog_{name}_{key}"
        config[pid] = plot
        plot_ids.append(pid)
    log = f"RosOut!topolog_{name}_log"
    config[log] = {
        "foxglovePanelTitle": "change points",
        "topicToRender": t["change_points"],
        "searchTerms": [],
        "minLogLevel": 1,
    }
    place = f"StateTransitions!topolog_{name}_place"
    config[place] = {
        "foxglovePanelTitle": "place and graph node",
        "paths": [
            {"value": f"{t['place']}.place_id", "label": "place", "enabled": True,
             "timestampMethod": "receiveTime"},
            {"value": f"{t['place']}.node_id", "label": "graph node", "enabled": True,
             "timestampMethod": "receiveTime"},
        ],
        "isSynced": True,
    }
    graph = f"3D!topolog_{name}_graph"
    config[graph] = {
        "foxglovePanelTitle": "place graph",
        "cameraState": _camera_state(graph_extent),
        "followMode": "follow-none",
        # frames as small axes without names, their links faint: the graph stays in front
        "scene": {"transforms": {"showLabel": False, "lineColor": "#8a8f9880"}},
        "transforms": {},
        "topics": {t["place_graph"]: {"visible": True}},
        "layers": {"grid": _grid(graph_extent)},
        "publish": {},
    }
    if graph_frame is not None:
        config[graph]["followTf"] = graph_frame
    mosaic = {
        "direction": "row",
        "splitPercentage": 50,
        "first": {
            "direction": "column",
            "splitPercentage": 40,
            "first": image,
            "second": {
                "direction": "column",
                "splitPercentage": 70,
                "first": {"direction": "row", "splitPercentage": 72, "first": graph,
                          "second": log},
                "second": place,
            },
        },
        "second": _stack(plot_ids) if plot_ids else place,
    }
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": mosaic,
    }


def _stack(ids: Sequence[str]) -> Any:
    """Panels stacked in a column, equal heights."""
    if len(ids) == 1:
        return ids[0]
    return {
        "direction": "column",
        "splitPercentage": round(100 / len(ids), 3),
        "first": ids[0],
        "second": _stack(ids[1:]),
    }


def write_layout(path: str | Path, layout: dict[str, Any]) -> Path:
    """Write a layout as JSON (stable key order, so regenerating gives the same file), whole.

    Raises
    ------
    OutputError
        When the file cannot be written.
    """
    from topolog.output.atomic import write_text_file

    path = Path(path)
    write_text_file(path, (json.dumps(layout, indent=2) + "\n").encode("utf-8"))
    return path


def annotated_graph(log_path: str | Path, camera_topic: str) -> dict[str, Any]:
    """Read where a camera's place graph is drawn in an annotated log.

    Reads the ``topolog`` metadata record only.

    Parameters
    ----------
    log_path : str or Path
        The annotated MCAP.
    camera_topic : str
        The camera's image topic (with or without the leading ``/``).

    Returns
    -------
    dict of str to Any
        ``graph_frame`` (str) and ``graph_extent`` (4 floats), as :func:`foxglove_layout`
        keywords; either is left out, or the dict is empty, when the log does not record it or
        its metadata cannot be read.
    """
    from topolog.output import read_topolog_metadata

    try:
        metadata = read_topolog_metadata(Path(log_path)) or {}
        graphs = json.loads(metadata.get("graph", "{}"))
    except (OSError, ValueError):
        return {}
    entry = graphs.get("/" + camera_topic.strip("/")) if isinstance(graphs, dict) else None
    if not isinstance(entry, dict):
        return {}
    out: dict[str, Any] = {}
    if isinstance(entry.get("frame_id"), str):
        out["graph_frame"] = entry["frame_id"]
    extent = entry.get("extent")
    if isinstance(extent, list) and len(extent) == 4:
        out["graph_extent"] = [float(v) for v in extent]
    return out


def judges_place(log_path: str | Path) -> bool:
    """Tell whether the ``place`` detector can have judged a boundary in an annotated log.

    It judges none in a log shorter than its two windows (``2 x place.window_s``): its plot would
    stay empty. Reads only the summary's statistics (the log's time span) and the ``topolog``
    metadata's parameters, never the data.

    Returns
    -------
    bool
        False only when both are recorded and the log is shorter than the two windows.
    """
    from topolog.channels.read import stored_parameters
    from topolog.errors import TopologError
    from topolog.output import read_topolog_metadata
    from topolog.output.mcap_layout import read_layout

    path = Path(log_path)
    try:
        with open(path, "rb") as f:
            statistics = read_layout(f, path).summary.statistics
        metadata = read_topolog_metadata(path) or {}
        if statistics is None or "parameters" not in metadata:
            return True
        place = stored_parameters(metadata["parameters"], path).resolved(["place"])["place"]
        window_s = float(place["window_s"])
    except (OSError, ValueError, TopologError):
        return True
    span_s = (statistics.message_end_time - statistics.message_start_time) / 1e9
    return span_s >= 2 * window_s


def annotated_cameras(log_path: str | Path) -> dict[str, tuple[str, ...]]:
    """List the camera topics an annotated MCAP carries topolog data for, with the methods that ran.

    Reads only the summary (channel list) and the ``topolog`` metadata (``methods``; a log
    annotated before that record: the methods of its descriptor channels), never the data.

    Parameters
    ----------
    log_path : str or Path
        The annotated MCAP.

    Returns
    -------
    dict of str to tuple of str
        By camera topic (each with a ``place`` channel), its methods in :data:`METHODS` order.

    Raises
    ------
    OutputError
        When the file is not a readable indexed MCAP.
    """
    from topolog.output.mcap_layout import read_layout

    path = Path(log_path)
    try:
        with open(path, "rb") as f:
            topics = [c.topic for c in read_layout(f, path).summary.channels]
    except OSError as error:
        raise OutputError(f"cannot read ({error.strerror})", path) from None
    found: dict[str, list[str]] = {}
    for topic in topics:
        head, _, suffix = topic.rpartition("/")
        if head.startswith("/topolog/") and suffix == "place":
            found.setdefault("/" + head[len("/topolog/") :], [])
    for topic in topics:
        head, _, suffix = topic.rpartition("/")
        camera = "/" + head[len("/topolog/") :]
        if camera in found and suffix in ("gist", "bubble"):
            found[camera].append(suffix)
    ran = _methods_run(path)
    for camera in found:
        if camera in ran:
            found[camera] = list(ran[camera])
    return {
        camera: tuple(m for m in METHODS if m in methods)
        for camera, methods in sorted(found.items())
    }


def _methods_run(path: Path) -> dict[str, tuple[str, ...]]:
    """Return the ``methods`` record of the log's ``topolog`` metadata (empty when absent)."""
    from topolog.channels.read import methods_run
    from topolog.errors import TopologError
    from topolog.output import read_topolog_metadata

    try:
        metadata = read_topolog_metadata(path) or {}
        return {"/" + k.strip("/"): v for k, v in methods_run(metadata, path).items()}
    except (OSError, ValueError, TopologError):
        return {}
