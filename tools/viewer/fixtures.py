#!/usr/bin/env python3
"""Open every fixture's annotated output in the real viewer: the check a Foxglove user's view needs.

    python tools/viewer/fixtures.py [--out DIR] [--only NAME ...] [--readme-screenshots]

For each bundled fixture (``fixtures/``: the panoramic MCAP, the RGB-D MCAP with corrupt frames,
the campus MCAP, the ROS 1 bag and the rosbag2 bag, both converted to ``<name>.topolog.mcap``) it
runs ``topolog annotate`` into ``DIR`` (default ``${TMPDIR:-/tmp}/topolog-viewer-fixtures``),
``topolog layout`` on the output, the MCAP validator (``../shared/tools/mcap-validate``, when
present) and ``tools/viewer/check.py`` (Foxglove Studio 1.48's open-source core in headless
Chromium, seeks to 25/50/75 %), then prints one line per output: alerts (all / about ``/topolog``),
console errors about ``/topolog``, panels with data, layout series without data, and the verdict.
``DIR/summary.json`` holds the numbers, ``DIR/<name>/`` each run's screenshots and report.

With ``--readme-screenshots`` the two README screenshots are replaced by this run's:
``docs/images/foxglove-office_pano.png`` and ``docs/images/foxglove-office_rgbd.png`` (the 50 %
seek of the panoramic and of the RGB-D office logs).

Exit status: 0 every output passes, 1 findings, 2 the check cannot run here (no Chromium, node or
npm: the line says what to install). It takes 1-3 minutes per output; it is not part of the default
test run (``TOPOLOG_VIEWER_CHECK=1 pytest tests/channels/test_viewer.py`` runs it under pytest).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FIXTURES = ROOT / "fixtures"
VALIDATOR = ROOT.parent / "shared" / "tools" / "mcap-validate" / "run.sh"
#: fixture -> annotated output name (bags are converted)
OUTPUTS = {
    "office_pano.mcap": "office_pano.mcap",
    "office_rgbd.mcap": "office_rgbd.mcap",
    "campus_pano.mcap": "campus_pano.mcap",
    "office_ros1.bag": "office_ros1.topolog.mcap",
    "office_rosbag2": "office_rosbag2.topolog.mcap",
}
#: README screenshot -> (fixture, screenshot of its check)
README_SHOTS = {
    ROOT / "docs" / "images" / "foxglove-office_pano.png": ("office_pano.mcap", "seek50.png"),
    ROOT / "docs" / "images" / "foxglove-office_rgbd.png": ("office_rgbd.mcap", "seek50.png"),
}


def _run(cmd: list[str], **kw: object) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    return subprocess.run(cmd, capture_output=True, text=True, env=env, **kw)  # type: ignore[call-overload]


def _summary(report: dict) -> dict:
    panels = report.get("panels") or []
    return {
        "alerts": len(report.get("alerts") or []),
        "alerts_topolog": len(report.get("alertsMentioningTopolog") or []),
        "console_errors": sum(c["count"] for c in report.get("consoleErrors") or []),
        "console_errors_topolog": sum(
            c["count"] for c in report.get("consoleErrors") or [] if c.get("mentionsTopolog")
        ),
        "page_errors": len(report.get("pageErrors") or []),
        "panels": len(panels),
        "panels_with_data": sum(1 for p in panels if p.get("showsData")),
        "series_without_data": sorted(
            s for p in panels for s in p.get("seriesWithoutData") or []
        ),
        "passed": bool(report.get("passed")),
        "failures": report.get("failures") or [],
    }


def check_fixture(name: str, out: Path, args: argparse.Namespace) -> dict:
    """Annotate, lay out, validate and view one fixture; the numbers of its check."""
    folder = out / Path(name).stem
    folder.mkdir(parents=True, exist_ok=True)
    output = folder / OUTPUTS[name]
    py = sys.executable
    done = _run([py, "-m", "topolog", "annotate", str(FIXTURES / name), "--output", str(output),
                 "--force", "--no-progress"])
    if done.returncode != 0:
        return {"fixture": name, "error": f"annotate failed: {done.stderr.strip()[-300:]}"}
    layout = folder / "layout.json"
    done = _run([py, "-m", "topolog", "layout", str(output), "-o", str(layout)])
    if done.returncode != 0:
        return {"fixture": name, "error": f"layout failed: {done.stderr.strip()[-300:]}"}
    row: dict = {"fixture": name, "output": str(output), "layout": str(layout)}
    if VALIDATOR.exists() and shutil.which("npm"):
        done = _run(["bash", str(VALIDATOR), str(output), "--json-schemas"])
        row["mcap_validate"] = "OK" if done.returncode == 0 else (
            done.stdout.strip().splitlines() or ["?"])[-1]
    shots = folder / "viewer"
    cmd = [py, str(HERE / "check.py"), str(output), "--layout", str(layout), "--out", str(shots),
           "--json", "--quiet", "--timeout", str(args.timeout)]
    done = _run(cmd)
    row["viewer_exit"] = done.returncode
    if done.returncode == 2:
        row["error"] = (done.stderr.strip().splitlines() or ["viewer check could not run"])[-1]
        return row
    report = json.loads((shots / "report.json").read_text())
    row.update(_summary(report))
    row["screenshots"] = {k: v for k, v in (report.get("screenshots") or {}).items()
                          if k != "report"}
    return row


def _line(row: dict) -> str:
    if "error" in row:
        return f"{row['fixture']:18s} ERROR {row['error']}"
    series = len(row["series_without_data"])
    return (
        f"{row['fixture']:18s} {'PASS' if row['passed'] else 'FAIL'}  "
        f"alerts {row['alerts']} ({row['alerts_topolog']} about /topolog), "
        f"console errors about /topolog {row['console_errors_topolog']} "
        f"(all {row['console_errors']}), panels with data {row['panels_with_data']}/"
        f"{row['panels']}, series without data {series}, "
        f"mcap-validate {row.get('mcap_validate', 'not run')}"
    )


def main(argv: list[str] | None = None) -> int:
    """Check each fixture's output (all, or those of ``--only``) and print one line per output.

    Writes ``--out``/summary.json, and with ``--readme-screenshots`` the README screenshots.

    Parameters
    ----------
    argv
        Command-line arguments; None reads ``sys.argv``.

    Returns
    -------
    int
        Exit status: 0 every output passes, 1 findings, 2 the check cannot run here.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path,
                        default=Path(tempfile.gettempdir()) / "topolog-viewer-fixtures")
    parser.add_argument("--only", nargs="*", choices=sorted(OUTPUTS), default=None)
    parser.add_argument("--readme-screenshots", action="store_true",
                        help="replace docs/images/foxglove-*.png with this run's screenshots")
    parser.add_argument("--timeout", type=float, default=420, help="seconds per viewer run")
    args = parser.parse_args(argv)
    chromium = os.environ.get("CHROMIUM", "/usr/bin/chromium")
    if not os.access(chromium, os.X_OK) or shutil.which("node") is None:
        print(f"viewer fixtures: cannot run here: needs {chromium} (apt-get install chromium) "
              "and node/npm", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in args.only or list(OUTPUTS):
        if not (FIXTURES / name).exists():
            print(f"{name:18s} skipped: not in this checkout")
            continue
        row = check_fixture(name, args.out, args)
        rows.append(row)
        print(_line(row), flush=True)
        for failure in row.get("failures", []):
            print(f"    - {failure}", flush=True)
    (args.out / "summary.json").write_text(json.dumps(rows, indent=1) + "\n")
    if args.readme_screenshots:
        for target, (name, shot) in README_SHOTS.items():
            source = args.out / Path(name).stem / "viewer" / shot
            if source.is_file():
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(source, target)
                print(f"README screenshot {target.relative_to(ROOT)} <- {source}")
    if any("error" in r for r in rows):
        return 2 if all(r.get("viewer_exit") == 2 for r in rows if "error" in r) else 1
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
