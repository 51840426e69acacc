"""Large native batches split over threads.

The C batch call (``uqh_empc_native_batch``) releases the GIL, and every parameter of a batch
is evaluated on its own (the descriptor is read-only, the runtime keeps no state), so a large
batch is cut into contiguous shares that run at once on a shared thread pool. The results are
the same element for element whatever the number of threads: each share writes its own rows of
the output arrays.

The number of threads is ``$UQH_EMPC_THREADS`` when set (``1`` keeps every batch on the calling
thread), else the CPUs this process may run on. A batch is split only when every share has at
least :data:`MIN_SHARE` parameters: below that the pool's hand-off costs more than it saves.
Stdlib only (and :mod:`uqh_empc.limits`); the pool is created on the first split batch, not at import.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

from uqh_empc.limits import positive_int_env

__all__ = ["ENV_THREADS", "MIN_SHARE", "batch_threads", "run_split"]

ENV_THREADS = "UQH_EMPC_THREADS"
"""Threads of a large batch (a positive integer; default: the usable CPUs)."""

MIN_SHARE = 8192
"""Fewest parameters per thread of a split batch."""

_lock = threading.Lock()
_pools: dict[int, ThreadPoolExecutor] = {}
_state = {"fork_hook": False}  # the at-fork hook is registered with the first pool, once


def batch_threads() -> int:
    """Threads a large batch is split over: ``$UQH_EMPC_THREADS``, else the usable CPUs.

    Raises
    ------
    ValueError
        ``UQH_EMPC_THREADS`` is set but not a positive integer.
    """
    n = positive_int_env(ENV_THREADS)
    if n is not None:
        return n
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # no affinity on this platform
        return os.cpu_count() or 1


def _forget_pools() -> None:
    """In a forked child: the parent's pool threads do not exist there, so start afresh."""
    global _lock
    _lock = threading.Lock()
    _pools.clear()


def _pool(n: int) -> ThreadPoolExecutor:
    with _lock:
        pool = _pools.get(n)
        if pool is None:
            if not _pools and hasattr(os, "register_at_fork") and not _state["fork_hook"]:
                os.register_at_fork(after_in_child=_forget_pools)
                _state["fork_hook"] = True
            pool = _pools[n] = ThreadPoolExecutor(max_workers=n, thread_name_prefix="uqh-empc-batch")
        return pool


def run_split(run: Callable[[int, int], None], count: int, threads: int | None = None) -> int:
    """Call ``run(lo, hi)`` over contiguous shares of ``range(count)``, in parallel when large.

    Parameters
    ----------
    run : callable
        ``run(lo, hi)`` evaluates rows ``lo:hi``; it must release the GIL to gain anything and
        write only its own rows.
    count : int
        Number of rows.
    threads : int, optional
        Upper bound on the threads (default :func:`batch_threads`).

    Returns
    -------
    int
        The number of shares used (1: ``run(0, count)`` on the calling thread).
    """
    n = batch_threads() if threads is None else threads
    if n < 1:
        raise ValueError(f"threads must be a positive integer; got {threads!r}")
    shares = max(1, min(n, count // MIN_SHARE))
    if shares == 1:
        run(0, count)
        return 1
    bounds = [count * i // shares for i in range(shares + 1)]
    # the calling thread takes the first share itself while the pool runs the others
    futures = [_pool(shares - 1).submit(run, lo, hi) for lo, hi in zip(bounds[1:-1], bounds[2:])]
    try:
        run(bounds[0], bounds[1])
    finally:
        for future in futures:
            future.result()  # re-raises a share's exception
    return shares
