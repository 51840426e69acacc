"""The record of one closed-loop run: the 100 Hz log of true states and controller signals, the 10 Hz datalog, CSV.

Acceptance metrics use the 100 Hz **true** states; the paper-style figures use the 10 Hz
datalog of **estimated** states, inputs and modes (section 6.3).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uqh_empc.config import Config
from uqh_empc.model import STATE_NAMES
from uqh_empc.sim.constants import DATALOG_DECIMATION

__all__ = ["SimulationLog", "Datalog", "SimulationResult", "CSV_COLUMNS", "write_csv"]

CSV_COLUMNS = (
    "t", "phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z", "z_ref",
    "U1", "U2", "U3", "U4", "mode_att", "mode_alt", "status",
)  # fmt: skip
"""The CSV columns of ARCHITECTURE.md section 4, in order (true states, SI units)."""

CSV_EXTRA_COLUMNS = ("z_dot", "x", "x_dot", "y", "y_dot")
"""The remaining true states, appended after :data:`CSV_COLUMNS`."""


def _frozen(array) -> np.ndarray:
    array = np.asarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class SimulationLog:
    """Per-tick (100 Hz) arrays of one run; ``N`` ticks, ``t[k] = k Ts`` (read-only).

    Attributes
    ----------
    t : (N,) ndarray
        Time (s).
    x : (N, 12) ndarray
        True state at ``t`` (seed order, Euler rates).
    W : (N, 6) ndarray
        True disturbance accelerations held over the tick ``[W_phi, W_theta, W_psi, W_z, W_x, W_y]``.
    wind : (N, 3) ndarray
        Earth-frame wind velocity (m/s).
    z_ref : (N,) ndarray
        Altitude set-point (m).
    U : (N, 4) ndarray
        Realised input applied over ``[t, t + Ts)`` (after the mixer).
    U_cmd : (N, 4) ndarray
        Controller command before the mixer.
    u_mpc : (N, 4) ndarray
        MPC outputs ``[dU1, U2, U3, U4]`` (``u_prev + du0``; NaN where not computed).
    u_lo, u_hi : (N, 4) ndarray
        Hard bounds of ``u_mpc`` in the active modes.
    mode_att, mode_alt : (N,) ndarray of int
        Active modes (``mode_alt`` 0 when the altitude loop is off).
    status, status_att, status_alt : (N,) ndarray of int
        :class:`~uqh_empc.runtime.Status` values.
    region_att, region_alt : (N,) ndarray of int
    eps_att, eps_alt : (N,) ndarray
        Slack of the solution (NaN when the law source does not report it).
    x_hat : (N, 6) ndarray
        Estimated attitude state.
    z_hat : (N, 2) ndarray
        Estimated ``[z, z_dot]``.
    d_hat : (N, 4) ndarray
        Estimated disturbances ``[d_phi, d_theta, d_psi, d_z]``.
    iota : (N,) ndarray
        Integral state used at the tick.
    theta_att : (N, 12) ndarray
    theta_alt : (N, 5) ndarray
        Parameters before clipping (NaN where not computed).
    clipped_att : (N, 12) ndarray of bool
    clipped_alt : (N, 5) ndarray of bool
    measurement : (N, 8) ndarray
        ``[phi, theta, psi, phi_dot, theta_dot, psi_dot, z_accel, sonar]`` (sonar NaN without a sample).
    """

    t: np.ndarray
    x: np.ndarray
    W: np.ndarray
    wind: np.ndarray
    z_ref: np.ndarray
    U: np.ndarray
    U_cmd: np.ndarray
    u_mpc: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    mode_att: np.ndarray
    mode_alt: np.ndarray
    status: np.ndarray
    status_att: np.ndarray
    status_alt: np.ndarray
    region_att: np.ndarray
    region_alt: np.ndarray
    eps_att: np.ndarray
    eps_alt: np.ndarray
    x_hat: np.ndarray
    z_hat: np.ndarray
    d_hat: np.ndarray
    iota: np.ndarray
    theta_att: np.ndarray
    theta_alt: np.ndarray
    clipped_att: np.ndarray
    clipped_alt: np.ndarray
    measurement: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.t).shape[0]
        for f in self.__dataclass_fields__:
            array = _frozen(getattr(self, f))
            if array.shape[0] != n:
                raise ValueError(f"SimulationLog.{f} must have {n} rows; got shape {array.shape}")
            object.__setattr__(self, f, array)

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def state(self, name: str) -> np.ndarray:
        """The true state ``name`` (one of :data:`uqh_empc.model.STATE_NAMES`) over time ``(N,)``."""
        try:
            return self.x[:, STATE_NAMES.index(name)]
        except ValueError:
            raise ValueError(f"unknown state {name!r}; known: {', '.join(STATE_NAMES)}") from None


@dataclass(frozen=True, eq=False)
class Datalog:
    """The 10 Hz datalog (every 10th tick, no averaging) of estimated states, inputs and modes.

    Attributes
    ----------
    t : (M,) ndarray
    x_hat : (M, 6) ndarray
        Estimated ``[phi, phi_dot, theta, theta_dot, psi, psi_dot]``.
    z_hat : (M, 2) ndarray
        Estimated ``[z, z_dot]``.
    d_hat : (M, 4) ndarray
    z_ref : (M,) ndarray
    U : (M, 4) ndarray
    mode_att, mode_alt : (M,) ndarray of int
    """

    t: np.ndarray
    x_hat: np.ndarray
    z_hat: np.ndarray
    d_hat: np.ndarray
    z_ref: np.ndarray
    U: np.ndarray
    mode_att: np.ndarray
    mode_alt: np.ndarray


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """One closed-loop run.

    Attributes
    ----------
    scenario : str
        Scenario name.
    seed : int
    controller : str
        ``"online"``, ``"explicit"`` or the factory's name.
    config : Config
        The configuration the controller ran with.
    altitude_loop : bool
        Whether the altitude loop was on.
    log : SimulationLog
        The 100 Hz log.
    clip_counts : dict of str to (n_theta,) ndarray
        Clip events per loop and parameter component (D-22).
    """

    scenario: str
    seed: int
    controller: str
    config: Config
    altitude_loop: bool
    log: SimulationLog
    clip_counts: dict = field(default_factory=dict)

    @property
    def datalog(self) -> Datalog:
        """Every :data:`~uqh_empc.sim.constants.DATALOG_DECIMATION`-th tick of the estimates, inputs and modes."""
        k = slice(None, None, DATALOG_DECIMATION)
        log = self.log
        return Datalog(
            t=log.t[k],
            x_hat=log.x_hat[k],
            z_hat=log.z_hat[k],
            d_hat=log.d_hat[k],
            z_ref=log.z_ref[k],
            U=log.U[k],
            mode_att=log.mode_att[k],
            mode_alt=log.mode_alt[k],
        )


def write_csv(result: SimulationResult, path: str | Path) -> Path:
    """Write the 100 Hz true-state log as CSV: :data:`CSV_COLUMNS` then :data:`CSV_EXTRA_COLUMNS`.

    Floats are written with ``repr`` (they read back exactly).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    log = result.log
    columns = {
        "t": log.t,
        **{name: log.state(name) for name in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z")},
        "z_ref": log.z_ref,
        **{f"U{i + 1}": log.U[:, i] for i in range(4)},
        "mode_att": log.mode_att,
        "mode_alt": log.mode_alt,
        "status": log.status,
        **{name: log.state(name) for name in CSV_EXTRA_COLUMNS},
    }
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        integer = {"mode_att", "mode_alt", "status"}
        for k in range(len(log)):
            writer.writerow(
                [int(values[k]) if name in integer else repr(float(values[k])) for name, values in columns.items()]
            )
    return path
