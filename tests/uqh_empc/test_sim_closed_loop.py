"""Closed loop with the online controller: every section 8 criterion per scenario and seed, and the run records.

The default run checks S1, S4 and S5 for seed 0 with the online controller; every other scenario
and seed is marked slow (``python -m pytest -m slow``). The explicit controller runs on the seed
table set: S1, S4 and S5 (seed 0) in CI's seed-set job (``python -m pytest -m seedset``), the rest
slow.
"""

from __future__ import annotations

import csv
import functools
from pathlib import Path

import numpy as np
import pytest

from uqh_empc.sim.metrics import evaluate, settling_time
from uqh_empc.sim.result import CSV_COLUMNS, CSV_EXTRA_COLUMNS, write_csv
from uqh_empc.sim.scenarios import SCENARIO_NAMES, Scenario, scenario_config, simulate

SEEDS = (0, 1, 2, 3, 4)
DEFAULT_RUNS = (("S1", 0), ("S4", 0), ("S5", 0))
SLOW_RUNS = tuple((name, seed) for name in SCENARIO_NAMES for seed in SEEDS if (name, seed) not in DEFAULT_RUNS)

SPEC_CONFLICT = (
    "section 8 asks for <= 5 % of ticks with a clipped attitude disturbance estimate in every 30 s run, but with "
    "the section 6.1 Dryden model (L_u / V = 6.7 s) the TRUE W_phi itself exceeds the 0.15 rad/s^2 box in "
    "4.6 % (seed 1) and 7.1 % (seed 2) of the ticks; over 300 seeds 10 % of the runs exceed 5 % from the wind alone"
)
SPEC_CONFLICTS = {
    ("S3", 1): {"S3.clip_att"},
    ("S3", 2): {"S3.clip_att"},
    ("S4", 1): {"S4.clip_att"},
    ("S4", 2): {"S4.clip_att"},
}
"""Criteria that fail for a reason in the spec (see the report and docs/decisions.md), by run."""


@functools.lru_cache(maxsize=None)
def run(name: str, seed: int):
    result = simulate(name, "online", seed=seed)
    return result, evaluate(result)


def check(name: str, seed: int, runner=run) -> None:
    """Every section 8 criterion of ``runner(name, seed)`` (the online run by default)."""
    _, metrics = runner(name, seed)
    assert all(c.passed is not None for c in metrics.criteria), [c.id for c in metrics.criteria if c.passed is None]
    failed = {c.id: (c.value, c.relation, c.threshold) for c in metrics.failed}
    known = SPEC_CONFLICTS.get((name, seed), set())
    unexpected = {k: v for k, v in failed.items() if k not in known}
    assert not unexpected, f"{name} seed {seed} ({runner.__name__}): {unexpected}"
    if failed:
        pytest.xfail(f"{sorted(failed)}: {SPEC_CONFLICT}")


@pytest.mark.parametrize(("name", "seed"), DEFAULT_RUNS)
def test_scenario_criteria(name, seed):
    check(name, seed)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), SLOW_RUNS)
def test_scenario_criteria_all_seeds(name, seed):
    check(name, seed)


def test_criteria_are_complete():
    _, s5 = run("S5", 0)
    ids = {c.id for c in s5.criteria}
    assert {"S5.ts_5cm", "S5.ts_2cm", "S5.overshoot", "S5.z_max", "S5.modes", "S5.altitude_mode_2",
            "S5.input_bounds", "S5.finite", "S5.eps"} <= ids  # fmt: skip
    _, s4 = run("S4", 0)
    assert {"S4.angle_max", "S4.angle_rms", "S4.d_phi_rms", "S4.d_z_rms", "S4.clip_att", "S4.clip_alt",
            "S4.z_max", "S4.z_rms"} <= {c.id for c in s4.criteria}  # fmt: skip
    as_dict = s4.to_dict()
    assert as_dict["passed"] is True and all("passed" in c for c in as_dict["criteria"])


def test_replayed_slack_equals_the_online_controllers_slack():
    """The slack criterion of an explicit run replays the logged parameters through the online QP."""
    from uqh_empc.sim.metrics import replayed_slack

    result, _ = run("S1", 0)
    replayed = replayed_slack(result)
    logged = result.log.eps_att
    ok = np.isfinite(logged)
    assert replayed.shape == logged.shape and ok.sum() > 1000
    assert np.array_equal(np.isfinite(replayed), ok)
    assert np.max(np.abs(replayed[ok] - logged[ok])) <= 1e-9


def test_log_and_datalog():
    result, _ = run("S5", 0)
    log = result.log
    assert len(log) == 1201 and log.t[-1] == pytest.approx(12.0)
    assert log.x.shape == (1201, 12) and log.U.shape == (1201, 4)
    datalog = result.datalog
    assert datalog.t == pytest.approx(log.t[::10])
    assert np.array_equal(datalog.x_hat, log.x_hat[::10]) and np.array_equal(datalog.mode_att, log.mode_att[::10])
    assert np.all(np.isfinite(log.d_hat)) and np.all(np.isfinite(log.eps_att))
    # the altitude mode is 2 exactly while the estimated tilt is beyond the limit (section 3)
    tilted = np.maximum(np.abs(log.x_hat[:, 0]), np.abs(log.x_hat[:, 2])) > 0.3
    assert np.array_equal(log.mode_alt == 2, tilted)


def test_settling_time():
    t = np.arange(5) * 0.5
    assert settling_time(t, np.array([1.0, 0.5, 0.01, 0.3, 0.0]), 0.2) == 1.5
    assert settling_time(t, np.zeros(5), 0.2) == 0.0


SHORT = Scenario("short", "1 s of S5 for the record tests", 1.0, True, phi0=0.3)


def test_seed_determinism():
    a = simulate(SHORT, seed=3).log
    b = simulate(SHORT, seed=3).log
    c = simulate(SHORT, seed=4).log
    assert np.array_equal(a.x, b.x) and np.array_equal(a.U, b.U)
    assert not np.array_equal(a.x, c.x)


def test_csv(tmp_path: Path):
    result = simulate(SHORT, seed=0)
    path = write_csv(result, tmp_path / "run.csv")
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    assert tuple(rows[0]) == CSV_COLUMNS + CSV_EXTRA_COLUMNS
    assert len(rows) == len(result.log) + 1
    column = {name: k for k, name in enumerate(rows[0])}
    phi = np.array([float(r[column["phi"]]) for r in rows[1:]])
    assert np.array_equal(phi, result.log.state("phi"))  # exact round trip
    assert {int(r[column["mode_alt"]]) for r in rows[1:]} <= {1, 2}


def test_plot(tmp_path: Path):
    pytest.importorskip("matplotlib")
    from uqh_empc.plots import plot_result, shows_modes

    result, _ = run("S5", 0)
    assert shows_modes(result)
    path = plot_result(result, tmp_path / "s5.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000


def test_simulate_errors():
    with pytest.raises(ValueError, match="unknown scenario 'S9'"):
        simulate("S9")
    with pytest.raises(ValueError, match="seed must be a non-negative integer"):
        simulate("S1", seed=-1)
    with pytest.raises(ValueError, match="tables must be given"):
        simulate("S1", "explicit")
    with pytest.raises(ValueError, match="controller must be"):
        simulate("S1", "magic")


def test_scenario_configuration():
    assert scenario_config("S5-lit").terminal_cost == "none"
    assert scenario_config("S5").terminal_cost == "lq"


def test_custom_controller_factory():
    from uqh_empc.runtime import Controller

    made = []

    def factory(config, altitude):
        made.append(altitude)
        return Controller.online(config, altitude=altitude)

    result = simulate(Scenario("tiny", "attitude only", 0.2, False, phi0=0.1), factory, seed=0)
    assert made == [False] and result.controller == "factory"
    assert np.all(result.log.mode_alt == 0)


@functools.lru_cache(maxsize=2)
def _explicit_tables(name: str = "S1"):
    """The table set of scenario ``name``'s configuration.

    The seed set (``tables/seed``, completed in place on first use) for every scenario without
    configuration overrides; S5-lit's own set (terminal cost none) built once into the cache.
    """
    from uqh_empc.runtime import load_tables
    from uqh_empc.table_cache import seed_tables, tables_for

    config = scenario_config(name)
    return load_tables(seed_tables() if config == scenario_config("S1") else tables_for(config))


EXPLICIT_STATE_TOL = 1e-4  # rad, m (section 8 / issue 6)
EXPLICIT_CI_RUNS = (("S1", 0), ("S4", 0), ("S5", 0))
"""Explicit runs in CI's seed-set job (``python -m pytest -m seedset``); the rest are slow."""
EXPLICIT_SLOW_RUNS = tuple((n, s) for n in SCENARIO_NAMES for s in SEEDS if (n, s) not in EXPLICIT_CI_RUNS)


@functools.lru_cache(maxsize=None)
def run_explicit(name: str, seed: int):
    result = simulate(name, "explicit", seed=seed, tables=_explicit_tables(name))
    return result, evaluate(result)


def check_explicit(name: str, seed: int) -> None:
    """Section 8 with the explicit controller (the runtime's Controller on the seed tables)."""
    check(name, seed, run_explicit)


@pytest.mark.seedset
@pytest.mark.parametrize(("name", "seed"), EXPLICIT_CI_RUNS)
def test_explicit_scenario_criteria(name, seed):
    check_explicit(name, seed)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), EXPLICIT_SLOW_RUNS)
def test_explicit_scenario_criteria_all_seeds(name, seed):
    check_explicit(name, seed)


def check_explicit_matches_online(name: str, seed: int) -> None:
    explicit = run_explicit(name, seed)[0].log
    online = run(name, seed)[0].log
    assert np.max(np.abs(explicit.x[:, :8] - online.x[:, :8])) <= EXPLICIT_STATE_TOL
    differ = np.flatnonzero(explicit.mode_att != online.mode_att)
    # mode sequences agree except at exact cell-boundary ties of the filtered rates
    for k in differ:
        rates = online.x_hat[k, [1, 3]]
        assert np.min(np.abs(np.abs(rates) - 0.01)) <= 1e-9, (name, k)


@pytest.mark.seedset
@pytest.mark.parametrize(("name", "seed"), [r for r in EXPLICIT_CI_RUNS if r[0] != "S0"])
def test_explicit_matches_online(name, seed):
    check_explicit_matches_online(name, seed)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["S2", "S3", "S5-lit", "S5-stress"])
def test_explicit_matches_online_other_scenarios(name):
    check_explicit_matches_online(name, 0)


ACTIVE_SET_STATE_TOL = 1e-9
"""Largest state difference (rad, m) between the explicit controller on the active-set tables and
the online one over a whole run (issue 23: "as today"; the laws tables give the same)."""


@functools.lru_cache(maxsize=None)
def run_active_set(name: str, seed: int):
    from uqh_empc.runtime import load_tables
    from uqh_empc.table_cache import seed_tables

    return simulate(name, "explicit", seed=seed, tables=load_tables(seed_tables(), "active-set"))


@pytest.mark.seedset
@pytest.mark.parametrize("name", ["S1", "S2", "S3", "S4", "S5"])
def test_active_set_tables_match_the_online_controller(name):
    """S1-S5 with the active-set tables: the states equal the online controller's within 1e-9 and the
    attitude modes are the same at every tick (no tie is met at this tolerance)."""
    explicit, online = run_active_set(name, 0).log, run(name, 0)[0].log
    assert np.max(np.abs(explicit.x[:, :8] - online.x[:, :8])) <= ACTIVE_SET_STATE_TOL
    assert np.array_equal(explicit.mode_att, online.mode_att) and np.array_equal(explicit.mode_alt, online.mode_alt)
