#!/usr/bin/env python3
"""Headless real-viewer check: open an MCAP in Foxglove Studio's open-source core and report.

    python tools/viewer/check.py FILE.mcap --layout LAYOUT.json --out DIR [--json]
    python tools/viewer/check.py --ws ws://127.0.0.1:8765 --layout LAYOUT.json --out DIR

Runs @foxglove/studio-base 1.48.0 (the open-source Studio core, installed from npm on first use
into a cache folder) in Debian's /usr/bin/chromium through playwright-core. A loopback HTTP server
serves the shell page, the bundle, the MCAP (with HTTP Range support) and the layout. The page
opens the file with the layout as Studio's current layout, waits until the log has loaded, seeks
to 25 %, 50 % and 75 % and saves DIR/seek25.png, DIR/seek50.png, DIR/seek75.png (plus
DIR/loaded.png and DIR/problems.png). It collects every problem Studio's player reports (the
"Problems" tab), every toast, every error given to Studio's reportError, every console error and
page error, and per panel whether it shows data.

Exit status: 0 = no alert, no page error, no console error about a /topolog channel, and every
panel (and every Plot / State Transitions series) shows data; 1 = otherwise; 2 = could not run.
With --json the report is also written to DIR/report.json.

Environment: TOPOLOG_VIEWER_CACHE (npm cache folder, default /tmp/topolog-viewer-cache),
CHROMIUM (default /usr/bin/chromium).
"""

from __future__ import annotations

import argparse
import collections
import hashlib
import json
import os
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from serve import ViewerServer  # noqa: E402

STUDIO_VERSION = "1.48.0"
DEFAULT_CACHE = Path(os.environ.get("TOPOLOG_VIEWER_CACHE", "/tmp/topolog-viewer-cache"))
DEFAULT_CHROMIUM = os.environ.get("CHROMIUM", "/usr/bin/chromium")


class CannotRun(Exception):
    """The check could not run (missing tool, failed install); exit 2 with this one line."""


# ---------------------------------------------------------------------------------------------
# npm dependencies, installed once into a cache folder (the repo folder may be read-only)


def ensure_npm_deps(cache: Path, log) -> Path:
    """Install the viewer's npm packages into `cache`, unless the install there is current.

    It is current when studio-base's bundle is there and ``cache/.installed`` holds the SHA-256 of
    this folder's package.json and package-lock.json; otherwise they are copied in and ``npm ci``
    (``npm install`` without a lock file) runs there.

    Parameters
    ----------
    cache
        The npm install folder (``node_modules/`` ends up in it).
    log
        Called with one progress line (str) before a fresh install.

    Returns
    -------
    Path
        `cache`.

    Raises
    ------
    CannotRun
        npm is not on PATH, or the install failed or left no studio-base bundle.
    """
    manifest = [HERE / "package.json"] + (
        [HERE / "package-lock.json"] if (HERE / "package-lock.json").exists() else []
    )
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in manifest)).hexdigest()
    stamp = cache / ".installed"
    needed = cache / "node_modules/@foxglove/studio-base/assets/index.js"
    if needed.is_file() and stamp.is_file() and stamp.read_text().strip() == digest:
        return cache
    npm = shutil.which("npm")
    if npm is None:
        raise CannotRun("npm not found: install Node.js and npm (apt-get install nodejs npm)")
    cache.mkdir(parents=True, exist_ok=True)
    for p in manifest:
        shutil.copy2(p, cache / p.name)
    cmd = [
        npm,
        "ci" if (cache / "package-lock.json").exists() else "install",
        "--no-audit",
        "--no-fund",
        "--loglevel=error",
    ]
    log(f"installing npm packages into {cache} ({' '.join(cmd[1:2])}, ~40 MB, once)")
    proc = subprocess.run(cmd, cwd=cache, capture_output=True, text=True)
    if proc.returncode != 0 or not needed.is_file():
        tail = (proc.stderr or proc.stdout).strip().splitlines()[-1:] or ["?"]
        raise CannotRun(f"npm install failed in {cache}: {tail[0]}")
    stamp.write_text(digest + "\n")
    return cache


# ---------------------------------------------------------------------------------------------
# channel ids -> topics from the MCAP summary (stdlib), to attribute "channel N" messages


def mcap_channels(path: Path) -> dict[int, str]:
    """Channel id -> topic from an MCAP file's summary section; {} when there is none."""
    return {cid: ch["topic"] for cid, ch in mcap_summary(path)[0].items()}


def mcap_summary(path: Path) -> tuple[dict[int, dict], dict[int, dict]]:
    """(channels, schemas) from an MCAP file's summary section; ({}, {}) when there is none."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            size = f.tell()
            if size < 8 + 37:
                return {}, {}
            f.seek(size - 37)
            tail = f.read(37)
            if tail[-8:] != b"\x89MCAP0\r\n" or tail[0] != 0x02:
                return {}, {}
            summary_start = struct.unpack_from("<Q", tail, 9)[0]
            if summary_start == 0:
                return {}, {}
            f.seek(summary_start)
            summary = f.read(size - 37 - summary_start)
    except OSError:
        return {}, {}

    def string(buf: bytes, at: int) -> tuple[str, int]:
        (n,) = struct.unpack_from("<I", buf, at)
        return buf[at + 4 : at + 4 + n].decode("utf-8", "replace"), at + 4 + n

    channels: dict[int, dict] = {}
    schemas: dict[int, dict] = {}
    i = 0
    try:
        while i + 9 <= len(summary):
            op = summary[i]
            (length,) = struct.unpack_from("<Q", summary, i + 1)
            body = summary[i + 9 : i + 9 + length]
            i += 9 + length
            if op == 0x03:  # Schema: id u16, name, encoding, data (u32 length)
                (sid,) = struct.unpack_from("<H", body, 0)
                name, at = string(body, 2)
                enc, at = string(body, at)
                (n,) = struct.unpack_from("<I", body, at)
                schemas[sid] = {"name": name, "encoding": enc, "data": body[at + 4 : at + 4 + n]}
            elif op == 0x04:  # Channel: id u16, schema_id u16, topic, message_encoding, metadata
                cid, sid = struct.unpack_from("<HH", body, 0)
                topic, at = string(body, 4)
                menc, at = string(body, at)
                channels[cid] = {"topic": topic, "schemaId": sid, "messageEncoding": menc}
    except struct.error:
        pass
    return channels, schemas


def _js(value) -> str:
    """JSON.stringify as a JS template literal prints it (undefined for a missing key)."""
    return "undefined" if value is _MISSING else json.dumps(value, separators=(",", ":"))


_MISSING = object()


def lint_json_schema(schema, type_name: str) -> list[str]:
    """List every place where studio-base 1.48's parseJsonSchema would throw on `schema`.

    Studio's parser (mcap-support/src/parseJsonSchema.ts) stops at the first and drops the
    channel; this goes through the whole schema. Messages match Studio's; where Studio fails with
    a bare TypeError instead, the message names it in parentheses.

    Parameters
    ----------
    schema
        The channel's JSON schema, parsed.
    type_name
        The schema's name; nested object types are named ``type_name.key`` as Studio does.

    Returns
    -------
    list of str
        One message per problem; empty when Studio parses the schema.
    """
    issues: list[str] = []

    def walk(sch, tname: str, keypath: list[str]) -> None:
        if not isinstance(sch, dict) or sch.get("type") != "object":
            got = sch.get("type", _MISSING) if isinstance(sch, dict) else sch
            issues.append(f'Expected "type": "object" for schema {tname}, got {_js(got)}')
            return
        props = sch.get("properties")
        if not isinstance(props, dict):
            where = ".".join(keypath) or tname
            issues.append(
                f'{where}: object schema without "properties" '
                "(Studio: Cannot convert undefined or null to object)"
            )
            return
        for name, fs in props.items():
            kp = keypath + [name]
            p = ".".join(kp)
            fs = fs if isinstance(fs, dict) else {}
            if isinstance(fs.get("oneOf"), list):
                if not all(
                    isinstance(a, dict)
                    and isinstance(a.get("const"), (int, float))
                    and not isinstance(a.get("const"), bool)
                    for a in fs["oneOf"]
                ):
                    issues.append(
                        f"Unsupported type for {p}: oneOf alternatives must have number values"
                    )
                continue
            t = fs.get("type", _MISSING)
            if t == "boolean" or t in ("number", "integer"):
                continue
            if t == "string":
                ce = fs.get("contentEncoding", _MISSING)
                if ce is not _MISSING and ce != "base64":
                    issues.append(f"Unsupported contentEncoding {_js(ce)} in {p}")
            elif t == "object":
                walk(fs, f"{tname}.{name}", kp)
            elif t == "array":
                item = fs.get("items")
                if not isinstance(item, dict):
                    issues.append(
                        f"{p}: array without an \"items\" object (Studio: TypeError reading 'type')"
                    )
                    continue
                it = item.get("type", _MISSING)
                if it == "boolean" or it in ("number", "integer"):
                    continue
                if it == "string":
                    if item.get("contentEncoding") is not None:
                        issues.append(
                            f"Unsupported contentEncoding {_js(item['contentEncoding'])} "
                            f"for array item {p}"
                        )
                elif it == "object":
                    walk(item, f"{tname}.{name}", kp)
                else:
                    issues.append(f"Unsupported type {_js(it)} for array item {p}")
            else:
                issues.append(f"Unsupported type {_js(t)} for {p}")

    walk(schema, type_name, [])
    return issues


def lint_file_schemas(path: Path) -> list[dict]:
    """Lint the schema of every json-encoded channel in an MCAP file (see `lint_json_schema`).

    Returns
    -------
    list of dict
        Per channel with issues, in channel-id order: ``channel`` (id), ``topic``, ``schema``
        (name) and ``issues`` (messages). A schema encoding other than jsonschema, or schema data
        that is not JSON, is an issue too; channels without a schema give nothing.
    """
    out = []
    channels, schemas = mcap_summary(path)
    for cid, ch in sorted(channels.items()):
        if ch["messageEncoding"] != "json":
            continue
        sch = schemas.get(ch["schemaId"])
        if sch is None:
            continue
        if sch["encoding"] != "jsonschema":
            issues = [
                f"Message encoding json with schema encoding '{sch['encoding']}' is not supported"
            ]
        else:
            try:
                issues = (
                    lint_json_schema(json.loads(sch["data"]), sch["name"]) if sch["data"] else []
                )
            except ValueError as e:
                issues = [f"schema is not JSON: {e}"]
        if issues:
            out.append(
                {"channel": cid, "topic": ch["topic"], "schema": sch["name"], "issues": issues}
            )
    return out


# ---------------------------------------------------------------------------------------------
# analysis of what the page reported


def _channel_refs(text: str) -> set[int]:
    return {int(m) for m in re.findall(r"channel:? (\d+)", text)}


class Attributor:
    """Find the topics that a console or alert text is about, from topic names and channel ids.

    Parameters
    ----------
    channels
        Channel id -> topic, from the MCAP summary (may be empty).
    texts
        Studio's messages; the "topic X (channel N)" and "channel: N on topic: X" pairs in them
        add the channel ids that `channels` lacks.
    """

    def __init__(self, channels: dict[int, str], texts: list[str]):
        self.channels = dict(channels)
        # Studio's own messages name topic and channel together; learn from them as well.
        for t in texts:
            for topic, cid in re.findall(r"topic:? (\S+?) \(channel (\d+)\)", t):
                self.channels.setdefault(int(cid), topic)
            for cid, topic in re.findall(r"channel: (\d+) on topic: (\S+)", t):
                self.channels.setdefault(int(cid), topic)

    def topics_of(self, text: str) -> list[str]:
        """Return, sorted, the ``/topolog`` topics `text` names and those of its channel ids."""
        # whole topic names only: Studio's logger cuts long values with "…"
        topics = {
            m.group(0)
            for m in re.finditer(r"/topolog[^\s\"',)\]}…]*(?!…)", text)
            if not text[m.end() : m.end() + 1] == "…"
        }
        for cid in _channel_refs(text):
            if cid in self.channels:
                topics.add(self.channels[cid])
        return sorted(topics)

    def mentions_topolog(self, text: str) -> bool:
        """Return whether `text` names ``/topolog`` or a channel of a ``/topolog`` topic."""
        return "/topolog" in text or any(t.startswith("/topolog") for t in self.topics_of(text))


def _norm_console(text: str) -> str:
    return re.sub(r"0x[0-9a-f]{6,}", "0x…", text)


SETTINGS_ERROR = re.compile(r"^\[([A-Za-z]+(?: > [^\]]+)*)\] \S")
PLOT_MIN_COLORED_PX = 30
#: pixels of State Transitions' grey (its colour for a topic's first value) that make a bar: a log
#: with one place shows only that (measured: ~9000 px for two rows, ~1600 of grey segments beside
#: coloured ones on a log with many places)
STATE_MIN_GREY_PX = 3000
THREE_D_MIN_COLORED_PX = 20
THREE_D_MIN_NONBG_PX = 300
IMAGE_MIN_NONBG_FRACTION = 0.02


def panel_verdict(p: dict) -> tuple[bool, str]:
    """Decide whether a panel, at one moment, shows data.

    Parameters
    ----------
    p
        The panel as the page measured it: ``type`` and, as available, ``placeholders`` (texts
        shown instead of data), ``pixels`` (``colored``, ``stateGrey``, ``nonBackground``,
        ``counted``), ``logRows`` and ``textSample``.

    Returns
    -------
    tuple of (bool, str)
        The verdict and its evidence, e.g. "412 coloured chart pixels" or a placeholder's text.
    """
    ph = p.get("placeholders") or []
    hard = [
        x
        for x in ph
        if x.startswith(("Unknown panel type", "This panel encountered", "Something went wrong"))
    ]
    if hard:
        return False, hard[0]
    px = p.get("pixels") or {}
    t = p["type"]
    if t == "RosOut":
        n = p.get("logRows", 0)
        return n > 0, f"{n} log rows" + (f"; {ph[0]}" if ph else "")
    if t == "StateTransitions":
        c, g = px.get("colored", 0), px.get("stateGrey", 0)
        ok = c >= PLOT_MIN_COLORED_PX or g >= STATE_MIN_GREY_PX
        return ok, f"{c} coloured / {g} state-grey chart pixels" + (f"; {ph[0]}" if ph else "")
    if t == "Plot":
        c = px.get("colored", 0)
        return c >= PLOT_MIN_COLORED_PX, f"{c} coloured chart pixels" + (f"; {ph[0]}" if ph else "")
    if t == "3D":
        c, nb = px.get("colored", 0), px.get("nonBackground", 0)
        ok = c >= THREE_D_MIN_COLORED_PX or nb >= THREE_D_MIN_NONBG_PX
        return ok, f"{c} coloured / {nb} non-background scene pixels" + (f"; {ph[0]}" if ph else "")
    if t in ("Image", "ImageViewPanel"):
        waiting = [x for x in ph if x.startswith(("Waiting for", "Select a topic", "No "))]
        frac = px.get("nonBackground", 0) / max(1, px.get("counted", 0))
        ok = not waiting and frac >= IMAGE_MIN_NONBG_FRACTION
        return ok, (waiting[0] if waiting else f"{frac:.0%} of the canvas drawn")
    if ph:
        return False, ph[0]
    nb = px.get("nonBackground")
    if nb is not None:
        return nb > 0, f"{nb} non-background pixels"
    return bool((p.get("textSample") or "").strip()), "text content"


def _diff(a, b, prefix=""):
    """List the changes from `a` (the layout given) to `b` (the layout as Studio holds it).

    One line per difference, at dotted key paths: "removed KEY", "added KEY = JSON" or
    "changed KEY: OLD -> NEW" (JSON cut to 120 and 80 characters).
    """
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            p = f"{prefix}.{k}" if prefix else str(k)
            if k not in b:
                out.append(f"removed {p}")
            elif k not in a:
                out.append(f"added {p} = {json.dumps(b[k])[:120]}")
            else:
                out.extend(_diff(a[k], b[k], p))
    elif a != b:
        out.append(f"changed {prefix}: {json.dumps(a)[:80]} -> {json.dumps(b)[:80]}")
    return out


def analyse(raw: dict, *, file: Path | None, layout_path: Path | None, layout: dict | None) -> dict:
    """Turn the page's raw record of a run into the report.

    Parameters
    ----------
    raw
        What check.mjs wrote to raw.json: problems, toasts, console messages, panel measurements
        at load and at each seek, the layout as Studio holds it, and so on.
    file
        The MCAP opened, to name channel ids by topic and to lint its JSON schemas; None for --ws.
    layout_path
        The layout file given, as the report names it.
    layout
        That layout, parsed: each panel's config is compared with the one Studio holds (and
        stands in for it when Studio holds none); None without --layout.

    Returns
    -------
    dict
        The report (what --json writes): alerts, console errors and warnings (deduplicated), page
        errors, per-panel verdicts and series, seeks, screenshots, the schema lint, ``failures``
        (the findings) and ``passed`` (no findings).
    """
    problems = raw.get("allProblems") or []
    toasts = raw.get("toasts") or []
    reported = raw.get("reportedErrors") or []
    page_errors = raw.get("pageErrors") or []
    console = raw.get("consoleMessages") or []
    texts = [p.get("message", "") for p in problems] + [m["text"] for m in console]
    attr = Attributor(mcap_channels(file) if file else {}, texts)

    alerts = []
    for p in problems:
        text = p["message"]
        alerts.append(
            {
                "kind": "problem",
                "severity": p.get("severity"),
                "text": text,
                **({"detail": p["error"]} if p.get("error") and p["error"] not in text else {}),
                **({"tip": p["tip"]} if p.get("tip") else {}),
            }
        )
    for t in toasts:
        alerts.append({"kind": "toast", "severity": t.get("variant"), "text": t.get("text", "")})
    for r in reported:
        alerts.append({"kind": "reportError", "severity": "error", "text": r.get("message", "")})
    # The 3D and Image panels show errors in their settings tree; Studio logs each one once, as a
    # console warning "[general > followTf] Frame ... not found" (LayerErrors.add).
    seen_settings = set()
    for m in console:
        mm = SETTINGS_ERROR.match(m["text"]) if m["type"] == "warning" else None
        if mm and m["text"] not in seen_settings:
            seen_settings.add(m["text"])
            alerts.append(
                {
                    "kind": "panel-settings-raised",
                    "severity": "error",
                    "text": m["text"],
                    "detail": "3D/Image panel settings-tree error, logged by Studio when raised",
                }
            )
    for entry in raw.get("panelSettingsErrors") or []:
        for text in entry.get("errors") or []:
            alerts.append(
                {
                    "kind": "panel-settings",
                    "severity": "error",
                    "text": f"{entry['id']}: {text}",
                    "detail": "still shown in the panel's settings tree at the end of the run",
                }
            )
    for a in alerts:
        a["topics"] = attr.topics_of(a["text"] + " " + a.get("detail", ""))
        a["mentionsTopolog"] = "/topolog" in a["text"] or any(
            t.startswith("/topolog") for t in a["topics"]
        )

    def dedupe(kinds):
        c = collections.Counter()
        src = {}
        for m in console:
            if m["type"] in kinds:
                k = _norm_console(m["text"])
                c[k] += 1
                src.setdefault(k, set()).add(m.get("source", "page"))
        return [
            {
                "text": k,
                "count": n,
                "sources": sorted(src[k]),
                "topics": attr.topics_of(k),
                "mentionsTopolog": attr.mentions_topolog(k),
            }
            for k, n in c.most_common()
        ]

    console_errors = dedupe({"error"})
    console_warnings = dedupe({"warning"})
    for e in page_errors:
        e["mentionsTopolog"] = attr.mentions_topolog(e.get("message", ""))

    # panels
    moments = []
    if raw.get("atLoad"):
        moments.append(("load", raw["atLoad"]["panels"]))
    for s in raw.get("seeks") or []:
        moments.append((f"seek{round(s['fraction'] * 100)}", s["panels"]))
    seek_moments = [m for m in moments if m[0] != "load"] or moments
    config_by_id = ((layout or {}).get("configById")) or {}
    studio_layout = raw.get("layoutAsStudioHoldsIt") or {}
    studio_configs = studio_layout.get("configById") or {}
    path_eval = {e["path"]: e for e in raw.get("pathEvaluation") or []}
    panels = []
    ids = []
    for _, ps in moments:
        for p in ps:
            if p["id"] not in ids:
                ids.append(p["id"])
    for pid in ids:
        per = {}
        base = None
        for name, ps in moments:
            p = next((x for x in ps if x["id"] == pid), None)
            if p is None:
                per[name] = {"showsData": False, "evidence": "panel not rendered"}
                continue
            base = base or p
            ok, ev = panel_verdict(p)
            per[name] = {"showsData": ok, "evidence": ev}
        entry = {
            "id": pid,
            "type": pid.split("!")[0],
            "title": (base or {}).get("title"),
            "at": per,
            "showsData": any(per[m[0]]["showsData"] for m in seek_moments),
        }
        conf = studio_configs.get(pid) or config_by_id.get(pid) or {}
        if entry["type"] in ("Plot", "StateTransitions"):
            series = []
            for sp in conf.get("paths") or []:
                if not isinstance(sp, dict) or not sp.get("value"):
                    continue
                if entry["type"] == "Plot" and sp.get("enabled") is False:
                    continue
                e = path_eval.get(sp["value"], {})
                n = e.get("numericValues") if entry["type"] == "Plot" else e.get("primitiveValues")
                s = {"path": sp["value"], "values": n or 0}
                if not e.get("topicInPlayer"):
                    s["why"] = f"topic {e.get('topic')} is not among the player's topics"
                elif not n:
                    s["why"] = (
                        "no value at this path in any of the "
                        f"{e.get('messagesInBlockCache', 0)} messages Studio loaded"
                    )
                if e.get("schema") and not e["schema"].get("ok"):
                    s["schema"] = e["schema"]["reason"]
                series.append(s)
            entry["series"] = series
            entry["seriesWithoutData"] = [s["path"] for s in series if not s["values"]]
        if pid in config_by_id and pid in studio_configs:
            changes = _diff(config_by_id[pid], studio_configs[pid])
            if changes:
                entry["studioRewroteConfig"] = changes
        panels.append(entry)

    failures = []
    # Settings-tree errors logged while loading (e.g. followTf before the first message) are
    # transient when the trees, read at the end of the run, no longer show any.
    trees = raw.get("panelSettingsErrors") or []
    trees_read = bool(trees) and all("note" not in t for t in trees)
    for a in alerts:
        if a["kind"] == "panel-settings-raised" and trees_read:
            a["transient"] = True
            continue
        failures.append(f"alert ({a['kind']}): {a['text']}")
    for e in page_errors:
        failures.append(f"page error: {e.get('message')}")
    for c in console_errors:
        if c["mentionsTopolog"]:
            failures.append(f"console error ({c['count']}x): {c['text'].splitlines()[0][:200]}")
    for p in panels:
        if not p["showsData"]:
            failures.append(
                f"panel {p['id']} shows no data "
                f"({'; '.join(sorted({v['evidence'] for v in p['at'].values()}))})"
            )
        empty = p.get("seriesWithoutData") or []
        if empty:
            failures.append(
                f"panel {p['id']}: {len(empty)} of {len(p['series'])} series without data: "
                f"{', '.join(empty)}"
            )
    if not raw.get("ok"):
        failures.insert(0, f"viewer run did not finish: {raw.get('error', '?').splitlines()[0]}")

    return {
        "file": str(file) if file else None,
        "layout": str(layout_path) if layout_path else None,
        "viewer": f"@foxglove/studio-base {STUDIO_VERSION} in {raw.get('browser', 'chromium')}",
        "dataSource": raw.get("dataSource"),
        "presence": raw.get("presence"),
        "logStartNs": raw.get("startNs"),
        "logEndNs": raw.get("endNs"),
        "topics": raw.get("topics"),
        "elapsedS": raw.get("elapsedS"),
        "timeline": raw.get("timeline"),
        "alerts": alerts,
        "problemsTab": raw.get("problemsTab"),
        "consoleErrors": console_errors,
        "consoleWarnings": console_warnings,
        "pageErrors": page_errors,
        "failedRequests": raw.get("failedRequests") or [],
        "blockedRequests": raw.get("blockedRequests") or [],
        "alertsMentioningTopolog": [a["text"] for a in alerts if a["mentionsTopolog"]],
        "consoleErrorsMentioningTopolog": [
            c["text"] for c in console_errors if c["mentionsTopolog"]
        ],
        "panels": panels,
        "seeks": [
            {k: s[k] for k in ("fraction", "targetNs", "reachedNs", "reached")}
            for s in raw.get("seeks") or []
        ],
        "screenshots": raw.get("screenshots") or {},
        "schemaLint": lint_file_schemas(file) if file else [],
        "failures": failures,
        "passed": not failures,
    }


def print_report(r: dict, out=sys.stdout) -> None:
    """Print a report of `analyse` for a person to read.

    Parameters
    ----------
    r
        The report.
    out
        The text stream to print to.
    """
    w = lambda s="": print(s, file=out)  # noqa: E731
    src = r["file"] or (r.get("dataSource") or {}).get("url")
    w(f"viewer check: {src}" + (f"  layout {r['layout']}" if r["layout"] else ""))
    w(
        f"  {r['viewer']}; player {r['presence']}; {len(r.get('topics') or [])} topics; "
        f"{r['elapsedS']} s"
    )
    w(f"alerts ({len(r['alerts'])}):" if r["alerts"] else "alerts: none")
    for a in r["alerts"]:
        tag = "  [/topolog]" if a["mentionsTopolog"] else ""
        tag += "  (transient: gone from the settings tree at the end)" if a.get("transient") else ""
        w(f"  [{a['kind']} {a['severity']}] {a['text']}{tag}")
        if a.get("detail") and not a["kind"].startswith("panel-settings"):
            w(f"      detail: {a['detail']}")
        if a.get("tip"):
            w(f"      tip: {a['tip']}")
    tab = r.get("problemsTab") or {}
    if tab.get("items"):
        w(f"Problems tab at the end ({len(tab['items'])}):")
        for t in tab["items"]:
            w(f"  {t}")
    elif tab.get("empty"):
        w("Problems tab at the end: No problems found")
    ce = r["consoleErrors"]
    w(
        f"console errors ({len(ce)} distinct, {sum(c['count'] for c in ce)} in all):"
        if ce
        else "console errors: none"
    )
    for c in ce:
        tag = "  [/topolog]" if c["mentionsTopolog"] else ""
        text = c["text"] if len(c["text"]) <= 300 else c["text"][:300] + "…"
        w(f"  {c['count']}x {text}{tag}")
    cw = r["consoleWarnings"]
    if cw:
        w(f"console warnings ({len(cw)} distinct):")
        for c in cw[:12]:
            w(f"  {c['count']}x {c['text'][:200]}")
    w("page errors: none" if not r["pageErrors"] else f"page errors ({len(r['pageErrors'])}):")
    for e in r["pageErrors"]:
        w(f"  {e['message']}")
    for key in ("failedRequests", "blockedRequests"):
        if r[key]:
            w(f"{key}: {r[key]}")
    w("panels:")
    for p in r["panels"]:
        state = "data" if p["showsData"] else "NO DATA"
        title = f' "{p["title"]}"' if p.get("title") else ""
        w(f"  {p['id']}{title}: {state}")
        for moment, v in p["at"].items():
            w(f"      {moment:7s} {'data   ' if v['showsData'] else 'no data'}  {v['evidence']}")
        for s in p.get("series") or []:
            line = f"      series {s['path']}: {s['values']} values"
            if s.get("why"):
                line += f" — {s['why']}"
            w(line)
            if s.get("schema"):
                w(f"          (Studio's parsed schema: {s['schema']})")
        rw = p.get("studioRewroteConfig") or []
        if rw:
            removed = [c.split(" ", 1)[1] for c in rw if c.startswith("removed ")]
            changed = [c.split(" ", 1)[1] for c in rw if c.startswith("changed ")]
            added = [c.split(" ", 1)[1] for c in rw if c.startswith("added ")]
            parts = ([f"removed {', '.join(removed)}"] if removed else []) + (
                [f"changed {'; '.join(changed)}"] if changed else []
            )
            parts += (
                [
                    "added "
                    + ", ".join(
                        a if a.startswith("foxglovePanelTitle") else a.split(" = ")[0]
                        for a in added
                    )
                ]
                if added
                else []
            )
            w(f"      Studio re-saved its config: {' | '.join(parts)}")
    if r.get("schemaLint"):
        w(
            "JSON schemas Studio 1.48 cannot parse "
            "(all places, not only the first that Studio reports):"
        )
        for x in r["schemaLint"]:
            w(f"  channel {x['channel']} {x['topic']} ({x['schema']}):")
            for i in x["issues"]:
                w(f"      {i}")
    w(
        "seeks: "
        + ", ".join(
            f"{round(s['fraction'] * 100)}% {'ok' if s['reached'] else 'NOT reached'}"
            for s in r["seeks"]
        )
    )
    w("screenshots: " + " ".join(v for k, v in r["screenshots"].items() if k != "report"))
    if r["screenshots"].get("report"):
        w(f"report: {r['screenshots']['report']}")
    w(
        f"result: {'PASS' if r['passed'] else 'FAIL'}"
        + ("" if r["passed"] else f" ({len(r['failures'])} findings)")
    )
    for f in r["failures"]:
        w(f"  - {f}")


# ---------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """Run the check from the command line (see the module docstring).

    Parameters
    ----------
    argv
        Command-line arguments; None reads ``sys.argv``.

    Returns
    -------
    int
        Exit status: 0 pass, 1 findings, 2 could not run.
    """
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit 0 pass, 1 findings, 2 could not run.",
    )
    ap.add_argument("file", nargs="?", type=Path, help="MCAP (or ROS 1 .bag) file to open")
    ap.add_argument(
        "--ws",
        metavar="URL",
        help="open a Foxglove WebSocket server instead of a file (no seeking)",
    )
    ap.add_argument(
        "--layout",
        type=Path,
        help="layout JSON to load as Studio's current layout (output of `topolog layout`)",
    )
    ap.add_argument(
        "--out", type=Path, help="folder for screenshots and report (default ./viewer-check-NAME)"
    )
    ap.add_argument("--json", action="store_true", help="also write the report to OUT/report.json")
    ap.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a Studio app setting, e.g. enableNewImagePanel=true (repeatable)",
    )
    ap.add_argument(
        "--seek",
        type=float,
        action="append",
        metavar="FRACTION",
        help="seek points (default 0.25 0.5 0.75)",
    )
    ap.add_argument(
        "--timeout",
        type=float,
        default=300,
        help="seconds allowed for the browser run (default 300)",
    )
    ap.add_argument(
        "--cache",
        type=Path,
        default=DEFAULT_CACHE,
        help=f"npm install folder (default {DEFAULT_CACHE})",
    )
    ap.add_argument(
        "--chromium", default=DEFAULT_CHROMIUM, help=f"Chromium binary (default {DEFAULT_CHROMIUM})"
    )
    ap.add_argument("--quiet", action="store_true", help="print only the result line")
    ap.add_argument(
        "--from-raw", type=Path, metavar="RAW.json", help=argparse.SUPPRESS
    )  # re-analyse a run
    args = ap.parse_args(argv)
    log = (
        (lambda m: None) if args.quiet else (lambda m: print(f"viewer-check: {m}", file=sys.stderr))
    )

    if args.from_raw:
        raw = json.loads(args.from_raw.read_text())
        layout = json.loads(args.layout.read_text()) if args.layout else None
        report = analyse(raw, file=args.file, layout_path=args.layout, layout=layout)
        if args.json:
            (args.from_raw.parent / "report.json").write_text(json.dumps(report, indent=1) + "\n")
        print_report(report)
        return 0 if report["passed"] else 1

    try:
        if (args.file is None) == (args.ws is None):
            ap.error("give a FILE or --ws URL")
        if args.file is not None and not args.file.is_file():
            raise CannotRun(f"no such file: {args.file}")
        if args.file is not None and args.file.suffix not in (".mcap", ".bag"):
            raise CannotRun(
                f"{args.file}: Studio's remote-file source opens .mcap and .bag files only"
            )
        if args.layout is not None and not args.layout.is_file():
            raise CannotRun(f"no such layout: {args.layout}")
        if not (os.path.isfile(args.chromium) and os.access(args.chromium, os.X_OK)):
            raise CannotRun(f"{args.chromium} not found: apt-get install chromium")
        node = shutil.which("node")
        if node is None:
            raise CannotRun("node not found: install Node.js (apt-get install nodejs npm)")
        layout = json.loads(args.layout.read_text()) if args.layout else None
        cache = ensure_npm_deps(args.cache, log)
    except CannotRun as e:
        print(f"viewer-check: {e}", file=sys.stderr)
        return 2

    name = args.file.stem if args.file else "ws"
    out = (args.out or Path(f"viewer-check-{name}")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    files = {}
    if args.file:
        files[args.file.name] = args.file
    if args.layout:
        files["layout-" + args.layout.name] = args.layout
    server = ViewerServer(files, cache / "node_modules").start()
    try:
        q = {"mcap": server.file_url(args.file.name)} if args.file else {"ws": args.ws}
        if args.layout:
            q["layout"] = server.file_url("layout-" + args.layout.name)
        for s in args.setting:
            k, _, v = s.partition("=")
            q[f"cfg.{k}"] = v
        url = f"{server.base_url}/?{urllib.parse.urlencode(q)}"
        seeks = args.seek or ([0.25, 0.5, 0.75] if args.file else [])
        cfg = {
            "url": url,
            "outDir": str(out),
            "npmDir": str(cache),
            "chromium": args.chromium,
            "seeks": seeks,
            "timeoutS": args.timeout,
        }
        with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as f:
            json.dump(cfg, f)
            cfg_path = f.name
        log(f"opening {url}")
        t0 = time.monotonic()
        try:
            proc = subprocess.run(
                [node, str(HERE / "check.mjs"), cfg_path],
                capture_output=True,
                text=True,
                timeout=args.timeout + 60,
            )
        except subprocess.TimeoutExpired:
            print(
                f"viewer-check: the browser run took longer than {args.timeout + 60:.0f} s",
                file=sys.stderr,
            )
            return 2
        finally:
            os.unlink(cfg_path)
        raw_path = out / "raw.json"
        if proc.returncode != 0 or not raw_path.is_file():
            err = (proc.stderr.strip().splitlines() or ["?"])[-1]
            if "Executable doesn't exist" in proc.stderr or "Failed to launch" in proc.stderr:
                print(
                    f"viewer-check: could not launch {args.chromium}: {err} "
                    "(apt-get install chromium)",
                    file=sys.stderr,
                )
            else:
                print(f"viewer-check: the browser run failed: {err}", file=sys.stderr)
            return 2
        raw = json.loads(raw_path.read_text())
        raw["browser"] = (
            subprocess.run(
                [args.chromium, "--version"], capture_output=True, text=True
            ).stdout.strip()
            or "chromium"
        )
        raw_path.write_text(json.dumps(raw, indent=1))
        log(f"browser run took {time.monotonic() - t0:.0f} s")
    finally:
        server.shutdown()
        server.server_close()

    report = analyse(
        raw,
        file=args.file.resolve() if args.file else None,
        layout_path=args.layout.resolve() if args.layout else None,
        layout=layout,
    )
    if args.json:
        (out / "report.json").write_text(json.dumps(report, indent=1) + "\n")
        report["screenshots"]["report"] = str(out / "report.json")
    if args.quiet:
        print(
            f"{'PASS' if report['passed'] else 'FAIL'} {report['file'] or args.ws} "
            f"({len(report['failures'])} findings)"
        )
    else:
        print_report(report)
    if not raw.get("ok"):
        return 2 if raw.get("presence") is None else 1
    return 0 if report["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
