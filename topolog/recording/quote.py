"""Quote a string taken from a file in an error message, without pasting the file into it.

An encoding name, a format string or a compression name comes from an untrusted file: it may be
20,000 characters long or binary. Messages show it with :func:`quoted`: its repr when short and
printable, else its start, its length and what kind of text it is.
"""

from __future__ import annotations

#: characters of a value shown in a message
LIMIT = 40


def quoted(value: str | bytes, limit: int = LIMIT) -> str:
    """``value`` for a one-line message: ``'jpeg'``, or ``'jpegjpegjp...' (20000 characters)``.

    Parameters
    ----------
    value : str or bytes
        Text (or bytes) read from a file.
    limit : int
        Characters of it shown at most.

    Returns
    -------
    str
        The repr of ``value`` when it is at most ``limit`` long; otherwise the repr of its first
        ``limit`` characters followed by ``...`` and its length, with ``binary`` when it holds
        control or undecodable characters. Never a line break.
    """
    text = value.decode("utf-8", "replace") if isinstance(value, bytes) else value
    unit = "bytes" if isinstance(value, bytes) else "characters"
    if len(text) <= limit:
        return repr(value)
    binary = any(not c.isprintable() for c in text[:4096]) or "\ufffd" in text[:4096]
    kind = f"{len(value)} {unit}" + (", binary" if binary else "")
    return f"{text[:limit]!r}... ({kind})"
