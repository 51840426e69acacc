"""The "facet" and "combinatorial" exploration strategies find the same optimal active sets.

(Degenerate problems: see test_degenerate.py::test_strategies_agree_on_degenerate_problems.)
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mpt
from mpt import SolveStatus, SolverSettings


def _sets(partition: mpt.Partition) -> set[tuple[int, ...]]:
    return {partition.active_set(r) for r in range(len(partition))}


def _compare(problem, rng, law_tol) -> tuple[mpt.Partition, mpt.Partition]:
    facet = mpt.solve_mpqp(problem, SolverSettings(strategy="facet"))
    combinatorial = mpt.solve_mpqp(problem, SolverSettings(strategy="combinatorial"))
    assert facet.status == combinatorial.status == SolveStatus.SOLVED
    assert len(_sets(facet)) == len(facet)  # no active set stored twice
    assert _sets(facet) == _sets(combinatorial)
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(1000, problem.n_theta))
    z_f, z_c = facet.evaluate(theta), combinatorial.evaluate(theta)
    np.testing.assert_array_equal(np.isnan(z_f), np.isnan(z_c))
    ok = ~np.isnan(z_f[:, 0])
    np.testing.assert_allclose(z_f[ok], z_c[ok], atol=law_tol, rtol=0)
    return facet, combinatorial


@pytest.mark.parametrize("N", [2, 3, 4, 5, 6])
def test_strategies_agree_on_double_integrator(N, rng, tol):
    from mpt.examples import double_integrator

    facet, combinatorial = _compare(double_integrator(N), rng, tol.law_equal)
    # the same regions (as sets of active sets) carry the same laws
    by_set = {combinatorial.active_set(r): r for r in range(len(combinatorial))}
    for r in range(len(facet)):
        np.testing.assert_allclose(facet.laws_unit[r], combinatorial.laws_unit[by_set[facet.active_set(r)]],
                                   atol=1e-10, rtol=1e-10)  # fmt: skip


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n_z=st.integers(1, 4), m=st.integers(0, 14), n_theta=st.integers(1, 3),
       feasible=st.sampled_from(["box", "part"]), duplicates=st.integers(0, 2))  # fmt: skip
def test_strategies_agree_on_small_random_problems(seed, n_z, m, n_theta, feasible, duplicates, make_random_mpqp, tol):
    problem = make_random_mpqp(np.random.default_rng(seed), n_z, m, n_theta, feasible=feasible,
                               duplicates=duplicates, part_scale=2.0)  # fmt: skip
    _compare(problem, np.random.default_rng(seed), tol.law_equal)
