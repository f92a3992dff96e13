"""Signals during an append: SIGTERM/SIGHUP raise like Ctrl-C, and nothing interrupts a restore."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.output.mcapgen import T0, make_plain_mcap
from topolog.output import AnnotationSink
from topolog.output.interrupt import Terminated, shielded, terminate_as_exit
from topolog.output.journal import journal_path, journal_temp_path

SCHEMA = b'{"title": "t", "type": "object"}'


@pytest.fixture(autouse=True)
def _ctrl_c_raises() -> Iterator[None]:
    """Give SIGINT Python's own handler, whatever the parent ignored.

    A shell without job control starts a background job with SIGINT ignored, and an ignored
    signal stays ignored (as under nohup, by design).
    """
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def _wait_for_signal() -> None:
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:  # the handler runs between bytecodes of this loop
        time.sleep(0.001)


def test_sigterm_and_sighup_raise_terminated_inside_and_not_after() -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        with pytest.raises(Terminated) as caught:
            with terminate_as_exit():
                os.kill(os.getpid(), sig)
                _wait_for_signal()
        assert caught.value.code == 128 + sig and caught.value.name == signal.Signals(sig).name
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_signal_during_a_shielded_block_is_delivered_after_it() -> None:
    done = []
    with pytest.raises(KeyboardInterrupt):
        with shielded():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # (would raise here, unshielded)
            done.append("finished")
    assert done == ["finished"]
    with pytest.raises(Terminated):
        with terminate_as_exit(), shielded():
            os.kill(os.getpid(), signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGINT)  # only the first one is delivered again
            time.sleep(0.05)
            done.append("again")
    assert done == ["finished", "again"]


def test_signals_during_the_restore_of_a_failed_commit_do_not_stop_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = make_plain_mcap(tmp_path / "a.mcap")
    original = path.read_bytes()

    def fault(step: str) -> None:
        if step == "tail_written":
            os.kill(os.getpid(), signal.SIGTERM)  # the first signal: rolls the append back
            _wait_for_signal()
        if step == "restore_piece":  # then Ctrl-C and SIGTERM again, in the middle of the restore
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)

    for module in ("topolog.output.mcap_append", "topolog.output.journal"):
        monkeypatch.setattr(f"{module}.checkpoint", fault)
    with pytest.raises((Terminated, KeyboardInterrupt)):
        with terminate_as_exit():
            with AnnotationSink.open(path) as sink:
                cid = sink.add_channel("/topolog/x", schema_name="t", schema_data=SCHEMA)
                for i in range(50):
                    sink.write(cid, T0 + i, b'{"values": [1, 2, 3]}')
    assert path.read_bytes() == original
    assert not journal_path(path).exists() and not journal_temp_path(path).exists()
