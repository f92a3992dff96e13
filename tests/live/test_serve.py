"""``topolog serve`` through the real command line, watched by a protocol client.

The places it publishes live must be exactly those the causal run writes to a file.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

pytest.importorskip("foxglove", reason="foxglove-sdk (the 'live' extra) is not installed")
pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.cli import TIMEOUT_S, file_messages, run, running  # noqa: E402
from tests.paths import FIXTURES  # noqa: E402
from topolog.channels.messages import CHANNELS, topic_for  # noqa: E402
from topolog.cli import app  # noqa: E402
from topolog.live import LiveClient  # noqa: E402

LOG = FIXTURES / "office_pano.mcap"
CAMERA = "/camera/image/compressed"
PLACE = topic_for(CAMERA, "place")
STATUS = topic_for(CAMERA, "status")


def _serve(log: Path) -> tuple[LiveClient, list[tuple[str, int, bytes]], str, str]:
    """Serve ``log`` (GIST) to a protocol client; return it, every message, stdout and stderr."""
    with running("serve", str(log), "--method", "gist", "--speed", "60", "--port", "0",
                 "--wait", "--linger", "1") as proc:
        client = LiveClient(proc.wait_url(), min_backoff=0.05)
        try:
            assert client.wait_for_topics([PLACE, STATUS, CAMERA], TIMEOUT_S)
            channels = client.channels()
            messages = []
            for topic, log_time, payload in client.messages(timeout=TIMEOUT_S):
                messages.append((topic, log_time, bytes(payload)))
                if topic == STATUS and json.loads(bytes(payload))["final"]:
                    break
            code, out, err = proc.finish()
        finally:
            client.close()
    assert code == 0, err
    client.channels_seen = channels  # type: ignore[attr-defined]
    return client, messages, out, err


@pytest.fixture(scope="module")
def served() -> tuple[LiveClient, list[tuple[str, int, bytes]], str, str]:
    return _serve(LOG)


def test_every_channel_is_advertised_with_a_json_schema(served: tuple) -> None:
    client, _, _, _ = served
    by_topic = {c.topic: c for c in client.channels_seen.values()}
    wanted = {topic_for(CAMERA, s) for s in CHANNELS if s != "bubble"} | {STATUS, CAMERA}
    assert wanted <= set(by_topic)
    for topic in wanted - {CAMERA}:
        channel = by_topic[topic]
        assert channel.encoding == "json" and channel.schema_encoding == "jsonschema"
        assert json.loads(channel.schema)["type"] == "object"
    assert by_topic[CAMERA].schema_name == "sensor_msgs/msg/CompressedImage"


def test_messages_arrive_in_log_time_order(served: tuple) -> None:
    _, messages, _, _ = served
    last: dict[str, int] = {}
    for topic, log_time, _ in messages:
        assert log_time >= last.get(topic, 0), topic
        last[topic] = log_time
    images = [m for m in messages if m[0] == CAMERA]
    assert len(images) == 210


def test_the_places_published_live_are_those_of_the_causal_file(
    served: tuple, causal_file: Path
) -> None:
    _, messages, _, _ = served
    live = [json.loads(data) for topic, _, data in messages if topic == PLACE]
    assert live == file_messages(causal_file, PLACE)
    for suffix in ("gist", "detector", "change_point_events", "place_overlay"):
        topic = topic_for(CAMERA, suffix)
        assert [json.loads(d) for t, _, d in messages if t == topic] == \
            file_messages(causal_file, topic), suffix


def test_a_frame_that_does_not_decode_gets_its_empty_overlay_live_too(tmp_path: Path) -> None:
    """office_rgbd has 3 corrupt images: the file gives every image message an overlay."""
    log = FIXTURES / "office_rgbd.mcap"
    causal = tmp_path / "causal.mcap"
    done = run("annotate", str(log), "--method", "gist", "--realtime", "--speed", "1000", "-o",
               str(causal))
    assert done.returncode == 0, done.stderr
    _, messages, _, _ = _serve(log)
    overlay = topic_for(CAMERA, "place_overlay")
    live = [json.loads(d) for t, _, d in messages if t == overlay]
    images = [m for m in messages if m[0] == CAMERA]
    assert len(live) == len(images) == len(file_messages(causal, CAMERA, decode=False))
    assert live == file_messages(causal, overlay)
    assert sum(1 for o in live if not any(p["points"] for p in o["points"])) == 3  # corrupt: empty
    times = [at for t, at, _ in messages if t == overlay]
    assert times == sorted(times)


def test_status_and_the_final_report_say_how_the_run_kept_up(served: tuple) -> None:
    _, messages, out, _ = served
    status = [json.loads(d) for t, _, d in messages if t == STATUS]
    assert status[-1]["final"] and not any(s["final"] for s in status[:-1])
    assert status[-1]["frames"] == 210 and status[-1]["skipped"] == 0
    assert all(s["queue"] >= 0 and s["latency_ms"] >= 0 for s in status)
    assert "210 frames, 0 skipped by policy" in out


@pytest.mark.parametrize("args, named", [
    (["serve", "nope.mcap", "--port", "0"], "nope.mcap"),
    (["serve", str(LOG), "--camera", "/no/such", "--port", "0"], "/no/such"),
    (["serve", str(LOG), "--port", "99999"], "99999"),
    (["serve", str(LOG), "--port=-1"], "--port must be 0 (any free port) to 65535, got -1"),
    (["serve", str(LOG), "--speed", "0", "--port", "0"], "--speed"),
    (["annotate", str(LOG), "--live"], "--realtime"),
    (["live", "http://127.0.0.1:1", "--camera", CAMERA, "--port", "0"], "http://127.0.0.1:1"),
    (["live", "ws://127.0.0.1:1", "--camera", CAMERA, "--port", "0", "--connect-timeout", "0.5"],
     "ws://127.0.0.1:1"),
    (["live", "ws://127.0.0.1:99999", "--camera", CAMERA, "--port", "0"], "not a valid URL"),
    (["live", "ws://[bad", "--camera", CAMERA, "--port", "0"], "not a valid URL"),
    (["live", "ws://:80", "--camera", CAMERA, "--port", "0"], "names no host"),
])
def test_bad_input_is_one_line_and_exit_2(args: list[str], named: str) -> None:
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert named in result.output.strip().splitlines()[-1]


@pytest.mark.parametrize("args", [["serve", str(LOG), "--port", "0"],
                                  ["live", "ws://127.0.0.1:1", "--camera", CAMERA]])
def test_without_the_live_extra_a_live_command_names_it(
    args: list[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove now fails
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 2
    assert "topolog[live]" in result.output.strip().splitlines()[-1]


def test_without_the_live_extra_annotate_still_works(tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("foxglove", "websockets", "websockets.sync", "websockets.sync.client"):
        monkeypatch.setitem(sys.modules, name, None)
    out = tmp_path / "out.mcap"
    result = CliRunner().invoke(app, ["annotate", str(FIXTURES / "office_rgbd.mcap"), "--method",
                                      "gist", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert out.is_file()


def test_live_against_a_server_without_the_camera_names_the_topic() -> None:
    from topolog.live import LiveServer

    with LiveServer("127.0.0.1", 0) as robot:
        robot.add_channel("/other", message_encoding="json", schema_name="X",
                          schema_encoding="jsonschema", schema=b"{}")
        url = robot.url
        result = CliRunner().invoke(app, ["live", url, "--camera", "/no/camera", "--port", "0",
                                          "--connect-timeout", "1"])
    assert result.exit_code == 2, result.output
    last = result.output.strip().splitlines()[-1]
    assert "/no/camera" in last and url in last


def test_annotate_realtime_live_writes_the_causal_file_and_reports(
    tmp_path: Path, causal_file: Path
) -> None:
    out = tmp_path / "live.mcap"
    done = run("annotate", str(LOG), "--method", "gist", "--realtime", "--speed", "1000",
               "--live", "--port", "0", "-o", str(out))
    assert done.returncode == 0, done.stderr
    assert "serving on ws://127.0.0.1:" in done.stderr
    assert "live: 210 frames, 0 skipped by policy" in done.stdout
    assert file_messages(out, PLACE) == file_messages(causal_file, PLACE)


@pytest.mark.parametrize("linger", ["1e30", "-1", "nan"])
def test_a_linger_time_sleep_cannot_take_is_refused(linger: str) -> None:
    result = CliRunner().invoke(app, ["serve", str(LOG), "--port", "0", "--linger", linger])
    assert result.exit_code == 2 and "--linger must be between 0 and" in result.output
