"""Long commands stop within a second or two of Ctrl-C or ``kill``, and leave nothing half-written.

One mechanism for every long command (``lilo data generate``, ``lilo memory add|evolve``, ``lilo eval``,
``lilo experiment``, ``lilo bench``): SIGTERM raises ``KeyboardInterrupt`` in the main thread as SIGINT does
(:func:`terminate_as_interrupt`, which the ``lilo`` CLI holds around every command), and the process pools
of those commands (:func:`worker_pool`) kill their workers when the run is interrupted instead of waiting for
the tasks they are running, which take seconds each. Workers also watch their parent and exit when it is
gone, even by SIGKILL, which no handler sees. Every output goes through :mod:`lilo_common.atomic` (temp file +
rename), so a killed worker leaves at most a temp file, which the next run removes. Once the interrupted
command has unwound (every ``with`` and ``finally`` run), the program ends at once (:func:`end_interrupted`)
instead of waiting for helper threads that nothing can interrupt, such as the reasoner's model evaluating a
prompt in C. An interrupt that arrives while numba compiles or types a call waits until numba returns
(:func:`raise_interrupt`): raised inside it, it would be lost.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import get_all_start_methods, get_context
from typing import NoReturn

#: How often a pool worker checks that its parent is alive.
PARENT_WATCH_S = 0.5


def watch_parent() -> None:
    """Pool-worker initializer: exit as soon as the parent is gone (SIGKILL leaves no chance to stop us)."""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(PARENT_WATCH_S)
        os._exit(1)

    threading.Thread(target=watch, name='parent-watch', daemon=True).start()


#: How soon an interrupt that arrived inside numba is raised again (:func:`raise_interrupt`).
REDELIVER_S = 0.05


def _inside_numba(frame) -> bool:
    """Whether numba's own Python code is on the stack of ``frame``: its compiler and its dispatcher's typing
    of a call. An exception raised there does not reach the command: type inference catches what a callee's
    compilation raises and tries again, and the dispatcher, called from C, reports "returned a result with an
    exception set" (SystemError). An interrupt that lands there is lost, or ends the run with a traceback,
    and the program then waits for its helper threads; CI saw both while a kernel compiled."""
    numba = sys.modules.get('numba')
    if numba is None:
        return False
    root = os.path.dirname(numba.__file__) + os.sep
    while frame is not None:
        if frame.f_code.co_filename.startswith(root):
            return True
        frame = frame.f_back
    return False


def raise_interrupt(signum: int, frame) -> None:
    """The handler :func:`terminate_as_interrupt` installs: KeyboardInterrupt, except inside numba, where the
    same signal is sent again in :data:`REDELIVER_S` until it arrives in code that lets it through."""
    if _inside_numba(frame):
        again = threading.Timer(REDELIVER_S, signal.pthread_kill, (threading.main_thread().ident, signum))
        again.daemon = True
        again.start()
        return
    raise KeyboardInterrupt


@contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM, and SIGINT unless it is ignored (a script's background job), raise KeyboardInterrupt in the
    main thread while the block lasts (:func:`raise_interrupt`): a ``kill`` stops a run as Ctrl-C does, the pool
    shut down, every finished result already on disk. Off the main thread a no-op."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    signums = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not where it starts ignored
        signums.append(signal.SIGINT)
    previous = {signum: signal.signal(signum, raise_interrupt) for signum in signums}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def end_interrupted(code: int) -> NoReturn:
    """End the program with ``code`` now, without joining its remaining threads.

    For a program's entry point, after the interrupted command has unwound. Python joins every non-daemon
    thread at exit, and a thread pool's threads are non-daemon: a SIGTERM'd ``lilo experiment efficiency``
    waited 2.5 s for the reasoner's thread to finish evaluating its prompt prefix, a call into llama.cpp that
    no signal reaches. Nothing is lost by not waiting: outputs are committed atomically as they finish, and
    what a helper thread was computing is abandoned anyway. Streams and log handlers are flushed first.
    """
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass  # a closed or broken stream has nothing left to flush
    os._exit(code)


@contextmanager
def worker_pool(workers: int, method: str | None = None) -> Iterator[ProcessPoolExecutor]:
    """A process pool of ``workers`` that watch their parent; when the block raises (Ctrl-C, SIGTERM, an
    error), the workers are killed at once rather than waited for. ``method``: the start method (default:
    fork where there is one, so workers start in milliseconds with everything already imported)."""
    method = method or ('fork' if 'fork' in get_all_start_methods() else 'spawn')
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context(method), initializer=watch_parent)
    try:
        yield pool
    except BaseException:
        # the executor has no public way to stop running tasks; its worker processes are in _processes
        procs = list((getattr(pool, '_processes', None) or {}).values())
        for proc in procs:
            proc.kill()
        for proc in procs:  # reaped here: the program may end at once (end_interrupted), leaving them to init
            proc.join(timeout=1.0)
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
