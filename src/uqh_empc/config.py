"""The configuration: every number of the formulation, frozen, loadable from TOML.

stdlib (:mod:`tomllib`) and numpy only, so that the numpy-only runtime can rebuild the
configuration stored in a table manifest.

- :func:`seed_config` is the paper's configuration (``physics-and-mpc.md``, D-1..D-24).
- :func:`load_config` reads a TOML file whose keys override any part of it.
- :meth:`Config.to_dict` / :func:`config_from_dict` round-trip exactly through JSON.

Every TOML key is documented in ``docs/configuration.md``. Derived defaults are resolved
when a configuration is built: ``rho_eps`` (``1e3 * max diag Q``, D-19), the attitude input
bounds (from ``params`` and ``paper_literal_bounds``, D-5), the altitude tilt factors
``c`` (D-12) and the altitude input bounds (section 3). Given explicitly, they win.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from uqh_empc import limits
from uqh_empc.loops import ALTITUDE, ATTITUDE, Loop
from uqh_empc.params import QuadrotorParams
from uqh_empc.switching import PAPER_EDGES, PAPER_POINTS, RateGrid, RateGridError

__all__ = [
    "ConfigError",
    "AttitudeConfig",
    "AltitudeConfig",
    "AttitudeEstimatorConfig",
    "AltitudeEstimatorConfig",
    "EstimatorConfig",
    "Config",
    "seed_config",
    "load_config",
    "config_from_dict",
    "PAPER_LITERAL_U23_MAX",
]

PAPER_LITERAL_U23_MAX = 9.818
"""The paper's printed, unreachable bound on ``|U2|``, ``|U3|`` (N), used with ``paper_literal_bounds``."""

PSD_RELATIVE_TOLERANCE = 1e-12
"""A weight matrix is positive semidefinite when its smallest eigenvalue is at least
``-PSD_RELATIVE_TOLERANCE * max |eigenvalue|``."""

RHO_EPS_FACTOR = 1e3
"""Default ``rho_eps = RHO_EPS_FACTOR * max diag Q`` (D-19)."""

DISCRETIZATIONS = ("zoh", "euler")
TERMINAL_COSTS = ("lq", "none")


class ConfigError(ValueError):
    """A bad configuration value; the one-line message names the file, the key and the problem.

    Attributes
    ----------
    source : str or None
        File (or other origin) of the configuration.
    key : str
        Dotted path of the offending key (empty for file-level problems).
    problem : str
        What is wrong.
    """

    def __init__(self, key: str, problem: str, source: str | None = None) -> None:
        self.key = key
        self.problem = problem
        self.source = source
        parts = [p for p in (source, key) if p]
        super().__init__(": ".join([*parts, problem]))

    def __reduce__(self):
        return (type(self), (self.key, self.problem, self.source))

    def within(self, prefix: str, source: str | None) -> ConfigError:
        """The same error with ``prefix`` prepended to the key and ``source`` set."""
        key = ".".join(k for k in (prefix, self.key) if k)
        return ConfigError(key, self.problem, source if source is not None else self.source)


class FrozenMap(Mapping):
    """A read-only, ordered, hashable and picklable ``{name: value}`` mapping."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping | None = None) -> None:
        self._data = dict(data or {})

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __hash__(self) -> int:
        return hash(tuple(self._data.items()))

    def __repr__(self) -> str:
        return f"FrozenMap({self._data!r})"

    def __getstate__(self):
        return self._data

    def __setstate__(self, state) -> None:
        self._data = dict(state)


# --------------------------------------------------------------------------------------------
# value checks shared by the dataclasses (they raise ConfigError with a relative key)


def _type_name(value: Any) -> str:
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "array"
    if isinstance(value, Mapping):
        return "table"
    return type(value).__name__


def _real(key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(key, f"must be a number; got {_type_name(value)} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(key, f"must be finite; got {value!r}")
    return value


def _positive(key: str, value: Any) -> float:
    value = _real(key, value)
    if not value > 0.0:
        raise ConfigError(key, f"must be > 0; got {value!r}")
    return value


def _nonnegative(key: str, value: Any) -> float:
    value = _real(key, value)
    if value < 0.0:
        raise ConfigError(key, f"must be >= 0; got {value!r}")
    return value


def _integer(key: str, value: Any, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ConfigError(key, f"must be an integer; got {_type_name(value)} {value!r}")
    if value < minimum:
        raise ConfigError(key, f"must be >= {minimum}; got {value}")
    if maximum is not None and value > maximum:
        raise ConfigError(key, f"must be <= {maximum} (uqh_empc.limits); got {value}")
    return int(value)


def _choice(key: str, value: Any, options: tuple[str, ...]) -> str:
    if not isinstance(value, str):
        raise ConfigError(key, f"must be a string, one of {list(options)}; got {_type_name(value)} {value!r}")
    if value not in options:
        raise ConfigError(key, f"must be one of {list(options)}; got {value!r}")
    return value


def _weight(key: str, value: Any, n: int) -> np.ndarray:
    """A symmetric positive semidefinite ``(n, n)`` weight, read-only."""
    try:
        matrix = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(key, f"must be a real ({n}, {n}) matrix; got {_type_name(value)}") from None
    if matrix.shape != (n, n):
        raise ConfigError(key, f"must have shape ({n}, {n}); got {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ConfigError(key, "must be finite")
    if not np.array_equal(matrix, matrix.T):
        raise ConfigError(key, "must be symmetric")
    diagonal = np.diag(matrix)
    if np.any(diagonal < 0.0):
        i = int(np.flatnonzero(diagonal < 0.0)[0])
        raise ConfigError(key, f"weights must be non-negative; diagonal entry {i} is {diagonal[i]!r}")
    if np.count_nonzero(matrix - np.diag(diagonal)):
        eigs = np.linalg.eigvalsh(matrix)
        if eigs[0] < -PSD_RELATIVE_TOLERANCE * max(abs(eigs[0]), abs(eigs[-1])):
            raise ConfigError(key, f"weights must be positive semidefinite; smallest eigenvalue is {eigs[0]:.6g}")
    matrix.setflags(write=False)
    return matrix


def _interval(key: str, value: Any, *, strict: bool = False) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ConfigError(key, f"must be a pair [lo, hi] of numbers; got {_type_name(value)} {value!r}")
    lo, hi = _real(key, value[0]), _real(key, value[1])
    if lo > hi or (strict and lo == hi):
        relation = ">=" if strict else ">"
        raise ConfigError(key, f"lo > hi is not allowed: lo = {lo!r} {relation} hi = {hi!r}")
    return lo, hi


def _intervals(key: str, value: Any, allowed: tuple[str, ...], *, required: bool, strict: bool = False):
    """An ordered, read-only ``{name: (lo, hi)}`` over ``allowed`` names (in ``allowed`` order)."""
    if not isinstance(value, Mapping):
        raise ConfigError(key, f"must be a table of name = [lo, hi]; got {_type_name(value)}")
    for name in value:
        if name not in allowed:
            raise ConfigError(f"{key}.{name}", f"unknown key (known: {', '.join(allowed)})")
    if required:
        missing = [name for name in allowed if name not in value]
        if missing:
            raise ConfigError(f"{key}.{missing[0]}", "is missing")
    out = {name: _interval(f"{key}.{name}", value[name], strict=strict) for name in allowed if name in value}
    return FrozenMap(out)


def _intervals_dict(mapping: Mapping[str, tuple[float, float]]) -> dict[str, list[float]]:
    return {name: [lo, hi] for name, (lo, hi) in mapping.items()}


# --------------------------------------------------------------------------------------------
# the configuration objects


@dataclass(frozen=True, eq=False)
class _LoopConfig:
    """Fields shared by both loops (validated in ``__post_init__``)."""

    LOOP: ClassVar[Loop]

    p: int
    m: int
    Q: np.ndarray
    R_u: np.ndarray
    R_du: np.ndarray
    rho_eps: float
    soft_bounds: Mapping[str, tuple[float, float]]
    box: Mapping[str, tuple[float, float]]
    hysteresis: float

    def __post_init__(self) -> None:
        loop = self.LOOP
        p = _integer("p", self.p, 1, limits.MAX_PREDICTION_HORIZON)
        m = _integer("m", self.m, 1, limits.MAX_CONTROL_HORIZON)
        if m > p:
            raise ConfigError("m", f"control horizon m = {m} must not exceed the prediction horizon p = {p} (p < m)")
        set_ = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731
        set_("p", p)
        set_("m", m)
        set_("Q", _weight("Q", self.Q, loop.n_x))
        set_("R_u", _weight("R_u", self.R_u, loop.n_u))
        set_("R_du", _weight("R_du", self.R_du, loop.n_u))
        set_("rho_eps", _positive("rho_eps", self.rho_eps))
        set_("soft_bounds", _intervals("soft_bounds", self.soft_bounds, loop.state_names, required=False))
        box_names = loop.state_names + loop.disturbance_names
        set_("box", _intervals("box", self.box, box_names, required=True))
        set_("hysteresis", _nonnegative("hysteresis", self.hysteresis))

    @property
    def soft_lo(self) -> np.ndarray:
        """Lower soft state bounds, ``(n_x,)``, ``-inf`` where unbounded."""
        return np.array([self.soft_bounds.get(n, (-math.inf, math.inf))[0] for n in self.LOOP.state_names])

    @property
    def soft_hi(self) -> np.ndarray:
        """Upper soft state bounds, ``(n_x,)``, ``+inf`` where unbounded."""
        return np.array([self.soft_bounds.get(n, (-math.inf, math.inf))[1] for n in self.LOOP.state_names])

    def _common_dict(self) -> dict[str, Any]:
        return {
            "p": self.p,
            "m": self.m,
            "Q": self.Q.tolist(),
            "R_u": self.R_u.tolist(),
            "R_du": self.R_du.tolist(),
            "rho_eps": self.rho_eps,
            "hysteresis": self.hysteresis,
            "soft_bounds": {
                name: list(self.soft_bounds[name]) if name in self.soft_bounds else []
                for name in self.LOOP.state_names
            },
            "box": _intervals_dict(self.box),
        }


@dataclass(frozen=True, eq=False)
class AttitudeConfig(_LoopConfig):
    """Attitude MPC settings (sections 2, 5; one set shared by the modes j = 1..9).

    Attributes
    ----------
    p, m : int
        Prediction and control horizons (``1 <= m <= p``).
    Q : (6, 6) ndarray
        State weight (D-15: ``2e4 I6``).
    R_u, R_du : (3, 3) ndarray
        Input and input-increment weights.
    rho_eps : float
        Slack weight (D-19).
    soft_bounds : mapping of str to (float, float)
        Soft bounds on predicted states, by state name (absent = unbounded).
    box : mapping of str to (float, float)
        Parameter box of the states and disturbances (section 5.8); the ``U*_prev``
        box is ``input_bounds`` and the rate box is intersected with each mode's cell.
    hysteresis : float
        Switching band (rad/s).
    input_bounds : mapping of str to (float, float)
        Hard bounds of ``U2``, ``U3``, ``U4`` (D-5).
    grid : RateGrid
        Switching cells and linearisation points (D-8).
    """

    LOOP: ClassVar[Loop] = ATTITUDE

    input_bounds: Mapping[str, tuple[float, float]]
    grid: RateGrid

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(
            self,
            "input_bounds",
            _intervals("input_bounds", self.input_bounds, ATTITUDE.input_names, required=True, strict=True),
        )
        if not isinstance(self.grid, RateGrid):
            raise ConfigError("grid", f"must be a RateGrid; got {_type_name(self.grid)}")
        for axis in ("phi_dot", "theta_dot"):
            lo, hi = self.box[axis]
            for edge in self.grid.edges:
                if not lo < edge < hi:
                    raise ConfigError(
                        "grid.edges",
                        f"edge {edge!r} must lie strictly inside the box.{axis} range [{lo!r}, {hi!r}]",
                    )

    @property
    def u_min(self) -> np.ndarray:
        """Lower input bounds ``(3,)``."""
        return np.array([self.input_bounds[n][0] for n in ATTITUDE.input_names])

    @property
    def u_max(self) -> np.ndarray:
        """Upper input bounds ``(3,)``."""
        return np.array([self.input_bounds[n][1] for n in ATTITUDE.input_names])

    @property
    def n_modes(self) -> int:
        """Number of attitude modes."""
        return self.grid.n_modes

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable form (the TOML ``[attitude]`` table)."""
        out = self._common_dict()
        out["input_bounds"] = _intervals_dict(self.input_bounds)
        out["grid"] = {
            "edges": list(self.grid.edges),
            "points": list(self.grid.points),
            "numbering": [list(pair) for pair in self.grid.numbering],
        }
        return out


@dataclass(frozen=True, eq=False)
class AltitudeConfig(_LoopConfig):
    """Altitude MPC settings (sections 3, 5; modes j = 1 level, j = 2 tilted).

    Attributes
    ----------
    p, m, Q (3, 3), R_u (1, 1), R_du (1, 1), rho_eps, soft_bounds, box, hysteresis
        As for :class:`AttitudeConfig`; ``hysteresis`` in rad on the tilt.
    tilt_limit : float
        Mode 1 iff ``|phi|, |theta| <= tilt_limit`` (rad).
    c : (float, float)
        Tilt factor ``cos(phi) cos(theta)`` of each mode's model (D-12).
    input_bounds : ((float, float), (float, float))
        Hard bounds of ``dU1`` per mode (section 3).
    u1_ff_min_cos : float
        Floor of ``cos(phi) cos(theta)`` in ``U1_ff = m g / max(c, floor)`` (D-11).
    iota_clamp : float
        Anti-windup clamp of the integral state ``|iota|`` (m s).
    """

    LOOP: ClassVar[Loop] = ALTITUDE
    N_MODES: ClassVar[int] = 2

    tilt_limit: float
    c: tuple[float, float]
    input_bounds: tuple[tuple[float, float], tuple[float, float]]
    u1_ff_min_cos: float
    iota_clamp: float

    def __post_init__(self) -> None:
        super().__post_init__()
        tilt = _positive("tilt_limit", self.tilt_limit)
        if not tilt < math.pi / 2:
            raise ConfigError("tilt_limit", f"must be < pi/2; got {tilt!r}")
        object.__setattr__(self, "tilt_limit", tilt)
        c = self._per_mode("c", self.c)
        for j, value in enumerate(c):
            value = _positive(f"c[{j}]", value)
            if value > 1.0:
                raise ConfigError(f"c[{j}]", f"must lie in (0, 1]; got {value!r}")
        object.__setattr__(self, "c", tuple(float(v) for v in c))
        bounds = self._per_mode("input_bounds", self.input_bounds)
        object.__setattr__(
            self,
            "input_bounds",
            tuple(_interval(f"input_bounds[{j}]", b, strict=True) for j, b in enumerate(bounds)),
        )
        floor = _positive("u1_ff_min_cos", self.u1_ff_min_cos)
        if floor > 1.0:
            raise ConfigError("u1_ff_min_cos", f"must lie in (0, 1]; got {floor!r}")
        object.__setattr__(self, "u1_ff_min_cos", floor)
        object.__setattr__(self, "iota_clamp", _positive("iota_clamp", self.iota_clamp))

    def _per_mode(self, key: str, value: Any) -> tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(key, f"must be an array with one entry per mode; got {_type_name(value)}")
        if len(value) != self.N_MODES:
            raise ConfigError(key, f"must have {self.N_MODES} entries (one per altitude mode); got {len(value)}")
        return tuple(value)

    @property
    def n_modes(self) -> int:
        """Number of altitude modes (2)."""
        return self.N_MODES

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable form (the TOML ``[altitude]`` table)."""
        out = self._common_dict()
        out.update(
            tilt_limit=self.tilt_limit,
            c=list(self.c),
            input_bounds=[list(b) for b in self.input_bounds],
            u1_ff_min_cos=self.u1_ff_min_cos,
            iota_clamp=self.iota_clamp,
        )
        return out


@dataclass(frozen=True)
class _SigmaConfig:
    """A set of strictly positive standard deviations."""

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _positive(f.name, getattr(self, f.name)))

    def to_dict(self) -> dict[str, float]:
        """Plain ``{name: sigma}`` mapping."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class AttitudeEstimatorConfig(_SigmaConfig):
    """Standard deviations of the attitude Kalman filters (section 5.7).

    Attributes
    ----------
    process_angle, process_rate, process_d : float
        Process noise per step on the angles (rad), rates (rad/s) and disturbances (rad/s^2).
    meas_angle : float
        Roll and pitch measurement noise (rad).
    meas_psi : float
        Yaw measurement noise (rad).
    meas_rate : float
        Gyro noise (rad/s).
    """

    process_angle: float = 1e-4
    process_rate: float = 1e-3
    process_d: float = 0.02
    meas_angle: float = 0.0087
    meas_psi: float = 0.0175
    meas_rate: float = 0.0055


@dataclass(frozen=True)
class AltitudeEstimatorConfig(_SigmaConfig):
    """Standard deviations of the altitude Kalman filter (section 5.7).

    Attributes
    ----------
    process_z, process_w, process_d : float
        Process noise per step on z (m), z_dot (m/s) and d_z (m/s^2).
    meas_accel : float
        Vertical-acceleration measurement noise (m/s^2).
    meas_sonar : float
        Sonar range noise (m).
    """

    process_z: float = 1e-4
    process_w: float = 1e-3
    process_d: float = 0.02
    meas_accel: float = 0.05
    meas_sonar: float = 0.01


@dataclass(frozen=True)
class EstimatorConfig:
    """Both loops' estimator noise levels."""

    attitude: AttitudeEstimatorConfig = AttitudeEstimatorConfig()
    altitude: AltitudeEstimatorConfig = AltitudeEstimatorConfig()

    def to_dict(self) -> dict[str, dict[str, float]]:
        """Plain JSON-serialisable form (the TOML ``[estimator]`` table)."""
        return {"attitude": self.attitude.to_dict(), "altitude": self.altitude.to_dict()}


@dataclass(frozen=True, eq=False)
class Config:
    """The complete configuration of the switching MPC (frozen; compare with ``==``).

    Attributes
    ----------
    params : QuadrotorParams
        Table 2.
    Ts : float
        Control sample time (s).
    discretization : {"zoh", "euler"}
        Discretisation of the prediction and estimator models (D-13).
    terminal_cost : {"lq", "none"}
        LQ terminal cost of D-16, or none (the paper literally).
    paper_literal_bounds : bool
        Whether the attitude input bounds were derived with the paper's 9.818 N.
    attitude : AttitudeConfig
    altitude : AltitudeConfig
    estimator : EstimatorConfig
    """

    params: QuadrotorParams
    Ts: float
    discretization: str
    terminal_cost: str
    paper_literal_bounds: bool
    attitude: AttitudeConfig
    altitude: AltitudeConfig
    estimator: EstimatorConfig

    def __post_init__(self) -> None:
        checks = (
            ("params", QuadrotorParams),
            ("attitude", AttitudeConfig),
            ("altitude", AltitudeConfig),
            ("estimator", EstimatorConfig),
        )
        for name, cls in checks:
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(name, f"must be a {cls.__name__}; got {type(getattr(self, name)).__name__}")
        object.__setattr__(self, "Ts", _positive("Ts", self.Ts))
        _choice("discretization", self.discretization, DISCRETIZATIONS)
        _choice("terminal_cost", self.terminal_cost, TERMINAL_COSTS)
        if not isinstance(self.paper_literal_bounds, bool):
            raise ConfigError("paper_literal_bounds", f"must be a boolean; got {_type_name(self.paper_literal_bounds)}")
        object.__setattr__(self, "_canonical", json.dumps(self.to_dict(), sort_keys=True))

    def loop(self, name: str) -> AttitudeConfig | AltitudeConfig:
        """The loop settings named ``"attitude"`` or ``"altitude"``."""
        if name == "attitude":
            return self.attitude
        if name == "altitude":
            return self.altitude
        raise ValueError(f"loop must be 'attitude' or 'altitude'; got {name!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable dict of every setting (exact floats; the TOML key layout)."""
        return {
            "Ts": self.Ts,
            "discretization": self.discretization,
            "terminal_cost": self.terminal_cost,
            "paper_literal_bounds": self.paper_literal_bounds,
            "params": self.params.to_dict(),
            "attitude": self.attitude.to_dict(),
            "altitude": self.altitude.to_dict(),
            "estimator": self.estimator.to_dict(),
        }

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Config):
            return NotImplemented
        return self._canonical == other._canonical  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash(self._canonical)  # type: ignore[attr-defined]


# --------------------------------------------------------------------------------------------
# reading nested dicts (TOML or to_dict output) with dotted-key errors


class _Table:
    """One table of the input; tracks which keys were read so unknown keys are reported."""

    def __init__(self, data: Any, path: str) -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(path, f"must be a table; got {_type_name(data)}")
        self.data = data
        self.path = path
        self.known: list[str] = []

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def get(self, name: str, default: Any = None) -> Any:
        self.known.append(name)
        return self.data.get(name, default)

    def has(self, name: str) -> bool:
        return name in self.data

    def table(self, name: str) -> _Table:
        return _Table(self.get(name, {}), self.key(name))

    def finish(self) -> None:
        for name in self.data:
            if name not in self.known:
                raise ConfigError(self.key(name), f"unknown key (known keys here: {', '.join(self.known)})")


def _build(cls, path: str, **kwargs):
    """Construct ``cls(**kwargs)``, prefixing the key of any ConfigError with ``path``."""
    try:
        return cls(**kwargs)
    except ConfigError as exc:
        raise exc.within(path, None) from None
    except RateGridError as exc:
        raise ConfigError(f"{path}.grid.{exc.field}", exc.problem) from None


def _read_params(table: _Table) -> QuadrotorParams:
    defaults = QuadrotorParams()
    values = {f.name: _positive(table.key(f.name), table.get(f.name, getattr(defaults, f.name))) for f in fields(defaults)}
    table.finish()
    try:
        return QuadrotorParams(**values)
    except ValueError as exc:
        raise ConfigError(table.key("U1max"), str(exc).replace("QuadrotorParams.U1max ", "")) from None


def _read_weight(table: _Table, name: str, default: float, n: int) -> np.ndarray:
    value = table.get(name, default)
    key = table.key(name)
    if isinstance(value, bool):
        raise ConfigError(key, "must be a number, a list or a matrix; got boolean")
    if isinstance(value, (int, float)):
        return np.eye(n) * _real(key, value)
    if isinstance(value, (list, tuple)) and value and all(not isinstance(v, (list, tuple)) for v in value):
        if len(value) != n:
            raise ConfigError(key, f"as a diagonal must have {n} entries; got {len(value)}")
        return np.diag([_real(key, v) for v in value])
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, (list, tuple)) for v in value):
        rows = [[_real(key, v) for v in row] for row in value]
        if any(len(row) != n for row in rows) or len(rows) != n:
            raise ConfigError(key, f"as a matrix must be {n} x {n}")
        return np.array(rows)
    raise ConfigError(
        key, f"must be a number (times I), a list of {n} numbers (diagonal) or a {n} x {n} matrix; got {_type_name(value)}"
    )


def _read_soft_bounds(table: _Table, defaults: dict[str, tuple[float, float]], names: tuple[str, ...]):
    raw = table.get("soft_bounds", {})
    key = table.key("soft_bounds")
    if not isinstance(raw, Mapping):
        raise ConfigError(key, f"must be a table of name = [lo, hi]; got {_type_name(raw)}")
    merged: dict[str, Any] = {name: list(b) for name, b in defaults.items()}
    for name, value in raw.items():
        if name not in names:
            raise ConfigError(f"{key}.{name}", f"unknown key (known: {', '.join(names)})")
        if isinstance(value, (list, tuple)) and len(value) == 0:
            merged.pop(name, None)  # [] removes a bound
        else:
            merged[name] = value
    return {name: merged[name] for name in names if name in merged}


def _read_box(table: _Table, defaults: dict[str, tuple[float, float]]):
    raw = table.get("box", {})
    key = table.key("box")
    if not isinstance(raw, Mapping):
        raise ConfigError(key, f"must be a table of name = [lo, hi]; got {_type_name(raw)}")
    merged = dict(defaults)
    for name, value in raw.items():
        if name not in defaults:
            raise ConfigError(f"{key}.{name}", f"unknown key (known: {', '.join(defaults)})")
        merged[name] = value
    return merged


def _read_common(table: _Table, loop: Loop, *, q: float, r_u: float, r_du: float, soft, box) -> dict[str, Any]:
    Q = _read_weight(table, "Q", q, loop.n_x)
    out: dict[str, Any] = {
        "p": table.get("p", 5),
        "m": table.get("m", 2),
        "Q": Q,
        "R_u": _read_weight(table, "R_u", r_u, loop.n_u),
        "R_du": _read_weight(table, "R_du", r_du, loop.n_u),
        "soft_bounds": _read_soft_bounds(table, soft, loop.state_names),
        "box": _read_box(table, box),
        "hysteresis": table.get("hysteresis", 0.0),
    }
    rho = table.get("rho_eps")
    if rho is None:
        diag = np.diag(Q)
        rho = RHO_EPS_FACTOR * float(np.max(diag)) if np.all(np.isfinite(diag)) else math.nan
    out["rho_eps"] = rho
    return out


def _read_attitude(table: _Table, params: QuadrotorParams, paper_literal: bool) -> AttitudeConfig:
    u23 = PAPER_LITERAL_U23_MAX if paper_literal else params.U2max
    common = _read_common(
        table,
        ATTITUDE,
        q=2e4,
        r_u=20.0,
        r_du=200.0,
        soft={"phi_dot": (-0.75, 0.75), "theta_dot": (-0.75, 0.75), "psi_dot": (-1.0, 1.0)},
        box={
            "phi_e": (-1.0, 1.0),
            "phi_dot": (-1.5, 1.5),
            "theta_e": (-1.0, 1.0),
            "theta_dot": (-1.5, 1.5),
            "psi_e": (-math.pi, math.pi),
            "psi_dot": (-2.0, 2.0),
            "d_phi": (-0.15, 0.15),
            "d_theta": (-0.15, 0.15),
            "d_psi": (-0.15, 0.15),
        },
    )
    bounds_raw = table.get("input_bounds", {})
    if not isinstance(bounds_raw, Mapping):
        raise ConfigError(table.key("input_bounds"), f"must be a table of name = [lo, hi]; got {_type_name(bounds_raw)}")
    input_bounds: dict[str, Any] = {"U2": (-u23, u23), "U3": (-u23, u23), "U4": (-params.U4max, params.U4max)}
    input_bounds.update(bounds_raw)
    grid_table = table.table("grid")
    grid_kwargs = {
        "edges": grid_table.get("edges", PAPER_EDGES),
        "points": grid_table.get("points", PAPER_POINTS),
        "numbering": grid_table.get("numbering"),
    }
    grid_table.finish()
    for name in ("edges", "points", "numbering"):
        value = grid_kwargs[name]
        if value is not None and not isinstance(value, (list, tuple)):
            raise ConfigError(grid_table.key(name), f"must be an array; got {_type_name(value)}")
    table.finish()
    try:
        grid = RateGrid(**grid_kwargs)
    except RateGridError as exc:
        raise ConfigError(grid_table.key(exc.field), exc.problem) from None
    return _build(AttitudeConfig, table.path, input_bounds=input_bounds, grid=grid, **common)


def _read_altitude(table: _Table, params: QuadrotorParams) -> AltitudeConfig:
    common = _read_common(
        table,
        ALTITUDE,
        q=1e4,
        r_u=10.0,
        r_du=100.0,
        soft={"z_e": (-1.0, 1.0), "w_e": (-1.0, 1.0), "iota": (-1.0, 1.0)},
        box={"z_e": (-1.5, 1.5), "w_e": (-1.5, 1.5), "iota": (-1.5, 1.5), "d_z": (-0.1, 0.1)},
    )
    tilt = table.get("tilt_limit", 0.3)
    c = table.get("c")
    if c is None:
        tilt_value = _positive(table.key("tilt_limit"), tilt)
        c_lo = params.hover_thrust / params.U1max  # largest tilt at which altitude can be held
        c_hi = math.cos(tilt_value)  # the region edge
        c = [1.0, math.sqrt(c_lo * c_hi)]  # D-12: minimax relative gain error over mode 2
    bounds = table.get("input_bounds")
    if bounds is None and isinstance(c, (list, tuple)):
        mg = params.hover_thrust
        bounds = [
            [-mg / _positive(f"{table.key('c')}[{j}]", cj), params.U1max - mg / cj] for j, cj in enumerate(c)
        ]
    extra = {
        "tilt_limit": tilt,
        "c": c,
        "input_bounds": bounds,
        "u1_ff_min_cos": table.get("u1_ff_min_cos", 0.5),
        "iota_clamp": table.get("iota_clamp", 1.5),
    }
    table.finish()
    return _build(AltitudeConfig, table.path, **common, **extra)


def _read_sigmas(table: _Table, cls):
    defaults = cls()
    values = {f.name: table.get(f.name, getattr(defaults, f.name)) for f in fields(cls)}
    table.finish()
    return _build(cls, table.path, **values)


def config_from_dict(data: Mapping[str, Any], source: str | None = None) -> Config:
    """Build a :class:`Config` from nested mappings overriding the seed configuration.

    Accepts the output of :meth:`Config.to_dict` (rebuilding an identical configuration)
    or any partial dict with the TOML key layout of ``docs/configuration.md``.

    Parameters
    ----------
    data : mapping
        Nested ``{key: value}`` (TOML tables as mappings, arrays as lists).
    source : str, optional
        Origin named in error messages (a file name).

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        On an unknown key, a wrong type or an invalid value; the message names
        ``source``, the dotted key and the problem.
    """
    try:
        root = _Table(data, "")
        discretization = _choice("discretization", root.get("discretization", "zoh"), DISCRETIZATIONS)
        terminal_cost = _choice("terminal_cost", root.get("terminal_cost", "lq"), TERMINAL_COSTS)
        paper_literal = root.get("paper_literal_bounds", False)
        if not isinstance(paper_literal, bool):
            raise ConfigError("paper_literal_bounds", f"must be a boolean; got {_type_name(paper_literal)} {paper_literal!r}")
        Ts = _positive("Ts", root.get("Ts", 0.01))
        params = _read_params(root.table("params"))
        attitude = _read_attitude(root.table("attitude"), params, paper_literal)
        altitude = _read_altitude(root.table("altitude"), params)
        estimator_table = root.table("estimator")
        estimator = EstimatorConfig(
            attitude=_read_sigmas(estimator_table.table("attitude"), AttitudeEstimatorConfig),
            altitude=_read_sigmas(estimator_table.table("altitude"), AltitudeEstimatorConfig),
        )
        estimator_table.finish()
        root.finish()
        return Config(
            params=params,
            Ts=Ts,
            discretization=discretization,
            terminal_cost=terminal_cost,
            paper_literal_bounds=paper_literal,
            attitude=attitude,
            altitude=altitude,
            estimator=estimator,
        )
    except ConfigError as exc:
        raise exc.within("", source) from None


def seed_config() -> Config:
    """The paper's configuration (``physics-and-mpc.md``, decisions D-1..D-24)."""
    return config_from_dict({}, source="<seed>")


def load_config(path: str | Path) -> Config:
    """Read a TOML file whose keys override the seed configuration.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Config

    Raises
    ------
    ConfigError
        If the file cannot be read, is not valid TOML (the message gives the line), or
        holds a bad key or value (the message gives the dotted key).
    """
    return config_from_dict(read_config_data(path), source=str(path))


def read_config_data(path: str | Path) -> dict[str, Any]:
    """The parsed TOML of a configuration file (its keys, not yet checked: :func:`config_from_dict`).

    Raises
    ------
    ConfigError
        If the file cannot be read, is not UTF-8, or is not valid TOML (the message gives the line).
    """
    source = str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8")
    except OSError as exc:
        raise ConfigError("", f"cannot read the file: {exc.strerror or exc}", source) from None
    except UnicodeDecodeError as exc:
        raise ConfigError("", f"is not UTF-8 text ({exc.reason} at byte {exc.start})", source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("", f"TOML syntax error: {exc}", source) from None
    return data
