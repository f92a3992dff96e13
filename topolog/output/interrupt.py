"""Signals during an append: SIGTERM and SIGHUP roll back like Ctrl-C, and nothing stops a restore.

Python turns SIGINT into ``KeyboardInterrupt``, so an append interrupted by Ctrl-C runs its rollback
and puts the original bytes back at once. SIGTERM and SIGHUP kill the process by default: the log
then stays cut short until ``topolog recover`` (the journal keeps it safe, as for SIGKILL). The
command line installs :func:`terminate_as_exit` for the duration of a command, so that those two
raise :class:`Terminated` instead and take the same rollback path.

:func:`shielded` keeps every one of the three signals from interrupting a block (the restore of a
log from its journal): a signal that arrives meanwhile is delivered again right after it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

#: the signals that stop a command and that :func:`shielded` holds back
SIGNALS = tuple(
    s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None
)


class Terminated(SystemExit):
    """Raised in the main thread on SIGTERM or SIGHUP (exit code 128 + the signal number)."""

    def __init__(self, signum: int) -> None:
        super().__init__(128 + signum)
        self.signum = signum

    @property
    def name(self) -> str:
        """``"SIGTERM"`` or ``"SIGHUP"``."""
        return signal.Signals(self.signum).name


def _raise_terminated(signum: int, frame: FrameType | None) -> None:
    raise Terminated(signum)


def _in_main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def terminate_as_exit() -> Iterator[None]:
    """For the duration of the block, SIGTERM and SIGHUP raise :class:`Terminated`.

    A signal that is ignored (``nohup`` ignores SIGHUP) stays ignored. Outside the main thread
    this does nothing (Python runs signal handlers in the main thread only).
    """
    if not _in_main_thread():
        yield
        return
    previous: dict[int, Any] = {}
    for sig in SIGNALS:
        if sig == signal.SIGINT or signal.getsignal(sig) == signal.SIG_IGN:
            continue
        previous[sig] = signal.signal(sig, _raise_terminated)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)


@contextlib.contextmanager
def shielded() -> Iterator[None]:
    """Hold back SIGINT, SIGTERM and SIGHUP during the block.

    The first signal that came is delivered again (to the handler in force before) once the block
    is done. Outside the main thread the block runs unshielded.
    """
    if not _in_main_thread():
        yield
        return
    pending: list[int] = []

    def defer(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous: dict[int, Any] = {}
    for sig in SIGNALS:
        if signal.getsignal(sig) != signal.SIG_IGN:
            previous[sig] = signal.signal(sig, defer)
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, signal.SIG_DFL if handler is None else handler)
        if pending:
            signal.raise_signal(pending[0])
