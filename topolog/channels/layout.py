"""A Foxglove layout that shows what ``topolog annotate`` wrote for one camera stream.

The layout is the JSON Foxglove imports from "Layouts > Import from file": ``configById`` (one
config per panel id ``<Type>!<name>``), and ``layout``, the mosaic tree splitting the window.
Panels:

* Image: the camera with the ``place_overlay`` annotations drawn on it;
* Plot: the first descriptor values (``…/gist.values[i]``, ``…/bubble.values[i]``);
* Plot: the detector's curves and scalars (``…/detector.k[i]``, score, threshold);
* Log (``RosOut``): the change points (``foxglove.Log`` on ``…/change_points``);
* State Transitions: the place and graph node of each frame (``…/place.place_id``, ``node_id``);
* 3D: the place graph (``foxglove.SceneUpdate`` on ``…/place_graph``).

The layout names topics only, so it can be written before (or without) annotating a log.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from topolog.channels.messages import topic_for
from topolog.errors import OutputError

#: frame id of the place graph's SceneUpdate (see channels.scene_update_message)
GRAPH_FRAME = "topolog_graph"


def _paths(values: Sequence[str], *, enabled: bool = True) -> list[dict[str, Any]]:
    # Plot paths are used wholesale by Foxglove: each needs enabled and a timestamp method.
    return [{"value": v, "enabled": enabled, "timestampMethod": "receiveTime"} for v in values]


def _slug(topic: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in topic.strip("/")) or "camera"


def foxglove_layout(
    camera_topic: str = "/camera/image",
    *,
    methods: Sequence[str] = ("gist", "bubble"),
    descriptor_dims: int = 6,
    curve: str = "k",
    curve_dims: int = 6,
    detector_scalars: Sequence[str] = ("score", "threshold"),
) -> dict[str, Any]:
    """Build the layout for one camera stream.

    Parameters
    ----------
    camera_topic : str
        The image topic that was annotated.
    methods : sequence of str
        Descriptor channels to plot (``gist``, ``bubble``).
    descriptor_dims : int
        How many descriptor values to plot per method (Foxglove plots one path per line).
    curve : str
        Name of the detector's per-dimension curve field (the Kalman k statistic).
    curve_dims : int
        How many curve dimensions to plot.
    detector_scalars : sequence of str
        Scalar fields of the detector channel to plot beside the curve.

    Returns
    -------
    dict
        The layout, ready for ``json.dump``.
    """
    for m in methods:
        if m not in ("gist", "bubble"):
            raise ValueError(f"unknown method {m!r}: expected gist or bubble")
    if descriptor_dims < 0 or curve_dims < 0:
        raise ValueError("dimension counts must be >= 0")
    name = _slug(camera_topic)
    t = {
        s: topic_for(camera_topic, s)
        for s in ("detector", "change_points", "place", "place_overlay", "place_graph")
    }
    ids = {
        k: f"{kind}!topolog_{name}_{k}"
        for k, kind in (
            ("image", "Image"),
            ("descriptors", "Plot"),
            ("detector", "Plot"),
            ("log", "RosOut"),
            ("place", "StateTransitions"),
            ("graph", "3D"),
        )
    }
    descriptor_paths = [
        f"{topic_for(camera_topic, m)}.values[{i}]" for m in methods for i in range(descriptor_dims)
    ]
    detector_paths = [f"{t['detector']}.{curve}[{i}]" for i in range(curve_dims)]
    detector_paths += [f"{t['detector']}.{s}" for s in detector_scalars]
    config: dict[str, Any] = {
        ids["image"]: {
            "imageMode": {
                "imageTopic": "/" + camera_topic.strip("/"),
                "annotations": {t["place_overlay"]: {"visible": True}},
            },
        },
        ids["descriptors"]: {
            "title": "descriptors",
            "paths": _paths(descriptor_paths),
            "showLegend": True,
            "xAxisVal": "timestamp",
            "isSynced": True,
        },
        ids["detector"]: {
            "title": "detector",
            "paths": _paths(detector_paths),
            "showLegend": True,
            "xAxisVal": "timestamp",
            "isSynced": True,
        },
        ids["log"]: {"topicToRender": t["change_points"], "searchTerms": [], "minLogLevel": 1},
        ids["place"]: {
            "paths": [
                {
                    "value": f"{t['place']}.place_id",
                    "timestampMethod": "receiveTime",
                    "label": "place",
                },
                {
                    "value": f"{t['place']}.node_id",
                    "timestampMethod": "receiveTime",
                    "label": "graph node",
                },
            ],
            "isSynced": True,
        },
        ids["graph"]: {
            "followTf": GRAPH_FRAME,
            "topics": {t["place_graph"]: {"visible": True}},
            "layers": {},
        },
    }
    mosaic = {
        "direction": "row",
        "splitPercentage": 55,
        "first": {
            "direction": "column",
            "splitPercentage": 60,
            "first": ids["image"],
            "second": {"direction": "row", "first": ids["graph"], "second": ids["log"]},
        },
        "second": {
            "direction": "column",
            "first": ids["descriptors"],
            "second": {
                "direction": "column",
                "first": ids["detector"],
                "second": ids["place"],
                "splitPercentage": 60,
            },
            "splitPercentage": 40,
        },
    }
    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": mosaic,
    }


def write_layout(path: str | Path, layout: dict[str, Any]) -> Path:
    """Write a layout as JSON (stable key order, so regenerating gives the same file).

    Raises
    ------
    OutputError
        When the file cannot be written.
    """
    path = Path(path)
    try:
        path.write_text(json.dumps(layout, indent=2) + "\n", encoding="utf-8")
    except OSError as error:
        raise OutputError(f"cannot write the layout ({error.strerror})", path) from None
    return path


def annotated_cameras(log_path: str | Path) -> dict[str, tuple[str, ...]]:
    """The camera topics an annotated MCAP carries topolog data for, with their descriptor methods.

    Reads only the summary (channel list), never the data.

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
    return {camera: tuple(sorted(methods)) for camera, methods in sorted(found.items())}
