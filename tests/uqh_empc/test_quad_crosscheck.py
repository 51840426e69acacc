"""The independent cross-check of the condensing (issue 2 acceptance).

A cvxpy model written directly from the spec (sections 5.1-5.5) -- state and input
trajectories as variables, the prediction model as equality constraints, the input bounds on
every step, the soft state bounds with one slack, the u_ss target and an independently computed
LQ terminal weight -- solved by Clarabel at tight tolerances, must give the same first move as
``OnlineMPC`` (which solves the condensed QP) at random parameters of every mode's box.

Nothing here uses the condensed matrices; the discrete models are rebuilt from the continuous
mode matrices (themselves checked against finite differences of eq. 6) with ``scipy.linalg.expm``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from uqh_empc import pwa
from uqh_empc.mpc import mpc_spec
from uqh_empc.online import OnlineMPC

cp = pytest.importorskip("cvxpy")

ALL_MODES = [("attitude", j) for j in range(1, 10)] + [("altitude", j) for j in (1, 2)]
N_SAMPLES = 500
FIRST_MOVE_TOL = 1e-6  # of each input's range (Clarabel is good to about 1e-7 here)
# Gap and feasibility 1e-12 on the normalised cost. The relative gap is set tighter still: with a
# large slack the objective is large and a 1e-12 relative gap stops while the low-curvature input
# directions are only good to ~5e-6 of their range; the absolute gap then decides (~1e-9).
CLARABEL = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-15, "tol_feas": 1e-12, "max_iter": 500}
RICCATI_TOL = 1e-14  # relative change at which the Riccati iteration stops
RICCATI_MAX_ITER = 100_000
TERMINAL_RTOL = 1e-9  # package DARE vs the independent Riccati iteration


def _zoh(A, B, Ts):
    """Exact discretisation of (A, B) by the matrix exponential of the augmented matrix."""
    n, k = B.shape
    M = expm(np.block([[A, B], [np.zeros((k, n + k))]]) * Ts)
    return M[:n, :n], M[:n, n:]


def _terminal_weight(A, B, Q, R_u, R_du):
    """Infinite-horizon cost-to-go of the delta-u-augmented LQ problem, by Riccati iteration.

    State zeta = [x; u_prev], input du, stage cost |x+|_Q^2 + |u_prev + du|_Ru^2 + |du|_Rdu^2.
    The stage weight is assembled as M' W M over [zeta; du] (not with the cross-term formulas).
    """
    n_x, n_u = B.shape
    n = n_x + n_u
    A_a = np.block([[A, B], [np.zeros((n_u, n_x)), np.eye(n_u)]])
    B_a = np.vstack([B, np.eye(n_u)])
    M_x = np.hstack([A, B, B])  # x+ as a map of [x, u_prev, du]
    M_u = np.hstack([np.zeros((n_u, n_x)), np.eye(n_u), np.eye(n_u)])  # u = u_prev + du
    M_d = np.hstack([np.zeros((n_u, n)), np.eye(n_u)])
    W = M_x.T @ Q @ M_x + M_u.T @ R_u @ M_u + M_d.T @ R_du @ M_d
    Wzz, Wzd, Wdd = W[:n, :n], W[:n, n:], W[n:, n:]
    P = np.zeros((n, n))
    for _ in range(RICCATI_MAX_ITER):
        G = Wzd + A_a.T @ P @ B_a
        new = Wzz + A_a.T @ P @ A_a - G @ np.linalg.solve(Wdd + B_a.T @ P @ B_a, G.T)
        new = 0.5 * (new + new.T)
        if np.max(np.abs(new - P)) <= RICCATI_TOL * np.max(np.abs(new)):
            return new
        P = new
    raise AssertionError("Riccati iteration did not converge")


def _u_ss_map(config, loop, mode):
    """D-20 as printed: -diag(1/b1, 1/b2, 1/b3) (attitude), -m / c_j (altitude)."""
    p = config.params
    if loop == "attitude":
        return -np.diag([1.0 / p.b1, 1.0 / p.b2, 1.0 / p.b3])
    return np.array([[-p.m / mode.c]])


class SpecModel:
    """The MPC of one mode, written from the spec as a parametrised cvxpy problem."""

    def __init__(self, config, loop, j):
        mode = pwa.mode(config, loop, j)
        settings = config.loop(loop)
        A, BE = _zoh(mode.A, np.hstack([mode.B, mode.E]), config.Ts)
        n_x, n_u = mode.B.shape
        B, B_dist = BE[:, :n_u], BE[:, n_u:]
        n_d = B_dist.shape[1]
        p, m = settings.p, settings.m
        Q, R_u, R_du, rho = settings.Q, settings.R_u, settings.R_du, settings.rho_eps
        P = _terminal_weight(A, B, Q, R_u, R_du) if config.terminal_cost == "lq" else None
        self.P = P
        self.x0, self.u_prev, self.d = cp.Parameter(n_x), cp.Parameter(n_u), cp.Parameter(n_d)
        x = cp.Variable((p + 1, n_x))
        u = cp.Variable((p, n_u))
        du = cp.Variable((m, n_u))
        v = cp.Variable((p, n_u))  # u - u_ss
        eps = cp.Variable()
        u_ss = _u_ss_map(config, loop, mode) @ self.d
        cons = [x[0] == self.x0, eps >= 0]
        for i in range(p):
            cons.append(x[i + 1] == A @ x[i] + B @ u[i] + B_dist @ self.d)
            previous = self.u_prev if i == 0 else u[i - 1]
            cons.append(u[i] == previous + du[i] if i < m else u[i] == previous)  # held after m
            if i < m:  # section 5.4: bounds on u_0..u_{m-1}; later inputs are held copies. (Rows on
                # every step are equivalent but make the active rows dependent, and Clarabel then
                # sometimes stops 'inaccurate'.)
                cons += [u[i] <= mode.u_max, u[i] >= mode.u_min]
            cons.append(v[i] == u[i] - u_ss)
        lo, hi = settings.soft_lo, settings.soft_hi
        for i in range(1, p + 1):
            for s in range(n_x):
                if np.isfinite(hi[s]):
                    cons.append(x[i, s] <= hi[s] + eps)
                if np.isfinite(lo[s]):
                    cons.append(x[i, s] >= lo[s] - eps)
        cost = sum(cp.quad_form(x[i], Q) for i in range(1, p + 1))
        cost += sum(cp.quad_form(v[i], R_u) for i in range(p))
        cost += sum(cp.quad_form(du[i], R_du) for i in range(m))
        cost += rho * cp.square(eps)
        if P is not None:
            cost += cp.quad_form(cp.hstack([x[p], v[p - 1]]), P, assume_PSD=True)
        scale = 1.0 / float(np.max(np.diag(Q)))  # conditioning only: the minimiser is unchanged
        self.problem = cp.Problem(cp.Minimize(scale * cost), cons)
        assert self.problem.is_dpp()
        self.du0 = du[0]
        self.n_x, self.n_u = n_x, n_u

    def first_move(self, theta):
        n_x, n_u = self.n_x, self.n_u
        self.x0.value = theta[:n_x]
        self.u_prev.value = theta[n_x : n_x + n_u]
        self.d.value = theta[n_x + n_u :]
        self.problem.solve(solver=cp.CLARABEL, **CLARABEL)
        assert self.problem.status == cp.OPTIMAL, self.problem.status
        return np.array(self.du0.value)


@pytest.mark.parametrize(("loop", "j"), ALL_MODES)
def test_terminal_weight_matches_independent_riccati(seed, loop, j):
    spec = mpc_spec(seed, loop, j)
    mode = spec.mode
    A, BE = _zoh(mode.A, np.hstack([mode.B, mode.E]), seed.Ts)
    P = _terminal_weight(A, BE[:, : mode.B.shape[1]], spec.Q, spec.R_u, spec.R_du)
    assert np.max(np.abs(spec.P - P)) <= TERMINAL_RTOL * np.max(np.abs(P))


@pytest.mark.parametrize(("loop", "j"), ALL_MODES)
def test_condensed_qp_equals_spec_model(seed, loop, j, rng):
    reference = SpecModel(seed, loop, j)
    online = OnlineMPC(seed, loop, j)
    layout = online.layout
    worst = 0.0
    for theta in rng.uniform(layout.lo, layout.hi, size=(N_SAMPLES, layout.n_theta)):
        error = np.abs(online.first_move(theta) - reference.first_move(theta)) / layout.input_range
        worst = max(worst, float(np.max(error)))
    assert worst <= FIRST_MOVE_TOL, f"max first-move error {worst:.3g} of the input range"


@pytest.mark.parametrize(("loop", "j"), [("attitude", 6), ("altitude", 2)])
def test_condensed_qp_equals_spec_model_without_terminal_cost(no_terminal, loop, j, rng):
    reference = SpecModel(no_terminal, loop, j)
    online = OnlineMPC(no_terminal, loop, j)
    layout = online.layout
    for theta in rng.uniform(layout.lo, layout.hi, size=(N_SAMPLES // 5, layout.n_theta)):
        error = np.abs(online.first_move(theta) - reference.first_move(theta)) / layout.input_range
        assert np.max(error) <= FIRST_MOVE_TOL
