"""What the controller needs from a first-move law: the per-mode models and the law itself.

A *law source* hides how the first move is found: the explicit tables (point location and
one affine map) or the online QP reference (:mod:`uqh_empc.online_source`). The
:class:`~uqh_empc.runtime.controller.Controller` talks to it through :class:`LawSource` only,
so both run through the very same estimator, switching, clipping and saturation code.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from uqh_empc.config import Config
from uqh_empc.loops import loop_spec
from uqh_empc.runtime.status import Status

__all__ = ["ModeModel", "LawSource", "SlackLawSource"]


@dataclass(frozen=True, eq=False)
class ModeModel:
    """The discrete prediction model, parameter box and input bounds of one mode (read-only).

    Attributes
    ----------
    loop : {"attitude", "altitude"}
    j : int
        Mode number (1-based).
    A_d : (n_x, n_x) ndarray
    B_d : (n_x, n_u) ndarray
    B_dist : (n_x, n_d) ndarray
        ``x+ = A_d x + B_d u + B_dist d`` in the loop's error coordinates.
    u_ss_map : (n_u, n_d) ndarray
        ``u_ss = u_ss_map @ d`` (D-20).
    theta_lo, theta_hi : (n_theta,) ndarray
        The mode's mpQP parameter box (section 5.8 order).
    u_min, u_max : (n_u,) ndarray
        Hard bounds of the MPC input (attitude ``[U2, U3, U4]``, altitude ``dU1``).

    Raises
    ------
    ValueError
        If ``loop`` or ``j`` is invalid, an array has the wrong shape or a non-finite
        entry, or a lower bound exceeds its upper bound (the message names the field).
    """

    loop: str
    j: int
    A_d: np.ndarray
    B_d: np.ndarray
    B_dist: np.ndarray
    u_ss_map: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray

    def __post_init__(self) -> None:
        spec = loop_spec(self.loop)
        if isinstance(self.j, bool) or not isinstance(self.j, (int, np.integer)) or self.j < 1:
            raise ValueError(f"ModeModel.j must be a positive integer; got {self.j!r}")
        object.__setattr__(self, "j", int(self.j))
        shapes = {
            "A_d": (spec.n_x, spec.n_x),
            "B_d": (spec.n_x, spec.n_u),
            "B_dist": (spec.n_x, spec.n_d),
            "u_ss_map": (spec.n_u, spec.n_d),
            "theta_lo": (spec.n_theta,),
            "theta_hi": (spec.n_theta,),
            "u_min": (spec.n_u,),
            "u_max": (spec.n_u,),
        }
        for name, shape in shapes.items():
            try:
                array = np.array(getattr(self, name), dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"ModeModel.{name} must be a real array of shape {shape}") from exc
            if array.shape != shape:
                raise ValueError(f"ModeModel.{name} must have shape {shape}; got {array.shape}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"ModeModel.{name} must be finite")
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        if np.any(self.theta_lo > self.theta_hi):
            k = int(np.flatnonzero(self.theta_lo > self.theta_hi)[0])
            raise ValueError(f"ModeModel.theta_lo[{k}] must not exceed theta_hi[{k}]")
        if np.any(self.u_min >= self.u_max):
            k = int(np.flatnonzero(self.u_min >= self.u_max)[0])
            raise ValueError(f"ModeModel.u_min[{k}] must be below u_max[{k}]")

    @property
    def n_theta(self) -> int:
        """Number of parameters."""
        return self.theta_lo.shape[0]


@runtime_checkable
class LawSource(Protocol):
    """Per-mode models and first-move laws of both loops.

    Attributes
    ----------
    config : Config
        The configuration the laws were built from (the estimator noise levels, the
        switching grid and hysteresis, the tilt limit, ``U1_ff``'s floor and the integral
        clamp are read from it).
    """

    @property
    def config(self) -> Config:  # pragma: no cover - protocol
        ...

    def mode_model(self, loop: str, j: int) -> ModeModel:  # pragma: no cover - protocol
        """The :class:`ModeModel` of mode ``j`` (1-based) of ``loop``."""
        ...

    def evaluate(self, loop: str, j: int, theta: np.ndarray) -> tuple[np.ndarray, Status, int]:  # pragma: no cover
        """The first move at ``theta``.

        Parameters
        ----------
        loop : {"attitude", "altitude"}
        j : int
            Mode (1-based).
        theta : (n_theta,) ndarray
            Parameter, already clipped to the mode's box by the controller.

        Returns
        -------
        du0 : (n_u,) ndarray
            First move (meaningful only when ``status.usable``).
        status : Status
            ``OK``, or why no first move was found (``OUTSIDE_BOX``, ``NON_FINITE``,
            ``BAD_TABLE``).
        region : int
            Critical-region index, or -1 when not applicable (online) or not found.
        """
        ...


@runtime_checkable
class SlackLawSource(LawSource, Protocol):
    """A law source that also reports the soft-constraint slack ``eps`` of the solution."""

    def evaluate_slack(
        self, loop: str, j: int, theta: np.ndarray
    ) -> tuple[np.ndarray, Status, int, float]:  # pragma: no cover - protocol
        """As :meth:`LawSource.evaluate`, plus the slack ``eps`` (NaN when not usable)."""
        ...
