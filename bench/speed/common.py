"""What the speed benches share: paths in the repository, ``--data``, timers and JPEG logs.

The scripts beside this file import it as ``common``: Python puts a script's own folder first on
``sys.path``, so ``python bench/speed/<script>.py`` finds it from any working directory (run the
scripts as files; see ``bench/README.md``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "fixtures"
#: 84 real corridor JPEGs (512x384) bundled with the repository (fixtures/THIRD_PARTY.md)
RTABMAP_JPEGS = FIXTURES / "real" / "rtabmap" / "samples"
#: the 7-Scenes kitchen colour frames (640x480 JPEGs) inside a ``--data`` folder
SEVEN_SCENES = "7scenes-redkitchen-every4th/frames"
JPEG_TOPIC = "/camera/image/compressed"


def fail(message: str) -> NoReturn:
    """One line on stderr, exit status 2 (as argparse does for a bad argument)."""
    print(f"{Path(sys.argv[0]).name}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


def add_data_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        type=Path,
        metavar="DIR",
        help=f"folder holding {SEVEN_SCENES}/ (real 640x480 JPEGs); default: the rtabmap JPEGs "
        "bundled in fixtures/real/rtabmap, resized to 640x480",
    )


def jpeg_sources(data: Path | None) -> tuple[list[bytes], str]:
    """640x480 JPEG payloads to cycle through, and where they come from.

    With ``data``: the 7-Scenes kitchen colour frames under it, as recorded (one line and exit 2
    when they are not there). Without: the bundled rtabmap frames, resized to 640x480 and
    re-encoded at quality 90.
    """
    if data is None:
        folder, pattern = RTABMAP_JPEGS, "*.jpg"
    elif not data.is_dir():
        fail(f"--data {data}: no such folder")
    else:
        folder, pattern = data / SEVEN_SCENES, "*.color.jpg"
    files = sorted(folder.glob(pattern))
    if not files:
        fail(f"no {pattern} in {folder}")
    out = []
    for path in files:
        raw = path.read_bytes()
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            fail(f"{path}: not a JPEG")
        if img.shape[:2] == (480, 640):
            out.append(raw)
        else:
            img = cv2.resize(img, (640, 480), interpolation=cv2.INTER_AREA)
            out.append(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes())
    where = f"{folder.relative_to(REPO)} (resized)" if data is None else str(folder)
    return out, f"{where}: {len(out)} JPEGs cycled"


def write_jpeg_log(
    path: Path,
    jpegs: list[bytes],
    frames: int,
    *,
    compression: Any = None,
    filler_bytes: int = 0,
) -> None:
    """Write ``frames`` JPEG ``sensor_msgs/msg/CompressedImage`` frames at 30 Hz and fsync the file.

    They go on :data:`JPEG_TOPIC`, plus ``filler_bytes`` of messages on another topic in chunks of
    their own. The file is synced because the benches time reading or appending, not the flush of a
    fresh log.

    ``compression``: an ``mcap.writer.CompressionType`` for the chunks (default: uncompressed, as
    ``ros2 bag`` records JPEG streams).
    """
    from mcap.writer import CompressionType, Writer

    from topolog.recording import ros2msgs

    t0 = 1_700_000_000_000_000_000
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE if compression is None else compression)
        w.start(profile="ros2", library="topolog-bench")
        sid = w.register_schema(
            "sensor_msgs/msg/CompressedImage", "ros2msg", ros2msgs.COMPRESSED_MSG.encode()
        )
        cid = w.register_channel(JPEG_TOPIC, "cdr", sid)
        for i in range(frames):
            t = t0 + i * 33_333_333
            data = ros2msgs.encode_compressed(t, "camera", "jpeg", jpegs[i % len(jpegs)])
            w.add_message(cid, t, data, t, i)
        if filler_bytes:
            blob = w.register_schema("topolog_bench/Filler", "ros2msg", b"uint8[] data")
            fid = w.register_channel("/filler", "cdr", blob)
            block = np.random.default_rng(0).bytes(4 << 20)
            # After the camera frames in log time: the writer keeps it out of the camera chunks.
            t = t0 + frames * 33_333_333
            for i in range(filler_bytes // len(block)):
                w.add_message(fid, t + i, block, t + i, i)
        w.finish()
        f.flush()
        os.fsync(f.fileno())


def best_of(
    fn: Callable[[], Any], repeat: int = 5, *, number: int = 1, warm: bool = False
) -> tuple[float, Any]:
    """Return the fastest mean seconds per call over ``repeat`` runs, and the last call's result.

    Each run makes ``number`` calls; the fastest is the least disturbed by other load. ``warm``:
    one untimed call first.
    """
    result = fn() if warm else None
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter()
        for _ in range(number):
            result = fn()
        best = min(best, (time.perf_counter() - start) / number)
    return best, result
