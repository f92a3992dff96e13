"""``topolog layout``: panel configs of Foxglove's published layout schema, and what they show.

Paths that exist in the messages, readable plots, and a 3D panel that follows the graph's frame.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tests.channels.fixture_outputs import OUTPUTS, fixture_output  # noqa: F401 - the fixture
from tests.channels.foxglove_layout_check import layout_problems, migrated_image_config
from topolog.channels.layout import (
    BUBBLE_FEATURES,
    annotated_cameras,
    annotated_graph,
    foxglove_layout,
)
from topolog.channels.messages import CHANNELS, DETECTOR_FIELDS, topic_for
from topolog.detectors import MeanShiftPlaceDetector

ROOT = Path(__file__).resolve().parents[2]
CAMERA = "/camera/image/compressed"


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _paths(layout: dict[str, Any]) -> list[str]:
    return [
        p["value"]
        for pid, config in layout["configById"].items()
        if pid.startswith(("Plot!", "StateTransitions!"))
        for p in config["paths"]
    ]


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"methods": ("gist",)},
        {"methods": ("bubble",), "graph_frame": "odom", "graph_extent": [-3.0, 1.0, 12.5, 7.0]},
        {"graph_frame": "topolog_graph", "graph_extent": [0.0, 0.0, 14.0, 7.0]},
    ],
)
def test_every_panel_config_is_one_of_foxgloves_published_schema(kwargs: dict[str, Any]) -> None:
    layout = foxglove_layout(CAMERA, **kwargs)
    assert layout_problems(layout) == []
    assert sorted(_leaves(layout["layout"])) == sorted(layout["configById"])


def test_the_check_catches_what_foxglove_would_not_know() -> None:
    layout = foxglove_layout(CAMERA)
    plot = next(pid for pid in layout["configById"] if pid.startswith("Plot!"))
    layout["configById"][plot]["title"] = "legacy title key"
    layout["configById"][plot]["paths"][0]["timestampMethod"] = "whenever"
    graph = next(pid for pid in layout["configById"] if pid.startswith("3D!"))
    layout["configById"][graph]["followMode"] = "follow-me"
    found = layout_problems(layout)
    assert any("'title' is not a field of PlotConfig" in p for p in found)
    assert any("'whenever' is not one of" in p for p in found)
    assert any("'follow-me'" in p for p in found)


def test_the_image_panel_works_in_studio_148_and_migrates_to_the_image_panel() -> None:
    layout = foxglove_layout(CAMERA)
    (pid,) = [p for p in layout["configById"] if p.startswith("ImageViewPanel!")]
    config = layout["configById"][pid]
    assert config["cameraTopic"] == CAMERA and config["synchronize"] is True
    assert config["enabledMarkerTopics"] == [topic_for(CAMERA, "place_overlay")]
    migrated = migrated_image_config(config)["imageMode"]
    assert migrated["imageTopic"] == CAMERA
    assert migrated["annotations"] == {topic_for(CAMERA, "place_overlay"): {"visible": True}}


def test_every_panel_has_a_title_and_series_are_enabled() -> None:
    layout = foxglove_layout(CAMERA)
    for pid, config in layout["configById"].items():
        assert config.get("foxglovePanelTitle"), pid
        assert "title" not in config, pid  # Foxglove ignores it
        for path in config.get("paths", []):
            assert path["enabled"] is True and path["timestampMethod"] == "receiveTime"


def test_plots_put_comparable_series_together_and_decisions_beside_thresholds() -> None:
    layout = foxglove_layout(CAMERA)
    plots = {c["foxglovePanelTitle"]: [p["value"] for p in c["paths"]]
             for pid, c in layout["configById"].items() if pid.startswith("Plot!")}
    detector = topic_for(CAMERA, "detector")
    assert plots["GIST detector: max |k| vs nu"] == [f"{detector}.abs_k_max",
                                                     f"{detector}.threshold"]
    assert plots["bubble detector: distance vs tau_3"] == [f"{detector}.distance",
                                                          f"{detector}.tau_3"]
    gist = plots["GIST descriptor"]
    assert all(v.startswith(topic_for(CAMERA, "gist")) for v in gist)
    bubble = plots["bubble descriptor: I00 of each feature"]
    assert bubble == [f"{topic_for(CAMERA, 'bubble')}.values[{100 * k}]" for k in range(7)]
    # every detector field the layout plots is declared in the schema
    for value in plots["GIST detector: max |k| vs nu"] + plots[
            "bubble detector: distance vs tau_3"]:
        assert value.rsplit(".", 1)[1] in DETECTOR_FIELDS


def test_the_bubble_feature_names_are_the_descriptors() -> None:
    from topolog.descriptors.bubble import PAPER_FEATURES

    assert BUBBLE_FEATURES == PAPER_FEATURES


def _resolves(path: str, messages: list[dict[str, Any]]) -> bool:
    """Tell whether some message has a value at ``…/topic.field`` or ``.field[i]``."""
    match = re.fullmatch(r"(/.+?)\.(\w+)(?:\[(\d+)\])?", path)
    assert match is not None, path
    _, field, index = match.groups()
    for m in messages:
        value = m.get(field)
        if index is None and isinstance(value, int | float | bool):
            return True
        if index is not None and isinstance(value, list) and int(index) < len(value):
            return True
    return False


@pytest.mark.parametrize("name", sorted(OUTPUTS))
def test_layout_of_an_annotated_log_resolves_every_path_and_follows_its_graph(
    name: str, fixture_output: Callable[[str], Path]  # noqa: F811
) -> None:
    from mcap.reader import make_reader

    path = fixture_output(name)
    done = subprocess.run(
        [sys.executable, "-m", "topolog", "layout", str(path)],
        capture_output=True, text=True, timeout=120, check=True,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
    )
    layout = json.loads(done.stdout)
    assert layout_problems(layout) == []
    (camera,) = annotated_cameras(path)
    graph = annotated_graph(path, camera)
    three_d = next(c for pid, c in layout["configById"].items() if pid.startswith("3D!"))
    assert three_d["followTf"] == graph["graph_frame"] == "odom"
    assert three_d["topics"] == {topic_for(camera, "place_graph"): {"visible": True}}
    by_topic: dict[str, list[dict[str, Any]]] = {}
    with open(path, "rb") as f:
        topics = {topic_for(camera, s) for s in CHANNELS}
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
    for value in _paths(layout):
        topic = value.split(".", 1)[0]
        assert _resolves(value, by_topic.get(topic, [])), value
    # a log shorter than the place detector's two windows has no statistic to plot (the
    # summary says why): the layout leaves its plot out, and keeps it everywhere else
    stamps = [m["timestamp"] for m in by_topic[topic_for(camera, "detector")]]
    span_s = (stamps[-1]["sec"] - stamps[0]["sec"]) + (stamps[-1]["nsec"] - stamps[0]["nsec"]) / 1e9
    plotted = any(v.endswith(".median_shift") for v in _paths(layout))
    assert plotted is (span_s >= 2 * MeanShiftPlaceDetector().window_s), (span_s, plotted)


def test_vendored_layout_types_match_the_installed_sdk() -> None:
    try:
        import foxglove.layouts  # noqa: F401
    except ImportError:
        pytest.skip("foxglove-sdk is not installed here (tools/foxglove_layout_types.py --check)")
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "foxglove_layout_types.py"), "--check"],
        capture_output=True, text=True, timeout=120, check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
