r"""The mpQP in dual (least-distance) form and the per-active-set kernel.

With ``H = R'R``, the substitution ``u = R z + R^{-T}(f + F theta)`` turns the mpQP
into the least-distance problem ``min 1/2 |u|^2  s.t.  M u <= d(theta)`` with
``M = G R^{-1}`` and ``d(theta) = w + S theta + G H^{-1}(f + F theta)``. For an
active set ``A`` everything the solver needs is affine in the (normalised)
parameter and costs one small orthogonalisation ``M_A = L Q`` of the active dual
rows -- whose failure (a row in the span of the others) is the LICQ test:

.. math::

    W = L^{-1} d_A(\vartheta),\quad
    \lambda_A = -L^{-\top} W, \quad
    \mu_I = d_I(\vartheta) - M_I Q^\top W, \quad
    z = z_f(\vartheta) + R^{-1} Q^\top W,

with ``z_f = -H^{-1}(f + F theta)``. Working with ``Q`` and ``L`` instead of the
Gram matrix ``M M'`` keeps the condition number unsquared, and recovering ``z``
through ``R^{-1}`` instead of ``H^{-1}`` keeps nearly singular Hessians usable.
The critical region is ``{lambda_A >= 0, mu_I >= 0} ∩ box``; the native kernel
builds its normalised half-spaces, tests them with one Chebyshev LP and
removes the redundant ones.

The dual-form recovery ``z = z_f + R^{-1} Q' W`` cancels when the unconstrained
optimiser is much larger than the constrained one (nearly singular ``H``: on
the CDC problem 23, ``|z_f| ~ 1e6`` against ``|z| ~ 10`` loses five digits).
The stored laws of a full region are therefore re-solved from the primal KKT
system (:func:`primal_laws`: one LU factorisation, ``n + 1`` right-hand sides,
mixed-precision iterative refinement); the kernel's laws only serve the
region's half-spaces.
"""

from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass

import numpy as np

from mpt import native
from mpt.normalization import Normalization
from mpt.problem import MPQP
from mpt.status import CandidateStatus
from mpt.tolerances import Tolerances

FLAG_MINIMAL = 1

FLAG_PRIMAL_LAWS = 2

REFINEMENT_STEPS = 2
"""Mixed-precision refinement steps of :func:`primal_laws` (each gains ``-log10(cond eps)`` digits);
mirrors ``MPT_PRIMAL_REFINE_STEPS`` of the kernel, which the solver uses."""

PRIMAL_LAWS = True
"""Whether full regions store the primal KKT laws (:func:`primal_laws`) instead of the kernel's dual-form ones."""


@dataclass(frozen=True, eq=False)
class DualForm:
    """The normalised mpQP in dual form (all arrays C-contiguous float64).

    Parameters
    ----------
    M : (m, n_z) ndarray
        Dual rows ``G R^{-1}`` (``H = R'R``).
    Mnorm : (m,) ndarray
        Their norms.
    D : (m, n + 1) ndarray
        Right-hand side law ``d = D [vartheta; 1]``.
    Rinv : (n_z, n_z) ndarray
        ``R^{-1}`` (upper triangular).
    Zf : (n_z, n + 1) ndarray
        Unconstrained optimiser law.
    dnorm : (m,) ndarray
        Row norms of ``D``, the scale references of the constant-row tests.
    H : (n_z, n_z) ndarray
        The Hessian (for the primal KKT solve of the stored laws).
    G : (m, n_z) ndarray
        The constraint matrix.
    C : (n_z, n + 1) ndarray
        Linear cost law ``f + F theta = C [vartheta; 1]``.
    E : (m, n + 1) ndarray
        Right-hand side law ``w + S theta = E [vartheta; 1]``.
    incompatible : tuple of int
        Bitmask per row of the rows it can never be active together with
        (parallel or anti-parallel dual rows).
    """

    M: np.ndarray
    Mnorm: np.ndarray
    D: np.ndarray
    Rinv: np.ndarray
    Zf: np.ndarray
    dnorm: np.ndarray
    H: np.ndarray
    G: np.ndarray
    C: np.ndarray
    E: np.ndarray
    incompatible: tuple[int, ...]

    @property
    def m(self) -> int:
        return self.M.shape[0]

    @property
    def n(self) -> int:
        return self.D.shape[1] - 1

    @property
    def n_z(self) -> int:
        return self.M.shape[1]

    def digest(self) -> str:
        """A content hash (used to cache the native problem in executor workers)."""
        h = hashlib.sha256()
        for a in (self.M, self.D, self.Rinv, self.Zf, self.H, self.G, self.C, self.E):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()


def build_dual(problem: MPQP, normalization: Normalization, tolerances: Tolerances) -> DualForm:
    """Form the dual data of ``problem`` in the unit-box coordinates of ``normalization``."""
    from scipy.linalg import solve_triangular

    free = normalization.free
    c, s = normalization.center, normalization.scale
    f_n = problem.f + problem.F @ c
    F_n = problem.F[:, free] * s[free]
    w_n = problem.w + problem.S @ c
    S_n = problem.S[:, free] * s[free]
    L = np.linalg.cholesky(problem.H)  # H = L L' = R'R with R = L'
    Rinv = solve_triangular(L.T, np.eye(problem.n_z), lower=False)
    G = problem.G
    M = solve_triangular(L, G.T, lower=True).T if G.shape[0] else np.zeros((0, problem.n_z))
    Mnorm = np.sqrt(np.sum(M * M, axis=1))
    # z_f = -H^{-1}(f + F theta) = -R^{-1} R^{-T} (f + F theta)
    Zf = -Rinv @ solve_triangular(L, np.column_stack([F_n, f_n]), lower=True)
    D = np.column_stack([S_n, w_n]) - G @ Zf
    dnorm = np.sqrt(np.sum(D * D, axis=1))
    incompatible = _incompatible_pairs(M, Mnorm, tolerances)
    primal = (problem.H, G, np.column_stack([F_n, f_n]), np.column_stack([S_n, w_n]))
    arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in (M, Mnorm, D, Rinv, Zf, dnorm, *primal)]
    for a in arrays:
        a.setflags(write=False)
    return DualForm(*arrays, incompatible=incompatible)


def primal_laws(
    dual: DualForm, active: tuple[int, ...], steps: int = REFINEMENT_STEPS
) -> tuple[np.ndarray, np.ndarray] | None:
    """The optimiser and multiplier laws of an active set from the primal KKT system.

    Solves ``[[H, G_A'], [G_A, 0]] [Z; Lambda] = [-C; E_A]`` by LU with partial
    pivoting and ``steps`` steps of mixed-precision iterative
    refinement (residuals in ``long double``), in the native kernel
    (``mpt_primal_laws``, the same code the solver runs on every full region when
    :data:`PRIMAL_LAWS` is set). Plain double LU leaves errors of
    ``cond(KKT) eps |Z|`` in the coefficients, in no particular direction, so a
    law with large cancelling coefficients (nearly singular ``H``) can be off by
    1e-5 where it is evaluated; the refined law is the exact one rounded (where
    ``long double`` is wider than double, as on x86-64 Linux; elsewhere the
    refinement is in fixed precision and the bound is ``cond eps`` again).

    Parameters
    ----------
    dual : DualForm
    active : tuple of int
        The active rows (LICQ must hold, so the KKT matrix is nonsingular).
    steps : int, optional
        Refinement steps (default :data:`REFINEMENT_STEPS`, the solver's; 0 is plain LU).

    Returns
    -------
    (Z, Lambda) : ((n_z, n + 1) ndarray, (|A|, n + 1) ndarray), or None
        ``None`` if an LU pivot is exactly zero (singular KKT matrix) or the
        solution is not finite.
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or not 0 <= steps <= 8:
        raise ValueError(f"steps must be an integer in [0, 8]; got {steps!r}")
    lib = native.library()
    nz, n1, k = dual.n_z, dual.n + 1, len(active)
    idx = np.ascontiguousarray(active, dtype=np.intc)
    if idx.size and (idx.min() < 0 or idx.max() >= dual.m):
        raise ValueError(f"active must hold row indices in [0, {dual.m}); got {tuple(active)}")
    problem = _native_problem(dual, Tolerances(), 1)
    z = np.zeros((nz, n1))
    lam = np.zeros((k, n1))
    work = np.zeros(lib.mpt_primal_work_doubles(nz, k, dual.n))
    iwork = np.zeros(nz + k + 1, dtype=np.intc)
    status = lib.mpt_primal_laws(
        problem, k, native.ptr(idx, native.ctypes.c_int), int(steps), None, native.ptr(z), native.ptr(lam), None,
        native.ptr(work), native.ptr(iwork, native.ctypes.c_int),
    )  # fmt: skip
    return None if status != 0 else (z, lam)


def _native_problem(dual: DualForm, tolerances: Tolerances, max_lp_iterations: int) -> native.Problem:
    """The kernel's view of ``dual`` (pointers into its arrays: keep ``dual`` alive while it is used)."""
    return native.Problem(
        m=dual.m,
        n=dual.n,
        nz=dual.n_z,
        M=native.ptr(dual.M),
        Mnorm=native.ptr(dual.Mnorm),
        D=native.ptr(dual.D),
        Rinv=native.ptr(dual.Rinv),
        Zf=native.ptr(dual.Zf),
        dnorm=native.ptr(dual.dnorm),
        H=native.ptr(dual.H),
        G=native.ptr(dual.G),
        C=native.ptr(dual.C),
        E=native.ptr(dual.E),
        tol_zero=tolerances.zero_row,
        tol_licq=tolerances.licq_pivot,
        tol_radius=tolerances.min_radius,
        tol_feas=tolerances.feasibility,
        tol_red=tolerances.redundancy,
        tol_dup=tolerances.hyperplane,
        max_lp_iter=max_lp_iterations,
    )


def _incompatible_pairs(M: np.ndarray, Mnorm: np.ndarray, tolerances: Tolerances) -> tuple[int, ...]:
    """Rows whose dual rows are parallel or anti-parallel are never active together (LICQ)."""
    m = M.shape[0]
    masks = [0] * m
    nz = np.flatnonzero(Mnorm > 0)
    if nz.size:
        U = M[nz] / Mnorm[nz, None]
        cos = np.clip(U @ U.T, -1.0, 1.0)
        close = np.sqrt(np.maximum(1.0 - cos * cos, 0.0)) <= tolerances.licq_pivot
        for a, i in enumerate(nz):
            mask = 0
            for b in np.flatnonzero(close[a]):
                if b != a:
                    mask |= 1 << int(nz[b])
            masks[int(i)] = mask
    return tuple(masks)


@dataclass
class CandidateBatch:
    """Results of evaluating candidate active sets (one entry per candidate).

    Attributes
    ----------
    status : (c,) int ndarray
        :class:`mpt.status.CandidateStatus` codes.
    centres : (c, n) ndarray
        Chebyshev centres (meaningful for FULL and LOWER).
    radii : (c,) ndarray
    rows : list of (q_i, n + 1) ndarray or None
        Normalised half-spaces ``[a, b]`` (``a' vartheta <= b``) of full regions.
    row_ids : list of (q_i,) int ndarray or None
        Row identifiers: ``< m`` a constraint (multiplier row if active, slack
        row otherwise), ``m + j`` the upper and ``m + n + j`` the lower box face.
    lambdas, laws : list of ndarray or None
        Multiplier law ``(|A|, n + 1)`` and optimiser law ``(n_z, n + 1)`` of full regions.
    lambda_centres : list of (|A|,) ndarray or None
        The multipliers at the Chebyshev centre, solved there (one more right-hand
        side of the KKT solve), not evaluated from the law.
    aux : list of tuple of int
        For full regions: constraint rows identical to a kept facet (the walk
        crosses them as well); for WEAK candidates: the identically-zero rows
        whose lexicographic sign rejects the set (the walk toggles them); for
        LICQ failures: the rows of the linear dependency found (the walk
        removes one of them).
    stats : (4,) int ndarray
        LPs solved, LP iterations, LP failures, unused.
    """

    status: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    rows: list
    row_ids: list
    lambdas: list
    lambda_centres: list
    laws: list
    aux: list
    stats: np.ndarray


class Evaluator:
    """Evaluates candidate active sets with the native kernel (one per process)."""

    def __init__(self, dual: DualForm, tolerances: Tolerances, max_lp_iterations: int) -> None:
        self.dual = dual
        self._lib = native.library()
        m, n, nz = dual.m, dual.n, dual.n_z
        self._problem = _native_problem(dual, tolerances, max_lp_iterations)
        self._dwork = np.zeros(self._lib.mpt_work_doubles(m, n, nz))
        self._iwork = np.zeros(self._lib.mpt_work_ints(m, n, nz), dtype=np.intc)

    def evaluate(self, active_sets: list[tuple[int, ...]], minimal: bool = True) -> CandidateBatch:
        """Evaluate each active set (sorted row indices) and return the batch results."""
        dual = self.dual
        m, n, nz = dual.m, dual.n, dual.n_z
        R, n1 = m + 2 * n, n + 1
        c = len(active_sets)
        offsets = np.zeros(c + 1, dtype=np.intc)
        offsets[1:] = np.cumsum([len(a) for a in active_sets])
        indices = np.fromiter((i for a in active_sets for i in a), dtype=np.intc, count=int(offsets[-1]))
        status = np.zeros(c, dtype=np.intc)
        centres = np.zeros((c, n))
        radii = np.zeros(c)
        n_rows = np.zeros(c, dtype=np.intc)
        row_ids = np.zeros((c, R), dtype=np.intc)
        rows = np.zeros((c, R, n1))
        lams = np.zeros((c, nz, n1))
        lam_centres = np.zeros((c, nz))
        zs = np.zeros((c, nz, n1))
        n_aux = np.zeros(c, dtype=np.intc)
        aux = np.zeros((c, R), dtype=np.intc)
        stats = np.zeros(4, dtype=np.longlong)
        self._lib.mpt_evaluate_batch(
            self._problem, c, native.ptr(offsets, native.ctypes.c_int), native.ptr(indices, native.ctypes.c_int),
            (FLAG_MINIMAL if minimal else 0) | (FLAG_PRIMAL_LAWS if PRIMAL_LAWS else 0),
            native.ptr(status, native.ctypes.c_int), native.ptr(centres), native.ptr(radii),
            native.ptr(n_rows, native.ctypes.c_int), native.ptr(row_ids, native.ctypes.c_int), native.ptr(rows),
            native.ptr(lams), native.ptr(lam_centres), native.ptr(zs), native.ptr(n_aux, native.ctypes.c_int), native.ptr(aux, native.ctypes.c_int),
            native.ptr(self._dwork), native.ptr(self._iwork, native.ctypes.c_int),
            native.ptr(stats, native.ctypes.c_longlong),
        )  # fmt: skip
        out_rows: list = [None] * c
        out_ids: list = [None] * c
        out_lams: list = [None] * c
        out_lamc: list = [None] * c
        out_laws: list = [None] * c
        for i in np.flatnonzero(status == CandidateStatus.FULL):
            q = int(n_rows[i])
            k = len(active_sets[i])
            out_rows[i] = rows[i, :q].copy()
            out_ids[i] = row_ids[i, :q].copy()
            out_lams[i] = lams[i, :k].copy()
            out_lamc[i] = lam_centres[i, :k].copy()
            out_laws[i] = zs[i].copy()
        out_aux = [tuple(int(j) for j in aux[i, : n_aux[i]]) for i in range(c)]
        return CandidateBatch(
            status, centres, radii, out_rows, out_ids, out_lams, out_lamc, out_laws, out_aux, stats
        )


_worker_cache = threading.local()
"""Per thread: the cached evaluator (its native work arrays must not be shared between threads)."""


def evaluate_task(
    dual: DualForm, tolerances: Tolerances, max_lp_iterations: int, active_sets: list[tuple[int, ...]]
) -> CandidateBatch:
    """Executor task: evaluate a chunk of candidates (the evaluator is cached per worker)."""
    key = dual.digest() + repr(tolerances) + str(max_lp_iterations)
    cached = getattr(_worker_cache, "entry", None)
    if cached is None or cached[0] != key:
        cached = (key, Evaluator(dual, tolerances, max_lp_iterations))
        _worker_cache.entry = cached
    return cached[1].evaluate(active_sets)
