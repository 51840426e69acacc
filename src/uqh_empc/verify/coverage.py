"""Facet coverage of a controller table (exact completeness) and the regions' Chebyshev centres.

See check 2 of :mod:`uqh_empc.verify` for the argument. All geometry is in the table's
normalised coordinates (the box is ``[-1, 1]^n``, rows have unit norm).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mpt import native
from mpt.validity import RowValidity
from mpt.lp import maximise
from uqh_empc.verify.report import MAX_LISTED, TOLERANCES, Coverage, Failure, VerifyTolerances, _theta_tuple

__all__ = ["check_coverage", "chebyshev_centres", "domain_halfspaces", "FOOT_MARGIN", "VALIDITY_BATCH"]

Progress = Callable[[str, str, int, int], None]
"""``progress(controller, stage, done, total)``."""

FOOT_MARGIN = 1e-6
"""In-plane margin (normalised) above which a facet is probed at the foot of the normal from its
region's Chebyshev centre instead of its own Chebyshev centre (an LP)."""

VALIDITY_BATCH = 4096
"""Facets per batch of validity LPs."""


def domain_halfspaces(table) -> np.ndarray | None:
    """The cone ``a' t <= 0`` (rows ``a``) of a stored table's fundamental domain, None for the whole box."""
    from mpt.symmetry import FundamentalDomain, SignedPermutation

    d = getattr(table, "domain", None)
    if d is None or d.order <= 1:
        return None
    elements = tuple(SignedPermutation(d.theta_perm[e], d.theta_sign[e]) for e in range(d.order))
    return FundamentalDomain(elements, d.keys).halfspaces


class _Geometry:
    """Signed rows of a table's regions, the regions by signed hyperplane reference, the box faces.

    A table of a fundamental domain (``domain``: the cone ``a' t <= 0`` of its rows) holds the
    regions meeting the domain whole; the geometry is that of each region cut by the domain (the
    domain's rows join every region's, and like the box faces they bound what must be covered).
    """

    def __init__(self, table, domain: np.ndarray | None = None) -> None:
        a = table.arrays
        if domain is None:
            domain = domain_halfspaces(table)
        self.table = table
        self.n = table.n_theta
        hp = np.asarray(a["hyperplanes"], dtype=np.float64)
        refs = np.asarray(a["region_rows"], dtype=np.intc)
        offsets = np.asarray(a["region_offsets"], dtype=np.longlong)
        q = 0 if domain is None else int(np.atleast_2d(domain).shape[0])
        if q:
            D = np.atleast_2d(np.asarray(domain, dtype=np.float64))
            hp = np.vstack([hp, np.hstack([D / np.linalg.norm(D, axis=1)[:, None], np.zeros((q, 1))])])
            counts = np.diff(offsets)
            extra = np.arange(hp.shape[0] - q + 1, hp.shape[0] + 1, dtype=np.intc)
            parts = [np.concatenate([refs[offsets[r] : offsets[r + 1]], extra]) for r in range(counts.size)]
            refs = np.concatenate(parts) if parts else refs
            offsets = np.concatenate([[0], np.cumsum(counts + q)]).astype(np.longlong)
        self.domain_rows = q
        self.hp = np.ascontiguousarray(hp)
        self.refs = np.ascontiguousarray(refs, dtype=np.intc)
        self.offsets = np.ascontiguousarray(offsets, dtype=np.longlong)
        self.N = int(self.offsets.shape[0] - 1)
        H = self.hp.shape[0]
        sign = np.where(self.refs > 0, 1.0, -1.0)
        rows = self.hp[np.abs(self.refs) - 1] * sign[:, None]
        self.rows = np.ascontiguousarray(rows)
        self.A = np.ascontiguousarray(rows[:, :-1])
        self.b = np.ascontiguousarray(rows[:, -1])
        counts = np.diff(self.offsets)
        self.region_of_row = np.repeat(np.arange(self.N), counts)
        normals = self.hp[:, :-1]
        peak = np.abs(normals).max(axis=1, initial=0.0)
        unit_axis = (np.count_nonzero(normals, axis=1) == 1) & np.isclose(peak, 1.0, rtol=0, atol=1e-12)
        self.box_hp = unit_axis & np.isclose(np.abs(self.hp[:, -1]), 1.0, rtol=0, atol=1e-12)
        # a stored row that is a face of the unit box, seen from inside (a't <= 1 with a = +-e_k), or
        # a boundary of the fundamental domain (not a facet: what lies beyond is the image of the domain)
        self.box_hp[H - q :] = True
        self.box_row = (self.box_hp[np.abs(self.refs) - 1] & (self.b > 0)) | (np.abs(self.refs) > H - q)
        # regions by signed reference: key = ref + H in [0, 2H]
        key = self.refs.astype(np.int64) + H
        order = np.argsort(key, kind="stable")
        self._by_key = self.region_of_row[order]
        self._key_ptr = np.searchsorted(key[order], np.arange(2 * H + 2))
        self.facet_centre = _FacetCentre(self.n)

    def regions_with(self, ref: int) -> np.ndarray:
        """Regions storing the signed reference ``ref``."""
        k = int(ref) + self.hp.shape[0]
        return self._by_key[self._key_ptr[k] : self._key_ptr[k + 1]]

    def row_range(self, regions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row indices of ``regions`` (concatenated) and the start of each region's run."""
        lo, hi = self.offsets[regions], self.offsets[regions + 1]
        n_rows = hi - lo
        starts = np.cumsum(n_rows) - n_rows
        idx = np.arange(int(n_rows.sum())) - np.repeat(starts, n_rows) + np.repeat(lo, n_rows)
        return idx, starts

    def region_rows(self, r: int) -> np.ndarray:
        return self.rows[self.offsets[r] : self.offsets[r + 1]]

    def max_violation(self, regions: np.ndarray, t: np.ndarray, skip_normal: np.ndarray | None = None) -> np.ndarray:
        """Largest violation of each region's rows at ``t`` (rows parallel to ``skip_normal`` left out)."""
        if regions.size == 0:
            return np.zeros(0)
        idx, starts = self.row_range(regions)
        A = self.A[idx]
        v = A @ t - self.b[idx]
        if skip_normal is not None:
            v[np.abs(A @ skip_normal) > 1.0 - 1e-9] = -np.inf
        return np.maximum.reduceat(v, starts)

    def max_violation_many(self, regions: np.ndarray, points: np.ndarray, skip_normal: np.ndarray) -> np.ndarray:
        """Largest violation of each region's rows at each point, shape (P, len(regions))."""
        idx, starts = self.row_range(regions)
        A = self.A[idx]
        v = points @ A.T - self.b[idx]
        v[:, np.abs(A @ skip_normal) > 1.0 - 1e-9] = -np.inf
        return np.maximum.reduceat(v, starts, axis=1)

    def max_violation_pairs(self, regions: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Largest violation of region ``regions[i]``'s rows at ``points[i]``, shape (P,)."""
        out = np.empty(regions.size)
        for start in range(0, regions.size, 8192):
            sl = slice(start, start + 8192)
            idx, starts = self.row_range(regions[sl])
            owner = np.repeat(np.arange(regions[sl].size), np.diff(np.r_[starts, idx.size]))
            v = np.einsum("ij,ij->i", self.A[idx], points[sl][owner]) - self.b[idx]
            out[sl] = np.maximum.reduceat(v, starts)
        return out

    def locate(self, t: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
        """Sequential search (:c:func:`mpt_locate`): first region within ``tol`` and the count inside by ``tol``."""
        first, inner = native.locate(self.offsets, self.A, self.b, np.atleast_2d(t), tol, tol)
        return first.astype(np.int64), inner.astype(np.int64)

    def theta(self, t: np.ndarray) -> np.ndarray:
        """Original parameters of normalised points."""
        a = self.table.arrays
        return a["center"] + np.asarray(t) / a["inv_scale"]


class _FacetCentre:
    r"""Chebyshev centre of a facet piece within its hyperplane: the LP of :func:`mpt.lp.facet_centre`.

    .. math::

        \max_{y, \rho}\ \rho \quad\text{s.t.}\quad A (x_0 + N y) + \rho\, |A N|_{row} \le b,
        \qquad \rho \le 2, \qquad x_0 = \beta a,

    for the facet ``a' x = beta`` (``|a| = 1``) of the polytope ``A x <= b`` intersected with
    the unit box, ``N`` an orthonormal basis of ``a``'s complement (a Householder reflection,
    not an SVD) and the native LP called with reused work arrays: the same LP at a fraction of
    the Python overhead, for the many facets of the coverage check.
    """

    def __init__(self, n: int) -> None:
        import ctypes

        lib = native.library()
        self._fn = lib["lp_maximise"]  # a function object of its own: pointers passed as addresses
        self._fn.restype = ctypes.c_int
        vp = ctypes.c_void_p
        self._fn.argtypes = [ctypes.c_int, ctypes.c_int, vp, vp, vp, vp, vp, ctypes.c_double, ctypes.c_int, vp, vp, vp, vp]
        self._lib = lib
        self._obj = ctypes.c_double()
        self._iters = ctypes.c_int()
        self._byref = ctypes.byref
        self.n = n
        self._box = np.vstack([np.eye(n), -np.eye(n)])
        self._cap = 0
        self._c = np.zeros(n)
        self._c[-1] = 1.0

    def __call__(self, A: np.ndarray, b: np.ndarray, a: np.ndarray, beta: float) -> tuple[np.ndarray, float] | None:
        """Centre ``(n,)`` and in-plane radius of ``{A x <= b, |x_i| <= 1, a'x = beta}``, or None when empty."""
        n = self.n
        k = int(np.argmax(np.abs(a)))
        v = a.copy()
        v[k] += 1.0 if a[k] >= 0 else -1.0
        basis = np.eye(n) - (2.0 / (v @ v)) * np.outer(v, v)
        N = np.delete(basis, k, axis=1)
        x0 = beta * a
        Ao = np.vstack([A, self._box])
        bo = np.concatenate([b, np.ones(2 * n)])
        AN = Ao @ N
        rn = np.sqrt(np.einsum("ij,ij->i", AN, AN))
        rhs = bo - Ao @ x0
        keep = rn > 1e-14
        if not keep.all():
            if np.any(rhs[~keep] < 0):
                return None
            AN, rn, rhs = AN[keep], rn[keep], rhs[keep]
        m = AN.shape[0] + 1
        M = np.empty((m, n))
        M[:-1, :-1], M[:-1, -1], M[-1] = AN, rn, self._c
        r = np.append(rhs, 2.0)
        x = np.zeros(n)
        x[-1] = min(float(np.min(rhs / rn)), 1.0) if rhs.size else 1.0
        if m > self._cap:
            self._cap = max(m, 2 * self._cap, 64)
            self._dwork = np.zeros(self._lib.lp_work_doubles(self._cap, n))
            self._iwork = np.zeros(self._lib.lp_work_ints(self._cap, n), dtype=np.intc)
        status = self._fn(m, n, M.ctypes.data, r.ctypes.data, self._c.ctypes.data, None, x.ctypes.data, np.inf, 2000,
                          self._byref(self._obj), self._byref(self._iters), self._dwork.ctypes.data,
                          self._iwork.ctypes.data)  # fmt: skip
        if status != 0 or x[-1] < 0:
            return None
        return x0 + N @ x[:-1], float(x[-1])


def chebyshev_centres(table) -> tuple[np.ndarray, np.ndarray]:
    r"""Chebyshev centre and radius of every region of a controller table (normalised units).

    .. math::

        \max_{t, \rho}\ \rho \quad\text{s.t.}\quad a_i^\top t + \rho \le b_i \ (\text{rows of } r,
        |a_i| = 1), \qquad |t_k| + \rho \le 1, \qquad \rho \le 2

    Parameters
    ----------
    table : uqh_empc.runtime.ControllerTable

    Returns
    -------
    centres : (N, n_theta) ndarray
    radii : (N,) ndarray
        Negative (or ``-inf`` when the LP fails) for an empty region.
    """
    g = table if isinstance(table, _Geometry) else _Geometry(table)
    n = g.n
    box = np.vstack([np.hstack([np.eye(n), np.ones((n, 1))]), np.hstack([-np.eye(n), np.ones((n, 1))])])
    cap = np.r_[np.zeros(n), 1.0]
    c = np.r_[np.zeros(n), 1.0]
    centres = np.zeros((g.N, n))
    radii = np.full(g.N, -np.inf)
    for r in range(g.N):
        rows = g.region_rows(r)
        A = np.vstack([np.hstack([rows[:, :-1], np.ones((rows.shape[0], 1))]), box, cap])
        b = np.r_[rows[:, -1], np.ones(2 * n), 2.0]
        x0 = np.zeros(n + 1)
        x0[-1] = min(float(rows[:, -1].min(initial=1.0)), 1.0)
        res = maximise(A, b, c, x0)
        if res.optimal:
            centres[r], radii[r] = res.x[:n], res.x[n]
    return centres, radii


def check_coverage(
    table,
    tolerances: VerifyTolerances = TOLERANCES,
    controller: str = "",
    progress: Progress | None = None,
    centres: tuple[np.ndarray, np.ndarray] | None = None,
) -> Coverage:
    """Exact completeness of a controller's regions: every stored facet inside the box is covered.

    See the module docstring (check 2) for the argument and the set-difference algorithm.
    The first piece of a facet is probed at the foot of the normal from the region's
    Chebyshev centre when that foot lies in the facet with an in-plane margin of at least
    :data:`FOOT_MARGIN` (no LP), else at the facet's Chebyshev centre; the validity LPs of
    all facets run in batches; a facet that one neighbour does not cover whole is then cut
    into pieces (one centre LP each).

    Parameters
    ----------
    table : uqh_empc.runtime.ControllerTable
    tolerances : VerifyTolerances
    controller : str
        Name used in the failures.
    progress : callable, optional
        ``progress(controller, "coverage", done, total)``.
    centres : (centres, radii), optional
        The regions' Chebyshev centres (:func:`chebyshev_centres`), if already known.

    Returns
    -------
    Coverage
    """
    g = table if isinstance(table, _Geometry) else _Geometry(table)
    tol = tolerances
    valid = RowValidity(g.hp, tol.gap)
    centre, radius = chebyshev_centres(g) if centres is None else centres
    facet_rows = np.flatnonzero(~g.box_row)
    total = int(facet_rows.size)
    point, margin = _feet(g, facet_rows, centre)
    failures: list[Failure] = []
    n_fail = 0
    pieces = slivers = 0
    tests_of: list[np.ndarray | None] = [None] * total
    coverer = np.full(total, -1, dtype=np.int64)

    def fail(failure: Failure) -> None:
        nonlocal n_fail
        n_fail += 1
        if len(failures) < MAX_LISTED:
            failures.append(failure)

    if not np.any(radius >= tol.gap):
        fail(Failure("facet", controller, None, None, float(np.max(radius, initial=-np.inf)),
                     "no region has an interior point: the regions cover nothing"))  # fmt: skip
    # first pieces: a point of each facet (the foot, else the facet's Chebyshev centre) ...
    for i in np.flatnonzero(margin < FOOT_MARGIN):
        row = int(facet_rows[i])
        r = int(g.region_of_row[row])
        rows = np.delete(g.region_rows(r), row - int(g.offsets[r]), axis=0)
        found = g.facet_centre(rows[:, :-1], rows[:, -1], g.A[row], float(g.b[row]))
        if found is None or found[1] < tol.gap:
            point[i], margin[i] = np.nan, -np.inf
        else:
            point[i], margin[i] = found
    if progress is not None:
        progress(controller, "coverage", total // 4, total)
    kept = margin >= tol.gap
    live = np.flatnonzero(kept)
    owner = g.region_of_row[facet_rows]
    normal = g.A[facet_rows]
    # ... the region across it: the best region storing the facet's hyperplane from the other side ...
    order = live[np.argsort(g.refs[facet_rows[live]], kind="stable")]
    bounds = np.flatnonzero(np.diff(g.refs[facet_rows[order]])) + 1
    for group in np.split(order, bounds) if order.size else []:
        cand = g.regions_with(-int(g.refs[facet_rows[group[0]]]))
        if cand.size:
            v = g.max_violation_many(cand, point[group], skip_normal=normal[group[0]])  # (group, cand)
            best = np.argmin(v, axis=1)
            hit = v[np.arange(group.size), best] <= tol.facet
            coverer[group[hit]] = cand[best[hit]]
    # ... else any region holding the point just beyond (the sequential search, native)
    rest = live[coverer[live] < 0]
    if rest.size:
        beyond = point[rest] + 0.5 * tol.gap * normal[rest]
        first, _ = g.locate(beyond, tol.facet)
        found = (first >= 0) & (first != owner[rest])
        coverer[rest[found]] = first[found]
        for k in np.flatnonzero(~found):
            i = rest[k]
            fail(Failure("facet", controller, int(owner[i]), _theta_tuple(g.theta(beyond[k])), float(margin[i]),
                         f"hyperplane {abs(int(g.refs[facet_rows[i]])) - 1}: no region beyond this facet (a hole)"))  # fmt: skip
    if progress is not None:
        progress(controller, "coverage", total // 2, total)
    # ... and the rows of that region to test on the facet
    for i in live[coverer[live] >= 0]:
        row = int(facet_rows[i])
        r = int(owner[i])
        own = g.refs[g.offsets[r] : g.offsets[r + 1]]
        tests_of[i] = _tests(g, int(coverer[i]), set(own.tolist()) | {-int(g.refs[row])}, normal[i])
    pieces = int(kept.sum())

    # the validity LPs of every first piece, in batches
    need = [i for i in range(total) if tests_of[i] is not None and tests_of[i].size]
    refine = []
    for chunk_start in range(0, len(need), VALIDITY_BATCH):
        chunk = need[chunk_start : chunk_start + VALIDITY_BATCH]
        polys, tests, pts = [], [], []
        for i in chunk:
            row = facet_rows[i]
            r = int(g.region_of_row[row])
            polys.append(np.append(g.refs[g.offsets[r] : g.offsets[r + 1]], -g.refs[row]))
            tests.append(tests_of[i])
            pts.append(point[i])
        ok = valid.valid_many(polys, tests, pts)
        refine.extend(i for i, good in zip(chunk, ok) if not good)
        if progress is not None:
            share = (chunk_start + len(chunk)) / max(1, len(need))
            progress(controller, "coverage", total // 2 + int(share * (total // 2)), total)

    # facets that one neighbour does not cover whole: the set difference
    for i in refine:
        row = int(facet_rows[i])
        extra, thin, failure = _cover_pieces(g, row, tol, controller)
        pieces += extra
        slivers += thin
        if failure is not None:
            fail(failure)
    if progress is not None:
        progress(controller, "coverage", total, total)
    normals = g.A[facet_rows[kept]]
    # a fundamental domain's table: the facets that meet the domain (the others bound images of it)
    facets = total if not g.domain_rows else int(kept.sum())
    return Coverage(facets=facets, pieces=pieces, slivers=slivers, failures=tuple(failures), n_failures=n_fail,
                    centres=point[kept], normals=normals, regions=g.region_of_row[facet_rows[kept]])  # fmt: skip


def _feet(g: _Geometry, facet_rows: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Foot of the normal from each facet's region centre onto the facet, and its in-plane margin.

    The margin is the radius of the largest ball of the facet's hyperplane around the foot
    inside every other row of the region and the unit box (negative: the foot misses the facet).
    """
    r = g.region_of_row[facet_rows]
    a = g.A[facet_rows]
    c = centre[r]
    feet = c + (g.b[facet_rows] - np.einsum("ij,ij->i", a, c))[:, None] * a
    margin = np.full(facet_rows.size, np.inf)
    for start in range(0, facet_rows.size, 4096):
        sl = slice(start, start + 4096)
        idx, starts = g.row_range(r[sl])
        owner = np.repeat(np.arange(r[sl].size), np.diff(np.r_[starts, idx.size]))
        A = g.A[idx]
        cos = np.einsum("ij,ij->i", A, a[sl][owner])
        slack = g.b[idx] - np.einsum("ij,ij->i", A, feet[sl][owner])
        inplane = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
        same = idx == facet_rows[sl][owner]
        with np.errstate(divide="ignore", invalid="ignore"):
            m = np.where(same, np.inf, np.where(inplane > 1e-12, slack / inplane, np.where(slack >= 0, np.inf, -np.inf)))
        part = np.minimum.reduceat(m, starts)  # every region has rows: the runs are non-empty
        box = (1.0 - np.abs(feet[sl])) / np.sqrt(np.maximum(1.0 - a[sl] ** 2, 1e-300))
        margin[sl] = np.minimum(part, box.min(axis=1))
    margin[~np.isfinite(margin) & (margin > 0)] = 1.0
    return feet, np.minimum(margin, 1.0)


def _tests(g: _Geometry, s: int, polytope: set[int], a_out: np.ndarray) -> np.ndarray:
    """Rows of region ``s`` to test on a facet piece: not already rows of the piece, not parallel to it."""
    lo, hi = int(g.offsets[s]), int(g.offsets[s + 1])
    keep = [k for k, ref in enumerate(g.refs[lo:hi].tolist()) if ref not in polytope]
    if not keep:
        return np.zeros(0, dtype=np.int64)
    rows = lo + np.array(keep)
    keep_rows = rows[np.abs(g.A[rows] @ a_out) <= 1.0 - 1e-9]
    return g.refs[keep_rows].astype(np.int64)


def _cover_pieces(g: _Geometry, row: int, tol: VerifyTolerances, controller: str) -> tuple[int, int, Failure | None]:
    """The set difference of one facet (row ``row`` of the table): pieces examined, slivers, a failure or None.

    Pieces are explicit rows: the region's own, then for each region ``s`` subtracted the
    rows of ``s`` relaxed by the gap tolerance and one of them reversed beyond it, so every
    point of a piece is at least ``gap`` outside the regions subtracted before.
    """
    r = int(g.region_of_row[row])
    lo = int(g.offsets[r])
    j = row - lo
    ref_h = int(g.refs[row])
    a_out = g.A[row]
    own = g.refs[lo : int(g.offsets[r + 1])].astype(np.int64)
    members = set(own.tolist()) | {-ref_h}
    base = g.region_rows(r)
    equality = -base[j : j + 1]
    others = np.delete(base, j, axis=0)
    n1 = base.shape[1]
    stack: list[np.ndarray] = [np.zeros((0, n1))]
    examined = slivers = 0
    while stack:
        extra = stack.pop()
        examined += 1
        if examined > tol.max_facet_pieces:
            return examined, slivers, Failure("facet", controller, r, None, None,
                                              f"hyperplane {abs(ref_h) - 1}: coverage undecided after "
                                              f"{tol.max_facet_pieces} pieces")  # fmt: skip
        rows = np.vstack([others, extra])
        found = g.facet_centre(rows[:, :-1], rows[:, -1], base[j, :-1], float(base[j, -1]))
        if found is None or found[1] < tol.gap:
            continue
        c, radius = found
        s = _coverer(g, ref_h, r, c, a_out, tol)
        if s is None:
            beyond = c + 0.5 * tol.gap * a_out
            return examined, slivers, Failure("facet", controller, r, _theta_tuple(g.theta(beyond)), float(radius),
                                              f"hyperplane {abs(ref_h) - 1}: no region beyond this facet piece "
                                              f"(a hole)")  # fmt: skip
        if extra.shape[0] and radius < tol.sliver:
            slivers += 1
            continue
        rows = np.vstack([base, extra])
        tests = _tests(g, s, members, a_out)
        if tests.size == 0:
            continue
        test_rows = _signed(g, tests)
        poly = np.vstack([rows, equality])
        local = np.vstack([poly, test_rows])
        q = poly.shape[0]
        ok = RowValidity(local, tol.gap).valid(np.arange(1, q + 1), np.arange(q + 1, q + 1 + tests.size), c)
        invalid = test_rows[~ok]
        relaxed = invalid.copy()
        relaxed[:, -1] += tol.gap
        for k in range(invalid.shape[0]):
            beyond_k = -relaxed[k : k + 1]  # the part of the piece more than gap outside row k of s
            stack.append(np.vstack([extra, relaxed[:k], beyond_k]))
    return examined, slivers, None


def _signed(g: _Geometry, refs: np.ndarray) -> np.ndarray:
    """Rows ``[a, b]`` of signed references (``-ref``: the reversed half-space)."""
    refs = np.asarray(refs, dtype=np.int64)
    return g.hp[np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]


def _coverer(g: _Geometry, ref_h: int, r: int, c: np.ndarray, a_out: np.ndarray, tol: VerifyTolerances) -> int | None:
    """A region across the facet hyperplane holding the facet point ``c`` (None: a hole)."""
    cand = g.regions_with(-ref_h)
    if cand.size:
        v = g.max_violation(cand, c, skip_normal=a_out)
        best = int(np.argmin(v))
        if v[best] <= tol.facet:
            return int(cand[best])
    # no region stores the hyperplane from the other side at c: search just beyond (by half the gap)
    beyond = c + 0.5 * tol.gap * a_out
    first, _ = g.locate(beyond, tol.facet)
    s = int(first[0])
    return None if s < 0 or s == r else s
