"""The C controller tick (``runtime/uqh_empc_tick.c``) behind :class:`Controller` (``backend="native"``).

One ctypes call per tick: the measurement goes into a ``uqh_empc_measurement``, the C tick runs
estimator, switching, clipping, first moves and mixer on the state it owns
(``uqh_empc_tick_state``), and the ``uqh_empc_command`` it writes becomes a :class:`Command`. The
constant data are :func:`uqh_empc.runtime.tick_data.tick_data` of the controller's configuration and
mode models, over the C descriptors of the table set's native evaluators (no copy of the tables).
Double build only (the library of :mod:`uqh_empc.runtime.native`).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

from uqh_empc.loops import ALTITUDE, ATTITUDE
from uqh_empc.runtime import native
from uqh_empc.runtime.source import ModeModel
from uqh_empc.runtime.status import Status
from uqh_empc.runtime.tick_data import TickData, tick_data
from uqh_empc.runtime.tick_layout import ATT_N, Command as CCommand, Measurement as CMeasurement
from uqh_empc.runtime.tick_layout import Switching, TickData as CTickData, TickState

__all__ = ["NativeTick", "NativeTickUnavailable"]

_STATUSES = tuple(Status)


class NativeTickUnavailable(RuntimeError):
    """The C controller tick cannot run (no compiled runtime, or a table without a native evaluator)."""


def _double_view(struct: ctypes.Structure, field: Any, count: int) -> np.ndarray:
    """A float64 view of ``count`` entries of a ctypes struct's array field (shares its memory)."""
    return np.ndarray((count,), dtype=np.float64, buffer=struct, offset=field.offset)


def _fill(target: ctypes.Array, values) -> None:
    target[:] = [float(v) for v in np.asarray(values, dtype=np.float64).ravel()]


class NativeTick:
    """The C tick of one controller: its data, its state and the call.

    Parameters
    ----------
    source : TableSet
        A loaded table set (either representation): every controller must have a native evaluator.
    models : dict
        ``{"attitude": (ModeModel, ...), "altitude": (ModeModel, ...)}`` (the Controller's).
    altitude : bool
        Run the altitude loop.

    Raises
    ------
    NativeTickUnavailable
        Without the compiled runtime (the reason is in the message), or if a controller of the set
        has no native evaluator, or the C tick refuses the data (``uqh_empc_controller_init``).
    """

    def __init__(self, source: Any, models: dict[str, tuple[ModeModel, ...]], altitude: bool) -> None:
        lib = native._library()
        if lib is None:
            raise NativeTickUnavailable(f"the C runtime is not available: {native.unavailable_reason()}")
        config = source.config
        evaluators = {}
        for loop in ("attitude", "altitude"):
            for j in range(1, config.loop(loop).n_modes + 1):
                ev = source.controller(loop, j)._native_evaluator() if hasattr(source, "controller") else None
                if ev is None:
                    raise NativeTickUnavailable(f"{loop}-{j} has no native evaluator (beyond the C limits)")
                evaluators[(loop, j)] = ev
        data = tick_data(config, models["attitude"])
        self._keep: list[Any] = list(evaluators.values())  # the descriptors the data point to
        self._data = self._c_data(data, evaluators, config)
        self.constants: TickData = data
        self._state = TickState()
        self._m = CMeasurement()
        self._c = CCommand()
        self._lib = lib
        if lib.uqh_empc_controller_init(ctypes.byref(self._state), ctypes.byref(self._data), int(altitude)) != 0:
            raise NativeTickUnavailable("uqh_empc_controller_init refused the tick data (a table failed its check)")
        self._step = lib.uqh_empc_controller_step
        self._step.restype = ctypes.c_int
        self._args = (ctypes.c_void_p(ctypes.addressof(self._state)), ctypes.c_void_p(ctypes.addressof(self._m)),
                      ctypes.c_void_p(ctypes.addressof(self._c)))  # fmt: skip
        self._x = _double_view(self._state, TickState.att_x, ATT_N)
        self._z = _double_view(self._state, TickState.alt_x, 3)

    def _c_data(self, data: TickData, evaluators: dict, config) -> CTickData:
        sw = data.switching
        switching = Switching(n_cells=sw.n_cells, attitude_hysteresis=sw.attitude_hysteresis,
                              tilt_limit=sw.tilt_limit, altitude_hysteresis=sw.altitude_hysteresis)  # fmt: skip
        switching.edges[: len(sw.edges)] = list(sw.edges)
        switching.mode_of_cells[: len(sw.mode_of_cells)] = list(sw.mode_of_cells)
        switching.cells_of_mode[: len(sw.cells_of_mode)] = list(sw.cells_of_mode)
        n_att, n_alt = config.attitude.n_modes, config.altitude.n_modes
        att_ptrs = (ctypes.c_void_p * n_att)(*[ctypes.addressof(evaluators[("attitude", j)]._desc)
                                               for j in range(1, n_att + 1)])  # fmt: skip
        alt_ptrs = (ctypes.c_void_p * n_alt)(*[ctypes.addressof(evaluators[("altitude", j)]._desc)
                                               for j in range(1, n_alt + 1)])  # fmt: skip
        att, alt = data.attitude, data.altitude
        arrays = {name: np.ascontiguousarray(att[name], dtype=np.float64) for name in ("a", "b", "gain", "steady")}
        self._hash = data.config_hash.encode("ascii")
        d = CTickData(n_attitude_modes=n_att, switching=ctypes.addressof(switching), attitude=ctypes.addressof(att_ptrs),
                      altitude=ctypes.addressof(alt_ptrs), att_startup=int(bool(att["startup"])),
                      att_startup_tol=float(att["startup_tol"]), alt_r_accel=float(alt["r_accel"]),
                      alt_r_sonar=float(alt["r_sonar"]), config_hash=self._hash, **data.scalars)  # fmt: skip
        for name, arr in arrays.items():
            setattr(d, f"att_{name}", arr.ctypes.data)
        for name in ("q", "r", "p0"):
            _fill(getattr(d, f"att_{name}"), att[name])
        for name in ("a", "b", "q", "p0_sonar", "p0_no_sonar"):
            _fill(getattr(d, f"alt_{name}"), alt[name])
        self._keep += [switching, att_ptrs, alt_ptrs, arrays]
        return d

    # -------------------------------------------------------------------------------------------

    def reset(self) -> None:
        """``uqh_empc_controller_reset``."""
        self._lib.uqh_empc_controller_reset(ctypes.byref(self._state))

    def set_reference(self, phi: float, theta: float, psi: float, z: float) -> None:
        """``uqh_empc_set_reference`` (the values are checked by the caller)."""
        self._state.reference[:] = [phi, theta, psi, z]

    @property
    def state(self) -> TickState:
        """The C state (read it, do not write it)."""
        return self._state

    @property
    def estimate_arrays(self) -> tuple[np.ndarray, np.ndarray, float]:
        """The current attitude ``(9,)`` and altitude ``(3,)`` estimates and ``iota`` (copies)."""
        return self._x.copy(), self._z.copy(), float(self._state.iota)

    def step(self, measurement: Any, command_type: type, estimate_type: type) -> Any:
        """One tick: the C call, then the ``command_type`` (:class:`Command`) of its result.

        The command's arrays are read-only views of one copy of the C command (``bytes``), and the
        command and estimate are filled without their validation (the C tick wrote every field in
        its shape): about a third of the cost of the validated constructors.
        """
        m = self._m
        m.phi, m.theta, m.psi = measurement.phi, measurement.theta, measurement.psi
        m.phi_dot, m.theta_dot, m.psi_dot = measurement.phi_dot, measurement.theta_dot, measurement.psi_dot
        m.z_accel = measurement.z_accel
        sonar = measurement.sonar
        m.has_sonar, m.sonar = (0, 0.0) if sonar is None else (1, sonar)
        status = self._step(*self._args)
        if status < 0:  # pragma: no cover - the state was accepted by uqh_empc_controller_init
            raise NativeTickUnavailable(f"uqh_empc_controller_step returned {status}")
        c = self._c
        raw = np.frombuffer(ctypes.string_at(self._args[2].value, _COMMAND_SIZE), dtype=np.float64)  # read-only
        estimate = None
        if c.has_estimate:
            estimate = _trusted(estimate_type, attitude=raw[_EST_ATT:_EST_ATT + 6], d_attitude=raw[_EST_ATT + 6:_EST_ATT + 9],
                                altitude=raw[_EST_ALT:_EST_ALT + 3], iota=c.estimate_iota)  # fmt: skip
        return _trusted(
            command_type, U=raw[_U:_U + 4], mode_att=c.mode_att, mode_alt=c.mode_alt, status=_STATUSES[status],
            status_att=_STATUSES[c.status_att], status_alt=_STATUSES[c.status_alt], U_cmd=raw[_U_CMD:_U_CMD + 4],
            u_mpc_att=raw[_U_MPC:_U_MPC + 3], du1_mpc=c.du1_mpc, U1_ff=c.u1_ff,
            theta_att=raw[_TH_ATT:_TH_ATT + ATTITUDE.n_theta], theta_alt=raw[_TH_ALT:_TH_ALT + ALTITUDE.n_theta],
            clipped_att=_MASKS_ATT[c.clipped_att], clipped_alt=_MASKS_ALT[c.clipped_alt], region_att=c.region_att,
            region_alt=c.region_alt, eps_att=_NAN, eps_alt=_NAN, saturated=_MASKS_MOTORS[c.saturated],
            estimate=estimate,
        )  # fmt: skip


def _trusted(cls: type, **fields: Any) -> Any:
    """An instance of the frozen dataclass ``cls`` with ``fields`` set as they are (no validation)."""
    obj = object.__new__(cls)
    obj.__dict__.update(fields)
    return obj


def _masks(bits: int) -> np.ndarray:
    """Read-only ``(2**bits, bits)`` bool table: row ``k`` is the bits of ``k``, lowest first."""
    table = (np.arange(2**bits)[:, None] >> np.arange(bits)[None, :]) & 1 != 0
    table.setflags(write=False)
    return table


_NAN = float("nan")
_COMMAND_SIZE = ctypes.sizeof(CCommand)
_U, _U_CMD, _U_MPC, _TH_ATT, _TH_ALT, _EST_ATT, _EST_ALT = (
    getattr(CCommand, name).offset // 8
    for name in ("u", "u_cmd", "u_mpc_att", "theta_att", "theta_alt", "estimate_att", "estimate_alt"))  # fmt: skip
_MASKS_ATT, _MASKS_ALT, _MASKS_MOTORS = _masks(ATTITUDE.n_theta), _masks(ALTITUDE.n_theta), _masks(4)
