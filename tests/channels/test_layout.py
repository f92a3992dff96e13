"""The Foxglove layout and the ``layout`` command."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from tests.output.mcapgen import make_plain_mcap
from topolog.annotate.job import annotate_log
from topolog.channels.layout import annotated_cameras, foxglove_layout
from topolog.channels.messages import CHANNELS, topic_for
from topolog.cli import app
from topolog.output import AnnotationSink
from topolog.pipeline import RunSpec

runner = CliRunner()


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _schema_fields(suffix: str) -> set[str]:
    return set(json.loads(CHANNELS[suffix].schema_data)["properties"])


def test_layout_shows_every_panel_once_on_the_camera_topics() -> None:
    lay = foxglove_layout("/front/image", methods=("gist",), descriptor_dims=3)
    assert sorted(_leaves(lay["layout"])) == sorted(lay["configById"])
    kinds = sorted(pid.split("!")[0] for pid in lay["configById"])
    assert kinds == ["3D", "ImageViewPanel", "Plot", "Plot", "RosOut", "StateTransitions"]
    by_kind = {pid.split("!")[0]: cfg for pid, cfg in lay["configById"].items()}
    image = by_kind["ImageViewPanel"]
    assert image["cameraTopic"] == "/front/image"
    assert image["enabledMarkerTopics"] == [topic_for("/front/image", "place_overlay")]
    assert by_kind["RosOut"]["topicToRender"] == topic_for("/front/image", "change_points")
    assert by_kind["3D"]["topics"] == {topic_for("/front/image", "place_graph"): {"visible": True}}
    plots = [cfg for pid, cfg in lay["configById"].items() if pid.startswith("Plot!")]
    values = [p["value"] for cfg in plots for p in cfg["paths"]]
    assert f"{topic_for('/front/image', 'gist')}.values[2]" in values
    assert f"{topic_for('/front/image', 'detector')}.abs_k_max" in values
    assert all(p["enabled"] and p["timestampMethod"] for cfg in plots for p in cfg["paths"])
    # State Transitions plots fields that the place schema defines.
    fields = {p["value"].rsplit(".", 1)[1] for p in by_kind["StateTransitions"]["paths"]}
    assert fields <= _schema_fields("place")
    assert "values" in _schema_fields("gist")


def test_layout_rejects_unknown_methods() -> None:
    with pytest.raises(ValueError, match="unknown method"):
        foxglove_layout("/cam", methods=("orb",))


def _annotated(tmp_path: Path, cameras: dict[str, tuple[str, ...]]) -> Path:
    path = make_plain_mcap(tmp_path / "a.mcap", n=10)
    with AnnotationSink.open(path) as sink:
        for cam, methods in cameras.items():
            for suffix in (*methods, "place", "place_overlay"):
                CHANNELS[suffix].add_to(sink, cam)
    return path


def test_annotated_cameras_are_read_from_the_summary(tmp_path: Path) -> None:
    # a log without the metadata's methods record: its descriptor channels, in pipeline order
    path = _annotated(tmp_path, {"/cam/a": ("gist",), "/cam/b": ("bubble", "gist")})
    assert annotated_cameras(path) == {"/cam/a": ("gist",), "/cam/b": ("gist", "bubble")}
    assert annotated_cameras(make_plain_mcap(tmp_path / "plain.mcap", n=5)) == {}


def test_the_methods_that_ran_are_read_from_the_metadata(
    fixture_copy: Callable[[str], Path],
) -> None:
    # the place method writes the gist channel (it reads that descriptor): only the metadata
    # tells it from the gist method
    log = fixture_copy("office_pano.mcap")
    result = annotate_log(log, RunSpec(method="place"), progress=False)
    (camera,) = (s.topic for s in result.streams)
    assert annotated_cameras(log) == {camera: ("place",)}
    layout = foxglove_layout(camera, methods=annotated_cameras(log)[camera])
    values = [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]
    assert f"{topic_for(camera, 'detector')}.median_shift" in values
    assert f"{topic_for(camera, 'detector')}.abs_k_max" not in values


def test_layout_command_writes_a_file_or_stdout(tmp_path: Path) -> None:
    out = tmp_path / "layout.json"
    result = runner.invoke(app, ["layout", "--camera", "/cam/image", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert json.loads(out.read_text()) == foxglove_layout("/cam/image")
    result = runner.invoke(app, ["layout", "--camera", "/cam/image"])
    assert result.exit_code == 0 and json.loads(result.stdout) == foxglove_layout("/cam/image")


def test_layout_command_takes_the_camera_from_an_annotated_log(tmp_path: Path) -> None:
    path = _annotated(tmp_path, {"/cam/a": ("bubble",)})
    result = runner.invoke(app, ["layout", str(path)])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) == foxglove_layout("/cam/a", methods=("bubble",))


def test_layout_command_errors_are_one_line_exit_2(tmp_path: Path) -> None:
    result = runner.invoke(app, ["layout"])
    assert result.exit_code == 2 and "--camera" in result.output
    plain = make_plain_mcap(tmp_path / "plain.mcap", n=5)
    result = runner.invoke(app, ["layout", str(plain)])
    assert result.exit_code == 2 and "no topolog channels" in result.output
    result = runner.invoke(app, ["layout", str(tmp_path / "missing.mcap")])
    assert result.exit_code == 2 and "Traceback" not in result.output


def test_a_layout_that_cannot_be_written_leaves_the_earlier_one_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno
    import os

    from topolog.channels.layout import foxglove_layout, write_layout
    from topolog.errors import OutputError

    out = tmp_path / "layout.json"
    write_layout(out, foxglove_layout("/camera/image"))
    before = out.read_bytes()

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OutputError, match="No space left"):
        write_layout(out, foxglove_layout("/other/image"))
    assert out.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["layout.json"]
