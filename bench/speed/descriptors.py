"""Descriptor speed on one core, as ratios to a 640x480 JPEG decode measured in the same run.

Run: ``python bench/speed/descriptors.py [IMAGE.jpg]`` (default: a seeded synthetic scene). Prints
JSON. Not a test: absolute numbers drift with machine load; compare the ratios.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import functools  # noqa: E402
import json  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from common import best_of, fail  # noqa: E402

from topolog.camera import CameraModel  # noqa: E402
from topolog.descriptors import BubbleSpace, PanoramicGist, panoramic_gist  # noqa: E402
from topolog.recording.frames import Frame  # noqa: E402

cv2.setNumThreads(1)


def _best_of(fn: Callable[[], object], number: int = 50) -> float:
    """Best mean seconds per call over 5 runs of ``number`` calls, after one untimed call."""
    return best_of(fn, 5, number=number, warm=True)[0]


def _scene(image: Path | None) -> np.ndarray:
    if image is not None:
        if not image.is_file():
            fail(f"{image}: no such file")
        bgr = cv2.imread(str(image), cv2.IMREAD_COLOR)
        if bgr is None:
            fail(f"{image}: not an image OpenCV can read")
        return cv2.cvtColor(
            cv2.resize(bgr, (640, 480), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB
        )
    rng = np.random.default_rng(0)
    noise = rng.integers(0, 256, (120, 160, 3)).astype(np.uint8)
    return cv2.resize(cv2.GaussianBlur(noise, (0, 0), 1.5), (640, 480))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "image", nargs="?", type=Path, help="a photo (resized to 640x480); default: synthetic"
    )
    rgb = _scene(parser.parse_args().image)
    ok, jpeg = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 90]
    )
    assert ok
    decode_colour = _best_of(lambda: cv2.imdecode(jpeg, cv2.IMREAD_COLOR))
    decode_gray = _best_of(lambda: cv2.imdecode(jpeg, cv2.IMREAD_GRAYSCALE))
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.5, 4.0, (480, 640)).astype(np.float32)
    k = np.array([[585.0, 0, 320], [0, 585.0, 240], [0, 0, 1]])
    results = []

    def add(name: str, size: str, seconds: float, published_ms: float) -> None:
        results.append(
            {
                "descriptor": name,
                "input": size,
                "ms_per_frame": round(seconds * 1e3, 4),
                "frames_per_s": round(1.0 / seconds, 1),
                "ratio_to_jpeg_decode_colour": round(seconds / decode_colour, 3),
                "ratio_to_jpeg_decode_gray": round(seconds / decode_gray, 3),
                "speedup_vs_published": round(published_ms / (seconds * 1e3), 1),
            }
        )

    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    for rows, cols in ((64, 128), (128, 256), (256, 512)):
        small = cv2.resize(gray, (cols, rows), interpolation=cv2.INTER_AREA)
        add(
            "panoramic_gist",
            f"{rows}x{cols} gray",
            _best_of(functools.partial(panoramic_gist, small)),
            80.0,
        )
    gist = PanoramicGist()
    frame = Frame(0, "/cam", 0, 0, rgb, None, None)
    add(
        "PanoramicGist.compute (RGB->gray, resize to 128x256)",
        "480x640 RGB",
        _best_of(lambda: gist.compute(frame.gray)),  # Frame.gray: the RGB->gray conversion
        80.0,
    )

    bubble = BubbleSpace()
    pano = cv2.resize(rgb, (128, 64), interpolation=cv2.INTER_AREA)
    pano_depth = cv2.resize(depth, (128, 64), interpolation=cv2.INTER_AREA)
    persp = CameraModel(640, 480, K=k)
    for name, size, args, number in (
        (
            "BubbleSpace panorama at its 64x128 grid",
            "64x128 RGB+depth",
            (pano, pano_depth, CameraModel(128, 64, panoramic=True)),
            50,
        ),
        ("BubbleSpace perspective (K), full frame", "480x640 RGB+depth", (rgb, depth, persp), 20),
        ("BubbleSpace perspective (K), no depth", "480x640 RGB", (rgb, None, persp), 20),
    ):
        seconds = _best_of(functools.partial(bubble.compute, *args), number=number)
        add(name, size, seconds, 300.0)

    print(
        json.dumps(
            {
                "jpeg_640x480_decode_ms": {
                    "colour": round(decode_colour * 1e3, 4),
                    "gray": round(decode_gray * 1e3, 4),
                },
                "threads": 1,
                "results": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
