"""PWA modes (sections 2.2, 3) and their parameter boxes (section 5.8)."""

from __future__ import annotations

import numpy as np
import pytest

from uqh_empc import pwa
from uqh_empc.config import config_from_dict
from uqh_empc.loops import ALTITUDE, ATTITUDE

RATE_BOX = 1.5
PHI_DOT, THETA_DOT = ATTITUDE.parameter_names.index("phi_dot"), ATTITUDE.parameter_names.index("theta_dot")
CELL = {"-": (-RATE_BOX, -0.01), "0": (-0.01, 0.01), "+": (0.01, RATE_BOX)}


def test_attitude_modes(seed, params):
    modes = pwa.attitude_modes(seed)
    assert [m.j for m in modes] == list(range(1, 10))
    for mode in modes:
        phi_dot0, theta_dot0 = mode.point
        assert mode.A[1, 5] == params.a1 * theta_dot0 and mode.A[3, 5] == params.a3 * phi_dot0
        assert np.array_equal(mode.B, mode.B_full[:, 1:4])
        assert mode.B_d.shape == (6, 3) and mode.B_dist.shape == (6, 3)
        assert np.array_equal(mode.u_max, seed.attitude.u_max)
        assert mode.discretization == "zoh" and mode.Ts == 0.01


@pytest.mark.parametrize("j", range(1, 10))
def test_attitude_box_is_the_cell(seed, j):
    mode = pwa.attitude_modes(seed)[j - 1]
    c_phi, c_theta = mode.labels
    assert (mode.theta_lo[PHI_DOT], mode.theta_hi[PHI_DOT]) == CELL[c_phi]  # outer cells reach the box (D-9)
    assert (mode.theta_lo[THETA_DOT], mode.theta_hi[THETA_DOT]) == CELL[c_theta]
    names = ATTITUDE.parameter_names
    expected = {
        "phi_e": (-1.0, 1.0),
        "theta_e": (-1.0, 1.0),
        "psi_e": (-np.pi, np.pi),
        "psi_dot": (-2.0, 2.0),
        "d_phi": (-0.15, 0.15),
        "d_theta": (-0.15, 0.15),
        "d_psi": (-0.15, 0.15),
    }
    for name, (lo, hi) in expected.items():
        k = names.index(name)
        assert (mode.theta_lo[k], mode.theta_hi[k]) == (lo, hi)
    k = names.index("U2_prev")
    assert np.array_equal(mode.theta_hi[k : k + 3], seed.attitude.u_max)
    assert np.array_equal(mode.theta_lo[k : k + 3], seed.attitude.u_min)


def test_altitude_modes_and_boxes(seed):
    level, tilted = pwa.altitude_modes(seed)
    assert (level.j, tilted.j) == (1, 2)
    assert level.c == 1.0 and round(tilted.c, 3) == 0.722
    k = ALTITUDE.parameter_names.index("dU1_prev")
    for mode in (level, tilted):
        lo, hi = seed.altitude.input_bounds[mode.j - 1]
        assert (mode.theta_lo[k], mode.theta_hi[k]) == (lo, hi)
        assert (mode.u_min[0], mode.u_max[0]) == (lo, hi)
        assert np.array_equal(np.delete(mode.theta_lo, k), [-1.5, -1.5, -1.5, -0.1])
        assert np.array_equal(np.delete(mode.theta_hi, k), [1.5, 1.5, 1.5, 0.1])
        assert mode.B[1, 0] == mode.c / seed.params.m


def test_modes_follow_the_configured_discretization(params):
    euler = config_from_dict({"discretization": "euler"})
    mode = pwa.attitude_modes(euler)[5]
    assert np.array_equal(mode.A_d, np.eye(6) + 0.01 * mode.A)
    assert np.array_equal(mode.B_d, 0.01 * mode.B)


def test_other_grid_gives_other_modes():
    config = config_from_dict({"attitude": {"grid": {"edges": [-0.1, 0.0, 0.1], "points": [-0.2, -0.05, 0.05, 0.2]}}})
    modes = pwa.attitude_modes(config)
    assert len(modes) == 16
    first = modes[0]
    assert first.point == (-0.2, -0.2)
    assert (first.theta_lo[PHI_DOT], first.theta_hi[PHI_DOT]) == (-1.5, -0.1)


def test_mode_arrays_are_read_only(seed):
    mode = pwa.mode(seed, "attitude", 2)
    with pytest.raises(ValueError):
        mode.A_d[0, 0] = 2.0
    with pytest.raises(ValueError):
        mode.theta_lo[0] = 2.0


@pytest.mark.parametrize(("loop", "j"), [("attitude", 0), ("attitude", 10), ("altitude", 3), ("altitude", 1.0)])
def test_bad_mode_number(seed, loop, j):
    with pytest.raises(ValueError, match="mode must be an integer"):
        pwa.mode(seed, loop, j)


def test_bad_loop(seed):
    with pytest.raises(ValueError, match="loop must be one of"):
        pwa.modes(seed, "yaw")
