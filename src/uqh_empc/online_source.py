"""The online QP reference as a law source for :class:`uqh_empc.runtime.Controller`.

Per loop and mode, the model comes from :func:`uqh_empc.mpc.mpc_spec` and the first move
from :class:`uqh_empc.online.OnlineMPC` (OSQP on the condensed QP of
:func:`uqh_empc.mpc.condense`, eps 1e-9, polishing on), built lazily on first use. This is
the very same QP the explicit tables are built from, so a controller on this source and one
on the tables differ only in how the first move is found.
"""

from __future__ import annotations

import numpy as np

from uqh_empc.config import Config
from uqh_empc.loops import loop_spec
from uqh_empc.mpc import mpc_spec
from uqh_empc.online import OnlineMPC, OnlineStatus, OsqpSettings
from uqh_empc.runtime.source import ModeModel
from uqh_empc.runtime.status import Status

__all__ = ["OnlineLawSource", "mode_model_from_spec"]

NO_REGION = -1
"""Region index reported by the online source (no partition)."""


def mode_model_from_spec(config: Config, loop: str, j: int) -> ModeModel:
    """The :class:`ModeModel` of mode ``j`` of ``loop`` from :func:`uqh_empc.mpc.mpc_spec`."""
    spec = mpc_spec(config, loop, j)
    mode = spec.mode
    return ModeModel(
        loop=loop,
        j=j,
        A_d=mode.A_d,
        B_d=mode.B_d,
        B_dist=mode.B_dist,
        u_ss_map=spec.u_ss_map,
        theta_lo=mode.theta_lo,
        theta_hi=mode.theta_hi,
        u_min=mode.u_min,
        u_max=mode.u_max,
    )


class OnlineLawSource:
    """First moves by OSQP, one :class:`~uqh_empc.online.OnlineMPC` per loop and mode (lazy).

    Parameters
    ----------
    config : Config
    settings : OsqpSettings, optional

    Notes
    -----
    ``evaluate`` refuses a parameter outside the mode's box (``OUTSIDE_BOX``) or with a
    non-finite entry (``NON_FINITE``), as a table would; a solve that does not reach
    OSQP's ``solved`` status is reported as ``BAD_TABLE`` (no usable first move).
    """

    def __init__(self, config: Config, settings: OsqpSettings | None = None) -> None:
        if not isinstance(config, Config):
            raise TypeError(f"config must be a Config; got {type(config).__name__}")
        self._config = config
        self._settings = OsqpSettings() if settings is None else settings
        self._models: dict[tuple[str, int], ModeModel] = {}
        self._solvers: dict[tuple[str, int], OnlineMPC] = {}

    @property
    def config(self) -> Config:
        """The configuration."""
        return self._config

    def _key(self, loop: str, j: int) -> tuple[str, int]:
        loop_spec(loop)
        n = self._config.loop(loop).n_modes
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= n:
            raise ValueError(f"mode must be an integer in 1..{n} for the {loop} loop; got {j!r}")
        return loop, int(j)

    def mode_model(self, loop: str, j: int) -> ModeModel:
        """The :class:`ModeModel` of mode ``j`` of ``loop`` (cached)."""
        key = self._key(loop, j)
        if key not in self._models:
            self._models[key] = mode_model_from_spec(self._config, *key)
        return self._models[key]

    def solver(self, loop: str, j: int) -> OnlineMPC:
        """The (lazily built) :class:`~uqh_empc.online.OnlineMPC` of mode ``j`` of ``loop``."""
        key = self._key(loop, j)
        if key not in self._solvers:
            self._solvers[key] = OnlineMPC(self._config, *key, settings=self._settings)
        return self._solvers[key]

    def evaluate_slack(self, loop: str, j: int, theta) -> tuple[np.ndarray, Status, int, float]:
        """First move, status, region (-1) and the slack ``eps`` at ``theta`` ``(n_theta,)``."""
        model = self.mode_model(loop, j)
        theta = np.asarray(theta, dtype=np.float64)
        n_u = model.u_min.shape[0]
        nan = np.full(n_u, np.nan)
        if theta.shape != (model.n_theta,):
            raise ValueError(f"theta must have shape ({model.n_theta},); got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            return nan, Status.NON_FINITE, NO_REGION, float("nan")
        if np.any(theta < model.theta_lo) or np.any(theta > model.theta_hi):
            return nan, Status.OUTSIDE_BOX, NO_REGION, float("nan")
        solver = self.solver(loop, j)
        solution = solver.solve(theta)
        if solution.status != OnlineStatus.SOLVED:
            return nan, Status.BAD_TABLE, NO_REGION, float("nan")
        z = solution.z
        return np.array(z[solver.layout.du0_slice]), Status.OK, NO_REGION, float(z[solver.layout.eps_index])

    def evaluate(self, loop: str, j: int, theta) -> tuple[np.ndarray, Status, int]:
        """First move ``(n_u,)``, status and region (-1) at ``theta`` ``(n_theta,)``."""
        du0, status, region, _ = self.evaluate_slack(loop, j, theta)
        return du0, status, region
