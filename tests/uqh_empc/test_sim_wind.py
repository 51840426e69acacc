"""Wind (section 6.1): Dryden parameters and statistics, the 1-cos onset, the aero coupling into W."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uqh_empc.sim.wind import (
    AeroSettings,
    DrydenTurbulence,
    WindSettings,
    aero_disturbance,
    dryden_low_altitude,
    onset_ramp,
    wind_series,
)

MEAN_JET = (1.48, 2.69, 1.56)
TS = 0.01
LONG = 60_000  # 600 s at 100 Hz
STD_TOL = 0.10  # section 8: sample std within 10 % of sigma over 600 s
PERCENTILE_TOL = 0.20  # section 8: W percentiles within +-20 %
JET_TOL = 5e-4  # the printed mean-jet W values have 2 significant digits


def test_dryden_parameters():
    p = dryden_low_altitude(MEAN_JET, altitude=1.0)
    assert p.speed == pytest.approx(3.44, abs=0.005)
    assert p.sigma == pytest.approx((0.676, 0.676, 0.344), abs=0.001)
    assert p.length == pytest.approx((23.05, 23.05, 3.05), abs=0.01)
    # below 10 ft the model is clamped
    assert dryden_low_altitude(MEAN_JET, altitude=0.1) == p
    # calm air advects at 1 m/s at least
    assert dryden_low_altitude((0.1, 0.0, 0.0)).speed == 1.0


def test_dryden_std_over_600_s(rng):
    p = dryden_low_altitude(MEAN_JET)
    samples = DrydenTurbulence(p, TS, rng).sample(LONG)
    ratio = samples.std(axis=0) / np.array(p.sigma)
    assert np.all(np.abs(ratio - 1.0) <= STD_TOL), ratio


def test_dryden_is_seeded_and_continuous():
    p = dryden_low_altitude(MEAN_JET)
    a = DrydenTurbulence(p, TS, np.random.default_rng(1)).sample(500)
    turbulence = DrydenTurbulence(p, TS, np.random.default_rng(1))
    b = np.vstack([turbulence.sample(200), turbulence.sample(300)])
    assert np.array_equal(a, b)
    assert not np.array_equal(a, DrydenTurbulence(p, TS, np.random.default_rng(2)).sample(500))


def test_dryden_correlation_time(rng):
    # the u filter is first order with time constant L_u / V: the lag-tau autocorrelation is 1/e
    p = dryden_low_altitude(MEAN_JET)
    u = DrydenTurbulence(p, TS, rng).sample(LONG)[:, 0]
    lag = int(round(p.length[0] / p.speed / TS))
    rho = np.corrcoef(u[:-lag], u[lag:])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0), abs=0.1)


def test_onset_ramp():
    t = np.array([0.0, 4.99, 5.0, 5.5, 6.0, 20.0])
    assert onset_ramp(t, 5.0, 1.0) == pytest.approx([0, 0, 0, 0.5, 1, 1])


def test_steady_jet_series():
    series = wind_series(WindSettings(turbulence=False), 701, TS, np.random.default_rng(0))
    assert np.all(series[:500] == 0.0)
    assert series[550] == pytest.approx(0.5 * np.array(MEAN_JET))
    assert series[700] == pytest.approx(MEAN_JET)


def test_mean_jet_disturbance(params):
    W = aero_disturbance(MEAN_JET, np.zeros(12), params)
    assert W[:4] == pytest.approx([-0.062, 0.019, 0.0, 0.042], abs=JET_TOL)


def test_jet_and_turbulence_percentiles(params, rng):
    settings = WindSettings(onset=0.0, ramp=TS)
    series = wind_series(settings, LONG, TS, rng)
    W = np.array([aero_disturbance(v, np.zeros(12), params) for v in series])
    p99 = np.percentile(np.abs(W), 99, axis=0)
    assert p99[0] == pytest.approx(0.15, rel=PERCENTILE_TOL)
    assert p99[3] == pytest.approx(0.10, rel=PERCENTILE_TOL)
    speed = np.percentile(np.linalg.norm(series, axis=1), 99)
    assert 3.4 <= speed <= 5.4  # still Beaufort 3 (section 6.1: 4.9 m/s)


def test_torque_is_taken_in_the_body_frame(params):
    level = aero_disturbance(MEAN_JET, np.zeros(12), params)
    x = np.zeros(12)
    x[4] = math.pi  # yawed half a turn: the body sees the horizontal wind reversed
    yawed = aero_disturbance(MEAN_JET, x, params)
    assert yawed[:2] == pytest.approx(-level[:2], abs=1e-12)
    assert yawed[3:] == pytest.approx(level[3:], abs=1e-12)  # forces stay in the earth frame


def test_relative_wind_option(params):
    x = np.zeros(12)
    x[9], x[11], x[7] = MEAN_JET  # moving with the jet
    assert aero_disturbance(MEAN_JET, x, params, AeroSettings(rig_fixed=False)) == pytest.approx(np.zeros(6))
    assert aero_disturbance(MEAN_JET, x, params) == pytest.approx(aero_disturbance(MEAN_JET, np.zeros(12), params))


def test_settings_validation():
    with pytest.raises(ValueError, match="mean must be 3 finite numbers"):
        WindSettings(mean=(1.0, 2.0))
    with pytest.raises(ValueError, match="ramp must be finite and > 0"):
        WindSettings(ramp=0.0)
    with pytest.raises(TypeError, match="rng must be a numpy.random.Generator"):
        DrydenTurbulence(dryden_low_altitude(MEAN_JET), TS, 0)
