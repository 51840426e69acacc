r"""Wind: the 1-cos gust onset to the mean jet, Dryden turbulence, and the lumped aero coupling into W.

Section 6.1 of ``physics-and-mpc.md``. The wind (earth frame, z up) is

.. math::

    v(t) = r(t)\,(\bar v + v_{turb}(t)),\qquad
    r(t) = \tfrac12\left(1 - \cos\frac{\pi (t - t_{on})}{T_r}\right) \text{ on } [t_{on}, t_{on} + T_r],

0 before and 1 after. The turbulence is the MIL-F-8785C low-altitude Dryden model
(``h`` clamped to 10 ft, ``W20 = |v_bar|``, frozen-turbulence speed ``V = max(|v_bar|, 1)``),
exactly discretised and scaled to its stationary standard deviations; ``u`` runs along the
horizontal mean wind, ``v`` across it, ``w`` up:

.. math::

    H_u(s) = \frac{\sigma_u\sqrt{2L_u/\pi V}}{1 + (L_u/V)s},\qquad
    H_{v,w}(s) = \sigma\sqrt{\frac{L}{\pi V}}\,\frac{1 + \sqrt3 (L/V)s}{(1 + (L/V)s)^2}.

The aero coupling (lumped, calibrated): :math:`F = \tfrac12\rho\,C_dA \odot |v_{rel}| \odot v_{rel}`
(earth frame, component-wise), :math:`\tau = r_{cp} \times (R^\top F)`,
:math:`W_{1..3} = \tau / I`, :math:`W_{4..6} = F/m` (ordered ``[W_phi, W_theta, W_psi, W_z,
W_x, W_y]`` as in :mod:`uqh_empc.model`). D-24: ``v_rel = v_wind`` by default (rig-fixed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uqh_empc.params import QuadrotorParams
from uqh_empc.sim import constants as K

__all__ = [
    "DrydenParameters",
    "dryden_low_altitude",
    "DrydenTurbulence",
    "WindSettings",
    "AeroSettings",
    "onset_ramp",
    "wind_series",
    "aero_disturbance",
]


def _vector3(name: str, value) -> tuple[float, float, float]:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be 3 finite numbers; got {value!r}")
    return tuple(float(v) for v in array)


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number; got {type(value).__name__}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0; got {value!r}")
    return value


@dataclass(frozen=True)
class DrydenParameters:
    """Dryden turbulence intensities and scale lengths.

    Attributes
    ----------
    sigma : (float, float, float)
        ``(sigma_u, sigma_v, sigma_w)`` (m/s).
    length : (float, float, float)
        ``(L_u, L_v, L_w)`` (m).
    speed : float
        Frozen-turbulence advection speed ``V`` (m/s).
    """

    sigma: tuple[float, float, float]
    length: tuple[float, float, float]
    speed: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", _vector3("sigma", self.sigma))
        object.__setattr__(self, "length", _vector3("length", self.length))
        if min(self.sigma) < 0.0 or min(self.length) <= 0.0:
            raise ValueError("DrydenParameters: sigma must be >= 0 and length > 0")
        object.__setattr__(self, "speed", _positive("speed", self.speed))


def dryden_low_altitude(mean_wind, altitude: float = K.FLIGHT_ALTITUDE) -> DrydenParameters:
    """MIL-F-8785C low-altitude Dryden parameters for a mean wind ``mean_wind`` (3,) m/s at ``altitude`` m.

    ``h`` is clamped to 10 ft; ``W20 = |mean_wind|``; ``sigma_w = 0.1 W20``,
    ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4``,
    ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2``, ``L_w = h`` (h in ft).
    """
    w20 = float(np.linalg.norm(_vector3("mean_wind", mean_wind)))
    h_ft = max(_positive("altitude", altitude) / K.FEET, K.DRYDEN_MIN_ALTITUDE_FT)
    base = 0.177 + 0.000823 * h_ft
    sigma_w = K.DRYDEN_SIGMA_W_FACTOR * w20
    sigma_uv = sigma_w / base**0.4
    L_uv = h_ft / base**1.2 * K.FEET
    L_w = h_ft * K.FEET
    return DrydenParameters(
        sigma=(sigma_uv, sigma_uv, sigma_w), length=(L_uv, L_uv, L_w), speed=max(w20, K.DRYDEN_MIN_SPEED)
    )


def _second_order(T: float, Ts: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Exact discretisation of ``(1 + sqrt3 T s) / (1 + T s)^2`` driven by unit white noise.

    Returns ``A_d`` (2, 2), the Cholesky factor of the per-step noise covariance (2, 2),
    the output row ``C`` (2,) and the stationary state covariance (2, 2).
    """
    from scipy.linalg import expm, solve_discrete_lyapunov

    A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
    B = np.array([[0.0], [1.0]])
    C = np.array([1.0, math.sqrt(3.0) * T]) / T**2
    M = np.zeros((4, 4))  # Van Loan
    M[:2, :2] = -A
    M[:2, 2:] = B @ B.T
    M[2:, 2:] = A.T
    E = expm(M * Ts)
    A_d = E[2:, 2:].T
    Q_d = A_d @ E[:2, 2:]
    Q_d = 0.5 * (Q_d + Q_d.T)
    return A_d, np.linalg.cholesky(Q_d), C, solve_discrete_lyapunov(A_d, Q_d)


class DrydenTurbulence:
    """Dryden turbulence ``(u, v, w)``, exactly discretised at ``Ts``, stationary from the first sample.

    Parameters
    ----------
    parameters : DrydenParameters
    Ts : float
        Sample time (s).
    rng : numpy.random.Generator
    """

    def __init__(self, parameters: DrydenParameters, Ts: float, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        self.parameters = parameters
        self.Ts = _positive("Ts", Ts)
        self._rng = rng
        V = parameters.speed
        sigma_u, sigma_v, sigma_w = parameters.sigma
        L_u, L_v, L_w = parameters.length
        self._a = math.exp(-V * self.Ts / L_u)
        self._b = sigma_u * math.sqrt(1.0 - self._a**2)
        self._second = []
        for sigma, L in ((sigma_v, L_v), (sigma_w, L_w)):
            A_d, chol, C, Sigma = _second_order(L / V, self.Ts)
            scale = sigma / math.sqrt(float(C @ Sigma @ C)) if sigma > 0.0 else 0.0
            self._second.append((A_d, chol, C * scale, np.linalg.cholesky(Sigma)))
        self._x_u = sigma_u * float(rng.standard_normal())
        self._x_vw = [L_chol @ rng.standard_normal(2) for (_, _, _, L_chol) in self._second]

    def sample(self, n: int) -> np.ndarray:
        """The next ``n`` samples ``(n, 3)`` of ``(u, v, w)`` (m/s); the first is the current state."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n must be a non-negative integer; got {n!r}")
        noise = self._rng.standard_normal((n, 5)).tolist()
        out = np.empty((n, 3))
        x_u = self._x_u
        a, b = self._a, self._b
        (A_v, L_v, C_v, _), (A_w, L_w, C_w, _) = self._second
        # scalar recursions (2x2 numpy products cost more than the arithmetic)
        (va, vb), (vc, vd) = A_v.tolist()
        (vl, _), (vm, vn) = L_v.tolist()  # lower-triangular Cholesky factors
        (wa, wb), (wc, wd) = A_w.tolist()
        (wl, _), (wm, wn) = L_w.tolist()
        cv0, cv1 = float(C_v[0]), float(C_v[1])
        cw0, cw1 = float(C_w[0]), float(C_w[1])
        v0, v1 = (float(v) for v in self._x_vw[0])
        w0, w1 = (float(v) for v in self._x_vw[1])
        rows = []
        append = rows.append
        for e0, e1, e2, e3, e4 in noise:
            append((x_u, cv0 * v0 + cv1 * v1, cw0 * w0 + cw1 * w1))
            x_u = a * x_u + b * e0
            v0, v1 = va * v0 + vb * v1 + vl * e1, vc * v0 + vd * v1 + vm * e1 + vn * e2
            w0, w1 = wa * w0 + wb * w1 + wl * e3, wc * w0 + wd * w1 + wm * e3 + wn * e4
        if rows:
            out[:] = rows
        self._x_u, self._x_vw = x_u, [np.array([v0, v1]), np.array([w0, w1])]
        return out


@dataclass(frozen=True)
class WindSettings:
    """The gust of section 6.1.

    Attributes
    ----------
    mean : (3,) float
        Earth-frame mean jet (m/s, z up); all zeros for no wind.
    onset : float
        Start of the 1-cos ramp ``t_on`` (s).
    ramp : float
        Ramp duration (s), > 0.
    turbulence : bool
        Add Dryden turbulence (ramped with the jet).
    altitude : float
        Altitude of the Dryden model (m).
    """

    mean: tuple[float, float, float] = K.MEAN_JET
    onset: float = K.GUST_ONSET
    ramp: float = K.GUST_RAMP
    turbulence: bool = True
    altitude: float = K.FLIGHT_ALTITUDE

    def __post_init__(self) -> None:
        object.__setattr__(self, "mean", _vector3("mean", self.mean))
        onset = float(self.onset)
        if not math.isfinite(onset) or onset < 0.0:
            raise ValueError(f"onset must be finite and >= 0; got {self.onset!r}")
        object.__setattr__(self, "onset", onset)
        object.__setattr__(self, "ramp", _positive("ramp", self.ramp))
        if not isinstance(self.turbulence, bool):
            raise TypeError("turbulence must be a bool")
        object.__setattr__(self, "altitude", _positive("altitude", self.altitude))


def onset_ramp(t, onset: float = K.GUST_ONSET, ramp: float = K.GUST_RAMP) -> np.ndarray:
    """The 1-cos ramp ``r(t)`` in [0, 1] (array over ``t``, s)."""
    s = np.clip((np.asarray(t, dtype=np.float64) - onset) / ramp, 0.0, 1.0)
    return 0.5 * (1.0 - np.cos(np.pi * s))


def _turbulence_axes(mean: tuple[float, float, float]) -> np.ndarray:
    """Rows: earth-frame unit vectors of the u (along the horizontal mean), v (across) and w (up) axes."""
    horizontal = math.hypot(mean[0], mean[1])
    ex, ey = (mean[0] / horizontal, mean[1] / horizontal) if horizontal > 0.0 else (1.0, 0.0)
    return np.array([[ex, ey, 0.0], [-ey, ex, 0.0], [0.0, 0.0, 1.0]])


def wind_series(settings: WindSettings, n: int, Ts: float, rng: np.random.Generator) -> np.ndarray:
    """Earth-frame wind velocity at ``t_k = k Ts``, ``k = 0..n-1``, shape ``(n, 3)`` (m/s).

    Parameters
    ----------
    settings : WindSettings
    n : int
        Number of samples.
    Ts : float
        Sample time (s).
    rng : numpy.random.Generator
        Drives the turbulence (unused without turbulence or mean wind).
    """
    t = np.arange(n) * Ts
    mean = np.asarray(settings.mean)
    total = np.broadcast_to(mean, (n, 3)).copy()
    if settings.turbulence and np.any(mean != 0.0):
        turbulence = DrydenTurbulence(dryden_low_altitude(mean, settings.altitude), Ts, rng).sample(n)
        total += turbulence @ _turbulence_axes(settings.mean)
    return onset_ramp(t, settings.onset, settings.ramp)[:, None] * total


@dataclass(frozen=True)
class AeroSettings:
    """The lumped aerodynamic coupling of section 6.1.

    Attributes
    ----------
    rho : float
        Air density (kg/m^3).
    drag_area : (3,) float
        ``CdA`` per earth axis (m^2).
    centre_of_pressure : (3,) float
        ``r_cp`` in the body frame (m).
    rig_fixed : bool
        D-24: ``v_rel = v_wind`` (the vehicle stays in the jet); False: ``v_wind - velocity``.
    """

    rho: float = K.AIR_DENSITY
    drag_area: tuple[float, float, float] = K.DRAG_AREA
    centre_of_pressure: tuple[float, float, float] = K.CENTRE_OF_PRESSURE
    rig_fixed: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "rho", _positive("rho", self.rho))
        object.__setattr__(self, "drag_area", _vector3("drag_area", self.drag_area))
        object.__setattr__(self, "centre_of_pressure", _vector3("centre_of_pressure", self.centre_of_pressure))
        if not isinstance(self.rig_fixed, bool):
            raise TypeError("rig_fixed must be a bool")


def aero_disturbance(v_wind, state, params: QuadrotorParams, aero: AeroSettings | None = None) -> np.ndarray:
    """Disturbance accelerations ``W = [W_phi, W_theta, W_psi, W_z, W_x, W_y]`` ``(6,)``.

    Parameters
    ----------
    v_wind : (3,) array_like
        Earth-frame wind velocity (m/s).
    state : (12,) array_like
        Plant state (seed order; the angles and, unless rig-fixed, the velocities are used).
    params : QuadrotorParams
    aero : AeroSettings, optional

    Returns
    -------
    (6,) ndarray
        rad/s^2 (rows 0-2) and m/s^2 (rows 3-5).
    """
    aero = AeroSettings() if aero is None else aero
    vx, vy, vz = (float(v) for v in v_wind)
    if not aero.rig_fixed:
        vx, vy, vz = vx - float(state[9]), vy - float(state[11]), vz - float(state[7])
    half_rho = 0.5 * aero.rho
    cx, cy, cz = aero.drag_area
    Fx, Fy, Fz = half_rho * cx * abs(vx) * vx, half_rho * cy * abs(vy) * vy, half_rho * cz * abs(vz) * vz
    phi, theta, psi = float(state[0]), float(state[2]), float(state[4])
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    # R = Rz(psi) Ry(theta) Rx(phi); body force = R' F
    R = (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )
    bx = R[0][0] * Fx + R[1][0] * Fy + R[2][0] * Fz
    by = R[0][1] * Fx + R[1][1] * Fy + R[2][1] * Fz
    bz = R[0][2] * Fx + R[1][2] * Fy + R[2][2] * Fz
    rx, ry, rz = aero.centre_of_pressure
    tau = (ry * bz - rz * by, rz * bx - rx * bz, rx * by - ry * bx)
    m = params.m
    return np.array([tau[0] / params.Ixx, tau[1] / params.Iyy, tau[2] / params.Izz, Fz / m, Fx / m, Fy / m])
