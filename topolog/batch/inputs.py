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
import logging
import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

from topolog.batch.remote_inputs import expand_url, wanted_name
from topolog.errors import ParameterError
from topolog.recording.remote import is_url, url_join, url_name

log = logging.getLogger(__name__)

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
    return wanted_name(path.name, keep_outputs=keep_outputs, suffixes=LOG_SUFFIXES,
                       output_suffix=OUTPUT_SUFFIX)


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


def expand_inputs(
    patterns: Sequence[str | Path], *, exclude: Sequence[Path | str] = ()
) -> list[Path | str]:
    """Return the logs named by paths, folders, globs and URLs, in the order given, each once.

    Parameters
    ----------
    patterns : sequence of str or Path
        Files, rosbag2 folders, folders to search recursively, or globs (``**`` allowed); or URLs
        of MCAP objects, prefixes or globs in object storage (:func:`expand_url`).
    exclude : sequence of Path or str
        Folders (or URL prefixes) whose contents are never inputs (the batch's output folder).

    Returns
    -------
    list of Path or str
        Local logs as paths, logs in object storage as URLs.

    Raises
    ------
    ParameterError
        An empty path, a plain path that does not exist, or nothing matched at all.
    RecordingError
        A URL that cannot be listed (no such bucket, no credentials, ...).
    """
    excluded = [Path(e).resolve() for e in exclude if not is_url(e)]
    excluded_urls = tuple(str(e) for e in exclude if is_url(e))
    seen: set[Path | str] = set()
    logs: list[Path | str] = []
    left_out = 0
    for pattern in patterns:
        text = str(pattern)
        if not text.strip():  # Path("") is the current folder: every log under it
            raise ParameterError("an empty path was given (an unset shell variable?): name the "
                                 "logs, or '.' for every log under the current folder")
        if is_url(pattern):
            for url in expand_url(text, output_suffix=OUTPUT_SUFFIX, exclude=excluded_urls):
                if url not in seen:
                    seen.add(url)
                    logs.append(url)
            continue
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
        if not candidates and _has_magic(text):  # (the others matched: a typo would go unseen)
            log.warning("%s matched no logs", text)
        for p in candidates:
            if excluded and _inside(p, excluded):
                left_out += 1
                continue
            key: Path | str = p.resolve()
            if key not in seen:
                seen.add(key)
                logs.append(p)
    if not logs:
        shown = " ".join(str(p) for p in patterns)
        if left_out:
            raise ParameterError(
                f"the {left_out} log(s) matching {shown!r} lie in the output folder "
                f"({', '.join(str(e) for e in excluded)}), whose logs are taken as outputs: "
                "give another --output-dir"
            )
        raise ParameterError(
            f"no logs matched {shown!r} (looked for {', '.join(LOG_SUFFIXES)} files and rosbag2 "
            f"folders, .mcap objects in object storage; {OUTPUT_SUFFIX} outputs are left out "
            "unless named)"
        )
    return logs


def local_inputs(patterns: Sequence[str | Path]) -> list[Path]:
    """Return :func:`expand_inputs` of local patterns only (``evaluate`` reads local logs).

    Raises
    ------
    ParameterError
        A URL among the patterns, or what :func:`expand_inputs` raises.
    """
    for pattern in patterns:
        if is_url(pattern):
            raise ParameterError("is a URL: this command reads local logs (and their sidecars) "
                                 "only; copy the log to a local disk first", pattern)
    return [Path(p) for p in expand_inputs(patterns)]


def log_stem(path: Path) -> str:
    """Return a log's name without its recording suffix (``run.mcap`` -> ``run``; rosbag2 as is)."""
    name = path.name
    for suffix in LOG_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return name


def output_paths(
    logs: Sequence[Path | str], output_dir: Path | str, *, sidecars: Sequence[bool] = ()
) -> list[Path | str]:
    """Where each log's annotated copy goes in ``output_dir``: ``<stem>.topolog.mcap``.

    Two logs with the same stem (``a/run.mcap`` and ``b/run.mcap``, or ``run.mcap`` and ``run.bag``)
    would overwrite each other; each of them gets ``<stem>-<8 hex>.topolog.mcap`` instead, the hex
    being a digest of its absolute path (or URL), so the name is the same on every rerun of the
    same inputs. A log whose entry in ``sidecars`` is true gets its sidecar's name there instead,
    its whole file name before the suffix (``run.mcap.topolog.mcap``,
    :mod:`topolog.output.sidecar`), disambiguated the same way.

    Parameters
    ----------
    logs : sequence of Path or str
        Local logs, or URLs.
    output_dir : Path or str
        A local folder, or a URL prefix.
    sidecars : sequence of bool, optional
        Per log, whether it gets a sidecar (default: none does).

    Returns
    -------
    list of Path or str
        One output per log, all distinct (URLs when ``output_dir`` is one).
    """
    kinds = list(sidecars) or [False] * len(logs)
    stems = [
        (url_name(str(p)) if is_url(p) else Path(p).name) if side else log_stem(Path(p))
        for p, side in zip(logs, kinds, strict=True)
    ]
    counts = Counter(stems)
    out: list[Path | str] = []
    for path, stem in zip(logs, stems, strict=True):
        if counts[stem] > 1:
            where = str(path) if is_url(path) else str(Path(path).resolve())
            stem = f"{stem}-{hashlib.sha1(where.encode()).hexdigest()[:8]}"
        name = f"{stem}{OUTPUT_SUFFIX}"
        out.append(url_join(str(output_dir), name) if is_url(output_dir) else
                   Path(output_dir) / name)
    return out
