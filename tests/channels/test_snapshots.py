"""The place graph's snapshots, one per segment, as the file and the live run draw them."""

from __future__ import annotations

from tests.paths import FIXTURES
from topolog.channels.write import graph_snapshots, layout_graph
from topolog.pipeline import run_stream
from topolog.recording import open_recording


def test_snapshots_since_a_segment_are_the_tail_of_all_snapshots() -> None:
    """A live run draws only the new segments' snapshots: they must be those of the whole list."""
    with open_recording(FIXTURES / "office_pano.mcap") as recording:
        info = next(s for s in recording.streams() if not s.is_depth)
        stream = run_stream(recording, info, methods=["gist"])
    graph = stream.methods["gist"].graph
    layout = layout_graph(graph, stream.stamps, None)
    every = graph_snapshots(graph, layout)
    assert len(every) > 3 and graph.revisits, "a loop with revisits"
    for since in (0, 1, len(every) // 2, len(every) - 1, len(every)):
        assert graph_snapshots(graph, layout, since=since) == every[since:]
