"""Ctrl-C and SIGTERM become KeyboardInterrupt in code that lets it through (lilo_common.stopping)."""

from __future__ import annotations

import os
import signal
import time

import numba
import pytest
from numba.extending import overload

from lilo_common.stopping import terminate_as_interrupt


def _plus_one(x):
    return x + 1


def test_an_interrupt_during_numba_compilation_arrives_once_the_kernel_is_compiled():
    """A signal that arrives while numba types a call is held until numba has returned: raised inside its
    type inference, the interrupt would be caught there (or turned into another error) and the run go on."""
    seen = []

    @overload(_plus_one)
    def _typing(x):  # Python that numba's type inference runs while it compiles `caller`
        t0 = time.monotonic()
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            while time.monotonic() - t0 < 0.3:
                pass
        except KeyboardInterrupt:
            seen.append('raised inside numba')
            raise
        return lambda x: x + 1

    @numba.njit
    def caller(x):
        return _plus_one(x)

    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt), terminate_as_interrupt():
        seen.append(caller(1))
        time.sleep(60)  # where the interrupt lands
    assert seen == [2]
    assert time.monotonic() - t0 < 30  # generous: a busy machine; the sleep alone would be 60 s


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_either_signal_interrupts_and_the_handlers_come_back(signum):
    # Python's own SIGINT handler, as in a terminal (a background job of a script starts with SIGINT ignored)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        with pytest.raises(KeyboardInterrupt), terminate_as_interrupt():
            os.kill(os.getpid(), signum)
            time.sleep(60)
        assert {s: signal.getsignal(s) for s in before} == before
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_an_ignored_sigint_stays_ignored():
    """A script's background job starts with SIGINT ignored; Ctrl-C meant for the script must not stop it."""
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with terminate_as_interrupt():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, previous)
