"""Recorded measurement sequences, for replaying a closed loop through another controller build.

:func:`record` runs a scenario in closed loop with a reference controller and keeps, per tick,
the measurement it received and the command it produced. :func:`write_replay` writes the
measurements in the text format of ``runtime/example/replay_tick.c`` (C99 hexadecimal literals:
exact), and :func:`read_commands` parses that program's output, so that a C build (host,
float, or a cross-compiled firmware) can be compared command for command with the reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

import numpy as np

from uqh_empc.runtime.controller import Controller, Measurement
from uqh_empc.sim.scenarios import scenario, simulate

__all__ = ["Recording", "Commands", "record", "replay_text", "write_replay", "read_commands", "replay_python"]


@dataclass(frozen=True, eq=False)
class Recording:
    """One closed-loop run as seen by its controller.

    Attributes
    ----------
    scenario : str
    altitude : bool
        Whether the altitude loop ran.
    reference : tuple of float
        Set-points ``(phi, theta, psi, z)``.
    measurements : tuple of Measurement
        Per tick, what the controller received.
    U : (N, 4) ndarray
        Per tick, the reference controller's command after the mixer.
    """

    scenario: str
    altitude: bool
    reference: tuple[float, float, float, float]
    measurements: tuple[Measurement, ...]
    U: np.ndarray

    def __len__(self) -> int:
        return len(self.measurements)


@dataclass(frozen=True, eq=False)
class Commands:
    """Per-tick results of a replay (:func:`read_commands`, :func:`replay_python`).

    Attributes
    ----------
    status, mode_att, mode_alt : (N,) int ndarray
    region_att, region_alt : (N,) int64 ndarray
        Law index of each loop's first move (-1: none).
    U : (N, 4) ndarray
    """

    status: np.ndarray
    mode_att: np.ndarray
    mode_alt: np.ndarray
    region_att: np.ndarray
    region_alt: np.ndarray
    U: np.ndarray


class _Recorder:
    """A controller wrapper keeping what passes through ``step``."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.measurements: list[Measurement] = []
        self.U: list[np.ndarray] = []
        self.reference = (0.0, 0.0, 0.0, 1.0)

    def __getattr__(self, name: str) -> Any:  # mode_model, clip_counts, ...
        return getattr(self.controller, name)

    def set_reference(self, phi: float = 0.0, theta: float = 0.0, psi: float = 0.0, z: float = 1.0) -> None:
        self.controller.set_reference(phi=phi, theta=theta, psi=psi, z=z)
        self.reference = (float(phi), float(theta), float(psi), float(z))

    def step(self, measurement: Measurement):
        command = self.controller.step(measurement)
        self.measurements.append(measurement)
        self.U.append(np.array(command.U))
        return command


def record(scn: str, tables: Any, seed: int = 0, ticks: int | None = None,
           make: Callable[[Any, bool], Any] | None = None) -> Recording:  # fmt: skip
    """Run ``scn`` in closed loop and record its measurements and commands.

    Parameters
    ----------
    scn : str
        A scenario name (:data:`uqh_empc.sim.scenarios.SCENARIOS`).
    tables : TableSet
        The explicit tables (the reference controller runs on them).
    seed : int
        Seeds wind and sensors.
    ticks : int, optional
        Keep only the first ``ticks`` ticks (the run is complete, the recording shorter).
    make : callable, optional
        ``make(tables, altitude)`` returns the reference controller (default: the numpy
        :class:`Controller` on ``tables``).

    Returns
    -------
    Recording
    """
    if ticks is not None and (isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1):
        raise ValueError(f"ticks must be a positive integer or None; got {ticks!r}")
    make = make or (lambda t, altitude: Controller(t, altitude=altitude))
    holder: list[_Recorder] = []

    def factory(config, altitude: bool) -> _Recorder:
        holder.append(_Recorder(make(tables, altitude)))
        return holder[0]

    factory.__name__ = "recorded"
    simulate(scn, factory, seed=seed, tables=tables)
    rec = holder[0]
    n = len(rec.measurements) if ticks is None else min(ticks, len(rec.measurements))
    U = np.array(rec.U[:n])
    U.setflags(write=False)
    return Recording(scenario(scn).name, scenario(scn).altitude_loop, rec.reference, tuple(rec.measurements[:n]), U)


def _hex(value: float) -> str:
    return float(value).hex() if math.isfinite(value) else ("nan" if value != value else ("inf" if value > 0 else "-inf"))


def replay_text(recording: Recording) -> str:
    """The replay input of ``runtime/example/replay_tick.c`` (one ``r`` line, one ``m`` line per tick)."""
    lines = ["# uqh-empc replay: " + recording.scenario, "r " + " ".join(_hex(v) for v in recording.reference)]
    for m in recording.measurements:
        sonar = 0.0 if m.sonar is None else m.sonar
        values = (m.phi, m.theta, m.psi, m.phi_dot, m.theta_dot, m.psi_dot, m.z_accel, sonar)
        lines.append("m " + " ".join(_hex(v) for v in values) + f" {0 if m.sonar is None else 1}")
    return "\n".join(lines) + "\n"


def write_replay(target: IO[str], recording: Recording) -> None:
    """Write :func:`replay_text` of ``recording`` to the open text file ``target``."""
    target.write(replay_text(recording))


def read_commands(text: str) -> Commands:
    """Parse the output of ``replay_tick`` (one line per tick).

    Raises
    ------
    ValueError
        If a line does not have the nine fields.
    """
    rows = [line.split() for line in text.splitlines() if line.strip()]
    for k, row in enumerate(rows):
        if len(row) != 9:
            raise ValueError(f"replay output line {k + 1} has {len(row)} fields, not 9: {' '.join(row)!r}")
    ints = np.array([[int(v) for v in row[:5]] for row in rows], dtype=np.int64).reshape(-1, 5)
    U = np.array([[float.fromhex(v) for v in row[5:]] for row in rows], dtype=np.float64).reshape(-1, 4)
    return Commands(ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3], ints[:, 4], U)


def replay_python(recording: Recording, controller: Any) -> Commands:
    """Replay ``recording`` through a fresh ``controller`` (a :class:`Controller`, either backend)."""
    controller.set_reference(*recording.reference)
    out = [controller.step(m) for m in recording.measurements]
    return Commands(
        np.array([int(c.status) for c in out], dtype=np.int64), np.array([c.mode_att for c in out], dtype=np.int64),
        np.array([c.mode_alt for c in out], dtype=np.int64), np.array([c.region_att for c in out], dtype=np.int64),
        np.array([c.region_alt for c in out], dtype=np.int64), np.array([c.U for c in out]).reshape(-1, 4),
    )  # fmt: skip
