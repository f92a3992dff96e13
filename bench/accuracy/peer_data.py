"""The sequences of ``peers.py``: frames, truth and topolog's descriptors, cached in /tmp.

Every real image folder goes through ``topolog import`` (:func:`topolog.recording.importer.
import_folder`, 10 Hz log times, original file bytes kept) and is read back with the library's own
reader, so the bench measures what a user of ``topolog annotate`` gets. The sim fixtures are read
directly. Descriptors come from :func:`topolog.pipeline.run_stream` (GIST and bubble space, the
pipeline's own code path) and are cached under ``/tmp/topolog-peers`` keyed by the input's size and
mtime; the decoded frames are cached beside them for the peers (which see exactly the same pixels).
"""

from __future__ import annotations

import hashlib
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from topolog.evaluation.truth import FrameTruth, read_truth_csv
from topolog.pipeline import run_stream
from topolog.recording import open_recording
from topolog.recording.importer import import_folder

log = logging.getLogger(__name__)

ROOT = Path(__file__).resolve().parents[2]
TRUTH = Path(__file__).resolve().parent / "truth"
CACHE = Path("/tmp/topolog-peers")
RATE_HZ = 10.0
TMAP_EDGES = ("Edge_01", "Edge_12", "Edge_23", "Edge_34", "Edge_45", "Edge_56", "Edge_60")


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

    @property
    def n(self) -> int:
        return int(self.log_times.size)


def _number(path: Path) -> int:
    digits = re.findall(r"\d+", path.stem)
    return int(digits[-1]) if digits else 0


def _key(path: Path) -> str:
    stat = path.stat()
    text = f"{path.resolve()}:{stat.st_size}:{stat.st_mtime_ns}"
    return hashlib.sha1(text.encode()).hexdigest()[:12]


def _load_log(name: str, mcap: Path) -> dict[str, np.ndarray | list[np.ndarray]]:
    """Frames and descriptors of the first camera stream of a log (cached)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    cache = CACHE / f"{name}-{_key(mcap)}.npz"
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
        "bubble": bubble.descriptors,
        "eta00": bubble.extras["eta00"],
        "variance": bubble.extras["variance"],
    }
    arrays = {k: v for k, v in out.items() if isinstance(v, np.ndarray)}
    np.savez(cache, n=len(images), **arrays, **{f"image_{i}": im for i, im in enumerate(images)})
    out["images"] = images
    return out


def _imported(name: str, folder: Path, **options: object) -> Path:
    """``topolog import`` of an image folder into /tmp (once per folder state)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    dst = CACHE / f"{name}-{_key(folder)}.mcap"
    if not dst.exists():
        import_folder(folder, dst, rate_hz=RATE_HZ, compressed=True, **options)  # type: ignore[arg-type]
    return dst


def _tmap_folder(pepper: Path) -> Path | None:
    """The 7 loop edges' keyframes in loop order, as numbered links in one folder (file numbers
    restart in every edge, so they cannot be imported edge folder by edge folder)."""
    files = []
    for edge in TMAP_EDGES:
        files += sorted((pepper / "tmap_loop" / edge).glob("*.png"), key=_number)
    if not files:
        return None
    folder = CACHE / "tmap_loop_frames"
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
    )


def load_sequences(data: Path, *, sim: bool = True) -> list[Sequence]:
    """Every sequence whose files exist (real ones under ``data``, sim fixtures in the repo)."""
    out: list[Sequence] = []
    if sim:
        for stem in ("office_pano", "campus_pano", "office_rgbd"):
            mcap = ROOT / "fixtures" / f"{stem}.mcap"
            csv = ROOT / "fixtures" / f"{stem}.truth.csv"
            if mcap.exists() and csv.exists():
                out.append(_sequence(f"sim_{stem}", _load_log(stem, mcap), csv, 5, "sim"))
    pepper = data / "pepper-qut-offlinetest"
    if (pepper / "imgs").is_dir():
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
    folder = _tmap_folder(pepper) if pepper.is_dir() else None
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
    rtab = data / "rtabmap-samples" / "samples"
    if rtab.is_dir():
        mcap = _imported("rtabmap_samples", rtab, image_glob="*.jpg")
        out.append(
            _sequence(
                "rtabmap_samples",
                _load_log("rtabmap_samples", mcap),
                TRUTH / "rtabmap_samples.csv",
                3,
                "real",
            )
        )
    kitchen = data / "7scenes-redkitchen-every4th"
    if (kitchen / "frames").is_dir():
        mcap = _imported(
            "7scenes_redkitchen",
            kitchen / "frames",
            image_glob="*.color.jpg",
            depth_glob="*.depth.png",
            intrinsics=kitchen / "camera-intrinsics.txt",
        )
        out.append(_sequence("7scenes_redkitchen", _load_log("7scenes", mcap), None, 5, "real"))
    return out
