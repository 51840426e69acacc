"""The plant: the scalar right-hand side equals the model, RK4 against a fine reference, options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uqh_empc.mixer import mix
from uqh_empc.model import dynamics
from uqh_empc.sim.plant import Plant, PlantSettings

RHS_TOL = 1e-12  # the scalar right-hand side vs uqh_empc.model.dynamics
RK4_TOL = 1e-9  # 1 s of RK4 at 1 kHz vs an adaptive 1e-12 reference (RK4 error ~ h^4)
LAG_TOL = 0.02  # first-order lag: fraction of the step reached after one time constant


def random_state(rng, scale=0.5):
    x = rng.normal(size=12) * scale
    x[6] += 1.0
    return x


def test_rhs_equals_the_model(params, rng):
    for _ in range(20):
        x = random_state(rng)
        U_cmd = np.array([11.0, 0.5, -0.3, 0.05]) + rng.normal(size=4) * [1, 0.3, 0.3, 0.01]
        W = rng.normal(size=6) * 0.1
        plant = Plant(params, x, U0=U_cmd)
        expected = dynamics(x, plant.U, plant.mixed.omega_r, params, W)
        assert np.max(np.abs(plant.derivative(W) - expected)) <= RHS_TOL


def test_hover_is_an_equilibrium(params):
    x0 = np.zeros(12)
    x0[6] = 1.0
    plant = Plant(params, x0)
    for _ in range(100):
        plant.step([params.hover_thrust, 0.0, 0.0, 0.0])
    assert plant.state == pytest.approx(x0, abs=1e-12)


def test_rk4_against_a_fine_reference(params, rng):
    x0 = random_state(rng, 0.3)
    U_cmd = [12.0, 0.4, -0.2, 0.02]
    W = np.array([0.05, -0.02, 0.01, 0.03, 0.1, -0.1])
    plant = Plant(params, x0)
    for _ in range(100):  # 1 s, inputs held
        realised = plant.step(U_cmd, W)
    reference = solve_ivp(
        lambda t, x: dynamics(x, realised.U, realised.omega_r, params, W),
        (0.0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-12,
    )  # fmt: skip
    assert np.max(np.abs(plant.state - reference.y[:, -1])) <= RK4_TOL


def test_inputs_are_mixed_and_saturated(params):
    plant = Plant(params, np.zeros(12))
    U_cmd = [25.0, 4.0, 0.0, 0.3]
    realised = plant.step(U_cmd)
    expected = mix(U_cmd, params)
    assert realised.any_saturated
    assert np.array_equal(realised.U, expected.U)
    assert np.array_equal(plant.U, expected.U)
    assert realised.U[0] <= params.U1max + 1e-12


def test_motor_lag(params):
    x0 = np.zeros(12)
    plant = Plant(params, x0, settings=PlantSettings(motor_lag=0.03))
    hover = params.hover_thrust
    target = hover + 2.0
    accelerations = []
    for _ in range(6):  # 60 ms
        plant.step([target, 0.0, 0.0, 0.0])
        accelerations.append(plant.derivative()[7])
    # the realised thrust rises with the lag; it is not there after one tick
    assert accelerations[0] < 0.5 * 2.0 / params.m
    # after 3 ticks = one time constant: 1 - 1/e of the speed step (the thrust ~ speed^2, nearly linear here)
    assert accelerations[2] / (2.0 / params.m) == pytest.approx(1 - math.exp(-1), abs=LAG_TOL)
    no_lag = Plant(params, x0)
    no_lag.step([target, 0.0, 0.0, 0.0])
    assert no_lag.derivative()[7] == pytest.approx(2.0 / params.m)


def test_rigid_body_matches_at_small_rates(params):
    x0 = np.zeros(12)
    x0[0], x0[6] = 0.05, 1.0
    seed_model = Plant(params, x0)
    rigid = Plant(params, x0, settings=PlantSettings(rigid_body=True))
    for _ in range(20):
        for plant in (seed_model, rigid):
            plant.step([params.hover_thrust, 0.05, 0.0, 0.0])
    assert rigid.state == pytest.approx(seed_model.state, abs=1e-4)
    assert not np.allclose(rigid.state, seed_model.state, rtol=0, atol=1e-12)


def test_rigid_body_reports_euler_rates(params, rng):
    x0 = random_state(rng, 0.3)
    plant = Plant(params, x0, settings=PlantSettings(rigid_body=True))
    assert plant.state == pytest.approx(x0, abs=1e-12)  # body <-> Euler rates round trip
    # derivative() is the time derivative of state (Euler rates), checked by a central difference
    h = 1e-5
    U = [11.0, 0.3, -0.2, 0.01]
    ahead = Plant(params, x0, Ts=h, settings=PlantSettings(rigid_body=True, substeps=1), U0=U)
    behind = Plant(params, x0, Ts=h, settings=PlantSettings(rigid_body=True, substeps=1), U0=U)
    ahead.step(U)
    centre = Plant(params, x0, settings=PlantSettings(rigid_body=True), U0=U)
    slope = (ahead.state - behind.state) / h
    assert centre.derivative() == pytest.approx(slope, abs=1e-4)


def test_settings_validation(params):
    with pytest.raises(ValueError, match="substeps must be a positive integer"):
        PlantSettings(substeps=0)
    with pytest.raises(ValueError, match="motor_lag must be None or finite and > 0"):
        PlantSettings(motor_lag=-1.0)
    with pytest.raises(ValueError, match="x0 must be 12 finite numbers"):
        Plant(params, np.zeros(11))
