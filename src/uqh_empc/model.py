r"""The quadrotor models: nonlinear 12-state dynamics, their linearisations, discretisation.

Sections 1.2, 2.1, 3 and 4 of ``physics-and-mpc.md``. The state order is the seed's (eq. 1)::

    x = [phi, phi_dot, theta, theta_dot, psi, psi_dot, z, z_dot, x, x_dot, y, y_dot]

with z up (D-1). The inputs are ``U = [U1, U2, U3, U4]`` and the residual rotor speed
``Omega_r``; ``W`` (6) are the disturbance accelerations on the rate rows
``[W_phi, W_theta, W_psi, W_z, W_x, W_y]``.

.. math::

    \ddot\phi = a_1\dot\theta\dot\psi + a_2\dot\theta\Omega_r + b_1U_2 + W_1,\quad
    \ddot\theta = a_3\dot\phi\dot\psi - a_4\dot\phi\Omega_r + b_2U_3 + W_2,\quad
    \ddot\psi = a_5\dot\phi\dot\theta + b_3U_4 + W_3,

    \ddot z = \cos\phi\cos\theta\,U_1/m - g + W_4,\quad
    \ddot x = (\cos\phi\sin\theta\cos\psi + \sin\phi\sin\psi)U_1/m + W_5,\quad
    \ddot y = (\cos\phi\sin\theta\sin\psi - \sin\phi\cos\psi)U_1/m + W_6.

Only :func:`discretize` needs scipy, and it imports it when called, so the dynamics stay
usable with numpy alone.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uqh_empc.params import QuadrotorParams

__all__ = [
    "STATE_NAMES",
    "ATTITUDE_STATE_NAMES",
    "ALTITUDE_STATE_NAMES",
    "LinearModel",
    "dynamics",
    "linearize_attitude",
    "attitude_disturbance_matrix",
    "altitude_model",
    "discretize",
]

STATE_NAMES = ("phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot", "z", "z_dot", "x", "x_dot", "y", "y_dot")
"""Names of the 12 plant states, in the seed's order."""

ATTITUDE_STATE_NAMES = ("phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot")
"""Names of the 6 attitude states ``x^eta`` (section 2.1)."""

ALTITUDE_STATE_NAMES = ("z_e", "w_e", "iota")
"""Names of the altitude error states ``[z - z_r, z_dot - 0, integral of z - z_r]`` (section 3)."""

DISCRETIZATIONS = ("zoh", "euler")


class LinearModel(NamedTuple):
    """A continuous-time affine model ``x_dot = A x + B u + c`` (read-only arrays).

    Attributes
    ----------
    A : (n_x, n_x) ndarray
    B : (n_x, n_u) ndarray
    c : (n_x,) ndarray
        Affine term (zero when the operating point is an equilibrium of the model).
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray


def _readonly(*arrays: np.ndarray) -> None:
    for array in arrays:
        array.setflags(write=False)


def _real(name: str, value, shape_tail: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real array; got {type(value).__name__}") from exc
    k = len(shape_tail)
    if k and (array.ndim < k or array.shape[-k:] != shape_tail):
        raise ValueError(f"{name} must have shape (..., {shape_tail[-1]}); got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite")
    return array


def dynamics(x, U, omega_r, params: QuadrotorParams, W=None) -> np.ndarray:
    """Time derivative of the 12-state nonlinear model (eqs. 2, 5, 6 with z up).

    Vectorised: leading dimensions of the arguments broadcast against each other.

    Parameters
    ----------
    x : (..., 12) array_like
        State in the order of :data:`STATE_NAMES`.
    U : (..., 4) array_like
        Realised ``[U1, U2, U3, U4]`` (N, N, N, N m).
    omega_r : (...) array_like
        Residual rotor speed ``Omega_r`` (rad/s).
    params : QuadrotorParams
    W : (..., 6) array_like, optional
        Disturbance accelerations ``[W_phi, W_theta, W_psi, W_z, W_x, W_y]``
        (rad/s^2, m/s^2); zero when omitted.

    Returns
    -------
    (..., 12) ndarray
        ``dx/dt``.
    """
    x = _real("x", x, (12,))
    U = _real("U", U, (4,))
    omega_r = _real("omega_r", omega_r, ())
    W = np.zeros(6) if W is None else _real("W", W, (6,))
    p = params
    phi, phi_d, theta, theta_d, psi, psi_d = (x[..., i] for i in range(6))
    z_d, x_d, y_d = x[..., 7], x[..., 9], x[..., 11]
    U1, U2, U3, U4 = (U[..., i] for i in range(4))
    thrust = U1 / p.m
    cphi, sphi, cth, sth, cpsi, spsi = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    phi_dd = p.a1 * theta_d * psi_d + p.a2 * theta_d * omega_r + p.b1 * U2 + W[..., 0]
    theta_dd = p.a3 * phi_d * psi_d - p.a4 * phi_d * omega_r + p.b2 * U3 + W[..., 1]
    psi_dd = p.a5 * phi_d * theta_d + p.b3 * U4 + W[..., 2]
    z_dd = cphi * cth * thrust - p.g + W[..., 3]
    x_dd = (cphi * sth * cpsi + sphi * spsi) * thrust + W[..., 4]
    y_dd = (cphi * sth * spsi - sphi * cpsi) * thrust + W[..., 5]
    rows = (phi_d, phi_dd, theta_d, theta_dd, psi_d, psi_dd, z_d, z_dd, x_d, x_dd, y_d, y_dd)
    return np.stack(np.broadcast_arrays(*rows), axis=-1)


def linearize_attitude(
    params: QuadrotorParams,
    phi_dot0: float,
    theta_dot0: float,
    psi_dot0: float = 0.0,
    omega_r0: float = 0.0,
) -> LinearModel:
    """Jacobians of the attitude rows of eq. 6 at an operating point (section 2.1, eqs. 9/10).

    The operating point is ``x0 = [0, phi_dot0, 0, theta_dot0, 0, psi_dot0]`` with inputs
    ``u0 = [0, 0, 0, 0, omega_r0]``; then ``f(x, u) ~ A x + B u + c`` with
    ``c = f(x0, u0) - A x0 - B u0``.

    Parameters
    ----------
    params : QuadrotorParams
    phi_dot0, theta_dot0, psi_dot0 : float
        Operating rates (rad/s).
    omega_r0 : float
        Operating residual rotor speed (rad/s).

    Returns
    -------
    LinearModel
        ``A`` (6, 6), ``B`` (6, 5) over the inputs ``[U1, U2, U3, U4, Omega_r]``
        (the U1 column is zero), and ``c`` (6,).
    """
    values = {"phi_dot0": phi_dot0, "theta_dot0": theta_dot0, "psi_dot0": psi_dot0, "omega_r0": omega_r0}
    for name, value in values.items():
        if isinstance(value, bool) or not np.isfinite(np.float64(value)) or np.ndim(value) != 0:
            raise ValueError(f"{name} must be a finite real scalar; got {value!r}")
    p = params
    pd, td, sd, wr = (float(v) for v in values.values())
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[1, 3] = p.a1 * sd + p.a2 * wr
    A[1, 5] = p.a1 * td
    A[3, 1] = p.a3 * sd - p.a4 * wr
    A[3, 5] = p.a3 * pd
    A[5, 1] = p.a5 * td
    A[5, 3] = p.a5 * pd
    B = np.zeros((6, 5))
    B[1, 1] = p.b1
    B[1, 4] = p.a2 * td
    B[3, 2] = p.b2
    B[3, 4] = -p.a4 * pd
    B[5, 3] = p.b3
    c = np.array([0.0, -p.a1 * td * sd - p.a2 * td * wr, 0.0, -p.a3 * pd * sd + p.a4 * pd * wr, 0.0, -p.a5 * pd * td])
    c = c + 0.0  # normalise -0.0 to 0.0
    _readonly(A, B, c)
    return LinearModel(A, B, c)


def attitude_disturbance_matrix() -> np.ndarray:
    """``E`` (6, 3): the disturbance ``[d_phi, d_theta, d_psi]`` (rad/s^2) enters the rate rows."""
    E = np.zeros((6, 3))
    E[1, 0] = E[3, 1] = E[5, 2] = 1.0
    _readonly(E)
    return E


def altitude_model(params: QuadrotorParams, c: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Continuous altitude error model of section 3 (Raffo's integral augmentation).

    State ``[z_e, w_e, iota]`` (``z - z_r``, ``z_dot``, the integral of ``z - z_r``), input
    ``dU1`` (deviation from ``U1_ff = m g / c``), disturbance ``d_z`` (m/s^2) on the velocity row:

    .. math::

        \dot z_e = w_e,\quad \dot w_e = (c/m)\,\delta U_1 + d_z,\quad \dot\iota = z_e.

    Parameters
    ----------
    params : QuadrotorParams
    c : float
        Tilt factor ``cos(phi) cos(theta)`` of the linearisation point, in (0, 1].

    Returns
    -------
    A : (3, 3) ndarray
    B : (3, 1) ndarray
        ``[0, c/m, 0]'``.
    E : (3, 1) ndarray
        ``[0, 1, 0]'``.
    """
    if isinstance(c, bool) or np.ndim(c) != 0 or not (0.0 < float(c) <= 1.0):
        raise ValueError(f"c must be a real scalar in (0, 1]; got {c!r}")
    A = np.zeros((3, 3))
    A[0, 1] = 1.0
    A[2, 0] = 1.0
    B = np.array([[0.0], [float(c) / params.m], [0.0]])
    E = np.array([[0.0], [1.0], [0.0]])
    _readonly(A, B, E)
    return A, B, E


def discretize(A, B, Ts: float, method: str = "zoh") -> tuple[np.ndarray, np.ndarray]:
    r"""Discretise ``x_dot = A x + B u`` with sample time ``Ts`` (section 4).

    ``"zoh"`` is exact for piecewise-constant inputs,

    .. math::

        \begin{bmatrix} A_d & B_d \\ 0 & I \end{bmatrix}
        = \exp\left(\begin{bmatrix} A & B \\ 0 & 0 \end{bmatrix} T_s\right),

    ``"euler"`` is the paper's forward-Euler ``A_d = I + Ts A``, ``B_d = Ts B``. A
    disturbance input is discretised as extra columns of ``B``.

    Parameters
    ----------
    A : (n_x, n_x) array_like
    B : (n_x, n_u) array_like
    Ts : float
        Sample time (s), > 0.
    method : {"zoh", "euler"}

    Returns
    -------
    A_d : (n_x, n_x) ndarray
    B_d : (n_x, n_u) ndarray
    """
    A = np.array(A, dtype=np.float64)
    B = np.array(B, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be a square matrix; got shape {A.shape}")
    n_x = A.shape[0]
    if B.ndim != 2 or B.shape[0] != n_x:
        raise ValueError(f"B must have shape ({n_x}, n_u); got {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("A and B must be finite")
    if isinstance(Ts, bool) or not (np.isfinite(Ts) and Ts > 0.0):
        raise ValueError(f"Ts must be finite and > 0; got {Ts!r}")
    if method == "euler":
        A_d = np.eye(n_x) + Ts * A
        B_d = Ts * B
    elif method == "zoh":
        from scipy.linalg import expm

        n_u = B.shape[1]
        M = np.zeros((n_x + n_u, n_x + n_u))
        M[:n_x, :n_x] = A
        M[:n_x, n_x:] = B
        Md = expm(M * Ts)
        A_d = np.array(Md[:n_x, :n_x])
        B_d = np.array(Md[:n_x, n_x:])
    else:
        raise ValueError(f"method must be one of {DISCRETIZATIONS}; got {method!r}")
    _readonly(A_d, B_d)
    return A_d, B_d
