"""The hard-constrained attitude variant (issue 3): three decoupled axes, so the full
problem's critical regions are exactly the products of the axes' regions.

Oracles: the product structure of the active sets (not only of the counts), the
block-diagonal law, check_partition with >= 10^4 samples, and for the roll axis dense
online-QP sampling (biased towards the box faces, where the thin slivers are) that must
find no optimal active set the partition lacks.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mpt

bp = pytest.importorskip("uqh_empc.benchmark_problems")
AXES = bp.AXES


def _row_offsets(axes):
    offsets, start = {}, 0
    for a in AXES:
        offsets[a] = start
        start += axes[a][0].n_constraints
    return offsets, start


def test_axis_problems_are_the_blocks_of_the_full_problem(hard_attitude, hard_attitude_axes):
    """Sanity of the fixture: the full problem is the block-diagonal assembly (so products are the truth)."""
    problem, _ = hard_attitude
    offsets, m = _row_offsets(hard_attitude_axes)
    assert m == problem.n_constraints
    assert problem.n_theta == 9 and problem.n_z == 6
    for a_index, a in enumerate(AXES):
        axis = hard_attitude_axes[a][0]
        par = [2 * a_index, 2 * a_index + 1, 6 + a_index]
        dec = [a_index + 3 * i for i in range(axis.n_z)]
        rows = np.arange(offsets[a], offsets[a] + axis.n_constraints)
        np.testing.assert_array_equal(problem.H[np.ix_(dec, dec)], axis.H)
        np.testing.assert_array_equal(problem.F[np.ix_(dec, par)], axis.F)
        np.testing.assert_array_equal(problem.G[np.ix_(rows, dec)], axis.G)
        np.testing.assert_array_equal(problem.S[np.ix_(rows, par)], axis.S)
        np.testing.assert_array_equal(problem.theta_lo[par], axis.theta_lo)
        other = np.setdiff1d(np.arange(6), dec)
        assert not problem.G[np.ix_(rows, other)].any() and not problem.H[np.ix_(dec, other)].any()


def test_region_count_is_the_product_of_the_axes(hard_attitude, hard_attitude_axes):
    _, full = hard_attitude
    counts = {a: len(hard_attitude_axes[a][1]) for a in AXES}
    assert all(hard_attitude_axes[a][1].status.name == "SOLVED" for a in AXES)
    assert full.status.name == "SOLVED"
    assert len(full) == counts["roll"] * counts["pitch"] * counts["yaw"], counts


def test_active_sets_are_the_products_of_the_axes(hard_attitude, hard_attitude_axes):
    """Stronger than the count: the set of full active sets is the product of the axes' sets."""
    _, full = hard_attitude
    offsets, _ = _row_offsets(hard_attitude_axes)
    per_axis = []
    for a in AXES:
        part = hard_attitude_axes[a][1]
        per_axis.append([tuple(offsets[a] + i for i in part.active_set(r)) for r in range(len(part))])
    product = {tuple(sorted(s0 + s1 + s2)) for s0, s1, s2 in itertools.product(*per_axis)}
    found = [full.active_set(r) for r in range(len(full))]
    assert len(set(found)) == len(found)
    assert set(found) == product


def test_full_law_is_the_block_diagonal_assembly(hard_attitude, hard_attitude_axes, rng, tol):
    """z*_full(theta) stacks the axes' z*; the full QP is feasible iff every axis QP is."""
    problem, full = hard_attitude
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(3000, 9))
    z = full.evaluate(theta)
    assembled = np.full_like(z, np.nan)
    for a_index, a in enumerate(AXES):
        par = [2 * a_index, 2 * a_index + 1, 6 + a_index]
        dec = [a_index + 3 * i for i in range(hard_attitude_axes[a][0].n_z)]
        assembled[:, dec] = hard_attitude_axes[a][1].evaluate(theta[:, par])
    full_nan = np.isnan(z).any(axis=1)
    np.testing.assert_array_equal(full_nan, np.isnan(assembled).any(axis=1))
    assert 0 < full_nan.sum() < len(theta)
    np.testing.assert_allclose(z[~full_nan], assembled[~full_nan], atol=10 * tol.law_equal, rtol=tol.law_equal)




def test_full_problem_check_partition(hard_attitude, assert_solved, rng):
    problem, full = hard_attitude
    report = assert_solved(problem, full, 10_000, rng, what="hard attitude variant")
    assert report.n_feasible > 9000


def test_full_problem_against_tight_qp(hard_attitude, assert_table, probe_points, rng):
    problem, full = hard_attitude
    uniform = rng.uniform(problem.theta_lo, problem.theta_hi, size=(2000, 9))
    theta = np.vstack([uniform, probe_points(full, rng, 3000)])
    assert_table(problem, full, theta, n_strict=len(uniform), what="hard attitude variant")


@pytest.mark.parametrize(
    "axis",
    ["roll", "pitch", "yaw"],
)
def test_axis_check_partition(axis, hard_attitude_axes, assert_solved, rng):
    problem, part = hard_attitude_axes[axis]
    assert_solved(problem, part, 10_000, rng, what=f"hard attitude {axis} axis")


@pytest.mark.parametrize("axis", AXES)
def test_axis_table_against_tight_qp(axis, hard_attitude_axes, cross_check, assert_table, probe_points, rng):
    problem, part = hard_attitude_axes[axis]
    uniform = rng.uniform(problem.theta_lo, problem.theta_hi, size=(10_000, 3))
    probes = probe_points(part, rng, 3000)
    assert_table(problem, part, np.vstack([uniform, probes]), n_strict=len(uniform), what=f"{axis} axis")
    cross_check(problem, part, np.vstack([uniform[:3000], probes]))
    kkt, worst = mpt.kkt_residuals(problem, part)
    assert kkt.max() <= 1e-7, (worst, kkt.max())


def _face_biased(rng, lo, hi, n, p_near=0.4):
    """Uniform points in the box, each coordinate moved with probability p_near to within
    a log-uniform distance (1e-7 .. 1e-1 of the width) of a face."""
    theta = rng.uniform(lo, hi, size=(n, lo.size))
    near = rng.random((n, lo.size)) < p_near
    d = 10.0 ** rng.uniform(-7, -1, size=(n, lo.size)) * (hi - lo)
    upper = rng.random((n, lo.size)) < 0.5
    return np.where(near, np.where(upper, hi - d, lo + d), theta)


@pytest.mark.parametrize(
    "n_points, min_sets",
    [(100_000, 25), pytest.param(1_000_000, 35, marks=pytest.mark.slow)],
    ids=["1e5", "1e6"],
)
def test_roll_axis_dense_sampling_finds_no_missing_active_set(n_points, min_sets, hard_attitude_axes, tight_qp,
                                                              rng, tol):  # fmt: skip
    """Online QPs (half uniform, half near the faces): every optimal active set is a region's."""
    problem, part = hard_attitude_axes["roll"]
    lo, hi = problem.theta_lo, problem.theta_hi
    half = n_points // 2
    theta = np.vstack([rng.uniform(lo, hi, size=(half, 3)), _face_biased(rng, lo, hi, n_points - half)])
    qp = tight_qp(problem)
    located = part.locate(theta)
    z_table = part.evaluate_in(located, theta)
    found: dict[tuple[int, ...], int] = {}
    errors = np.zeros(len(theta))
    holes = []
    for i, t in enumerate(theta):
        feasible, z, lam = qp.solve(t, confirm=bool(located[i] >= 0))
        if not feasible:
            continue
        active = tuple(int(j) for j in np.flatnonzero(lam > problem.tolerances.active * (1.0 + lam.max())))
        found[active] = found.get(active, 0) + 1
        if located[i] < 0:
            holes.append(i)
        else:
            errors[i] = np.max(np.abs(z_table[i] - z))
    assert qp.failures == 0
    stored = {part.active_set(r) for r in range(len(part))}
    missing = sorted(set(found) - stored)
    assert not missing, f"optimal active sets without a region: {missing}"
    assert not holes, theta[holes[:5]]
    # uniform points: the acceptance bound; face-biased ones may sit within the facet tolerance of
    # a region boundary, where the lowest-index rule can pick the neighbour (see assert_solved)
    assert errors[:half].max() <= tol.error
    assert errors.max() <= 1e-5
    # the sampler is dense enough to be a real test of completeness (issue 3: >= 35 sets in the roll axis)
    assert len(found) >= min_sets, len(found)
