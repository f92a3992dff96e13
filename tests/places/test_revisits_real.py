"""Revisits on a real loop: the rtabmap corridor sequence (84 frames; frames 41-84 revisit 1-44).

The bundled truth (``samples_GT.bmp``, 84 x 84) marks loop-closure pairs. The place graph built by
the pipeline at its defaults must merge some later segment into the node of the place it revisits,
and its "same node" pairs must be right more often than pairs drawn at random.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from tests.paths import FIXTURES
from topolog.pipeline import run_stream
from topolog.recording import open_recording
from topolog.recording.importer import import_folder

RTABMAP = FIXTURES / "real" / "rtabmap"


def test_the_corridor_loop_is_closed(tmp_path: Path) -> None:
    log = tmp_path / "rtabmap.mcap"
    import_folder(RTABMAP / "samples", log, rate_hz=1.0, compressed=True)
    with open_recording(log) as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["gist"])
    graph = stream.methods["gist"].graph
    assert stream.n_frames == 84
    labels = graph.frame_labels(84)

    truth = cv2.imread(str(RTABMAP / "samples_GT.bmp"), cv2.IMREAD_GRAYSCALE) > 0
    assert truth.shape == (84, 84) and truth[40:, :44].any()
    near = truth | np.roll(truth, 1, axis=1) | np.roll(truth, -1, axis=1)
    for shift in (2, 3):  # a segment boundary is only known to a few frames
        near |= np.roll(truth, shift, axis=1) | np.roll(truth, -shift, axis=1)

    # A revisit: a segment of the second pass merged into a node first seen in the first pass,
    # and the truth says most of its frames close a loop with that node's first-pass frames.
    correct = []
    for revisit in graph.revisits:
        node = graph.nodes[revisit.node]
        first = node.segments[0]
        later = range(revisit.segment.start, revisit.segment.end + 1)
        if revisit.segment.start < 40 or first.end >= 40:
            continue
        hits = [near[f, first.start : first.end + 1].any() for f in later]
        if np.mean(hits) > 0.5:
            correct.append(revisit)
    assert correct, f"no correct revisit among {graph.revisits}"
    assert graph.has_cycle()

    same = (labels[:, None] == labels[None, :]) & (labels[:, None] >= 0)
    claimed = same[40:, :40]
    precision = (claimed & near[40:, :40]).sum() / max(claimed.sum(), 1)
    chance = near[40:, :40].mean()  # the precision of "same node" pairs drawn at random
    assert precision > 1.3 * chance, (precision, chance)
