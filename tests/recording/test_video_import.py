"""``topolog import clip.mp4 OUT.mcap``: a video's pictures become JPEG frames at their times."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import av
import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.cli import app
from topolog.errors import OutputError
from topolog.recording import open_recording, video_import
from topolog.recording.video_import import import_video

runner = CliRunner()
RTABMAP = FIXTURES / "real" / "rtabmap" / "samples"


def _pictures(n: int) -> list[np.ndarray]:
    """``n`` RGB pictures, 128 x 96: a gradient that slides and a white block that moves."""
    out = []
    for i in range(n):
        img = np.zeros((96, 128, 3), np.uint8)
        img[:, :, 0] = (np.arange(128) * 2 + i * 5) % 256
        img[:, :, 1] = 90
        x = (i * 3) % 100
        img[20:40, x : x + 20] = 255
        out.append(img)
    return out


def _clip(
    path: Path,
    pictures: list[np.ndarray],
    fps: int = 10,
    codec: str = "libx264",
    matrix: list[int] | None = None,
) -> Path:
    """Encode ``pictures`` (128 x 96 RGB); ``matrix``: a display matrix for the container."""
    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        codec_context = stream.codec_context
        codec_context.width, codec_context.height, codec_context.pix_fmt = 128, 96, "yuv420p"
        if matrix is not None:
            if not hasattr(stream, "set_display_matrix"):
                pytest.skip("PyAV < 18 (the newest for Python 3.10 is 17) cannot write a display "
                            "matrix: turned videos are tested on Python >= 3.11")
            stream.set_display_matrix(matrix)
        for picture in pictures:
            for packet in stream.encode(av.VideoFrame.from_ndarray(picture, format="rgb24")):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    return path


def _frames(log: Path) -> tuple[list[int], list[np.ndarray]]:
    with open_recording(log) as recording:
        (info,) = recording.streams()
        frames = list(recording.frames(info.topic, depth=None))
    return [f.log_time for f in frames], [f.image for f in frames]


@pytest.mark.parametrize("suffix", [".mp4", ".mkv"])
def test_every_picture_is_a_frame_at_its_own_time(tmp_path: Path, suffix: str) -> None:
    pictures = _pictures(40)
    clip = _clip(tmp_path / f"clip{suffix}", pictures)
    out = tmp_path / "clip.mcap"
    result = runner.invoke(app, ["import", str(clip), str(out)])
    assert result.exit_code == 0, result.output
    assert "40 frames on /camera/image/compressed" in result.output
    times, images = _frames(out)
    assert times == [i * 100_000_000 for i in range(40)]  # 10 fps from 0 s
    for picture, image in zip(pictures, images, strict=True):
        # decoded, written as JPEG, read back: the same picture up to the two codecs
        assert np.abs(image.astype(int) - picture).mean() < 6


def test_a_rate_replaces_the_videos_times(tmp_path: Path) -> None:
    # a time-lapse: one picture every 2 s, played at 10 fps
    clip = _clip(tmp_path / "lapse.mp4", _pictures(12))
    result = import_video(clip, tmp_path / "lapse.mcap", rate_hz=0.5)
    assert result.frames == 12
    times, _ = _frames(tmp_path / "lapse.mcap")
    assert times == [i * 2_000_000_000 for i in range(12)]


def test_intrinsics_add_a_camera_info_per_picture(tmp_path: Path) -> None:
    (tmp_path / "k.txt").write_text("100.0 0 64\n0 100.0 48\n0 0 1\n")
    out = tmp_path / "clip.mcap"
    result = import_video(_clip(tmp_path / "clip.mp4", _pictures(6)), out,
                          intrinsics=tmp_path / "k.txt")
    assert result.camera_info_topic == "/camera/camera_info"
    with open_recording(out) as recording:
        (info,) = recording.streams()
        assert info.camera_info_topic == "/camera/camera_info"
        frames = list(recording.frames(info.topic, depth=None))
    assert len(frames) == 6
    for frame in frames:
        assert frame.camera is not None and frame.camera.K[0, 0] == 100.0
        assert (frame.camera.width, frame.camera.height) == (128, 96)
    with pytest.raises(OutputError, match="is what this command reads"):  # even with force
        import_video(tmp_path / "clip.mp4", tmp_path / "k.txt", intrinsics=tmp_path / "k.txt",
                     force=True)
    assert (tmp_path / "k.txt").read_text().startswith("100.0")


# Display matrices as MP4's track header holds them (16.16 fixed point, the last 2.30): the one
# a phone held upright writes turns the stored landscape picture a quarter turn clockwise for
# display (ISO/IEC 14496-12's rotation by 90 degrees); its transpose turns it the other way.
ONE = 1 << 16
PORTRAIT = [0, ONE, 0, -ONE, 0, 0, 0, 0, 1 << 30]
PORTRAIT_OTHER_WAY = [0, -ONE, 0, ONE, 0, 0, 0, 0, 1 << 30]
UPSIDE_DOWN = [-ONE, 0, 0, 0, -ONE, 0, 0, 0, 1 << 30]
MIRRORED = [-ONE, 0, 0, 0, ONE, 0, 0, 0, 1 << 30]  # a front camera's left-right mirror


def _block_clip(tmp_path: Path, matrix: list[int]) -> tuple[list[np.ndarray], Path]:
    """Return pictures with a white block at the top left, their clip, and intrinsics."""
    pictures = _pictures(6)
    for picture in pictures:
        picture[:24, :32] = 255
    (tmp_path / "k.txt").write_text("100.0 0 48\n0 100.0 64\n0 0 1\n")
    return pictures, _clip(tmp_path / "clip.mp4", pictures, matrix=matrix)


@pytest.mark.parametrize(
    ("matrix", "turns", "corner"),
    [
        (PORTRAIT, 3, (slice(0, 32), slice(-24, None))),  # clockwise: the top left goes right
        (PORTRAIT_OTHER_WAY, 1, (slice(-32, None), slice(0, 24))),  # to the bottom left
        (UPSIDE_DOWN, 2, (slice(-24, None), slice(-32, None))),  # to the bottom right
    ],
)
def test_a_turned_video_comes_out_as_a_player_shows_it(
    tmp_path: Path, matrix: list[int], turns: int, corner: tuple[slice, slice]
) -> None:
    pictures, clip = _block_clip(tmp_path, matrix)
    out = tmp_path / "clip.mcap"
    import_video(clip, out, intrinsics=tmp_path / "k.txt")
    with open_recording(out) as recording:
        (info,) = recording.streams()
        frames = list(recording.frames(info.topic, depth=None))
    assert len(frames) == 6
    for picture, frame in zip(pictures, frames, strict=True):
        assert frame.image[corner].min() > 200  # the block, where the turn puts it
        expected = np.rot90(picture, turns)  # and every other pixel with it
        assert frame.image.shape == expected.shape
        assert np.abs(frame.image.astype(int) - expected).mean() < 6
        assert frame.camera is not None  # the camera info has the turned size
        assert (frame.camera.width, frame.camera.height) == expected.shape[1::-1]


def test_a_mirroring_matrix_leaves_the_pictures_as_stored(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # PyAV reads a left-right mirror's angle as -180: turning by it would put the picture
    # upside down
    pictures, clip = _block_clip(tmp_path, MIRRORED)
    with caplog.at_level("WARNING", logger="topolog"):
        import_video(clip, tmp_path / "clip.mcap")
    _, images = _frames(tmp_path / "clip.mcap")
    for picture, image in zip(pictures, images, strict=True):
        assert np.abs(image.astype(int) - picture).mean() < 6
    assert sum("mirrors its pictures" in r.getMessage() for r in caplog.records) == 1


def test_the_imported_video_is_annotated_like_any_log(tmp_path: Path) -> None:
    # 20 s of one real corridor view swaying, then 20 s of another: place finds the one change
    views = [cv2.cvtColor(cv2.imread(str(RTABMAP / f"{n}.jpg")), cv2.COLOR_BGR2RGB)
             for n in (30, 5)]

    def sway(view: np.ndarray, s: float) -> np.ndarray:
        x = int(0.1 * view.shape[1] * (1 + np.sin(2 * np.pi * s / 10.0)))
        return cv2.resize(view[:, x : x + int(0.8 * view.shape[1])], (128, 96))

    pictures = [sway(views[i >= 200], i / 10.0) for i in range(400)]
    out = tmp_path / "walk.mcap"
    import_video(_clip(tmp_path / "walk.mp4", pictures), out)
    result = runner.invoke(app, ["annotate", str(out), "--method", "place", "--no-progress",
                                 "--json"])
    assert result.exit_code == 0, result.output
    place = json.loads(result.stdout)["streams"][0]["methods"]["place"]
    assert place["change_points"] == 1 and place["places"] == 2


def _one_error_line(result: object) -> str:
    output: str = result.output  # type: ignore[attr-defined]
    lines = [line for line in output.splitlines() if line.startswith("topolog:")]
    assert len(lines) == 1 and "Traceback" not in output, output
    return lines[0]


@pytest.mark.parametrize(
    ("content", "extra", "says"),
    [
        (b"not a video at all " * 100, [], "not a video file topolog can read"),
        (None, ["--times", "names"], "a video has its own times"),
        (None, ["--depth", "*.png"], "--depth"),
        (None, ["--rate", "0"], "--rate must be a positive frame rate"),
    ],
)
def test_a_bad_video_or_option_is_one_line_exit_2_and_nothing_written(
    tmp_path: Path, content: bytes | None, extra: list[str], says: str
) -> None:
    clip = tmp_path / "clip.mp4"
    if content is None:
        _clip(clip, _pictures(5))
    else:
        clip.write_bytes(content)
    out = tmp_path / "out.mcap"
    result = runner.invoke(app, ["import", str(clip), str(out), *extra])
    assert result.exit_code == 2, result.output
    line = _one_error_line(result)
    assert says in line and ("clip.mp4" in line or "--rate" in line), line
    assert not out.exists() and not list(tmp_path.glob("*.mcap*"))


def test_a_video_cut_short_keeps_the_pictures_before_the_cut(tmp_path: Path) -> None:
    # MKV can be read up to where it breaks off (an MP4 without its index cannot)
    clip = _clip(tmp_path / "clip.mkv", _pictures(40))
    data = clip.read_bytes()
    clip.write_bytes(data[: len(data) * 2 // 3])
    result = import_video(clip, tmp_path / "cut.mcap")
    assert 10 <= result.frames < 40
    times, _ = _frames(tmp_path / "cut.mcap")
    assert times == [i * 100_000_000 for i in range(result.frames)]


@pytest.mark.parametrize("command", ["annotate", "info"])
def test_a_video_given_as_a_log_says_how_to_import_it(tmp_path: Path, command: str) -> None:
    clip = _clip(tmp_path / "clip.mp4", _pictures(5))
    before = clip.read_bytes()
    result = runner.invoke(app, [command, str(clip)])
    assert result.exit_code == 2
    line = _one_error_line(result)
    assert "is a video file, not a log" in line and "topolog import" in line, line
    assert clip.read_bytes() == before and not list(tmp_path.glob("*.mcap"))


def test_pictures_above_the_pixel_cap_are_refused_before_decoding(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(video_import, "MAX_PIXELS", 128 * 96 - 1)
    clip = _clip(tmp_path / "clip.mp4", _pictures(5))
    result = runner.invoke(app, ["import", str(clip), str(tmp_path / "out.mcap")])
    assert result.exit_code == 2
    assert "128x96 are larger than topolog decodes" in _one_error_line(result)
    assert not list(tmp_path.glob("*.mcap*"))


def test_without_pyav_the_error_says_what_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    clip = _clip(tmp_path / "clip.mp4", _pictures(5))
    monkeypatch.setitem(sys.modules, "av", None)  # "import av" raises ImportError
    result = runner.invoke(app, ["import", str(clip), str(tmp_path / "out.mcap")])
    assert result.exit_code == 2
    assert "topolog[video]" in _one_error_line(result)


@pytest.mark.foxglove_reader
def test_an_imported_video_passes_the_foxglove_reader(
    tmp_path: Path, foxglove_reader: Callable[..., subprocess.CompletedProcess[str]]
) -> None:
    out = tmp_path / "clip.mcap"
    import_video(_clip(tmp_path / "clip.mp4", _pictures(20)), out)
    foxglove_reader(out)


class _Frame:
    """A decoded picture as PyAV gives it, with or without ``rotation`` (older PyAV)."""

    def __init__(self, picture: np.ndarray, **rotation: float) -> None:
        self._picture = picture
        self.__dict__.update(rotation)

    def to_ndarray(self, format: str) -> np.ndarray:
        assert format == "bgr24"
        return self._picture


def test_an_angle_that_is_not_a_quarter_turn_or_unknown_is_said_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    picture = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    warned: set[str] = set()
    with caplog.at_level("WARNING", logger="topolog"):
        # 80 degrees: turned by the nearest quarter turn, with a warning (once)
        for _ in range(3):
            turned = video_import._upright(_Frame(picture, rotation=80.0), Path("a.mp4"), warned)
            assert np.array_equal(turned, np.rot90(picture, 1))
        # a PyAV without VideoFrame.rotation: left as stored, with a warning (once)
        for _ in range(3):
            kept = video_import._upright(_Frame(picture), Path("a.mp4"), warned)
            assert kept is picture
    messages = [r.getMessage() for r in caplog.records]
    assert sum("80.0 degrees" in m for m in messages) == 1
    assert sum("cannot read the video's rotation" in m for m in messages) == 1
