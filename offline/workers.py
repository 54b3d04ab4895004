"""Worker processes of a build: they die with the build and leave its signals to it.

Why: the sweep runs on a ``ProcessPoolExecutor``. Forked workers inherit the builder's SIGTERM
handler, so a cancel (SIGTERM to the builder's process group) made each of them print a
``BuildCancelled`` traceback, and a builder killed with SIGKILL left them running for good,
holding the store open. Each worker therefore asks Linux for SIGKILL when its parent dies
(``PR_SET_PDEATHSIG``; elsewhere it is a no-op) and ignores SIGTERM and Ctrl-C: the builder
handles them for the whole build and stops its pool, whose workers finish the column they are
on (a short wait) and exit. Killing them instead is not safe: a worker killed while
writing its result leaves half a message in the result pipe, and the pool's manager thread then
waits for the rest forever, and with it the builder's exit.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

PR_SET_PDEATHSIG = 1  # <sys/prctl.h>


def die_with_parent(parent: int) -> None:
    """SIGKILL this process when its parent dies (Linux); exit now if it already has."""
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)


def init_worker(parent: int) -> None:
    """``ProcessPoolExecutor`` initializer of the build's workers."""
    die_with_parent(parent)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def build_pool(workers: int | None) -> ProcessPoolExecutor:
    """A process pool whose workers follow :func:`init_worker`."""
    return ProcessPoolExecutor(
        max_workers=workers, initializer=init_worker, initargs=(os.getpid(),)
    )


def stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool soon: drop the tasks not started and wait for the running ones only."""
    pool.shutdown(wait=True, cancel_futures=True)
