r"""The two Kalman filters of section 5.7 (eq. 19), plain numpy.

Attitude: a steady-state filter on :math:`[x^\eta; d_\eta]` (9 states) per mode, using the
mode's :math:`(A_j, B_j, B_{d,j})` and :math:`y = x^\eta` (AHRS angles and gyro rates):

.. math::

    \begin{bmatrix} x \\ d \end{bmatrix}^+ =
    \begin{bmatrix} A_j & B_{d,j} \\ 0 & I \end{bmatrix}
    \begin{bmatrix} x \\ d \end{bmatrix} + \begin{bmatrix} B_j \\ 0 \end{bmatrix} u,
    \qquad y = [I_6\ 0] \begin{bmatrix} x \\ d \end{bmatrix}.

Its gain is the limit of the Riccati recursion (iterated to convergence in numpy) and
switches with the mode. Altitude: a time-varying filter on :math:`[z, \dot z, d_z]` with the
exact discretisation of :math:`\ddot z = \hat c U_1/m - g + d_z`, :math:`\hat c = \cos\hat\phi
\cos\hat\theta`; measurements: the vertical accelerometer every tick
(:math:`y = \hat c U_1/m - g + d_z`) and the de-tilted sonar (:math:`y = r \hat c`).

Each tick: measurement update, (mode selection and control outside), time update with the
realised inputs and the active mode's model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from uqh_empc.config import AltitudeEstimatorConfig, AttitudeEstimatorConfig
from uqh_empc.params import QuadrotorParams
from uqh_empc.runtime.constants import (
    ALTITUDE_INITIAL_SIGMA_D,
    ATTITUDE_INITIAL_SIGMA_D,
    ATTITUDE_STARTUP_TOLERANCE,
    ALTITUDE_INITIAL_SIGMA_W,
    ALTITUDE_INITIAL_SIGMA_Z_NO_SONAR,
    RICCATI_CHECK_TOLERANCE,
    RICCATI_MAX_ITERATIONS,
    RICCATI_RELATIVE_TOLERANCE,
)
from uqh_empc.runtime.source import ModeModel

__all__ = [
    "wrap_angle",
    "steady_state_kalman_gain",
    "AttitudeFilter",
    "AltitudeFilter",
    "integrate_error",
]

PSI_INDEX = 4
"""Position of the yaw angle in the attitude state."""


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped to ``(-pi, pi]``."""
    shifted = math.fmod(angle + math.pi, 2.0 * math.pi)  # in (-2 pi, 2 pi)
    if shifted <= 0.0:
        shifted += 2.0 * math.pi  # in (0, 2 pi]
    return shifted - math.pi


def steady_state_kalman_gain(A, C, Q, R) -> tuple[np.ndarray, np.ndarray]:
    r"""Steady-state Kalman gain of ``x+ = A x + w``, ``y = C x + v`` (measurement-update form).

    The limit of the prior-covariance Riccati recursion

    .. math::

        P \leftarrow A\,(P - P C^\top (C P C^\top + R)^{-1} C P)\,A^\top + Q,

    iterated by doubling (each step of the structure-preserving doubling algorithm doubles
    the number of Riccati steps, so ``k`` steps reach the ``2^k``-th iterate) until the
    relative change is below :data:`~uqh_empc.runtime.constants.RICCATI_RELATIVE_TOLERANCE`,
    then checked by one plain Riccati step. Returns :math:`L = P C^\top (C P C^\top + R)^{-1}`.

    Parameters
    ----------
    A : (n, n) array_like
    C : (p, n) array_like
    Q : (n, n) array_like
        Process-noise covariance per step (symmetric positive semidefinite).
    R : (p, p) array_like
        Measurement-noise covariance (symmetric positive definite).

    Returns
    -------
    L : (n, p) ndarray
        Gain of the update ``x <- x + L (y - C x)``.
    P : (n, n) ndarray
        Steady-state prior covariance.

    Raises
    ------
    ValueError
        If the recursion does not converge (an undetectable or unstable model).
    """
    A = np.asarray(A, dtype=np.float64)
    C = np.asarray(C, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    R = np.asarray(R, dtype=np.float64)
    n = A.shape[0]
    Ak, Gk, Hk = A.T.copy(), C.T @ np.linalg.solve(R, C), Q.copy()
    identity = np.eye(n)
    with np.errstate(over="ignore", invalid="ignore"):  # divergence is detected below
        result = _doubling(A, C, Q, R, Ak, Gk, Hk, identity)
    if result is None:
        raise ValueError("steady_state_kalman_gain: the Riccati recursion did not converge")
    return result


def _doubling(A, C, Q, R, Ak, Gk, Hk, identity) -> tuple[np.ndarray, np.ndarray] | None:
    """Structure-preserving doubling on the dual (control) form; ``(L, P)`` or None if it fails."""
    for _ in range(RICCATI_MAX_ITERATIONS):
        try:
            W = np.linalg.solve(identity + Gk @ Hk, identity)  # (I + G H)^-1
        except np.linalg.LinAlgError:
            return None
        H_next = Hk + Ak.T @ Hk @ W @ Ak
        G_next = Gk + Ak @ W @ Gk @ Ak.T
        Ak = Ak @ W @ Ak
        H_next, Gk = 0.5 * (H_next + H_next.T), 0.5 * (G_next + G_next.T)
        if not np.all(np.isfinite(H_next)):
            break
        change = float(np.max(np.abs(H_next - Hk)))
        Hk = H_next
        if change <= RICCATI_RELATIVE_TOLERANCE * float(np.max(np.abs(Hk))):
            P = Hk
            L = np.linalg.solve(C @ P @ C.T + R, C @ P).T
            step = A @ (P - L @ C @ P) @ A.T + Q
            if float(np.max(np.abs(step - P))) <= RICCATI_CHECK_TOLERANCE * float(np.max(np.abs(P))):
                return L, P
            break
    return None


class AttitudeFilter:
    """Steady-state attitude Kalman filter on ``[phi, phi_dot, theta, theta_dot, psi, psi_dot, d_phi, d_theta, d_psi]``.

    Parameters
    ----------
    models : sequence of ModeModel
        The attitude modes, ``models[j - 1]`` is mode ``j``.
    sigmas : AttitudeEstimatorConfig
        Process and measurement noise levels (section 5.7).
    startup : bool
        Run the Kalman covariance recursion from the first measurement until it reaches
        the steady state (see :meth:`initialize`); False: steady-state gains from the first
        tick (the initial error then decays only at the steady-state filter's rate).

    Attributes
    ----------
    gains : tuple of (9, 6) ndarray
        Steady-state gain per mode.
    """

    N_X = 6
    N_D = 3

    def __init__(self, models: Sequence[ModeModel], sigmas: AttitudeEstimatorConfig, startup: bool = True) -> None:
        self.startup = bool(startup)
        if not models:
            raise ValueError("models must list at least one attitude mode")
        n_x, n_d = self.N_X, self.N_D
        C = np.hstack([np.eye(n_x), np.zeros((n_x, n_d))])
        angle, rate = sigmas.process_angle**2, sigmas.process_rate**2
        Q = np.diag([angle, rate, angle, rate, angle, rate] + [sigmas.process_d**2] * n_d)
        m_a, m_r = sigmas.meas_angle**2, sigmas.meas_rate**2
        R = np.diag([m_a, m_r, m_a, m_r, sigmas.meas_psi**2, m_r])
        self._C, self._Q, self._R = C, Q, R
        self._P0 = np.diag(np.concatenate([np.diag(R), np.full(n_d, ATTITUDE_INITIAL_SIGMA_D**2)]))
        self._A, self._B, gains, priors = [], [], [], []
        for k, model in enumerate(models):
            if model.loop != "attitude" or model.j != k + 1:
                raise ValueError(f"models[{k}] must be attitude mode {k + 1}; got {model.loop} mode {model.j}")
            A = np.block([[model.A_d, model.B_dist], [np.zeros((n_d, n_x)), np.eye(n_d)]])
            B = np.vstack([model.B_d, np.zeros((n_d, model.B_d.shape[1]))])
            L, P = steady_state_kalman_gain(A, C, Q, R)
            for array in (A, B, L, P):
                array.setflags(write=False)
            self._A.append(A)
            self._B.append(B)
            gains.append(L)
            priors.append(P)
        self.gains = tuple(gains)
        self.steady_covariances = tuple(priors)
        self._x = np.zeros(n_x + n_d)
        self._P: np.ndarray | None = None
        self._mode = 1
        self.initialized = False

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return len(self.gains)

    def constants(self) -> dict[str, np.ndarray | float | bool]:
        """The filter's constant data, as the C controller tick takes it (``uqh_empc_tick_data``).

        Returns
        -------
        dict
            ``a`` (n_modes, 9, 9), ``b`` (n_modes, 9, 3), ``gain`` (n_modes, 9, 6), ``steady``
            (n_modes, 9, 9), the diagonals ``q`` (9,), ``r`` (6,), ``p0`` (9,), ``startup`` (bool)
            and ``startup_tol`` (float).
        """
        return {
            "a": np.array(self._A), "b": np.array(self._B), "gain": np.array(self.gains),
            "steady": np.array(self.steady_covariances), "q": np.diag(self._Q).copy(), "r": np.diag(self._R).copy(),
            "p0": np.diag(self._P0).copy(), "startup": self.startup, "startup_tol": ATTITUDE_STARTUP_TOLERANCE,
        }  # fmt: skip

    @property
    def state(self) -> np.ndarray:
        """Current estimate ``(9,)`` (a copy): the 6 attitude states then the 3 disturbances."""
        return self._x.copy()

    @property
    def steady(self) -> bool:
        """Whether the start-up transient is over (the steady-state gains are in use)."""
        return self._P is None

    def initialize(self, y) -> None:
        """Start at the first measurement ``y`` ``(6,)`` with ``d = 0`` (section 7).

        The covariance starts at ``diag(R, sigma_d0^2 I)`` (the first measurement's noise and
        :data:`~uqh_empc.runtime.constants.ATTITUDE_INITIAL_SIGMA_D`) and is propagated with
        the active mode's model until it reaches that mode's steady state (relative
        :data:`~uqh_empc.runtime.constants.ATTITUDE_STARTUP_TOLERANCE`); from then on the
        steady-state gains are used.
        """
        self._x[: self.N_X] = y
        self._x[PSI_INDEX] = wrap_angle(float(self._x[PSI_INDEX]))
        self._x[self.N_X :] = 0.0
        self._P = self._P0.copy() if self.startup else None
        self.initialized = True

    def measurement_update(self, y) -> None:
        """Correct with ``y = [phi, phi_dot, theta, theta_dot, psi, psi_dot]`` ``(6,)`` (yaw innovation wrapped).

        In steady state this uses the gain of the mode of the last time update (the model the
        prior was predicted with).
        """
        innovation = np.asarray(y, dtype=np.float64) - self._x[: self.N_X]
        innovation[PSI_INDEX] = wrap_angle(float(innovation[PSI_INDEX]))
        if self._P is None:
            L = self.gains[self._mode - 1]
        else:
            C = self._C
            L = np.linalg.solve(C @ self._P @ C.T + self._R, C @ self._P).T
            self._P = self._P - L @ C @ self._P
        self._x += L @ innovation
        self._x[PSI_INDEX] = wrap_angle(float(self._x[PSI_INDEX]))

    def time_update(self, j: int, u) -> None:
        """Predict one step with mode ``j``'s model and the realised ``u = [U2, U3, U4]`` ``(3,)``."""
        A = self._A[j - 1]
        self._x = A @ self._x + self._B[j - 1] @ np.asarray(u, dtype=np.float64)
        self._x[PSI_INDEX] = wrap_angle(float(self._x[PSI_INDEX]))
        self._mode = j
        if self._P is not None:
            P = A @ self._P @ A.T + self._Q
            self._P = 0.5 * (P + P.T)
            steady = self.steady_covariances[j - 1]
            if np.max(np.abs(self._P - steady)) <= ATTITUDE_STARTUP_TOLERANCE * np.max(np.abs(steady)):
                self._P = None


class AltitudeFilter:
    r"""Time-varying altitude Kalman filter on ``[z, z_dot, d_z]`` (the paper's "EKF").

    .. math::

        x^+ = \begin{bmatrix} 1 & T_s & T_s^2/2 \\ 0 & 1 & T_s \\ 0 & 0 & 1 \end{bmatrix} x
        + \begin{bmatrix} T_s^2/2 \\ T_s \\ 0 \end{bmatrix} (\hat c U_1/m - g)

    Parameters
    ----------
    params : QuadrotorParams
    Ts : float
        Sample time (s).
    sigmas : AltitudeEstimatorConfig
    """

    def __init__(self, params: QuadrotorParams, Ts: float, sigmas: AltitudeEstimatorConfig) -> None:
        self._params = params
        h = float(Ts)
        A = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
        B = np.array([0.5 * h * h, h, 0.0])
        for array in (A, B):
            array.setflags(write=False)
        self._A, self._B = A, B
        self._Q = np.diag([sigmas.process_z**2, sigmas.process_w**2, sigmas.process_d**2])
        self._r_accel = sigmas.meas_accel**2
        self._r_sonar = sigmas.meas_sonar**2
        self._x = np.zeros(3)
        self._P = np.eye(3)
        self.initialized = False

    @property
    def state(self) -> np.ndarray:
        """Current estimate ``[z, z_dot, d_z]`` ``(3,)`` (a copy)."""
        return self._x.copy()

    @property
    def covariance(self) -> np.ndarray:
        """Current covariance ``(3, 3)`` (a copy)."""
        return self._P.copy()

    def initial_covariance(self, sonar: bool) -> np.ndarray:
        """The start-up covariance's diagonal ``(3,)``, with a first sonar sample or without."""
        sigma_z = self._r_sonar**0.5 if sonar else ALTITUDE_INITIAL_SIGMA_Z_NO_SONAR
        return np.array([sigma_z**2, ALTITUDE_INITIAL_SIGMA_W**2, ALTITUDE_INITIAL_SIGMA_D**2])

    def initialize(self, z: float | None) -> None:
        """Start at rest with ``d_z = 0`` and altitude ``z`` (m; None: no sonar sample yet)."""
        self._x = np.array([0.0 if z is None else float(z), 0.0, 0.0])
        self._P = np.diag(self.initial_covariance(z is not None))
        self.initialized = True

    def constants(self) -> dict[str, np.ndarray | float]:
        """The filter's constant data, as the C controller tick takes it (``uqh_empc_tick_data``).

        Returns
        -------
        dict
            ``a`` (3, 3), ``b`` (3,), the diagonal ``q`` (3,), ``r_accel``, ``r_sonar``, and the
            start-up covariances' diagonals ``p0_sonar``, ``p0_no_sonar`` (3,).
        """
        return {
            "a": self._A.copy(), "b": self._B.copy(), "q": np.diag(self._Q).copy(), "r_accel": self._r_accel,
            "r_sonar": self._r_sonar, "p0_sonar": self.initial_covariance(True),
            "p0_no_sonar": self.initial_covariance(False),
        }  # fmt: skip

    def _scalar_update(self, H: np.ndarray, residual: float, r: float) -> None:
        PH = self._P @ H
        K = PH / (float(H @ PH) + r)
        self._x = self._x + K * residual
        self._P = self._P - np.outer(K, PH)
        self._P = 0.5 * (self._P + self._P.T)

    def update_accel(self, z_accel: float, c_hat: float, U1: float) -> None:
        """Correct with the vertical acceleration (m/s^2) under the thrust ``U1`` that produced it."""
        known = c_hat * U1 / self._params.m - self._params.g
        self._scalar_update(np.array([0.0, 0.0, 1.0]), z_accel - known - self._x[2], self._r_accel)

    def update_sonar(self, slant_range: float, c_hat: float) -> None:
        """Correct with a sonar slant range (m), de-tilted to ``z = r c_hat``."""
        self._scalar_update(np.array([1.0, 0.0, 0.0]), slant_range * c_hat - self._x[0], self._r_sonar)

    def time_update(self, c_hat: float, U1: float) -> None:
        """Predict one step with the realised thrust ``U1`` (N) and the tilt factor ``c_hat``."""
        accel = c_hat * U1 / self._params.m - self._params.g
        self._x = self._A @ self._x + self._B * accel
        self._P = self._A @ self._P @ self._A.T + self._Q


def integrate_error(iota: float, z_e: float, w_e: float, Ts: float, clamp: float) -> float:
    r"""One step of the integral state, clamped (anti-windup, section 3).

    .. math::

        \iota^+ = \mathrm{clip}(\iota + T_s\tilde z + T_s^2/2\,\tilde w,\ -c,\ c)

    Parameters
    ----------
    iota : float
        Current integral of the altitude error (m s).
    z_e, w_e : float
        Estimated altitude error (m) and vertical speed error (m/s).
    Ts : float
        Sample time (s).
    clamp : float
        Anti-windup bound (m s), > 0.

    Returns
    -------
    float
    """
    value = iota + Ts * z_e + 0.5 * Ts * Ts * w_e
    return min(max(value, -clamp), clamp)
