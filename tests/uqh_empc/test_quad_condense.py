"""Condensing (sections 5.1-5.5): layout, cost and rows against a direct rollout, poles (section 8)."""

from __future__ import annotations

import numpy as np
import pytest

from uqh_empc.config import config_from_dict
from uqh_empc.mpc import condense, mpc_spec

ALL_MODES = [("attitude", j) for j in range(1, 10)] + [("altitude", j) for j in (1, 2)]
COST_RTOL = 1e-9  # condensed vs rolled-out cost differences (relative to the cost scale)
ROW_TOL = 1e-12  # condensed vs rolled-out constraint values
N_SAMPLES = 20
SLOW = 5.0  # rad/s: poles slower than this are the "slow" modes of section 5.3

ATTITUDE_NAMES = (
    "phi_e", "phi_dot", "theta_e", "theta_dot", "psi_e", "psi_dot",
    "U2_prev", "U3_prev", "U4_prev", "d_phi", "d_theta", "d_psi",
)  # fmt: skip
ALTITUDE_NAMES = ("z_e", "w_e", "iota", "dU1_prev", "d_z")


def _rollout(spec, z, theta):
    """Spec cost and constraint values (in the documented row order) by direct simulation."""
    n_x, n_u = spec.B_d.shape
    x, u_prev, d = theta[:n_x], theta[n_x : n_x + n_u], theta[n_x + n_u :]
    du = z[:-1].reshape(spec.m, n_u)
    eps = z[-1]
    u_ss = spec.u_ss(d)
    cost = spec.rho_eps * eps**2 + sum(du[i] @ spec.R_du @ du[i] for i in range(spec.m))
    u = u_prev.copy()
    soft, hard = [], []
    for i in range(spec.p):
        if i < spec.m:
            u = u + du[i]
            for k in range(n_u):
                hard += [u[k] - spec.u_max[k], spec.u_min[k] - u[k]]
        cost += (u - u_ss) @ spec.R_u @ (u - u_ss)
        x = spec.A_d @ x + spec.B_d @ u + spec.B_dist @ d
        cost += x @ spec.Q @ x
        for s in range(n_x):
            if np.isfinite(spec.soft_hi[s]):
                soft.append(x[s] - eps - spec.soft_hi[s])
            if np.isfinite(spec.soft_lo[s]):
                soft.append(spec.soft_lo[s] - x[s] - eps)
    if spec.P is not None:
        zeta = np.concatenate([x, u - u_ss])
        cost += zeta @ spec.P @ zeta
    return cost, np.array(soft + hard + [-eps])


@pytest.mark.parametrize(("loop", "n_z", "n_theta", "rows", "names"), [
    ("attitude", 7, 12, 43, ATTITUDE_NAMES), ("altitude", 3, 5, 35, ALTITUDE_NAMES),
])  # fmt: skip
def test_dimensions_and_layout(seed, loop, n_z, n_theta, rows, names):
    problem, layout = condense(seed, loop, 1)
    assert (problem.n_z, problem.n_theta, problem.n_constraints) == (n_z, n_theta, rows)
    assert layout.names == names and layout.n_theta == n_theta and layout.n_z == n_z
    assert len(layout.units) == n_theta and layout.n_constraints == rows
    assert np.array_equal(layout.lo, problem.theta_lo) and np.array_equal(layout.hi, problem.theta_hi)
    assert layout.decision_names[-1] == "eps" and layout.eps_index == n_z - 1
    assert np.array_equal(problem.f, np.zeros(n_z))
    # row order: 30 soft rows, 2 m n_u input rows, eps >= 0
    n_u = layout.n_u
    assert all("eps" in name and name.startswith("x[") for name in layout.constraint_names[:30])
    assert all(name.startswith("u[") for name in layout.constraint_names[30 : 30 + 4 * n_u])
    assert layout.constraint_names[-1] == "eps >= 0"
    assert layout.constraint_names[0].startswith("x[1].")
    assert np.array_equal(layout.input_range, layout.u_max - layout.u_min)
    theta = np.arange(n_theta, dtype=float)
    x, u_prev, d = layout.split(theta)
    assert np.array_equal(layout.pack(x, u_prev, d), theta)
    assert layout.index(names[-1]) == n_theta - 1


@pytest.mark.parametrize(("loop", "j"), ALL_MODES)
@pytest.mark.parametrize("terminal", ["lq", "none"])
def test_condensed_cost_and_rows_equal_rollout(loop, j, terminal, rng):
    config = config_from_dict({"terminal_cost": terminal})
    spec = mpc_spec(config, loop, j)
    problem, layout = condense(config, loop, j)
    assert (spec.P is None) == (terminal == "none")
    for _ in range(N_SAMPLES):
        theta = rng.uniform(problem.theta_lo, problem.theta_hi)
        z = rng.normal(size=problem.n_z) * np.r_[np.tile(layout.input_range, spec.m) * 0.1, 0.1]
        cost, rows = _rollout(spec, z, theta)
        cost0, rows0 = _rollout(spec, np.zeros(problem.n_z), theta)
        qp = problem.objective(z, theta)  # = J(z) - J(0): the dropped constants cancel
        assert abs((cost - cost0) - qp) <= COST_RTOL * max(abs(cost), abs(cost0), 1.0)
        assert np.max(np.abs(-problem.constraint_slack(z, theta) - rows)) <= ROW_TOL * max(1.0, np.max(np.abs(rows)))


@pytest.mark.parametrize(("loop", "j"), ALL_MODES)
def test_u_ss_is_offset_free(seed, params, loop, j, rng):
    spec = mpc_spec(seed, loop, j)
    problem, layout = condense(seed, loop, j)
    if loop == "attitude":
        assert np.array_equal(spec.u_ss_map, -np.diag(1.0 / np.array([params.b1, params.b2, params.b3])))
    else:
        assert spec.u_ss_map[0, 0] == pytest.approx(-params.m / spec.mode.c, rel=1e-15)
    d = rng.uniform(layout.lo[layout.disturbance_slice], layout.hi[layout.disturbance_slice])
    u_ss = spec.u_ss(d)
    assert np.max(np.abs(spec.B_d @ u_ss + spec.B_dist @ d)) <= 1e-17  # B_d u_ss + B_dist d = 0
    # at the reference with u_prev = u_ss the optimal move is zero: the MPC is offset-free (D-20)
    theta = layout.pack(np.zeros(layout.n_x), u_ss, d)
    z = -np.linalg.solve(problem.H, problem.F @ theta)
    assert np.max(np.abs(z)) <= 1e-12


def _slow_poles(config, loop, j):
    """Continuous equivalents log(eig)/Ts of the unconstrained closed loop [x; u_prev], d = 0."""
    problem, layout = condense(config, loop, j)
    spec = mpc_spec(config, loop, j)
    K = -np.linalg.solve(problem.H, problem.F)[layout.du0_slice]
    n_x, n_u = layout.n_x, layout.n_u
    K_x, K_u = K[:, :n_x], K[:, n_x : n_x + n_u]
    A, B, I = spec.A_d, spec.B_d, np.eye(n_u)
    closed = np.block([[A + B @ K_x, B @ (I + K_u)], [K_x, I + K_u]])
    s = np.log(np.linalg.eigvals(closed).astype(complex)) / config.Ts
    return np.sort_complex(s[np.abs(s) < SLOW])


def test_slow_poles_with_terminal_cost(seed):
    attitude = _slow_poles(seed, "attitude", 1)
    assert len(attitude) == 3  # one per axis
    assert np.all(np.abs(attitude - (-1.00)) <= 0.02)
    altitude = _slow_poles(seed, "altitude", 1)
    assert len(altitude) == 2
    assert np.all(np.abs(np.sort_complex(altitude) - np.array([-0.87 - 0.50j, -0.87 + 0.50j])) <= 0.03)


def test_slow_poles_do_not_depend_on_the_q_reading():
    # D-15: with the terminal cost, 1.6e5 I6 gives the same -1.00 rad/s
    poles = _slow_poles(config_from_dict({"attitude": {"Q": 1.6e5}}), "attitude", 1)
    assert np.all(np.abs(poles - (-1.00)) <= 0.02)


def test_slow_poles_without_terminal_cost(no_terminal):
    attitude = _slow_poles(no_terminal, "attitude", 1)
    # section 5.3: -0.019 ... -0.022 rad/s (tau about 50 s)
    assert len(attitude) == 3
    assert np.all(np.abs(attitude.imag) <= 1e-12)
    assert np.all((attitude.real >= -0.022) & (attitude.real <= -0.019))
    altitude = _slow_poles(no_terminal, "altitude", 1)
    # section 5.3: -0.010 +- 0.014j (tau about 100 s)
    assert np.all(np.abs(np.sort_complex(altitude) - np.array([-0.010 - 0.014j, -0.010 + 0.014j])) <= 0.001)


def test_terminal_none_changes_only_the_hessian_and_f(seed, no_terminal):
    with_p, _ = condense(seed, "attitude", 3)
    without, _ = condense(no_terminal, "attitude", 3)
    assert not np.allclose(with_p.H, without.H)
    assert np.array_equal(with_p.G, without.G) and np.array_equal(with_p.S, without.S)
    assert np.array_equal(with_p.w, without.w)


def test_horizons_change_the_dimensions():
    config = config_from_dict({"attitude": {"p": 8, "m": 3}, "altitude": {"p": 4, "m": 1}})
    att, layout = condense(config, "attitude", 1)
    assert (att.n_z, att.n_constraints) == (10, 6 * 8 + 6 * 3 + 1)
    assert layout.decision_names[:4] == ("delta_U2[0]", "delta_U3[0]", "delta_U4[0]", "delta_U2[1]")
    alt, _ = condense(config, "altitude", 2)
    assert (alt.n_z, alt.n_constraints) == (2, 6 * 4 + 2 + 1)


def test_condense_rejects_bad_arguments(seed):
    with pytest.raises(ValueError, match="loop"):
        condense(seed, "yaw", 1)
    with pytest.raises(ValueError, match="mode"):
        condense(seed, "altitude", 3)


def test_images_of_an_earlier_mode_are_exact(seed):
    """Decision S-2: a mode whose mpQP is an image of an earlier one's is that image exactly."""
    from mpt.symmetry import find_maps, image, map_error
    from uqh_empc.mpc import condense_spec, mpc_spec

    problems = [condense(seed, "attitude", j) for j in range(1, seed.attitude.n_modes + 1)]
    blocks = problems[0][1].axis_blocks()
    representative = {1: 1, 2: 2, 3: 2, 4: 2, 5: 2, 6: 6, 7: 6, 8: 6, 9: 6}  # the seed's orbits
    moved = []
    for j, r in representative.items():
        raw, _ = condense_spec(mpc_spec(seed, "attitude", j))
        got = problems[j - 1][0]
        if r == j:
            assert np.array_equal(got.H, raw.H) and np.array_equal(got.S, raw.S)  # untouched
            continue
        maps = find_maps(problems[r - 1][0], got, blocks)
        assert maps and map_error(problems[r - 1][0], got, maps[0]) == 0.0
        raw_error = map_error(problems[r - 1][0], raw, maps[0])  # what the condensing gave
        assert raw_error <= 1e-12
        moved.append(raw_error > 0.0)
        assert map_error(raw, got, find_maps(raw, got, ())[0]) <= 1e-12  # moved by rounding only
        exact = image(problems[r - 1][0], maps[0])
        assert np.array_equal(exact.F, got.F) and np.array_equal(exact.G, got.G)
    assert any(moved)  # the roll-pitch swaps: rounded in another order (1e-13), now exact
    # altitude modes are not images of each other: untouched
    a1, a2 = condense(seed, "altitude", 1)[0], condense_spec(mpc_spec(seed, "altitude", 2))[0]
    assert np.array_equal(condense(seed, "altitude", 2)[0].H, a2.H) and not find_maps(a1, a2, ())
