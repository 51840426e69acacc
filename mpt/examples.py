"""Textbook mpQPs used by the tests, the benchmarks and the docs."""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_discrete_are

from mpt.problem import MPQP


def double_integrator(N: int = 5, x_bound: float = 10.0, u_bound: float = 1.0, x_box: float = 10.0) -> MPQP:
    r"""MPC of the double integrator over ``N`` steps as an mpQP in the initial state.

    .. math::

        x^+ = \begin{bmatrix}1 & 1\\ 0 & 1\end{bmatrix} x + \begin{bmatrix}0.5\\ 1\end{bmatrix} u,
        \quad J = \sum_{i=0}^{N-1} (x_i'x_i + u_i^2) + x_N' P x_N,
        \quad |u_i| \le u_{b},\ |x_{i}|_\infty \le x_b\ (i = 1..N),

    with ``P`` the LQR cost and ``theta = x_0`` in ``[-x_box, x_box]^2``.
    Decision ``z = [u_0 .. u_{N-1}]``.
    """
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.5], [1.0]])
    Q = np.eye(2)
    R = np.eye(1)
    P = solve_discrete_are(A, B, Q, R)
    n_x = 2
    # x_i = A^i x0 + sum_{j<i} A^{i-1-j} B u_j
    Phi = np.vstack([np.linalg.matrix_power(A, i) for i in range(1, N + 1)])
    Gam = np.zeros((N * n_x, N))
    for i in range(1, N + 1):
        for j in range(i):
            Gam[(i - 1) * n_x : i * n_x, j] = (np.linalg.matrix_power(A, i - 1 - j) @ B).ravel()
    Qbar = np.kron(np.eye(N), Q)
    Qbar[-n_x:, -n_x:] = P
    H = 2 * (Gam.T @ Qbar @ Gam + np.kron(np.eye(N), R))
    F = 2 * Gam.T @ Qbar @ Phi
    G = np.vstack([np.eye(N), -np.eye(N), Gam, -Gam])
    w = np.concatenate([np.full(2 * N, u_bound), np.full(2 * N * n_x, x_bound)])
    S = np.vstack([np.zeros((2 * N, n_x)), -Phi, Phi])
    return MPQP(H=H, f=np.zeros(N), F=F, G=G, w=w, S=S, theta_lo=np.full(2, -x_box), theta_hi=np.full(2, x_box))
