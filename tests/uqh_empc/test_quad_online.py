"""The online OSQP reference: errors, accuracy against DAQP, redundancy of the angle bounds (D-18)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uqh_empc.config import config_from_dict
from uqh_empc.online import OnlineMPC, OnlineStatus, OsqpSettings

ALL_MODES = [("attitude", j) for j in range(1, 10)] + [("altitude", j) for j in (1, 2)]
EXACT_TOL = 1e-10  # relative to the input range: OSQP (+ refinement) vs the active-set solver DAQP
REDUNDANT_TOL = 1e-9  # D-18 acceptance
# near facets the active rows are nearly dependent (singular values down to 1e-7 of the largest on
# the altitude QPs): two exact methods differ there by up to ~1.2e-10 of the input range (measured),
# plain OSQP by up to 5e-3; 1e-9 is still 100x tighter than the tables' 1e-7
NEAR_FACET_TOL = 1e-9
N_SAMPLES = 200


def test_first_move_shape_and_solution(seed):
    online = OnlineMPC(seed, "attitude", 1)
    theta = np.zeros(12)
    theta[0] = 0.1  # roll error
    du0 = online.first_move(theta)
    assert du0.shape == (3,)
    assert du0[0] < 0.0  # pushes the roll back
    solution = online.solve(theta)
    assert solution.status is OnlineStatus.SOLVED
    assert solution.z.shape == (7,) and not solution.z.flags.writeable
    assert np.array_equal(solution.z[:3], du0)


@pytest.mark.parametrize(
    ("theta", "match"),
    [
        (np.zeros(11), r"theta must have shape \(12,\)"),
        (np.zeros((1, 12)), r"theta must have shape \(12,\)"),
        (np.r_[np.nan, np.zeros(11)], "theta must be finite; component 0 \\(phi_e\\)"),
        (np.r_[np.zeros(11), np.inf], "theta must be finite; component 11 \\(d_psi\\)"),
    ],
)
def test_bad_theta(seed, theta, match):
    online = OnlineMPC(seed, "attitude", 1)
    with pytest.raises(ValueError, match=match):
        online.first_move(theta)
    with pytest.raises(ValueError, match=match):
        online.solve(theta)


def test_bad_theta_type(seed):
    with pytest.raises(TypeError, match="theta"):
        OnlineMPC(seed, "altitude", 1).first_move("abc")


def test_settings_validation():
    with pytest.raises(ValueError, match="eps_abs"):
        OsqpSettings(eps_abs=0.0)
    with pytest.raises(ValueError, match="max_iter"):
        OsqpSettings(max_iter=0)


@pytest.mark.parametrize(("loop", "j"), ALL_MODES)
def test_online_is_exact(seed, loop, j, rng):
    daqp = pytest.importorskip("daqp")
    online = OnlineMPC(seed, loop, j)
    problem, layout = online.problem, online.layout
    for theta in rng.uniform(problem.theta_lo, problem.theta_hi, size=(N_SAMPLES, problem.n_theta)):
        q, b = problem.f + problem.F @ theta, problem.w + problem.S @ theta
        x, _, flag, _ = daqp.solve(np.array(problem.H), q, np.array(problem.G), b)
        assert flag == 1
        error = np.abs(online.first_move(theta) - x[layout.du0_slice]) / layout.input_range
        assert np.max(error) <= EXACT_TOL


def test_refinement_is_needed_and_verified(seed, rng):
    # at degenerate points (dependent active rows) OSQP's polishing fails; the refinement fixes them
    online = OnlineMPC(seed, "attitude", 8)
    plain = OnlineMPC(seed, "attitude", 8, OsqpSettings(refine=False, verify=False))
    problem = online.problem
    refined = 0
    for theta in rng.uniform(problem.theta_lo, problem.theta_hi, size=(N_SAMPLES, problem.n_theta)):
        solution = online.solve(theta)
        other = plain.solve(theta)
        assert solution.verified and not other.verified
        refined += solution.refined and not solution.polished
        # no worse than OSQP's unrefined answer where that one is feasible (an infeasible answer, by
        # up to 3e-9 at these samples, may have a lower objective than the optimum)
        if np.min(problem.constraint_slack(other.z, theta)) >= 0.0:
            assert solution.objective <= other.objective + 1e-9 * max(1.0, abs(other.objective))
        assert np.min(problem.constraint_slack(solution.z, theta)) >= -1e-9
    assert refined > 0


@pytest.mark.parametrize("j", range(1, 10))
def test_angle_bounds_are_redundant(seed, j, rng):
    # D-18: adding |phi|, |theta| <= pi/2 back (as soft rows) changes no solution in the box
    half_pi = [-math.pi / 2, math.pi / 2]
    with_angles = config_from_dict({"attitude": {"soft_bounds": {"phi_e": half_pi, "theta_e": half_pi}}})
    base = OnlineMPC(seed, "attitude", j)
    full = OnlineMPC(with_angles, "attitude", j)
    assert full.problem.n_constraints == base.problem.n_constraints + 20
    for theta in rng.uniform(base.problem.theta_lo, base.problem.theta_hi, size=(N_SAMPLES, 12)):
        assert np.max(np.abs(full.solve(theta).z - base.solve(theta).z)) <= REDUNDANT_TOL


def _near_facet_points(problem, rng, count: int, offset: float = 1e-6) -> np.ndarray:
    """Parameters ``offset`` (unit box) on either side of facets of the explicit solution, at the
    feet of the Chebyshev centres of random regions on their random facets."""
    import mpt

    partition = mpt.solve_mpqp(problem)
    assert partition.normalization.n_free == problem.n_theta  # every parameter of the box is free
    points = []
    for _ in range(count):
        r = int(rng.integers(len(partition)))
        row = int(rng.integers(partition.row_offsets[r], partition.row_offsets[r + 1]))
        a, b = partition.A_unit[row], partition.b_unit[row]  # unit-norm rows in the unit box
        centre = partition.centres_unit[r]
        foot = centre - (a @ centre - b) / (a @ a) * a
        for side in (-offset, offset):
            points.append(partition.normalization.from_unit(np.clip(foot + side * a / np.linalg.norm(a), -1.0, 1.0)))
    return np.array(points)


@pytest.mark.parametrize("j", [1, 2])
def test_verified_reference_is_exact_near_facets(seed, j, rng):
    # O-8: near facets of the altitude QPs OSQP polishes onto wrong active sets, stops at its
    # iteration limit, or polishes only to its regularisation; every answer is checked by the KKT
    # conditions and the dual active-set solve replaces the ones that fail
    pytest.importorskip("daqp")
    from mpt.oracle import QPOracle  # DAQP on unit-norm rows (on the raw rows it fails here too)
    from mpt.refine import satisfies_kkt

    online = OnlineMPC(seed, "altitude", j)
    plain = OnlineMPC(seed, "altitude", j, OsqpSettings(verify=False))
    problem, layout = online.problem, online.layout
    oracle = QPOracle(problem, "daqp")
    errors, plain_errors, exact, plain_unsolved = [], [], 0, 0
    for theta in _near_facet_points(problem, rng, 150):
        q, b = problem.f + problem.F @ theta, problem.w + problem.S @ theta
        answer = oracle.solve(theta)
        assert answer.solved
        x = answer.z
        solution = online.solve(theta)
        assert solution.status is OnlineStatus.SOLVED
        # verified, or the active-set answer (at nearly dependent active rows no answer passes)
        assert solution.verified == satisfies_kkt(problem.H, q, problem.G, b, solution.z)
        assert solution.verified or solution.exact
        exact += solution.exact
        errors.append(np.max(np.abs(solution.z[layout.du0_slice] - x[layout.du0_slice]) / layout.input_range))
        other = plain.solve(theta)
        if other.status is OnlineStatus.SOLVED:
            plain_errors.append(np.max(np.abs(other.z[layout.du0_slice] - x[layout.du0_slice]) / layout.input_range))
        else:
            plain_unsolved += 1
    assert max(errors) <= NEAR_FACET_TOL
    # the check is needed: there plain OSQP stops unsolved (first_move raises) or is off by more
    # than the tables' own tolerance (1e-7)
    assert exact > 0 and plain_unsolved > 0
    assert j != 1 or max(plain_errors) > 1e-7  # mode 1: also wrong answers reported SOLVED


def test_verify_setting_validated():
    with pytest.raises(TypeError, match="verify"):
        OsqpSettings(verify=1)
