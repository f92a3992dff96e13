"""``topolog import --times``: frame times from file names (TUM, EuRoC, dates) or a times file."""

from __future__ import annotations

from decimal import Decimal
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from topolog.cli import app
from topolog.errors import ParameterError
from topolog.recording import open_recording
from topolog.recording.frame_times import date_time_ns, file_number, file_times, name_times
from topolog.recording.importer import import_folder

NS = 1_000_000_000
RNG = np.random.default_rng(11)
#: TUM RGB-D's fr1 rate: colour at ~30 Hz, depth ~6-16 ms off each colour frame
T0 = 1305031102.175304


def _tum(tmp_path: Path, n: int = 12) -> tuple[Path, list[float], list[float], list[np.ndarray]]:
    """Write a TUM-layout sequence: rgb/ and depth/ named by their times, rgb.txt, depth.txt."""
    seq = tmp_path / "rgbd_dataset_freiburg1_desk"
    (seq / "rgb").mkdir(parents=True)
    (seq / "depth").mkdir()
    rgb_times = [round(T0 + i / 30 + (0.004 if i % 3 == 0 else 0.0), 6) for i in range(n)]
    depth_times = [round(t + 0.006 + 0.01 * (i % 2), 6) for i, t in enumerate(rgb_times)]
    colours = []
    for i, (tc, td) in enumerate(zip(rgb_times, depth_times, strict=True)):
        rgb = RNG.integers(0, 256, (12, 16, 3), dtype=np.uint8)
        cv2.imwrite(str(seq / "rgb" / f"{tc:.6f}.png"), rgb[:, :, ::-1])
        cv2.imwrite(str(seq / "depth" / f"{td:.6f}.png"), np.full((12, 16), 1000 + i, np.uint16))
        colours.append(rgb)
    for name, stamps in (("rgb", rgb_times), ("depth", depth_times)):
        lines = ["# color images", "# file: 'rgbd_dataset_freiburg1_desk.bag'",
                 "# timestamp filename"]
        lines += [f"{t:.6f} {name}/{t:.6f}.png" for t in stamps]
        (seq / f"{name}.txt").write_text("\n".join(lines) + "\n")
    return seq, rgb_times, depth_times, colours


def test_a_decimal_file_name_sorts_by_its_value_not_by_its_fraction() -> None:
    names = ["1305031102.975304.png", "1305031103.011223.png", "1305031102.175304.png"]
    assert sorted(names, key=lambda n: file_number(Path(n))) == [names[2], names[0], names[1]]
    assert file_number(Path("frame-000012.color.jpg")) == 12
    assert file_number(Path("notes")) == -1


@pytest.mark.parametrize(("stem", "unit_ns"), [("1403636579", NS), ("1403636579763", 10**6),
                                               ("1403636579763555", 10**3),
                                               ("1403636579763555584", 1)])
def test_integer_names_are_unix_times_in_the_unit_that_makes_them_one(
        tmp_path: Path, stem: str, unit_ns: int) -> None:
    paths = [tmp_path / f"{int(stem) + i}.png" for i in range(3)]
    times = name_times(paths, [])
    assert [times.images[p] for p in paths] == [(int(stem) + i) * unit_ns for i in range(3)]


def test_frame_numbers_are_not_taken_for_times(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="not Unix times in s, ms, us or ns.*--rate HZ"):
        name_times([tmp_path / f"frame-{i:06d}.color.png" for i in range(3)], [])
    with pytest.raises(ParameterError, match="'depth.png' has no number"):
        name_times([tmp_path / "1305031102.1.png"], [tmp_path / "depth.png"])


#: 2015-06-01 09:30:12 UTC, s since 1970
JUNE_1 = 1433151012


@pytest.mark.parametrize(("name", "seconds"), [
    ("IMG_20150601_093012.jpg", JUNE_1),  # Android
    ("IMG_20150601_093012_1.jpg", JUNE_1),  # its burst counter is no fraction
    ("PXL_20150601_093012123.jpg", JUNE_1 + Decimal("0.123")),  # Pixel: ms appended
    ("20150601_093012_000.jpg", JUNE_1),  # wearable cameras
    ("B00000123_21I5H3_20150601_093012E.JPG", JUNE_1),  # Autographer
    ("2015-06-01 09.30.12.jpg", JUNE_1),  # desktop photo imports
    ("Screenshot_2015-06-01-09-30-12.png", JUNE_1),
    ("2015-06-01T09:30:12.25.jpg", JUNE_1 + Decimal("0.25")),  # ISO 8601
    ("20150601093012.jpg", JUNE_1),
    ("20151301_093012.jpg", None),  # month 13
    ("20150601_253012.jpg", None),  # hour 25
    ("2015-06_01 09.30.12.jpg", None),  # the date's separators differ
    ("frame-000012.color.jpg", None),
    ("1403636579763555584.png", None),  # EuRoC: year 1403
    ("120150601_093012.jpg", None),  # inside a longer number
])
def test_a_date_and_time_in_a_name_is_read_as_utc(name: str, seconds: Decimal | None) -> None:
    got = date_time_ns(Path(name))
    assert got == (None if seconds is None else int(seconds * NS))


def test_photos_named_by_date_import_at_their_times_in_time_order(tmp_path: Path) -> None:
    """The last integer of a phone's names is the time of day: it used to mix two days."""
    folder = tmp_path / "phone"
    folder.mkdir()
    names = ["IMG_20150601_233000.jpg", "IMG_20150601_233030.jpg",  # the evening
             "IMG_20150602_000500.jpg", "IMG_20150602_000530.jpg"]  # then after midnight
    colours = []
    for i, name in enumerate(names):
        colour = np.full((8, 8, 3), 40 * (i + 1), np.uint8)
        cv2.imwrite(str(folder / name), colour)
        colours.append(colour)
    assert sorted(names, key=lambda n: file_number(Path(n))) == names
    for options, stamps in [({"times": "names"}, [0, 30, 2100, 2130]),
                            ({"rate_hz": 1.0}, [0, 1, 2, 3])]:
        out = tmp_path / f"{len(stamps)}-{options}.mcap"
        import_folder(folder, out, **options)  # type: ignore[arg-type]
        with open_recording(out) as rec:
            frames = list(rec.frames("/camera/image"))
        assert [(f.log_time - frames[0].log_time) / NS for f in frames] == stamps
        for frame, colour in zip(frames, colours, strict=True):  # each frame in its place
            assert abs(int(frame.image.mean()) - int(colour.mean())) <= 2
    # names that are numbers keep their meaning, even where one would also read as a date
    unix = [tmp_path / "2010101010101010101.png", tmp_path / "2010101010101010102.png"]
    assert [name_times(unix, []).images[p] for p in unix] == [2010101010101010101,
                                                               2010101010101010102]


def test_a_times_file_is_tum_lines_kitti_lines_or_an_error(tmp_path: Path) -> None:
    frames = [tmp_path / "rgb" / f"{i:06d}.png" for i in range(3)]
    kitti = tmp_path / "times.txt"
    kitti.write_text("0.000000e+00\n1.036224e-01\n\n2.072448e-01\n")
    times = file_times(kitti, tmp_path, frames, [])
    assert [times.images[p] for p in frames] == [0, 103622400, 207244800]
    assert times.depths is None
    kitti.write_bytes(b"\xef\xbb\xbf0\r\n0.5\r\n1\r\n")  # written by a Windows editor
    assert [file_times(kitti, tmp_path, frames, []).images[p] for p in frames] == [
        0, 500_000_000, 1_000_000_000]
    tum = tmp_path / "assoc.txt"  # associate.py: colour then depth on each line
    tum.write_text("1.5 rgb/000000.png 1.51 d0.png  # a comment\n2.5 000001.png 2.49 d1.png\n")
    depth = [tmp_path / "d0.png", tmp_path / "d1.png"]
    times = file_times(tum, tmp_path, frames, depth)
    assert times.images == {frames[0]: 1_500_000_000, frames[1]: 2_500_000_000}
    assert times.depths == {depth[0]: 1_510_000_000, depth[1]: 2_490_000_000}
    euroc = tmp_path / "data.csv"  # EuRoC: integer nanoseconds, comma-separated, a # header
    euroc.write_text("#timestamp [ns],filename\n" + "".join(
        f"{1403636579763555584 + i * 50_000_000},{i:06d}.png\n" for i in range(3)))
    times = file_times(euroc, tmp_path, frames, [])
    assert [times.images[p] for p in frames] == [1403636579763555584 + i * 50_000_000
                                                  for i in range(3)]
    bad = tmp_path / "bad.txt"
    for text, message in [("1.0\n2.0\n", "holds 2 times for 3 frames"),
                          ("1.0 a.png extra\n", "line 1 is not 'TIME'"),
                          ("x a.png\n", "line 1: 'x' is not a time in seconds"),
                          ("1\n-2\n3\n", "line 2: '-2' is not a time"),
                          ("nan\n1\n2\n", "line 1: 'nan'"),
                          ("1.0\n2.0 a.png\n", "mixes 'TIME' lines with 'TIME PATH' lines"),
                          ("1e400\n1\n2\n", "line 1: '1e400' is not a time"),
                          ("1e999999 a.png\n", "line 1: '1e999999' is not a time")]:
        bad.write_text(text)
        with pytest.raises(ParameterError, match=message):
            file_times(bad, tmp_path, frames, [])
    with pytest.raises(ParameterError, match="cannot read times"):
        file_times(tmp_path / "missing.txt", tmp_path, frames, [])


@pytest.mark.parametrize("times", ["names", "rgb.txt"])
def test_a_tum_sequence_imports_at_its_own_times_with_depth_nearest_in_time(
        tmp_path: Path, times: str) -> None:
    seq, rgb_times, depth_times, colours = _tum(tmp_path)
    if times == "rgb.txt":  # the colour times from rgb.txt, the depth ones from depth.txt too
        both = seq / "both.txt"
        both.write_text((seq / "rgb.txt").read_text() + (seq / "depth.txt").read_text())
        times = str(both)
    out = tmp_path / "desk.mcap"
    result = import_folder(seq, out, times=times, image_glob="rgb/*.png", depth_glob="depth/*.png")
    assert (result.frames, result.depth_frames, result.skipped) == (12, 12, 0)
    with open_recording(out) as rec:
        frames = list(rec.frames("/camera/image"))
    assert [f.log_time for f in frames] == [round(t * 1e6) * 1000 for t in rgb_times]
    for i, frame in enumerate(frames):
        np.testing.assert_array_equal(frame.image, colours[i])
        assert frame.depth is not None and np.allclose(frame.depth, (1000 + i) / 1000)
    if times != "names":
        return
    # Depth 6-16 ms off at 30 Hz is within half an interval (16.7 ms); 20 ms off is not, and
    # a depth map closer to another frame than that frame's own goes to it, its own to none.
    (seq / "depth" / f"{depth_times[5]:.6f}.png").rename(
        seq / "depth" / f"{rgb_times[5] + 0.020:.6f}.png")
    (seq / "depth" / f"{depth_times[8]:.6f}.png").rename(
        seq / "depth" / f"{rgb_times[9] - 0.002:.6f}.png")
    again = import_folder(seq, out, times="names", image_glob="rgb/*.png",
                          depth_glob="depth/*.png", force=True)
    assert (again.frames, again.depth_frames) == (12, 10)
    with open_recording(out) as rec:
        depths = {f.index: f.depth for f in rec.frames("/camera/image")}
    for i, depth in depths.items():
        expected = {5: None, 8: None, 9: 1008}.get(i, 1000 + i)
        assert (depth is None) == (expected is None), i
        if depth is not None:
            assert np.allclose(depth, expected / 1000), i


def test_under_rate_a_tum_folder_is_in_time_order(tmp_path: Path) -> None:
    """The old sort took the last integer, the fraction: 175304 came after 975304's frame."""
    seq, _, _, colours = _tum(tmp_path)
    out = tmp_path / "rate.mcap"
    import_folder(seq / "rgb", out, rate_hz=30.0)
    with open_recording(out) as rec:
        images = [f.image for f in rec.frames("/camera/image")]
    assert len(images) == 12
    for image, colour in zip(images, colours, strict=True):
        np.testing.assert_array_equal(image, colour)


def test_a_times_file_that_leaves_frames_out_imports_the_others(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    seq, rgb_times, _, _ = _tum(tmp_path, n=5)
    lines = (seq / "rgb.txt").read_text().splitlines()
    (seq / "some.txt").write_text("\n".join(lines[:3] + lines[4:]) + "\n")  # frame 0 left out
    result = import_folder(seq, tmp_path / "o.mcap", times=seq / "some.txt", image_glob="rgb/*.png")
    assert result.frames == 4
    assert "1 of 5 frames have no time and are left out" in caplog.text


def test_the_cli_takes_one_source_of_times_and_refuses_bad_ones_in_one_line(
        tmp_path: Path) -> None:
    seq, _, _, _ = _tum(tmp_path, n=4)
    numbered = tmp_path / "numbered"
    numbered.mkdir()
    for i in range(3):
        cv2.imwrite(str(numbered / f"frame-{i:06d}.color.png"), np.zeros((4, 4, 3), np.uint8))
    runner = CliRunner()
    ok = runner.invoke(app, ["import", str(seq), str(tmp_path / "cli.mcap"), "--times", "names",
                             "--images", "rgb/*.png", "--depth", "depth/*.png"])
    assert ok.exit_code == 0, ok.output
    assert "4 frames" in ok.output and "4 depth" in ok.output
    out = tmp_path / "x.mcap"
    for folder, args, message in [
        (seq, [], "give the frames' times one way: --rate HZ, --times names|exif or --times FILE"),
        (seq, ["--rate", "30", "--times", "names"], "not both"),
        (seq, ["--images", "rgb/*.png", "--times", str(tmp_path / "nope.txt")],
         "cannot read times"),
        (numbered, ["--times", "names"], "'frame-000000.color.png' are not Unix times"),
        (numbered, ["--times", "exif"], "no frame has a time: no photo has an EXIF"),
        (numbered, ["--times", str(seq / "rgb.txt")], "rgb.txt names none of them"),
    ]:
        bad = runner.invoke(app, ["import", str(folder), str(out), *args])
        assert bad.exit_code == 2, bad.output
        assert message in bad.output and "Traceback" not in bad.output
        assert len(bad.output.strip().splitlines()) == 1
        assert not out.exists()


def test_a_times_file_of_colour_frames_only_leaves_depth_paired_by_number(tmp_path: Path) -> None:
    folder = tmp_path / "f"
    folder.mkdir()
    for i in range(3):
        cv2.imwrite(str(folder / f"img_{i}.png"), np.full((4, 6, 3), 40 * i, np.uint8))
        cv2.imwrite(str(folder / f"depth_{i}.png"), np.full((4, 6), 1000 + i, np.uint16))
    (tmp_path / "t.txt").write_text("".join(f"{1.5 * i} img_{i}.png\n" for i in range(3)))
    result = import_folder(folder, tmp_path / "o.mcap", times=tmp_path / "t.txt",
                           image_glob="img_*.png", depth_glob="depth_*.png")
    assert (result.frames, result.depth_frames) == (3, 3)


def test_hostile_rates_globs_and_times_are_parameter_errors(tmp_path: Path) -> None:
    folder = tmp_path / "one"
    folder.mkdir()
    cv2.imwrite(str(folder / "1305031102.5.png"), np.zeros((4, 4, 3), np.uint8))
    out = tmp_path / "o.mcap"
    with pytest.raises(ParameterError, match="positive frame rate"):
        import_folder(folder, out, rate_hz=1e-300)  # one frame: 0 x inf was NaN
    with pytest.raises(ParameterError, match="must be relative to the folder"):
        import_folder(folder, out, rate_hz=1, image_glob=str(folder / "*.png"))
    (tmp_path / "early.txt").write_text("0.5 1305031102.5.png\n")
    assert import_folder(folder, out, times=tmp_path / "early.txt").frames == 1
    (tmp_path / "late.txt").write_text("4102444800 1305031102.5.png\n")  # 2100
    with pytest.raises(ParameterError, match="past what a ROS 2 stamp holds"):
        import_folder(folder, out, times=tmp_path / "late.txt", force=True)
    assert not list(tmp_path.glob("*.tmp"))


def test_depth_pairs_one_to_one_closest_first(tmp_path: Path) -> None:
    """Pair depth maps with colour frames one to one, closest pairs first.

    Colour at 0, 20, 66, 100 ms; depth at 10 ms is as near frame 0 as frame 1, whose own is at
    36 ms: frame 0 gets the 10 ms one and frame 1 its own, never one depth map for both.
    """
    folder = tmp_path / "seq"
    folder.mkdir()
    lines = []
    for i, (colour_ms, depth_ms) in enumerate([(0, 10), (20, 36), (66, 66), (100, 100)]):
        cv2.imwrite(str(folder / f"c{i}.png"), np.full((4, 6, 3), 50 * i, np.uint8))
        cv2.imwrite(str(folder / f"d{i}.png"), np.full((4, 6), 1000 + i, np.uint16))
        lines += [f"{colour_ms / 1000:.3f} c{i}.png", f"{depth_ms / 1000:.3f} d{i}.png"]
    (tmp_path / "t.txt").write_text("\n".join(lines) + "\n")
    out = tmp_path / "o.mcap"
    result = import_folder(folder, out, times=tmp_path / "t.txt", image_glob="c*.png",
                           depth_glob="d*.png")
    assert result.depth_frames == 4
    with open_recording(out) as rec:
        depths = [f.depth for f in rec.frames("/camera/image")]
    for i, depth in enumerate(depths):
        assert depth is not None and np.allclose(depth, (1000 + i) / 1000), i
