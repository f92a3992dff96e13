"""The end-of-run summary of ``topolog annotate`` (text for people, a dict for scripts)."""

from __future__ import annotations

from typing import Any

from topolog.annotate.job import AnnotateResult
from topolog.pipeline.results import StreamResult
from topolog.recording.remote import describe_transfer


def _change_point_delays(stream: StreamResult) -> list[dict[str, Any]]:
    """Per change point: frame, time, and the online detection delay in frames and seconds."""
    rows = []
    times = stream.log_times
    for name, method in stream.methods.items():
        for cp in method.change_points:
            declared = min(cp.declared_at, stream.n_frames - 1)
            rows.append(
                {
                    "method": name,
                    "frame": int(stream.frame_indices[cp.index]),
                    "log_time_ns": int(cp.log_time),
                    "score": round(float(cp.score), 4),
                    "delay_frames": int(cp.delay),
                    "delay_s": round(float(times[declared] - times[cp.index]) / 1e9, 3),
                }
            )
    return rows


def summary_dict(result: AnnotateResult) -> dict[str, Any]:
    """Everything the text summary says, JSON-able."""
    streams = []
    for stream in result.streams:
        row: dict[str, Any] = {
            "topic": stream.topic,
            "frames": stream.n_frames,
            "stats": {k: int(v) for k, v in stream.stats.items()},
            "seconds": round(stream.wall_seconds, 3),
            "frames_per_s": round(stream.n_frames / max(stream.wall_seconds, 1e-9), 1),
            "methods": {
                name: {
                    "places": len(m.graph.nodes),
                    "revisits": len(m.graph.revisits),
                    "change_points": len(m.change_points),
                    "transitions": len(m.transitions),
                    "ignored": m.ignored_count,
                    "ignored_by_reason": m.ignored_reasons,
                    "notes": m.notes,
                }
                for name, m in stream.methods.items()
            },
            "change_points": _change_point_delays(stream),
        }
        if stream.realtime is not None:
            row["realtime"] = stream.realtime.summary()
        streams.append(row)
    remote = {} if result.transfer is None else {"remote": result.transfer}
    return remote | {
        "input": str(result.input),
        "output": str(result.output),
        "in_place": result.output == result.input,
        "skipped": result.skipped,
        "sidecar": result.sidecar,
        "notes": result.notes,
        "totals": result.totals(),
        "streams": streams,
    }


def _count(n: int, noun: str) -> str:
    """``1 place``, ``2 places``: ``noun`` is the singular; its plural adds an s."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _reasons(counts: dict[str, int]) -> str:
    """`` (25 blurred, 3 non-finite descriptor)``, or nothing when no frame was ignored."""
    return f" ({', '.join(f'{n} {reason}' for reason, n in counts.items())})" if counts else ""


def format_summary(result: AnnotateResult) -> str:
    """Return a short human summary of one run."""
    data = summary_dict(result)
    if result.skipped:
        return f"{result.input}: already annotated with these parameters; skipped"
    lines = []
    for row in data["streams"]:
        stats = row["stats"]
        lines.append(
            f"{row['topic']}: {row['frames']} frames decoded, "
            f"{stats.get('frames_skipped', 0)} skipped as corrupt, "
            f"{stats.get('depth_unmatched', 0)} without depth "
            f"({stats.get('messages_read', row['frames'])} messages read), "
            f"{row['seconds']:.1f} s ({row['frames_per_s']:.0f} frames/s)"
        )
        for name, m in row["methods"].items():
            counts = ", ".join(_count(m[key], noun) for key, noun in (
                ("places", "place"), ("revisits", "revisit"), ("change_points", "change point"),
                ("transitions", "transition"), ("ignored", "ignored frame")))
            lines.append(f"  {name:<6} {counts}{_reasons(m['ignored_by_reason'])}")
            for note in m["notes"]:
                lines.append(f"         note: {note}")
        if "realtime" in row:
            rt = row["realtime"]
            late = int(rt["busy_arrivals"])
            kept = "kept up" if rt["kept_up"] else (
                f"fell behind ({late} frame{'' if late == 1 else 's'} arrived while one was in "
                "work)")
            lines.append(
                f"  realtime x{rt['speed']:g}: latency median {rt['latency_median_ms']:.1f} ms, "
                f"p99 {rt['latency_p99_ms']:.1f} ms, {kept}"
            )
            for cp in row["change_points"]:
                lines.append(
                    f"    {cp['method']} change at frame {cp['frame']}: declared "
                    f"{cp['delay_frames']} frames ({cp['delay_s']:.2f} s) later"
                )
    where = ("appended in place to" if data["in_place"] else
             "written to the sidecar" if result.sidecar else "written to")
    if result.transfer is not None:
        lines.append(describe_transfer(result.transfer))
    lines.append(f"annotations {where} {data['output']} in {result.wall_seconds:.1f} s")
    return "\n".join(lines)
