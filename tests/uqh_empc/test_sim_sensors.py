"""Sensors (section 6.2): noise levels, quantisation, sonar rate, de-tilt, validity range, hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uqh_empc.sim.sensors import SensorSettings, Sensors, quantize

TS = 0.01
N = 5000
SIGMA_TOL = 0.05  # relative, sample std over N samples
QUANTUM_TOL = 1e-12


def state(phi=0.0, theta=0.0, psi=0.0, z=1.0, rates=(0.0, 0.0, 0.0)):
    x = np.zeros(12)
    x[0], x[2], x[4], x[6] = phi, theta, psi, z
    x[1], x[3], x[5] = rates
    return x


def test_noise_levels(rng):
    sensors = Sensors(SensorSettings(), TS, rng)
    x = state(phi=0.1, theta=-0.05, psi=0.2, rates=(0.01, 0.02, 0.03))
    m = np.array([[s.phi, s.theta, s.psi, s.phi_dot, s.theta_dot, s.psi_dot, s.z_accel]
                  for s in (sensors.measure(x, x[[1, 3, 5]], 0.5) for _ in range(N))])  # fmt: skip
    truth = np.array([0.1, -0.05, 0.2, 0.01, 0.02, 0.03, 0.5])
    sigma = np.array([0.0087, 0.0087, 0.0175, 0.0055, 0.0055, 0.0055, 0.05])
    assert np.abs(m.mean(axis=0) - truth) == pytest.approx(np.zeros(7), abs=4 * float(sigma.max()) / math.sqrt(N))
    assert m.std(axis=0) / sigma == pytest.approx(np.ones(7), abs=SIGMA_TOL)


def test_angle_quantisation(rng):
    settings = SensorSettings(noise=False)
    sensors = Sensors(settings, TS, rng)
    quantum = math.radians(0.05)
    for phi in (0.0, 1e-4, 0.1234, -0.3):
        m = sensors.measure(state(phi=phi, theta=-phi, psi=phi), (0, 0, 0), 0.0)
        for value in (m.phi, m.theta):
            assert abs(value / quantum - round(value / quantum)) <= QUANTUM_TOL
            assert abs(value - math.copysign(abs(phi), value)) <= quantum / 2 + QUANTUM_TOL
        assert m.psi == pytest.approx(phi)  # yaw is not quantised
    unquantised = Sensors(SensorSettings(noise=False, quantize_angles=False), TS, rng)
    assert unquantised.measure(state(phi=1e-4), (0, 0, 0), 0.0).phi == 1e-4


def test_quantize():
    assert quantize(0.014, 0.01) == pytest.approx(0.01)
    assert quantize(-0.016, 0.01) == pytest.approx(-0.02)


def test_sonar_rate_detilt_and_hold(rng):
    sensors = Sensors(SensorSettings(noise=False), TS, rng)
    phi, theta = 0.3, 0.2
    samples = [sensors.measure(state(phi=phi, theta=theta, z=1.234), (0, 0, 0), 0.0).sonar for _ in range(20)]
    ticks = [k for k, s in enumerate(samples) if s is not None]
    assert ticks == [0, 5, 10, 15]  # 20 Hz
    slant = 1.234 / (math.cos(phi) * math.cos(theta))
    assert samples[0] == pytest.approx(round(slant / 0.01) * 0.01, abs=1e-12)  # 1 cm quantisation
    assert sensors.sonar_held == samples[0]


@pytest.mark.parametrize("z", [0.1, 6.5])
def test_sonar_validity_range(rng, z):
    sensors = Sensors(SensorSettings(noise=False), TS, rng)
    first = sensors.measure(state(z=1.0), (0, 0, 0), 0.0)
    assert first.sonar == pytest.approx(1.0)
    for _ in range(4):
        sensors.measure(state(z=z), (0, 0, 0), 0.0)
    out_of_range = sensors.measure(state(z=z), (0, 0, 0), 0.0)
    assert out_of_range.sonar is None
    assert sensors.sonar_held == pytest.approx(1.0)  # the last valid sample is held


def test_yaw_is_wrapped(rng):
    sensors = Sensors(SensorSettings(noise=False), TS, rng)
    assert sensors.measure(state(psi=3 * math.pi / 2), (0, 0, 0), 0.0).psi == pytest.approx(-math.pi / 2)


def test_seeded():
    def run(seed):
        sensors = Sensors(SensorSettings(), TS, np.random.default_rng(seed))
        return [sensors.measure(state(), (0, 0, 0), 0.0) for _ in range(10)]

    assert run(3) == run(3)
    assert run(3) != run(4)


def test_ahrs_bias_option(rng):
    sensors = Sensors(SensorSettings(noise=False, ahrs_bias=True, quantize_angles=False), TS, rng)
    values = np.array([sensors.measure(state(), (0, 0, 0), 0.0).phi for _ in range(200)])
    assert np.all(values != 0.0)
    assert np.max(np.abs(np.diff(values))) < 0.01  # a slow Gauss-Markov drift, not white noise


def test_settings_validation():
    with pytest.raises(ValueError, match="sonar_every must be a positive integer"):
        SensorSettings(sonar_every=0)
    with pytest.raises(ValueError, match="angle_quantum must be finite and > 0"):
        SensorSettings(angle_quantum=0.0)
    with pytest.raises(ValueError, match="sigma_gyro must be finite and >= 0"):
        SensorSettings(sigma_gyro=-1.0)
