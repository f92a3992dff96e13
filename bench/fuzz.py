#!/usr/bin/env python3
"""Structure-aware fuzz harness for the topolog command line.

    python bench/fuzz.py --cases 2000 --seed 1 [--fixtures DIR] [--timeout 30] [--jobs 2]
                         [--json out.json] [--keep] [--workdir DIR] [--topolog CMD]
                         [--only 12,345] [--mem-limit-mb 6144]

It never imports topolog (module paths change): every command runs as a subprocess of the
``topolog`` CLI (``--topolog``, default: the ``topolog`` next to ``sys.executable``), and files are
judged with the ``mcap`` package only (see ``fuzz_mutations.py`` beside this file for the record
parser, the seeds and the mutations).

How a run goes:

1. Seeds: the bundled fixtures cut to their first 24 frames and rewritten with the mcap Writer
   (zstd, lz4 and uncompressed chunks, an attachment and metadata added), logs built from scratch
   (40 messages not in chunks, a summary without chunk indexes, no summary at all, raw
   ``sensor_msgs/Image``, foxglove JSON ``RawImage``/``CompressedImage``), two logs annotated by
   the topolog under test, and the ROS1 bag and rosbag2 fixtures as they are.
2. Cases: case ``i`` of seed ``S`` is planned from ``random.Random(f"{S}/{i}")`` alone (family,
   seed log, mutation seed, commands), so a case is the same whatever ``--cases`` is and
   ``--only i`` replays it.
3. Each case builds its input in its own folder and runs its commands, each on a fresh copy, in a
   new process group under the timeout (killed as a group), with the address space capped.
4. Each run is classified: ``ok`` (exit 0), ``clean_error`` (exit 2, no traceback), ``traceback``,
   ``hang`` (timeout), ``crash`` (signal or other exit code), and checked: ``index_loss`` (an
   original message that the indexed reader or the linear scan could read before is gone from that
   route after an annotate), ``input_damaged`` (a command that must not modify its input changed a
   byte, a failed in-place annotate did not leave the file as it was, or the original data before
   the recorded data end changed), ``ok_empty`` (exit 0 although no frame was decoded),
   ``leftover`` (journal or temporary files left behind), ``not_idempotent`` (annotating an
   annotated log again changed its bytes), ``mem_hog`` (peak RSS above ``--mem-warn-mb``).
   A run gets the most severe of these as its outcome; all of them are kept in the JSON.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import hashlib
import json
import os
import random
import re
import resource
import shutil
import signal
import stat
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_mutations as M  # noqa: E402

HERE = Path(__file__).resolve().parent
SEVERITY = [
    "index_loss",
    "input_damaged",
    "hang",
    "crash",
    "traceback",
    "not_idempotent",
    "leftover",
    "ok_empty",
    "mem_hog",
    "clean_error",
    "ok",
]
FAILURES = set(SEVERITY) - {"ok", "clean_error"}
BIG = 64 << 20  # inputs above this are not scanned for their messages
TRACEBACK = "Traceback (most recent call last)"
#: a FIFO with no writer blocks an open() forever: this long is enough to call it a hang
FIFO_TIMEOUT = 5.0
#: the 1 GiB zero-region cases are kept, but each command on them is capped at this
SPARSE_TIMEOUT = 15.0

# --------------------------------------------------------------------------------------- families
#: family -> (weight, which seeds it applies to)
FAMILIES: dict[str, tuple[float, str]] = {
    "baseline": (2, "mcap"),
    "truncate_boundary": (7, "structured"),
    "truncate_inside": (6, "structured"),
    "truncate_pad": (4, "structured"),
    "record_length": (5, "structured"),
    "chunk_header": (5, "chunked"),
    "chunk_data": (5, "chunked"),
    "chunk_inner": (5, "chunked"),
    "message_index": (3, "chunked"),
    "chunk_index": (5, "indexed"),
    "statistics": (5, "summary"),
    "summary_offset": (4, "summary"),
    "footer": (4, "structured"),
    "schema_channel": (4, "structured"),
    "inner_overrun": (6, "structured"),
    "attachment": (3, "attachments"),
    "metadata": (2, "structured"),
    "topolog_metadata": (6, "annotated"),
    "magic": (2, "structured"),
    "havoc": (5, "structured"),
    "zeros_large": (1.2, "small"),
    "image_lie": (10, "images"),
    "ros1_as_mcap": (1.5, "none"),
    "fifo": (0.7, "none"),
    "symlink": (2, "plain"),
    "readonly": (1, "plain"),
    "cli_hostile": (6, "plain"),
    "bag_input": (3, "bags"),
    "journal": (2.5, "plain"),
    "reannotate": (1.5, "annotated"),
}

#: hostile command-line values: (label, extra annotate arguments); "{dir}" is the run folder
HOSTILE: list[tuple[str, list[str]]] = [
    ("kalman.window=1000000", ["--param", "kalman.window=1000000"]),
    ("gist.size=[20000,40000]", ["--param", "gist.size=[20000,40000]"]),
    ("--speed nan", ["--realtime", "--speed", "nan"]),
    ("--speed 1e-300", ["--realtime", "--speed", "1e-300"]),
    ("--speed inf", ["--realtime", "--speed", "inf"]),
    ("--speed -1", ["--realtime", "--speed", "-1"]),
    ("--speed 0", ["--realtime", "--speed", "0"]),
    ("--speed nan (no --realtime)", ["--speed", "nan"]),
    ("nu=nan", ["--param", "nu=nan"]),
    ("nu=inf", ["--param", "kalman.nu=inf"]),
    ("harmonics=0", ["--param", "harmonics=0"]),
    ("harmonics=-3", ["--param", "bubble.harmonics=-3"]),
    ("--params folder", ["--params", "{dir}"]),
    ('--params window="ten"', ["--params", "{dir}/ten.toml"]),
    ("--params bad TOML", ["--params", "{dir}/bad.toml"]),
    ("--params missing", ["--params", "{dir}/missing.toml"]),
    ("--params window=-5", ["--params", "{dir}/neg.toml"]),
    ("--params top-level key", ["--params", "{dir}/flat.toml"]),
    ("kalman.window=0", ["--param", "kalman.window=0"]),
    ("kalman.window=-1", ["--param", "kalman.window=-1"]),
    ("kalman.window=1.5", ["--param", "kalman.window=1.5"]),
    ("gist.size=[0,0]", ["--param", "gist.size=[0,0]"]),
    ("gist.size=[1,1]", ["--param", "gist.size=[1,1]"]),
    ("gist.size=x", ["--param", "gist.size=x"]),
    ("gist.pad_factor=0", ["--param", "gist.pad_factor=0"]),
    ("bubble.grid=[1,1]", ["--param", "bubble.grid=[1,1]"]),
    ("bubble.grid=[4000,8000]", ["--param", "bubble.grid=[4000,8000]"]),
    ("normalizer.history=0", ["--param", "normalizer.history=0"]),
    ("normalizer.warmup=-1", ["--param", "normalizer.warmup=-1"]),
    ("bubble_detector.history=0", ["--param", "bubble_detector.history=0"]),
    ("tau_w=-1", ["--param", "tau_w=-1"]),
    ("tau_3=nan", ["--param", "tau_3=nan"]),
    ("graph.match_threshold=nan", ["--param", "graph.match_threshold=nan"]),
    ("pipeline.reduce=3", ["--param", "pipeline.reduce=3"]),
    ("pipeline.primary=nope", ["--param", "pipeline.primary=nope"]),
    ("pipeline.depth_tolerance_ms=-1", ["--param", "pipeline.depth_tolerance_ms=-1"]),
    ("kalman.agreement=0", ["--param", "kalman.agreement=0"]),
    ("--param without =", ["--param", "window"]),
    ("unknown parameter", ["--param", "kalman.nonexistent=1"]),
    ("--camera missing topic", ["--camera", "/no/such/topic"]),
    ("--depth = the image topic", ["--depth", "{image_topic}"]),
    ("--method none", ["--method", "none"]),
]

TOML_FILES = {
    "ten.toml": '[kalman]\nwindow = "ten"\n',
    "bad.toml": "[kalman\nwindow = 10\n",
    "neg.toml": "[kalman]\nwindow = -5\n",
    "flat.toml": "window = 10\n",
}


# --------------------------------------------------------------------------------------- config
@dataclass
class Config:
    topolog: list[str]
    timeout: float
    workdir: str
    seeds: dict[str, dict[str, Any]]
    mem_limit_mb: int
    mem_warn_mb: int
    seed: int
    keep: bool


CFG: Config | None = None


def _init_worker(cfg: Config) -> None:
    global CFG
    CFG = cfg
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:  # the harness' own readers meet lying sizes too: fail with MemoryError, not the machine
        resource.setrlimit(resource.RLIMIT_AS, (8 << 30, resource.RLIM_INFINITY))
    except (ValueError, OSError):
        pass


# --------------------------------------------------------------------------------------- planning
def seed_groups(seeds: dict[str, dict[str, Any]]) -> dict[str, list[str]]:
    g: dict[str, list[str]] = collections.defaultdict(list)
    for name, s in seeds.items():
        if s["kind"] == "mcap":
            g["mcap"].append(name)
            if s["structured"]:
                g["structured"].append(name)
            opts = s.get("opts") or {}
            if s["annotated"]:
                g["annotated"].append(name)
                g["chunked"].append(name)
                g["indexed"].append(name)
                g["summary"].append(name)
                continue
            if opts.get("chunking", True):
                g["chunked"].append(name)
            if opts.get("chunking", True) and opts.get("index") == "all" and opts.get("summary"):
                g["indexed"].append(name)
            if opts.get("summary", True):
                g["summary"].append(name)
            if name in ("pano_zstd", "campus_lz4", "rgbd_plain_chunks", "raw_rgb8"):
                g["attachments"].append(name)
            if name in ("campus_lz4", "unchunked", "fox_json_raw", "pano_zstd", "no_summary"):
                g["plain"].append(name)
            if name in ("campus_lz4", "unchunked", "fox_json_compressed", "fox_json_video"):
                g["small"].append(name)
            if s["image_kind"]:
                g["images"].append(name)
        else:
            g["bags"].append(name)
    g["none"] = ["-"]
    return g


def plan_case(seed: int, index: int, seeds: dict[str, dict[str, Any]]) -> dict[str, Any]:
    rng = random.Random(f"{seed}/{index}")
    groups = seed_groups(seeds)
    names = list(FAMILIES)
    family = rng.choices(names, weights=[FAMILIES[n][0] for n in names])[0]
    pool = groups[FAMILIES[family][1]]
    # the bigger seeds are picked less often (they cost more per run)
    weights = [0.5 if n in ("rgbd_plain_chunks", "raw_rgb8") else 1.0 for n in pool]
    seed_name = rng.choices(pool, weights=weights)[0]
    case = {"id": index, "family": family, "seed": seed_name, "mseed": rng.randrange(1 << 62)}
    primary = "annotate"
    cmds: list[dict[str, Any]] = []
    if family == "fifo":
        cmds = [{"cmd": "annotate"}, {"cmd": rng.choice(["info", "annotate_output", "evaluate"])}]
    elif family == "journal":
        cmds = [{"cmd": "recover"}, {"cmd": "annotate"}]
    elif family == "cli_hostile":
        label, _ = HOSTILE[rng.randrange(len(HOSTILE))]
        case["hostile"] = label
        cmds = [{"cmd": rng.choice(["annotate", "annotate", "annotate_output"]), "hostile": label}]
        if rng.random() < 0.15:
            cmds.append({"cmd": "evaluate", "hostile": label})
    elif family == "reannotate":
        # again as it is, or after an annotate with other settings: both must give the seed's bytes
        pre = rng.choice(
            [
                [],
                [],
                ["--method", "gist"],
                ["--param", "kalman.nu=0.6"],
                ["--camera", "/camera/camera_info"],
            ]
        )
        cmds = [{"cmd": "annotate", "pre": pre}]
    elif family == "symlink":
        cmds = [{"cmd": "annotate"}]
    else:
        cmds = [{"cmd": primary}]
        if rng.random() < 0.15:
            extra = rng.choices(
                ["annotate_output", "info", "evaluate", "layout", "recover"],
                weights=[4, 2.5, 1.5, 1.2, 1],
            )[0]
            cmd: dict[str, Any] = {"cmd": extra}
            if extra in ("layout", "evaluate"):
                cmd["on"] = rng.choice(["input", "annotated"])
            cmds.append(cmd)
    case["commands"] = cmds
    return case


# --------------------------------------------------------------------------------------- inputs
@dataclass
class Recipe:
    """How to lay a case's input out on disk (the same bytes for every run of the case)."""

    kind: str  # bytes | fifo | symlink | tree (rosbag2 folder) | sparse
    name: str  # file (or folder) name in the run folder
    data: bytes = b""
    desc: str = ""
    sparse_at: int = 0  # sparse: a hole of sparse_len bytes is inserted at sparse_at
    sparse_len: int = 0
    tree: dict[str, bytes] = field(default_factory=dict)
    symlink: str = ""  # symlink variant
    readonly: bool = False
    must_not_modify: bool = False
    bag: bool = False
    env: dict[str, str] = field(default_factory=dict)
    journal: str = ""  # journal family variant
    image_kind: str = ""


def seed_bytes(name: str) -> bytes:
    assert CFG is not None
    return _read_cached(CFG.seeds[name]["path"])


_CACHE: dict[str, bytes] = {}


def _read_cached(path: str) -> bytes:
    if path not in _CACHE:
        _CACHE[path] = Path(path).read_bytes()
    return _CACHE[path]


def _fields(
    data: bytes, lay: M.Layout, ops: set[int], where: str = "any", skip_header: bool = True
) -> list[M.Field]:
    out = []
    for r in lay.recs:
        if r.op not in ops or not r.complete:
            continue
        if where == "summary" and not lay.in_summary(r):
            continue
        if where == "data" and lay.in_summary(r):
            continue
        fs = M.record_fields(data, r)
        out += fs[2:] if skip_header else fs
    return out


def make_recipe(case: dict[str, Any]) -> Recipe:
    """Build the input of ``case``: its seed, mutated by its family (``Random(mseed)``)."""
    assert CFG is not None
    rng = random.Random(case["mseed"])
    family, sname = case["family"], case["seed"]
    if family in ("ros1_as_mcap", "fifo"):
        return _special_recipe(family, rng)
    s = CFG.seeds[sname]
    if s["kind"] != "mcap":
        return _bag_recipe(rng, s)
    data = seed_bytes(sname)
    name = Path(s["path"]).name
    fn = MUTATORS.get(family)
    if fn is None:
        what = {
            "baseline": "seed unchanged",
            "reannotate": "annotated seed, annotated again",
            "cli_hostile": f"hostile CLI value: {case.get('hostile')}",
        }.get(family, family)
        return Recipe("bytes", name, data, what)
    out = fn(rng, bytearray(data), s)
    if isinstance(out, Recipe):
        out.name = out.name or name
        out.image_kind = s.get("image_kind", "")
        return out
    new, desc = out
    return Recipe("bytes", name, bytes(new), desc, image_kind=s.get("image_kind", ""))


def _special_recipe(family: str, rng: random.Random) -> Recipe:
    assert CFG is not None
    if family == "fifo":
        return Recipe("fifo", "log.mcap", desc="a FIFO named log.mcap, no writer")
    bag = _read_cached(CFG.seeds["ros1_bag"]["path"])
    v = rng.choice(["bag", "bag_truncated", "db3", "bag_head"])
    if v == "bag":
        return Recipe(
            "bytes", "office_ros1.mcap", bag, "ROS1 bag renamed .mcap", must_not_modify=True
        )
    if v == "bag_truncated":
        cut = rng.randrange(13, len(bag))
        return Recipe(
            "bytes",
            "office_ros1.mcap",
            bag[:cut],
            f"ROS1 bag cut at {cut} of {len(bag)}, renamed .mcap",
            must_not_modify=True,
        )
    if v == "bag_head":
        return Recipe(
            "bytes",
            "office_ros1.mcap",
            bag[:13],
            "ROS1 bag magic only, named .mcap",
            must_not_modify=True,
        )
    db3 = _read_cached(str(Path(CFG.seeds["rosbag2"]["path"]) / "office_rosbag2.db3"))
    return Recipe(
        "bytes", "office_rosbag2.mcap", db3, "rosbag2 .db3 renamed .mcap", must_not_modify=True
    )


def _bag_recipe(rng: random.Random, s: dict[str, Any]) -> Recipe:
    p = Path(s["path"])
    if s["kind"] == "bag":
        data = _read_cached(str(p))
        v = rng.choice(["none", "truncate", "flip", "flip", "zero_tail"])
        desc = "ROS1 bag unchanged"
        b = bytearray(data)
        if v == "truncate":
            cut = rng.randrange(0, len(b))
            b = b[:cut]
            desc = f"ROS1 bag cut at {cut} of {len(data)}"
        elif v == "flip":
            n = rng.randint(1, 8)
            spots = sorted(rng.randrange(len(b)) for _ in range(n))
            for q in spots:
                b[q] ^= 1 << rng.randrange(8)
            desc = f"ROS1 bag with {n} bit flips at {spots}"
        elif v == "zero_tail":
            cut = rng.randrange(len(b) // 2, len(b))
            b[cut:] = bytes(len(b) - cut)
            desc = f"ROS1 bag zeroed from {cut}"
        return Recipe("bytes", p.name, bytes(b), desc, must_not_modify=True, bag=True)
    tree = {f.name: _read_cached(str(f)) for f in sorted(p.iterdir())}
    v = rng.choice(
        [
            "none",
            "meta_line",
            "meta_count",
            "meta_storage",
            "meta_path",
            "db3_cut",
            "db3_flip",
            "no_meta",
        ]
    )
    desc = "rosbag2 folder unchanged"
    meta = tree["metadata.yaml"].decode()
    db3 = next(k for k in tree if k.endswith(".db3"))
    if v == "meta_line":
        lines = meta.splitlines()
        k = rng.randrange(len(lines))
        desc = f"rosbag2 metadata.yaml without line {k + 1}: {lines[k].strip()[:60]!r}"
        del lines[k]
        tree["metadata.yaml"] = ("\n".join(lines) + "\n").encode()
    elif v == "meta_count":
        tree["metadata.yaml"] = re.sub(
            r"message_count: \d+", "message_count: 18446744073709551615", meta
        ).encode()
        desc = "rosbag2 metadata.yaml message_count = 2^64-1"
    elif v == "meta_storage":
        tree["metadata.yaml"] = meta.replace("sqlite3", "mcap").encode()
        desc = "rosbag2 metadata.yaml storage sqlite3 -> mcap"
    elif v == "meta_path":
        tree["metadata.yaml"] = meta.replace(db3, "../../etc/passwd").encode()
        desc = "rosbag2 metadata.yaml relative_file_paths -> ../../etc/passwd"
    elif v == "db3_cut":
        cut = rng.randrange(0, len(tree[db3]))
        tree[db3] = tree[db3][:cut]
        desc = f"rosbag2 .db3 cut at {cut}"
    elif v == "db3_flip":
        b = bytearray(tree[db3])
        spots = sorted(rng.randrange(len(b)) for _ in range(rng.randint(1, 16)))
        for q in spots:
            b[q] ^= 0xFF
        tree[db3] = bytes(b)
        desc = f"rosbag2 .db3 with bytes inverted at {spots[:8]}"
    elif v == "no_meta":
        del tree["metadata.yaml"]
        desc = "rosbag2 folder without metadata.yaml"
    return Recipe("tree", p.name, desc=desc, tree=tree, must_not_modify=True, bag=True)


# ------------------------------------------------------------------------ byte-level mutators
def _lay(data: bytearray) -> M.Layout:
    return M.parse_top(bytes(data))


def _maybe_fix_crc(rng: random.Random, data: bytearray, p: float = 0.5) -> str:
    if rng.random() < p:
        M.fix_footer_crc(data)
        return " (summary CRC recomputed)"
    return ""


def mut_truncate_boundary(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    bounds = (
        [0, 4, 8] + [r.end for r in lay.recs if r.complete][:-1] + [len(data) - 8, len(data) - 1]
    )
    cut = rng.choice(bounds)
    at = next((M.OPNAME.get(r.op, "?") for r in lay.recs if r.off == cut), "end")
    return data[:cut], f"cut at record boundary {cut} of {len(data)} (next record: {at})"


def mut_truncate_inside(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    r = rng.choice(lay.recs)
    where = rng.choice(["header", "fields", "middle", "last_byte"])
    if where == "header":
        cut = r.off + rng.randint(1, 8)
    elif where == "fields":
        cut = r.body + rng.randint(0, min(40, max(0, r.length - 1)))
    elif where == "middle":
        cut = r.body + rng.randrange(max(1, r.length))
    else:
        cut = r.end - 1
    cut = max(1, min(cut, len(data) - 1))
    return data[:cut], f"cut inside {M.OPNAME.get(r.op, r.op)} at {cut} ({where})"


def mut_truncate_pad(rng: random.Random, data: bytearray, s: dict[str, Any]):
    out, desc = (mut_truncate_boundary if rng.random() < 0.5 else mut_truncate_inside)(rng, data, s)
    pad = rng.choice(["to_size", "small", "record", "ff", "magic"])
    if pad == "to_size":
        out = out + bytes(len(data) - len(out))
    elif pad == "small":
        out = out + bytes(rng.randint(1, 65536))
    elif pad == "record":
        out = out + bytes(9) * rng.randint(1, 1000)
    elif pad == "ff":
        out = out + b"\xff" * rng.randint(1, 4096)
    else:
        out = out + bytes(rng.randint(0, 64)) + M.MAGIC
    return out, f"{desc}; then padding: {pad} ({len(out) - len(data):+d} bytes vs seed)"


def mut_record_length(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    r = rng.choice(lay.recs)
    f = M.record_fields(bytes(data), r)[1]
    desc = M.mutate_field(rng, data, f)
    return data, f"top-level {desc}"


def _field_mutation(ops: set[int], where: str = "any", crc: float = 0.5, label: str = ""):
    def mut(rng: random.Random, data: bytearray, s: dict[str, Any]):
        lay = _lay(data)
        fs = _fields(bytes(data), lay, ops, where)
        if not fs:
            return data, f"{label}: no such field (seed unchanged)"
        f = rng.choice(fs)
        desc = M.mutate_field(rng, data, f)
        return data, f"{label} {desc}" + _maybe_fix_crc(rng, data, crc)

    return mut


def mut_chunk_header(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    chunks = [r for r in lay.recs if r.op == 0x06 and r.complete]
    if not chunks:
        return data, "no chunk (seed unchanged)"
    r = rng.choice(chunks)
    if rng.random() < 0.25:
        parts = M.chunk_parts(bytes(data), r)
        comp = parts["compression"].encode()
        if comp:
            new = rng.choice([b"lz4\x00", b"ZSTD", b"gzip", b"\xff" * len(comp), b"none"])
            new = (new + bytes(len(comp)))[: len(comp)]
            p = r.body + 32
            data[p : p + len(comp)] = new
            return data, f"chunk@{r.off} compression {comp!r} -> {new!r}"
    fs = [
        f
        for f in M.record_fields(bytes(data), r)[2:]
        if not f.name.endswith("records.len") or rng.random() < 0.5
    ]
    f = rng.choice(fs)
    return data, f"chunk@{r.off} " + M.mutate_field(rng, data, f)


def mut_chunk_data(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    chunks = [r for r in lay.recs if r.op == 0x06 and r.complete]
    if not chunks:
        return data, "no chunk (seed unchanged)"
    every = rng.random() < 0.2
    targets = chunks if every else [rng.choice(chunks)]
    how = rng.choice(["bitflips", "span_random", "span_zero", "all_zero", "frame_magic"])
    for r in targets:
        parts = M.chunk_parts(bytes(data), r)
        a, n = parts["records_off"], parts["records_len"]
        if n == 0:
            continue
        if how == "bitflips":
            for _ in range(rng.randint(1, 16)):
                q = a + rng.randrange(n)
                data[q] ^= 1 << rng.randrange(8)
        elif how in ("span_random", "span_zero"):
            q = a + rng.randrange(n)
            ln = min(rng.randint(1, 512), a + n - q)
            data[q : q + ln] = (
                bytes(rng.randrange(256) for _ in range(ln)) if how == "span_random" else bytes(ln)
            )
        elif how == "all_zero":
            data[a : a + n] = bytes(n)
        else:
            data[a : a + min(4, n)] = bytes(min(4, n))
    which = "every chunk" if every else f"chunk@{targets[0].off}"
    return data, f"{which}: compressed records {how}"


def mut_chunk_inner(rng: random.Random, data: bytearray, s: dict[str, Any]):
    """Lie in one field of a record inside a chunk, keeping every offset outside consistent.

    The chunk is decompressed, edited, compressed again, and every offset and size outside it is
    fixed (the chunk CRC recomputed or not).
    """
    lay = _lay(data)
    idx = [i for i, r in enumerate(lay.recs) if r.op == 0x06 and r.complete]
    if not idx:
        return data, "no chunk (seed unchanged)"
    i = rng.choice(idx)
    r = lay.recs[i]
    raw_data = bytes(data)
    parts = M.chunk_parts(raw_data, r)
    raw = bytearray(
        M.decompress(
            parts["compression"],
            raw_data[parts["records_off"] : parts["records_off"] + parts["records_len"]],
            parts["usize"],
        )
    )
    inner = M.inner_records(bytes(raw))
    how = rng.choice(["field", "field", "field", "drop", "dup", "unknown", "cut", "usize"])
    desc = ""
    if how == "field" and inner:
        rec = rng.choice(inner)
        fs = M.record_fields(bytes(raw), rec, "inner." + M.OPNAME.get(rec.op, str(rec.op)))
        f = rng.choice(fs)
        desc = M.mutate_field(rng, raw, f)
    elif how == "drop" and inner:
        rec = rng.choice(inner)
        del raw[rec.off : rec.end]
        desc = f"inner {M.OPNAME.get(rec.op)} at {rec.off} removed"
    elif how == "dup" and inner:
        rec = rng.choice(inner)
        raw[rec.end : rec.end] = raw[rec.off : rec.end]
        desc = f"inner {M.OPNAME.get(rec.op)} at {rec.off} duplicated"
    elif how == "unknown":
        blob = bytes([rng.choice([0x00, 0x10, 0x80, 0xFF])]) + struct.pack("<Q", 3) + b"abc"
        q = rng.choice([0] + [x.end for x in inner])
        raw[q:q] = blob
        desc = f"unknown record {blob[0]:#x} inserted at {q}"
    elif how == "cut" and len(raw) > 1:
        q = rng.randrange(1, len(raw))
        del raw[q:]
        desc = f"inner records cut at {q}"
    usize = None
    if how == "usize":
        usize = rng.choice([0, len(raw) - 1, len(raw) + 1, 1 << 40, (1 << 64) - 1])
        desc = f"uncompressed_size {len(raw)} -> {usize} (records recompressed)"
    fix_crc = rng.random() < 0.7
    body = M.chunk_body(parts, bytes(raw), fix_crc=fix_crc, usize=usize)
    out = M.rebuild(raw_data, {i: body})
    return out, f"chunk@{r.off} inner: {desc}; crc {'recomputed' if fix_crc else 'stale'}"


def mut_inner_overrun(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    where = "summary" if (lay.summary_start and rng.random() < 0.6) else "any"
    fs = [f for f in _fields(bytes(data), lay, set(M.OPNAME), where) if f.kind == "len"]
    if not fs:
        return data, "no length field (seed unchanged)"
    f = rng.choice(fs)
    v = f.read(bytes(data))
    m = M.U[f.width]
    nv = rng.choice(
        [(f.room + 1) & m, (f.room + rng.randint(2, 1 << 16)) & m, m, (1 << (8 * f.width - 1))]
    )
    data[f.off : f.off + f.width] = nv.to_bytes(f.width, "little")
    return data, (
        f"inner length overrun {f.name}@{f.off}: {v} -> {nv} (room {f.room})"
        + _maybe_fix_crc(rng, data, 0.7)
    )


def mut_statistics(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    st = [r for r in lay.recs if r.op == 0x0B]
    if not st:
        return data, "no statistics (seed unchanged)"
    if rng.random() < 0.4:
        off = st[0].body
        v = struct.unpack_from("<Q", data, off)[0]
        nv = (1 << 64) - 1 - rng.choice([0, 1, 2, v])
        struct.pack_into("<Q", data, off, nv)
        return data, (
            f"statistics.message_count {v} -> {nv} (near 2^64)" + _maybe_fix_crc(rng, data, 0.7)
        )
    return _field_mutation({0x0B}, "any", 0.6, "")(rng, data, s)


def mut_topolog_metadata(rng: random.Random, data: bytearray, s: dict[str, Any]):
    """Edit one value of the ``topolog`` metadata record of an annotated log.

    Any length: the log is rebuilt with its offsets fixed.
    """
    raw = bytes(data)
    lay = M.parse_top(raw)
    idx = None
    for i, r in enumerate(lay.recs):
        if r.op == 0x0C:
            n = struct.unpack_from("<I", raw, r.body)[0]
            if raw[r.body + 4 : r.body + 4 + n] == b"topolog":
                idx = i
    if idx is None:
        return data, "no topolog metadata (seed unchanged)"
    r = lay.recs[idx]
    md = M.read_metadata(raw, "topolog") or {}
    keys = (
        ["first_channel_id"] * 4
        + ["first_schema_id"] * 3
        + [
            "original_data_end",
            "original_data_end",
            "original_size",
            "original_data_crc",
            "original_statistics",
            "original_statistics",
            "append_format",
            "original_tail_sha256",
            "parameters",
            "version",
        ]
    )
    key = rng.choice(keys)
    old = md.get(key, "")
    if key in (
        "first_channel_id",
        "first_schema_id",
        "original_data_end",
        "original_size",
        "original_data_crc",
    ):
        v = int(old) if old.lstrip("-").isdigit() else 0
        new = rng.choice(
            [
                "1",
                "0",
                "-1",
                str(v - 1),
                str(v + 1),
                str(v - 2),
                "65535",
                "65536",
                "99999999999999999999",
                "x",
                "",
                " 6",
                "6.0",
                "1e3",
                str(v * 2),
            ]
        )
    elif key == "original_statistics":
        try:
            vals = json.loads(old)
            vals[0] = (1 << 64) - 1
            huge = json.dumps(vals, separators=(",", ":"))
        except (ValueError, TypeError, IndexError):
            huge = "[]"
        new = rng.choice(
            [
                "",
                "[]",
                "[1]",
                "not json",
                "{}",
                huge,
                "[null,null,null,null,null,null,null,null,[]]",
                old.replace("[[", "[[999,"),
                "[1e400]",
            ]
        )
    elif key == "append_format":
        new = rng.choice(["2", "", "0", None])
    elif key == "parameters":
        new = rng.choice(["", "{", "[]", old.replace('"window": 10', '"window": 1000000')])
    else:
        new = rng.choice(["", "0" * 64, "zz", "9" * 1000])
    md2 = dict(md)
    if new is None:
        md2.pop(key, None)
        desc = f"topolog metadata: {key} removed"
    else:
        md2[key] = new
        desc = f"topolog metadata: {key} {old[:40]!r} -> {new[:40]!r}"
    body = _metadata_body("topolog", md2)
    return M.rebuild(raw, {idx: body}), desc


def _metadata_body(name: str, md: dict[str, str]) -> bytes:
    def s(x: str) -> bytes:
        b = x.encode()
        return struct.pack("<I", len(b)) + b

    entries = b"".join(s(k) + s(v) for k, v in md.items())
    return s(name) + struct.pack("<I", len(entries)) + entries


def mut_magic(rng: random.Random, data: bytearray, s: dict[str, Any]):
    v = rng.choice(["start_byte", "end_byte", "both", "rosbag", "version", "empty_body"])
    if v == "start_byte":
        q = rng.randrange(8)
        data[q] ^= 0xFF
    elif v == "end_byte":
        q = len(data) - 1 - rng.randrange(8)
        data[q] ^= 0xFF
    elif v == "both":
        data[0] ^= 0xFF
        data[-1] ^= 0xFF
    elif v == "rosbag":
        data[:8] = b"#ROSBAG "
    elif v == "version":
        data[5] = ord("1")
    else:
        data = bytearray(M.MAGIC + M.MAGIC)
    return data, f"magic: {v}"


def mut_havoc(rng: random.Random, data: bytearray, s: dict[str, Any]):
    lay = _lay(data)
    steps = []
    for _ in range(rng.randint(1, 12)):
        r = rng.choice(lay.recs)
        q = min(len(data) - 1, r.off + rng.randrange(9 + min(r.length, 64)))
        how = rng.choice(["flip", "byte", "zero", "ff"])
        if how == "flip":
            data[q] ^= 1 << rng.randrange(8)
        elif how == "byte":
            data[q] = rng.randrange(256)
        elif how == "zero":
            data[q] = 0
        else:
            data[q] = 0xFF
        steps.append(f"{how}@{q}({M.OPNAME.get(r.op, r.op)})")
    desc = "havoc: " + ", ".join(steps[:6]) + ("..." if len(steps) > 6 else "")
    if rng.random() < 0.3:
        fixed = _maybe_fix_crc(rng, data, 1.0)
        desc += fixed
    return data, desc


def mut_zeros_large(rng: random.Random, data: bytearray, s: dict[str, Any]):
    size = rng.choice([1 << 30, 1 << 30, 1 << 30, 64 << 20])
    v = rng.choice(["after_magic", "appended", "after_cut", "magic_then_zeros"])
    label = f"{size >> 20} MiB"
    if v == "after_magic":
        return Recipe(
            "sparse",
            "",
            bytes(data),
            f"{label} of zeros inserted after the magic",
            sparse_at=8,
            sparse_len=size,
        )
    if v == "appended":
        return Recipe(
            "sparse",
            "",
            bytes(data),
            f"{label} of zeros appended after the footer",
            sparse_at=len(data),
            sparse_len=size,
        )
    if v == "after_cut":
        lay = _lay(data)
        r = rng.choice(lay.recs[1:] or lay.recs)
        return Recipe(
            "sparse",
            "",
            bytes(data[: r.off]),
            f"cut at {r.off} ({M.OPNAME.get(r.op)}) then {label} of zeros",
            sparse_at=r.off,
            sparse_len=size,
        )
    return Recipe(
        "sparse", "", M.MAGIC, f"magic then {label} of zeros", sparse_at=8, sparse_len=size
    )


def mut_symlink(rng: random.Random, data: bytearray, s: dict[str, Any]):
    v = rng.choice(
        [
            "annotate_via_link",
            "annotate_via_link",
            "kill_then_recover_target",
            "kill_then_annotate_target",
            "kill_then_recover_link",
            "dangling",
            "loop",
            "output_over_link",
        ]
    )
    return Recipe("symlink", "", bytes(data), f"symlink: {v}", symlink=v)


def mut_readonly(rng: random.Random, data: bytearray, s: dict[str, Any]):
    return Recipe("bytes", "", bytes(data), "file mode 0444", readonly=True, must_not_modify=True)


def mut_journal(rng: random.Random, data: bytearray, s: dict[str, Any]):
    step = rng.choice(
        [
            "journal_header",
            "journal_payload",
            "journal_fsynced",
            "journal_renamed",
            "journal_dir_fsynced",
            "truncated",
            "truncated",
            "tail_piece",
            "tail_written",
            "tail_fsynced",
            "journal_unlinked",
        ]
    )
    damage = rng.choice(
        ["none", "none", "flip_header", "flip_payload", "truncate", "empty", "extend", "other_log"]
    )
    return Recipe(
        "bytes",
        "",
        bytes(data),
        f"annotate SIGKILLed at {step}; journal: {damage}",
        journal=f"{step}:{damage}:{rng.randrange(1 << 30)}",
    )


def mut_image_lie(rng: random.Random, data: bytearray, s: dict[str, Any]):
    """Rewrite the seed with the mcap Writer, lying inside image messages."""
    content = M.read_content(Path(s["path"]))
    topic = s["image_topic"]
    cid = next(i for i, c in content.channels.items() if c[0] == topic)
    n = sum(1 for m in content.messages if m[0] == cid)
    scope = rng.choice(["one", "one", "some", "all"])
    chosen = (
        {rng.randrange(n)}
        if scope == "one"
        else set(rng.sample(range(n), max(1, n // 3)))
        if scope == "some"
        else set(range(n))
    )
    kind = s["image_kind"]
    lie = rng.choice(LIES[kind])
    r2 = random.Random(rng.randrange(1 << 30))

    def transform(ch: int, k: int, payload: bytes) -> bytes:
        if ch != cid or k not in chosen:
            return payload
        return LIE_FUNCS[kind](lie, payload, r2)

    opts = M.WriterOpts(**s["opts"])
    with tempfile.NamedTemporaryFile(suffix=".mcap") as tmp:
        M.write_content(Path(tmp.name), content, opts, transform)
        out = Path(tmp.name).read_bytes()
    return out, f"image lie {lie!r} in {scope} frame(s) ({len(chosen)}/{n}) of {topic} [{kind}]"


LIES = {
    "cdr_compressed": [
        "sof_10000x10000",
        "sof_65535x65535",
        "sof_0x0",
        "sof_1x1",
        "empty_payload",
        "garbage",
        "half_jpeg",
        "format_empty",
        "format_png",
        "format_compressedDepth",
        "format_long",
        "format_nul",
        "data_len_overrun",
        "message_cut",
        "png_header_huge",
    ],
    "cdr_raw": [
        "width+1",
        "height*2",
        "step=0",
        "step<row",
        "step_huge",
        "height=0",
        "width=0",
        "width=2^32-1",
        "data_short",
        "data_empty",
        "yuv422_odd_width",
        "yuv422_odd_width",
        "bayer_odd",
        "32FC1",
        "16UC1",
        "rgb8_bigendian",
        "encoding_empty",
        "encoding_absurd",
        "encoding_long",
        "data_len_overrun",
        "message_cut",
        "mono16_odd_step",
        "nv12_odd_side",
        "semi_planar_short",
    ],
    "json_raw": [
        "width_1e400",
        "width_-1",
        "width_str",
        "width_null",
        "width_2^70",
        "height_huge",
        "data_not_base64",
        "data_list",
        "encoding_missing",
        "not_object",
        "invalid_json",
        "step_0",
        "yuv422_odd_width",
        "data_empty",
    ],
    "json_compressed": [
        "data_empty",
        "format_absurd",
        "data_garbage",
        "data_not_base64",
        "sof_10000x10000",
        "not_object",
        "invalid_json",
        "timestamp_str",
    ],
    "json_video": [
        "data_empty",
        "data_garbage",
        "data_half",
        "data_flip",
        "format_absurd",
        "not_object",
        "invalid_json",
        "timestamp_str",
    ],
}


def _lie_cdr_compressed(lie: str, payload: bytes, rng: random.Random) -> bytes:
    c = M.parse_cdr_compressed(payload)
    d, fmt = c["data"], c["format"]
    st, fid = c["stamp"], c["frame_id"]
    if lie.startswith("sof_"):
        w, h = (int(x) for x in lie[4:].split("x"))
        d = M.jpeg_set_size(d, w, h)
    elif lie == "empty_payload":
        d = b""
    elif lie == "garbage":
        d = bytes(rng.randrange(256) for _ in range(len(d)))
    elif lie == "half_jpeg":
        d = d[: len(d) // 2]
    elif lie == "format_empty":
        fmt = ""
    elif lie == "format_png":
        fmt = "png"
    elif lie == "format_compressedDepth":
        fmt = "16UC1; compressedDepth"
    elif lie == "format_long":
        fmt = "jpeg" * 5000
    elif lie == "format_nul":
        fmt = "jp\x00eg"
    elif lie == "data_len_overrun":
        return M.cdr_compressed(st, fid, fmt, d, data_len=len(d) + rng.choice([1, 1000, 1 << 31]))
    elif lie == "message_cut":
        return payload[: rng.randrange(0, 40)]
    elif lie == "png_header_huge":
        d = (
            b"\x89PNG\r\n\x1a\n"
            + struct.pack(">I", 13)
            + b"IHDR"
            + struct.pack(">IIBBBBB", 100000, 100000, 8, 2, 0, 0, 0)
        )
        d += struct.pack(">I", zlib.crc32(d[12:29]))
        fmt = "png"
    return M.cdr_compressed(st, fid, fmt, d)


def _lie_cdr_raw(lie: str, payload: bytes, rng: random.Random) -> bytes:
    c = M.parse_cdr_image(payload)
    h, w, enc, step, d, be = (
        c["height"],
        c["width"],
        c["encoding"],
        c["step"],
        c["data"],
        c["is_bigendian"],
    )
    data_len = None
    if lie == "width+1":
        w += 1
    elif lie == "height*2":
        h *= 2
    elif lie == "step=0":
        step = 0
    elif lie == "step<row":
        step = max(1, w * 3 - 1)
    elif lie == "step_huge":
        step = 0xFFFFFFFF
    elif lie == "height=0":
        h = 0
    elif lie == "width=0":
        w = 0
    elif lie == "width=2^32-1":
        w = 0xFFFFFFFF
    elif lie == "data_short":
        d = d[: len(d) // 2]
    elif lie == "data_empty":
        d = b""
    elif lie == "yuv422_odd_width":
        w = w - 1 if w % 2 == 0 else w
        enc, step = "yuv422", w * 2
        d = bytes(rng.randrange(256) for _ in range(64)) * (step * h // 64 + 1)
        d = d[: step * h]
    elif lie == "bayer_odd":
        w, h = w - 1, h - 1
        enc, step = "bayer_rggb8", w
        d = d[: step * h]
    elif lie == "32FC1":
        enc, step = "32FC1", w * 4
        d = (d * 2)[: step * h]
    elif lie == "16UC1":
        enc, step = "16UC1", w * 2
        d = d[: step * h]
    elif lie == "rgb8_bigendian":
        be = 1
    elif lie == "encoding_empty":
        enc = ""
    elif lie == "encoding_absurd":
        enc = rng.choice(["\xff\xfe", "rgb8 ", "RGB8", "jpeg", "8UC7", "64FC1", "rgb8\x00x"])
    elif lie == "encoding_long":
        enc = "rgb8" * 10000
    elif lie == "data_len_overrun":
        data_len = len(d) + rng.choice([1, 1000, 1 << 31])
    elif lie == "message_cut":
        return payload[: rng.randrange(0, 60)]
    elif lie == "mono16_odd_step":
        enc, step = "mono16", w * 2 + 1
        d = (d * 2)[: step * h]
    elif lie == "nv12_odd_side":
        w, h = w | 1, h | 1
        enc, step = "nv12", w
        d = (d * 2)[: w * h * 3 // 2]
    elif lie == "semi_planar_short":
        # the luma plane whole, the chroma plane cut anywhere
        enc, step = rng.choice(["nv12", "nv21", "nv24"]), w
        d = (d * 3)[: w * h + rng.randrange(0, w * h)]
    return M.cdr_image(c["stamp"], c["frame_id"], h, w, enc, step, d, be, data_len)


def _lie_json(lie: str, payload: bytes, rng: random.Random) -> bytes:
    obj = json.loads(payload)
    if lie == "invalid_json":
        return payload[: len(payload) // 2]
    if lie == "not_object":
        return b"[1, 2, 3]"
    text = None
    if lie == "width_1e400":
        obj["width"] = "@@W@@"
        text = json.dumps(obj).replace('"@@W@@"', "1e400")
    elif lie == "width_-1":
        obj["width"] = -1
    elif lie == "width_str":
        obj["width"] = "wide"
    elif lie == "width_null":
        obj["width"] = None
    elif lie == "width_2^70":
        obj["width"] = 1 << 70
    elif lie == "height_huge":
        obj["height"] = 10**9
    elif lie == "data_not_base64":
        obj["data"] = "!!!not base64!!!"
    elif lie == "data_list":
        obj["data"] = [rng.randrange(300) for _ in range(32)]
    elif lie == "encoding_missing":
        obj.pop("encoding", None)
    elif lie == "step_0":
        obj["step"] = 0
    elif lie == "yuv422_odd_width":
        w = int(obj.get("width", 3)) | 1
        obj.update(width=w, encoding="yuv422", step=2 * w)
        import base64 as b64

        obj["data"] = b64.b64encode(bytes(2 * w * int(obj.get("height", 2)))).decode()
    elif lie == "data_empty":
        obj["data"] = ""
    elif lie == "format_absurd":
        obj["format"] = rng.choice(["", "x" * 10000, "\u0000", "compressedDepth"])
    elif lie == "data_garbage":
        import base64 as b64

        obj["data"] = b64.b64encode(bytes(rng.randrange(256) for _ in range(512))).decode()
    elif lie == "sof_10000x10000":
        import base64 as b64

        obj["data"] = b64.b64encode(
            M.jpeg_set_size(b64.b64decode(obj["data"]), 10000, 10000)
        ).decode()
    elif lie == "timestamp_str":
        obj["timestamp"] = {"sec": "soon", "nsec": 0}
    elif lie in ("data_half", "data_flip"):
        import base64 as b64

        packet = bytearray(b64.b64decode(obj["data"]))
        if lie == "data_half":
            del packet[len(packet) // 2 :]
        else:
            for _ in range(max(1, len(packet) // 50)):
                if packet:
                    packet[rng.randrange(len(packet))] ^= 1 << rng.randrange(8)
        obj["data"] = b64.b64encode(bytes(packet)).decode()
    return (text if text is not None else json.dumps(obj)).encode()


LIE_FUNCS = {
    "cdr_compressed": _lie_cdr_compressed,
    "cdr_raw": _lie_cdr_raw,
    "json_raw": _lie_json,
    "json_compressed": _lie_json,
    "json_video": _lie_json,
}


MUTATORS: dict[str, Any] = {
    "truncate_boundary": mut_truncate_boundary,
    "truncate_inside": mut_truncate_inside,
    "truncate_pad": mut_truncate_pad,
    "record_length": mut_record_length,
    "chunk_header": mut_chunk_header,
    "chunk_data": mut_chunk_data,
    "chunk_inner": mut_chunk_inner,
    "message_index": _field_mutation({0x07}, "any", 0.0, ""),
    "chunk_index": _field_mutation({0x08}, "summary", 0.6, ""),
    "statistics": mut_statistics,
    "summary_offset": _field_mutation({0x0E}, "any", 0.6, ""),
    "footer": _field_mutation({0x02}, "any", 0.0, ""),
    "schema_channel": _field_mutation({0x03, 0x04}, "any", 0.6, ""),
    "inner_overrun": mut_inner_overrun,
    "attachment": _field_mutation({0x09, 0x0A}, "any", 0.6, ""),
    "metadata": _field_mutation({0x0C, 0x0D}, "any", 0.6, ""),
    "topolog_metadata": mut_topolog_metadata,
    "magic": mut_magic,
    "havoc": mut_havoc,
    "zeros_large": mut_zeros_large,
    "image_lie": mut_image_lie,
    "symlink": mut_symlink,
    "readonly": mut_readonly,
    "journal": mut_journal,
}


# --------------------------------------------------------------------------------------- on disk
def lay_out(recipe: Recipe, folder: Path) -> Path:
    """Put the recipe's input into ``folder``; returns the path the command is given."""
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / recipe.name
    if recipe.kind == "fifo":
        os.mkfifo(target)
    elif recipe.kind == "tree":
        target.mkdir()
        for n, b in recipe.tree.items():
            (target / n).write_bytes(b)
    elif recipe.kind == "sparse":
        with open(target, "wb") as f:
            f.write(recipe.data[: recipe.sparse_at])
            f.seek(recipe.sparse_at + recipe.sparse_len)
            f.write(recipe.data[recipe.sparse_at :])
            f.truncate(recipe.sparse_at + recipe.sparse_len + len(recipe.data) - recipe.sparse_at)
    elif recipe.kind == "symlink":
        real = folder / "real" / recipe.name
        real.parent.mkdir()
        if recipe.symlink == "dangling":
            os.symlink("real/does-not-exist.mcap", target)
        elif recipe.symlink == "loop":
            os.symlink(recipe.name, target)
        else:
            real.write_bytes(recipe.data)
            os.symlink(os.path.relpath(real, folder), target)
    else:
        target.write_bytes(recipe.data)
        if recipe.readonly:
            os.chmod(target, 0o444)
    return target


def input_digest(path: Path) -> str:
    """Digest what the command was given (a FIFO is never opened)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return "missing"
    if stat.S_ISFIFO(st.st_mode):
        return f"fifo:{st.st_ino}"
    if stat.S_ISLNK(st.st_mode):
        real = os.path.realpath(path)
        inner = input_digest(Path(real)) if os.path.lexists(real) and real != str(path) else "-"
        return f"link:{os.readlink(path)}:{inner}"
    if stat.S_ISDIR(st.st_mode):
        h = hashlib.sha256()
        for p in sorted(path.rglob("*")):
            h.update(str(p.relative_to(path)).encode())
            if p.is_file():
                h.update(M.sha256_file(p).encode())
        return "dir:" + h.hexdigest()
    limit = 16 << 20 if st.st_size > BIG else None
    return M.sha256_file(path, limit) + (f":mode{stat.S_IMODE(st.st_mode):o}")


# --------------------------------------------------------------------------------------- running
@dataclass
class Proc:
    rc: int | None
    seconds: float
    stdout: str
    stderr: str
    timed_out: bool
    maxrss_mb: float


def run_proc(
    argv: list[str],
    cwd: Path,
    timeout: float,
    env: dict[str, str] | None = None,
    stdin_data: bytes | None = None,
) -> Proc:
    """Run ``argv`` in its own process group; kill the group at the timeout; peak RSS."""
    assert CFG is not None
    full_env = dict(os.environ)
    for k in list(full_env):
        if k.startswith("TOPOLOG_FAULT"):
            del full_env[k]
    full_env.update(
        {
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
            "PYTHONUNBUFFERED": "1",
            "COLUMNS": "100",
            "NO_COLOR": "1",
            "TERM": "dumb",
        }
    )
    full_env.update(env or {})
    limit = CFG.mem_limit_mb << 20

    def pre() -> None:
        os.setsid()
        if limit:
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    out_p, err_p = cwd / ".stdout", cwd / ".stderr"
    t0 = time.monotonic()
    with open(out_p, "wb") as out, open(err_p, "wb") as err:
        p = subprocess.Popen(
            argv,
            cwd=cwd,
            stdin=subprocess.DEVNULL,
            stdout=out,
            stderr=err,
            env=full_env,
            preexec_fn=pre,
            close_fds=True,
        )
    result: dict[str, Any] = {}

    def waiter() -> None:
        _, status, ru = os.wait4(p.pid, 0)
        result["status"], result["ru"] = status, ru

    th = threading.Thread(target=waiter, daemon=True)
    th.start()
    th.join(timeout)
    timed_out = th.is_alive()
    if timed_out:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        th.join(10)
    else:
        try:  # anything the command left running in its group
            os.killpg(p.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
    seconds = time.monotonic() - t0
    p.returncode = 0  # reaped by wait4 above; keep Popen from waiting again
    status = result.get("status", 0)
    rc: int | None
    if os.WIFEXITED(status):
        rc = os.WEXITSTATUS(status)
    elif os.WIFSIGNALED(status):
        rc = -os.WTERMSIG(status)
    else:
        rc = None
    ru = result.get("ru")
    maxrss = (ru.ru_maxrss / 1024.0) if ru is not None else 0.0

    def rd(path: Path) -> str:
        b = path.read_bytes()
        if len(b) > 200_000:
            b = b[:100_000] + b"\n[...]\n" + b[-100_000:]
        return b.decode("utf-8", "replace")

    res = Proc(None if timed_out else rc, seconds, rd(out_p), rd(err_p), timed_out, maxrss)
    out_p.unlink(missing_ok=True)
    err_p.unlink(missing_ok=True)
    return res


_LOGLINE = re.compile(r"^topolog: (WARNING|INFO|DEBUG): |^\s+note: ")


def classify(proc: Proc) -> tuple[str, dict[str, Any]]:
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    non_log = [ln for ln in lines if not _LOGLINE.search(ln)]
    info: dict[str, Any] = {
        "stderr_lines": len(lines),
        "stderr_error_lines": len(non_log),
        "first_stderr": (lines[0] if lines else "")[:200],
    }
    tb = TRACEBACK in proc.stderr
    if tb:
        tail = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        # the exception line: the last line that is not indented (after the last traceback)
        last_tb = proc.stderr.rfind(TRACEBACK)
        after = [ln for ln in proc.stderr[last_tb:].splitlines()[1:] if ln.strip()]
        exc = next((ln for ln in reversed(after) if not ln.startswith(" ")), tail[-1])
        frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', proc.stderr[last_tb:])
        own = [f for f in frames if "/topolog/" in f[0]] or frames
        where = ""
        if own:
            f = own[-1]
            where = (
                f"{f[0].split('/topolog/')[-1] if '/topolog/' in f[0] else Path(f[0]).name}"
                f":{f[1]} in {f[2]}"
            )
        info["error_line"] = exc[:300]
        info["where"] = where
    else:
        info["error_line"] = (non_log[0] if non_log else (lines[-1] if lines else ""))[:300]
    if proc.timed_out:
        return "hang", info
    if tb:
        return "traceback", info
    if proc.rc == 0:
        return "ok", info
    if proc.rc == 2:
        return "clean_error", info
    if proc.rc == 1:
        return "traceback", info
    return "crash", info


def _topolog_argv(
    cmd: str, target: Path, case: dict[str, Any], run_dir: Path, c: dict[str, Any], image_topic: str
) -> list[str]:
    assert CFG is not None
    base = list(CFG.topolog)
    extra: list[str] = []
    rel = os.path.relpath(target, run_dir)  # relative: the log's recorded name stays stable
    if c.get("hostile"):
        label = c["hostile"]
        args = dict(HOSTILE)[label]
        for k, v in TOML_FILES.items():
            (run_dir / k).write_text(v)
        extra = [
            a.replace("{dir}", str(run_dir)).replace("{image_topic}", image_topic) for a in args
        ]
        if "--realtime" in extra and "--speed" not in extra:
            extra += ["--speed", "1000"]
    if cmd == "annotate":
        return base + ["annotate", rel, "--no-progress", "--json"] + extra
    if cmd == "annotate_output":
        return (
            base
            + ["annotate", rel, "--no-progress", "--json", "--output", "out.mcap", "--force"]
            + extra
        )
    if cmd == "info":
        return base + ["info", rel]
    if cmd == "evaluate":
        return base + ["evaluate", rel, "--json"] + extra
    if cmd == "layout":
        return base + ["layout", rel, "-o", "layout.json"]
    if cmd == "recover":
        return base + ["recover", rel]
    raise ValueError(cmd)


def _filtered(sets: dict[str, Any]) -> dict[str, set[M.MessageKey]]:
    return {
        k: {m for m in sets[k] if not m[0].startswith("/topolog/")} for k in ("indexed", "linear")
    }


def _loss(before: dict[str, set[M.MessageKey]] | None, path: Path) -> tuple[bool, str]:
    """Whether a message readable by a route before is gone from that route in ``path``."""
    if before is None or not path.is_file():
        return False, ""
    if os.path.getsize(path) > BIG:
        return False, ""
    after = M.message_sets(path.read_bytes())
    lost = []
    for route in ("indexed", "linear"):
        gone = before[route] - after[route]
        if gone:
            topics = collections.Counter(m[0] for m in gone)
            lost.append(
                f"{route}: {len(gone)}/{len(before[route])} gone "
                f"({', '.join(f'{t} x{n}' for t, n in topics.most_common(3))})"
                + (f" [{after[route + '_error']}]" if after[route + "_error"] else "")
            )
    return bool(lost), "; ".join(lost)


def _leftovers(folder: Path) -> list[str]:
    out = []
    for p in folder.rglob("*"):
        n = p.name
        if ".topolog-journal" in n or n.endswith(".topolog-tmp") or ".topolog-tmp" in n:
            out.append(str(p.relative_to(folder)))
    return sorted(out)


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    assert CFG is not None
    t_case = time.monotonic()
    case_dir = Path(CFG.workdir) / "cases" / f"{case['id']:05d}"
    if case_dir.exists():
        shutil.rmtree(case_dir)
    case_dir.mkdir(parents=True)
    res: dict[str, Any] = {**case, "runs": [], "notes": []}
    try:
        recipe = make_recipe(case)
    except Exception as e:  # noqa: BLE001 - a harness bug must not stop the campaign
        res["desc"] = f"harness error building the input: {type(e).__name__}: {e}"
        res["harness_error"] = True
        res["seconds"] = time.monotonic() - t_case
        return res
    res["desc"] = recipe.desc
    seed = CFG.seeds.get(case["seed"], {})
    image_topic = seed.get("image_topic", "/camera/image/compressed")
    # what readers find in the input before any command
    before: dict[str, set[M.MessageKey]] | None = None
    if (
        recipe.kind in ("bytes", "symlink")
        and not recipe.bag
        and len(recipe.data) <= BIG
        and recipe.data[:8] == M.MAGIC[:8]
        and recipe.symlink not in ("dangling", "loop")
    ):
        before = _filtered(M.message_sets(recipe.data))
        res["before"] = {k: len(v) for k, v in before.items()}
    if recipe.journal:
        _journal_case(case, recipe, case_dir, res, before, image_topic)
    else:
        for k, c in enumerate(case["commands"]):
            res["runs"].append(
                _one_run(case, recipe, case_dir / f"run{k}", c, before, image_topic, res)
            )
    res["seconds"] = round(time.monotonic() - t_case, 3)
    if not CFG.keep:
        shutil.rmtree(case_dir, ignore_errors=True)
    return res


def _judge(run: dict[str, Any], flags: list[tuple[str, str]]) -> None:
    run["flags"] = [{"flag": f, "detail": d} for f, d in flags]
    names = {run["outcome"], *[f for f, _ in flags]}
    run["outcome"] = next(s for s in SEVERITY if s in names)


def _one_run(
    case: dict[str, Any],
    recipe: Recipe,
    run_dir: Path,
    c: dict[str, Any],
    before: dict[str, set[M.MessageKey]] | None,
    image_topic: str,
    res: dict[str, Any],
) -> dict[str, Any]:
    assert CFG is not None
    cmd = c["cmd"]
    target = lay_out(recipe, run_dir)
    real = target
    if recipe.kind == "symlink" and recipe.symlink not in ("dangling", "loop"):
        real = run_dir / "real" / recipe.name
    env = dict(recipe.env)
    timeout = CFG.timeout
    if recipe.kind == "fifo":
        timeout = min(timeout, FIFO_TIMEOUT)
    elif recipe.kind == "sparse":
        timeout = min(timeout, SPARSE_TIMEOUT)
    # commands on the result of an in-place annotate of the same input
    chained = c.get("on") == "annotated"
    setup: list[str] = []
    if chained:
        p0 = run_proc(
            _topolog_argv("annotate", target, case, run_dir, {}, image_topic), run_dir, timeout
        )
        setup.append(f"annotate in place first: exit {p0.rc}")
    if c.get("pre"):
        p0 = run_proc(
            _topolog_argv("annotate", target, case, run_dir, {}, image_topic) + c["pre"],
            run_dir,
            timeout,
        )
        setup.append(f"annotate {' '.join(c['pre'])} first: exit {p0.rc}")
    if recipe.kind == "symlink" and recipe.symlink.startswith("kill_then"):
        p0 = run_proc(
            _topolog_argv("annotate", target, case, run_dir, {}, image_topic),
            run_dir,
            timeout,
            env={"TOPOLOG_FAULT_KILL_AT": "truncated"},
        )
        setup.append(
            f"annotate via the link SIGKILLed at 'truncated': exit {p0.rc}; journal "
            f"files: {_leftovers(run_dir)}"
        )
        if recipe.symlink == "kill_then_recover_target":
            cmd, target = "recover", real
        elif recipe.symlink == "kill_then_annotate_target":
            cmd, target = "annotate", real
        else:
            cmd = "recover"
    if recipe.symlink == "output_over_link":
        cmd = "annotate_output"
    digest0 = input_digest(real if recipe.kind == "symlink" else target)
    argv = _topolog_argv(cmd, target, case, run_dir, c, image_topic)
    if recipe.symlink == "output_over_link":
        # --output naming the link to the input itself
        argv[argv.index("--output") + 1] = os.path.relpath(target, run_dir)
    proc = run_proc(argv, run_dir, timeout, env)
    outcome, info = classify(proc)
    run: dict[str, Any] = {
        "cmd": cmd,
        "argv": [Path(a).name if a == argv[0] else a for a in argv],
        "rc": proc.rc,
        "seconds": round(proc.seconds, 3),
        "maxrss_mb": round(proc.maxrss_mb, 1),
        "outcome": outcome,
        "timeout": timeout,
        **info,
    }
    if setup:
        run["setup"] = setup
    flags: list[tuple[str, str]] = []
    in_place = cmd == "annotate" and not recipe.bag and not chained
    subject = real if recipe.kind == "symlink" else target
    digest1 = input_digest(subject)
    changed = digest1 != digest0
    if recipe.kind == "symlink" and recipe.symlink not in ("dangling", "loop"):
        if not os.path.islink(run_dir / recipe.name):
            flags.append(("input_damaged", "the symlink was replaced by a regular file"))
    if (
        recipe.must_not_modify
        or cmd in ("info", "evaluate", "layout", "annotate_output")
        or recipe.readonly
    ):
        if changed and recipe.symlink != "output_over_link":
            why = "read-only input modified" if recipe.readonly else f"{cmd} modified its input"
            flags.append(("input_damaged", why))
    # (a run killed at the timeout may legitimately leave a journal and a cut log: that is the
    # journaled protocol at work, judged by the hang itself)
    if in_place and changed and proc.rc not in (0, None) and not recipe.readonly:
        flags.append(("input_damaged", f"in-place annotate exited {proc.rc} and changed the file"))
    if cmd == "annotate" and proc.rc == 0 and not recipe.bag and not recipe.readonly:
        lost, detail = _loss(before, subject)
        if lost:
            flags.append(("index_loss", detail))
        _check_prefix(recipe, subject, flags)
    if recipe.symlink == "output_over_link" and proc.rc == 0:
        lost, detail = _loss(before, subject)
        if lost:
            flags.append(("index_loss", "--output naming a link to the input: " + detail))
    elif cmd == "annotate_output" and proc.rc == 0:
        # a chunk whose CRC fails is left out where the copy is rewritten (Foxglove refuses it)
        refused = M.crc_refused(recipe.data) if before is not None else set()
        kept = None if before is None else {k: v - refused for k, v in before.items()}
        lost, detail = _loss(kept, run_dir / "out.mcap")
        if lost:
            flags.append(("index_loss", "in the --output copy: " + detail))
    if cmd == "recover" and recipe.kind == "symlink" and proc.rc == 0 and before is not None:
        if input_digest(subject) != input_digest_bytes(recipe.data, subject):
            lost, detail = _loss(before, subject)
            flags.append(
                (
                    "input_damaged",
                    "after the SIGKILLed append and `recover "
                    f"{'the link' if target != real else 'the real path'}` the log is not "
                    f"its original bytes" + (f" ({detail})" if lost else ""),
                )
            )
    if (
        recipe.symlink.startswith("kill_then")
        and proc.rc not in (0, None)
        and input_digest(subject) != input_digest_bytes(recipe.data, subject)
    ):
        flags.append(
            (
                "input_damaged",
                f"after the append via the link was SIGKILLed, `{cmd} "
                f"{os.path.relpath(target, run_dir)}` exited {proc.rc} and the log stays cut "
                f"(journal files: {_leftovers(run_dir)})",
            )
        )
    if cmd.startswith("annotate") and proc.rc == 0:
        try:
            summary = json.loads(proc.stdout)
            frames = summary.get("totals", {}).get("frames")
            run["frames"] = frames
            if frames == 0 and not summary.get("skipped"):
                flags.append(("ok_empty", "exit 0 with 0 frames decoded"))
        except ValueError:
            pass
    left = _leftovers(run_dir)
    if left and not proc.timed_out and (proc.rc or 0) >= 0:
        flags.append(("leftover", f"left behind: {left[:4]}"))
    if proc.maxrss_mb > CFG.mem_warn_mb:
        flags.append(("mem_hog", f"peak RSS {proc.maxrss_mb:.0f} MB"))
    if (
        case["family"] == "reannotate"
        and proc.rc == 0
        and digest1 != input_digest_bytes(recipe.data, subject)
    ):
        flags.append(
            (
                "not_idempotent",
                "annotating an annotated log again"
                + (f" (after `annotate {' '.join(c['pre'])}`)" if c.get("pre") else "")
                + " did not give the bytes of one annotate",
            )
        )
    _judge(run, flags)
    if not CFG.keep:
        shutil.rmtree(run_dir, ignore_errors=True)
    return run


def input_digest_bytes(data: bytes, like: Path) -> str:
    st = os.stat(like)
    return hashlib.sha256(data).hexdigest() + f":mode{stat.S_IMODE(st.st_mode):o}"


def _check_prefix(recipe: Recipe, path: Path, flags: list[tuple[str, str]]) -> None:
    """Check that the bytes before the recorded original data end are the input's."""
    if recipe.kind not in ("bytes", "symlink") or not path.is_file():
        return
    if os.path.getsize(path) > BIG:
        return
    after = path.read_bytes()
    md = M.read_metadata(after, "topolog")
    if not md:
        return
    try:
        cut = int(md.get("original_data_end", ""))
    except ValueError:
        return
    if cut > len(recipe.data) or after[:cut] != recipe.data[:cut]:
        flags.append(
            (
                "input_damaged",
                f"bytes before the recorded original_data_end {cut} differ from the input",
            )
        )


PRE_TRUNCATION = (
    "journal_header",
    "journal_payload",
    "journal_fsynced",
    "journal_renamed",
    "journal_dir_fsynced",
)


def _journal_case(
    case: dict[str, Any],
    recipe: Recipe,
    case_dir: Path,
    res: dict[str, Any],
    before: dict[str, set[M.MessageKey]] | None,
    image_topic: str,
) -> None:
    """Kill an in-place annotate at a protocol step, damage the journal, recover, annotate again.

    The log must come back whole.
    """
    assert CFG is not None
    step, damage, salt = recipe.journal.split(":")
    rng = random.Random(int(salt))
    run_dir = case_dir / "run0"
    target = lay_out(recipe, run_dir)
    p0 = run_proc(
        _topolog_argv("annotate", target, case, run_dir, {}, image_topic),
        run_dir,
        CFG.timeout,
        env={"TOPOLOG_FAULT_KILL_AT": step},
    )
    jfiles = _leftovers(run_dir)
    setup = [f"annotate SIGKILLed at {step!r}: exit {p0.rc}; left: {jfiles}"]
    journal = next((run_dir / j for j in jfiles if j.endswith(".topolog-journal")), None)
    if journal is None:
        journal = next((run_dir / j for j in jfiles), None)
    if journal is not None and damage != "none":
        b = bytearray(journal.read_bytes())
        if damage == "flip_header" and b:
            q = rng.randrange(min(len(b), 96))
            b[q] ^= 1 << rng.randrange(8)
        elif damage == "flip_payload" and len(b) > 96:
            q = rng.randrange(96, len(b))
            b[q] ^= 1 << rng.randrange(8)
        elif damage == "truncate":
            b = b[: rng.randrange(len(b) + 1)]
        elif damage == "empty":
            b = bytearray()
        elif damage == "extend":
            b += bytes(rng.randint(1, 1000))
        elif damage == "other_log":
            other = CFG.seeds["campus_lz4" if case["seed"] != "campus_lz4" else "unchunked"]
            b[8:16] = struct.pack("<Q", len(Path(other["path"]).read_bytes()))
        journal.write_bytes(bytes(b))
        setup.append(f"journal {journal.name} damaged: {damage}")
    elif damage != "none":
        setup.append(f"no journal to damage ({damage})")
    log_before_recover = target.read_bytes() if target.is_file() else b""
    if step in PRE_TRUNCATION and log_before_recover != recipe.data:
        setup.append(f"the log changed although the append was killed at {step}")
    for c in case["commands"]:
        cmd = c["cmd"]
        argv = _topolog_argv(cmd, target, case, run_dir, c, image_topic)
        digest0 = input_digest(target)
        proc = run_proc(argv, run_dir, CFG.timeout)
        outcome, info = classify(proc)
        run: dict[str, Any] = {
            "cmd": cmd,
            "argv": [Path(argv[0]).name] + argv[1:],
            "rc": proc.rc,
            "seconds": round(proc.seconds, 3),
            "maxrss_mb": round(proc.maxrss_mb, 1),
            "outcome": outcome,
            "timeout": CFG.timeout,
            **info,
            "setup": list(setup),
        }
        flags: list[tuple[str, str]] = []
        now = target.read_bytes() if target.is_file() else b""
        if cmd == "recover":
            said = proc.stdout.strip()
            run["said"] = said[-200:]
            if "restored original" in said and now != recipe.data:
                flags.append(
                    (
                        "input_damaged",
                        "recover said 'restored original' but the log is "
                        "not byte-identical to the original",
                    )
                )
            if proc.rc != 0 and now != log_before_recover:
                flags.append(("input_damaged", "a failed recover changed the log"))
            if proc.rc == 0 and now != recipe.data and step in PRE_TRUNCATION:
                flags.append(
                    (
                        "input_damaged",
                        f"killed at {step} (before the log is touched) "
                        "yet the log differs from the original after recover",
                    )
                )
            if proc.rc == 0:
                lost, detail = _loss(before, target)
                if lost:
                    flags.append(("index_loss", "after recover: " + detail))
        if cmd == "annotate" and proc.rc == 0:
            lost, detail = _loss(before, target)
            if lost:
                flags.append(("index_loss", detail))
        if cmd == "annotate" and proc.rc not in (0, None) and digest0 != input_digest(target):
            flags.append(
                ("input_damaged", f"in-place annotate exited {proc.rc} and changed the file")
            )
        left = _leftovers(run_dir)
        if left and proc.rc == 0:
            flags.append(("leftover", f"left behind: {left[:4]}"))
        if proc.maxrss_mb > CFG.mem_warn_mb:
            flags.append(("mem_hog", f"peak RSS {proc.maxrss_mb:.0f} MB"))
        _judge(run, flags)
        res["runs"].append(run)
    if not CFG.keep:
        shutil.rmtree(run_dir, ignore_errors=True)


# --------------------------------------------------------------------------------------- seeds
def prepare_seeds(
    fixtures: Path, workdir: Path, topolog: list[str], timeout: float
) -> dict[str, dict[str, Any]]:
    seeds_dir = workdir / "seeds"
    seeds = M.build_seeds(fixtures, seeds_dir)
    out = {s.name: asdict(s) for s in seeds}
    for s in out.values():
        if s["opts"] is not None:
            s["opts"] = dict(s["opts"])
    # logs annotated by the topolog under test (re-annotation, topolog metadata)
    for src, name in (("pano_zstd", "annotated_pano"), ("campus_lz4", "annotated_campus")):
        path = seeds_dir / f"{name}.mcap"
        shutil.copyfile(out[src]["path"], path)
        p = subprocess.run(
            topolog + ["annotate", path.name, "--no-progress"],
            cwd=seeds_dir,
            capture_output=True,
            timeout=max(timeout, 120),
        )
        if p.returncode != 0:
            print(
                f"fuzz: could not annotate seed {name}: {p.stderr.decode()[-500:]}", file=sys.stderr
            )
            continue
        out[name] = {**out[src], "name": name, "path": str(path), "annotated": True}
    return out


# --------------------------------------------------------------------------------------- report
def _norm(text: str) -> str:
    t = re.sub(r"/[^\s:'\"]*?/(run\d+|seeds|cases)/[^\s:'\"]*", "<path>", text)
    t = re.sub(r"/tmp/[^\s:'\"]+", "<path>", t)
    t = re.sub(r"0x[0-9a-fA-F]+", "<hex>", t)
    t = re.sub(r"\d+", "N", t)
    return t[:160]


def variant_of(r: dict[str, Any]) -> str:
    """Name what a case did, shortly, to group failures by cause rather than by bytes."""
    fam, desc = r["family"], r.get("desc", "")
    if r.get("hostile"):
        return r["hostile"]
    m = re.search(r"image lie '([^']+)' in (\w+)", desc)
    if m:
        return f"{m.group(1)} ({'all frames' if m.group(2) == 'all' else 'some frames'})"
    m = re.search(r"topolog metadata: (\w+)", desc)
    if m:
        return m.group(1)
    m = re.search(r"(?:^|\s)((?:inner\.)?[a-z_]+\.[a-z_.]+)(?:@\d+)?: ", desc)
    if m:
        return m.group(1)
    for pat in (
        r"symlink: (\w+)",
        r"SIGKILLed at (\w+); journal: (\w+)",
        r"compressed records (\w+)",
        r"magic: (\w+)",
        r"padding: (\w+)",
        r"(every chunk)",
    ):
        m = re.search(pat, desc)
        if m:
            return " ".join(m.groups())
    if fam == "zeros_large":
        return re.sub(r"\d+ MiB", "N MiB", re.sub(r"cut at \d+", "cut", desc))
    if fam in ("truncate_boundary", "truncate_inside"):
        m = re.search(r"(next record: \w+|inside \w+ at \d+ \(\w+\))", desc)
        return re.sub(r" at \d+", "", m.group(1)) if m else ""
    return _norm(desc)[:40]


def _loss_sig(detail: str) -> str:
    sig = []
    for route, n, total in re.findall(r"(indexed|linear): (\d+)/(\d+) gone", detail):
        sig.append(f"{route} {'all' if n == total else 'some'}")
    return ", ".join(sig)


def catalogue(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Group failures by cause.

    Tracebacks by exception and innermost topolog frame, index losses by the seed's kind and which
    reader lost what, the rest by family and variant.
    """
    groups: dict[tuple[str, ...], dict[str, Any]] = {}
    for r in results:
        for run in r["runs"]:
            if run["outcome"] not in FAILURES:
                continue
            flag_detail = next(
                (f["detail"] for f in run.get("flags", []) if f["flag"] == run["outcome"]), ""
            )
            o = run["outcome"]
            cmd = "annotate" if run["cmd"] in ("annotate", "annotate_output") else run["cmd"]
            if o == "traceback":
                key = (o, run.get("where", ""), _norm(run.get("error_line", "")))
            elif o == "crash":
                key = (o, str(run["rc"]), _norm(run.get("error_line", "")))
            elif o == "index_loss":
                where = (
                    f"seed {r['seed']}"
                    if r["seed"] in ("unchunked", "no_chunk_index")
                    else f"{r['family']}: {variant_of(r)}"
                )
                key = (o, run["cmd"], where, _loss_sig(flag_detail))
            else:
                key = (o, r["family"], variant_of(r), cmd)
            g = groups.setdefault(
                key,
                {
                    "outcome": o,
                    "key": list(key),
                    "count": 0,
                    "cases": [],
                    "families": collections.Counter(),
                    "commands": collections.Counter(),
                },
            )
            g["count"] += 1
            g["families"][r["family"]] += 1
            g["commands"][run["cmd"]] += 1
            if len(g["cases"]) < 5:
                g["cases"].append(
                    {
                        "id": r["id"],
                        "seed": r["seed"],
                        "desc": r["desc"],
                        "cmd": run["cmd"],
                        "argv": run["argv"],
                        "rc": run["rc"],
                        "error_line": run.get("error_line", ""),
                        "detail": flag_detail,
                        "seconds": run["seconds"],
                        "maxrss_mb": run.get("maxrss_mb"),
                    }
                )
    out = sorted(groups.values(), key=lambda g: (SEVERITY.index(g["outcome"]), -g["count"]))
    for g in out:
        g["families"] = dict(g["families"])
        g["commands"] = dict(g["commands"])
    return out


def table(rows: dict[str, collections.Counter], title: str) -> str:
    cols = [s for s in SEVERITY if any(c[s] for c in rows.values())]
    w = max([len(title)] + [len(k) for k in rows]) + 1
    head = title.ljust(w) + "".join(c[:13].rjust(14) for c in cols) + "     runs"
    lines = [head, "-" * len(head)]
    total: collections.Counter = collections.Counter()
    for k in sorted(rows):
        c = rows[k]
        total.update(c)
        lines.append(
            k.ljust(w)
            + "".join(str(c[s] or "").rjust(14) for s in cols)
            + str(sum(c.values())).rjust(9)
        )
    lines.append("-" * len(head))
    lines.append(
        "total".ljust(w)
        + "".join(str(total[s] or "").rjust(14) for s in cols)
        + str(sum(total.values())).rjust(9)
    )
    return "\n".join(lines)


def report(results: list[dict[str, Any]], wall: float, args: argparse.Namespace) -> str:
    by_family: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    by_cmd: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    runs = []
    for r in results:
        for run in r["runs"]:
            by_family[r["family"]][run["outcome"]] += 1
            by_cmd[run["cmd"]][run["outcome"]] += 1
            runs.append((r, run))
    out = [
        f"topolog fuzz: {len(results)} cases, {len(runs)} runs, seed {args.seed}, "
        f"{wall:.0f} s wall with {args.jobs} jobs",
        "",
        table(by_family, "family"),
        "",
        table(by_cmd, "command"),
        "",
    ]
    harness = [r for r in results if r.get("harness_error")]
    if harness:
        out.append(f"harness errors building inputs: {len(harness)}")
        for r in harness[:10]:
            out.append(f"  case {r['id']} {r['family']}/{r['seed']}: {r['desc'][:200]}")
        out.append("")
    out.append("every run that is not ok / clean_error:")
    for r, run in runs:
        if run["outcome"] in FAILURES:
            detail = next(
                (f["detail"] for f in run.get("flags", []) if f["flag"] == run["outcome"]), ""
            )
            first = run.get("error_line") or run.get("first_stderr", "")
            out.append(
                f"  [{run['outcome']}] case {r['id']} {r['family']}/{r['seed']} "
                f"{run['cmd']} exit={run['rc']} {run['seconds']:.1f}s: {r['desc'][:120]}"
            )
            out.append(f"      {' '.join(run['argv'][1:])[:200]}")
            if run.get("first_stderr") and run["first_stderr"] != first:
                out.append(f"      stderr[0]: {run['first_stderr'][:200]}")
            if first:
                out.append(f"      error: {first[:200]}")
            if detail:
                out.append(f"      {detail[:200]}")
    out.append("")
    out.append("slowest runs:")
    for r, run in sorted(runs, key=lambda x: -x[1]["seconds"])[:15]:
        out.append(
            f"  {run['seconds']:7.1f}s {run['outcome']:<13} case {r['id']} "
            f"{r['family']}/{r['seed']} {run['cmd']}: {r['desc'][:90]}"
        )
    multi = [
        (r, run)
        for r, run in runs
        if run["outcome"] == "clean_error" and run.get("stderr_error_lines", 0) > 1
    ]
    if multi:
        out.append("")
        out.append(f"clean errors with more than one non-log stderr line: {len(multi)}")
        for r, run in multi[:10]:
            out.append(
                f"  case {r['id']} {r['family']} {run['cmd']}: "
                f"{run['stderr_error_lines']} lines, first: {run['first_stderr'][:150]}"
            )
    out.append("")
    out.append("distinct failures (deduplicated):")
    for g in catalogue(results):
        ex = g["cases"][0]
        out.append(
            f"  {g['count']:4d} x [{g['outcome']}] {' | '.join(k for k in g['key'][1:] if k)}"[:220]
        )
        out.append(
            f"        e.g. case {ex['id']} ({ex['seed']}: {ex['desc'][:110]}), "
            f"replay: python bench/fuzz.py --seed {args.seed} --only {ex['id']} --keep"
        )
    return "\n".join(out)


# --------------------------------------------------------------------------------------- main
def default_topolog() -> str:
    cand = Path(sys.executable).parent / "topolog"
    return str(cand) if cand.exists() else "topolog"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--cases", type=int, default=300)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fixtures", type=Path, default=HERE.parent / "fixtures")
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per command")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", type=Path, help="write every case and run here")
    ap.add_argument("--keep", action="store_true", help="keep the work folder")
    ap.add_argument("--workdir", type=Path, help="scratch folder (default: a temporary one)")
    ap.add_argument(
        "--topolog",
        default=default_topolog(),
        help="the topolog command (split on spaces), default: next to sys.executable",
    )
    ap.add_argument("--only", help="comma-separated case ids to run (replay)")
    ap.add_argument(
        "--families",
        help="comma-separated families: run only the planned cases "
        "of these (ids stay those of the full plan)",
    )
    ap.add_argument(
        "--dry-run",
        action="store_true",
        help="print what each case is and run nothing (with --keep: write each "
        "case's input to WORKDIR/inputs/ID/ for reproducing by hand)",
    )
    ap.add_argument(
        "--mem-limit-mb", type=int, default=6144, help="address-space cap of each command (0: none)"
    )
    ap.add_argument(
        "--mem-warn-mb",
        type=int,
        default=1024,
        help="flag a run whose peak RSS exceeds this (mem_hog)",
    )
    args = ap.parse_args(argv)
    if args.workdir is not None:
        workdir = args.workdir.resolve()
        workdir.mkdir(parents=True, exist_ok=True)
        own = False
    else:
        workdir = Path(tempfile.mkdtemp(prefix="topolog-fuzz-"))
        own = True
    topolog = args.topolog.split()
    t0 = time.monotonic()
    try:
        seeds = prepare_seeds(args.fixtures.resolve(), workdir, topolog, args.timeout)
        print(
            f"fuzz: {len(seeds)} seeds in {workdir / 'seeds'} ({time.monotonic() - t0:.1f} s); "
            f"topolog = {' '.join(topolog)}",
            file=sys.stderr,
        )
        ids = [int(x) for x in args.only.split(",")] if args.only else range(args.cases)
        cases = [plan_case(args.seed, i, seeds) for i in ids]
        if args.families:
            wanted = set(args.families.split(","))
            cases = [c for c in cases if c["family"] in wanted]
        cfg = Config(
            topolog,
            args.timeout,
            str(workdir),
            seeds,
            args.mem_limit_mb,
            args.mem_warn_mb,
            args.seed,
            args.keep,
        )
        if args.dry_run:
            _init_worker(cfg)
            for c in cases:
                try:
                    rec = make_recipe(c)
                    what = f"{rec.desc} [{rec.kind}, {len(rec.data)} bytes]"
                    if args.keep:  # the untouched input, to reproduce by hand
                        where = lay_out(rec, workdir / "inputs" / f"{c['id']:05d}")
                        what += f" -> {where}"
                except Exception as e:  # noqa: BLE001
                    what = f"harness error: {type(e).__name__}: {e}"
                cmds = ", ".join(
                    x["cmd"] + (f" {x['hostile']}" if x.get("hostile") else "")
                    for x in c["commands"]
                )
                print(f"{c['id']:5d} {c['family']:<18} {c['seed']:<20} {cmds:<40} {what}")
            return 0
        results: list[dict[str, Any]] = []
        done = 0
        with cf.ProcessPoolExecutor(
            max_workers=args.jobs, initializer=_init_worker, initargs=(cfg,)
        ) as pool:
            futs = {pool.submit(run_case, c): c for c in cases}
            try:
                for fut in cf.as_completed(futs):
                    try:
                        results.append(fut.result())
                    except Exception as e:  # noqa: BLE001
                        c = futs[fut]
                        results.append(
                            {
                                **c,
                                "desc": f"harness error: {type(e).__name__}: {e}",
                                "runs": [],
                                "harness_error": True,
                            }
                        )
                    done += 1
                    if done % 50 == 0 or done == len(cases):
                        el = time.monotonic() - t0
                        print(f"fuzz: {done}/{len(cases)} cases, {el:.0f} s", file=sys.stderr)
            except KeyboardInterrupt:
                for f in futs:
                    f.cancel()
                raise
        results.sort(key=lambda r: r["id"])
        wall = time.monotonic() - t0
        text = report(results, wall, args)
        print(text)
        if args.json:
            args.json.write_text(
                json.dumps(
                    {
                        "seed": args.seed,
                        "cases": len(results),
                        "wall_seconds": round(wall, 1),
                        "jobs": args.jobs,
                        "timeout": args.timeout,
                        "topolog": topolog,
                        "seeds": {k: {kk: vv for kk, vv in v.items()} for k, v in seeds.items()},
                        "catalogue": catalogue(results),
                        "results": results,
                    },
                    indent=1,
                    default=str,
                )
            )
        if args.keep:
            print(f"fuzz: kept {workdir}", file=sys.stderr)
    finally:
        if own and not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
