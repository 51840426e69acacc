"""Process pools whose workers do not outlive the process that started them.

A :class:`concurrent.futures.ProcessPoolExecutor` worker waits on its task pipe; when the
parent is killed (``SIGTERM``, ``SIGKILL``) the write end of that pipe stays open in the
sibling workers, so they would wait forever. Each worker of :func:`worker_pool` runs a
daemon thread that ends it once its parent process is gone.
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

PARENT_POLL_S = 0.5
"""Seconds between a worker's checks that its parent is alive."""


def _watch(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:  # re-parented: the starting process is gone
            os._exit(1)


def _start_watch(parent: int) -> None:
    threading.Thread(target=_watch, args=(parent,), name="uqh-empc-parent-watch", daemon=True).start()


def worker_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers that exit within :data:`PARENT_POLL_S` of their parent's death.

    Parameters
    ----------
    jobs : int
        Number of worker processes (>= 1).
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer; got {jobs!r}")
    return ProcessPoolExecutor(max_workers=jobs, initializer=_start_watch, initargs=(os.getpid(),))
