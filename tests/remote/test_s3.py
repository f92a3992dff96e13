"""Logs in object storage (issue 15 items 3 and 4), against a local S3 server through real s3fs.

info and annotate read a log by range requests through its MCAP index; annotations go to a sidecar
(beside the object, or under ``--output-dir``), never in place; batch lists a prefix, reports a
corrupt object and carries on, a rerun after an interrupted batch skips the logs it finished, and a
Ray batch (workers in their own processes) writes the same objects as the local engine.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tests.output.test_sidecar import one_line, topolog_messages
from tests.paths import ROOT
from tests.remote.conftest import S3
from tests.remote.logs import CAMERA, two_camera_log
from topolog.batch import run_batch
from topolog.cli import app
from topolog.pipeline import RunSpec

runner = CliRunner()


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return two_camera_log(tmp_path_factory.mktemp("logs") / "run.mcap", frames=80, repeat=8)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Write a smaller log for the batch tests (each log costs its worker a second or two)."""
    return two_camera_log(tmp_path_factory.mktemp("logs") / "small.mcap", frames=24, repeat=2)


def upload(s3: S3, local: Path, key: str) -> str:
    s3.fs.put_file(str(local), f"{s3.bucket}/{key}")
    return s3.url(key)


def test_info_reads_a_remote_log_from_its_end(s3: S3, log: Path) -> None:
    url = upload(s3, log, "fleet/run.mcap")
    result = runner.invoke(app, ["info", url, "--json"])
    assert result.exit_code == 0, result.output
    shown = json.loads(result.output[result.output.index("{"):])
    assert [s["topic"] for s in shown["streams"] if not s["is_depth"]] == [
        CAMERA, "/camera2/image/compressed"]
    assert shown["remote"]["size"] == log.stat().st_size
    assert 0 < shown["remote"]["bytes_fetched"] < 0.5 * log.stat().st_size


def test_annotate_a_remote_log_into_its_sidecar(s3: S3, log: Path, tmp_path: Path) -> None:
    url = upload(s3, log, "fleet/run.mcap")
    before = s3.fs.cat_file(f"{s3.bucket}/fleet/run.mcap")
    result = runner.invoke(app, ["annotate", url, "--sidecar", "--camera", CAMERA, "--json",
                                 "--no-progress"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.output[result.output.index("{"):])
    assert summary["output"] == url + ".topolog.mcap" and summary["sidecar"]
    # one of two streams, read through the index: about half the object, never all of it
    fetched, size = summary["remote"]["bytes_fetched"], summary["remote"]["size"]
    assert size == log.stat().st_size and fetched < 0.6 * size
    assert s3.fs.cat_file(f"{s3.bucket}/fleet/run.mcap") == before
    assert sorted(s3.fs.ls(f"{s3.bucket}/fleet", refresh=True)) == [
        f"{s3.bucket}/fleet/run.mcap", f"{s3.bucket}/fleet/run.mcap.topolog.mcap"]
    # the same messages as the sidecar of a local copy, byte for byte
    local = tmp_path / "run.mcap"
    local.write_bytes(before)
    done = runner.invoke(app, ["annotate", str(local), "--sidecar", "--camera", CAMERA,
                               "--no-progress"])
    assert done.exit_code == 0, done.output
    fetched_sidecar = tmp_path / "fetched.mcap"
    s3.fs.get_file(f"{s3.bucket}/fleet/run.mcap.topolog.mcap", str(fetched_sidecar))
    assert topolog_messages(fetched_sidecar) == topolog_messages(
        tmp_path / "run.mcap.topolog.mcap")
    assert topolog_messages(fetched_sidecar)


def test_a_remote_log_is_never_annotated_in_place(s3: S3, log: Path) -> None:
    url = upload(s3, log, "run.mcap")
    for args in (["annotate", url, "--no-progress"], ["batch", url, "--no-progress"]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2
        line = one_line(result.output)
        assert url in line and "--sidecar" in line
    assert s3.fs.ls(s3.bucket, refresh=True) == [f"{s3.bucket}/run.mcap"]


@pytest.mark.parametrize("url, problem", [
    ("s3://no-such-bucket-topolog/run.mcap", "no such bucket"),
    ("s3://{bucket}/missing.mcap", "no such object"),
    ("nosuchscheme://host/run.mcap", "unknown URL scheme"),
])
def test_bad_urls_are_one_line_errors(s3: S3, url: str, problem: str) -> None:
    url = url.format(bucket=s3.bucket)
    for args in (["info", url], ["annotate", url, "--sidecar", "--no-progress"]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, result.output
        line = one_line(result.output)
        assert url in line and problem in line
    assert s3.fs.ls(s3.bucket, refresh=True) == []


def test_a_server_that_does_not_answer_is_said_so() -> None:
    # (fsspec's HTTP filesystem raises FileNotFoundError for a refused connection: the line
    # said "no such object")
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]  # closed once the block ends: nothing listens there
    url = f"http://127.0.0.1:{port}/run.mcap"
    result = runner.invoke(app, ["info", url])
    assert result.exit_code == 2, result.output
    line = one_line(result.output)
    assert url in line and "cannot reach the server" in line and "no such object" not in line


def test_no_credentials_is_a_one_line_error(s3: S3, log: Path, tmp_path: Path) -> None:
    url = upload(s3, log, "run.mcap")
    env = {k: v for k, v in os.environ.items() if not k.startswith("AWS_")}
    env.update(AWS_ENDPOINT_URL=s3.endpoint, AWS_EC2_METADATA_DISABLED="true",
               AWS_SHARED_CREDENTIALS_FILE=str(tmp_path / "none"),
               AWS_CONFIG_FILE=str(tmp_path / "none"), PYTHONPATH=str(ROOT))
    result = subprocess.run([sys.executable, "-m", "topolog", "info", url], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    line = one_line(result.stderr)
    assert url in line and "no credentials" in line


def test_batch_over_a_prefix_reports_a_corrupt_object_and_does_the_others(
    s3: S3, small: Path, tmp_path: Path,
) -> None:
    for name in ("a.mcap", "b.mcap"):
        upload(s3, small, f"fleet/{name}")
    s3.fs.pipe_file(f"{s3.bucket}/fleet/corrupt.mcap", b"\x89MCAP0\r\n" + b"\x07" * 5000)
    s3.fs.pipe_file(f"{s3.bucket}/fleet/notes.txt", b"not a log")
    result = run_batch([s3.url("fleet/")], RunSpec(method="gist", cameras=(CAMERA,)), jobs=1,
                       sidecar=True, progress=False, summary=tmp_path / "batch.jsonl")
    status = {Path(r.path).name: r.status for r in result.rows}
    assert status == {"a.mcap": "ok", "b.mcap": "ok", "corrupt.mcap": "failed"}
    failed = next(r for r in result.rows if r.status == "failed")
    assert failed.error is not None and failed.error.startswith(s3.url("fleet/corrupt.mcap"))
    assert "\n" not in failed.error
    assert sorted(s3.fs.ls(f"{s3.bucket}/fleet", refresh=True)) == sorted(
        f"{s3.bucket}/fleet/{n}" for n in ("a.mcap", "a.mcap.topolog.mcap", "b.mcap",
                                           "b.mcap.topolog.mcap", "corrupt.mcap", "notes.txt"))


def test_a_batch_rerun_after_an_interruption_skips_the_logs_it_finished(
    s3: S3, small: Path, tmp_path: Path,
) -> None:
    names = ["a.mcap", "b.mcap", "c.mcap"]
    for name in names:
        upload(s3, small, f"fleet/{name}")
    out, summary = s3.url("out/"), tmp_path / "first.jsonl"
    command = [sys.executable, "-m", "topolog", "batch", s3.url("fleet/"), "--output-dir", out,
               "--jobs", "1", "--method", "gist", "--camera", CAMERA, "--no-progress",
               "--summary", str(summary)]
    first = subprocess.Popen(command, env={**os.environ, "PYTHONPATH": str(ROOT)},
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        while first.poll() is None and not (summary.exists() and summary.read_text().strip()):
            time.sleep(0.05)
        first.send_signal(signal.SIGTERM)  # the batch is stopped after its first log
        _, err = first.communicate(timeout=120)
    finally:
        if first.poll() is None:
            first.kill()
    done = [json.loads(line) for line in summary.read_text().splitlines()]
    assert first.returncode == 128 + signal.SIGTERM, err
    assert 1 <= len(done) < len(names) and all(r["status"] == "ok" for r in done)
    rerun = run_batch([s3.url("fleet/")], RunSpec(method="gist", cameras=(CAMERA,)), jobs=1,
                      output_dir=out, progress=False)
    status = {Path(r.path).name: r.status for r in rerun.rows}
    skipped = {n for n, s in status.items() if s == "skipped"}
    # every log the first run reported is skipped (one it finished just before the signal, its
    # row not yet written, is too); the rest is annotated now
    assert {Path(r["path"]).name for r in done} <= skipped
    assert {n for n, s in status.items() if s == "ok"} == set(names) - skipped != set()
    assert sorted(s3.fs.ls(f"{s3.bucket}/out", refresh=True)) == [
        f"{s3.bucket}/out/{n}.topolog.mcap" for n in names]


def test_a_ray_batch_over_a_prefix_writes_what_the_local_engine_writes(
    s3: S3, small: Path, tmp_path: Path,
) -> None:
    # the fleet case: Ray workers (their own processes, started by the batch) read the objects
    # and write the sidecars to object storage, with the endpoint and credentials they inherit
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'topolog[ray]')")
    names = ["a.mcap", "b.mcap"]
    for name in names:
        upload(s3, small, f"fleet/{name}")
    spec = RunSpec(method="gist", cameras=(CAMERA,))
    by_ray = run_batch([s3.url("fleet/")], spec, engine="ray", jobs=2,
                       output_dir=s3.url("ray/"), progress=False)
    assert not ray.is_initialized()  # the local Ray the batch started is shut down
    by_local = run_batch([s3.url("fleet/")], spec, jobs=1, output_dir=s3.url("local/"),
                         progress=False)
    for result in (by_ray, by_local):
        assert {Path(r.path).name: r.status for r in result.rows} == dict.fromkeys(names, "ok")
    for name in names:
        written = s3.fs.cat_file(f"{s3.bucket}/ray/{name}.topolog.mcap")
        assert written == s3.fs.cat_file(f"{s3.bucket}/local/{name}.topolog.mcap")
        (tmp_path / name).write_bytes(written)
        assert topolog_messages(tmp_path / name)[f"/topolog{CAMERA}/place"], name
