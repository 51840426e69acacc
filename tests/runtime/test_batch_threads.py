"""Large native batches split over threads (uqh_empc.runtime.batch_threads)."""

from __future__ import annotations

import ctypes
import os
import threading

import numpy as np
import pytest

from crt_support import SEED, reference_ordered, sample_box
from uqh_empc.runtime import Status, batch_threads, native


def test_split_batch_equals_one_call(table_set, monkeypatch):
    """Any number of threads gives the scalar reference's results, row for row (statuses too)."""
    if not native.available():
        pytest.skip(f"native path unavailable: {native.unavailable_reason()}")
    rng = np.random.default_rng(SEED + 7)
    loop, mode = table_set.controllers[-1]
    table = table_set.controller(loop, mode)
    count = 3 * batch_threads.MIN_SHARE + 17  # three shares, uneven
    theta = sample_box(table, rng, count)
    theta[:: 997, 0] = table.arrays["theta_hi"][0] * 3.0  # outside the box, in every share
    theta[5:: 1009, -1] = np.nan
    results = {}
    for threads in ("1", "2", "3"):
        monkeypatch.setenv(batch_threads.ENV_THREADS, threads)
        results[threads] = table_set.evaluate_batch(loop, mode, theta)
    for ev in results.values():
        for name in ("du0", "status", "law"):
            assert np.array_equal(getattr(ev, name), getattr(results["1"], name), equal_nan=True)
    ev = results["3"]
    assert np.all(ev.status[:: 997] == Status.OUTSIDE_BOX) and np.all(ev.status[5:: 1009] == Status.NON_FINITE)
    # against the scalar reference order on a sample of the rows of every share
    rows = np.concatenate([np.arange(0, count, 211), [count - 1]])
    r_ref, d_ref, _, _, _ = reference_ordered(table, theta[rows])
    ok = r_ref >= 0
    assert np.array_equal(ev.law[rows][ok], r_ref[ok]) and np.array_equal(ev.du0[rows][ok], d_ref[ok])
    assert np.array_equal(ev.status[rows][~ok], -r_ref[~ok])


def test_batch_handle_releases_the_gil(table_set):
    """The batch goes through a CDLL function (the GIL is released), the single call through PyDLL."""
    if not native.available():
        pytest.skip(f"native path unavailable: {native.unavailable_reason()}")
    loop, mode = table_set.controllers[0]
    evaluator = table_set.controller(loop, mode)._native_evaluator()
    assert not evaluator._batch._flags_ & ctypes._FUNCFLAG_PYTHONAPI
    assert evaluator._fn._flags_ & ctypes._FUNCFLAG_PYTHONAPI


def test_run_split_shares():
    seen, lock = [], threading.Lock()

    def run(lo, hi):
        with lock:
            seen.append((lo, hi))

    assert batch_threads.run_split(run, 2 * batch_threads.MIN_SHARE - 1, threads=4) == 1
    assert seen == [(0, 2 * batch_threads.MIN_SHARE - 1)]
    seen.clear()
    count = 5 * batch_threads.MIN_SHARE
    assert batch_threads.run_split(run, count, threads=3) == 3
    seen.sort()
    assert seen[0][0] == 0 and seen[-1][1] == count
    assert all(a[1] == b[0] for a, b in zip(seen, seen[1:]))  # contiguous, no row twice
    seen.clear()
    assert batch_threads.run_split(run, 0, threads=2) == 1 and seen == [(0, 0)]


def test_run_split_raises_a_share_error():
    def run(lo, hi):
        if lo > 0:
            raise RuntimeError(f"share {lo}")

    with pytest.raises(RuntimeError, match="share"):
        batch_threads.run_split(run, 4 * batch_threads.MIN_SHARE, threads=2)


@pytest.mark.parametrize("raw", ["0", "-2", "two", "1.5"])
def test_bad_thread_count_names_the_variable(monkeypatch, raw):
    monkeypatch.setenv(batch_threads.ENV_THREADS, raw)
    with pytest.raises(ValueError, match="UQH_EMPC_THREADS"):
        batch_threads.batch_threads()
    with pytest.raises(ValueError, match="threads"):
        batch_threads.run_split(lambda lo, hi: None, 10, threads=0)


def test_default_is_the_usable_cpus(monkeypatch):
    monkeypatch.delenv(batch_threads.ENV_THREADS, raising=False)
    assert batch_threads.batch_threads() >= 1
    monkeypatch.setenv(batch_threads.ENV_THREADS, " 3 ")
    assert batch_threads.batch_threads() == 3


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
def test_split_batch_in_a_forked_child():
    """A child forked after the pool exists gets its own pool instead of waiting for dead threads."""
    seen = []
    batch_threads.run_split(lambda lo, hi: seen.append(hi - lo), 4 * batch_threads.MIN_SHARE, threads=2)
    assert sorted(seen) == [2 * batch_threads.MIN_SHARE] * 2
    pid = os.fork()
    if pid == 0:  # the child: exit 0 only when the split batch completes
        done = []
        try:
            batch_threads.run_split(lambda lo, hi: done.append(hi - lo), 4 * batch_threads.MIN_SHARE, threads=2)
        finally:
            os._exit(0 if sum(done) == 4 * batch_threads.MIN_SHARE else 1)
    for _ in range(200):  # up to 20 s: a hung child fails the test instead of hanging it
        finished, status = os.waitpid(pid, os.WNOHANG)
        if finished:
            assert os.waitstatus_to_exitcode(status) == 0
            return
        threading.Event().wait(0.1)
    os.kill(pid, 9)
    os.waitpid(pid, 0)
    pytest.fail("the split batch in the forked child did not finish")
