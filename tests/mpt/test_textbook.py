"""Textbook problem: MPC of the double integrator, N = 2..10 (``mpt.examples.double_integrator``).

Oracle: the tight online QP (DAQP) at >= 10^4 uniform samples plus facet probe
points, the partition invariants, KKT at every Chebyshev centre, an independent
re-check in original coordinates, and a second online solver (Clarabel).
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt.examples import double_integrator

HORIZONS = list(range(2, 11))
N_SAMPLES = 10_000


@pytest.mark.parametrize("N", HORIZONS)
def test_double_integrator_invariants(N, double_integrators, assert_solved, rng):
    problem, partition = double_integrators[N]
    report = assert_solved(problem, partition, N_SAMPLES, rng, probes=4000, what=f"double integrator N={N}")
    # the box is only partly feasible (|x_i| <= 10 and |u| <= 1): the spurious test is not vacuous
    assert 0.2 * N_SAMPLES < report.n_feasible < 0.9 * report.n_samples
    assert np.all(partition.radii >= partition.tolerances.min_radius)


@pytest.mark.parametrize("N", [2, 5, 10])
def test_double_integrator_independent_cross_check(N, double_integrators, cross_check, probe_points, rng):
    problem, partition = double_integrators[N]
    theta = np.vstack([rng.uniform(problem.theta_lo, problem.theta_hi, size=(3000, 2)),
                       probe_points(partition, rng, 2000)])  # fmt: skip
    cross_check(problem, partition, theta)




@pytest.mark.parametrize("N", [2, 6, 10])
def test_double_integrator_check_partition_with_clarabel(N, double_integrators, assert_solved, rng, tol):
    """Clarabel stops with InsufficientProgress at a few parameters (N = 10: 1 of 3000): those are
    oracle failures, not table errors (a failure is neither a hole nor a spurious point)."""
    problem, partition = double_integrators[N]
    assert_solved(problem, partition, 3000, rng, oracle="clarabel", error_tol=tol.error_clarabel, relative=True,
                  what=f"double integrator N={N} vs Clarabel", max_oracle_failures=3)  # fmt: skip


@pytest.mark.parametrize("N", [2, 6, 10])
def test_double_integrator_against_clarabel_directly(N, double_integrators, rng, tol):
    """Second oracle, called here with its statuses told apart: Solved, PrimalInfeasible, or a failure."""
    import clarabel
    from scipy import sparse

    problem, partition = double_integrators[N]
    P = sparse.triu(sparse.csc_matrix(problem.H)).tocsc()
    A = sparse.csc_matrix(problem.G)
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    settings.tol_ktratio = 1e-8
    cones = [clarabel.NonnegativeConeT(problem.n_constraints)]
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(3000, 2))
    z_table = partition.evaluate(theta)
    failures = mismatched = 0
    worst = 0.0
    for t, z in zip(theta, z_table):
        sol = clarabel.DefaultSolver(P, problem.f + problem.F @ t, A, problem.w + problem.S @ t, cones, settings).solve()
        status = str(sol.status)
        if status == "Solved":
            x = np.asarray(sol.x)
            if np.isnan(z[0]):
                mismatched += 1
            else:
                worst = max(worst, float(np.max(np.abs(z - x)) / (1.0 + np.max(np.abs(x)))))
        elif status == "PrimalInfeasible":
            mismatched += int(not np.isnan(z[0]))
        else:
            failures += 1
    assert mismatched == 0
    assert failures <= 0.005 * len(theta)
    assert worst <= tol.error_clarabel


@pytest.mark.filterwarnings("ignore:The default value of raise_error")
@pytest.mark.parametrize("N", [3, 10])
def test_double_integrator_against_osqp(N, double_integrators, assert_solved, rng, tol):
    problem, partition = double_integrators[N]
    assert_solved(problem, partition, 1000, rng, oracle="osqp", error_tol=tol.error_clarabel, relative=True,
                  what=f"double integrator N={N} vs OSQP")  # fmt: skip


@pytest.mark.parametrize("N", [2, 7])
def test_double_integrator_is_odd_symmetric(N, double_integrators, rng, tol):
    """The problem is invariant under (theta, z) -> (-theta, -z): so is the explicit solution."""
    problem, partition = double_integrators[N]
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(5000, 2))
    z, z_neg = partition.evaluate(theta), partition.evaluate(-theta)
    assert np.array_equal(np.isnan(z), np.isnan(z_neg))
    ok = ~np.isnan(z[:, 0])
    np.testing.assert_allclose(z_neg[ok], -z[ok], atol=tol.law_equal, rtol=0)


@pytest.mark.parametrize("N", [2, 5])
def test_unconstrained_region_is_lqr_like(N, double_integrators, tol):
    """The region holding theta = 0 has the empty active set and the law -H^{-1} F theta."""
    problem, partition = double_integrators[N]
    r = partition.locate(np.zeros(2))
    assert r >= 0
    region = partition.region(r)
    assert region.active_set == ()
    np.testing.assert_allclose(region.K, -np.linalg.solve(problem.H, problem.F), atol=1e-10)
    np.testing.assert_allclose(region.k, 0.0, atol=1e-12)


@pytest.mark.parametrize("N", [3, 8])
def test_law_is_continuous_across_facets(N, double_integrators, tol):
    """z*(theta) is continuous: on a shared facet every region holding the point gives the same z."""
    problem, partition = double_integrators[N]
    A, b = np.asarray(partition.A_unit), np.asarray(partition.b_unit)
    owner = np.repeat(np.arange(len(partition)), np.diff(partition.row_offsets))
    c = partition.centres_unit[owner]
    feet = c + (b - np.einsum("ij,ij->i", A, c))[:, None] * A
    feet = feet[np.all(np.abs(feet) <= 1.0, axis=1)]
    shared = 0
    for x in feet:
        inside = [r for r in range(len(partition))
                  if np.all(A[partition.row_offsets[r]:partition.row_offsets[r + 1]] @ x
                            <= b[partition.row_offsets[r]:partition.row_offsets[r + 1]] + 1e-9)]  # fmt: skip
        if len(inside) < 2:
            continue
        shared += 1
        z = np.array([partition.laws_unit[r] @ np.r_[x, 1.0] for r in inside])
        assert np.max(np.abs(z - z[0])) <= tol.law_equal * (1 + np.max(np.abs(z))), (x, inside)
    assert shared > len(partition)  # most facets are shared by two regions


def test_partition_records_its_solve(double_integrators):
    problem, partition = double_integrators[4]
    assert partition.problem is problem
    assert partition.tolerances == mpt.Tolerances()
    np.testing.assert_array_equal(partition.normalization.center, 0.5 * (problem.theta_lo + problem.theta_hi))
    np.testing.assert_array_equal(partition.normalization.scale, 0.5 * (problem.theta_hi - problem.theta_lo))
    s = partition.summary()
    assert s["status"] == "SOLVED" and s["regions"] == len(partition)
    assert s["candidates"] >= len(partition)
    assert partition.stats.by_status.get("FULL", 0) == len(partition)


def test_double_integrator_is_deterministic():
    p = double_integrator(6)
    a, b = mpt.solve_mpqp(p), mpt.solve_mpqp(p)
    assert [a.active_set(r) for r in range(len(a))] == [b.active_set(r) for r in range(len(b))]
    np.testing.assert_array_equal(a.laws_unit, b.laws_unit)
    np.testing.assert_array_equal(a.A_unit, b.A_unit)
