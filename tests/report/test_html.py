"""topolog report: one self-contained HTML file with every section, and the log untouched.

Also: PNGs that decode, annotated logs read back, a clear message without matplotlib, and exit 2
on bad input.

Logs are made by the test with ``topolog.sim`` (small, seeded), so nothing here needs
``../shared``.
"""

from __future__ import annotations

import base64
import builtins
import hashlib
import re
import shutil
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from tests.paths import FIXTURES
from topolog.cli import app
from topolog.detectors.events import ChangePoint
from topolog.errors import MissingExtraError, OutputError, RecordingError
from topolog.pipeline import RunSpec
from topolog.report.html import SECTIONS, ReportResult, voting_dims, write_report

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
needs_matplotlib = pytest.mark.skipif(
    __import__("importlib.util").util.find_spec("matplotlib") is None,
    reason="matplotlib (the 'report' extra) is not installed",
)


class _Page(HTMLParser):
    """Every tag's attributes, the section ids, and the text of each section."""

    def __init__(self) -> None:
        super().__init__()
        self.attrs: list[tuple[str, str, str]] = []
        self.sections: dict[str, list[str]] = {}
        self._current: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        for name, value in attrs:
            self.attrs.append((tag, name, value or ""))
        if tag == "section":
            self._current = dict(attrs).get("id") or ""
            self.sections[self._current] = []

    def handle_data(self, data: str) -> None:
        if self._current is not None:
            self.sections[self._current].append(data)

    def text(self, section: str) -> str:
        return " ".join(self.sections[section])


def _parse(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Simulate a small panoramic office run with depth, its truth CSV and truth channel."""
    from topolog.sim import SimConfig, simulate

    folder = tmp_path_factory.mktemp("report")
    result = simulate(
        folder / "office.mcap",
        SimConfig(frames=80, rate=4.0, width=256, height=128, compressed=True, seed=3),
    )
    return result.path


@pytest.fixture(scope="module")
def computed(sim_log: Path) -> Iterator[tuple[ReportResult, str]]:
    """Write the report of the (unannotated) sim log, run in memory.

    Yield it and the log's digest from before.
    """
    pytest.importorskip("matplotlib", reason="matplotlib (the 'report' extra) is not installed")
    before = _digest(sim_log)
    result = write_report(sim_log, sim_log.parent / "computed.html",
                          truth=sim_log.with_suffix(".truth.csv"))
    yield result, before


# ---------------------------------------------------------------------------- the HTML itself
@needs_matplotlib
def test_report_is_self_contained(computed: tuple[ReportResult, str]) -> None:
    result, _ = computed
    page = _parse(result.path)
    references = [(tag, name, value) for tag, name, value in page.attrs
                  if name in ("src", "href", "srcset", "data", "action")]
    assert references, "the page should embed its images"
    for tag, name, value in references:
        # Only embedded data and in-page anchors: the file opens offline.
        assert value.startswith(("data:image/png;base64,", "#")), (tag, name, value[:60])
    text = result.path.read_text(encoding="utf-8")
    # Outside the embedded payloads: no URL at all, no protocol-relative reference, no CSS fetch.
    rest = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", text)
    assert not re.search(r"(?i)https?:|ftp:|=\s*[\"']?//", rest)
    assert "@import" not in rest and "url(" not in rest


@needs_matplotlib
def test_report_has_every_section(computed: tuple[ReportResult, str]) -> None:
    result, _ = computed
    page = _parse(result.path)
    assert list(page.sections) == list(SECTIONS)
    nav = [value for tag, name, value in page.attrs if tag == "a" and name == "href"]
    assert nav == [f"#{key}" for key in SECTIONS]
    # Truth was given: the metrics table (as evaluate prints it) and the random floor are there.
    metrics = page.text("metrics")
    assert "F1" in metrics and "TDR" in metrics and "random mean F1" in metrics
    for method in result.methods:
        assert re.search(rf"\b{method}\b", metrics)
    # Every parameter stage is listed, with the detector's threshold among the values.
    parameters = page.text("parameters")
    for stage in ("gist", "bubble", "kalman", "bubble_detector", "graph", "pipeline"):
        assert stage in parameters
    assert "nu" in parameters and "tau_3" in parameters


@needs_matplotlib
def test_images_decode_as_png(computed: tuple[ReportResult, str]) -> None:
    result, _ = computed
    page = _parse(result.path)
    sources = [value for tag, name, value in page.attrs if tag == "img" and name == "src"]
    assert len(sources) == result.images
    for source in sources:
        data = base64.b64decode(source.split(",", 1)[1], validate=True)
        assert data[:8] == PNG_MAGIC
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        assert image is not None and image.shape[0] > 8 and image.shape[1] > 8
        # A plot or a thumbnail is never one flat colour.
        assert float(image.std()) > 1.0


@needs_matplotlib
def test_contact_sheet_shows_each_place_keyframe(computed: tuple[ReportResult, str]) -> None:
    result, _ = computed
    page = _parse(result.path)
    thumbs = [value for tag, name, value in page.attrs if tag == "img" and name == "alt"
              and "keyframe" in value]
    places = page.text("places")
    for method in result.methods:
        found = re.search(rf"{method}: (\d+) places?", places)
        assert found, places[:300]
        shown = [t for t in thumbs if t.startswith(f"{method} place")]
        assert len(shown) == int(found.group(1))


@needs_matplotlib
def test_report_leaves_the_log_untouched(computed: tuple[ReportResult, str], sim_log: Path) -> None:
    result, before = computed
    assert result.source == "computed"
    assert _digest(sim_log) == before
    assert not list(sim_log.parent.glob("*.topolog-journal"))


@needs_matplotlib
def test_annotated_log_is_read_back(
    computed: tuple[ReportResult, str], sim_log: Path, tmp_path: Path
) -> None:
    """An annotated copy is reported from its channels and shows the same detections."""
    from topolog.annotate.job import annotate_log

    annotated = tmp_path / "annotated.mcap"
    annotate_log(sim_log, output=annotated, progress=False)
    before = _digest(annotated)
    result = write_report(annotated, tmp_path / "channels.html",
                          truth=sim_log.with_suffix(".truth.csv"))
    assert result.source == "channels"
    assert _digest(annotated) == before
    from_channels = _parse(result.path)
    in_memory = _parse(computed[0].path)
    for section in ("kalman", "metrics"):
        assert from_channels.text(section) == in_memory.text(section)


@needs_matplotlib
def test_an_annotated_log_is_reported_on_the_method_asked_for(sim_log: Path,
                                                             tmp_path: Path) -> None:
    from topolog.annotate.job import annotate_log

    annotated, gist_only = tmp_path / "all.mcap", tmp_path / "gist.mcap"
    annotate_log(sim_log, output=annotated, progress=False)
    annotate_log(sim_log, output=gist_only, progress=False, spec=RunSpec(method="gist"))
    out = tmp_path / "r.html"
    result = CliRunner().invoke(app, ["report", str(annotated), "-o", str(out), "--method", "gist"])
    assert result.exit_code == 0, result.output
    assert "not run" in _parse(out).text("bubble")
    result = CliRunner().invoke(app, ["report", str(gist_only), "-o", str(out), "--method",
                                      "place"])
    assert result.exit_code == 2
    assert f"{gist_only}: " in result.output and "has no place results" in result.output


@needs_matplotlib
def test_report_refuses_to_overwrite_the_log(sim_log: Path) -> None:
    with pytest.raises(OutputError, match="overwrite the log"):
        write_report(sim_log, sim_log)


# -------------------------------------------------------------------------------- missing extra
@pytest.fixture
def no_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    real_import = builtins.__import__

    def fake_import(name: str, *args: Any, **kwargs: Any) -> Any:
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)


def test_missing_matplotlib_names_the_extra(
    no_matplotlib: None, sim_log: Path, tmp_path: Path
) -> None:
    out = tmp_path / "r.html"
    with pytest.raises(MissingExtraError) as error:
        write_report(sim_log, out)
    assert "matplotlib" in str(error.value) and "topolog[report]" in str(error.value)
    assert not out.exists()


def test_missing_matplotlib_cli_exits_2(
    no_matplotlib: None, sim_log: Path, tmp_path: Path
) -> None:
    result = CliRunner().invoke(app, ["report", str(sim_log), "-o", str(tmp_path / "r.html")])
    assert result.exit_code == 2
    assert "pip install 'topolog[report]'" in result.stderr
    assert "Traceback" not in result.output


# ------------------------------------------------------------------------------------ the CLI
@needs_matplotlib
def test_cli_writes_a_gist_only_report(sim_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "gist.html"
    result = CliRunner().invoke(
        app, ["report", str(sim_log), "-o", str(out), "--method", "gist", "--camera",
              "camera/image/compressed", "-p", "kalman.nu=0.8"]
    )
    assert result.exit_code == 0, result.output
    assert str(out) in result.stdout and "gist" in result.stdout
    page = _parse(out)
    assert list(page.sections) == list(SECTIONS)
    assert "not run" in page.text("bubble")
    # No --truth: the log's /ground_truth/place channel is used.
    assert "F1" in page.text("metrics")
    assert "kalman.nu" in page.text("parameters") and "0.8" in page.text("parameters")


@pytest.mark.parametrize("content", [b"", b"not a log at all, just some bytes\n" * 20])
def test_cli_bad_log_exits_2(content: bytes, tmp_path: Path) -> None:
    log = tmp_path / "bad.mcap"
    log.write_bytes(content)
    out = tmp_path / "r.html"
    result = CliRunner().invoke(app, ["report", str(log), "-o", str(out)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("topolog: ") and "bad.mcap" in lines[0]
    assert not out.exists()


def test_cli_missing_log_exits_2(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["report", str(tmp_path / "nope.mcap"), "-o",
                                      str(tmp_path / "r.html")])
    assert result.exit_code == 2
    assert "no such file" in result.stderr


@needs_matplotlib
def test_cli_bad_truth_and_camera_exit_2(sim_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    bad_truth = tmp_path / "truth.csv"
    bad_truth.write_text("when,where\n1,2\n")
    runner = CliRunner()
    result = runner.invoke(app, ["report", str(sim_log), "-o", str(out), "--truth",
                                 str(bad_truth)])
    assert result.exit_code == 2 and "truth.csv" in result.stderr
    result = runner.invoke(app, ["report", str(sim_log), "-o", str(out), "--camera", "/nope"])
    assert result.exit_code == 2 and "/nope" in result.stderr
    assert not out.exists()


@needs_matplotlib
def test_unknown_camera_lists_the_image_topics(sim_log: Path, tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="/camera/image/compressed"):
        write_report(sim_log, tmp_path / "r.html", spec=RunSpec(cameras=["/front"]))


# ----------------------------------------------------------------------------------- the pieces
class _Method:
    """The two attributes :func:`voting_dims` reads."""

    def __init__(self, dims: int, votes: list[tuple[int, ...]]) -> None:
        self.descriptors = np.zeros((3, dims), np.float32)
        self.change_points = [
            ChangePoint(index=i, log_time=i, score=1.0, declared_at=i, dimensions=v)
            for i, v in enumerate(votes)
        ]


@settings(max_examples=60, deadline=None)
@given(
    dims=st.integers(1, 20),
    votes=st.lists(st.lists(st.integers(0, 19), min_size=1, max_size=6), max_size=8),
    count=st.integers(1, 6),
)
def test_voting_dims_picks_the_most_voted(dims: int, votes: list[list[int]], count: int) -> None:
    kept = [tuple(sorted({d for d in v if d < dims})) for v in votes]
    chosen = voting_dims(_Method(dims, kept), count)  # type: ignore[arg-type]
    assert len(chosen) == len(set(chosen)) == min(count, dims)
    assert all(0 <= d < dims for d in chosen)
    tally = {d: sum(d in v for v in kept) for d in range(dims)}
    # No dimension left out has more votes than one that was drawn.
    left_out = [tally[d] for d in range(dims) if d not in chosen]
    assert not left_out or max(left_out) <= min(tally[d] for d in chosen)


@settings(max_examples=40, deadline=None)
@given(height=st.integers(1, 300), width=st.integers(1, 700), color=st.booleans(),
       max_width=st.integers(16, 400))
def test_thumbnails_shrink_never_enlarge(
    height: int, width: int, color: bool, max_width: int
) -> None:
    from topolog.report.plots import thumbnail_png

    rng = np.random.default_rng(height * 1000 + width)
    shape = (height, width, 3) if color else (height, width)
    image = rng.integers(0, 256, shape, dtype=np.uint8)
    png = thumbnail_png(image, max_width=max_width)
    assert png[:8] == PNG_MAGIC
    back = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)
    assert back is not None
    assert back.shape[1] == min(width, max_width)
    assert back.ndim == image.ndim
    if width <= max_width:
        # Not resized: the exact pixels (RGB in, BGR on disk, so compare after the swap).
        expected = image[..., ::-1] if color else image
        assert np.array_equal(back, expected)


@pytest.mark.parametrize("n", [1, 2, 5])
def test_plots_of_frames_at_one_time_raise_no_warning(n: int) -> None:
    # (frames that share one log time gave matplotlib's "identical low and high xlims" warnings,
    # printed with their source lines)
    import warnings

    from topolog.report.plots import kalman_png, signals_png, timeline_png

    times = np.zeros(n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pngs = [signals_png(times, np.zeros((n, 18)), line_dims=[0]),
                kalman_png(times, np.zeros((n, 18)), 0.45),
                timeline_png(times, {"place": np.zeros(n, dtype=np.int64)})]
    assert all(p.startswith(b"\x89PNG") for p in pngs)


def test_without_truth_the_report_finds_it_as_evaluate_does(tmp_path: Path) -> None:
    # a report and a gate of the same log must score against the same truth
    from topolog.report.html import report_truth

    log = Path(shutil.copy(FIXTURES / "office_pano.mcap", tmp_path / "run.mcap"))
    truth, source = report_truth(None, log)
    assert truth is not None and source == f"{log}:/ground_truth/place"
    csv = Path(shutil.copy(FIXTURES / "office_pano.truth.csv", tmp_path / "run.truth.csv"))
    truth, source = report_truth(None, log)
    assert truth is not None and source == str(csv)
    assert report_truth("channel", log)[1] == f"{log}:/ground_truth/place"
