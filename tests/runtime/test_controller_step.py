"""The controller tick of section 5.9 on a numpy law source: order, clipping, saturation, statuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

import uqh_empc
from uqh_empc.config import config_from_dict
from uqh_empc.mixer import mix
from uqh_empc.pwa import mode as pwa_mode
from uqh_empc.runtime import Command, Controller, LawSource, Measurement, ModeModel, Status

HOLD_TOL = 0.0  # a held input is the previous one exactly


class FakeSource:
    """A numpy-only law source: the seed modes (Euler discretisation) and a configurable law."""

    def __init__(self, config, law=None):
        self.config = config
        self.law = law or (lambda loop, j, theta: (np.zeros(3 if loop == "attitude" else 1), Status.OK, 7))
        self.calls = []
        self._models = {}

    def mode_model(self, loop, j):
        if (loop, j) not in self._models:
            m = pwa_mode(self.config, loop, j)
            if loop == "attitude":
                u_ss = -np.diag(1.0 / np.diag(m.B[[1, 3, 5], :]))
            else:
                u_ss = np.array([[-self.config.params.m / m.c]])
            self._models[loop, j] = ModeModel(
                loop, j, m.A_d, m.B_d, m.B_dist, u_ss, m.theta_lo, m.theta_hi, m.u_min, m.u_max
            )
        return self._models[loop, j]

    def evaluate(self, loop, j, theta):
        self.calls.append((loop, j, np.array(theta)))
        return self.law(loop, j, theta)


@pytest.fixture(scope="module")
def config():
    return config_from_dict({"discretization": "euler"})


def level(**kw) -> Measurement:
    values = dict(phi=0.0, theta=0.0, psi=0.0, phi_dot=0.0, theta_dot=0.0, psi_dot=0.0, z_accel=0.0, sonar=1.0)
    values.update(kw)
    return Measurement(**values)


def test_status_codes():
    assert [(s.name, int(s)) for s in Status] == [
        ("OK", 0), ("CLIPPED", 1), ("OUTSIDE_BOX", 2), ("NON_FINITE", 3), ("BAD_TABLE", 4), ("UNCERTIFIED", 5)
    ]  # fmt: skip
    assert Status.OK.usable and Status.CLIPPED.usable and not Status.OUTSIDE_BOX.usable


def test_protocol_and_type_checks(config):
    source = FakeSource(config)
    assert isinstance(source, LawSource)
    with pytest.raises(TypeError, match="table_set must provide 'config'"):
        Controller(object())
    with pytest.raises(TypeError, match="altitude must be a bool"):
        Controller(source, altitude=1)
    with pytest.raises(TypeError, match="Measurement.phi must be a real number"):
        Measurement("0", 0, 0, 0, 0, 0, 0)
    with pytest.raises(TypeError, match="measurement must be a Measurement"):
        Controller(source).step((0,) * 8)
    with pytest.raises(ValueError, match="z must be finite"):
        Controller(source).set_reference(z=math.nan)


def test_mode_model_validation():
    with pytest.raises(ValueError, match=r"ModeModel.A_d must have shape \(6, 6\)"):
        ModeModel("attitude", 1, np.eye(5), np.zeros((6, 3)), np.zeros((6, 3)), np.zeros((3, 3)),
                  np.zeros(12), np.ones(12), -np.ones(3), np.ones(3))  # fmt: skip
    with pytest.raises(ValueError, match=r"ModeModel.u_min\[0\] must be below u_max\[0\]"):
        ModeModel("altitude", 1, np.eye(3), np.zeros((3, 1)), np.zeros((3, 1)), np.zeros((1, 1)),
                  np.zeros(5), np.ones(5), np.ones(1), np.ones(1))  # fmt: skip


def test_parameter_order_and_first_move(config):
    source = FakeSource(config)
    ctrl = Controller(source)
    ctrl.set_reference(phi=0.01, theta=-0.02, psi=3.0, z=1.2)
    c = ctrl.step(level(phi=0.05, theta=0.04, psi=-3.0, phi_dot=0.005, sonar=1.0))
    (loop_a, j_a, th_a), (loop_z, j_z, th_z) = source.calls
    assert (loop_a, j_a, loop_z, j_z) == ("attitude", 1, "altitude", 1)
    # [phi_e, phi_dot, theta_e, theta_dot, psi_e (wrapped), psi_dot, U2..U4_prev, d_phi..d_psi]
    expected = [0.04, 0.005, 0.06, 0.0, -6.0 + 2 * math.pi, 0.0, 0, 0, 0, 0, 0, 0]
    assert th_a == pytest.approx(expected, abs=1e-12)
    c_hat = math.cos(0.05) * math.cos(0.04)
    assert th_z == pytest.approx([1.0 * c_hat - 1.2, 0.0, 0.0, 0.0, 0.0], abs=1e-12)
    p = config.params
    assert c.U1_ff == pytest.approx(p.hover_thrust / c_hat)
    assert c.U == pytest.approx(mix([p.hover_thrust / c_hat, 0, 0, 0], p).U)
    assert c.status is Status.OK and c.region_att == 7 and c.mode_att == 1 and c.mode_alt == 1
    assert isinstance(c, Command) and not c.U.flags.writeable


def test_u_prev_is_the_realised_input_after_saturation(config):
    def big(loop, j, theta):
        return (np.full(3, 10.0) if loop == "attitude" else np.array([0.0])), Status.OK, -1

    source = FakeSource(config, big)
    ctrl = Controller(source)
    first = ctrl.step(level())
    assert first.saturated.any()
    assert np.all(np.abs(first.U_cmd[1:]) >= 10.0)
    assert first.U == pytest.approx(mix(first.U_cmd, config.params).U)
    ctrl.step(level())
    theta_att = source.calls[2][2]
    assert theta_att[6:9] == pytest.approx(first.U[1:])  # D-3: realised, not commanded
    theta_alt = source.calls[3][2]
    assert theta_alt[3] == pytest.approx(first.U[0] - first.U1_ff)


def test_parameters_are_clipped_and_counted(config):
    source = FakeSource(config)
    ctrl = Controller(source)
    c = ctrl.step(level(phi=1.3, sonar=0.5))  # phi_e beyond the box (+-1); tilted altitude mode
    assert c.status is Status.CLIPPED and c.status_att is Status.CLIPPED
    assert c.mode_alt == 2
    assert c.clipped_att[0] and c.clipped_att.sum() == 1
    assert source.calls[0][2][0] == 1.0  # the law sees the box edge
    assert c.theta_att[0] == pytest.approx(1.3)  # the command reports the raw parameter
    assert ctrl.clip_counts["attitude"][0] == 1 and ctrl.clip_ticks["attitude"] == 1


def test_mode_selection_uses_the_filtered_rates(config):
    ctrl = Controller(FakeSource(config))
    c = ctrl.step(level(phi_dot=0.05, theta_dot=-0.05))
    assert c.mode_att == 8  # (+, -)
    c = ctrl.step(level(phi_dot=0.05, theta_dot=-0.05))
    assert c.mode_att == 8


def test_non_finite_measurement_holds_the_input(config):
    ctrl = Controller(FakeSource(config))
    first = ctrl.step(level())
    for bad in (level(phi=math.nan), level(z_accel=math.inf), level(sonar=math.nan)):
        c = ctrl.step(bad)
        assert c.status is Status.NON_FINITE
        assert np.all(np.isfinite(c.U))
        assert np.max(np.abs(c.U - first.U)) <= HOLD_TOL
    assert ctrl.step(level()).status is Status.OK


def test_non_finite_first_measurement(config):
    c = Controller(FakeSource(config)).step(level(theta=math.nan))
    assert c.status is Status.NON_FINITE and c.mode_att == 0
    assert c.U == pytest.approx(mix([config.params.hover_thrust, 0, 0, 0], config.params).U)


@pytest.mark.parametrize("status", [Status.OUTSIDE_BOX, Status.BAD_TABLE, Status.NON_FINITE])
def test_refused_law_holds_the_loop_input(config, status):
    def law(loop, j, theta):
        if loop == "attitude":
            return np.full(3, np.nan), status, -1
        return np.array([0.5]), Status.OK, 3

    ctrl = Controller(FakeSource(config, law))
    c = ctrl.step(level())
    assert c.status is status and c.status_att is status and c.status_alt is Status.OK
    assert c.u_mpc_att == pytest.approx(np.zeros(3))  # held at u_prev
    assert c.du1_mpc == pytest.approx(0.5)


def test_non_finite_first_move_is_a_bad_table(config):
    law = lambda loop, j, theta: (np.array([np.nan] * (3 if loop == "attitude" else 1)), Status.OK, 0)  # noqa: E731
    c = Controller(FakeSource(config, law)).step(level())
    assert c.status is Status.BAD_TABLE and np.all(np.isfinite(c.U))


def test_attitude_only_uses_hover_thrust(config):
    source = FakeSource(config)
    ctrl = Controller(source, altitude=False)
    c = ctrl.step(level(phi=0.2))
    assert [call[0] for call in source.calls] == ["attitude"]
    assert c.mode_alt == 0 and math.isnan(c.du1_mpc)
    assert c.U[0] == pytest.approx(config.params.hover_thrust)


@pytest.mark.parametrize(("band", "expected"), [(0.0, 1), (0.002, 2)])
def test_hysteresis_from_the_configuration(band, expected):
    cfg = config_from_dict({"discretization": "euler", "attitude": {"hysteresis": band}})
    ctrl = Controller(FakeSource(cfg))
    for _ in range(300):
        c = ctrl.step(level(phi_dot=0.015))
    assert c.mode_att == 2  # phi_dot in the "+" cell
    for _ in range(300):
        c = ctrl.step(level(phi_dot=0.0095))  # inside "0", within the band of "+"
    assert c.mode_att == expected


def test_online_controller_agrees_with_the_online_mpc():
    from uqh_empc.online import OnlineMPC

    config = uqh_empc.seed_config()
    ctrl = Controller.online(config)
    c = ctrl.step(level(phi=0.1, sonar=1.0))
    theta = np.clip(c.theta_att, *_box(ctrl, "attitude", c.mode_att))
    du0 = OnlineMPC(config, "attitude", c.mode_att).first_move(theta)
    assert c.u_mpc_att == pytest.approx(du0, abs=1e-9)
    assert c.eps_att == pytest.approx(0.0, abs=1e-9)
    assert c.status is Status.OK and c.region_att == -1


def _box(ctrl, loop, j):
    model = ctrl.mode_model(loop, j)
    return model.theta_lo, model.theta_hi
