"""Which logs a batch runs on when an input is a URL: an object, a prefix or a glob in a store.

``s3://bucket/fleet/run.mcap`` is that object (whatever its name); ``s3://bucket/fleet/`` (or
without the slash, when no object has that name) is every ``*.mcap`` object under the prefix,
recursively; ``s3://bucket/fleet/**/*.mcap`` is what the glob matches. As for local folders,
topolog's own outputs (``*.topolog.mcap``) and hidden names are left out unless the pattern names
them. Only MCAP is read from object storage (a ROS bag needs a local file), so prefixes and globs
take ``.mcap`` objects only.
"""

from __future__ import annotations

from topolog.errors import RecordingError
from topolog.recording.remote import explain, filesystem, url_name

#: the one recording suffix read from object storage
REMOTE_SUFFIX = ".mcap"


def _has_magic(pattern: str) -> bool:
    return any(c in pattern for c in "*?[")


def wanted_name(name: str, *, keep_outputs: bool, suffixes: tuple[str, ...],
                output_suffix: str) -> bool:
    """Return whether a file met in a folder, prefix or glob is a recording to annotate.

    Parameters
    ----------
    name : str
        Its file name.
    keep_outputs : bool
        Take topolog's own outputs too (the pattern names them).
    suffixes : tuple of str
        The recording suffixes taken.
    output_suffix : str
        The suffix of topolog's outputs.
    """
    if name.startswith("."):  # temporary copies (``.x.topolog-tmp``) and other hidden files
        return False
    if name.endswith(output_suffix) and not keep_outputs:
        return False
    return name.endswith(suffixes)


def expand_url(pattern: str, *, output_suffix: str, exclude: tuple[str, ...] = ()) -> list[str]:
    """Return the MCAP objects a URL names (an object, a prefix or a glob), sorted.

    Parameters
    ----------
    pattern : str
        ``scheme://bucket/key``, ``scheme://bucket/prefix/`` or a glob.
    output_suffix : str
        The suffix of topolog's outputs, left out unless ``pattern`` names it.
    exclude : tuple of str
        URL prefixes whose objects are never inputs (the batch's ``--output-dir``).

    Returns
    -------
    list of str
        May be empty (the caller says that nothing matched).

    Raises
    ------
    RecordingError
        An unknown scheme, a missing storage package, no such bucket, no credentials, or the
        store cannot be reached.
    """
    fs, path = filesystem(pattern)
    keep_outputs = output_suffix in pattern
    try:
        if _has_magic(path):
            found = [str(p) for p in fs.glob(path)]
        elif not pattern.endswith("/") and fs.isfile(path):
            return [pattern]
        else:
            found = [str(p) for p in fs.find(path)]
    except Exception as error:  # noqa: BLE001 - see explain()
        raise RecordingError(f"cannot list ({explain(error)})", pattern) from None
    urls = [fs.unstrip_protocol(p) for p in found]
    picked = [
        u for u in urls
        if wanted_name(url_name(u), keep_outputs=keep_outputs, suffixes=(REMOTE_SUFFIX,),
                       output_suffix=output_suffix)
        and not any(u.startswith(prefix.rstrip("/") + "/") for prefix in exclude)
    ]
    return sorted(picked)
