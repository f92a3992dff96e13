"""The data of the accuracy benches: where each sequence is, its frames, truth and descriptors.

The frames, truth and topolog's descriptors are for ``peers.py`` and ``peer_cues.py``, cached in
/tmp.

The scripts beside this file import it as ``peer_data``: Python puts a script's own folder first on
``sys.path``, so ``python bench/accuracy/<script>.py`` finds it from any working directory (run the
scripts as files; see ``bench/README.md``).

Where: the sim fixtures and the rtabmap corridor (``fixtures/real/rtabmap``) are bundled with the
repository; the Pepper drive and map loop (``pepper-qut-offlinetest/``) and the 7-Scenes kitchen
(``7scenes-redkitchen-every4th/``) are read from the folder given as ``--data DIR``.

Every real image folder goes through ``topolog import`` (:func:`topolog.recording.importer.
import_folder`, 10 Hz log times, original file bytes kept) and is read back with the library's own
reader, so the bench measures what a user of ``topolog annotate`` gets. The sim fixtures are read
directly. Descriptors come from :func:`topolog.pipeline.run_stream` (GIST and bubble space, the
pipeline's own code path) and are cached under ``/tmp/topolog-peers`` keyed by the input's size and
mtime; the decoded frames are cached beside them for the peers (which see exactly the same pixels).
"""

from __future__ import annotations

import argparse
import hashlib
import logging
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import cv2
import numpy as np

from topolog.evaluation.truth import FrameTruth, read_truth_csv
from topolog.pipeline import run_stream
from topolog.recording import open_recording
from topolog.recording.importer import import_folder

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "fixtures"
TRUTH = Path(__file__).resolve().parent / "truth"
#: bundled: samples/1..84.jpg and samples_GT.bmp (fixtures/THIRD_PARTY.md)
RTABMAP = FIXTURES / "real" / "rtabmap"
#: the sequences inside a --data folder
PEPPER = "pepper-qut-offlinetest"
KITCHEN = "7scenes-redkitchen-every4th"
CACHE = Path("/tmp/topolog-peers")
RATE_HZ = 10.0
#: The assumed real rate of each image folder (they carry no time stamps; the import writes
#: RATE_HZ): what the ``place`` method, whose durations are in seconds, is given as its clock.
#: Pepper drives at ~0.3 m/s (~35 m in 107 s at 3 Hz); the map keyframes are ~2 s apart; the
#: rtabmap samples ~1 s; the 7-Scenes kitchen is 30 Hz with every 4th frame kept.
REAL_RATE_HZ = {
    "pepper_drive": 3.0,
    "pepper_tmap_loop": 0.5,
    "rtabmap_samples": 1.0,
    "7scenes_redkitchen": 7.5,
}
TMAP_EDGES = ("Edge_01", "Edge_12", "Edge_23", "Edge_34", "Edge_45", "Edge_56", "Edge_60")


def fail(message: str) -> NoReturn:
    """One line on stderr, exit status 2 (as argparse does for a bad argument)."""
    print(f"{Path(sys.argv[0]).name}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def add_data_argument(parser: argparse.ArgumentParser, *, required: bool = False) -> None:
    what = f"folder holding {PEPPER}/ and/or {KITCHEN}/"
    parser.add_argument(
        "--data",
        type=Path,
        metavar="DIR",
        help=what if required else f"{what} (default: the bundled sequences only)",
    )


def data_folder(data: Path | None, *, required: bool = False) -> Path | None:
    """Check ``--data``: a folder holding at least one of the external sequences.

    Otherwise, or when it is ``required`` and not given, print one line and exit 2.
    """
    if data is None:
        if required:
            fail(f"needs --data DIR: the {PEPPER}/ and {KITCHEN}/ sequences (bench/README.md)")
        return None
    if not data.is_dir():
        fail(f"--data {data}: no such folder")
    if not any((data / name).is_dir() for name in (PEPPER, KITCHEN)):
        fail(f"--data {data}: holds neither {PEPPER}/ nor {KITCHEN}/")
    return data


def images(folder: Path, pattern: str) -> list[Path]:
    """Return the files of ``folder`` matching ``pattern``, by the last number in the name."""
    return sorted(folder.glob(pattern), key=number)


def read_rgb(path: Path) -> np.ndarray:
    """Read an image file as RGB (H, W, 3) uint8, as OpenCV decodes it.

    When it cannot, print one line and exit 2.
    """
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        fail(f"{path}: cannot decode")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def rtabmap_images() -> list[Path]:
    return images(RTABMAP / "samples", "*.jpg")


def tmap_loop_edges(data: Path | None) -> list[list[Path]]:
    """Return the keyframes of the Pepper map loop's 7 edges, edge by edge in loop order.

    Empty without ``data``; an edge without keyframes is left out.
    """
    if data is None:
        return []
    edges = [images(data / PEPPER / "tmap_loop" / edge, "*.png") for edge in TMAP_EDGES]
    return [edge for edge in edges if edge]


@dataclass
class Sequence:
    """One evaluation sequence.

    Attributes
    ----------
    name : str
    images : list of (H, W) or (H, W, 3) uint8
        Decoded frames, RGB, as topolog's reader gave them.
    log_times : (N,) int64
    gist : (N, 18) float32
    bubble : (N, 700) float32
    eta00, variance : (N, 8) float32
    truth : FrameTruth or None
        None for a negative control (one place: only false alarms are counted).
    margin : int
        Matching margin in frames: 5 for 10 Hz streams (the evaluation default), 3 for sparse
        keyframes (~5-10 source frames apart).
    kind : {"sim", "real"}
    rate_hz : float or None
        The assumed real frame rate of an image folder (:data:`REAL_RATE_HZ`); None: the log
        times are the real ones.
    """

    name: str
    images: list[np.ndarray]
    log_times: np.ndarray
    gist: np.ndarray
    bubble: np.ndarray
    eta00: np.ndarray
    variance: np.ndarray
    truth: FrameTruth | None
    margin: int
    kind: str
    rate_hz: float | None = None

    @property
    def n(self) -> int:
        return int(self.log_times.size)

    def clock(self) -> np.ndarray:
        """Return the frames' times at the real rate, ns (the log times when it is known)."""
        if self.rate_hz is None:
            return self.log_times
        return np.round(np.arange(self.n) * (1e9 / self.rate_hz)).astype(np.int64)


def number(path: Path) -> int:
    digits = re.findall(r"\d+", path.stem)
    return int(digits[-1]) if digits else 0


def cache_key(*paths: Path) -> str:
    """Short hash of where the inputs are, their sizes and mtimes: a cache entry per input state."""
    text = ":".join(
        f"{p.resolve()}:{p.stat().st_size}:{p.stat().st_mtime_ns}" for p in paths
    )
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def _load_log(name: str, mcap: Path) -> dict[str, np.ndarray | list[np.ndarray]]:
    """Frames and descriptors of the first camera stream of a log (cached)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    cache = CACHE / f"{name}-{cache_key(mcap)}.npz"
    if cache.exists():
        data = np.load(cache)
        images = [data[f"image_{i}"] for i in range(int(data["n"]))]
        return {k: data[k] for k in ("log_times", "gist", "bubble", "eta00", "variance")} | {
            "images": images
        }
    with open_recording(mcap) as rec:
        info = next(s for s in rec.streams() if not s.is_depth and s.supported)
        result = run_stream(rec, info, methods=["gist", "bubble"])
        images = [f.image for f in rec.frames(info.topic, depth=None)]
    bubble = result.methods["bubble"]
    out: dict[str, np.ndarray | list[np.ndarray]] = {
        "log_times": result.log_times,
        "gist": result.methods["gist"].descriptors,
        "bubble": np.asarray(bubble.descriptors),  # the pipeline spills long runs to disk
        "eta00": bubble.extras["eta00"],
        "variance": bubble.extras["variance"],
    }
    arrays = {k: v for k, v in out.items() if isinstance(v, np.ndarray)}
    frames = {f"image_{i}": im for i, im in enumerate(images)}
    # numpy's stub lets a ** mapping stand for its allow_pickle: bool keyword, hence the ignore.
    np.savez(cache, n=len(images), **arrays, **frames)  # type: ignore[arg-type]
    out["images"] = images
    return out


def _imported(name: str, folder: Path, **options: object) -> Path:
    """``topolog import`` of an image folder into /tmp (once per folder state)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    dst = CACHE / f"{name}-{cache_key(folder)}.mcap"
    if not dst.exists():
        import_folder(folder, dst, rate_hz=RATE_HZ, compressed=True, **options)  # type: ignore[arg-type]
    return dst


def _tmap_folder(data: Path | None) -> Path | None:
    """Link the 7 loop edges' keyframes, in loop order, as numbered files in one folder.

    File numbers restart in every edge, so they cannot be imported edge folder by edge folder.
    """
    files = [f for edge in tmap_loop_edges(data) for f in edge]
    if not files:
        return None
    assert data is not None
    # One folder per source folder: links made for another --data are never reused.
    folder = CACHE / f"tmap_loop_frames-{cache_key(data / PEPPER / 'tmap_loop')}"
    folder.mkdir(parents=True, exist_ok=True)
    for i, src in enumerate(files):
        link = folder / f"kf{i:05d}.png"
        if not link.exists():
            link.symlink_to(src)
    return folder


def _sequence(
    name: str,
    log: dict[str, np.ndarray | list[np.ndarray]],
    truth: Path | None,
    margin: int,
    kind: str,
) -> Sequence:
    times = np.asarray(log["log_times"], dtype=np.int64)
    frame_truth = None if truth is None else read_truth_csv(truth).at(times)
    return Sequence(
        name=name,
        images=list(log["images"]),
        log_times=times,
        gist=np.asarray(log["gist"]),
        bubble=np.asarray(log["bubble"]),
        eta00=np.asarray(log["eta00"]),
        variance=np.asarray(log["variance"]),
        truth=frame_truth,
        margin=margin,
        kind=kind,
        rate_hz=REAL_RATE_HZ.get(name),
    )


def load_sequences(data: Path | None, *, sim: bool = True) -> list[Sequence]:
    """Load every sequence whose files exist.

    These are the bundled ones (the sim fixtures unless ``sim`` is false, the rtabmap corridor), and
    the Pepper and 7-Scenes ones under ``data`` when given.
    """
    out: list[Sequence] = []
    if sim:
        for stem in ("office_pano", "campus_pano", "office_rgbd"):
            mcap = FIXTURES / f"{stem}.mcap"
            csv = FIXTURES / f"{stem}.truth.csv"
            if mcap.exists() and csv.exists():
                out.append(_sequence(f"sim_{stem}", _load_log(stem, mcap), csv, 5, "sim"))
    pepper = None if data is None else data / PEPPER
    if pepper is not None and (pepper / "imgs").is_dir():
        mcap = _imported("pepper_drive", pepper / "imgs", image_glob="*.png")
        out.append(
            _sequence(
                "pepper_drive",
                _load_log("pepper_drive", mcap),
                TRUTH / "pepper_drive.csv",
                5,
                "real",
            )
        )
    folder = _tmap_folder(data)
    if folder is not None:
        mcap = _imported("pepper_tmap_loop", folder, image_glob="*.png")
        out.append(
            _sequence(
                "pepper_tmap_loop",
                _load_log("pepper_tmap_loop", mcap),
                TRUTH / "pepper_tmap_loop.csv",
                3,
                "real",
            )
        )
    if rtabmap_images():
        mcap = _imported("rtabmap_samples", RTABMAP / "samples", image_glob="*.jpg")
        out.append(
            _sequence(
                "rtabmap_samples",
                _load_log("rtabmap_samples", mcap),
                TRUTH / "rtabmap_samples.csv",
                3,
                "real",
            )
        )
    kitchen = None if data is None else data / KITCHEN
    if kitchen is not None and (kitchen / "frames").is_dir():
        mcap = _imported(
            "7scenes_redkitchen",
            kitchen / "frames",
            image_glob="*.color.jpg",
            depth_glob="*.depth.png",
            intrinsics=kitchen / "camera-intrinsics.txt",
        )
        out.append(_sequence("7scenes_redkitchen", _load_log("7scenes", mcap), None, 5, "real"))
    return out
