"""Which logs a batch runs on, and where each one's annotations go with ``--output-dir``.

Inputs are paths, folders and globs. A folder is searched recursively for recordings (``*.mcap``,
``*.bag``, ``*.db3`` and rosbag2 folders, which are one log each: the ``.db3``/``.mcap`` files
inside a rosbag2 folder are never taken on their own). Folders and globs leave out what topolog
itself writes (``*.topolog.mcap`` outputs, journals, hidden temporary files) and everything under
the output folder, so rerunning a batch over the same folder never annotates its own outputs. A path
named explicitly is always taken, whatever its name.
"""

from __future__ import annotations

import glob
import hashlib
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

from topolog.errors import ParameterError

#: File name endings of recordings found in folders and globs.
LOG_SUFFIXES: tuple[str, ...] = (".mcap", ".bag", ".db3")

#: The name of what topolog writes (bag conversions, --output-dir copies): not an input in scans.
OUTPUT_SUFFIX = ".topolog.mcap"


def _has_magic(pattern: str) -> bool:
    return any(c in pattern for c in "*?[")


def _is_rosbag2(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _wanted(path: Path, *, keep_outputs: bool) -> bool:
    """Whether a file met in a folder or a glob is a recording to annotate."""
    name = path.name
    if name.startswith("."):  # temporary copies (``.x.topolog-tmp``) and other hidden files
        return False
    if name.endswith(OUTPUT_SUFFIX) and not keep_outputs:
        return False
    return name.endswith(LOG_SUFFIXES)


def _scan(folder: Path, *, keep_outputs: bool) -> list[Path]:
    """Find the recordings under ``folder``, sorted; a rosbag2 folder is one and is not entered."""
    found: list[Path] = []
    for root, dirs, files in os.walk(folder):
        here = Path(root)
        keep = []
        for d in sorted(dirs):
            sub = here / d
            if d.startswith("."):
                continue
            if _is_rosbag2(sub):
                found.append(sub)
            else:
                keep.append(d)
        dirs[:] = keep
        found += [here / f for f in files if _wanted(here / f, keep_outputs=keep_outputs)]
    return sorted(found)


def _inside(path: Path, folders: Iterable[Path]) -> bool:
    resolved = path.resolve()
    return any(resolved == f or f in resolved.parents for f in folders)


def expand_inputs(patterns: Sequence[str | Path], *, exclude: Sequence[Path] = ()) -> list[Path]:
    """Return the logs named by paths, folders and globs, in the order given, each once.

    Parameters
    ----------
    patterns : sequence of str or Path
        Files, rosbag2 folders, folders to search recursively, or globs (``**`` allowed).
    exclude : sequence of Path
        Folders whose contents are never inputs (the batch's output folder).

    Returns
    -------
    list of Path

    Raises
    ------
    ParameterError
        A plain path that does not exist, or nothing matched at all.
    """
    excluded = [Path(e).resolve() for e in exclude]
    seen: set[Path] = set()
    logs: list[Path] = []
    for pattern in patterns:
        text = str(pattern)
        # Naming outputs on purpose (``out/*.topolog.mcap``) is the one way to re-annotate them.
        keep_outputs = OUTPUT_SUFFIX in text
        candidates: list[Path] = []
        if _has_magic(text):
            for match in sorted(glob.glob(text, recursive=True)):
                p = Path(match)
                if _is_rosbag2(p):
                    candidates.append(p)
                elif p.is_dir():
                    candidates += _scan(p, keep_outputs=keep_outputs)
                elif _wanted(p, keep_outputs=keep_outputs) and not _is_rosbag2(p.parent):
                    # a rosbag2's storage file is part of its folder, not a log of its own
                    candidates.append(p)
        else:
            p = Path(text)
            if not p.exists():
                raise ParameterError("no such file or folder (check the path, or quote a glob)", p)
            if p.is_dir() and not _is_rosbag2(p):
                candidates = _scan(p, keep_outputs=keep_outputs)
            else:
                candidates = [p]
        for p in candidates:
            if excluded and _inside(p, excluded):
                continue
            key = p.resolve()
            if key not in seen:
                seen.add(key)
                logs.append(p)
    if not logs:
        shown = " ".join(str(p) for p in patterns)
        raise ParameterError(
            f"no logs matched {shown!r} (looked for {', '.join(LOG_SUFFIXES)} files and rosbag2 "
            f"folders; {OUTPUT_SUFFIX} outputs are left out unless named)"
        )
    return logs


def log_stem(path: Path) -> str:
    """Return a log's name without its recording suffix (``run.mcap`` -> ``run``; rosbag2 as is)."""
    name = path.name
    for suffix in LOG_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def output_paths(logs: Sequence[Path], output_dir: Path) -> list[Path]:
    """Where each log's annotated copy goes in ``output_dir``: ``<stem>.topolog.mcap``.

    Two logs with the same stem (``a/run.mcap`` and ``b/run.mcap``, or ``run.mcap`` and ``run.bag``)
    would overwrite each other; each of them gets ``<stem>-<8 hex>.topolog.mcap`` instead, the hex
    being a digest of its absolute path, so the name is the same on every rerun of the same inputs.

    Parameters
    ----------
    logs : sequence of Path
    output_dir : Path

    Returns
    -------
    list of Path
        One output per log, all distinct.
    """
    stems = [log_stem(p) for p in logs]
    counts = Counter(stems)
    out: list[Path] = []
    for path, stem in zip(logs, stems, strict=True):
        if counts[stem] > 1:
            digest = hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:8]
            stem = f"{stem}-{digest}"
        out.append(output_dir / f"{stem}{OUTPUT_SUFFIX}")
    return out
