"""Random strictly convex mpQPs, feasible by construction (hypothesis + fixed large cases).

Problems come from the ``make_random_mpqp`` fixture: ``w = alpha |S| r + margin``
makes ``z = 0`` feasible over the whole box (``alpha = 1``) or near its centre only
(``feasible="part"``: wider box, ``alpha = 0.2``), optionally on an off-centre box,
with duplicated / scaled rows and pure parameter rows (``G_i = 0``).
n_z <= 6, m <= 30, n_theta <= 5.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mpt
from mpt import SolveStatus

HYPOTHESIS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)


@st.composite
def problem_specs(draw):
    return dict(
        seed=draw(st.integers(0, 2**32 - 1)),
        n_z=draw(st.integers(1, 6)),
        m=draw(st.integers(0, 24)),
        n_theta=draw(st.integers(1, 5)),
        feasible=draw(st.sampled_from(["box", "part"])),
        general_box=draw(st.booleans()),
        duplicates=draw(st.integers(0, 3)),
        zero_rows=draw(st.integers(0, 2)),
    )


def _build(make_random_mpqp, spec):
    spec = dict(spec)
    rng = np.random.default_rng(spec.pop("seed"))
    return make_random_mpqp(rng, spec.pop("n_z"), spec.pop("m"), spec.pop("n_theta"), part_scale=2.0, **spec)


@HYPOTHESIS
@given(spec=problem_specs())
def test_random_mpqp_invariants(spec, make_random_mpqp, assert_solved):
    problem = _build(make_random_mpqp, spec)
    partition = mpt.solve_mpqp(problem)
    rng = np.random.default_rng(spec["seed"])
    report = assert_solved(problem, partition, 1000, rng, probes=600, what=str(spec))
    if spec["feasible"] == "box" and spec["zero_rows"] == 0:
        assert report.n_feasible == report.n_samples  # z = 0 is feasible everywhere
    assert np.all(partition.radii >= partition.tolerances.min_radius)


@HYPOTHESIS
@given(spec=problem_specs())
def test_random_mpqp_queries_are_consistent(spec, make_random_mpqp):
    """locate / evaluate / evaluate_in / region() agree with one another on random points."""
    problem = _build(make_random_mpqp, spec)
    partition = mpt.solve_mpqp(problem)
    rng = np.random.default_rng(spec["seed"] ^ 0x5EED)
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(200, problem.n_theta))
    idx = partition.locate(theta)
    z = partition.evaluate(theta)
    np.testing.assert_array_equal(np.isnan(z).any(axis=1), idx < 0)
    np.testing.assert_array_equal(z, partition.evaluate_in(idx, theta))
    for i in np.flatnonzero(idx >= 0)[:20]:
        region = partition.region(int(idx[i]))
        assert region.contains(theta[i], tol=1e-7)
        np.testing.assert_allclose(region.evaluate(theta[i]), z[i], rtol=1e-9, atol=1e-9)
        assert partition.locate(theta[i]) == idx[i]


FIXED_CASES = [
    dict(seed=1, n_z=6, m=30, n_theta=5, feasible="box"),
    dict(seed=7, n_z=6, m=30, n_theta=5, feasible="box", general_box=True),
    dict(seed=5, n_z=5, m=28, n_theta=3, feasible="part"),
    dict(seed=4, n_z=6, m=24, n_theta=3, feasible="part", general_box=True),
    dict(seed=3, n_z=4, m=20, n_theta=3, feasible="box", general_box=True, duplicates=4, zero_rows=2),
    # a few thousand regions each: slow-marked
    pytest.param(dict(seed=2, n_z=5, m=28, n_theta=4, feasible="part"), marks=pytest.mark.slow),
    pytest.param(dict(seed=6, n_z=6, m=30, n_theta=4, feasible="part", general_box=True), marks=pytest.mark.slow),
    pytest.param(dict(seed=8, n_z=6, m=30, n_theta=5, feasible="part", duplicates=3, zero_rows=2), marks=pytest.mark.slow),
]


def _case_id(spec):
    return "-".join(f"{k}{v}" for k, v in spec.items())


@pytest.mark.parametrize("spec", FIXED_CASES, ids=_case_id)
def test_random_mpqp_dense(spec, make_random_mpqp, assert_solved, cross_check, probe_points, rng):
    """The acceptance sample size: >= 10^4 uniform samples, plus facet probes and the independent re-check."""
    problem = _build(make_random_mpqp, spec)
    partition = mpt.solve_mpqp(problem)
    report = assert_solved(problem, partition, 10_000, rng, probes=5000, what=str(spec))
    assert report.n_feasible >= 300  # the hole and error tests would be vacuous on an infeasible box
    theta = np.vstack([rng.uniform(problem.theta_lo, problem.theta_hi, size=(2000, problem.n_theta)),
                       probe_points(partition, rng, 2000)])  # fmt: skip
    cross_check(problem, partition, theta)


def test_random_mpqp_is_invariant_to_row_permutation(make_random_mpqp, rng, tol):
    """Permuting the constraint rows permutes the active sets and leaves z*(theta) unchanged."""
    problem = make_random_mpqp(np.random.default_rng(11), 4, 18, 3)
    perm = np.random.default_rng(12).permutation(problem.n_constraints)
    permuted = mpt.MPQP(H=problem.H, f=problem.f, F=problem.F, G=problem.G[perm], w=problem.w[perm],
                        S=problem.S[perm], theta_lo=problem.theta_lo, theta_hi=problem.theta_hi)  # fmt: skip
    a, b = mpt.solve_mpqp(problem), mpt.solve_mpqp(permuted)
    assert a.status == b.status == SolveStatus.SOLVED
    sets_a = {tuple(sorted(s)) for s in (a.active_set(r) for r in range(len(a)))}
    # row i of `permuted` is row perm[i] of `problem`
    sets_b = {tuple(sorted(int(perm[i]) for i in s)) for s in (b.active_set(r) for r in range(len(b)))}
    assert sets_a == sets_b
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(3000, 3))
    za, zb = a.evaluate(theta), b.evaluate(theta)
    np.testing.assert_array_equal(np.isnan(za), np.isnan(zb))
    ok = ~np.isnan(za[:, 0])
    np.testing.assert_allclose(za[ok], zb[ok], atol=tol.law_equal, rtol=0)


def test_random_mpqp_is_invariant_to_parameter_affine_map(make_random_mpqp, rng, tol):
    """theta = D phi + c: the problem in phi has the same z* at corresponding points (normalisation check)."""
    problem = make_random_mpqp(np.random.default_rng(21), 3, 15, 3)
    D = np.array([0.01, 100.0, 3.0])  # very unequal scales
    c = np.array([5.0, -200.0, 0.5])
    # theta in [lo, hi]  <=>  phi in [(lo - c) / D, (hi - c) / D]
    mapped = mpt.MPQP(H=problem.H, f=problem.f + problem.F @ c, F=problem.F * D, G=problem.G,
                      w=problem.w + problem.S @ c, S=problem.S * D,
                      theta_lo=(problem.theta_lo - c) / D, theta_hi=(problem.theta_hi - c) / D)  # fmt: skip
    a, b = mpt.solve_mpqp(problem), mpt.solve_mpqp(mapped)
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(3000, 3))
    za, zb = a.evaluate(theta), b.evaluate((theta - c) / D)
    np.testing.assert_array_equal(np.isnan(za), np.isnan(zb))
    ok = ~np.isnan(za[:, 0])
    np.testing.assert_allclose(za[ok], zb[ok], atol=1e-8, rtol=0)
    assert sorted(map(sorted, (a.active_set(r) for r in range(len(a))))) == sorted(
        map(sorted, (b.active_set(r) for r in range(len(b))))
    )
