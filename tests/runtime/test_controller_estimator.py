"""The Kalman filters of section 5.7 (numpy): steady-state gains, convergence, start-up, integral state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

import uqh_empc
from uqh_empc.config import AltitudeEstimatorConfig
from uqh_empc.online_source import OnlineLawSource
from uqh_empc.runtime import AltitudeFilter, AttitudeFilter, integrate_error, steady_state_kalman_gain, wrap_angle

SEED = 20240611
GAIN_TOL = 1e-9  # relative, doubling vs scipy's DARE solver
CONVERGED_TOL = 1e-6  # disturbance estimate vs the true constant disturbance (noise-free)


@pytest.fixture(scope="module")
def config():
    return uqh_empc.seed_config()


@pytest.fixture(scope="module")
def attitude_models(config):
    source = OnlineLawSource(config)
    return [source.mode_model("attitude", j) for j in range(1, config.attitude.n_modes + 1)]


def test_wrap_angle():
    assert wrap_angle(math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-7.0) == pytest.approx(-7.0 + 2 * math.pi)
    for a in np.linspace(-20, 20, 101):
        w = wrap_angle(float(a))
        assert -math.pi < w <= math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-12)


def test_steady_state_gain_matches_scipy(attitude_models, config):
    kf = AttitudeFilter(attitude_models, config.estimator.attitude)
    for j in (1, 6, 9):
        A = kf._A[j - 1]
        C, Q, R = kf._C, kf._Q, kf._R
        P = solve_discrete_are(A.T, C.T, Q, R)  # the filter DARE is the dual of the control one
        L = np.linalg.solve(C @ P @ C.T + R, C @ P).T
        assert np.max(np.abs(kf.steady_covariances[j - 1] - P)) <= GAIN_TOL * np.max(np.abs(P))
        assert np.max(np.abs(kf.gains[j - 1] - L)) <= GAIN_TOL * np.max(np.abs(L))


def test_gain_not_converging_raises():
    A = np.array([[2.0]])  # unstable and unobserved
    with pytest.raises(ValueError, match="did not converge"):
        steady_state_kalman_gain(A, np.zeros((1, 1)), np.eye(1), np.eye(1))


def test_gains_switch_with_the_mode(attitude_models, config):
    kf = AttitudeFilter(attitude_models, config.estimator.attitude)
    assert kf.n_modes == 9
    assert not np.allclose(kf.gains[0], kf.gains[5], rtol=0, atol=1e-12)


@pytest.mark.parametrize("startup", [True, False])
def test_attitude_filter_converges_to_a_constant_disturbance(attitude_models, config, startup):
    rng = np.random.default_rng(SEED)
    kf = AttitudeFilter(attitude_models, config.estimator.attitude, startup=startup)
    model = attitude_models[0]
    d = np.array([-0.062, 0.019, 0.01])
    x = np.array([0.05, 0.0, -0.02, 0.0, 0.3, 0.0])
    kf.initialize(x)
    K = np.zeros((3, 6))
    K[0, :2] = K[1, 2:4] = K[2, 4:6] = (2.0, 4.0)  # a stabilising feedback keeps the states bounded
    for _ in range(4000):
        kf.measurement_update(x)
        gains = np.array([model.B_d[1, 0], model.B_d[3, 1], model.B_d[5, 2]]) / config.Ts
        u = -K @ x - d / gains
        u = u + 0.01 * rng.standard_normal(3)
        kf.time_update(1, u)
        x = model.A_d @ x + model.B_d @ u + model.B_dist @ d
    kf.measurement_update(x)
    assert np.max(np.abs(kf.state[6:] - d)) <= CONVERGED_TOL
    assert np.max(np.abs(kf.state[:6] - x)) <= CONVERGED_TOL
    if startup:
        assert kf.steady


def test_startup_reaches_the_steady_gain(attitude_models, config):
    kf = AttitudeFilter(attitude_models, config.estimator.attitude)
    kf.initialize(np.zeros(6))
    assert not kf.steady
    for k in range(5000):
        kf.measurement_update(np.zeros(6))
        kf.time_update(1, np.zeros(3))
        if kf.steady:
            break
    assert kf.steady and k > 10


def test_yaw_innovation_is_wrapped(attitude_models, config):
    kf = AttitudeFilter(attitude_models, config.estimator.attitude, startup=False)
    kf.initialize(np.array([0, 0, 0, 0, math.pi - 0.01, 0]))
    kf.measurement_update(np.array([0, 0, 0, 0, -math.pi + 0.01, 0]))  # 0.02 rad away, across the cut
    psi = kf.state[4]
    assert abs(abs(psi) - math.pi) < 0.011


def test_altitude_filter_converges(config):
    p = config.params
    kf = AltitudeFilter(p, config.Ts, AltitudeEstimatorConfig())
    z, w, W_z = 1.0, 0.0, 0.042
    kf.initialize(z)
    U1 = p.hover_thrust
    for k in range(3000):
        accel = U1 / p.m - p.g + W_z
        kf.update_accel(accel, 1.0, U1)
        if k % 5 == 0:
            kf.update_sonar(z, 1.0)
        kf.time_update(1.0, U1)
        z, w = z + config.Ts * w + 0.5 * config.Ts**2 * accel, w + config.Ts * accel
    assert kf.state[2] == pytest.approx(W_z, abs=CONVERGED_TOL)
    assert kf.state[0] == pytest.approx(z, abs=1e-4)
    assert kf.state[1] == pytest.approx(w, abs=1e-4)


def test_sonar_is_detilted(config):
    kf = AltitudeFilter(config.params, config.Ts, AltitudeEstimatorConfig())
    kf.initialize(None)
    c = math.cos(0.3) ** 2
    for _ in range(200):
        kf.update_sonar(1.0 / c, c)
    assert kf.state[0] == pytest.approx(1.0, abs=1e-3)


def test_integral_state_is_clamped():
    assert integrate_error(0.0, 0.1, 0.2, 0.01, 1.5) == pytest.approx(0.01 * 0.1 + 0.5e-4 * 0.2)
    assert integrate_error(1.499, 10.0, 0.0, 0.01, 1.5) == 1.5
    assert integrate_error(-1.499, -10.0, 0.0, 0.01, 1.5) == -1.5
