"""Table 2 parameters, derived numbers (section 1.4-1.5) and the mixer (section 1.3)."""

from __future__ import annotations

import numpy as np
import pytest

from uqh_empc.mixer import inputs_from_omega_sq, mix, omega_sq_from_inputs
from uqh_empc.params import QuadrotorParams

ROUND_TRIP_TOL = 1e-12  # relative, U -> Omega^2 -> U
N_ROUND_TRIPS = 1000


def test_table2_derived_numbers(params):
    # printed values of section 1.4/1.5, to their printed digits
    assert params.a1 == -params.a3
    assert params.a1 == pytest.approx(-0.53125, rel=1e-15)
    assert params.a2 == params.a4 == pytest.approx(2.03125e-3, rel=1e-15)
    assert params.a5 == 0.0
    assert params.b1 == params.b2 == pytest.approx(0.65625, rel=1e-15)
    assert round(params.b3, 4) == 2.0408
    assert round(params.hover_thrust, 3) == 10.791
    assert round(params.omega_hover, 2) == 234.64
    assert round(params.omega_max, 2) == 317.64
    assert round(params.omega_max_sq) == 100893
    assert round(params.U2max, 3) == round(params.U3max, 3) == 4.944
    assert round(params.U4max, 4) == 0.2220
    assert round(params.omega_r_max, 1) == 635.3
    assert round(params.U1max / params.hover_thrust, 2) == 1.83
    assert round(params.b1 * params.U2max, 2) == 3.24  # peak roll/pitch acceleration, rad/s^2
    assert round(params.b3 * params.U4max, 3) == 0.453  # peak yaw acceleration


@pytest.mark.parametrize(
    ("field", "value", "error"),
    [("m", -1.0, ValueError), ("b", 0.0, ValueError), ("Ixx", float("nan"), ValueError), ("g", "9.81", TypeError)],
)
def test_params_validation_names_the_field(field, value, error):
    with pytest.raises(error, match=f"QuadrotorParams.{field}"):
        QuadrotorParams(**{field: value})


def test_params_reject_unhoverable_thrust():
    with pytest.raises(ValueError, match="U1max"):
        QuadrotorParams(U1max=10.0)


def test_mixer_round_trip_unsaturated(params, rng):
    # random squared speeds strictly inside [0, Omega_max^2] give realisable U
    omega_sq = rng.uniform(0.05, 0.95, size=(N_ROUND_TRIPS, 4)) * params.omega_max_sq
    for w in omega_sq:
        U = inputs_from_omega_sq(w, params)
        back = inputs_from_omega_sq(omega_sq_from_inputs(U, params), params)
        assert np.all(np.abs(back - U) <= ROUND_TRIP_TOL * np.maximum(np.abs(U), 1.0))
        result = mix(U, params)
        assert not result.any_saturated
        assert np.all(np.abs(result.U - U) <= ROUND_TRIP_TOL * np.maximum(np.abs(U), 1.0))
        assert np.allclose(result.omega**2, w, rtol=ROUND_TRIP_TOL, atol=0)


def test_hover_speeds(params):
    result = mix([params.hover_thrust, 0.0, 0.0, 0.0], params)
    assert np.all(np.round(result.omega, 2) == 234.64)
    assert result.omega_r == pytest.approx(0.0, abs=1e-12)
    assert not result.any_saturated


def test_full_thrust_is_omega_max(params):
    result = mix([params.U1max, 0.0, 0.0, 0.0], params)
    assert np.all(np.round(result.omega, 2) == 317.64)
    assert not result.any_saturated


def test_saturation_clips_and_recomputes(params):
    # hover plus the full roll authority of section 1.5: motor 4 exceeds Omega_max, motor 2 stays >= 0
    U_cmd = np.array([params.hover_thrust, params.U2max, 0.0, 0.0])
    result = mix(U_cmd, params)
    assert result.saturated.tolist() == [False, False, False, True]
    assert result.omega[3] == pytest.approx(params.omega_max, rel=1e-15)
    # realised U from the clipped speeds: motor 4 at Omega_max, motor 2 as commanded
    w2 = params.hover_thrust / (4 * params.b) - params.U2max / (2 * params.b)
    assert result.U[1] == pytest.approx(params.b * (params.omega_max_sq - w2), rel=1e-14)
    assert result.U[0] < U_cmd[0]
    w = result.omega**2
    assert result.U[3] == pytest.approx(params.d * (-w[0] + w[1] - w[2] + w[3]), rel=1e-14)
    assert result.omega_r == pytest.approx(-result.omega[0] + result.omega[1] - result.omega[2] + result.omega[3])
    # a negative squared speed is clipped to 0
    low = mix([0.0, 1.0, 0.0, 0.0], params)
    assert low.saturated.tolist() == [False, True, False, False]
    assert low.omega[1] == 0.0


def test_mixer_result_is_read_only(params):
    result = mix([params.hover_thrust, 0.0, 0.0, 0.0], params)
    with pytest.raises(ValueError):
        result.U[0] = 1.0


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0], [0, np.inf, 0, 0]])
def test_mixer_rejects_non_finite(params, bad):
    with pytest.raises(ValueError, match="U_cmd"):
        mix(bad, params)


def test_mixer_rejects_wrong_shape(params):
    with pytest.raises(ValueError, match=r"U_cmd must have shape \(4,\)"):
        mix([1.0, 2.0, 3.0], params)


def test_roll_authority_at_hover(params):
    # section 1.5: holding U1 = m g, the largest U2 puts motor 4 exactly at Omega_max (4.49 N)
    U2 = 2.0 * params.b * (params.omega_max_sq - params.hover_thrust / (4.0 * params.b))
    assert round(U2, 2) == 4.49
    result = mix([params.hover_thrust, U2, 0.0, 0.0], params)
    assert not result.any_saturated
    assert result.omega[3] == pytest.approx(params.omega_max, rel=1e-14)
    assert round(params.b1 * U2, 2) == 2.95  # peak roll acceleration at hover, rad/s^2
