"""The CDC 2024 mpQP benchmark set (Arnstrom & Axehill, the ParametricDAQP comparison).

The file lives outside the repository: ``$MPT_CDC24_MAT`` (default
/work/shared/benchmarks/cdc24-mpqp/test_set.mat); the tests skip with the reason
when it is absent. A fixed subset of small/medium problems runs by default
(including nearly singular Hessians, min eigenvalue 5.6e-6 and 7.9e-5); all 100
run in the slow-marked test, each with a generous time limit.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt import SolveStatus, SolverSettings

N_PROBLEMS = 100
# small/medium problems (tens to ~1000 regions, < ~2 s each), chosen for spread:
# n_theta 2..8, n_z 1..8, nearly singular H (80: 5.6e-6, 42: 7.9e-5, 65: 1.3e-4, 15: 1.4e-4),
# feasible fractions of the box from ~1 % (15) to 100 % (34)
SUBSET = [3, 10, 12, 14, 15, 20, 29, 34, 42, 65, 69, 80, 98]
N_SAMPLES = 2000
SLOW_TIME_LIMIT = 1800.0
# per problem; 96 of the 100 solve within 300 s on the reference machine, cdc-032 and cdc-050 (0.86 and
# 0.96 million regions) in about 15 minutes each; cdc-035 and cdc-094 do not finish in this limit
# (cdc-094: 4.17 million regions after 1,800 s, its frontier still growing; benchmarks/BENCHMARKS.md)


def test_cdc_file_reads_as_100_mpqps(cdc_problems):
    assert len(cdc_problems) == N_PROBLEMS
    for p in cdc_problems:
        assert isinstance(p, mpt.MPQP)
        assert 1 <= p.n_z <= 8 and 8 <= p.n_constraints <= 70 and 1 <= p.n_theta <= 8
    eig = [float(np.linalg.eigvalsh(p.H)[0]) for p in cdc_problems]
    assert min(eig) < 1e-5  # the set does contain nearly singular Hessians (issue 3: ~2e-6)


def test_read_pop_mat_errors(tmp_path, cdc_path):
    from mpt.formats import read_pop_mat

    with pytest.raises(FileNotFoundError):
        read_pop_mat(tmp_path / "missing.mat")
    with pytest.raises(ValueError, match="has no variable 'nope'"):
        read_pop_mat(cdc_path, variable="nope")


def _check_problem(i, problem, partition, assert_solved, cross_check, probe_points, rng):
    report = assert_solved(problem, partition, N_SAMPLES, rng, probes=2000, what=f"CDC problem {i}")
    # many problems are feasible on a small part of the box only: check the table where it lives too
    theta = probe_points(partition, rng, 1500)
    if len(partition) <= 1500:
        cross_check(problem, partition, theta)
    return report


@pytest.mark.parametrize("i", SUBSET)
def test_cdc_subset(i, cdc_problems, assert_solved, cross_check, probe_points, rng):
    problem = cdc_problems[i]
    partition = mpt.solve_mpqp(problem, SolverSettings(time_limit=120.0))
    assert partition.status == SolveStatus.SOLVED, partition.summary()
    _check_problem(i, problem, partition, assert_solved, cross_check, probe_points, rng)


@pytest.mark.slow
@pytest.mark.parametrize("i", range(N_PROBLEMS))
def test_cdc_all(i, cdc_problems, assert_solved, cross_check, probe_points, rng):
    problem = cdc_problems[i]
    partition = mpt.solve_mpqp(problem, SolverSettings(time_limit=SLOW_TIME_LIMIT))
    summary = partition.summary()
    print(f"CDC {i}: n_z={problem.n_z} m={problem.n_constraints} n_theta={problem.n_theta} "
          f"status={summary['status']} regions={summary['regions']} time={summary['solve_time']:.2f}s")  # fmt: skip
    assert partition.status == SolveStatus.SOLVED, summary
    _check_problem(i, problem, partition, assert_solved, cross_check, probe_points, rng)


# Issue 3: the CDC benchmark flagged 7 of its 9 unfinished problems (partial partitions at the 100 s
# limit) as "mpt differs from the online QP". The cause was the benchmark's verdict, not the solver:
# the script of that run counted feasible samples in no region (the unexplored part of a partial
# partition) as a difference; every sample inside a found region agreed with DAQP to <= 6e-10.
# These problems reproduce the situation in a second: a region limit, the two nearly singular
# Hessians among the nine (50: min eigenvalue 2.3e-6; 23: 1.8e-5), and the found regions checked
# where they are (their Chebyshev centres and points just inside every facet) besides uniform samples.
PARTIAL = [(50, 400), (23, 400)]


@pytest.mark.parametrize("i, limit", PARTIAL)
def test_cdc_partial_partition_is_exact_inside_its_regions(i, limit, cdc_problems, probe_points, rng, tol):
    problem = cdc_problems[i]
    partial = mpt.solve_mpqp(problem, SolverSettings(max_regions=limit))
    assert partial.status == SolveStatus.REGION_LIMIT
    assert len(partial) >= limit
    sets = [partial.active_set(r) for r in range(len(partial))]
    assert len(set(sets)) == len(sets)
    centres = partial.normalization.from_unit(np.asarray(partial.centres_unit))
    theta = probe_points(partial, rng, 2000)
    report = mpt.check_partition(problem, partial, N_SAMPLES, rng, extra_points=np.vstack([centres, theta]))
    info = report.as_dict()
    located = report.n_feasible - report.holes
    assert located >= len(partial), info  # every centre, at least, is located and feasible
    assert report.holes > 0, info  # partial: the unexplored part of the feasible set
    assert report.oracle_failures == 0 and report.spurious == 0 and report.overlaps == 0, info
    assert report.max_error <= tol.error, info
    assert report.max_kkt <= tol.kkt, info
    # every region's own law at its own centre is the online QP's optimiser there
    qp = mpt.QPOracle(problem, "daqp")
    z_own = partial.evaluate_in(np.arange(len(partial)), centres)
    z_qp = np.array([qp.solve(t).z for t in centres])
    assert np.max(np.abs(z_own - z_qp)) <= tol.error


@pytest.mark.slow
def test_cdc_23_laws_are_exact_at_the_centres_of_its_first_regions(cdc_problems, tol):
    """CDC 23 (min eigenvalue of H 1.8e-5, cond 5.9e6): regions 18877 and 20048 of the default walk
    (8 active rows, KKT matrix conditioned 3e3 and 5e5) had laws 1.9e-7 and 2.1e-7 from the exact
    optimiser at their own Chebyshev centres while the laws came from the dual-form recovery (DAQP
    and an LU solve of the KKT system agree with the 50-digit solution to 1e-12; the scaled KKT
    residual was 4e-11, so check_partition's KKT test did not see it). The stored laws now come from
    the primal KKT solve (mpt.dual.primal_laws)."""
    problem = cdc_problems[23]
    partial = mpt.solve_mpqp(problem, SolverSettings(max_regions=20100))
    assert partial.status == SolveStatus.REGION_LIMIT
    regions = np.array([18877, 20048])
    centres = partial.normalization.from_unit(np.asarray(partial.centres_unit)[regions])
    qp = mpt.QPOracle(problem, "daqp")
    z_qp = np.array([qp.solve(t).z for t in centres])
    assert np.max(np.abs(partial.evaluate_in(regions, centres) - z_qp)) <= tol.error
