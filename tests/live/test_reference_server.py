"""``topolog live`` against the protocol's reference server, not a foxglove-sdk one.

Every other live test's robot is a foxglove-sdk server, the library topolog's own server is built
on. Here the robot is ``@foxglove/ws-protocol``'s ``FoxgloveServer`` (the TypeScript reference
implementation, which speaks the spec's subprotocol ``foxglove.websocket.v1`` as foxglove_bridge
before 3.x does), run by ``tools/wsserver/serve.mjs`` under Node.js. Its npm packages are installed
on first use into ``$TOPOLOG_WSSERVER_CACHE`` (default ``/tmp/topolog-wsserver``); the test skips,
saying why, where node or npm is missing or the install fails.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("websockets", reason="websockets (the 'live' extra) is not installed")

from tests.live.cli import TIMEOUT_S, file_messages, running  # noqa: E402
from tests.live.robot import read_messages  # noqa: E402
from tests.paths import FIXTURES, ROOT  # noqa: E402
from topolog.channels.messages import topic_for  # noqa: E402

TOOL = ROOT / "tools" / "wsserver"
LOG = FIXTURES / "office_pano.mcap"
CAMERA = "/camera/image/compressed"
TOPICS = (CAMERA, "/camera/camera_info")


def _installed() -> Path:
    """Return a copy of the tool with its npm packages (a cache folder, installed once per lock)."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node and npm are needed to run the reference server (apt-get install nodejs "
                    "npm)")
    cache = Path(os.environ.get("TOPOLOG_WSSERVER_CACHE", "/tmp/topolog-wsserver"))
    manifest = [TOOL / "package.json", TOOL / "package-lock.json"]
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in manifest)).hexdigest()
    stamp = cache / ".installed"
    if not (stamp.is_file() and stamp.read_text().strip() == digest):
        cache.mkdir(parents=True, exist_ok=True)
        for p in manifest:
            shutil.copy2(p, cache / p.name)
        done = subprocess.run([npm, "ci", "--no-audit", "--no-fund", "--loglevel=error"],
                              cwd=cache, capture_output=True, text=True, timeout=300, check=False)
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["?"]
            pytest.skip(f"npm ci of tools/wsserver failed in {cache}: {tail[0]}")
        stamp.write_text(digest + "\n")
    shutil.copy2(TOOL / "serve.mjs", cache / "serve.mjs")
    return cache


def _recorded(path: Path, out: Path) -> tuple[int, int]:
    """Write the camera's messages (and their channels) as the tool's JSONL.

    Returns ``(images, messages)``.
    """
    messages = read_messages(path, TOPICS)
    lines, advertised = [], set()
    for topic, log_time, data, schema, channel in messages:
        if topic not in advertised:
            advertised.add(topic)
            lines.append({"kind": "channel", "topic": topic,
                          "encoding": channel.message_encoding,  # type: ignore[attr-defined]
                          "schemaName": schema.name,  # type: ignore[attr-defined]
                          "schema": schema.data.decode(),  # type: ignore[attr-defined]
                          "schemaEncoding": schema.encoding})  # type: ignore[attr-defined]
        lines.append({"kind": "message", "topic": topic, "logTime": str(log_time),
                      "data": base64.b64encode(data).decode()})
    out.write_text("".join(json.dumps(line) + "\n" for line in lines))
    return sum(1 for m in messages if m[0] == CAMERA), len(messages)


def test_live_annotates_a_robot_served_by_the_reference_server(
    tmp_path: Path, causal_file: Path
) -> None:
    tool = _installed()
    feed = tmp_path / "feed.jsonl"
    images, total = _recorded(LOG, feed)
    server = subprocess.Popen(["node", str(tool / "serve.mjs"), str(feed), "1000"],
                              cwd=tool, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None
        first = server.stdout.readline().split()
        assert first[:1] == ["listening"], (first, server.stderr.read() if server.stderr else "")
        url = f"ws://127.0.0.1:{first[1]}"
        record = tmp_path / "live.mcap"
        with running("live", url, "--camera", CAMERA, "--method", "gist", "--port", "0",
                     "--idle", "2", "--record", str(record)) as proc:
            code, out, err = proc.finish()
    finally:
        server.kill()
        said, _ = server.communicate(timeout=TIMEOUT_S)  # never blocks on a server still up
    assert f"published {total}" in said.splitlines(), said
    assert code == 0, err
    assert f"{images} frames, 0 skipped by policy" in out and "source lost 0" in out
    assert "foxglove.websocket.v1" in err  # the spec's subprotocol was the one negotiated
    place = topic_for(CAMERA, "place")
    assert file_messages(record, place) == file_messages(causal_file, place)
