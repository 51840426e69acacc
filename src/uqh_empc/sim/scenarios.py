"""The scenarios of section 7 (the paper's Figs. 4-8 and three checks) and the closed-loop runner.

Common setup: start at rest at ``x = y = 0``, the attitude references 0, the Kalman filters
start at the first measurement with ``d = 0``. "Attitude only" runs the altitude loop off
with ``U1 = m g`` (z may drift; no ground is modelled).

=========  =====================================================================  =====
name       setup                                                                  T (s)
=========  =====================================================================  =====
S0         S4 with a steady jet (1-cos onset at 5 s), no turbulence, no sensor
           noise, sonar quantisation kept, AHRS quantisation off (see
           ``docs/decisions.md``): offset-free check                               30
S1         attitude only; phi0 = 0.1, theta0 = -0.1, psi0 = 0.05 rad               15
S2         both loops; z0 = 0.8 m, z_r = 1 m; phi0 = 0.05, theta0 = -0.05          15
S3         attitude only; level; jet + Dryden, t_on = 5 s                          30
S4         both loops; z0 = z_r = 1 m; jet + Dryden, t_on = 5 s                    30
S5         both loops; phi0 = 0.6 rad, z0 = z_r = 1 m                              12
S5-lit     S5 with ``terminal_cost = "none"`` (the paper literally)                12
S5-stress  S5 with phi0 = 1.0 rad                                                  12
=========  =====================================================================  =====
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uqh_empc.config import Config, config_from_dict, seed_config
from uqh_empc.runtime import Controller
from uqh_empc.sim.plant import Plant, PlantSettings
from uqh_empc.sim.result import SimulationLog, SimulationResult
from uqh_empc.sim.sensors import Sensors, SensorSettings
from uqh_empc.sim.wind import AeroSettings, WindSettings, aero_disturbance, wind_series

__all__ = ["Scenario", "SCENARIOS", "SCENARIO_NAMES", "scenario", "scenario_config", "simulate", "ControllerFactory"]

ControllerFactory = Callable[[Config, bool], Any]
"""``factory(config, altitude) -> controller`` with ``set_reference`` and ``step`` (a :class:`Controller`)."""


def _merge(base: Mapping, override: Mapping) -> dict:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    Attributes
    ----------
    name : str
    description : str
    duration : float
        Simulated time T (s); ticks ``t_k = k Ts`` for ``k = 0..T/Ts``.
    altitude_loop : bool
        Run the altitude MPC (False: ``U1 = m g``).
    phi0, theta0, psi0 : float
        Initial angles (rad); all rates start at 0.
    z0 : float
        Initial altitude (m).
    z_ref : float
        Altitude set-point (m).
    wind : WindSettings or None
        The gust (None: calm air).
    sensors : SensorSettings
        Sensor noise and quantisation.
    config_overrides : mapping
        Keys of :func:`uqh_empc.config.config_from_dict` applied on top of the base configuration.
    """

    name: str
    description: str
    duration: float
    altitude_loop: bool
    phi0: float = 0.0
    theta0: float = 0.0
    psi0: float = 0.0
    z0: float = 1.0
    z_ref: float = 1.0
    wind: WindSettings | None = None
    sensors: SensorSettings = field(default_factory=SensorSettings)
    config_overrides: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("duration", "phi0", "theta0", "psi0", "z0", "z_ref"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"Scenario.{name} must be finite; got {value!r}")
            object.__setattr__(self, name, value)
        if self.duration <= 0.0:
            raise ValueError(f"Scenario.duration must be > 0; got {self.duration!r}")

    @property
    def x0(self) -> np.ndarray:
        """Initial plant state ``(12,)``."""
        x = np.zeros(12)
        x[0], x[2], x[4], x[6] = self.phi0, self.theta0, self.psi0, self.z0
        return x


_GUST = WindSettings()
_JET = WindSettings(turbulence=False)

SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario("S0", "offset-free check: S4 with a steady jet, no turbulence, no sensor noise", 30.0, True,
                 wind=_JET, sensors=SensorSettings(noise=False, quantize_angles=False)),
        Scenario("S1", "Fig. 4: attitude, no wind", 15.0, False, phi0=0.1, theta0=-0.1, psi0=0.05),
        Scenario("S2", "Fig. 5: hover, no wind", 15.0, True, phi0=0.05, theta0=-0.05, z0=0.8),
        Scenario("S3", "Fig. 6: attitude + gust", 30.0, False, wind=_GUST),
        Scenario("S4", "Fig. 7: hover + gust", 30.0, True, wind=_GUST),
        Scenario("S5", "Fig. 8: aggressive roll", 12.0, True, phi0=0.6),
        Scenario("S5-lit", "S5 with terminal_cost = none (the paper literally)", 12.0, True, phi0=0.6,
                 config_overrides={"terminal_cost": "none"}),
        Scenario("S5-stress", "S5 with phi0 = 1.0 rad (U1 saturates)", 12.0, True, phi0=1.0),
    )
}  # fmt: skip
"""Every scenario by name."""

SCENARIO_NAMES = tuple(SCENARIOS)
"""Scenario names in their canonical order."""


def scenario(name: str | Scenario) -> Scenario:
    """The scenario called ``name`` (a :class:`Scenario` is returned unchanged).

    Raises
    ------
    ValueError
        If there is no such scenario (the message lists the known names).
    """
    if isinstance(name, Scenario):
        return name
    try:
        return SCENARIOS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIO_NAMES)}") from None


def scenario_config(scn: str | Scenario, base: Config | None = None) -> Config:
    """The configuration a scenario runs with: ``base`` (default: the seed) plus its overrides."""
    scn = scenario(scn)
    base = seed_config() if base is None else base
    if not scn.config_overrides:
        return base
    return config_from_dict(_merge(base.to_dict(), scn.config_overrides), source=f"<scenario {scn.name}>")


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    return int(seed)


def _explicit_controller(tables, config: Config, altitude: bool, backend: str = "numpy"):
    if tables is None:
        raise ValueError("tables must be given for controller='explicit' (a table set or its directory)")
    if isinstance(tables, (str, Path)):
        from uqh_empc import runtime

        load = getattr(runtime, "load_tables", None)
        if load is None:
            raise ValueError("explicit tables are not available yet: use controller='online'")
        tables = load(tables)
    if tables.config != config:
        raise ValueError("the table set was built from another configuration than this scenario's")
    return Controller(tables, altitude=altitude, backend=backend)


def _make_controller(controller, tables, config: Config, altitude: bool):
    if controller == "online":
        return Controller.online(config, altitude=altitude), "online"
    if controller == "explicit":
        return _explicit_controller(tables, config, altitude), "explicit"
    if controller == "explicit-c":
        return _explicit_controller(tables, config, altitude, backend="native"), "explicit-c"
    if callable(controller):
        return controller(config, altitude), getattr(controller, "__name__", type(controller).__name__)
    raise ValueError(
        f"controller must be 'online', 'explicit', 'explicit-c' or a factory callable; got {controller!r}")


def simulate(
    scn: str | Scenario,
    controller: str | ControllerFactory = "online",
    *,
    seed: int = 0,
    tables=None,
    config: Config | None = None,
    plant: PlantSettings | None = None,
    aero: AeroSettings | None = None,
    sensors: SensorSettings | None = None,
) -> SimulationResult:
    """Run one scenario in closed loop.

    Parameters
    ----------
    scn : str or Scenario
        A name of :data:`SCENARIOS` or a custom :class:`Scenario`.
    controller : {"online", "explicit", "explicit-c"} or callable
        ``"online"``: :meth:`Controller.online`; ``"explicit"``: :class:`Controller` on
        ``tables``; ``"explicit-c"``: the same with ``backend="native"`` (the C tick); a callable ``factory(config, altitude)`` returns any object with
        ``set_reference`` and ``step`` (e.g. a :class:`Controller`).
    seed : int
        Seeds the wind and the sensors (independent streams of ``SeedSequence(seed)``).
    tables : table set or path, optional
        For ``controller="explicit"`` (a path is loaded with ``uqh_empc.runtime.load_tables``);
        its configuration must equal the scenario's.
    config : Config, optional
        Base configuration (default: the seed), before the scenario's overrides.
    plant, aero, sensors : optional
        Plant, aerodynamic and sensor settings (defaults: the spec's; the sensors default
        to the scenario's).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        On an unknown scenario, a bad seed, a missing or mismatched table set.
    """
    scn = scenario(scn)
    seed = _check_seed(seed)
    cfg = scenario_config(scn, config)
    ctrl, name = _make_controller(controller, tables, cfg, scn.altitude_loop)
    ctrl.set_reference(phi=0.0, theta=0.0, psi=0.0, z=scn.z_ref)
    params, Ts = cfg.params, cfg.Ts
    n = int(round(scn.duration / Ts)) + 1
    wind_rng, sensor_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    wind = wind_series(scn.wind, n, Ts, wind_rng) if scn.wind is not None else np.zeros((n, 3))
    sense = Sensors(scn.sensors if sensors is None else sensors, Ts, sensor_rng)
    body = Plant(params, scn.x0, Ts, plant)
    aero = AeroSettings() if aero is None else aero
    models = {
        loop: [ctrl.mode_model(loop, j) for j in range(1, cfg.loop(loop).n_modes + 1)]
        for loop in ("attitude", "altitude")
    } if hasattr(ctrl, "mode_model") else None  # fmt: skip

    rec = _Recorder(n)
    for k in range(n):
        x = body.state
        W = aero_disturbance(wind[k], x, params, aero) if scn.wind is not None else np.zeros(6)
        z_accel = float(body.derivative(W)[7])
        measurement = sense.measure(x, body.gyro_rates, z_accel)
        command = ctrl.step(measurement)
        rec.record(k, k * Ts, x, W, wind[k], scn.z_ref, measurement, command, models)
        body.step(command.U, W)
    clip_counts = {loop: np.array(v) for loop, v in getattr(ctrl, "clip_counts", {}).items()}
    return SimulationResult(
        scenario=scn.name,
        seed=seed,
        controller=name,
        config=cfg,
        altitude_loop=scn.altitude_loop,
        log=rec.log(),
        clip_counts=clip_counts,
    )


class _Recorder:
    """Preallocated per-tick arrays, filled by :meth:`record`."""

    SHAPES = {
        "t": (), "x": (12,), "W": (6,), "wind": (3,), "z_ref": (), "U": (4,), "U_cmd": (4,), "u_mpc": (4,),
        "u_lo": (4,), "u_hi": (4,), "eps_att": (), "eps_alt": (), "x_hat": (6,), "z_hat": (2,), "d_hat": (4,),
        "iota": (), "theta_att": (12,), "theta_alt": (5,), "measurement": (8,),
    }  # fmt: skip
    INTS = ("mode_att", "mode_alt", "status", "status_att", "status_alt", "region_att", "region_alt")
    BOOLS = {"clipped_att": (12,), "clipped_alt": (5,)}

    def __init__(self, n: int) -> None:
        self.a = {name: np.full((n, *shape), np.nan) for name, shape in self.SHAPES.items()}
        self.a.update({name: np.zeros(n, dtype=np.int64) for name in self.INTS})
        self.a.update({name: np.zeros((n, *shape), dtype=bool) for name, shape in self.BOOLS.items()})

    def record(self, k, t, x, W, wind, z_ref, m, c, models) -> None:
        a = self.a
        a["t"][k], a["x"][k], a["W"][k], a["wind"][k], a["z_ref"][k] = t, x, W, wind, z_ref
        a["measurement"][k] = (m.phi, m.theta, m.psi, m.phi_dot, m.theta_dot, m.psi_dot, m.z_accel,
                               np.nan if m.sonar is None else m.sonar)  # fmt: skip
        a["U"][k] = c.U
        for name in ("U_cmd", "eps_att", "eps_alt", "theta_att", "theta_alt", "clipped_att", "clipped_alt"):
            value = getattr(c, name, None)
            if value is not None:
                a[name][k] = value
        for name in self.INTS:
            a[name][k] = int(getattr(c, name, -1 if name.startswith("region") else 0))
        if hasattr(c, "u_mpc_att"):
            a["u_mpc"][k] = (c.du1_mpc, *c.u_mpc_att)
        if models is not None and c.mode_att:
            att = models["attitude"][c.mode_att - 1]
            a["u_lo"][k, 1:], a["u_hi"][k, 1:] = att.u_min, att.u_max
            if c.mode_alt:
                alt = models["altitude"][c.mode_alt - 1]
                a["u_lo"][k, 0], a["u_hi"][k, 0] = alt.u_min[0], alt.u_max[0]
        e = getattr(c, "estimate", None)
        if e is not None:
            a["x_hat"][k], a["z_hat"][k], a["d_hat"][k], a["iota"][k] = e.attitude, e.altitude[:2], e.d, e.iota

    def log(self) -> SimulationLog:
        return SimulationLog(**self.a)
