"""One place on one place, in the simulator: each room of the office world, wandered for minutes.

Usage::

    python bench/accuracy/sim_rooms.py [--frames 3000] [--rate 10] [--cameras panoramic,rgbd]
                                       [--rooms lab,kitchen,...] [--seed 0] [--json FILE]

Issue 14's first target asks for at most 1 change point per 500 frames, one place node and no
revisit on every single-room sequence. The real one-place sequences of ``peers.py --variants``
last seconds to minutes; this script adds rooms a robot stays in for ``--frames`` frames: each
room of the built-in office world on its own (``topolog sim --world`` with the room alone and a
route of that room: the robot wanders to random points in it, pauses, spins on the spot), seen by
the sim's panoramic camera and by its perspective RGB-D camera (640x480, 63 degrees across, with
depth), no nuisances. Each log is annotated as a user would (``topolog annotate --json --method
all``, in a temporary folder) and the script prints, per room, camera and method, the change
points, the place-graph nodes and the revisits, and the change points per 500 frames.

It runs the CLI in subprocesses (``python -m topolog.cli``), so it measures the installed topolog
at its defaults. Runtime: about 1.5 minutes per room with the RGB-D camera and 40 s with the
panoramic one at the defaults (2 shared cores).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from topolog.sim.world import OFFICE

CAMERAS = ("panoramic", "rgbd")
METHODS = ("place", "gist", "bubble")


def room_world(name: str) -> dict[str, Any]:
    """Return the office world's room ``name`` alone, as a world whose route is that room."""
    place = next((p for p in OFFICE["places"] if p["name"] == name), None)
    if place is None:
        known = ", ".join(p["name"] for p in OFFICE["places"])
        raise SystemExit(f"sim_rooms.py: no room {name!r} in the office world (rooms: {known})")
    return {"name": f"office-{name}", "wall_height": OFFICE["wall_height"], "places": [place],
            "doors": [], "route": [name]}


def run(args: list[str]) -> str:
    """Run the topolog CLI; return its stdout (exit on failure, with its stderr)."""
    proc = subprocess.run([sys.executable, "-m", "topolog.cli", *args], capture_output=True,
                          text=True, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"sim_rooms.py: topolog {args[0]} failed: {proc.stderr.strip()}")
    return proc.stdout


def measure(room: str, camera: str, frames: int, rate: float, seed: int) -> dict[str, Any]:
    """Simulate one room with one camera, annotate it, and count what each method found."""
    with tempfile.TemporaryDirectory(prefix="topolog-sim-rooms-") as tmp:
        world = Path(tmp) / "room.json"
        world.write_text(json.dumps(room_world(room)))
        log = Path(tmp) / "room.mcap"
        run(["sim", str(log), "--world", str(world), "--frames", str(frames), "--rate",
             str(rate), "--camera-model", camera, "--nuisances", "none", "--compressed",
             "--seed", str(seed)])
        report = json.loads(run(["annotate", str(log), "--method", "all", "--no-progress",
                                 "--json"]))
    (stream,) = report["streams"]
    out: dict[str, Any] = {"room": room, "camera": camera, "frames": stream["frames"]}
    for method in METHODS:
        found = stream["methods"][method]
        changes = found["change_points"] if method != "bubble" else found["transitions"]
        out[method] = {
            "change_points": changes,
            "per_500_frames": round(500 * changes / max(stream["frames"], 1), 2),
            "nodes": found["places"],
            "revisits": found["revisits"],
        }
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=3000, help="frames per room (default 3000)")
    parser.add_argument("--rate", type=float, default=10.0, help="frame rate, Hz (default 10)")
    parser.add_argument("--cameras", default=",".join(CAMERAS), help="panoramic, rgbd or both")
    parser.add_argument("--rooms", default=",".join(p["name"] for p in OFFICE["places"]),
                        help="rooms of the office world (default: all five)")
    parser.add_argument("--seed", type=int, default=0, help="the sim's seed (default 0)")
    parser.add_argument("--json", type=Path, help="also write every figure to this file")
    args = parser.parse_args()
    cameras = [c for c in args.cameras.split(",") if c]
    if any(c not in CAMERAS for c in cameras):
        raise SystemExit(f"sim_rooms.py: --cameras takes {', '.join(CAMERAS)}")
    rows = []
    for camera in cameras:
        for room in [r for r in args.rooms.split(",") if r]:
            row = measure(room, camera, args.frames, args.rate, args.seed)
            rows.append(row)
            cells = "  ".join(
                f"{m} {row[m]['change_points']} cp / {row[m]['nodes']} nodes "
                f"({row[m]['revisits']} rev)" for m in METHODS
            )
            print(f"{camera:9s} {room:9s} {row['frames']} frames: {cells}", flush=True)
    summary = {
        camera: {
            m: {
                "rooms_with_a_change_point": sum(r[m]["change_points"] > 0 for r in rows
                                                 if r["camera"] == camera),
                "change_points": sum(r[m]["change_points"] for r in rows if r["camera"] == camera),
                "rooms_over_1_per_500": sum(r[m]["per_500_frames"] > 1 for r in rows
                                            if r["camera"] == camera),
            }
            for m in METHODS
        }
        for camera in cameras
    }
    result = {"frames": args.frames, "rate_hz": args.rate, "seed": args.seed, "rooms": rows,
              "summary": summary}
    print(json.dumps(summary, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
