r"""The simulated vehicle: the 12-state nonlinear model of :mod:`uqh_empc.model`, RK4 at 1 kHz.

Each control tick (``Ts``) the commanded ``U`` goes through the mixer (per-motor saturation,
section 1.3), and the realised ``U`` and ``Omega_r`` are held over the tick (ZOH), integrated
with ``substeps`` RK4 steps; the disturbance ``W`` is held too (the wind is sampled at 100 Hz).

Options (robustness runs only, no acceptance criterion depends on them):

- ``motor_lag``: first-order rotor dynamics :math:`\dot\Omega_i = (\Omega_{i,cmd} - \Omega_i)/\tau_m`;
  the thrust and torques then follow the lagged speeds inside the tick.
- ``rigid_body`` (D-2): body rates ``p, q, r`` with the Euler kinematics
  :math:`\dot\phi = p + (q\sin\phi + r\cos\phi)\tan\theta`, :math:`\dot\theta = q\cos\phi - r\sin\phi`,
  :math:`\dot\psi = (q\sin\phi + r\cos\phi)/\cos\theta` and the eq. 6 moment equations written in
  body rates. :attr:`Plant.state` still reports Euler rates; :attr:`Plant.gyro_rates` are the body rates.

The right-hand side is written with scalar ``math`` (the plant is called 40 times per tick);
a test checks it against :func:`uqh_empc.model.dynamics`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uqh_empc.mixer import MixerResult, mix
from uqh_empc.params import QuadrotorParams
from uqh_empc.sim import constants as K

__all__ = ["PlantSettings", "Plant"]


@dataclass(frozen=True)
class PlantSettings:
    """Integration and fidelity options of the plant.

    Attributes
    ----------
    substeps : int
        RK4 steps per control tick (10: 1 kHz at Ts = 0.01 s).
    motor_lag : float or None
        Rotor time constant ``tau_m`` (s); None: no lag (the default).
    rigid_body : bool
        Use body rates and the proper Euler kinematics (D-2); False: the seed's model.
    """

    substeps: int = K.PLANT_SUBSTEPS
    motor_lag: float | None = None
    rigid_body: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) or self.substeps < 1:
            raise ValueError(f"substeps must be a positive integer; got {self.substeps!r}")
        if self.motor_lag is not None:
            lag = float(self.motor_lag)
            if not (math.isfinite(lag) and lag > 0.0):
                raise ValueError(f"motor_lag must be None or finite and > 0; got {self.motor_lag!r}")
            object.__setattr__(self, "motor_lag", lag)
        if not isinstance(self.rigid_body, bool):
            raise TypeError("rigid_body must be a bool")


class Plant:
    """The simulated quadrotor.

    Parameters
    ----------
    params : QuadrotorParams
    x0 : (12,) array_like
        Initial state in the seed's order (Euler rates; converted to body rates in the
        rigid-body mode).
    Ts : float
        Control tick (s).
    settings : PlantSettings, optional
    U0 : (4,) array_like, optional
        Input acting before the first tick (default: hover ``[m g, 0, 0, 0]``).
    """

    def __init__(self, params: QuadrotorParams, x0, Ts: float = 0.01, settings: PlantSettings | None = None, U0=None):
        self.params = params
        self.settings = PlantSettings() if settings is None else settings
        Ts = float(Ts)
        if not (math.isfinite(Ts) and Ts > 0.0):
            raise ValueError(f"Ts must be finite and > 0; got {Ts!r}")
        self.Ts = Ts
        x0 = np.array(x0, dtype=np.float64)
        if x0.shape != (12,) or not np.all(np.isfinite(x0)):
            raise ValueError(f"x0 must be 12 finite numbers; got shape {x0.shape}")
        s = [float(v) for v in x0]
        if self.settings.rigid_body:
            s[1], s[3], s[5] = _body_from_euler_rates(s[0], s[2], s[1], s[3], s[5])
        self._s = s
        self._mixed = mix([params.hover_thrust, 0.0, 0.0, 0.0] if U0 is None else U0, params)
        self._omega = [float(w) for w in self._mixed.omega]  # lagged rotor speeds (motor_lag only)
        self._W = (0.0,) * 6

    # ------------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """``(12,)`` state in the seed's order, with Euler-angle rates."""
        s = list(self._s)
        if self.settings.rigid_body:
            s[1], s[3], s[5] = _euler_from_body_rates(s[0], s[2], s[1], s[3], s[5])
        return np.array(s)

    @property
    def gyro_rates(self) -> np.ndarray:
        """What a body-fixed gyro measures ``(3,)``: body rates (rigid body) or the Euler rates (seed model)."""
        return np.array([self._s[1], self._s[3], self._s[5]])

    @property
    def mixed(self) -> MixerResult:
        """The mixer result of the input acting now."""
        return self._mixed

    @property
    def U(self) -> np.ndarray:
        """The realised input ``[U1, U2, U3, U4]`` acting now (commanded speeds, before any motor lag)."""
        return np.array(self._mixed.U)

    def derivative(self, W=None) -> np.ndarray:
        """``dx/dt`` ``(12,)`` (Euler-rate form) at the current state, input, and ``W`` (default: the held one)."""
        W = self._W if W is None else tuple(float(w) for w in W)
        U, omega_r = self._inputs(self._omega)
        ds = self._rhs(self._s, U, omega_r, W)
        if self.settings.rigid_body:
            e = _euler_from_body_rates(self._s[0], self._s[2], self._s[1], self._s[3], self._s[5])
            ds = list(ds)
            ds[1], ds[3], ds[5] = _euler_rate_derivative(self._s, ds, e)
        return np.array(ds[:12])

    # ------------------------------------------------------------------------------------
    def step(self, U_cmd, W=None) -> MixerResult:
        """Advance one tick with the command ``U_cmd`` ``(4,)`` (mixed and saturated) and ``W`` ``(6,)``.

        Returns
        -------
        MixerResult
            The realised input of this tick.
        """
        self._mixed = mix(U_cmd, self.params)
        self._W = (0.0,) * 6 if W is None else tuple(float(w) for w in W)
        n = self.settings.substeps
        h = self.Ts / n
        if self.settings.motor_lag is None:
            U, omega_r = (tuple(float(u) for u in self._mixed.U), self._mixed.omega_r)
            f = lambda s: self._rhs(s, U, omega_r, self._W)  # noqa: E731
            y = self._s
        else:
            target = [float(w) for w in self._mixed.omega]
            tau = self.settings.motor_lag

            def f(y):
                omega = y[12:]
                U, omega_r = self._inputs(omega)
                return self._rhs(y, U, omega_r, self._W) + [(t - w) / tau for t, w in zip(target, omega)]

            y = self._s + self._omega
        for _ in range(n):
            y = _rk4(f, y, h)
        self._s = list(y[:12])
        if self.settings.motor_lag is not None:
            self._omega = list(y[12:])
        return self._mixed

    # ------------------------------------------------------------------------------------
    def _inputs(self, omega) -> tuple[tuple[float, float, float, float], float]:
        if self.settings.motor_lag is None:
            return tuple(float(u) for u in self._mixed.U), self._mixed.omega_r
        b, d = self.params.b, self.params.d
        w1, w2, w3, w4 = (w * w for w in omega)
        U = (b * (w1 + w2 + w3 + w4), b * (w4 - w2), b * (w1 - w3), d * (-w1 + w2 - w3 + w4))
        return U, -omega[0] + omega[1] - omega[2] + omega[3]

    def _rhs(self, s, U, omega_r, W) -> list[float]:
        p = self.params
        phi, r1, theta, r2, psi, r3 = s[0], s[1], s[2], s[3], s[4], s[5]
        U1, U2, U3, U4 = U
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cp, sp = math.cos(psi), math.sin(psi)
        if self.settings.rigid_body:
            angle_rates = _euler_from_body_rates(phi, theta, r1, r2, r3)
        else:
            angle_rates = (r1, r2, r3)
        # eq. 6 (in Euler rates for the seed model, in body rates for the rigid body)
        acc1 = p.a1 * r2 * r3 + p.a2 * r2 * omega_r + p.b1 * U2 + W[0]
        acc2 = p.a3 * r1 * r3 - p.a4 * r1 * omega_r + p.b2 * U3 + W[1]
        acc3 = p.a5 * r1 * r2 + p.b3 * U4 + W[2]
        thrust = U1 / p.m
        return [
            angle_rates[0],
            acc1,
            angle_rates[1],
            acc2,
            angle_rates[2],
            acc3,
            s[7],
            cf * ct * thrust - p.g + W[3],
            s[9],
            (cf * st * cp + sf * sp) * thrust + W[4],
            s[11],
            (cf * st * sp - sf * cp) * thrust + W[5],
        ]


def _rk4(f, y: list[float], h: float) -> list[float]:
    k1 = f(y)
    k2 = f([a + 0.5 * h * b for a, b in zip(y, k1)])
    k3 = f([a + 0.5 * h * b for a, b in zip(y, k2)])
    k4 = f([a + h * b for a, b in zip(y, k3)])
    return [a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4)]


def _euler_from_body_rates(phi: float, theta: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    sf, cf, ct = math.sin(phi), math.cos(phi), math.cos(theta)
    tt = math.tan(theta)
    return p + (q * sf + r * cf) * tt, q * cf - r * sf, (q * sf + r * cf) / ct


def _body_from_euler_rates(phi: float, theta: float, phi_d: float, theta_d: float, psi_d: float):
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return phi_d - st * psi_d, cf * theta_d + sf * ct * psi_d, -sf * theta_d + cf * ct * psi_d


def _euler_rate_derivative(s, ds, euler_rates) -> tuple[float, float, float]:
    """Time derivative of the Euler rates from the body-rate derivative (rigid body), by the chain rule."""
    phi, theta = s[0], s[2]
    q, r = s[3], s[5]
    dp, dq, dr = ds[1], ds[3], ds[5]
    dphi, dtheta = euler_rates[0], euler_rates[1]
    sf, cf, ct, tt = math.sin(phi), math.cos(phi), math.cos(theta), math.tan(theta)
    sec2 = 1.0 / (ct * ct)
    a = q * sf + r * cf
    da = dq * sf + dr * cf + (q * cf - r * sf) * dphi
    ddphi = dp + da * tt + a * sec2 * dtheta
    ddtheta = dq * cf - dr * sf - (q * sf + r * cf) * dphi
    ddpsi = da / ct + a * tt / ct * dtheta
    return ddphi, ddtheta, ddpsi
