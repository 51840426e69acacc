"""The online reference controller: the condensed QP of :func:`uqh_empc.mpc.condense`, solved by OSQP.

Every explicit table is checked against this solver (section 5.9: eps_abs = eps_rel = 1e-9,
polishing on). The QP is built by :func:`~uqh_empc.mpc.condense` only, so the table and the
reference can never solve different problems. OSQP's answer is refined on its active set and
checked by the KKT conditions; where the check fails a dual active-set solve answers instead
(decisions O-1 and O-8 in ``docs/decisions.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from mpt.refine import refine, satisfies_kkt
from uqh_empc.config import Config
from uqh_empc.mpc import condense

__all__ = ["OsqpSettings", "OnlineStatus", "OnlineSolution", "OnlineSolveError", "OnlineMPC"]


@dataclass(frozen=True)
class OsqpSettings:
    """OSQP settings of the reference solver (names as in OSQP >= 1.0).

    Attributes
    ----------
    eps_abs, eps_rel : float
        Absolute and relative termination tolerances.
    polishing : bool
        Solution polishing (an active-set refinement; makes the solution exact to
        rounding when the active set is identified).
    warm_starting : bool
        Start each solve from the previous solution.
    max_iter : int
        ADMM iteration limit.
    polish_refine_iter : int
        Iterative-refinement steps of the polishing.
    refine : bool
        Refine a solved answer by an exact solve on its guessed active set that tolerates
        dependent rows, and accept it only if it passes the KKT conditions
        (:mod:`mpt.refine`): every solved answer with ``verify``, else only where OSQP's
        polishing fails. Needed where polishing fails (points where the active rows are
        linearly dependent, which the condensed MPC QPs have in full-dimensional sets) and
        where it succeeds only to its regularisation (near facets of the ill-conditioned
        altitude QPs a polished answer is up to 4e-7 of the input range off).
    verify : bool
        Check every answer by the KKT conditions (:func:`mpt.refine.satisfies_kkt`); where
        it fails (near facets OSQP can polish onto a wrong active set, or stop at its
        iteration limit), solve the same QP by a dual active-set method (DAQP, through
        :class:`mpt.oracle.QPOracle`) and take its answer wherever it has one
        (decision O-8).
    """

    eps_abs: float = 1e-9
    eps_rel: float = 1e-9
    polishing: bool = True
    warm_starting: bool = True
    max_iter: int = 200_000
    polish_refine_iter: int = 10
    refine: bool = True
    verify: bool = True

    def __post_init__(self) -> None:
        for name in ("eps_abs", "eps_rel"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 < value < 1.0:
                raise ValueError(f"OsqpSettings.{name} must be a float in (0, 1); got {value!r}")
        for name in ("max_iter", "polish_refine_iter"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"OsqpSettings.{name} must be a positive integer; got {value!r}")
        for name in ("polishing", "warm_starting", "refine", "verify"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"OsqpSettings.{name} must be a bool")

    def as_dict(self) -> dict:
        """Keyword arguments for ``osqp.OSQP.setup`` (verbose off)."""
        return {
            "eps_abs": self.eps_abs,
            "eps_rel": self.eps_rel,
            "polishing": self.polishing,
            "warm_starting": self.warm_starting,
            "max_iter": self.max_iter,
            "polish_refine_iter": self.polish_refine_iter,
            "verbose": False,
        }


class OnlineStatus(IntEnum):
    """Outcome of one online solve."""

    SOLVED = 0
    SOLVED_INACCURATE = 1
    MAX_ITER_REACHED = 2
    INFEASIBLE = 3
    FAILED = 4


def _osqp_sigint() -> int:
    from osqp import SolverStatus

    return int(SolverStatus.OSQP_SIGINT)


def _status(status_val: int) -> OnlineStatus:
    from osqp import SolverStatus

    if status_val == SolverStatus.OSQP_SOLVED:
        return OnlineStatus.SOLVED
    if status_val == SolverStatus.OSQP_SOLVED_INACCURATE:
        return OnlineStatus.SOLVED_INACCURATE
    if status_val == SolverStatus.OSQP_MAX_ITER_REACHED:
        return OnlineStatus.MAX_ITER_REACHED
    if status_val in (
        SolverStatus.OSQP_PRIMAL_INFEASIBLE,
        SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE,
        SolverStatus.OSQP_DUAL_INFEASIBLE,
        SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE,
    ):
        return OnlineStatus.INFEASIBLE
    return OnlineStatus.FAILED


@dataclass(frozen=True, eq=False)
class OnlineSolution:
    """One online solve.

    Attributes
    ----------
    z : (n_z,) ndarray
        ``[du0, du1, ..., eps]`` (read-only; NaN unless the status is a solved one).
    status : OnlineStatus
    polished : bool
        Whether OSQP's polishing succeeded.
    refined : bool
        Whether the KKT-verified active-set refinement replaced OSQP's answer.
    iterations : int
        ADMM iterations.
    objective : float
        ``1/2 z'Hz + (f + F theta)'z`` (constant terms of the MPC cost excluded).
    verified : bool
        Whether ``z`` passed a KKT check: the refinement's, or the check of
        ``OsqpSettings.verify`` (without it, a polished answer is not checked).
    exact : bool
        Whether ``z`` comes from the dual active-set solve that replaces an OSQP answer
        failing the check (``status`` is then SOLVED whatever OSQP reported; ``verified``
        tells whether the exact answer passes the check itself: at nearly dependent active
        rows neither may, and the active-set answer is the more accurate one).
    """

    z: np.ndarray
    status: OnlineStatus
    polished: bool
    refined: bool
    iterations: int
    objective: float = field(default=float("nan"))
    verified: bool = False
    exact: bool = False


class OnlineSolveError(RuntimeError):
    """The online QP could not be solved to the requested accuracy."""


class OnlineMPC:
    """OSQP on the condensed QP of one mode; warm-started across calls.

    Parameters
    ----------
    config : Config
    loop : {"attitude", "altitude"}
    mode : int
        1-based mode number.
    settings : OsqpSettings, optional

    Attributes
    ----------
    problem : mpt.MPQP
        The condensed QP (from :func:`uqh_empc.mpc.condense`).
    layout : ParameterLayout
    """

    def __init__(self, config: Config, loop: str, mode: int, settings: OsqpSettings | None = None) -> None:
        import osqp
        import scipy.sparse as sp

        self.settings = OsqpSettings() if settings is None else settings
        if not isinstance(self.settings, OsqpSettings):
            raise TypeError(f"settings must be an OsqpSettings; got {type(settings).__name__}")
        self.problem, self.layout = condense(config, loop, mode)
        self.loop = loop
        self.mode = int(mode)
        prob = self.problem
        self._solver = osqp.OSQP()
        self._lower = np.full(prob.n_constraints, -np.inf)
        self._exact = None  # the fallback's QPOracle, built on first use
        self._solver.setup(
            sp.triu(sp.csc_matrix(prob.H), format="csc"),
            np.array(prob.f + prob.F @ (0.5 * (prob.theta_lo + prob.theta_hi))),
            sp.csc_matrix(prob.G),
            self._lower,
            np.array(prob.w + prob.S @ (0.5 * (prob.theta_lo + prob.theta_hi))),
            **self.settings.as_dict(),
        )

    def _theta(self, theta) -> np.ndarray:
        try:
            array = np.array(theta, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"theta must be a real array of shape ({self.layout.n_theta},)") from exc
        if array.shape != (self.layout.n_theta,):
            raise ValueError(f"theta must have shape ({self.layout.n_theta},); got {array.shape}")
        if not np.all(np.isfinite(array)):
            bad = int(np.flatnonzero(~np.isfinite(array))[0])
            raise ValueError(f"theta must be finite; component {bad} ({self.layout.names[bad]}) is {array[bad]}")
        return array

    def solve(self, theta) -> OnlineSolution:
        """Solve the QP at ``theta``.

        Parameters
        ----------
        theta : (n_theta,) array_like
            Parameter in the order of ``layout.names``; it is not clipped to the box.

        Returns
        -------
        OnlineSolution

        Raises
        ------
        ValueError
            If ``theta`` has the wrong shape or a non-finite entry.
        """
        theta = self._theta(theta)
        prob = self.problem
        q = prob.f + prob.F @ theta
        b = prob.w + prob.S @ theta
        self._solver.update(q=q, u=b)
        result = self._solver.solve(raise_error=False)
        if result.info.status_val == _osqp_sigint():
            # OSQP takes SIGINT for itself while it solves (its own handler, restored after): the
            # user's Ctrl-C ends this solve, then the command, as anywhere else
            raise KeyboardInterrupt
        status = _status(result.info.status_val)
        solved = status in (OnlineStatus.SOLVED, OnlineStatus.SOLVED_INACCURATE)
        z = np.array(result.x, dtype=np.float64) if solved else np.full(prob.n_z, np.nan)
        polished = bool(result.info.status_polish == 1)
        refined = verified = exact = False
        # the refinement: of every solved answer under verify, else where polishing failed (O-1)
        if status == OnlineStatus.SOLVED and self.settings.refine and (self.settings.verify or not polished):
            better = refine(prob.H, q, prob.G, b, z)
            if better is not None:
                z, refined, verified = better, True, True
        if self.settings.verify and not verified:
            verified = status == OnlineStatus.SOLVED and satisfies_kkt(prob.H, q, prob.G, b, z)
            if not verified:  # the dual active-set answer, wherever it has one
                answer = self._exact_solver().solve(theta)
                if answer.solved:
                    z, status, exact, solved = np.array(answer.z, dtype=np.float64), OnlineStatus.SOLVED, True, True
                    verified = satisfies_kkt(prob.H, q, prob.G, b, z)
        z.setflags(write=False)
        return OnlineSolution(
            z=z,
            status=status,
            polished=polished,
            refined=refined,
            iterations=int(result.info.iter),
            objective=prob.objective(z, theta) if solved else float("nan"),
            verified=verified,
            exact=exact,
        )

    def _exact_solver(self):
        """The dual active-set solver of the fallback (built on first use)."""
        if self._exact is None:
            from mpt.oracle import QPOracle

            self._exact = QPOracle(self.problem, "daqp")
        return self._exact

    def first_move(self, theta) -> np.ndarray:
        """The first input move ``du0`` ``(n_u,)`` at ``theta``; apply ``u = u_prev + du0``.

        Raises
        ------
        ValueError
            If ``theta`` has the wrong shape or a non-finite entry.
        OnlineSolveError
            If OSQP does not report ``solved``.
        """
        solution = self.solve(theta)
        if solution.status != OnlineStatus.SOLVED:
            raise OnlineSolveError(
                f"OSQP did not solve the {self.loop} mode {self.mode} QP: {solution.status.name}"
            )
        return np.array(solution.z[self.layout.du0_slice])
