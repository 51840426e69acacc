"""The switching-MPC controller of section 5.9: one call per 10 ms tick.

``Controller.step`` does, in this order: the Kalman measurement updates, the mode
selection of both loops (:mod:`uqh_empc.switching`, with the configured hysteresis), the
parameter assembly (ARCHITECTURE.md section 3 order, yaw error wrapped to ``(-pi, pi]``),
clipping to the mode's box (D-22, counted per loop and component), the first move from the
law source, ``u = u_prev + du0`` and ``U1 = U1_ff + dU1`` (D-11), the mixer saturation, the
Kalman time updates with the realised inputs, and ``u_prev <- realised`` (D-3).

The same class runs on the explicit tables and on the online QP reference
(:meth:`Controller.online`): they differ only in the law source.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from uqh_empc.config import Config
from uqh_empc.loops import ALTITUDE, ATTITUDE
from uqh_empc.mixer import mix
from uqh_empc.runtime.estimator import AltitudeFilter, AttitudeFilter, integrate_error, wrap_angle
from uqh_empc.runtime.source import LawSource, ModeModel
from uqh_empc.runtime.status import Status, worst
from uqh_empc.switching import altitude_mode, attitude_mode

__all__ = ["Measurement", "Estimate", "Command", "Controller"]

_MEASUREMENT_FIELDS = ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z_accel")


def _readonly(value, dtype=np.float64) -> np.ndarray:
    array = np.array(value, dtype=dtype)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class Measurement:
    """One tick of sensor data (SI units; non-finite values are allowed and handled by the controller).

    Attributes
    ----------
    phi, theta, psi : float
        AHRS roll, pitch, yaw (rad).
    phi_dot, theta_dot, psi_dot : float
        Gyro rates (rad/s).
    z_accel : float
        Vertical acceleration, z up, gravity removed (m/s^2).
    sonar : float or None
        Sonar slant range (m), or None on ticks without a new sample.

    Raises
    ------
    TypeError
        If a field is not a real number (``sonar`` may also be None).
    """

    phi: float
    theta: float
    psi: float
    phi_dot: float
    theta_dot: float
    psi_dot: float
    z_accel: float
    sonar: float | None = None

    def __post_init__(self) -> None:
        for name in _MEASUREMENT_FIELDS + ("sonar",):
            value = getattr(self, name)
            if name == "sonar" and value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise TypeError(f"Measurement.{name} must be a real number; got {type(value).__name__}")
            object.__setattr__(self, name, float(value))

    @property
    def finite(self) -> bool:
        """Whether every field (and the sonar sample, if any) is finite."""
        values = [getattr(self, name) for name in _MEASUREMENT_FIELDS]
        if self.sonar is not None:
            values.append(self.sonar)
        return all(math.isfinite(v) for v in values)

    def attitude_vector(self) -> np.ndarray:
        """``[phi, phi_dot, theta, theta_dot, psi, psi_dot]`` ``(6,)`` (the attitude filter's ``y``)."""
        return np.array([self.phi, self.phi_dot, self.theta, self.theta_dot, self.psi, self.psi_dot])


@dataclass(frozen=True, eq=False)
class Estimate:
    """The controller's state estimate at one tick (after the measurement update).

    Attributes
    ----------
    attitude : (6,) ndarray
        ``[phi, phi_dot, theta, theta_dot, psi, psi_dot]`` (rad, rad/s).
    d_attitude : (3,) ndarray
        ``[d_phi, d_theta, d_psi]`` (rad/s^2).
    altitude : (3,) ndarray
        ``[z, z_dot, d_z]`` (m, m/s, m/s^2).
    iota : float
        Integral of the altitude error (m s), before this tick's propagation.
    """

    attitude: np.ndarray
    d_attitude: np.ndarray
    altitude: np.ndarray
    iota: float

    def __post_init__(self) -> None:
        for name in ("attitude", "d_attitude", "altitude"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def d(self) -> np.ndarray:
        """All disturbance estimates ``[d_phi, d_theta, d_psi, d_z]`` ``(4,)``."""
        return np.concatenate([self.d_attitude, self.altitude[2:]])


@dataclass(frozen=True, eq=False)
class Command:
    """What one controller tick produced (read-only arrays).

    Attributes
    ----------
    U : (4,) ndarray
        ``[U1, U2, U3, U4]`` after the mixer saturation (N, N, N, N m): apply these.
    mode_att : int
        Active attitude mode (1-based; 0 before the first valid tick).
    mode_alt : int
        Active altitude mode (1 or 2; 0 when the altitude loop is off).
    status : Status
        Worst status of the tick (``NON_FINITE`` for a non-finite measurement: ``U`` is
        then the last realised input).
    status_att, status_alt : Status
        Per-loop status (``status_alt`` is ``OK`` when the altitude loop is off).
    U_cmd : (4,) ndarray
        The command before the mixer.
    u_mpc_att : (3,) ndarray
        The attitude MPC output ``u_prev + du0`` (``[U2, U3, U4]``; NaN on a held tick).
    du1_mpc : float
        The altitude MPC output ``dU1_prev + du0`` (N; NaN when off or held).
    U1_ff : float
        Thrust feed-forward ``m g / max(cos phi cos theta, floor)`` clipped to ``[0, U1max]`` (D-11).
    theta_att : (12,) ndarray
        Attitude parameter before clipping (NaN on a held tick).
    theta_alt : (5,) ndarray
        Altitude parameter before clipping (NaN when off or held).
    clipped_att : (12,) ndarray of bool
    clipped_alt : (5,) ndarray of bool
        Which components were clipped to the mode's box (D-22).
    region_att, region_alt : int
        Critical region of the law (-1: not applicable or not found).
    eps_att, eps_alt : float
        Soft-constraint slack of the solution, when the law source reports it (NaN otherwise).
    saturated : (4,) ndarray of bool
        Which motors the mixer clipped.
    estimate : Estimate
        The estimate the command was computed from.
    """

    U: np.ndarray
    mode_att: int
    mode_alt: int
    status: Status
    status_att: Status = Status.OK
    status_alt: Status = Status.OK
    U_cmd: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))
    u_mpc_att: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    du1_mpc: float = math.nan
    U1_ff: float = math.nan
    theta_att: np.ndarray = field(default_factory=lambda: np.full(ATTITUDE.n_theta, np.nan))
    theta_alt: np.ndarray = field(default_factory=lambda: np.full(ALTITUDE.n_theta, np.nan))
    clipped_att: np.ndarray = field(default_factory=lambda: np.zeros(ATTITUDE.n_theta, dtype=bool))
    clipped_alt: np.ndarray = field(default_factory=lambda: np.zeros(ALTITUDE.n_theta, dtype=bool))
    region_att: int = -1
    region_alt: int = -1
    eps_att: float = math.nan
    eps_alt: float = math.nan
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(4, dtype=bool))
    estimate: Estimate | None = None

    def __post_init__(self) -> None:
        for name in ("U", "U_cmd", "u_mpc_att", "theta_att", "theta_alt"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        for name in ("clipped_att", "clipped_alt", "saturated"):
            object.__setattr__(self, name, _readonly(getattr(self, name), dtype=bool))
        if self.U.shape != (4,):
            raise ValueError(f"Command.U must have shape (4,); got {self.U.shape}")
        object.__setattr__(self, "status", Status(self.status))


@dataclass
class _LoopResult:
    u: np.ndarray
    status: Status
    theta: np.ndarray
    clipped: np.ndarray
    region: int
    eps: float


class Controller:
    """Estimator, switching, parameter clipping, first-move law and saturation (section 5.9).

    Parameters
    ----------
    table_set : LawSource
        Where the per-mode models and first moves come from: a loaded table set, or an
        :class:`uqh_empc.online_source.OnlineLawSource` (see :meth:`online`).
    altitude : bool
        Run the altitude loop. ``False``: attitude only with ``U1 = m g`` (scenarios S1, S3);
        the altitude filter still runs (its estimate is logged).
    backend : {"numpy", "native"}
        ``"numpy"`` (default): this class's numpy code (the reference), on any law source.
        ``"native"``: the whole tick in C (``runtime/uqh_empc_tick.c``, one call per tick through
        :mod:`uqh_empc.runtime.native_tick`) on a loaded table set; the same commands to rounding.

    Raises
    ------
    TypeError
        If ``table_set`` does not provide ``config``, ``mode_model`` and ``evaluate``.
    ValueError
        If a mode model does not fit the configuration, or ``backend`` is unknown.
    uqh_empc.runtime.native_tick.NativeTickUnavailable
        For ``backend="native"`` without the compiled runtime or on a source that is not a table set.
    """

    BACKENDS = ("numpy", "native")

    def __init__(self, table_set: LawSource, altitude: bool = True, backend: str = "numpy") -> None:
        for name in ("config", "mode_model", "evaluate"):
            if not hasattr(table_set, name):
                raise TypeError(
                    f"table_set must provide {name!r} (the LawSource protocol); got {type(table_set).__name__}"
                )
        if not isinstance(altitude, bool):
            raise TypeError(f"altitude must be a bool; got {type(altitude).__name__}")
        if backend not in self.BACKENDS:
            raise ValueError(f"backend must be one of {self.BACKENDS}; got {backend!r}")
        config = table_set.config
        if not isinstance(config, Config):
            raise TypeError(f"table_set.config must be a Config; got {type(config).__name__}")
        self._source = table_set
        self._config = config
        self._altitude = altitude
        self._slack = callable(getattr(table_set, "evaluate_slack", None))
        self._models = {
            "attitude": self._load_models("attitude", config.attitude.n_modes),
            "altitude": self._load_models("altitude", config.altitude.n_modes),
        }
        self._att_kf = AttitudeFilter(self._models["attitude"], config.estimator.attitude)
        self._alt_kf = AltitudeFilter(config.params, config.Ts, config.estimator.altitude)
        self._reference = {"phi": 0.0, "theta": 0.0, "psi": 0.0, "z": 1.0}
        self._native = None
        if backend == "native":
            from uqh_empc.runtime.native_tick import NativeTick  # ctypes and the compiled runtime: only here

            self._native = NativeTick(table_set, self._models, altitude)
        self.reset()

    def _load_models(self, loop: str, n_modes: int) -> tuple[ModeModel, ...]:
        models = []
        for j in range(1, n_modes + 1):
            model = self._source.mode_model(loop, j)
            if not isinstance(model, ModeModel) or model.loop != loop or model.j != j:
                raise ValueError(f"table_set.mode_model({loop!r}, {j}) must return the ModeModel of that mode")
            models.append(model)
        return tuple(models)

    @classmethod
    def online(cls, config: Config, altitude: bool = True, settings=None) -> Controller:
        """The controller on the online QP reference (OSQP on the same condensed QPs).

        Parameters
        ----------
        config : Config
        altitude : bool
        settings : uqh_empc.online.OsqpSettings, optional

        Returns
        -------
        Controller
        """
        from uqh_empc.online_source import OnlineLawSource  # scipy/osqp: imported only here

        return cls(OnlineLawSource(config, settings=settings), altitude=altitude)

    # ------------------------------------------------------------------------------------
    # state

    def reset(self) -> None:
        """Forget the estimates, inputs, modes and counters (keeps the reference)."""
        p = self._config.params
        self._att_kf.initialized = False
        self._alt_kf.initialized = False
        self._u_prev = np.zeros(ATTITUDE.n_u)
        self._du1_prev = 0.0
        self._iota = 0.0
        self._U_last = np.array(mix([p.hover_thrust, 0.0, 0.0, 0.0], p).U)
        self._mode_att: int | None = None
        self._mode_alt: int | None = None
        self._ticks = 0
        self._clip_counts = {
            "attitude": np.zeros(ATTITUDE.n_theta, dtype=np.int64),
            "altitude": np.zeros(ALTITUDE.n_theta, dtype=np.int64),
        }
        self._clip_ticks = {"attitude": 0, "altitude": 0}
        self._status_counts = {status: 0 for status in Status}
        if self._native is not None:
            self._native.reset()

    @property
    def backend(self) -> str:
        """``"numpy"`` or ``"native"`` (the C tick)."""
        return "numpy" if self._native is None else "native"

    @property
    def ticks(self) -> int:
        """Ticks run since the last :meth:`reset`."""
        return self._ticks if self._native is None else int(self._native.state.ticks)

    @property
    def clip_counts(self) -> dict[str, np.ndarray]:
        """Per loop, how many ticks clipped each parameter component (D-22)."""
        if self._native is None:
            return self._clip_counts
        s = self._native.state
        return {"attitude": np.array(s.clip_counts_att[:], dtype=np.int64),
                "altitude": np.array(s.clip_counts_alt[:], dtype=np.int64)}  # fmt: skip

    @property
    def clip_ticks(self) -> dict[str, int]:
        """Per loop, how many ticks clipped at least one component."""
        if self._native is None:
            return self._clip_ticks
        return {"attitude": int(self._native.state.clip_ticks_att), "altitude": int(self._native.state.clip_ticks_alt)}

    @property
    def status_counts(self) -> dict[Status, int]:
        """How many ticks ended with each status."""
        if self._native is None:
            return self._status_counts
        return {status: int(self._native.state.status_counts[int(status)]) for status in Status}

    @property
    def source(self) -> LawSource:
        """The law source."""
        return self._source

    @property
    def config(self) -> Config:
        """The configuration of the law source."""
        return self._config

    @property
    def altitude(self) -> bool:
        """Whether the altitude loop runs."""
        return self._altitude

    @property
    def reference(self) -> dict[str, float]:
        """The set-points ``{"phi", "theta", "psi", "z"}`` (a copy)."""
        return dict(self._reference)

    def mode_model(self, loop: str, j: int) -> ModeModel:
        """The :class:`ModeModel` of mode ``j`` of ``loop`` (as loaded at construction)."""
        return self._models[loop][j - 1]

    @property
    def estimate(self) -> Estimate:
        """The current estimate (the prior for the next tick after a ``step``)."""
        if self._native is not None:
            x, z, iota = self._native.estimate_arrays
            return Estimate(attitude=x[:6], d_attitude=x[6:], altitude=z, iota=iota)
        x = self._att_kf.state
        return Estimate(attitude=x[:6], d_attitude=x[6:], altitude=self._alt_kf.state, iota=self._iota)

    def set_reference(self, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0, z: float = 1.0) -> None:
        """Set the attitude (rad) and altitude (m) set-points (constant references, D-21).

        Raises
        ------
        ValueError
            If a value is not a finite real number (the message names it).
        """
        values = {"phi": phi, "theta": theta, "psi": psi, "z": z}
        for name, value in values.items():
            if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name} must be a finite real number; got {type(value).__name__}")
            if not math.isfinite(float(value)):
                raise ValueError(f"{name} must be finite; got {value!r}")
        self._reference = {name: float(value) for name, value in values.items()}
        if self._native is not None:
            self._native.set_reference(*self._reference.values())

    # ------------------------------------------------------------------------------------
    # one tick

    def step(self, measurement: Measurement) -> Command:
        """Run one 10 ms tick of section 5.9.

        Parameters
        ----------
        measurement : Measurement

        Returns
        -------
        Command
            ``U`` is finite in every case; on a non-finite measurement it is the last
            realised input and ``status`` is ``NON_FINITE``. A finite measurement so large
            that the estimate overflows is handled the same way, and the filters start
            again at the next measurement.
        """
        if not isinstance(measurement, Measurement):
            raise TypeError(f"measurement must be a Measurement; got {type(measurement).__name__}")
        if self._native is not None:
            return self._native.step(measurement, Command, Estimate)
        self._ticks += 1
        if not measurement.finite:
            return self._hold(Status.NON_FINITE)
        self._measurement_update(measurement)
        x = self._att_kf.state
        z_hat = self._alt_kf.state
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z_hat))):  # a huge measurement overflowed them
            return self._hold(Status.NON_FINITE)
        estimate = Estimate(attitude=x[:6], d_attitude=x[6:], altitude=z_hat, iota=self._iota)
        cfg = self._config
        p = cfg.params
        c_hat = math.cos(x[0]) * math.cos(x[2])

        # 2) mode selection
        j_att = attitude_mode(cfg.attitude.grid, x[1], x[3], self._mode_att, cfg.attitude.hysteresis)
        j_alt = 0
        if self._altitude:
            j_alt = altitude_mode(x[0], x[2], cfg.altitude.tilt_limit, self._mode_alt, cfg.altitude.hysteresis)

        # 3)-5) parameters, clipping, first move
        ref = self._reference
        theta_att = np.concatenate(
            [
                [x[0] - ref["phi"], x[1], x[2] - ref["theta"], x[3], wrap_angle(x[4] - ref["psi"]), x[5]],
                self._u_prev,
                x[6:9],
            ]
        )
        att = self._first_move("attitude", j_att, theta_att, self._u_prev)
        U1_ff = min(max(p.hover_thrust / max(c_hat, cfg.altitude.u1_ff_min_cos), 0.0), p.U1max)
        if self._altitude:
            theta_alt = np.array([z_hat[0] - ref["z"], z_hat[1], self._iota, self._du1_prev, z_hat[2]])
            alt = self._first_move("altitude", j_alt, theta_alt, np.array([self._du1_prev]))
            U1 = U1_ff + float(alt.u[0])
        else:
            alt = None
            U1 = p.hover_thrust

        # 6) mixer saturation
        U_cmd = np.array([U1, *att.u])
        if not np.all(np.isfinite(U_cmd)):  # cannot happen with finite estimates and checked laws
            return self._hold(Status.BAD_TABLE)
        mixed = mix(U_cmd, p)
        U = np.array(mixed.U)

        # 7) time updates with the realised inputs, u_prev <- realised (D-3)
        self._att_kf.time_update(j_att, U[1:])
        self._alt_kf.time_update(c_hat, float(U[0]))
        if self._altitude:
            self._iota = integrate_error(
                self._iota, theta_alt[0], theta_alt[1], cfg.Ts, cfg.altitude.iota_clamp
            )
            self._du1_prev = float(U[0]) - U1_ff
        self._u_prev = U[1:].copy()
        self._U_last = U
        self._mode_att, self._mode_alt = j_att, (j_alt or None)

        status_alt = alt.status if alt is not None else Status.OK
        status = worst(att.status, status_alt)
        self._status_counts[status] += 1
        return Command(
            U=U,
            mode_att=j_att,
            mode_alt=j_alt,
            status=status,
            status_att=att.status,
            status_alt=status_alt,
            U_cmd=U_cmd,
            u_mpc_att=att.u,
            du1_mpc=float(alt.u[0]) if alt is not None else math.nan,
            U1_ff=U1_ff,
            theta_att=theta_att,
            theta_alt=theta_alt if alt is not None else np.full(ALTITUDE.n_theta, np.nan),
            clipped_att=att.clipped,
            clipped_alt=alt.clipped if alt is not None else np.zeros(ALTITUDE.n_theta, dtype=bool),
            region_att=att.region,
            region_alt=alt.region if alt is not None else -1,
            eps_att=att.eps,
            eps_alt=alt.eps if alt is not None else math.nan,
            saturated=mixed.saturated,
            estimate=estimate,
        )

    def _measurement_update(self, m: Measurement) -> None:
        y = m.attitude_vector()
        if not self._att_kf.initialized:
            self._att_kf.initialize(y)
            c_hat = math.cos(m.phi) * math.cos(m.theta)
            self._alt_kf.initialize(None if m.sonar is None else m.sonar * c_hat)
            return
        self._att_kf.measurement_update(y)
        x = self._att_kf.state
        c_hat = math.cos(x[0]) * math.cos(x[2])
        self._alt_kf.update_accel(m.z_accel, c_hat, float(self._U_last[0]))
        if m.sonar is not None:
            self._alt_kf.update_sonar(m.sonar, c_hat)

    def _first_move(self, loop: str, j: int, theta: np.ndarray, u_prev: np.ndarray) -> _LoopResult:
        model = self._models[loop][j - 1]
        clipped = (theta < model.theta_lo) | (theta > model.theta_hi)
        theta_in = np.clip(theta, model.theta_lo, model.theta_hi)
        if clipped.any():
            self._clip_counts[loop] += clipped
            self._clip_ticks[loop] += 1
        eps = math.nan
        if not np.all(np.isfinite(theta_in)):
            du0, status, region = None, Status.NON_FINITE, -1
        elif self._slack:
            du0, status, region, eps = self._source.evaluate_slack(loop, j, theta_in)
        else:
            du0, status, region = self._source.evaluate(loop, j, theta_in)
        status = Status(status)
        if status.usable and du0 is not None:
            du0 = np.asarray(du0, dtype=np.float64).reshape(-1)
            if du0.shape != u_prev.shape or not np.all(np.isfinite(du0)):
                status = Status.BAD_TABLE
        if not status.usable:
            u = u_prev.copy()  # hold the last realised input
            eps = math.nan
        else:
            u = u_prev + du0
            if clipped.any() and status == Status.OK:
                status = Status.CLIPPED
        return _LoopResult(u=u, status=status, theta=theta, clipped=clipped, region=int(region), eps=float(eps))

    def _hold(self, status: Status) -> Command:
        """Hold the last realised input (a non-finite measurement or estimate, or an unusable command)."""
        U = self._U_last.copy()
        if self._att_kf.initialized and not (np.all(np.isfinite(self._att_kf.state))
                                             and np.all(np.isfinite(self._alt_kf.state))):
            # an estimate overflowed (finite but huge measurements): restart both filters at the next measurement
            self._att_kf.initialized = self._alt_kf.initialized = False
        if self._att_kf.initialized:
            x = self._att_kf.state
            estimate = Estimate(attitude=x[:6], d_attitude=x[6:], altitude=self._alt_kf.state, iota=self._iota)
            self._att_kf.time_update(self._mode_att or 1, U[1:])
            self._alt_kf.time_update(math.cos(x[0]) * math.cos(x[2]), float(U[0]))
        else:
            estimate = None
        self._status_counts[status] += 1
        return Command(
            U=U,
            mode_att=self._mode_att or 0,
            mode_alt=(self._mode_alt or 0) if self._altitude else 0,
            status=status,
            status_att=status,
            status_alt=status if self._altitude else Status.OK,
            U_cmd=U,
            U1_ff=math.nan,
            estimate=estimate,
        )
