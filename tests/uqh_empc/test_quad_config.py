"""Configuration: seed values, TOML overrides, error messages, exact round trip."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from uqh_empc import ConfigError, config_from_dict, load_config, seed_config
from uqh_empc.config import Config


def test_seed_values(seed):
    att, alt = seed.attitude, seed.altitude
    assert seed.Ts == 0.01 and seed.discretization == "zoh" and seed.terminal_cost == "lq"
    assert not seed.paper_literal_bounds
    assert (att.p, att.m, alt.p, alt.m) == (5, 2, 5, 2)
    assert np.array_equal(att.Q, 2e4 * np.eye(6))  # D-15
    assert np.array_equal(att.R_u, 20 * np.eye(3)) and np.array_equal(att.R_du, 200 * np.eye(3))
    assert np.array_equal(alt.Q, 1e4 * np.eye(3))
    assert np.array_equal(alt.R_u, [[10.0]]) and np.array_equal(alt.R_du, [[100.0]])
    assert att.rho_eps == 2e7 and alt.rho_eps == 1e7  # D-19
    assert dict(att.soft_bounds) == {"phi_dot": (-0.75, 0.75), "theta_dot": (-0.75, 0.75), "psi_dot": (-1.0, 1.0)}
    assert dict(alt.soft_bounds) == {"z_e": (-1.0, 1.0), "w_e": (-1.0, 1.0), "iota": (-1.0, 1.0)}
    # D-5 bounds, printed to 4 digits
    assert np.array_equal(np.round(att.u_max, 4), [4.9438, 4.9438, 0.2220])
    assert np.array_equal(att.u_min, -att.u_max)
    # D-12 and section 3
    assert alt.c[0] == 1.0 and round(alt.c[1], 3) == 0.722
    assert np.array_equal(np.round(alt.input_bounds, 3), [[-10.791, 8.984], [-14.946, 4.829]])
    assert alt.tilt_limit == 0.3
    assert att.box["psi_e"] == (-math.pi, math.pi) and att.box["psi_dot"] == (-2.0, 2.0)
    assert att.box["d_phi"] == (-0.15, 0.15) and alt.box["d_z"] == (-0.1, 0.1)
    assert att.grid.edges == (-0.01, 0.01) and att.grid.points == (-0.05, 0.0, 0.05)
    assert att.hysteresis == 0.0 and alt.hysteresis == 0.0
    est = seed.estimator
    assert (est.attitude.process_angle, est.attitude.process_rate, est.attitude.process_d) == (1e-4, 1e-3, 0.02)
    assert (est.attitude.meas_angle, est.attitude.meas_psi, est.attitude.meas_rate) == (0.0087, 0.0175, 0.0055)
    assert (est.altitude.meas_accel, est.altitude.meas_sonar) == (0.05, 0.01)


def test_config_import_needs_no_scipy():
    code = "import sys, uqh_empc; uqh_empc.seed_config(); import uqh_empc.switching, uqh_empc.mixer; " \
           "print(sorted(m for m in ('scipy', 'cvxpy', 'osqp') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_round_trip_is_exact(seed):
    text = json.dumps(seed.to_dict())
    again = config_from_dict(json.loads(text))
    assert again == seed and hash(again) == hash(seed)
    assert again.to_dict() == seed.to_dict()
    assert json.dumps(again.to_dict()) == text


def test_round_trip_of_an_overridden_config(write_toml):
    path = write_toml(
        """
        terminal_cost = "none"
        discretization = "euler"
        paper_literal_bounds = true
        [attitude]
        Q = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        p = 7
        m = 3
        [attitude.soft_bounds]
        psi_dot = []
        phi_e = [-1.5707963267948966, 1.5707963267948966]
        [attitude.grid]
        edges = [-0.1, 0.0, 0.1]
        points = [-0.2, -0.05, 0.05, 0.2]
        [altitude]
        c = [1.0, 0.7]
        """
    )
    config = load_config(path)
    again = config_from_dict(json.loads(json.dumps(config.to_dict())))
    assert again == config and again != seed_config()
    assert "psi_dot" not in again.attitude.soft_bounds


def test_overrides_take_effect(write_toml):
    path = write_toml(
        """
        terminal_cost = "none"
        discretization = "euler"
        paper_literal_bounds = true
        Ts = 0.02
        [params]
        m = 1.2
        [attitude]
        Q = 1.6e5
        R_du = [[100.0, 0.0, 0.0], [0.0, 100.0, 0.0], [0.0, 0.0, 50.0]]
        p = 8
        m = 3
        hysteresis = 0.002
        [attitude.grid]
        edges = [0.0]
        points = [-0.05, 0.05]
        [altitude]
        rho_eps = 5e6
        tilt_limit = 0.25
        """
    )
    config = load_config(path)
    assert (config.terminal_cost, config.discretization, config.Ts) == ("none", "euler", 0.02)
    assert config.params.m == 1.2
    assert np.array_equal(config.attitude.Q, 1.6e5 * np.eye(6))
    assert config.attitude.rho_eps == 1.6e8  # re-derived from the new Q
    assert config.attitude.R_du[2, 2] == 50.0
    assert (config.attitude.p, config.attitude.m) == (8, 3)
    assert config.attitude.u_max[0] == 9.818 and config.attitude.u_max[2] == config.params.U4max
    assert config.attitude.n_modes == 4 and config.attitude.hysteresis == 0.002
    assert config.altitude.rho_eps == 5e6
    # c_2 and the dU1 bounds re-derived from the new tilt limit and mass
    mg, U1max = 1.2 * 9.81, 19.775
    assert config.altitude.c[1] == pytest.approx(math.sqrt(mg / U1max * math.cos(0.25)), rel=1e-15)
    assert config.altitude.input_bounds[0] == pytest.approx((-mg, U1max - mg), rel=1e-15)


def _error(write_toml, text: str) -> ConfigError:
    path = write_toml(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path))
    return info.value


@pytest.mark.parametrize(
    ("text", "key", "words"),
    [
        ("[attitude]\nQQ = 1.0\n", "attitude.QQ", "unknown key"),
        ("colour = 'red'\n", "colour", "unknown key"),
        ("[attitude.soft_bounds]\nphi_ddot = [-1, 1]\n", "attitude.soft_bounds.phi_ddot", "unknown key"),
        ("[attitude.grid]\nwidth = 1\n", "attitude.grid.width", "unknown key"),
        ("[estimator.attitude]\nmeas_gps = 1.0\n", "estimator.attitude.meas_gps", "unknown key"),
        ("[attitude]\np = 5.5\n", "attitude.p", "must be an integer"),
        ("[attitude]\np = '5'\n", "attitude.p", "must be an integer"),
        ("Ts = true\n", "Ts", "must be a number"),
        ("discretization = 3\n", "discretization", "must be a string"),
        ("discretization = 'tustin'\n", "discretization", "must be one of"),
        ("terminal_cost = 'big'\n", "terminal_cost", "must be one of"),
        ("paper_literal_bounds = 1\n", "paper_literal_bounds", "must be a boolean"),
        ("[attitude]\nQ = 'big'\n", "attitude.Q", "must be a number"),
        ("[params]\nm = [1.1]\n", "params.m", "must be a number"),
        ("attitude = 3\n", "attitude", "must be a table"),
        ("[attitude]\nQ = -1.0\n", "attitude.Q", "non-negative"),
        ("[attitude]\nR_u = [1.0, -2.0, 1.0]\n", "attitude.R_u", "non-negative"),
        ("[altitude]\nR_du = -100.0\n", "altitude.R_du", "non-negative"),
        ("[attitude]\nrho_eps = -1.0\n", "attitude.rho_eps", "must be > 0"),
        ("[attitude]\nQ = [[1.0, 2.0], [2.0, 1.0]]\n", "attitude.Q", "6 x 6"),
        ("[altitude]\nQ = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "altitude.Q", "semidefinite"),
        ("[altitude]\nQ = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n", "altitude.Q", "symmetric"),
        ("[attitude]\np = 2\nm = 3\n", "attitude.m", "p < m"),
        ("[altitude]\nm = 6\n", "altitude.m", "p < m"),
        ("[attitude]\np = 0\n", "attitude.p", ">= 1"),
        ("[attitude.grid]\nedges = []\npoints = []\n", "attitude.grid.points", "empty"),
        ("[attitude.grid]\nedges = [0.01, -0.01]\n", "attitude.grid.edges", "increasing"),
        ("[attitude.grid]\npoints = [0.0, 0.0]\n", "attitude.grid.points", "len(edges) + 1"),
        ("[attitude.grid]\nedges = [-2.0, 0.01]\npoints = [-2.5, 0.0, 0.05]\n", "attitude.grid.edges", "inside the box"),
        ("[attitude.soft_bounds]\nphi_dot = [0.75, -0.75]\n", "attitude.soft_bounds.phi_dot", "lo > hi"),
        ("[attitude.box]\nphi_e = [1.0, -1.0]\n", "attitude.box.phi_e", "lo > hi"),
        ("[altitude.box]\nd_z = [0.1]\n", "altitude.box.d_z", "pair [lo, hi]"),
        ("[attitude.input_bounds]\nU4 = [0.2, -0.2]\n", "attitude.input_bounds.U4", "lo > hi"),
        ("[altitude]\ninput_bounds = [[-1.0, 1.0], [2.0, 1.0]]\n", "altitude.input_bounds[1]", "lo > hi"),
        ("[altitude]\nc = [1.0, 1.5]\n", "altitude.c[1]", "(0, 1]"),
        ("[altitude]\nc = [1.0]\n", "altitude.c", "2 entries"),
        ("[params]\nb = 0.0\n", "params.b", "must be > 0"),
        ("[params]\nU1max = 5.0\n", "params.U1max", "hover thrust"),
        ("[attitude]\nhysteresis = -0.1\n", "attitude.hysteresis", ">= 0"),
        ("[estimator.altitude]\nmeas_sonar = 0.0\n", "estimator.altitude.meas_sonar", "> 0"),
        ("Ts = -0.01\n", "Ts", "> 0"),
    ],
)
def test_error_names_the_key(write_toml, text, key, words):
    error = _error(write_toml, text)
    assert error.key == key
    assert f": {key}: " in str(error)
    assert words in str(error)


def test_toml_syntax_error_gives_the_line(write_toml):
    error = _error(write_toml, "Ts = 0.01\n[attitude\np = 5\n")
    assert "TOML syntax error" in str(error) and "line 2" in str(error)


def test_unreadable_file(tmp_path):
    path = tmp_path / "missing.toml"
    with pytest.raises(ConfigError, match="cannot read the file") as info:
        load_config(path)
    assert str(path) in str(info.value)


def test_dict_errors_are_validated_the_same_way(seed):
    data = seed.to_dict()
    data["attitude"]["Q"][0][0] = -1.0
    with pytest.raises(ConfigError, match=r"attitude\.Q: weights must be non-negative"):
        config_from_dict(data, source="manifest.json")
    with pytest.raises(ConfigError, match="^manifest.json: "):
        config_from_dict({"bogus": 1}, source="manifest.json")


def test_config_is_frozen_and_arrays_read_only(seed):
    with pytest.raises(AttributeError):
        seed.Ts = 0.02  # type: ignore[misc]
    with pytest.raises(ValueError):
        seed.attitude.Q[0, 0] = 1.0
    assert isinstance(seed, Config) and seed == seed_config()


def test_documented_example_file_loads():
    # docs/configuration.md carries a complete example; it must stay loadable and equal the seed
    from pathlib import Path

    import tomllib

    doc = Path(__file__).resolve().parents[2] / "docs" / "configuration.md"
    text = doc.read_text(encoding="utf-8")
    start = text.index("```toml\n", text.index("## Complete example")) + len("```toml\n")
    block = text[start : text.index("```", start)]
    assert config_from_dict(tomllib.loads(block)) == seed_config()


def test_config_and_errors_pickle(seed):
    # executors (e.g. dask) ship configurations and errors between processes
    import pickle

    assert pickle.loads(pickle.dumps(seed)) == seed
    error = ConfigError("attitude.Q", "weights must be non-negative", "my.toml")
    again = pickle.loads(pickle.dumps(error))
    assert (again.key, again.problem, again.source, str(again)) == (error.key, error.problem, error.source, str(error))


@pytest.mark.parametrize(
    ("data", "key", "bound"),
    [
        ({"attitude": {"p": 100000000000000000000}}, "attitude.p", "100"),
        ({"altitude": {"p": 101}}, "altitude.p", "100"),
        ({"attitude": {"p": 20, "m": 11}}, "attitude.m", "10"),
        ({"attitude": {"grid": {"edges": [-1.0, -0.5, -0.2, -0.1, 0.0, 0.1, 0.2, 0.5, 1.0], "points": [0.0] * 10}}},
         "attitude.grid.edges", "8"),
    ],
)
def test_sizes_beyond_their_bounds_are_refused_at_load(data, key, bound):
    """Issue 26: every size of a configuration has an upper bound (uqh_empc.limits), checked when read,
    with the key, the value and the bound in the message (p = 1e20 used to be accepted)."""
    with pytest.raises(ConfigError) as info:
        config_from_dict(data)
    assert key in str(info.value) and bound in str(info.value)


def test_the_rate_cell_bound_is_the_c_runtimes():
    import re
    from pathlib import Path

    from uqh_empc import limits

    header = (Path(__file__).resolve().parents[2] / "runtime" / "uqh_empc.h").read_text()
    assert re.search(rf"#define UQH_EMPC_MAX_RATE_CELLS {limits.MAX_RATE_CELLS}\n", header)
