"""Parallel exploration: any concurrent.futures.Executor gives the identical partition
(same regions, same order, bit-identical laws) as executor=None."""

from __future__ import annotations

import multiprocessing
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import mpt
from mpt import SolverSettings
from mpt.examples import double_integrator

FIELDS = ("active_offsets", "active_indices", "row_offsets", "A_unit", "b_unit", "facet_ids", "centres_unit",
          "radii", "laws_unit", "lambdas_unit")  # fmt: skip


class CountingExecutor(Executor):
    """Delegates to another executor and counts the submitted tasks."""

    def __init__(self, inner: Executor) -> None:
        self.inner = inner
        self.tasks = 0

    def submit(self, fn, /, *args, **kwargs):
        self.tasks += 1
        return self.inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait=True, *, cancel_futures=False):
        self.inner.shutdown(wait=wait, cancel_futures=cancel_futures)


def _assert_identical(a: mpt.Partition, b: mpt.Partition) -> None:
    assert a.status == b.status
    assert len(a) == len(b)
    assert [a.active_set(r) for r in range(len(a))] == [b.active_set(r) for r in range(len(b))]
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype, name
        assert np.array_equal(x, y), f"{name} differs"
    assert a.stats.candidates == b.stats.candidates
    assert a.stats.by_status == b.stats.by_status


@pytest.fixture(scope="module")
def problems(make_random_mpqp):
    return {
        "double-integrator-6": double_integrator(6),
        "double-integrator-10": double_integrator(10),
        "random": make_random_mpqp(np.random.default_rng(31), 4, 20, 3, feasible="part", part_scale=1.5),
        "degenerate-duplicates": make_random_mpqp(np.random.default_rng(32), 3, 12, 2, duplicates=3),
    }


SETTINGS = SolverSettings(chunk_size=16, task_size=3)
THREAD_REPEATS = 4


@pytest.fixture(scope="module")
def serial(problems):
    return {name: mpt.solve_mpqp(p, SETTINGS) for name, p in problems.items()}


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_thread_pool_gives_identical_partition(problems, serial):
    """Repeated, because a race shows only in some runs (each problem, THREAD_REPEATS times)."""
    for name, problem in problems.items():
        for _ in range(THREAD_REPEATS):
            with ThreadPoolExecutor(2) as pool:
                counting = CountingExecutor(pool)
                parallel = mpt.solve_mpqp(problem, SETTINGS, executor=counting)
            assert counting.tasks >= 4 and counting.tasks > parallel.stats.rounds // 2  # several tasks ran
            _assert_identical(serial[name], parallel)


@pytest.mark.parametrize("name", ["double-integrator-6", "double-integrator-10", "random", "degenerate-duplicates"])
def test_process_pool_gives_identical_partition(name, problems, serial):
    with ProcessPoolExecutor(2) as pool:
        counting = CountingExecutor(pool)
        parallel = mpt.solve_mpqp(problems[name], SETTINGS, executor=counting)
    assert counting.tasks >= 4 and counting.tasks > parallel.stats.rounds // 2
    _assert_identical(serial[name], parallel)


def test_spawned_process_pool_gives_identical_partition(problems, serial):
    """Workers started from scratch (no forked state) load the kernels themselves."""
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        parallel = mpt.solve_mpqp(problems["random"], SETTINGS, executor=pool)
    _assert_identical(serial["random"], parallel)


def test_executor_result_is_also_correct(problems, serial, assert_solved, rng):
    """The serial partition with small chunks is a correct partition in its own right."""
    assert_solved(problems["random"], serial["random"], 10_000, rng, probes=2000, what="small chunks")


def test_default_settings_with_executor(problems):
    """With the default chunk/task sizes the executor path is still identical (few or one task per round)."""
    p = problems["double-integrator-6"]
    with ProcessPoolExecutor(2) as pool:
        _assert_identical(mpt.solve_mpqp(p), mpt.solve_mpqp(p, executor=pool))


def test_progress_callback_is_called_per_round(problems):
    calls = []
    settings = SolverSettings(chunk_size=8, progress=lambda *args: calls.append(args))
    partition = mpt.solve_mpqp(problems["double-integrator-6"], settings)
    assert len(calls) == partition.stats.rounds >= 2
    regions = [c[0] for c in calls]
    assert regions == sorted(regions) and regions[-1] == len(partition)
    assert all(len(c) == 4 and c[3] >= 0 for c in calls)
