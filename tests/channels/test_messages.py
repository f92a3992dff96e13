"""Channels: topic names, schemas (Foxglove ones verbatim), encoders that Foxglove accepts."""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from mcap.reader import make_reader

from tests.foxglove_reader import npm_cache
from tests.output.mcapgen import T0, make_plain_mcap
from topolog.channels import schemas
from topolog.channels.messages import (
    CHANNELS,
    SUFFIXES,
    GraphNode,
    change_point_log,
    descriptor_message,
    detector_message,
    event_message,
    frame_transform_message,
    log_message,
    overlay_message,
    place_message,
    scene_update_message,
    topic_for,
)
from topolog.detectors.events import ChangePoint, Ignored, PlaceStarted, Transition
from topolog.output import AnnotationSink


@pytest.mark.parametrize(
    ("camera", "suffix", "topic"),
    [
        ("/cam/image_raw", "gist", "/topolog/cam/image_raw/gist"),
        ("camera/rgb", "place", "/topolog/camera/rgb/place"),
        ("/front/", "place_graph", "/topolog/front/place_graph"),
    ],
)
def test_topic_for(camera: str, suffix: str, topic: str) -> None:
    assert topic_for(camera, suffix) == topic


def test_topic_for_rejects_unknown_suffixes_and_empty_topics() -> None:
    with pytest.raises(ValueError, match="unknown topolog topic suffix"):
        topic_for("/cam", "gists")
    with pytest.raises(ValueError, match="empty"):
        topic_for("/", "gist")


def test_every_suffix_has_a_channel_with_a_titled_schema() -> None:
    assert set(CHANNELS) == set(SUFFIXES)
    for suffix, spec in CHANNELS.items():
        schema = json.loads(spec.schema_data)
        assert schema["title"] == spec.schema_name, suffix
        assert spec.message_encoding == "json" and spec.schema_encoding == "jsonschema"
    assert CHANNELS["change_points"].schema_name == "foxglove.Log"
    assert CHANNELS["place_overlay"].schema_name == "foxglove.ImageAnnotations"
    assert CHANNELS["place_graph"].schema_name == "foxglove.SceneUpdate"


@pytest.mark.foxglove_reader
def test_vendored_foxglove_schemas_match_the_npm_package(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    # One read installs the validator's npm packages (once per machine); @foxglove/schemas is one.
    foxglove_reader(make_plain_mcap(tmp_path / "a.mcap", n=2))
    package = npm_cache() / "node_modules" / "@foxglove" / "schemas"
    assert (package / "package.json").is_file(), f"{package} is missing after a validator run"
    script = (
        "const s=require('@foxglove/schemas/jsonschema');"
        "console.log(JSON.stringify({Log:JSON.stringify(s.Log),"
        "ImageAnnotations:JSON.stringify(s.ImageAnnotations),"
        "SceneUpdate:JSON.stringify(s.SceneUpdate)}))"
    )
    out = subprocess.run(
        ["node", "-e", script],
        cwd=npm_cache(),
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    npm = json.loads(out)
    assert schemas.LOG == npm["Log"].encode()
    assert schemas.IMAGE_ANNOTATIONS == npm["ImageAnnotations"].encode()
    assert schemas.SCENE_UPDATE == npm["SceneUpdate"].encode()


@given(arrays(np.float32, st.integers(1, 64), elements=st.floats(width=32, allow_nan=True)))
def test_float32_descriptors_round_trip_exactly_and_non_finite_is_listed(v: np.ndarray) -> None:
    msg = json.loads(descriptor_message(v, frame=3, stamp=T0 + 5, descriptor="gist18"))
    assert msg["timestamp"] == {"sec": T0 // 10**9, "nsec": 5}
    assert msg["frame"] == 3 and msg["descriptor"] == "gist18"
    bad = [i for i, x in enumerate(v.tolist()) if not math.isfinite(x)]
    assert msg["finite"] is (not bad) and msg.get("nonfinite", []) == bad
    for got, want in zip(msg["values"], v.tolist(), strict=True):
        if math.isfinite(want):
            assert np.float32(got) == np.float32(want)
        else:
            assert got == 0


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=20))
def test_float64_descriptors_round_trip_exactly(values: list[float]) -> None:
    msg = json.loads(descriptor_message(np.array(values), frame=0, stamp=0, descriptor="x"))
    assert msg["values"] == values


def test_descriptor_must_be_a_vector() -> None:
    with pytest.raises(ValueError, match="vector"):
        descriptor_message(np.zeros((2, 2), np.float32), frame=0, stamp=0, descriptor="x")


def test_detector_message_holds_scalars_flags_and_curves() -> None:
    k = np.array([0.5, -1.25, np.nan])
    msg = json.loads(
        detector_message(
            frame=7, stamp=9, detector="kalman", values={"k": k, "distance": 2.5, "ready": True}
        )
    )
    assert msg == {
        "timestamp": {"sec": 0, "nsec": 9},
        "frame": 7,
        "detector": "kalman",
        "k": [0.5, -1.25, 0.0],
        "distance": 2.5,
        "ready": True,
        "nonfinite": ["k[2]"],
    }
    with pytest.raises(ValueError, match="not a field"):
        detector_message(frame=0, stamp=0, detector="x", values={"frame": 1.0})
    with pytest.raises(ValueError, match="number"):
        detector_message(frame=0, stamp=0, detector="x", values={"tau_3": "abc"})


@given(arrays(np.float64, st.integers(1, 40),
              elements=st.floats(allow_nan=False, allow_infinity=False, width=64)))
def test_detector_numbers_keep_nine_significant_digits_as_valid_json(k: np.ndarray) -> None:
    # Written with 9 significant digits (plotted values), never more; exponents stay valid JSON.
    text = detector_message(frame=0, stamp=0, detector="kalman",
                            values={"k": k, "distance": float(k[0])}).decode()
    msg = json.loads(text)
    assert np.allclose(msg["k"], k, rtol=5e-9, atol=0) and len(msg["k"]) == k.size
    assert math.isclose(msg["distance"], float(k[0]), rel_tol=5e-9)
    for number in text.split('"k":[')[1].split("]")[0].split(","):
        mantissa = number.lower().split("e")[0].lstrip("-").replace(".", "").lstrip("0")
        assert len(mantissa) <= 9, number


def test_event_messages_carry_each_event_kind() -> None:
    cp = json.loads(event_message(ChangePoint(10, T0, 1.5, 14, (2, 5)), stamp=T0))
    assert (cp["kind"], cp["frame"], cp["declared_at"], cp["delay_frames"], cp["dimensions"]) == (
        "change_point",
        10,
        14,
        4,
        [2, 5],
    )
    tr = json.loads(event_message(Transition(3, 8, declared_at=9), stamp=1))
    assert (tr["kind"], tr["frame"], tr["end_frame"]) == ("transition", 3, 8)
    ig = json.loads(event_message(Ignored(4, "incoherent"), stamp=1))
    assert ig["reason"] == "incoherent"
    ps = json.loads(event_message(PlaceStarted(5, 1, {"declared_at": 2}), stamp=1))
    assert ps["info"] == {"declared_at": 2}
    with pytest.raises(TypeError):
        event_message("nope", stamp=0)  # type: ignore[arg-type]


def test_log_and_place_messages() -> None:
    log = json.loads(change_point_log(ChangePoint(10, T0, 1.5, 14), stamp=T0, camera_topic="/c"))
    assert log["level"] == 2 and "frame 10" in log["message"] and log["name"] == "topolog /c"
    with pytest.raises(ValueError, match="level"):
        log_message(stamp=0, message="x", level=9)
    place = json.loads(
        place_message(frame=1, stamp=2, place_id=3, node_id=1, revisit=True, transition=False)
    )
    assert place["place_id"] == 3 and place["revisit"] is True and place["transition"] is False


def test_scene_update_draws_nodes_labels_and_edges() -> None:
    nodes = [
        GraphNode(0, (0.0, 0.0, 0.0), "place 0"),
        GraphNode(1, (2.0, 0.0, 0.0), "place 1", True),
    ]
    msg = json.loads(scene_update_message(stamp=5, nodes=nodes, edges=[(0, 1)]))
    entity = msg["entities"][0]
    assert len(entity["spheres"]) == 2 and [t["text"] for t in entity["texts"]] == [
        "place 0",
        "place 1",
    ]
    assert entity["lines"][0]["type"] == 2 and len(entity["lines"][0]["points"]) == 2
    with pytest.raises(ValueError, match="not in the graph"):
        scene_update_message(stamp=5, nodes=nodes, edges=[(0, 7)])


def test_scene_update_bytes_do_not_depend_on_what_was_encoded_before() -> None:
    """Point texts are cached across messages: -0.0 and 0.0 (equal keys) must not swap texts."""
    import topolog.channels.messages as messages

    def graph(zero: float) -> bytes:
        nodes = [GraphNode(0, (zero, 1.5, 0.0), "a"), GraphNode(1, (2.0, zero, 0.0), "b")]
        return scene_update_message(stamp=5, nodes=nodes, edges=[(0, 1)],
                                    path=[(zero, 0.0, 0.0), (1.0, 0.0, 0.0)])

    messages._point_text.cache_clear()
    negative_first = graph(-0.0), graph(0.0)
    messages._point_text.cache_clear()
    positive_first = graph(0.0), graph(-0.0)
    assert negative_first[0] == negative_first[1] == positive_first[0] == positive_first[1]
    assert json.loads(negative_first[0])["entities"][0]["spheres"][0]["pose"]["position"] == {
        "x": 0.0, "y": 1.5, "z": 0.0}
    colours = []
    for first, second in ((-0.0, 0.0), (0.0, -0.0)):
        messages._color_text.cache_clear()
        colours += [messages._color((first, 0.5, 1, 1)), messages._color((second, 0.5, 1, 1))]
    assert len(set(colours)) == 1


CAM = "/cam/image"


def _log_with_every_channel(path: Path) -> Path:
    """Write a small log with a few messages on every topolog channel of one camera."""
    make_plain_mcap(path, n=20)
    with AnnotationSink.open(path) as sink:
        ids = {s: spec.add_to(sink, CAM) for s, spec in CHANNELS.items()}
        for i in range(5):
            t = T0 + i * 10**8
            vec = np.linspace(0, 1, 18, dtype=np.float32)
            sink.write(ids["gist"], t, descriptor_message(vec, frame=i, stamp=t, descriptor="g"))
            sink.write(
                ids["bubble"],
                t,
                descriptor_message(vec[:4].astype(np.float64), frame=i, stamp=t, descriptor="b"),
            )
            sink.write(
                ids["detector"],
                t,
                detector_message(
                    frame=i, stamp=t, detector="k", values={"k": vec, "threshold": 1.4}
                ),
            )
            sink.write(
                ids["place"],
                t,
                place_message(
                    frame=i,
                    stamp=t,
                    place_id=i // 2,
                    node_id=i // 2,
                    revisit=False,
                    transition=i == 2,
                ),
            )
            sink.write(ids["place_overlay"], t, overlay_message(stamp=t, text=f"place {i // 2}"))
        cp = ChangePoint(2, T0 + 2 * 10**8, 3.0, 4)
        sink.write(
            ids["change_points"],
            cp.log_time,
            change_point_log(cp, stamp=cp.log_time, camera_topic=CAM),
        )
        sink.write(ids["change_point_events"], cp.log_time, event_message(cp, stamp=cp.log_time))
        nodes = [GraphNode(0, (0.0, 0.0, 0.0), "0"), GraphNode(1, (1.0, 0.0, 0.0), "1")]
        sink.write(
            ids["place_graph"],
            cp.log_time,
            scene_update_message(stamp=cp.log_time, nodes=nodes, edges=[(0, 1)]),
        )
        sink.write(
            ids["place_frame"],
            cp.log_time,
            frame_transform_message(
                stamp=cp.log_time, parent_frame_id="g", child_frame_id="p", translation=(1, 0, 0)
            ),
        )
    return path


def test_every_channel_is_written_with_its_schema_and_fields(tmp_path: Path) -> None:
    path = _log_with_every_channel(tmp_path / "a.mcap")
    with open(path, "rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None
        by_topic: dict[str, list[dict[str, object]]] = {}
        for schema, channel, message in reader.iter_messages():
            if not channel.topic.startswith("/topolog/"):
                continue  # the plain log's own messages
            spec = CHANNELS[channel.topic.rsplit("/", 1)[1]]
            assert schema is not None and schema.name == spec.schema_name
            assert schema.data == spec.schema_data and channel.message_encoding == "json"
            by_topic.setdefault(channel.topic, []).append(json.loads(message.data))
    assert set(by_topic) == {topic_for(CAM, suffix) for suffix in SUFFIXES}
    for topic, messages in by_topic.items():
        required = json.loads(CHANNELS[topic.rsplit("/", 1)[1]].schema_data).get("required", [])
        for message in messages:
            assert set(required) <= set(message), (topic, sorted(message))
    assert len(by_topic[topic_for(CAM, "gist")]) == 5


@pytest.mark.foxglove_reader
def test_a_log_with_every_channel_passes_the_foxglove_reader_and_schemas(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    result = foxglove_reader(_log_with_every_channel(tmp_path / "a.mcap"))
    for suffix in SUFFIXES:
        assert topic_for(CAM, suffix) in result.stdout




@pytest.mark.foxglove_reader
def test_the_schema_check_catches_a_message_that_does_not_match(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap", n=5)
    with AnnotationSink.open(path) as sink:
        cid = CHANNELS["place_overlay"].add_to(sink, "/cam")
        sink.write(cid, T0, b'{"timestamp":{"sec":1,"nsec":0},"texts":[]}')  # no circles/points
    result = foxglove_reader(path, expect_valid=False)
    assert result.returncode == 1 and "place_overlay" in result.stderr + result.stdout


def test_overlays_of_one_label_differ_only_in_their_stamps() -> None:
    # (the label is drawn once and cached; only the stamps are filled in per image)
    a = json.loads(overlay_message(stamp=5_000_000_123, text="place 7", image_height=480))
    b = json.loads(overlay_message(stamp=9_000_000_456, text="place 7", image_height=480))
    for message, (sec, nsec) in ((a, (5, 123)), (b, (9, 456))):
        stamps = [message["timestamp"]] + [p["timestamp"] for p in message["points"]]
        assert stamps == [{"sec": sec, "nsec": nsec}] * 3
    for message in (a, b):
        message["timestamp"] = None
        for points in message["points"]:
            points["timestamp"] = None
    assert a == b
    other = json.loads(overlay_message(stamp=1, text="place 7", image_height=128))
    assert other["points"][0]["points"] != a["points"][0]["points"]  # the size is in the key
    with pytest.raises(ValueError, match="cannot draw"):  # errors are not cached away
        overlay_message(stamp=1, text="place v")
    with pytest.raises(ValueError, match="cannot draw"):
        overlay_message(stamp=2, text="place v")
