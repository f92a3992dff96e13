"""Named checkpoints of the append protocol, for fault-injection tests.

A test runs a real append in a subprocess with ``TOPOLOG_FAULT_KILL_AT=<step>[:<n>]`` and the
process sends itself SIGKILL at the n-th time (default first) it reaches that step: every step of
the protocol can then be hit deterministically, not only by luck of timing.
``TOPOLOG_FAULT_SLOW=<seconds>`` sleeps at every checkpoint, which stretches the commit so that
kills at random times land inside it. Both are read at each checkpoint (a few dozen per commit), so
they cost nothing measurable when unset.
"""

from __future__ import annotations

import os
import signal
import time

#: environment variable naming the step (and occurrence) at which to SIGKILL the current process
KILL_AT_ENV = "TOPOLOG_FAULT_KILL_AT"
#: environment variable: seconds to sleep at every checkpoint
SLOW_ENV = "TOPOLOG_FAULT_SLOW"

#: every checkpoint, in protocol order (tests iterate over these)
STEPS = (
    "copy_piece",  # --output: a piece of the original part copied (background thread, repeats)
    "copy_prefix_synced",  # --output: the original part copied and flushed
    "spill_flushed",  # a channel's buffered messages written to its spill file (repeats)
    "tail_piece_built",  # a chunk of the new tail written to its temporary file (repeats)
    "tail_built",  # the whole new tail in its temporary file; the log not yet touched
    "journal_header",  # journal temp file: header written, payload not yet
    "journal_payload",  # payload piece written (repeats)
    "journal_fsynced",
    "journal_renamed",
    "journal_dir_fsynced",
    "truncated",  # log cut back to the original data end
    "tail_piece",  # a piece of the new tail written (repeats)
    "tail_written",
    "tail_fsynced",
    "journal_unlinked",
    "committed",
    "copy_built",  # --output: the copy complete and flushed, still anonymous
    "copy_linked",  # --output over an existing file: linked under the temporary name
    "restore_piece",  # recover: a piece of the original tail written back (repeats)
    "restored",
)

_counts: dict[str, int] = {}


def checkpoint(step: str) -> None:
    """Mark that the protocol reached ``step``; kill or slow the process when a test asks for it."""
    slow = os.environ.get(SLOW_ENV)
    if slow:
        time.sleep(float(slow))
    target = os.environ.get(KILL_AT_ENV)
    if not target:
        return
    name, _, nth = target.partition(":")
    if name != step:
        return
    _counts[step] = _counts.get(step, 0) + 1
    if _counts[step] >= int(nth or 1):
        os.kill(os.getpid(), signal.SIGKILL)
