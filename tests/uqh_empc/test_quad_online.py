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
    plain = OnlineMPC(seed, "attitude", 8, OsqpSettings(refine=False))
    problem = online.problem
    refined = 0
    for theta in rng.uniform(problem.theta_lo, problem.theta_hi, size=(N_SAMPLES, problem.n_theta)):
        solution = online.solve(theta)
        other = plain.solve(theta)
        assert not (solution.polished and solution.refined)
        refined += solution.refined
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
