"""simulate(): the three formats read back through open_recording, truth agrees, files are valid."""

from __future__ import annotations

import importlib
import importlib.util
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from topolog.cli import app
from topolog.evaluation.truth import read_truth_csv, truth_from_labels
from topolog.recording import open_recording
from topolog.sim import CameraSpec, Nuisances, Renderer, SimConfig, get_world, make_trajectory
from topolog.sim import simulate as run

SMALL = dict(frames=12, rate=5.0, width=64, height=32, seed=7)


def _labels(path: Path) -> tuple[list[int], list[str]]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    times, labels = [], []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, msg, ros in reader.iter_decoded_messages(topics=["/ground_truth/place"]):
            times.append(msg.log_time)
            labels.append(ros.data)
    return times, labels


def test_raw_mcap_reads_back_as_the_rendered_frames(tmp_path: Path) -> None:
    cfg = SimConfig(**SMALL)
    result = run(tmp_path / "a.mcap", cfg)
    assert result.frames == 12 and result.images_written == 12
    world = get_world("office")
    traj = make_trajectory(world, frames=12, rate=5.0, seed=7)
    renderer = Renderer(world, CameraSpec.panoramic(64, 32), seed=7)
    with open_recording(tmp_path / "a.mcap") as rec:
        image_streams = [s for s in rec.streams() if not s.is_depth]
        assert [s.topic for s in image_streams] == ["/camera/image"]
        assert image_streams[0].depth_topic == "/camera/depth"
        frames = list(rec.frames("/camera/image"))
    assert [f.log_time for f in frames] == [int(t) for t in traj.log_times]
    for f, k in zip(frames, range(12), strict=True):
        assert f.stamp == f.log_time
        image, depth = renderer.render(float(traj.x[k]), float(traj.y[k]), float(traj.yaw[k]))
        assert np.array_equal(f.image, image)
        assert f.depth is not None and depth is not None
        assert np.allclose(f.depth, depth, atol=0.006)  # stored in 1 cm steps
        assert f.camera is not None and f.camera.distortion_model == "equirectangular"


def test_truth_csv_and_channel_agree(tmp_path: Path) -> None:
    result = run(tmp_path / "t.mcap", SimConfig(frames=60, rate=2.0, width=32, height=16, seed=1))
    times, labels = _labels(result.path)
    assert len(labels) == 60
    assert any(label.startswith("transition:") for label in labels)
    assert read_truth_csv(result.truth_csv).segments == truth_from_labels(times, labels).segments


def test_nuisances_are_counted_and_corrupt_frames_are_skipped(tmp_path: Path) -> None:
    cfg = SimConfig(
        **{**SMALL, "frames": 40}, compressed=True, nuisances=Nuisances.from_names("all")
    )
    result = run(tmp_path / "n.mcap", cfg)
    assert (result.corrupt, result.dropped) == (3, 3)
    assert result.images_written == 37
    with open_recording(result.path) as rec:
        frames = list(rec.frames("/camera/image/compressed"))
    assert len(frames) == 37 - 3
    assert result.nuisance_csv is not None
    kinds = [line.split(",")[1] for line in result.nuisance_csv.read_text().splitlines()[1:]]
    assert kinds.count("corrupt") == 3 and kinds.count("dropped") == 3 and "dark" in kinds


@pytest.mark.parametrize(("fmt", "name"), [("bag", "b.bag"), ("rosbag2", "r2")])
def test_bag_formats_hold_the_same_frames_as_mcap(tmp_path: Path, fmt: str, name: str) -> None:
    ref = run(tmp_path / "ref.mcap", SimConfig(**SMALL, compressed=True))
    other = run(tmp_path / name, SimConfig(**SMALL, compressed=True, format=fmt))
    with open_recording(ref.path) as a, open_recording(other.path) as b:
        fa = list(a.frames("/camera/image/compressed"))
        fb = list(b.frames("/camera/image/compressed"))
    assert len(fa) == len(fb) == 12
    for x, y in zip(fa, fb, strict=True):
        assert x.log_time == y.log_time
        assert np.array_equal(x.image, y.image)
        assert np.array_equal(x.depth, y.depth)
    assert ref.truth_csv.read_text() == other.truth_csv.read_text()


def test_same_seed_byte_identical_other_seed_different(tmp_path: Path) -> None:
    for sub in "abc":
        (tmp_path / sub).mkdir()
    # Same file name in three folders: the name is recorded in the metadata (truth CSV beside it).
    a = run(tmp_path / "a/x.mcap", SimConfig(**SMALL, compressed=True))
    b = run(tmp_path / "b/x.mcap", SimConfig(**SMALL, compressed=True))
    c = run(tmp_path / "c/x.mcap", SimConfig(**{**SMALL, "seed": 8}, compressed=True))
    assert a.path.read_bytes() == b.path.read_bytes()
    assert a.path.read_bytes() != c.path.read_bytes()
    if importlib.util.find_spec("av") is not None:  # the video encoder runs in one thread
        v1 = run(tmp_path / "a/v.mcap", SimConfig(**SMALL, video="h264"))
        v2 = run(tmp_path / "b/v.mcap", SimConfig(**SMALL, video="h264"))
        assert v1.path.read_bytes() == v2.path.read_bytes()


def test_rgbd_camera_info_is_kinect_like(tmp_path: Path) -> None:
    result = run(tmp_path / "k.mcap", SimConfig(frames=3, camera_model="rgbd", seed=1, depth=False))
    with open_recording(result.path) as rec:
        frame = next(iter(rec.frames("/camera/image")))
    assert frame.image.shape == (480, 640, 3) and frame.depth is None
    assert frame.camera is not None and frame.camera.K is not None
    assert frame.camera.K[0, 0] == 525.0 and frame.camera.K[1, 1] == 525.0


@pytest.mark.foxglove_reader
def test_written_mcaps_pass_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    paths = [
        run(tmp_path / "p.mcap", SimConfig(**SMALL, compressed=True)).path,
        run(
            tmp_path / "d.mcap",
            SimConfig(**SMALL, camera_model="rgbd", nuisances=Nuisances.from_names("all")),
        ).path,
        run(tmp_path / "r2", SimConfig(**SMALL, format="rosbag2", storage="mcap")).path / "r2.mcap",
    ]
    if importlib.util.find_spec("av") is not None:
        paths.append(run(tmp_path / "v.mcap", SimConfig(**SMALL, video="h264")).path)
    for path in paths:
        foxglove_reader(path)


def test_cli_sim_writes_and_refuses_bad_input(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "cli.mcap"
    ok = runner.invoke(app, ["sim", str(out), "--frames", "5", "--size", "64x32", "--compressed"])
    assert ok.exit_code == 0, ok.output
    assert out.exists() and (tmp_path / "cli.truth.csv").exists()
    again = runner.invoke(app, ["sim", str(out), "--frames", "5"])
    assert again.exit_code == 2 and "already exists" in again.output
    # a truth file of that name, with no log beside it, may be hand-written: it is kept
    hand = tmp_path / "real.truth.csv"
    hand.write_text("start_frame,end_frame,label,kind\n0,10,lab,place\n")
    kept = runner.invoke(app, ["sim", str(tmp_path / "real.mcap"), "--frames", "5"])
    assert kept.exit_code == 2 and "real.truth.csv: already exists" in kept.output
    assert not (tmp_path / "real.mcap").exists() and "0,10,lab" in hand.read_text()
    bad = runner.invoke(app, ["sim", str(tmp_path / "x.mcap"), "--camera-model", "fisheye"])
    assert bad.exit_code == 2
    assert "Traceback" not in bad.output
    assert len([line for line in bad.output.splitlines() if line.strip()]) == 1


def test_a_video_camera_tour_gives_the_places_of_its_jpeg_tour(tmp_path: Path) -> None:
    """``--video h264``: the same frames, as a robot's compressed-video transport sends them."""
    from topolog.pipeline import run_stream

    pytest.importorskip("av", reason="PyAV (the 'video' extra) is not installed")
    tour = dict(frames=500, rate=4.0, width=256, height=128, seed=3,
                nuisances=Nuisances.from_names("corrupt"))
    video = run(tmp_path / "v.mcap", SimConfig(**tour, video="h264"))  # type: ignore[arg-type]
    jpeg = run(tmp_path / "j.mcap", SimConfig(**tour, compressed=True))  # type: ignore[arg-type]
    assert video.corrupt == jpeg.corrupt == 3
    found = []
    for path, topic in ((video.path, "/camera/video"), (jpeg.path, "/camera/image/compressed")):
        with open_recording(path) as rec:
            info = next(s for s in rec.streams() if s.topic == topic)
            assert info.depth_topic == "/camera/depth"
            result = run_stream(rec, info, methods=["place"])
            # the junk packets; the frames after one decode with the decoder's concealment
            assert rec.stats.frames_skipped == 3
        found.append([c.index for c in result.methods["place"].change_points])
    assert len(found[1]) >= 2, found
    assert len(found[0]) == len(found[1])
    # within 1 s: around the first change the median shift is a plateau, 1.36-1.39 from frame 74
    # to 81 on either tour, and the video's small differences move its maximum by 4 frames
    assert all(abs(a - b) <= 4 for a, b in zip(*found, strict=True)), found


@pytest.mark.parametrize(("fmt", "name"), [("bag", "v.bag"), ("rosbag2", "v2")])
def test_a_video_camera_in_a_bag_decodes(tmp_path: Path, fmt: str, name: str) -> None:
    pytest.importorskip("av", reason="PyAV (the 'video' extra) is not installed")
    result = run(tmp_path / name, SimConfig(**{**SMALL, "frames": 30}, video="h264", format=fmt))
    with open_recording(result.path) as rec:
        frames = list(rec.frames("/camera/video"))
    assert [f.index for f in frames] == list(range(30))
    assert frames[0].image.shape == (32, 64, 3) and frames[0].depth is not None


def test_a_video_camera_is_one_way_to_write_the_camera(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["sim", str(tmp_path / "x.mcap"), "--video", "h264",
                                      "--compressed", "--frames", "3"])
    assert result.exit_code == 2 and "choose one" in result.output
    result = CliRunner().invoke(app, ["sim", str(tmp_path / "x.mcap"), "--video", "mjpeg",
                                      "--frames", "3"])
    assert result.exit_code == 2 and "h264, h265" in result.output
    result = CliRunner().invoke(app, ["sim", str(tmp_path / "x.mcap"), "--video", "h264",
                                      "--size", "255x128", "--frames", "3"])
    assert result.exit_code == 2 and "even width and height" in result.output, result.output
    assert not (tmp_path / "x.mcap").exists()


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_a_run_that_fails_midway_leaves_nothing_behind(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fmt: str
) -> None:
    # a log cut short was left under the final name, taken for a whole one; the next run
    # refused its name
    module = importlib.import_module("topolog.sim.simulate")  # (topolog.sim.simulate: the function)

    real = module._write_frames
    seen: list[int] = []

    def interrupted(writer, *args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(1)
        real(writer, *args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(module, "_write_frames", interrupted)
    out = tmp_path / ("run.mcap" if fmt == "mcap" else "run")
    with pytest.raises(KeyboardInterrupt):
        run(out, SimConfig(frames=6, format=fmt))
    assert seen and list(tmp_path.iterdir()) == []
    monkeypatch.setattr(module, "_write_frames", real)
    assert run(out, SimConfig(frames=6, format=fmt)).frames == 6  # the name is free again


@pytest.mark.parametrize("fmt", ["mcap", "bag"])
def test_a_sim_killed_midway_leaves_no_log_under_its_name_and_the_rerun_cleans_up(
    tmp_path: Path, fmt: str
) -> None:
    # SIGKILL (a CI timeout) left a log cut short under the final name, which the rerun refused
    import os
    import signal
    import sys
    import time

    out = tmp_path / f"run.{fmt}"
    proc = subprocess.Popen([sys.executable, "-m", "topolog.cli", "sim", str(out), "--frames",
                             "20000", "--format", fmt], stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not any(p.name.startswith(f".{out.name}.topolog-") and p.stat().st_size > 0
                  for p in tmp_path.iterdir()):
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not out.exists() and not out.with_suffix(".truth.csv").exists()
    result = CliRunner().invoke(app, ["sim", str(out), "--frames", "20", "--format", fmt])
    assert result.exit_code == 0, result.output
    assert out.is_file() and [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
