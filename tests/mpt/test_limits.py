"""Limits end the solve with a status and a partial partition whose regions are still exact."""

from __future__ import annotations

import time

import numpy as np
import pytest

import mpt
from mpt import SolveStatus, SolverSettings


def _assert_exact_partial(problem, partial, full_sets, rng, tol, n_samples=5000):
    """Every stored region is a true critical region: its active set is optimal, its law is z*."""
    assert 0 < len(partial)
    sets = [partial.active_set(r) for r in range(len(partial))]
    assert len(set(sets)) == len(sets)
    assert set(sets) <= full_sets
    report = mpt.check_partition(problem, partial, n_samples, rng)
    assert report.overlaps == 0 and report.spurious == 0, report.as_dict()
    assert report.max_error <= tol.error, report.as_dict()
    assert report.max_kkt <= tol.kkt, report.as_dict()
    return report


@pytest.mark.parametrize("limit", [1, 5, 40])
def test_region_limit(limit, double_integrators, rng, tol):
    problem, full = double_integrators[10]
    assert len(full) > 40
    partial = mpt.solve_mpqp(problem, SolverSettings(max_regions=limit, chunk_size=4))
    assert partial.status == SolveStatus.REGION_LIMIT
    assert limit <= len(partial) < len(full)
    full_sets = {full.active_set(r) for r in range(len(full))}
    report = _assert_exact_partial(problem, partial, full_sets, rng, tol)
    assert report.holes > 0  # partial: some feasible points are not covered yet
    assert partial.summary()["status"] == "REGION_LIMIT"
    # queries still work on a partial partition
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(100, 2))
    idx = partial.locate(theta)
    assert idx.shape == (100,) and np.all(idx < len(partial))


def test_region_limit_at_or_above_the_count_solves(double_integrators):
    problem, full = double_integrators[5]
    p = mpt.solve_mpqp(problem, SolverSettings(max_regions=len(full) + 1))
    assert p.status == SolveStatus.SOLVED and len(p) == len(full)


def test_region_limit_on_hard_attitude(hard_attitude, rng, tol):
    problem, full = hard_attitude
    partial = mpt.solve_mpqp(problem, SolverSettings(max_regions=300))
    assert partial.status == SolveStatus.REGION_LIMIT
    assert 300 <= len(partial) < len(full)
    _assert_exact_partial(problem, partial, {full.active_set(r) for r in range(len(full))}, rng, tol, 2000)


def test_time_limit_gives_partial_partition(hard_attitude, rng, tol):
    problem, full = hard_attitude
    partial = mpt.solve_mpqp(problem, SolverSettings(time_limit=0.5, chunk_size=64))
    assert partial.status == SolveStatus.TIME_LIMIT
    assert len(partial) < len(full)
    if len(partial):
        _assert_exact_partial(problem, partial, {full.active_set(r) for r in range(len(full))}, rng, tol, 2000)


def test_tiny_time_limit_is_a_time_limit_not_infeasible(double_integrators):
    problem, _ = double_integrators[10]
    partial = mpt.solve_mpqp(problem, SolverSettings(time_limit=1e-9))
    assert partial.status == SolveStatus.TIME_LIMIT
    assert len(partial) <= 1


def test_limits_do_not_change_the_regions_found_first(double_integrators):
    """A region-limited solve is a prefix of the unlimited one with the same chunk size."""
    problem, _ = double_integrators[8]
    settings = SolverSettings(chunk_size=4)
    full = mpt.solve_mpqp(problem, settings)
    partial = mpt.solve_mpqp(problem, SolverSettings(chunk_size=4, max_regions=10))
    k = len(partial)
    assert [partial.active_set(r) for r in range(k)] == [full.active_set(r) for r in range(k)]
    np.testing.assert_array_equal(partial.laws_unit, full.laws_unit[:k])


def test_time_limit_is_honoured_inside_the_coverage_repair(double_integrators, monkeypatch):
    from mpt import explore as explore_module

    problem, full = double_integrators[10]
    assert full.status == SolveStatus.SOLVED and len(full) > 40
    drain = explore_module._Exploration._drain

    def drain_then_expire(self):
        status = drain(self)
        self.deadline = time.perf_counter() - 1.0  # the limit passes as the walk ends
        return status

    monkeypatch.setattr(explore_module._Exploration, "_drain", drain_then_expire)
    monkeypatch.setattr(explore_module, "REPAIR_CHECK_EVERY", 1)
    partial = mpt.solve_mpqp(problem, SolverSettings(time_limit=3600.0))
    assert partial.status == SolveStatus.TIME_LIMIT
    assert len(partial) == len(full)  # the walk's regions are kept
    monkeypatch.undo()
    assert mpt.solve_mpqp(problem, SolverSettings(time_limit=3600.0)).status == SolveStatus.SOLVED
