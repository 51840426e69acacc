"""The sensors of section 6.2: XSens AHRS angles and gyros, vertical accelerometer, sonar via the AVR.

============  ======  ==================================================================
signal        rate    model
============  ======  ==================================================================
phi, theta    100 Hz  truth + N(0, 0.0087^2), 0.05 deg quantisation
psi           100 Hz  truth + N(0, 0.0175^2), wrapped to (-pi, pi]
gyros         100 Hz  truth + N(0, 0.0055^2)
accel (z)     100 Hz  z_ddot + N(0, 0.05^2)
sonar         20 Hz   z / (cos phi cos theta) + N(0, 0.01^2), 1 cm quantisation, valid 0.2-6 m
============  ======  ==================================================================

The sonar is sampled every 5th tick and held between samples (:attr:`Sensors.sonar_held`);
the controller receives ``sonar=None`` on ticks without a new valid sample. ``noise=False``
keeps the quantisation; ``quantize_angles=False`` turns the AHRS quantisation off. The optional
AHRS bias is a Gauss-Markov process on the three angles (sigma 1 deg, tau 30 s), off by default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from uqh_empc.runtime import Measurement
from uqh_empc.runtime.estimator import wrap_angle
from uqh_empc.sim import constants as K

__all__ = ["SensorSettings", "Sensors", "quantize"]


def quantize(value: float, quantum: float) -> float:
    """``value`` rounded to the nearest multiple of ``quantum`` (> 0)."""
    return quantum * round(value / quantum)


@dataclass(frozen=True)
class SensorSettings:
    """Noise levels, quantisation, rates and ranges of the sensors (SI units).

    Attributes
    ----------
    sigma_angle, sigma_psi, sigma_gyro, sigma_accel, sigma_sonar : float
        White-noise standard deviations (>= 0).
    angle_quantum, sonar_quantum : float
        Quantisation steps (> 0).
    sonar_range : (float, float)
        Valid slant range (m).
    sonar_every : int
        Sonar sample every ``sonar_every`` ticks.
    noise : bool
        False: no noise at all (quantisation kept).
    quantize_angles : bool
        Quantise roll and pitch (False: only the sonar is quantised; scenario S0, see
        ``docs/decisions.md``).
    ahrs_bias : bool
        Add the Gauss-Markov AHRS angle bias.
    bias_sigma, bias_tau : float
        Its stationary std (rad) and time constant (s).
    """

    sigma_angle: float = K.SIGMA_ANGLE
    sigma_psi: float = K.SIGMA_PSI
    sigma_gyro: float = K.SIGMA_GYRO
    sigma_accel: float = K.SIGMA_ACCEL
    sigma_sonar: float = K.SIGMA_SONAR
    angle_quantum: float = K.ANGLE_QUANTUM
    sonar_quantum: float = K.SONAR_QUANTUM
    sonar_range: tuple[float, float] = K.SONAR_RANGE
    sonar_every: int = K.SONAR_EVERY
    noise: bool = True
    quantize_angles: bool = True
    ahrs_bias: bool = False
    bias_sigma: float = K.AHRS_BIAS_SIGMA
    bias_tau: float = K.AHRS_BIAS_TAU

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("noise", "quantize_angles", "ahrs_bias"):
                if not isinstance(value, bool):
                    raise TypeError(f"SensorSettings.{f.name} must be a bool")
            elif f.name == "sonar_every":
                if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                    raise ValueError(f"SensorSettings.sonar_every must be a positive integer; got {value!r}")
            elif f.name == "sonar_range":
                lo, hi = (float(v) for v in value)
                if not (0.0 <= lo < hi):
                    raise ValueError(f"SensorSettings.sonar_range must be 0 <= lo < hi; got {value!r}")
                object.__setattr__(self, f.name, (lo, hi))
            else:
                value = float(value)
                strict = f.name.endswith("quantum") or f.name == "bias_tau"
                if not math.isfinite(value) or value < 0.0 or (strict and value == 0.0):
                    bound = "> 0" if strict else ">= 0"
                    raise ValueError(f"SensorSettings.{f.name} must be finite and {bound}; got {value!r}")
                object.__setattr__(self, f.name, value)


class Sensors:
    """Turns the true state into a :class:`~uqh_empc.runtime.Measurement` each tick (seeded).

    Parameters
    ----------
    settings : SensorSettings
    Ts : float
        Control tick (s).
    rng : numpy.random.Generator
    """

    def __init__(self, settings: SensorSettings, Ts: float, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
        self.settings = settings
        self.Ts = float(Ts)
        self._rng = rng
        self._tick = 0
        self.sonar_held: float | None = None
        s = settings
        self._bias = np.zeros(3)
        if s.ahrs_bias:
            self._bias = s.bias_sigma * rng.standard_normal(3)
        self._bias_a = math.exp(-self.Ts / s.bias_tau)

    def measure(self, state, gyro_rates, z_accel: float) -> Measurement:
        """One tick of measurements.

        Parameters
        ----------
        state : (12,) array_like
            True state (seed order).
        gyro_rates : (3,) array_like
            True rates seen by the gyro (Euler rates for the seed model, body rates for the rigid body).
        z_accel : float
            True vertical acceleration (m/s^2, z up).

        Returns
        -------
        Measurement
        """
        s = self.settings
        n = self._rng.standard_normal(8) if s.noise else np.zeros(8)
        phi, theta, psi, z = float(state[0]), float(state[2]), float(state[4]), float(state[6])
        bias = self._bias
        phi_m = phi + bias[0] + s.sigma_angle * n[0]
        theta_m = theta + bias[1] + s.sigma_angle * n[1]
        if s.quantize_angles:
            phi_m, theta_m = quantize(phi_m, s.angle_quantum), quantize(theta_m, s.angle_quantum)
        psi_m = wrap_angle(psi + bias[2] + s.sigma_psi * n[2])
        rates = [float(r) + s.sigma_gyro * n[3 + i] for i, r in enumerate(gyro_rates)]
        accel = float(z_accel) + s.sigma_accel * n[6]
        sonar = None
        if self._tick % s.sonar_every == 0:
            tilt = math.cos(phi) * math.cos(theta)
            reading = quantize(z / tilt + s.sigma_sonar * n[7], s.sonar_quantum) if tilt > 0.0 else math.inf
            lo, hi = s.sonar_range
            if lo <= reading <= hi:
                sonar = reading
                self.sonar_held = reading
        if s.ahrs_bias:
            step = s.bias_sigma * math.sqrt(1.0 - self._bias_a**2)
            self._bias = self._bias_a * self._bias + step * self._rng.standard_normal(3)
        self._tick += 1
        return Measurement(
            phi=phi_m,
            theta=theta_m,
            psi=psi_m,
            phi_dot=rates[0],
            theta_dot=rates[1],
            psi_dot=rates[2],
            z_accel=accel,
            sonar=sonar,
        )
