"""Process pools whose workers do not outlive the process that started them, and stop at once.

A :class:`concurrent.futures.ProcessPoolExecutor` worker waits on its task pipe; when the
parent is killed (``SIGTERM``, ``SIGKILL``) the write end of that pipe stays open in the
sibling workers, so they would wait forever. Each worker of :func:`worker_pool` runs a
daemon thread that ends it once its parent process is gone.

A terminal's Ctrl-C sends ``SIGINT`` to the whole foreground process group, workers included. A
worker's ``KeyboardInterrupt`` raised inside the pool's own queue calls (not inside the task)
leaves the executor's bookkeeping half done, and the parent's ``shutdown(wait=True)`` then waits
on it forever (decision F-1). So the workers ignore ``SIGINT``: only the parent handles it, by
:func:`stop_pool` (queued tasks cancelled, running workers terminated and reaped).

The pool's workers build tables, so they run the pinned BLAS kernels of
:mod:`uqh_empc.environment`: where this process does not (its OpenBLAS chose other kernels when it
was loaded), the workers are started fresh (``spawn``) with the pinning variables set.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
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
    """The workers' initializer: ``SIGINT`` ignored (the parent stops the pool), ``SIGTERM`` its default
    (a forked worker would inherit the command's handler that turns it into an interrupt), the
    parent watched."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    threading.Thread(target=_watch, args=(parent,), name="uqh-empc-parent-watch", daemon=True).start()


STOP_JOIN_S = 2.0
"""Seconds :func:`stop_pool` waits for each terminated worker to exit before killing it."""


def stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop ``pool`` now: cancel its queued tasks, terminate its running workers and reap them.

    For an interrupted build, whose workers hold nothing that must be kept (the parent writes the
    table set). Returns within about :data:`STOP_JOIN_S` per worker.
    """
    processes = list((getattr(pool, "_processes", None) or {}).values())  # CPython's pool (3.14: terminate_workers)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(STOP_JOIN_S)
        if process.is_alive():
            process.kill()
            process.join(STOP_JOIN_S)


def worker_pool(jobs: int) -> ProcessPoolExecutor:
    """A process pool of ``jobs`` workers that exit within :data:`PARENT_POLL_S` of their parent's death.

    Parameters
    ----------
    jobs : int
        Number of worker processes (>= 1).

    Returns
    -------
    concurrent.futures.ProcessPoolExecutor
        Forked workers where this process runs the pinned BLAS kernels, else spawned ones started
        with :func:`uqh_empc.environment.pinned_blas_variables`.
    """
    from uqh_empc.environment import pinned_blas_variables, runs_pinned_blas

    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a positive integer; got {jobs!r}")
    if runs_pinned_blas():  # forked workers inherit this process's kernels
        return ProcessPoolExecutor(max_workers=jobs, initializer=_start_watch, initargs=(os.getpid(),))
    return _PinnedPool(jobs, pinned_blas_variables())


class _PinnedPool(ProcessPoolExecutor):
    """A spawning pool whose workers start with ``variables`` in their environment.

    The variables are set in this process's environment from the pool's creation to its shutdown,
    the time in which it starts workers (a spawned process inherits the environment; a library reads
    them when it is loaded), and restored afterwards.
    """

    def __init__(self, jobs: int, variables: dict[str, str]) -> None:
        self._saved = {k: os.environ.get(k) for k in variables}
        os.environ.update(variables)
        try:
            super().__init__(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                             initializer=_start_watch, initargs=(os.getpid(),))  # fmt: skip
        except BaseException:
            self._restore()
            raise

    def _restore(self) -> None:
        for key, value in self._saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        self._saved = {}

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        try:
            super().shutdown(wait=wait, cancel_futures=cancel_futures)
        finally:
            self._restore()
