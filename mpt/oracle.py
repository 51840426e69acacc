"""Tight online QP solvers for one parameter of an mpQP: the oracles of the checks.

Three independent methods: DAQP (dual active set, exact to ~1e-14 on
well-conditioned problems), Clarabel (interior point at gap/feasibility
tolerances of 1e-12) and OSQP (ADMM at eps 1e-9 with polishing). Using two of
them keeps an oracle's own inaccuracy from being mistaken for a table error.

The iterative solvers' answers are never taken as they come: on the attitude
mpQPs of the seed controllers even Clarabel's "Solved" points are up to 5e-3
from the optimiser (and its "AlmostSolved" ones as far), so every Clarabel and
OSQP answer goes through the KKT-verified active-set refinement of
:func:`mpt.refine.refine`; an answer that does not pass is no verdict
(``solved=False``), never a wrong optimiser.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mpt.problem import MPQP
from mpt.refine import refine

ORACLES = ("daqp", "clarabel", "osqp")
_INF = 1e30


@dataclass(frozen=True)
class QPSolution:
    """One online QP solution.

    Attributes
    ----------
    z : (n_z,) ndarray
        Optimiser (NaN when not solved).
    lam : (m,) ndarray
        Constraint multipliers (>= 0).
    solved : bool
        True when the solver reports an optimal solution.
    infeasible : bool
        True when the solver (or a zero constraint row) proves the QP infeasible; a QP that is
        neither solved nor infeasible is a solver failure (no verdict).
    """

    z: np.ndarray
    lam: np.ndarray
    solved: bool
    infeasible: bool = False

    def active_set(self, tol: float) -> tuple[int, ...]:
        """Rows with a positive multiplier, ``lam_i > tol * (1 + max lam)``: strongly active rows."""
        if not self.solved:
            return ()
        threshold = tol * (1.0 + float(np.max(self.lam, initial=0.0)))
        return tuple(int(i) for i in np.flatnonzero(self.lam > threshold))


class QPOracle:
    """Solves the QP of ``problem`` at single parameters with one of :data:`ORACLES`."""

    def __init__(self, problem: MPQP, method: str = "daqp") -> None:
        if method not in ORACLES:
            raise ValueError(f"method must be one of {ORACLES}; got {method!r}")
        self.problem = problem
        self.method = method
        self._solve: Callable[[np.ndarray], QPSolution] = getattr(self, f"_setup_{method}")()

    def solve(self, theta: np.ndarray) -> QPSolution:
        """Solve at ``theta`` of shape ``(n_theta,)``."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (self.problem.n_theta,):
            raise ValueError(f"theta must have shape ({self.problem.n_theta},); got {theta.shape}")
        if not np.all(np.isfinite(theta)):
            raise ValueError("theta must be finite")
        return self._solve(theta)

    # -- DAQP ---------------------------------------------------------------
    def _setup_daqp(self) -> Callable[[np.ndarray], QPSolution]:
        """DAQP on unit-norm rows: with rows of very different norms (down to 3e-4 in the
        attitude problems) DAQP declares feasible QPs infeasible or returns infeasible points.
        Zero rows are parameter conditions, checked directly; the solution is verified."""
        import daqp

        p = self.problem
        H = np.array(p.H, order="C")  # writable copies: daqp takes memoryviews
        norms = np.linalg.norm(p.G, axis=1) if p.n_constraints else np.zeros(0)
        live = norms > 0.0
        scale = 1.0 / norms[live]
        G = np.array(p.G[live] * scale[:, None], order="C") if live.any() else np.zeros((0, p.n_z))
        blower = np.full(G.shape[0], -_INF)
        sense = np.zeros(G.shape[0], dtype=np.int32)
        settings = {"primal_tol": 1e-12, "dual_tol": 1e-14, "iter_limit": 100000}
        nan_z, nan_lam = np.full(p.n_z, np.nan), np.full(p.n_constraints, np.nan)

        def solve(theta: np.ndarray) -> QPSolution:
            rhs = p.w + p.S @ theta
            if np.any(rhs[~live] < 0.0):
                return QPSolution(nan_z, nan_lam, False, True)
            f = p.f + p.F @ theta
            x, _, exitflag, info = daqp.solve(H, f, G, np.ascontiguousarray(rhs[live] * scale), blower, sense, **settings)
            if exitflag not in (1, 2):
                return QPSolution(nan_z, nan_lam, False, exitflag == -1)
            z = np.asarray(x, dtype=float)
            slack = rhs[live] * scale - G @ z
            if slack.size and slack.min() < -1e-9 * (1.0 + np.abs(rhs[live] * scale).max()):
                return QPSolution(nan_z, nan_lam, False, False)  # an unverified "optimum": no verdict
            lam = np.zeros(p.n_constraints)
            lam[live] = np.maximum(np.asarray(info["lam"], dtype=float), 0.0) * scale
            return QPSolution(z, lam, True)

        return solve

    # -- Clarabel -----------------------------------------------------------
    def _setup_clarabel(self) -> Callable[[np.ndarray], QPSolution]:
        import clarabel
        from scipy import sparse

        p = self.problem
        P = sparse.triu(sparse.csc_matrix(p.H)).tocsc()
        A = sparse.csc_matrix(p.G) if p.n_constraints else sparse.csc_matrix((0, p.n_z))
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.tol_gap_abs = 1e-12
        settings.tol_gap_rel = 1e-12
        settings.tol_feas = 1e-12
        settings.tol_ktratio = 1e-10
        settings.max_iter = 500
        cones = [clarabel.NonnegativeConeT(p.n_constraints)] if p.n_constraints else []

        def solve(theta: np.ndarray) -> QPSolution:
            q = p.f + p.F @ theta
            b = p.w + p.S @ theta
            sol = clarabel.DefaultSolver(P, q, A, b, cones, settings).solve()
            status = str(sol.status)
            if status not in ("Solved", "AlmostSolved"):
                infeasible = status in ("PrimalInfeasible", "AlmostPrimalInfeasible")
                return QPSolution(np.full(p.n_z, np.nan), np.full(p.n_constraints, np.nan), False, infeasible)
            return _verified(p.H, q, p.G, b, np.asarray(sol.x, dtype=float), np.asarray(sol.z, dtype=float))

        return solve

    # -- OSQP ---------------------------------------------------------------
    def _setup_osqp(self) -> Callable[[np.ndarray], QPSolution]:
        import osqp
        from scipy import sparse

        p = self.problem
        solver = osqp.OSQP()
        P = sparse.triu(sparse.csc_matrix(p.H)).tocsc()
        A = sparse.csc_matrix(p.G) if p.n_constraints else sparse.csc_matrix((0, p.n_z))
        theta0 = 0.5 * (p.theta_lo + p.theta_hi)
        solver.setup(
            P, p.f + p.F @ theta0, A, np.full(p.n_constraints, -np.inf), p.w + p.S @ theta0,
            eps_abs=1e-9, eps_rel=1e-9, polishing=True, verbose=False, max_iter=200000,
        )  # fmt: skip

        def solve(theta: np.ndarray) -> QPSolution:
            solver.update(q=p.f + p.F @ theta, u=p.w + p.S @ theta)
            res = solver.solve(raise_error=False)
            if res.info.status_val == int(osqp.SolverStatus.OSQP_SIGINT):  # OSQP took the user's Ctrl-C for itself
                raise KeyboardInterrupt
            if res.info.status_val not in (1, 2):  # solved, solved inaccurate
                infeasible = res.info.status_val in (-3, 3)  # (inaccurate) infeasible
                return QPSolution(np.full(p.n_z, np.nan), np.full(p.n_constraints, np.nan), False, infeasible)
            b = p.w + p.S @ theta
            return _verified(p.H, p.f + p.F @ theta, p.G, b, np.asarray(res.x, dtype=float), np.asarray(res.y, dtype=float))

        return solve


def _verified(H, q, G, b, z0: np.ndarray, lam0: np.ndarray) -> QPSolution:
    """The KKT-verified refinement of an iterative solver's answer, or no verdict."""
    z = refine(H, q, G, b, z0)
    if z is None:
        return QPSolution(np.full(z0.shape, np.nan), np.full(lam0.shape, np.nan), False)
    return QPSolution(z, np.maximum(lam0, 0.0), True)
