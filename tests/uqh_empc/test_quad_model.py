"""Nonlinear model (section 1.2), linearisations (sections 2.1, 3) and discretisation (section 4)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from uqh_empc import pwa
from uqh_empc.config import config_from_dict
from uqh_empc.model import altitude_model, discretize, dynamics, linearize_attitude

JACOBIAN_TOL = 1e-8  # acceptance: linearisation vs central differences
FD_STEP = 1e-4  # eq. 6 is bilinear: central differences are exact up to rounding
EXPM_TOL = 1e-14
PRINTED_RTOL = 5e-4  # section 4 prints 4 significant digits
ATT = slice(0, 6)


def _attitude_rhs(params, x6, u5):
    """Attitude rows of eq. 6 as a function of x^eta (6) and [U1, U2, U3, U4, Omega_r] (5)."""
    x = np.zeros(12)
    x[ATT] = x6
    return dynamics(x, u5[:4], u5[4], params)[ATT]


def _central_jacobian(f, x0, step):
    cols = []
    for k in range(len(x0)):
        e = np.zeros(len(x0))
        e[k] = step
        cols.append((f(x0 + e) - f(x0 - e)) / (2 * step))
    return np.array(cols).T


def test_hover_is_an_equilibrium(params):
    x = np.zeros(12)
    x[6] = 1.0
    xdot = dynamics(x, [params.hover_thrust, 0, 0, 0], 0.0, params)
    assert np.max(np.abs(xdot)) <= 1e-15


def test_z_is_up(params):
    # more thrust than m g accelerates upwards (D-1); W enters the acceleration rows
    xdot = dynamics(np.zeros(12), [params.U1max, 0, 0, 0], 0.0, params, W=[0, 0, 0, 0.5, 0, 0])
    assert xdot[7] == pytest.approx(params.U1max / params.m - params.g + 0.5)


def test_thrust_direction(params):
    # x/y rows are the third column of R = Rz Ry Rx times U1/m
    rng = np.random.default_rng(3)
    phi, theta, psi = rng.uniform(-0.5, 0.5, 3)
    x = np.zeros(12)
    x[[0, 2, 4]] = phi, theta, psi
    acc = dynamics(x, [params.m, 0, 0, 0], 0.0, params)[[9, 11, 7]]
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[np.cos(theta), 0, np.sin(theta)], [0, 1, 0], [-np.sin(theta), 0, np.cos(theta)]])
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    expected = (Rz @ Ry @ Rx)[:, 2] - np.array([0, 0, params.g])
    assert np.allclose(acc, expected, atol=1e-14)


def test_dynamics_vectorised(params, rng):
    X = rng.normal(size=(7, 12))
    U = rng.normal(size=(7, 4))
    wr = rng.normal(size=7)
    W = rng.normal(size=(7, 6))
    batch = dynamics(X, U, wr, params, W)
    single = np.array([dynamics(X[k], U[k], wr[k], params, W[k]) for k in range(7)])
    assert np.array_equal(batch, single)


def test_dynamics_rejects_bad_input(params):
    with pytest.raises(ValueError, match="x must"):
        dynamics(np.zeros(11), np.zeros(4), 0.0, params)
    with pytest.raises(ValueError, match="U must be finite"):
        dynamics(np.zeros(12), [np.nan, 0, 0, 0], 0.0, params)


@pytest.mark.parametrize("j", range(1, 10))
def test_attitude_jacobians_equal_central_differences(seed, params, j):
    phi_dot0, theta_dot0 = seed.attitude.grid.point_of_mode(j)
    lin = linearize_attitude(params, phi_dot0, theta_dot0)
    x0 = np.array([0.0, phi_dot0, 0.0, theta_dot0, 0.0, 0.0])
    u0 = np.zeros(5)
    A_fd = _central_jacobian(lambda x: _attitude_rhs(params, x, u0), x0, FD_STEP)
    B_fd = _central_jacobian(lambda u: _attitude_rhs(params, x0, u), u0, FD_STEP)
    assert lin.A.shape == (6, 6) and lin.B.shape == (6, 5)
    assert np.max(np.abs(lin.A - A_fd)) <= JACOBIAN_TOL
    assert np.max(np.abs(lin.B - B_fd)) <= JACOBIAN_TOL
    assert np.all(lin.c == 0.0)  # D-6: psi_dot0 = Omega_r0 = 0, the modes are linear
    assert np.all(lin.B[:, 0] == 0.0)  # the U1 column is identically zero (D-7)


def test_attitude_jacobian_general_point(params):
    # the section 2.1 formulas also hold with psi_dot0, Omega_r0 != 0, including the affine term
    point = dict(phi_dot0=0.3, theta_dot0=-0.2, psi_dot0=0.4, omega_r0=50.0)
    lin = linearize_attitude(params, **point)
    x0 = np.array([0.0, 0.3, 0.0, -0.2, 0.0, 0.4])
    u0 = np.array([0.0, 0.0, 0.0, 0.0, 50.0])
    A_fd = _central_jacobian(lambda x: _attitude_rhs(params, x, u0), x0, FD_STEP)
    B_fd = _central_jacobian(lambda u: _attitude_rhs(params, x0, u), u0, FD_STEP)
    assert np.max(np.abs(lin.A - A_fd)) <= JACOBIAN_TOL
    assert np.max(np.abs(lin.B - B_fd)) <= JACOBIAN_TOL
    # f(x0, u0) = A x0 + B u0 + c at the operating point
    assert np.allclose(_attitude_rhs(params, x0, u0), lin.A @ x0 + lin.B @ u0 + lin.c, rtol=0, atol=1e-14)


def test_attitude_varying_entries(seed, params):
    # D-6: only A(2,6), A(4,6), B(2,5), B(4,5) vary, +-0.0266 and +-1.0e-4 at +-0.05 rad/s
    lin = linearize_attitude(params, 0.05, 0.05)
    assert round(lin.A[1, 5], 4) == -0.0266 and round(lin.A[3, 5], 4) == 0.0266
    assert round(lin.B[1, 4], 5) == 0.00010 and round(lin.B[3, 4], 5) == -0.00010
    base = linearize_attitude(params, 0.0, 0.0)
    changed_A = {tuple(i) for i in np.argwhere(lin.A != base.A)}
    changed_B = {tuple(i) for i in np.argwhere(lin.B != base.B)}
    assert changed_A == {(1, 5), (3, 5)} and changed_B == {(1, 4), (3, 4)}


@pytest.mark.parametrize("j", [1, 2])
def test_altitude_model_equals_central_differences(seed, params, j):
    c = seed.altitude.c[j - 1]
    A, B, E = altitude_model(params, c)
    # nonlinear z row at a tilt with cos(phi) cos(theta) = c and U1 = U1_ff + dU1, U1_ff = m g / c
    theta = np.arccos(c)
    u1_ff = params.hover_thrust / c

    def z_rows(state, du1, wz):  # state = [z_e, w_e, iota] -> [z_e', w_e', iota']
        x = np.zeros(12)
        x[2] = theta
        x[6], x[7] = 1.0 + state[0], state[1]
        xdot = dynamics(x, [u1_ff + du1, 0, 0, 0], 0.0, params, W=[0, 0, 0, wz, 0, 0])
        return np.array([xdot[6], xdot[7], state[0]])

    s0 = np.zeros(3)
    A_fd = _central_jacobian(lambda s: z_rows(s, 0.0, 0.0), s0, FD_STEP)
    B_fd = _central_jacobian(lambda u: z_rows(s0, u[0], 0.0), np.zeros(1), FD_STEP)
    E_fd = _central_jacobian(lambda w: z_rows(s0, 0.0, w[0]), np.zeros(1), FD_STEP)
    assert np.max(np.abs(A - A_fd)) <= JACOBIAN_TOL
    assert np.max(np.abs(B - B_fd)) <= JACOBIAN_TOL
    assert np.max(np.abs(E - E_fd)) <= JACOBIAN_TOL
    assert np.max(np.abs(z_rows(s0, 0.0, 0.0))) <= 1e-14  # U1_ff exactly cancels gravity


def test_zoh_equals_expm_of_augmented_matrix(rng):
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 2))
    Ts = 0.05
    A_d, B_d = discretize(A, B, Ts, "zoh")
    M = expm(np.block([[A, B], [np.zeros((2, 6))]]) * Ts)
    assert np.max(np.abs(A_d - M[:4, :4])) <= EXPM_TOL
    assert np.max(np.abs(B_d - M[:4, 4:])) <= EXPM_TOL
    # independent check: B_d = integral_0^Ts e^{A s} ds B (Simpson, fine grid)
    s = np.linspace(0.0, Ts, 201)
    vals = np.array([expm(A * t) @ B for t in s])
    h = s[1] - s[0]
    integral = h / 3 * (vals[0] + vals[-1] + 4 * vals[1:-1:2].sum(0) + 2 * vals[2:-1:2].sum(0))
    assert np.max(np.abs(B_d - integral)) <= 1e-12


def test_euler():
    A = np.array([[0.0, 1.0], [-2.0, -3.0]])
    B = np.array([[0.0], [1.0]])
    A_d, B_d = discretize(A, B, 0.1, "euler")
    assert np.array_equal(A_d, np.eye(2) + 0.1 * A) and np.array_equal(B_d, 0.1 * B)
    with pytest.raises(ValueError, match="method"):
        discretize(A, B, 0.1, "tustin")
    with pytest.raises(ValueError, match="Ts"):
        discretize(A, B, 0.0)


def test_altitude_zoh_matrices_equal_section_4(seed):
    level, tilted = pwa.altitude_modes(seed)
    assert np.allclose(level.A_d, [[1, 0.01, 0], [0, 1, 0], [0.01, 5e-5, 1]], rtol=0, atol=1e-15)
    assert np.allclose(level.B_dist.ravel(), [5e-5, 0.01, 1.667e-7], rtol=PRINTED_RTOL, atol=0)
    assert np.allclose(level.B_d.ravel(), [4.545e-5, 9.091e-3, 1.515e-7], rtol=PRINTED_RTOL, atol=0)
    for mode in (level, tilted):
        c_over_m = mode.c / seed.params.m
        assert np.allclose(mode.B_d.ravel(), c_over_m * np.array([5e-5, 0.01, 0.01**3 / 6]), rtol=1e-13, atol=0)
    euler = pwa.altitude_modes(config_from_dict({"discretization": "euler"}))[0]
    assert euler.A_d[2, 1] == 0.0
    assert np.array_equal(euler.B_d.ravel(), [0.0, 0.01 / seed.params.m, 0.0])


def test_attitude_zoh_region_1_equals_section_4(seed, params):
    mode = pwa.attitude_modes(seed)[0]
    Ts = seed.Ts
    block = np.array([[1.0, Ts], [0.0, 1.0]])
    assert np.allclose(mode.A_d, np.kron(np.eye(3), block), rtol=0, atol=1e-16)
    gains = [params.b1, params.b2, params.b3]
    for k, gain in enumerate(gains):
        assert mode.B_d[2 * k + 1, k] == pytest.approx(gain * Ts, rel=1e-14)  # 6.5625e-3, 2.0408e-2
        assert mode.B_d[2 * k, k] == pytest.approx(gain * Ts**2 / 2, rel=1e-14)
        assert mode.B_dist[2 * k + 1, k] == pytest.approx(Ts, rel=1e-14)
        assert mode.B_dist[2 * k, k] == pytest.approx(Ts**2 / 2, rel=1e-14)
    assert round(mode.B_d[1, 0], 7) == 6.5625e-3 and round(mode.B_d[5, 2], 6) == 2.0408e-2


@pytest.mark.parametrize("loop", ["attitude", "altitude"])
def test_zoh_minus_euler_is_order_ts_squared(loop):
    # ||ZOH - Euler|| / Ts^2 stays bounded as Ts shrinks (the difference is O(Ts^2))
    ratios = []
    for Ts in (0.04, 0.02, 0.01, 0.005):
        z = pwa.modes(config_from_dict({"Ts": Ts}), loop)[-1]
        e = pwa.modes(config_from_dict({"Ts": Ts, "discretization": "euler"}), loop)[-1]
        diff = max(np.max(np.abs(z.A_d - e.A_d)), np.max(np.abs(z.B_d - e.B_d)), np.max(np.abs(z.B_dist - e.B_dist)))
        ratios.append(diff / Ts**2)
    assert max(ratios) / min(ratios) < 1.5
    assert max(ratios) < 10.0
