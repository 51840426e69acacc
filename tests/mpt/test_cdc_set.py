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
SLOW_TIME_LIMIT = 300.0  # 3x the original benchmark limit (100 s per problem)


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
