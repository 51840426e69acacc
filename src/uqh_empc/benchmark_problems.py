r"""Benchmark mpQPs derived from the quadrotor: the hard-constrained attitude variant.

The variant (issue 3) is the attitude MPC of mode 1 (zero rates, so the three
axes decouple exactly) with the paper's printed input bounds (9.818, 9.818,
0.22), ``Q = 1.6e5 I``, hard state bounds (``|phi|, |theta| <= pi/2``,
``|phi_dot|, |theta_dot| <= 0.75``, ``|psi_dot| <= 1`` at prediction steps
1..p), no slack and no disturbance parameters: ``theta = [x (6), u_prev (3)]``,
decision ``[du0 (3), du1 (3)]``. Each axis is condensed on its own

.. math::

    \min_{\Delta u}\ \sum_{i=1}^{p} x_i^\top Q x_i + \sum_{i=0}^{p-1} r_u u_i^2
      + \sum_{i=0}^{m-1} r_{\Delta u} \Delta u_i^2 + [x_p; u_{p-1}]^\top P [x_p; u_{p-1}],

(``P`` the LQ terminal weight of D-16 when ``terminal_cost``; off by default, as in the
variant PPOPT was run on) and the full problem is their
block-diagonal assembly, so its critical regions are exactly the products of
the axes' regions.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mpt import MPQP

AXES = ("roll", "pitch", "yaw")


def _axis_model(axis: str, Ts: float, discretization: str):
    from uqh_empc.model import discretize, linearize_attitude
    from uqh_empc.params import QuadrotorParams

    params = QuadrotorParams()
    lin = linearize_attitude(params, 0.0, 0.0)
    rows = {"roll": [0, 1], "pitch": [2, 3], "yaw": [4, 5]}[axis]
    col = {"roll": 1, "pitch": 2, "yaw": 3}[axis]  # B columns: U1, U2, U3, U4, Omega_r
    A = lin.A[np.ix_(rows, rows)]
    B = lin.B[rows][:, [col]]
    A_d, B_d = discretize(A, B, Ts, discretization)
    return np.asarray(A_d), np.asarray(B_d)[:, :1]


def hard_attitude_axis(
    axis: str,
    q: float = 1.6e5,
    r_u: float = 20.0,
    r_du: float = 200.0,
    p: int = 5,
    m: int = 2,
    terminal_cost: bool = False,
    Ts: float = 0.01,
    discretization: str = "zoh",
) -> MPQP:
    """The hard-constrained attitude variant of one axis: ``theta = [angle, rate, u_prev]``, ``z = [du0, du1]``."""
    if axis not in AXES:
        raise ValueError(f"axis must be one of {AXES}; got {axis!r}")
    from uqh_empc.mpc import terminal_weight

    A, B = _axis_model(axis, Ts, discretization)
    u_max = {"roll": 9.818, "pitch": 9.818, "yaw": 0.22}[axis]
    angle_max = np.pi / 2 if axis != "yaw" else None
    rate_max = 0.75 if axis != "yaw" else 1.0
    angle_box = np.pi / 2 if axis != "yaw" else np.pi
    Q = q * np.eye(2)
    # lifted prediction: x_i = Phi_i x0 + Gam_i [u_prev; du_0..du_{m-1}]
    n_par, n_dec = 3, m
    Phi, Gam, U = [], [], []
    x_par = np.hstack([np.eye(2), np.zeros((2, 1))])  # x0 in terms of theta
    x_dec = np.zeros((2, n_dec))
    for i in range(p):
        # u_i = u_prev + sum_{l <= min(i, m-1)} du_l
        u_par = np.array([[0.0, 0.0, 1.0]])
        u_dec = np.zeros((1, n_dec))
        u_dec[0, : min(i, m - 1) + 1] = 1.0
        U.append((u_par, u_dec))
        x_par, x_dec = A @ x_par + B @ u_par, A @ x_dec + B @ u_dec
        Phi.append(x_par)
        Gam.append(x_dec)
    H = np.zeros((n_dec, n_dec))
    F = np.zeros((n_dec, n_par))

    def add(Wt, a_par, a_dec):
        nonlocal H, F
        H += 2 * a_dec.T @ Wt @ a_dec
        F += 2 * a_dec.T @ Wt @ a_par

    for i in range(p):
        add(Q, Phi[i], Gam[i])
        add(r_u * np.eye(1), *U[i])
    for i in range(m):
        e = np.zeros((1, n_dec))
        e[0, i] = 1.0
        add(r_du * np.eye(1), np.zeros((1, n_par)), e)
    if terminal_cost:
        P = terminal_weight(A, B, Q, r_u * np.eye(1), r_du * np.eye(1))
        add(P, np.vstack([Phi[-1], U[-1][0]]), np.vstack([Gam[-1], U[-1][1]]))
    G_rows, w_rows, S_rows = [], [], []
    for i in range(p):
        bounds = [(1, rate_max)] + ([(0, angle_max)] if angle_max is not None else [])
        for k, bound in bounds:
            for sign in (1.0, -1.0):
                G_rows.append(sign * Gam[i][k])
                S_rows.append(-sign * Phi[i][k])
                w_rows.append(bound)
    for i in range(m):
        for sign in (1.0, -1.0):
            G_rows.append(sign * U[i][1][0])
            S_rows.append(-sign * U[i][0][0])
            w_rows.append(u_max)
    hi = np.array([angle_box, rate_max, u_max])
    return MPQP(H=H, f=np.zeros(n_dec), F=F, G=np.array(G_rows), w=np.array(w_rows), S=np.array(S_rows),
                theta_lo=-hi, theta_hi=hi)  # fmt: skip


def hard_attitude_variant(**kwargs) -> MPQP:
    """The three axes assembled: ``theta = [phi, phi_dot, theta, theta_dot, psi, psi_dot, U2p, U3p, U4p]``.

    Decision ``[du0_U2, du0_U3, du0_U4, du1_U2, du1_U3, du1_U4]``. Keyword
    arguments go to :func:`hard_attitude_axis`.
    """
    axes = [hard_attitude_axis(a, **kwargs) for a in AXES]
    m_dec = axes[0].n_z
    n_z = 3 * m_dec
    H = np.zeros((n_z, n_z))
    F = np.zeros((n_z, 9))
    G_blocks, w_blocks, S_blocks = [], [], []
    lo, hi = np.zeros(9), np.zeros(9)
    for a, prob in enumerate(axes):
        dec = [a + 3 * i for i in range(m_dec)]  # du_i of axis a
        par = [2 * a, 2 * a + 1, 6 + a]
        H[np.ix_(dec, dec)] = prob.H
        F[np.ix_(dec, par)] = prob.F
        G = np.zeros((prob.n_constraints, n_z))
        G[:, dec] = prob.G
        S = np.zeros((prob.n_constraints, 9))
        S[:, par] = prob.S
        G_blocks.append(G)
        S_blocks.append(S)
        w_blocks.append(prob.w)
        lo[par], hi[par] = prob.theta_lo, prob.theta_hi
    return replace(
        axes[0], H=H, f=np.zeros(n_z), F=F, G=np.vstack(G_blocks), w=np.concatenate(w_blocks),
        S=np.vstack(S_blocks), theta_lo=lo, theta_hi=hi,
    )  # fmt: skip
