r"""Active-set refinement of an approximate QP solution, robust to LICQ failures.

OSQP's own polishing solves a regularised reduced KKT system and gives up when the active
rows are linearly dependent. The condensed MPC QPs have such points in full-dimensional sets
of parameters: with one slack for all prediction steps and inputs held after ``m``, several
soft rows of the same state are active at once (e.g. ``psi_dot`` at steps 1..5 plus three
input rows: 8 active rows on 7 variables). There OSQP's ADMM answer is only as good as its
tolerances (about 1e-6 of the input range at ``eps = 1e-9``).

This module guesses the active set from the approximate solution, solves the
equality-constrained QP

.. math::

    \min_z \tfrac12 z^\top H z + q^\top z \quad\text{s.t.}\quad G_A z = b_A

in the null space of :math:`G_A` (an SVD, so dependent rows are harmless; the primal
solution is unique because ``H`` is positive definite), and accepts it only if it passes the
KKT conditions: primal feasibility of every row, and a non-negative multiplier vector on
the active rows (non-negative least squares) with a small stationarity residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["RefineTolerances", "refine", "satisfies_kkt"]


@dataclass(frozen=True)
class RefineTolerances:
    """Named tolerances of :func:`refine`.

    Attributes
    ----------
    active : tuple of float
        Candidate thresholds on the scaled slack ``(b - G z) / (1 + |b|)`` below which a row
        is guessed active; tried in order until one passes the KKT check.
    rank : float
        Singular values below ``rank * s_max`` count as zero (dependent active rows).
    primal : float
        Allowed scaled violation ``(G z - b) / (1 + |b|)``, and allowed scaled residual of
        the active equalities.
    stationarity : float
        Allowed ``|H z + q + G_A' lambda| / max(1, |q|, |H z|)`` (2-norms).
    """

    active: tuple[float, ...] = (1e-7, 1e-5, 1e-9, 1e-3)
    rank: float = 1e-10
    primal: float = 1e-11
    stationarity: float = 1e-11


def _equality_qp(H: np.ndarray, q: np.ndarray, A: np.ndarray, b: np.ndarray, rank: float) -> np.ndarray:
    if A.shape[0] == 0:
        return -np.linalg.solve(H, q)
    U, s, Vt = np.linalg.svd(A)
    r = int(np.count_nonzero(s > rank * s[0])) if s.size and s[0] > 0.0 else 0
    z_p = Vt[:r].T @ ((U[:, :r].T @ b) / s[:r])
    N = Vt[r:].T
    if N.shape[1] == 0:
        return z_p
    y = -np.linalg.solve(N.T @ H @ N, N.T @ (H @ z_p + q))
    return z_p + N @ y


def _kkt_ok(H, q, G, b, z, active, tol: RefineTolerances) -> bool:
    from scipy.optimize import nnls

    scale = 1.0 + np.abs(b)
    residual = (G @ z - b) / scale
    if np.any(residual > tol.primal) or np.any(np.abs(residual[active]) > tol.primal):
        return False
    gradient = H @ z + q
    norm = max(1.0, float(np.linalg.norm(q)), float(np.linalg.norm(H @ z)))
    if not np.any(active):
        return float(np.linalg.norm(gradient)) <= tol.stationarity * norm
    _, rnorm = nnls(G[active].T, -gradient)
    return rnorm <= tol.stationarity * norm


def refine(H, q, G, b, z0, tolerances: RefineTolerances | None = None) -> np.ndarray | None:
    """Exact solution of ``min 1/2 z'Hz + q'z s.t. G z <= b`` near ``z0``, or None.

    Parameters
    ----------
    H : (n, n) ndarray
        Symmetric positive definite.
    q : (n,) ndarray
    G : (m, n) ndarray
    b : (m,) ndarray
    z0 : (n,) ndarray
        Approximate solution (e.g. from ADMM).
    tolerances : RefineTolerances, optional

    Returns
    -------
    (n,) ndarray or None
        The refined solution, verified by the KKT conditions; None when no candidate
        active set passes (keep ``z0`` then).
    """
    tol = RefineTolerances() if tolerances is None else tolerances
    for active in _candidate_sets(G, b, z0, tol):
        z = _equality_qp(H, q, G[active], b[active], tol.rank)
        if np.all(np.isfinite(z)) and _kkt_ok(H, q, G, b, z, active, tol):
            return z
    return None


def _candidate_sets(G, b, z, tol: RefineTolerances):
    """The distinct active-set guesses ``slack <= threshold`` at ``z``, in the order of ``tol.active``."""
    slack = (b - G @ z) / (1.0 + np.abs(b))
    tried: set[bytes] = set()
    for threshold in tol.active:
        active = slack <= threshold
        key = active.tobytes()
        if key not in tried:
            tried.add(key)
            yield active


def satisfies_kkt(H, q, G, b, z, tolerances: RefineTolerances | None = None) -> bool:
    """Whether ``z`` solves ``min 1/2 z'Hz + q'z s.t. G z <= b``, by the KKT conditions.

    ``z`` passes when, for one of the active-set guesses of :func:`refine`, it is primal
    feasible with the guessed rows tight and a non-negative multiplier vector on them makes
    the stationarity residual small (the tolerances of :class:`RefineTolerances`). For a
    strictly convex QP this certifies ``z`` optimal whichever solver produced it.

    Parameters
    ----------
    H : (n, n) ndarray
    q : (n,) ndarray
    G : (m, n) ndarray
    b : (m,) ndarray
    z : (n,) ndarray
    tolerances : RefineTolerances, optional

    Returns
    -------
    bool
        False for a non-finite ``z``.
    """
    tol = RefineTolerances() if tolerances is None else tolerances
    z = np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)):
        return False
    return any(_kkt_ok(H, q, G, b, z, active, tol) for active in _candidate_sets(G, b, z, tol))
