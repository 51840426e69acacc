"""The constant data of the C controller tick (``uqh_empc_tick_data``), from one configuration.

One source for both consumers: :mod:`uqh_empc.export_c` writes these values as C data beside the
tables, and the native backend (:mod:`uqh_empc.runtime.native_tick`) fills the same struct through
ctypes. The filter matrices come from the numpy filters themselves
(:meth:`AttitudeFilter.constants`, :meth:`AltitudeFilter.constants`), the switching arrays from the
configuration's rate grid, so the C tick runs on exactly the numbers the numpy controller uses.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uqh_empc.config import Config
from uqh_empc.runtime.estimator import AltitudeFilter, AttitudeFilter
from uqh_empc.runtime.source import ModeModel

__all__ = ["SwitchingData", "TickData", "switching_data", "tick_data", "config_hash"]


def config_hash(config: Config) -> str:
    """sha256 of the configuration's canonical JSON (``Config.to_dict``, sorted keys)."""
    text = json.dumps(config.to_dict(), sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


@dataclass(frozen=True, eq=False)
class SwitchingData:
    """The fields of ``uqh_empc_switching`` (only the entries in use).

    Attributes
    ----------
    n_cells : int
        Rate cells per axis.
    edges : tuple of float
        The ``n_cells - 1`` inner edges (rad/s).
    mode_of_cells : tuple of int
        ``(n_cells**2,)``: mode ``j`` (1-based) of the cells ``(i_phi, i_theta)`` at ``i_phi + n_cells i_theta``.
    cells_of_mode : tuple of int
        ``(2 n_cells**2,)``: ``i_phi, i_theta`` of mode ``j`` at ``2 (j - 1)``, ``2 (j - 1) + 1``.
    attitude_hysteresis, tilt_limit, altitude_hysteresis : float
    """

    n_cells: int
    edges: tuple[float, ...]
    mode_of_cells: tuple[int, ...]
    cells_of_mode: tuple[int, ...]
    attitude_hysteresis: float
    tilt_limit: float
    altitude_hysteresis: float


def switching_data(config: Config) -> SwitchingData:
    """The mode-selection data of ``config`` (:mod:`uqh_empc.switching`'s rules in C form)."""
    if not isinstance(config, Config):
        raise TypeError(f"config must be a Config; got {type(config).__name__}")
    grid = config.attitude.grid
    n = grid.n_cells
    mode_of_cells = [0] * (n * n)
    cells_of_mode = [0] * (2 * n * n)
    for j, (i_phi, i_theta) in enumerate(grid.numbering, start=1):
        mode_of_cells[i_phi + n * i_theta] = j
        cells_of_mode[2 * (j - 1)], cells_of_mode[2 * (j - 1) + 1] = i_phi, i_theta
    return SwitchingData(n, tuple(float(e) for e in grid.edges), tuple(mode_of_cells), tuple(cells_of_mode),
                         float(config.attitude.hysteresis), float(config.altitude.tilt_limit),
                         float(config.altitude.hysteresis))  # fmt: skip


@dataclass(frozen=True, eq=False)
class TickData:
    """The constants of ``uqh_empc_tick_data`` besides the tables (read-only arrays).

    Attributes
    ----------
    switching : SwitchingData
    attitude : dict
        :meth:`AttitudeFilter.constants` (per-mode ``a``, ``b``, ``gain``, ``steady``; ``q``, ``r``, ``p0``, ...).
    altitude : dict
        :meth:`AltitudeFilter.constants`.
    scalars : dict of str to float
        ``mass``, ``gravity``, ``hover_thrust``, ``u1_max``, ``thrust_coeff``, ``drag_coeff``,
        ``omega_max_sq``, ``u1_ff_min_cos``, ``iota_clamp``, ``ts`` (the struct's field names).
    config_hash : str
        :func:`config_hash` of the configuration.
    """

    switching: SwitchingData
    attitude: dict
    altitude: dict
    scalars: dict
    config_hash: str

    @property
    def n_attitude_modes(self) -> int:
        """Attitude modes (the first axis of the per-mode arrays)."""
        return int(self.attitude["a"].shape[0])


def tick_data(config: Config, attitude_models: Sequence[ModeModel]) -> TickData:
    """The tick's constants for ``config`` and its attitude mode models.

    Parameters
    ----------
    config : Config
    attitude_models : sequence of ModeModel
        ``attitude_models[j - 1]`` is attitude mode ``j`` (as a table set's ``mode_model``).

    Returns
    -------
    TickData

    Raises
    ------
    TypeError, ValueError
        For a configuration that is not a :class:`Config` or models that do not fit it.
    """
    if not isinstance(config, Config):
        raise TypeError(f"config must be a Config; got {type(config).__name__}")
    if len(attitude_models) != config.attitude.n_modes:
        raise ValueError(f"attitude_models must list the {config.attitude.n_modes} attitude modes; "
                         f"got {len(attitude_models)}")  # fmt: skip
    att = AttitudeFilter(attitude_models, config.estimator.attitude).constants()
    alt = AltitudeFilter(config.params, config.Ts, config.estimator.altitude).constants()
    for group in (att, alt):
        for value in group.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
    p = config.params
    scalars = {
        "mass": p.m, "gravity": p.g, "hover_thrust": p.hover_thrust, "u1_max": p.U1max, "thrust_coeff": p.b,
        "drag_coeff": p.d, "omega_max_sq": p.omega_max_sq, "u1_ff_min_cos": config.altitude.u1_ff_min_cos,
        "iota_clamp": config.altitude.iota_clamp, "ts": config.Ts,
    }  # fmt: skip
    return TickData(switching_data(config), att, alt, {k: float(v) for k, v in scalars.items()}, config_hash(config))
