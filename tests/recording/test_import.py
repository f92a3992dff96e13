"""``topolog import``: a folder of frames becomes a valid MCAP that reads back exactly."""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from tests.recording.helpers import shared
from topolog.cli import app
from topolog.errors import OutputError, ParameterError, RecordingError
from topolog.recording import open_recording
from topolog.recording.importer import ImportResult, import_folder, read_intrinsics

RNG = np.random.default_rng(3)
K_TEXT = "525.0 0 319.5\n0 525.0 239.5\n0 0 1\n"


def _folder(tmp_path: Path, n: int = 6) -> tuple[Path, list[np.ndarray], list[np.ndarray]]:
    folder = tmp_path / "frames"
    folder.mkdir()
    colours, depths = [], []
    for i in range(n):
        rgb = RNG.integers(0, 256, (20, 28, 3), dtype=np.uint8)
        depth = RNG.integers(1, 5000, (20, 28)).astype(np.uint16)
        depth[0, 0] = 65535
        # numbers out of lexical order: 10 must come after 9, not after 1
        num = [1, 2, 9, 10, 11, 100][i]
        cv2.imwrite(str(folder / f"img_{num}.png"), rgb[:, :, ::-1])
        cv2.imwrite(str(folder / f"depth_{num}.png"), depth)
        colours.append(rgb)
        depths.append(depth)
    (folder / "notes.txt").write_text("not a frame")
    return folder, colours, depths


def _imported(
    tmp_path: Path, compressed: bool
) -> tuple[Path, ImportResult, list[np.ndarray], list[np.ndarray]]:
    """Import the test folder with depth and intrinsics: (log, result, colours, depths)."""
    folder, colours, depths = _folder(tmp_path)
    (tmp_path / "k.txt").write_text(K_TEXT)
    out = tmp_path / "out.mcap"
    result = import_folder(folder, out, rate_hz=5.0, depth_glob="depth_*.png",
                           intrinsics=tmp_path / "k.txt", compressed=compressed)
    return out, result, colours, depths


@pytest.mark.parametrize("compressed", [False, True])
def test_folder_import_round_trips(tmp_path: Path, compressed: bool) -> None:
    out, result, colours, depths = _imported(tmp_path, compressed)
    assert (result.frames, result.depth_frames, result.skipped) == (6, 6, 0)
    with open_recording(out) as rec:
        (stream,) = [s for s in rec.streams() if not s.is_depth]
        assert stream.rate_hz == pytest.approx(5.0)
        assert stream.depth_topic == "/camera/depth/image"
        frames = list(rec.frames(stream.topic))
    assert [f.log_time for f in frames] == [i * 200_000_000 for i in range(6)]
    for f, rgb, depth in zip(frames, colours, depths, strict=True):
        np.testing.assert_array_equal(f.image, rgb)  # PNG: lossless either way
        assert f.depth is not None and np.isnan(f.depth[0, 0])  # 65535 = invalid
        np.testing.assert_allclose(f.depth[1:], depth[1:] * np.float32(0.001), rtol=1e-6)
        assert f.camera is not None and f.camera.K[0, 0] == 525.0
        assert (f.camera.width, f.camera.height) == (28, 20)


@pytest.mark.foxglove_reader
@pytest.mark.parametrize("compressed", [False, True])
def test_folder_import_passes_the_foxglove_reader(
    tmp_path: Path, compressed: bool,
    foxglove_reader: Callable[..., subprocess.CompletedProcess[str]],
) -> None:
    foxglove_reader(_imported(tmp_path, compressed)[0])


def test_intrinsics_formats(tmp_path: Path) -> None:
    (tmp_path / "k.json").write_text(json.dumps({"fx": 1.5, "fy": 2.5, "cx": 3.0, "cy": 4.0}))
    (tmp_path / "k.yaml").write_text("fx: 1.5\nfy: 2.5\ncx: 3.0\ncy: 4.0\nwidth: 640\n")
    (tmp_path / "k.txt").write_text("1.5 0 3\n0 2.5 4\n0 0 1\n")
    ks = [read_intrinsics(tmp_path / n) for n in ("k.json", "k.yaml", "k.txt")]
    for k in ks:
        np.testing.assert_array_equal(k.K, [[1.5, 0, 3], [0, 2.5, 4], [0, 0, 1]])
    assert ks[1].width == 640
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    with pytest.raises(ParameterError, match="3x3"):
        read_intrinsics(tmp_path / "bad.txt")


def test_bad_folders_fail_cleanly(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="not a folder"):
        import_folder(tmp_path / "missing", tmp_path / "o.mcap", rate_hz=1)
    (tmp_path / "empty").mkdir()
    with pytest.raises(RecordingError, match="no PNG or JPEG"):
        import_folder(tmp_path / "empty", tmp_path / "o.mcap", rate_hz=1)
    with pytest.raises(ParameterError, match="rate"):
        import_folder(tmp_path / "empty", tmp_path / "o.mcap", rate_hz=0)
    folder, _, _ = _folder(tmp_path)
    # a rate so low that the last frame's stamp would pass int32 seconds (a struct.error before)
    with pytest.raises(ParameterError, match="2\\^31 s"):
        import_folder(folder, tmp_path / "o.mcap", rate_hz=1e-30)
    (folder / "img_5.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    result = import_folder(folder, tmp_path / "o.mcap", rate_hz=1, depth_glob="depth_*.png")
    assert result.skipped == 1 and result.frames == 6
    assert not list(tmp_path.glob("*.tmp"))


def test_cli_import_then_info(tmp_path: Path) -> None:
    folder, _, _ = _folder(tmp_path)
    out = tmp_path / "cli.mcap"
    runner = CliRunner()
    result = runner.invoke(app, ["import", str(folder), str(out), "--rate", "10", "--depth",
                                 "depth_*.png", "--compressed"])
    assert result.exit_code == 0, result.output
    assert "6 frames" in result.output
    info = runner.invoke(app, ["info", str(out), "--json"])
    assert info.exit_code == 0
    report = json.loads(info.output)
    assert report["format"] == "mcap"
    rows = {r["topic"]: r for r in report["streams"]}
    assert rows["/camera/image/compressed"]["depth_topic"] == "/camera/depth/image"
    assert rows["/camera/image/compressed"]["message_count"] == 6
    bad = runner.invoke(app, ["import", str(tmp_path / "nope"), str(out), "--rate", "10"])
    assert bad.exit_code == 2 and "not a folder" in bad.output


def test_info_on_a_log_without_images(tmp_path: Path) -> None:
    bag = FIXTURES / "real/rosbagjs/example-bz2.bag"
    result = CliRunner().invoke(app, ["info", str(bag)])
    assert result.exit_code == 0
    assert "no image or depth streams" in result.output


def test_seven_scenes_folder(tmp_path: Path) -> None:
    data = shared("7scenes-redkitchen-every4th")
    out = tmp_path / "7s.mcap"
    result = import_folder(data / "frames", out, rate_hz=7.5, image_glob="frame-00000*.color.jpg",
                           depth_glob="frame-00000*.depth.png",
                           intrinsics=data / "camera-intrinsics.txt", compressed=True)
    assert result.frames == result.depth_frames == 3  # frames 0, 4 and 8
    with open_recording(out) as rec:
        frames = list(rec.frames("/camera/image/compressed"))
    assert frames[0].image.shape == (480, 640, 3)
    assert frames[0].camera is not None and frames[0].camera.K[0, 0] == 585.0
    assert frames[0].depth is not None and 0.3 < np.nanmedian(frames[0].depth) < 4.0


def test_an_existing_output_is_never_overwritten_without_force(tmp_path: Path) -> None:
    folder, _, _ = _folder(tmp_path, n=2)
    out = tmp_path / "precious.mcap"
    out.write_bytes(b"a recording somebody needs")
    result = CliRunner().invoke(app, ["import", str(folder), str(out), "--rate", "5"])
    assert result.exit_code == 2 and "--force" in result.output
    assert out.read_bytes() == b"a recording somebody needs"
    result = CliRunner().invoke(app, ["import", str(folder), str(out), "--rate", "5", "--force"])
    assert result.exit_code == 0, result.output
    with open_recording(out) as rec:
        assert [s.message_count for s in rec.streams()] == [2]


def test_depth_maps_are_not_taken_for_colour_frames(tmp_path: Path) -> None:
    # Without --images and --depth, the 16-bit depth PNGs beside the colour frames are left out
    # (and reported), not imported as dark colour frames.
    folder, colours, _ = _folder(tmp_path, n=3)
    result = import_folder(folder, tmp_path / "out.mcap", rate_hz=5.0)
    assert (result.frames, result.depth_frames) == (3, 0)
    with open_recording(tmp_path / "out.mcap") as rec:
        frames = list(rec.frames("/camera/image"))
    for f, rgb in zip(frames, colours, strict=True):
        np.testing.assert_array_equal(f.image, rgb)


@pytest.mark.parametrize("given", ["intrinsics", "times"])
def test_import_never_writes_over_a_file_it_reads_even_with_force(tmp_path: Path,
                                                                  given: str) -> None:
    folder, _, _ = _folder(tmp_path)
    read = folder / ("k.txt" if given == "intrinsics" else "times.txt")
    read.write_text(K_TEXT if given == "intrinsics" else "\n".join(str(i) for i in range(12)))
    before = read.read_bytes()
    source = {"intrinsics": read} if given == "intrinsics" else {"times": read}
    with pytest.raises(OutputError, match="is what this command reads"):
        import_folder(folder, read, rate_hz=None if given == "times" else 5.0,
                      image_glob="img_*.png", force=True, **source)  # type: ignore[arg-type]
    assert read.read_bytes() == before


@pytest.mark.parametrize("compressed", [False, True])
def test_an_empty_image_file_is_skipped_and_counted(tmp_path: Path, compressed: bool) -> None:
    folder, _, _ = _folder(tmp_path)
    (folder / "img_50.png").write_bytes(b"")
    result = import_folder(folder, tmp_path / "o.mcap", rate_hz=5.0, image_glob="img_*.png",
                           compressed=compressed)
    assert (result.frames, result.skipped) == (6, 1)


@pytest.mark.parametrize("side", [1, 4, 7, 8])
def test_tiny_images_import_compressed_as_raw(tmp_path: Path, side: int) -> None:
    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"f{i}.png"), RNG.integers(0, 256, (side, side, 3), np.uint8))
    counts = [import_folder(folder, tmp_path / f"{c}.mcap", rate_hz=5.0, compressed=c).frames
              for c in (False, True)]
    assert counts == [3, 3]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('{"fx": "nan", "fy": 1, "cx": 1, "cy": 1}', "finite numbers"),
        ('{"fx": true, "fy": 1, "cx": 1, "cy": 1}', "finite numbers"),
        ('{"fx": 0, "fy": 1, "cx": 1, "cy": 1}', "focal lengths must be > 0"),
        ('{"fx": 1, "fy": 1, "cx": 1}', r"missing: cy"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "width": -5}', "whole number of pixels"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "width": 1e20}', "whole number of pixels"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "height": 64.7}', "whole number of pixels"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "D": "12"}', "D must be a list"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "D": [0.1, null]}', "D must be a list"),
        ('{"fx": 1, "fy": 1, "cx": 1, "cy": 1, "distortion_model": 3}', "distortion_model"),
        ("500 0 1\n0 nan 1\n0 0 1\n", "9 finite numbers"),
        ("0 0 0\n0 0 0\n0 0 0\n", "focal lengths must be > 0"),
        (b"\x89PNG\r\n\x1a\n\xff\xfe", "not a text file"),
    ],
)
def test_intrinsics_that_would_put_nonsense_in_camera_info_are_refused(
    tmp_path: Path, text: str | bytes, problem: str
) -> None:
    path = tmp_path / "k.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(ParameterError, match=problem):
        read_intrinsics(path)


def test_intrinsics_accept_a_bom_numeric_strings_and_whole_floats(tmp_path: Path) -> None:
    path = tmp_path / "k.json"
    path.write_bytes(b"\xef\xbb\xbf" + json.dumps(
        {"fx": "500", "fy": 500, "cx": 1, "cy": 2, "width": 640.0, "D": []}).encode())
    k = read_intrinsics(path)
    assert (k.K[0, 0], k.width, k.D) == (500.0, 640, (0.0,) * 5)
