"""The run specification and parameter values are checked before any file is opened."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from topolog.cli import app
from topolog.errors import ParameterError
from topolog.pipeline import Parameters, RunSpec


@pytest.mark.parametrize("speed", [math.nan, math.inf, 0.0, -1.0, 1e-300])
def test_speed_must_be_a_usable_number(speed: float) -> None:
    with pytest.raises(ParameterError, match="--speed"):
        RunSpec(realtime=True, speed=speed)


def test_unknown_method_and_depth_none() -> None:
    with pytest.raises(ParameterError, match="--method"):
        RunSpec(method="sift")
    assert RunSpec(depth="none").depth is None and RunSpec(depth="NONE").depth is None
    assert RunSpec(cameras=["/a", "b"]).cameras == ("/a", "b")


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("kalman.nu=nan", "kalman.nu must be a finite number"),
        ("kalman.nu=inf", "kalman.nu must be a finite number"),
        ("gist.size=[1,2,3]", "gist.size must be tuple"),
        ("kalman.hold=1.5", "kalman.hold must be int | None"),
        ('kalman.measurement_std={"low": "x"}', "kalman.measurement_std must be"),
        ("normalizer.history=0", r"\[normalizer\] history"),
        ("place.threshold=nan", "place.threshold must be a finite number"),
        ("place.window_s=0", r"\[place\] window_s must be > 0"),
        ("place.min_window_frames=2.5", "place.min_window_frames: expected int"),
        ("place.blur_drop=-1", r"\[place\] blur_drop must be >= 0"),
        ("place.reference_scale=[0.2,-1]", r"\[place\] every reference_scale value"),
        ('place.reference_scale=["a"]', "place.reference_scale must be"),
        ("keyframe_graph.revisit_fraction=2", r"\[keyframe_graph\] revisit_fraction"),
        # absurd costs, bounded in the constructors (issue 11)
        ("kalman.window=1000000", r"\[kalman\] window must be an even number of frames from 4"),
        ("kalman.hold=100000", r"\[kalman\] hold must be from 1 to 1000"),
        ("gist.size=[20000,40000]", r"\[gist\] GIST working size .* above the largest"),
        ("bubble.grid=[4000,8000]", r"\[bubble\] bubble grid .* above the largest"),
        ("bubble.grid=[64,127]", r"\[bubble\] .* even number of azimuth columns"),
        ("normalizer.history=1000000", r"\[normalizer\] history must be at most"),
        ("bubble_detector.history=1000000", r"\[bubble_detector\] need 1 <= min_history"),
        ("pipeline.max_gap_s=0", r"pipeline.max_gap_s must be a positive number"),
        # nonsense accepted before
        ("bubble.harmonics=-3", r"\[bubble\] bubble harmonics must be between 1 and 32"),
        ("harmonics=0", r"\[bubble\] bubble harmonics must be between 1 and 32"),
        ("kalman.min_dimensions=100", r"\[kalman\] min_dimensions \(100\) must be at most the 18"),
        # refused at a log's first frame before, after the log was opened (review)
        ("place.trim_dimensions=18", r"\[place\] trim_dimensions is 18 but the descriptor has 18"),
        ("place.reference_scale=null", r"\[place\] .*the reference scale has none"),
        ('kalman.measurement_std={"low": 1}', r"\[kalman\] no measurement_std for band"),
        ('bubble_detector.tau_1={"foo": 1}', r"\[bubble_detector\] tau_1 names unknown feature"),
        ("pipeline.decode_workers=-1", r"pipeline.decode_workers must be 0 to 64 threads"),
        ("pipeline.depth_tolerance_ms=-1", r"depth_tolerance_ms must be a number of milli"),
        ("normalizer.eps=-1", r"\[normalizer\] eps must be > 0"),
        ("normalizer.min_scale=0", r"\[normalizer\] min_scale must be > 0"),
        ("pipeline.decode_workers=1000000000", r"pipeline.decode_workers must be 0 to 64"),
    ],
)
def test_nonsense_values_are_refused(flag: str, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        RunSpec(params=Parameters().with_flags([flag]))


def test_the_gist_dft_is_bounded_by_size_and_padding_together() -> None:
    assert RunSpec(params=Parameters().with_flags(["gist.size=[512,1024]"]))
    assert RunSpec(params=Parameters().with_flags(["gist.pad_factor=8"]))
    with pytest.raises(ParameterError, match=r"\[gist\] GIST size .* pads to a .* DFT"):
        RunSpec(params=Parameters().with_flags(["gist.size=[512,1024]", "gist.pad_factor=8"]))


def test_max_gap_s_only_paces_and_is_not_recorded() -> None:
    params = Parameters().with_flags(["pipeline.max_gap_s=1"])
    assert "max_gap_s" not in params.resolved(execution=False)["pipeline"]
    assert params.resolved()["pipeline"]["max_gap_s"] == 1


def test_toml_values_are_type_checked(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[kalman]\nwindow = "ten"\n')
    with pytest.raises(ParameterError, match="kalman.window must be int, got 'ten'"):
        Parameters.from_file(bad)
    good = tmp_path / "good.toml"
    good.write_text("[kalman]\nwindow = 12\nmeasurement_std = {low = 1.0, medium = 2, high = 3}\n")
    assert Parameters.from_file(good).kwargs("kalman")["window"] == 12


@pytest.mark.parametrize(
    "args",
    [
        ["--params", "{folder}"],
        ["--params", "{toml}"],
        ["--speed", "nan", "--realtime"],
        ["--speed", "1e-300", "--realtime"],
        ["--param", "nu=nan"],
        ["--param", "place.threshold=-1"],
        ["--method", "orb"],
    ],
)
def test_cli_refuses_bad_values_in_one_line_before_touching_the_log(
    tmp_path: Path, args: list[str]
) -> None:
    log = tmp_path / "run.mcap"
    log.write_bytes(b"\x89MCAP0\r\n not really")  # never opened: the values fail first
    toml = tmp_path / "bad.toml"
    toml.write_text('[kalman]\nwindow = "ten"\n')
    args = [a.format(folder=tmp_path, toml=toml) for a in args]
    result = CliRunner().invoke(app, ["annotate", str(log), *args])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.output, result.output
    assert log.read_bytes() == b"\x89MCAP0\r\n not really"


def test_place_parameters_are_set_and_recorded_with_the_reference_scale() -> None:
    from topolog.descriptors.gist import GIST_REFERENCE_SCALE

    params = Parameters().with_flags(["place.threshold=1.4", "place.window_s=6"])
    assert params.kwargs("place")["threshold"] == 1.4
    resolved = RunSpec(params=params).parameters.resolved()
    # what every change is judged against is in the parameters each log records
    assert resolved["place"]["reference_scale"] == list(GIST_REFERENCE_SCALE)
    assert resolved["place"]["window_s"] == 6 and resolved["pipeline"]["primary"] == "place"


def test_an_int_given_for_a_float_is_the_same_setting_as_the_float(tmp_path: Path) -> None:
    # TOML's `window_s = 8` was kept as 8, the flag's as 8.0: two digests for one setting (a
    # batch resumed with the file annotated every log again) and different bytes in the log
    from topolog.annotate.job import run_digest

    (tmp_path / "p.toml").write_text("[place]\nwindow_s = 8\nthreshold = 1\n")
    from_file = Parameters.from_file(tmp_path / "p.toml")
    from_flags = Parameters().with_flags(["place.window_s=8.0", "place.threshold=1"])
    assert from_file.overrides == from_flags.overrides == {
        "place": {"window_s": 8.0, "threshold": 1.0}}
    assert isinstance(from_file.overrides["place"]["window_s"], float)
    assert run_digest(from_file.resolved(), "place", ["/c"], "auto") == run_digest(
        from_flags.resolved(), "place", ["/c"], "auto")
    ints = Parameters().with_values({"kalman": {"window": 10}}).overrides
    assert isinstance(ints["kalman"]["window"], int)  # an int parameter stays an int


def test_a_parameter_file_with_a_bom_or_a_value_out_of_range_is_named(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_bytes(b"\xef\xbb\xbf[kalman]\nnu = 0.8\n")  # (a BOM: 'Invalid statement')
    assert Parameters.from_file(path).overrides == {"kalman": {"nu": 0.8}}
    path.write_text("[kalman]\nnu = -5\n")
    with pytest.raises(ParameterError, match=r"p.toml: \[kalman\] nu must be a finite number > 0"):
        Parameters.from_file(path)
