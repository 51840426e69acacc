"""Small dense LPs through the native active-set solver (``lp_maximise`` in ``_native/lp.c``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpt import native

LP_OPTIMAL, LP_UNBOUNDED, LP_ABOVE, LP_MAXITER = 0, 1, 2, 3


@dataclass(frozen=True)
class LPResult:
    """Result of :func:`maximise`: status code, point ``x`` (n,), objective, iterations."""

    status: int
    x: np.ndarray
    objective: float
    iterations: int

    @property
    def optimal(self) -> bool:
        return self.status == LP_OPTIMAL


def maximise(
    A: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    x0: np.ndarray,
    stop_above: float = np.inf,
    max_iter: int = 2000,
) -> LPResult:
    r"""Maximise ``c'x`` subject to ``A x <= b`` from a feasible point ``x0``.

    .. math::

        \max_x c^\top x \quad \text{s.t.} \quad A x \le b

    Parameters
    ----------
    A : (m, n) ndarray
    b : (m,) ndarray
    c : (n,) ndarray
    x0 : (n,) ndarray
        A feasible start (slightly violated rows are treated as tight).
    stop_above : float
        Stop as soon as the objective exceeds this (status ``LP_ABOVE``).
    max_iter : int

    Returns
    -------
    LPResult
    """
    lib = native.library()
    A = np.ascontiguousarray(A, dtype=np.float64)
    m, n = A.shape
    b = np.ascontiguousarray(b, dtype=np.float64)
    c = np.ascontiguousarray(c, dtype=np.float64)
    x = np.array(x0, dtype=np.float64)
    if b.shape != (m,) or c.shape != (n,) or x.shape != (n,):
        raise ValueError(f"shapes do not match: A {A.shape}, b {b.shape}, c {c.shape}, x0 {x.shape}")
    dwork = np.zeros(lib.lp_work_doubles(m, n))
    iwork = np.zeros(lib.lp_work_ints(m, n), dtype=np.intc)
    obj = native.ctypes.c_double()
    iters = native.ctypes.c_int()
    status = lib.lp_maximise(
        m, n, native.ptr(A), native.ptr(b), native.ptr(c), None, native.ptr(x), float(stop_above), int(max_iter),
        native.ctypes.byref(obj), native.ctypes.byref(iters), native.ptr(dwork), native.ptr(iwork, native.ctypes.c_int),
    )  # fmt: skip
    return LPResult(int(status), x, float(obj.value), int(iters.value))


def facet_centre(rows: np.ndarray, j: int) -> tuple[np.ndarray, float] | None:
    """Chebyshev centre and radius of facet ``j`` of ``{x in [-1, 1]^n : rows[:, :-1] x <= rows[:, -1]}``.

    The centre lies on the hyperplane of row ``j`` (unit norm); the radius is
    measured within that hyperplane. Returns None when the facet is empty.
    """
    A, b = rows[:, :-1], rows[:, -1]
    q, n = A.shape
    a = A[j]
    if n == 1:
        x = np.array([b[j] * a[0]])
        others = np.delete(np.arange(q), j)
        if np.all(A[others] @ x <= b[others]) and abs(x[0]) <= 1.0:
            return x, 1.0
        return None
    # orthonormal basis N of the hyperplane's directions
    _, _, vt = np.linalg.svd(a[None, :])
    N = vt[1:].T
    x0 = b[j] * a
    others = np.delete(np.arange(q), j)
    Ao = np.vstack([A[others], np.eye(n), -np.eye(n)])
    bo = np.concatenate([b[others], np.ones(2 * n)])
    AN = Ao @ N
    rn = np.linalg.norm(AN, axis=1)
    keep = rn > 1e-14
    if np.any(~keep) and np.any(bo[~keep] - Ao[~keep] @ x0 < 0):
        return None
    AN, rn, bo, Ao = AN[keep], rn[keep], bo[keep], Ao[keep]
    rhs = bo - Ao @ x0
    rows_lp = np.hstack([AN, rn[:, None]])
    y0 = np.zeros(n)
    y0[-1] = min(float(np.min(rhs / np.maximum(rn, 1e-300))), 1.0) if rhs.size else 1.0
    res = maximise(np.vstack([rows_lp, np.r_[np.zeros(n - 1), 1.0]]), np.r_[rhs, 2.0], np.r_[np.zeros(n - 1), 1.0], y0)
    if not res.optimal or res.x[-1] < 0:
        return None
    return x0 + N @ res.x[:-1], float(res.x[-1])
