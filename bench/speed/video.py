"""What a video camera costs topolog's reader, against the same frames as JPEG, in the same run.

Writes two MCAPs of ``--frames`` 640x480 frames at 30 Hz (the bundled rtabmap JPEGs resized, or
the 7-Scenes kitchen's under ``--data DIR``), cycled: ``sensor_msgs/msg/CompressedImage`` JPEG as
recorded, and ``foxglove_msgs/msg/CompressedVideo`` H.264 (libx264 ``ultrafast``, ``zerolatency``,
CRF 23, a keyframe every 30 frames: what a robot's compressed-video transport sends). It then times
:meth:`Recording.frames` on each, to gray at the GIST's 1/2 size as ``annotate`` reads a camera
(``gray=True, reduce=2``) and to full-size colour, and ``annotate --method place`` of each log
(to a sidecar, so the logs stay as written), and prints JSON: frames/s of each and the ratio
video / JPEG. A JPEG decodes in a pool (``--workers``, 2 by default); a video stream decodes
in order in one thread, whatever the workers. Needs PyAV (``pip install 'topolog[video]'``).

    python bench/speed/video.py [--frames 900] [--repeat 3] [--workers 2] [--data DIR]
"""

from __future__ import annotations

import argparse
import fractions
import functools
import json
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from common import JPEG_TOPIC, add_data_argument, best_of, jpeg_sources, write_jpeg_log

from topolog.recording import open_recording
from topolog.sim.writers import VIDEO_TYPE, McapRos2Writer

VIDEO_TOPIC = "/camera/h264"


def _h264(jpegs: list[bytes], frames: int) -> list[bytes]:
    import av

    context = av.CodecContext.create("libx264", "w")
    context.width, context.height, context.pix_fmt = 640, 480, "yuv420p"
    context.time_base = fractions.Fraction(1, 30)
    context.framerate = fractions.Fraction(30, 1)
    context.gop_size = 30
    context.max_b_frames = 0
    context.options = {"preset": "ultrafast", "tune": "zerolatency", "crf": "23"}
    rgb = [cv2.cvtColor(cv2.imdecode(np.frombuffer(j, np.uint8), cv2.IMREAD_COLOR),
                        cv2.COLOR_BGR2RGB) for j in jpegs]
    packets: list[bytes] = []
    for i in range(frames):
        picture = av.VideoFrame.from_ndarray(rgb[i % len(rgb)], format="rgb24")
        picture.pts = i
        packets += [bytes(p) for p in context.encode(picture)]
    packets += [bytes(p) for p in context.encode(None)]
    return packets


def _write_video_log(path: Path, packets: list[bytes]) -> None:
    """Write the packets as ``foxglove_msgs/msg/CompressedVideo`` with the simulator's writer."""
    writer = McapRos2Writer(path)
    t0 = 1_700_000_000_000_000_000
    for i, data in enumerate(packets):
        t = t0 + i * 33_333_333
        stamp = {"sec": t // 10**9, "nanosec": t % 10**9}
        writer.write(VIDEO_TOPIC, VIDEO_TYPE, {"timestamp": stamp, "frame_id": "camera",
                                              "data": data, "format": "h264"}, t)
    writer.close()


def _read(path: Path, topic: str, workers: int, gray: bool, reduce: int) -> int:
    n = 0
    with open_recording(path) as rec:
        for _frame in rec.frames(topic, depth=None, workers=workers, gray=gray, reduce=reduce):
            n += 1
    return n


def _annotate(path: Path) -> int:
    from topolog.annotate.job import annotate_log
    from topolog.pipeline import RunSpec

    result = annotate_log(path, RunSpec(method="place"), sidecar=True, overwrite=True,
                          progress=False)
    return sum(stream.n_frames for stream in result.streams)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=900)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    add_data_argument(parser)
    args = parser.parse_args()
    jpegs, where = jpeg_sources(args.data)
    report: dict[str, object] = {"frames": args.frames, "source": where,
                                 "workers": args.workers}
    with tempfile.TemporaryDirectory(prefix="topolog-bench-video-") as tmp:
        jpeg_log, video_log = Path(tmp) / "jpeg.mcap", Path(tmp) / "h264.mcap"
        write_jpeg_log(jpeg_log, jpegs, args.frames)
        packets = _h264(jpegs, args.frames)
        _write_video_log(video_log, packets)
        report["mean_bytes_per_frame"] = {
            "jpeg": round(sum(map(len, jpegs)) / len(jpegs)),
            "h264": round(sum(map(len, packets)) / len(packets)),
        }
        for label, gray, reduce in (("gray_half", True, 2), ("colour_full", False, 1)):
            rates = {}
            for name, path, topic in (("jpeg", jpeg_log, JPEG_TOPIC),
                                      ("h264", video_log, VIDEO_TOPIC)):
                read = functools.partial(_read, path, topic, args.workers, gray, reduce)
                seconds, n = best_of(read, args.repeat, warm=True)
                if n != args.frames:
                    print(f"video bench: {name} gave {n} of {args.frames} frames", file=sys.stderr)
                    sys.exit(1)
                rates[name] = round(n / seconds, 1)
            rates["ratio_h264_to_jpeg"] = round(rates["h264"] / rates["jpeg"], 3)
            report[label] = rates
        rates = {}
        for name, path in (("jpeg", jpeg_log), ("h264", video_log)):
            seconds, n = best_of(functools.partial(_annotate, path), args.repeat)
            rates[name] = round(n / seconds, 1)
        rates["ratio_h264_to_jpeg"] = round(rates["h264"] / rates["jpeg"], 3)
        report["annotate_place"] = rates
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
