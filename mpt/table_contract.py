r"""The explicit-table contract: its constants, its rules, a scalar reference evaluator per
representation, and the static worst-case bound of one evaluation. numpy only.

Everything that evaluates a table follows this module: the tree builder
(:mod:`mpt.kdtree`), the numpy runtime and the C generator of :mod:`uqh_empc`, ``verify``,
and the C runtime (``runtime/uqh_empc.c``, whose header limits a test checks against the
constants below). The C runtime performs exactly the operations of the scalar evaluators here,
in the same order, so the operation counts of :func:`evaluate_laws` and
:func:`evaluate_active_set` are the C code's.

A stored table works in *normalised* coordinates ``t = (theta - center) * inv_scale`` (the
parameter box is ``[-1, 1]^n``). One search tree walks ``t`` to a leaf: internal node ``k``
with split ``h = node_hp[k] >= 0`` goes left (``node_next[k]``) when
``sum_i tree_hp[h, i] t_i <= tree_hp[h, n]`` (summed left to right), else right
(``node_next[k] + 1``), for at most ``tree_depth`` splits. A leaf is *resolved*
(``node_hp = LEAF``: every region meeting its cell has one first move law) or a *list leaf*
(``LIST_LEAF``: ``node_next`` names a list of candidates). Two representations answer the
same contract:

``laws``
    Candidates are critical regions, checked by their half-spaces (the rows their list
    entry's mask selects, :func:`row_tested`); the first region holding ``t`` within the list
    tolerance wins, else the least violated (first of ties; a numerical gap between regions).
    The region's per-output laws give the first move.

``active-set``
    Candidates are optimal active sets. For active set ``A`` the first move follows from one
    small KKT solve (the scaled data of :func:`kkt_data`): ``r = R [t; 1]``,
    ``M_AA lambda = -r_A`` (an LDL' factorisation, no square root), ``s = r + M_{:,A} lambda``;
    The candidate's *violation* is ``w = max(0, max_j -lambda_j / rho_j, max_i -s_i / rho_i)`` over
    its multipliers and the slacks of the list's other rows ``U`` (``list_row_masks``: the union
    of its candidates' active sets; ``rho_i``, ``kkt_scale``: the largest ``|r_i|`` over the box,
    the scale of row ``i``'s values and of their rounding errors). A candidate with ``w = 0``
    (every computed multiplier and slack non-negative) satisfies the KKT conditions of the QP
    restricted to ``U``, whose optimum is the QP's wherever the QP's optimal active set is one of
    the candidates (a row never active stays inactive when it is dropped, and the optimum of a
    strictly convex QP is unique): the first such candidate wins. Near a boundary between
    regions rounding may leave every candidate slightly violated: then the least violated
    candidate (the first of ties) wins if its violation is at most ``tol`` (``kkt_tolerance``,
    the slack within which the build proves the right set always passes; a candidate exceeding it
    at one condition is dropped there). The representation is evaluated in double whatever the
    build's precision: an active set's Gram block can be nearly singular (nearly parallel soft
    rows of successive prediction steps; condition numbers to 1e11 in the seed set), which float
    arithmetic cannot certify. When no candidate is within ``tol`` the evaluation returns
    :data:`UNCERTIFIED` (the build proves this cannot happen in the box), never a move. A
    resolved leaf's move is certified by the build instead (its active set's law is the first
    move law on the whole    cell). The move is ``du0 = Z [t; 1] - K_{:,A} lambda``.

Symmetry: a stored table may serve the images of its controller under signed permutations
(:mod:`mpt.symmetry`), and store only a fundamental domain of its own stabiliser: a point is
first mapped into the domain by the element whose image is lexicographically largest on the
domain's key coordinates (:func:`canonical_element`), and the move is mapped back.

Operation counts (the unit of the worst-case bound): every floating-point multiplication,
addition, subtraction, division and comparison of two floating-point numbers counts one; a
dot product of ``n`` terms is ``2 n - 1`` operations. Index arithmetic, loads, sign changes and
finiteness tests are not counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "LEAF", "LIST_LEAF", "MASK_BITS", "MAX_THETA", "MAX_OUTPUTS", "MAX_ELEMENTS", "MAX_ROWS", "MAX_ACTIVE",
    "REPRESENTATIONS", "BOX_TOLERANCE", "LIST_TOLERANCE", "KKT_TOLERANCE", "OK", "UNCERTIFIED", "TREE_ARRAYS",
    "LAWS_ARRAYS", "ACTIVE_SET_ARRAYS", "REPRESENTATION_ARRAYS",
    "OpCount", "row_tested", "masked_rows", "tested_rows_only", "canonical_element", "canonical_elements", "apply_elements",
    "invert_elements", "walk_leaf", "evaluate_laws",
    "evaluate_active_set", "kkt_data", "leaf_bounds", "worst_case_flops", "leaf_depths",
]  # fmt: skip

LEAF = -1
"""``node_hp`` of a resolved leaf (``node_next`` is its region, or its active set)."""
LIST_LEAF = -2
"""``node_hp`` of a list leaf (``node_next`` is its list)."""
MASK_BITS = 32
"""Rows of a region covered by a list entry's mask: row ``i`` is tested when ``i >= MASK_BITS`` or bit ``i`` is set."""
MAX_THETA = 16
"""Largest parameter dimension of a table (the C runtime's ``UQH_EMPC_MAX_THETA``)."""
MAX_OUTPUTS = 4
"""Largest first-move dimension (``UQH_EMPC_MAX_OUTPUTS``)."""
MAX_ELEMENTS = 16
"""Largest stabiliser stored with a table (``UQH_EMPC_MAX_ELEMENTS``)."""
MAX_ROWS = 64
"""Largest number of constraint rows of an active-set table (``UQH_EMPC_MAX_ROWS``)."""
MAX_ACTIVE = 16
"""Largest active set of an active-set table (``UQH_EMPC_MAX_ACTIVE``)."""
REPRESENTATIONS = ("laws", "active-set")
"""The table representations, in the order of their ``representation`` codes (0, 1)."""
BOX_TOLERANCE = 1e-9
"""Default slack of the box check, in normalised units."""
LIST_TOLERANCE = 0.0
"""Default slack of a list region's rows in pass 1 (laws), in normalised units: 0, a region holds
only without a violated row, else pass 2 takes the least violated (decision A-3: a slack lets a
steep neighbour's law, extrapolated across the facet, win before the region holding the point)."""
KKT_TOLERANCE = 1e-9
"""Default slack of the KKT certificate (active-set), relative to each row's residual scale over the
box (``kkt_scale``)."""
KKT_SCALE_FLOOR = 1e-3
"""A row's residual scale is at least this fraction of the largest row's: a row whose residual is
identically zero (a bound the unconstrained optimum meets exactly, such as ``eps >= 0``) still gets
a slack for the rounding of its multiplier terms."""
OK = 0
"""Status of an evaluation that found its move."""

TREE_ARRAYS: dict[str, tuple[str, int]] = {
    "tree_hp": ("<f8", 2),
    "node_hp": ("<i4", 1),
    "node_next": ("<i4", 1),
    "tree_depth": ("<i4", 1),
    "list_offsets": ("<i8", 1),
    "list_regions": ("<i4", 1),
}
"""The search tree and its lists, shared by both representations: name -> (dtype, ndim). A leaf
and a list name regions (the active-set representation's candidates are the regions' sets)."""
LAWS_ARRAYS: dict[str, tuple[str, int]] = {
    "laws": ("<f8", 2),
    "law_offsets": ("<i8", 1),
    "list_masks": ("<u4", 1),
    "hyperplanes": ("<f8", 2),
    "region_offsets": ("<i8", 1),
    "region_rows": ("<i4", 1),
    "region_law": ("<i4", 2),
}
"""The ``laws`` representation's arrays beside the tree."""
ACTIVE_SET_ARRAYS: dict[str, tuple[str, int]] = {
    "region_sets": ("<i8", 1),
    "set_offsets": ("<i8", 1),
    "set_rows": ("<u1", 1),
    "list_row_masks": ("<u8", 1),
    "kkt_r": ("<f8", 2),
    "kkt_m": ("<f8", 2),
    "kkt_k": ("<f8", 2),
    "kkt_z": ("<f8", 2),
    "kkt_scale": ("<f8", 1),
    "kkt_tolerance": ("<f8", 1),
}
"""The ``active-set`` representation's arrays beside the tree: region ``r``'s candidate active sets
are sets ``region_sets[r]:region_sets[r + 1]`` (one, its optimal active set, unless its rows are
linearly dependent: then every basis of them, each certifying a part of the region); set ``s``
holds rows ``set_rows[set_offsets[s]:set_offsets[s + 1]]`` (ascending); list ``g``'s row mask
(bit ``i``: row ``i``) is the union of its regions' sets; ``kkt_r``, ``kkt_m``, ``kkt_k``, ``kkt_z`` and
``kkt_scale`` are :func:`kkt_data`'s, ``kkt_tolerance`` the certificate's relative slack."""
REPRESENTATION_ARRAYS = {"laws": LAWS_ARRAYS, "active-set": ACTIVE_SET_ARRAYS}
"""The arrays each representation adds to :data:`TREE_ARRAYS`."""
UNCERTIFIED = 5
"""Status of an active-set evaluation whose candidates all fail the certificate (no move)."""


@dataclass
class OpCount:
    """A counter of floating-point operations (the unit of the worst-case bound)."""

    n: int = 0

    def add(self, k: int) -> None:
        self.n += int(k)


_NO_COUNT = None


def _count(counter: OpCount | None, k: int) -> None:
    if counter is not None:
        counter.n += k


def row_tested(mask: int, i: int) -> bool:
    """Whether row ``i`` of a list entry's region is tested under the entry's ``mask``."""
    return i >= MASK_BITS or bool((int(mask) >> i) & 1)


def masked_rows(masks: np.ndarray | None, n_cols: int, count: int = 1) -> np.ndarray:
    """:func:`row_tested` for rows ``0..n_cols-1`` of each entry, shape ``(P, n_cols)`` (vectorised).

    ``masks`` None means every row (of ``count`` entries).
    """
    if masks is None:
        return np.ones((count, n_cols), dtype=bool)
    i = np.arange(n_cols, dtype=np.uint32)
    shift = np.minimum(i, np.uint32(MASK_BITS - 1))
    bits = (np.asarray(masks, dtype=np.uint32).reshape(-1)[:, None] >> shift[None, :]) & np.uint32(1)
    return (bits == 1) | (i >= MASK_BITS)[None, :]


def tested_rows_only(region_offsets: np.ndarray, region_rows: np.ndarray, list_regions: np.ndarray,
                     list_masks: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The region rows that some list entry tests, with the entries' masks over them (an exact pruning).

    A region row that no list entry tests (it holds on the cell of every leaf listing the region,
    or the region only labels resolved leaves) is never read by the point location: dropping it
    and renumbering the entries' masks over the kept rows leaves every entry testing the same rows
    in the same order, so the evaluation is the same operation for operation. A region that would
    keep more than :data:`MASK_BITS` rows keeps all its rows and its entries their masks (beyond
    the mask a row is tested by every entry).

    Parameters
    ----------
    region_offsets : (N + 1,) int array
    region_rows : (Q,) int array
    list_regions : (C,) int array
    list_masks : (C,) uint32 array

    Returns
    -------
    region_offsets : (N + 1,) int64 ndarray
    region_rows : (Q',) int32 ndarray, Q' <= Q
    list_masks : (C,) uint32 ndarray
    """
    ro = np.asarray(region_offsets, dtype=np.int64)
    rows = np.asarray(region_rows)
    regions = np.asarray(list_regions, dtype=np.int64)
    masks = np.asarray(list_masks, dtype=np.uint32)
    n_rows = np.diff(ro)
    width = int(n_rows.max(initial=0))
    used = np.zeros((ro.size - 1, max(width, 1)), dtype=bool)
    tested = masked_rows(masks, max(width, 1)) & (np.arange(max(width, 1))[None, :] < n_rows[regions][:, None])
    np.logical_or.at(used, regions, tested)
    used[:, :width] &= np.arange(width)[None, :] < n_rows[:, None]
    keep_all = used.sum(axis=1) > MASK_BITS
    used[keep_all] = np.arange(max(width, 1))[None, :] < n_rows[keep_all][:, None]
    new_index = np.cumsum(used, axis=1) - 1  # a kept row's index among its region's kept rows
    new_masks = masks.copy()
    for e in np.flatnonzero(~keep_all[regions]):
        r = regions[e]
        kept = np.flatnonzero(tested[e] & used[r])
        new_masks[e] = np.uint32(np.bitwise_or.reduce(np.left_shift(np.uint64(1), new_index[r, kept].astype(np.uint64)),
                                                       initial=np.uint64(0)))  # fmt: skip
    keep = used[:, :width].reshape(-1)[(np.arange(width)[None, :] < n_rows[:, None]).reshape(-1)] if width else np.zeros(0, bool)
    offsets = np.concatenate([[0], np.cumsum(used.sum(axis=1))]).astype(np.int64)
    return offsets, rows[keep].astype(np.int32), new_masks


def _dot(a: np.ndarray, t: np.ndarray, counter: OpCount | None) -> float:
    """``sum_i a[i] * t[i]`` left to right (Python floats: the C order and roundings)."""
    s = float(a[0]) * float(t[0])
    for i in range(1, t.shape[0]):
        s += float(a[i]) * float(t[i])
    _count(counter, 2 * t.shape[0] - 1)
    return s


def canonical_element(t: np.ndarray, keys: tuple[int, ...], perms: np.ndarray, signs: np.ndarray,
                      counter: OpCount | None = None) -> int:
    """The element mapping ``t`` into a fundamental domain: the lexicographically largest image.

    Parameters
    ----------
    t : (n,) ndarray
    keys : tuple of int
        The domain's key coordinates, compared in order.
    perms, signs : (E, n) int ndarrays
        The elements (``(g t)_i = signs[e, i] * t[perms[e, i]]``), the identity first.

    Returns
    -------
    int
        The first element (lowest index) whose image's keys are lexicographically largest.
    """
    best = 0
    best_keys = [float(t[k]) for k in keys]
    for e in range(1, perms.shape[0]):
        for j, k in enumerate(keys):
            v = float(signs[e, k]) * float(t[perms[e, k]])
            _count(counter, 1)
            if v != best_keys[j]:
                _count(counter, 1)
                if v > best_keys[j]:
                    best = e
                    best_keys = [float(signs[e, q]) * float(t[perms[e, q]]) for q in keys]
                break
    return best


def canonical_elements(t: np.ndarray, keys: tuple[int, ...], perms: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """:func:`canonical_element` of every row of ``t`` (P, n), vectorised: shape (P,) int64."""
    t = np.atleast_2d(np.asarray(t, dtype=np.float64))
    keys = list(keys)
    best = np.zeros(t.shape[0], dtype=np.int64)
    if perms.shape[0] <= 1 or not keys:
        return best
    best_keys = t[:, keys].copy()
    for e in range(1, perms.shape[0]):
        image = t[:, perms[e, keys]] * signs[e, keys].astype(np.float64)
        diff = image != best_keys
        first = np.argmax(diff, axis=1)
        rows = np.arange(t.shape[0])
        better = diff[rows, first] & (image[rows, first] > best_keys[rows, first])
        best[better] = e
        best_keys[better] = image[better]
    return best


def apply_elements(x: np.ndarray, index: np.ndarray, perms: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Row ``p`` of ``x`` (P, n) mapped by element ``index[p]``: ``signs[e, i] * x[p, perms[e, i]]`` (exact)."""
    x = np.atleast_2d(x)
    index = np.asarray(index, dtype=np.int64)
    cols = perms[index]  # (P, n)
    return np.take_along_axis(x, cols, axis=1) * signs[index].astype(x.dtype)


def invert_elements(x: np.ndarray, index: np.ndarray, perms: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """Row ``p`` of ``x`` mapped by the inverse of element ``index[p]`` (``y = g^-1 x``: ``y[perms[e, i]] = signs[e, i] x[i]``)."""
    x = np.atleast_2d(x)
    index = np.asarray(index, dtype=np.int64)
    out = np.empty_like(x)
    rows = np.arange(x.shape[0])[:, None]
    out[rows, perms[index]] = x * signs[index].astype(x.dtype)
    return out


def walk_leaf(tree_hp: np.ndarray, node_hp: np.ndarray, node_next: np.ndarray, depth: int, t: np.ndarray,
              counter: OpCount | None = None) -> int:
    """The leaf node the tree walk reaches from ``t`` (n,), at most ``depth`` splits."""
    n = t.shape[0]
    k = 0
    for _ in range(int(depth)):
        h = int(node_hp[k])
        if h < 0:
            break
        s = _dot(tree_hp[h, :n], t, counter)
        _count(counter, 1)
        k = int(node_next[k]) + (0 if s <= float(tree_hp[h, n]) else 1)
    return k


def _row_value(hyperplanes: np.ndarray, ref: int, t: np.ndarray, counter: OpCount | None) -> float:
    n = t.shape[0]
    a = hyperplanes[abs(int(ref)) - 1]
    s = _dot(a[:n], t, counter)
    _count(counter, 1)
    return s - float(a[n]) if ref > 0 else float(a[n]) - s


def _entry_refs(arrays: dict[str, np.ndarray], e: int) -> list[int]:
    """The row references list entry ``e`` tests, in order."""
    r = int(arrays["list_regions"][e])
    lo, hi = int(arrays["region_offsets"][r]), int(arrays["region_offsets"][r + 1])
    mask = int(arrays["list_masks"][e])
    return [int(arrays["region_rows"][lo + i]) for i in range(hi - lo) if row_tested(mask, i)]


def evaluate_laws(arrays: dict[str, np.ndarray], t: np.ndarray, list_tolerance: float = LIST_TOLERANCE,
                  counter: OpCount | None = None) -> tuple[int, np.ndarray, np.ndarray]:
    """The scalar reference of the ``laws`` representation at one normalised point (no box check).

    Parameters
    ----------
    arrays : dict
        The stored arrays (``docs/table-format.md``): ``tree_hp``, ``node_hp``, ``node_next``,
        ``tree_depth``, ``list_offsets``, ``list_regions``, ``list_masks``, ``hyperplanes``,
        ``region_offsets``, ``region_rows``, ``region_law``, ``laws``, ``law_offsets``.
    t : (n,) ndarray
    list_tolerance : float
    counter : OpCount, optional

    Returns
    -------
    region : int
    laws : (n_u,) int ndarray
        Each output's law (local to the output).
    du0 : (n_u,) ndarray
    """
    t = np.asarray(t, dtype=np.float64)
    k = walk_leaf(arrays["tree_hp"], arrays["node_hp"], arrays["node_next"], int(arrays["tree_depth"][0]), t, counter)
    if int(arrays["node_hp"][k]) == LEAF:
        region = int(arrays["node_next"][k])
    else:
        g = int(arrays["node_next"][k])
        lo, hi = int(arrays["list_offsets"][g]), int(arrays["list_offsets"][g + 1])
        region = -1
        for e in range(lo, hi):  # pass 1: the first region holding t
            holds = True
            for ref in _entry_refs(arrays, e):
                v = _row_value(arrays["hyperplanes"], ref, t, counter)
                _count(counter, 1)
                if not v <= list_tolerance:
                    holds = False
                    break
            if holds:
                region = int(arrays["list_regions"][e])
                break
        if region < 0:  # pass 2: the least violated (first of ties)
            least = 0.0
            for e in range(lo, hi):
                worst = None
                for ref in _entry_refs(arrays, e):
                    v = _row_value(arrays["hyperplanes"], ref, t, counter)
                    if worst is not None:
                        _count(counter, 1)
                    if worst is None or v > worst:
                        worst = v
                worst = 0.0 if worst is None else worst
                if e > lo:
                    _count(counter, 1)
                if e == lo or worst < least:
                    least, region = worst, int(arrays["list_regions"][e])
    n = t.shape[0]
    laws = np.asarray(arrays["region_law"][region], dtype=np.int64)
    du0 = np.empty(laws.shape[0])
    for j in range(laws.shape[0]):
        row = arrays["laws"][int(arrays["law_offsets"][j]) + int(laws[j])]
        du0[j] = _dot(row[:n], t, counter) + float(row[n])
        _count(counter, 1)
    return region, laws, du0


def kkt_data(H: np.ndarray, f: np.ndarray, F: np.ndarray, G: np.ndarray, w: np.ndarray, S: np.ndarray,
             center: np.ndarray, scale: np.ndarray, n_out: int) -> dict[str, Any]:
    r"""The scaled KKT data of an active-set table, in normalised coordinates.

    With ``theta = center + scale * t``, ``H^{-1}`` and the unconstrained minimiser
    ``z_u(t) = -H^{-1}(f + F theta)``, the residuals ``r(t) = w + S theta - G z_u(t)`` and the
    dual Gram matrix ``M = G H^{-1} G'``, every row ``i`` is scaled by ``nu_i = sqrt(M_ii)`` so that
    ``M`` has a unit diagonal:

    .. math::

        \tilde r = D_\nu^{-1} r, \quad \tilde M = D_\nu^{-1} M D_\nu^{-1}, \quad
        \tilde\lambda = D_\nu \lambda, \quad du_0 = Z [t; 1] - \tilde K_{:,A} \tilde\lambda_A .

    Returns
    -------
    dict
        ``kkt_r`` (m, n + 1), ``kkt_m`` (m, m), ``kkt_k`` (n_out, m), ``kkt_z`` (n_out, n + 1),
        and ``kkt_scale`` (m,): ``sum_j |kkt_r[i, j]|``, the largest ``|r_i|`` over the box (the
        unit of row ``i``'s slack in the certificate), at least :data:`KKT_SCALE_FLOOR` of the
        largest.
    """
    Hinv = np.linalg.inv(H)
    Hinv = 0.5 * (Hinv + Hinv.T)
    Fs, fs = F * scale[None, :], f + F @ center
    Zu = -Hinv @ np.column_stack([Fs, fs])  # (n_z, n + 1)
    R = np.column_stack([S * scale[None, :], w + S @ center]) - G @ Zu
    M = G @ Hinv @ G.T
    nu = np.sqrt(np.maximum(np.diag(M), 1e-300))
    Rs = R / nu[:, None]
    Ms = M / nu[:, None] / nu[None, :]
    Ms = 0.5 * (Ms + Ms.T)
    np.fill_diagonal(Ms, 1.0)
    K = (Hinv @ G.T)[:n_out] / nu[None, :]
    return {
        "kkt_r": np.ascontiguousarray(Rs), "kkt_m": np.ascontiguousarray(Ms), "kkt_k": np.ascontiguousarray(K),
        "kkt_z": np.ascontiguousarray(Zu[:n_out]), "kkt_scale": _floored(np.abs(Rs).sum(axis=1)),
    }  # fmt: skip


def _floored(scale: np.ndarray) -> np.ndarray:
    return np.maximum(scale, KKT_SCALE_FLOOR * float(scale.max(initial=0.0))) if scale.size else scale


def _mask_rows(mask: int, m: int) -> list[int]:
    """The rows ``i < m`` whose bit is set in a list's row mask."""
    return [i for i in range(m) if (int(mask) >> i) & 1]


def _residuals(arrays: dict[str, np.ndarray], rows: list[int], t: np.ndarray, counter: OpCount | None) -> list[float]:
    """``r_i = R_i [t; 1]`` for the rows ``rows`` (the other entries 0)."""
    R = arrays["kkt_r"]
    n = t.shape[0]
    out = [0.0] * R.shape[0]
    for i in rows:
        out[i] = _dot(R[i, :n], t, counter) + float(R[i, n])
        _count(counter, 1)
    return out


def _kkt_solve(arrays: dict[str, np.ndarray], rows: list[int], r: list[float], counter: OpCount | None) -> list[float] | None:
    """``lambda`` with ``M_AA lambda = -r_A`` by LDL' (None for a non-positive pivot)."""
    M = arrays["kkt_m"]
    k = len(rows)
    L = [[0.0] * k for _ in range(k)]
    d = [0.0] * k
    for j in range(k):
        v = [L[j][p] * d[p] for p in range(j)]
        _count(counter, j)
        dj = float(M[rows[j], rows[j]])
        for p in range(j):
            dj -= L[j][p] * v[p]
        _count(counter, 2 * j + 1)
        if not dj > 0.0:
            return None
        d[j] = dj
        for i in range(j + 1, k):
            s = float(M[rows[i], rows[j]])
            for p in range(j):
                s -= L[i][p] * v[p]
            L[i][j] = s / dj
            _count(counter, 2 * j + 1)
    y = [0.0] * k
    for i in range(k):  # L y = -r_A
        s = -r[rows[i]]
        for p in range(i):
            s -= L[i][p] * y[p]
        y[i] = s
        _count(counter, 2 * i)
    lam = [0.0] * k
    for i in range(k - 1, -1, -1):  # D L' lambda = y
        s = y[i] / d[i]
        for p in range(i + 1, k):
            s -= L[p][i] * lam[p]
        lam[i] = s
        _count(counter, 1 + 2 * (k - 1 - i))
    return lam


def _set_rows(arrays: dict[str, np.ndarray], s: int) -> list[int]:
    lo, hi = int(arrays["set_offsets"][s]), int(arrays["set_offsets"][s + 1])
    return [int(i) for i in arrays["set_rows"][lo:hi]]


def _violation(arrays: dict[str, np.ndarray], rows: list[int], lam: list[float], r: list[float], tol: float,
               checked: list[int], counter: OpCount | None) -> float | None:
    """The candidate's violation ``w`` (the multipliers first, then the other checked rows' slacks),
    or None as soon as one condition exceeds ``tol``."""
    scale = arrays["kkt_scale"]
    worst = 0.0

    def condition(value: float, row: int) -> bool:
        nonlocal worst
        _count(counter, 1)
        if value < 0.0:
            v = -value / float(scale[row])
            _count(counter, 3)
            if v > tol:
                return False
            if v > worst:
                worst = v
        return True

    for q, value in zip(rows, lam):  # dual feasibility first: the cheap test
        if not condition(value, q):
            return None
    M = arrays["kkt_m"]
    active = set(rows)
    for i in checked:
        if i in active:
            continue
        s = r[i]
        for j, q in enumerate(rows):
            s += float(M[i, q]) * lam[j]
        _count(counter, 2 * len(rows))
        if not condition(s, i):
            return None
    return worst


def _kkt_move(arrays: dict[str, np.ndarray], rows: list[int], lam: list[float], t: np.ndarray,
              counter: OpCount | None) -> np.ndarray:
    Z, K = arrays["kkt_z"], arrays["kkt_k"]
    n = t.shape[0]
    du0 = np.empty(Z.shape[0])
    for j in range(Z.shape[0]):
        v = _dot(Z[j, :n], t, counter) + float(Z[j, n])
        _count(counter, 1)
        for p, q in enumerate(rows):
            v -= float(K[j, q]) * lam[p]
        _count(counter, 2 * len(rows))
        du0[j] = v
    return du0


def evaluate_active_set(arrays: dict[str, np.ndarray], t: np.ndarray, tolerance: float,
                        counter: OpCount | None = None) -> tuple[int, int, np.ndarray | None]:
    """The scalar reference of the ``active-set`` representation at one normalised point (no box check).

    Parameters
    ----------
    arrays : dict
        ``tree_hp``, ``node_hp``, ``node_next``, ``tree_depth``, ``list_offsets``, ``list_regions``
        (the lists' active sets), ``list_row_masks``, ``set_offsets``, ``set_rows``, ``kkt_r``,
        ``kkt_m``, ``kkt_k``, ``kkt_z``.
    t : (n,) ndarray
    tolerance : float
        The certificate's slack relative to each row's scale (``kkt_scale``).
    counter : OpCount, optional

    Returns
    -------
    status : int
        :data:`OK` or :data:`UNCERTIFIED`.
    active_set : int
        The certified (or resolved) set, -1 when uncertified.
    du0 : (n_u,) ndarray or None
    """
    t = np.asarray(t, dtype=np.float64)
    k = walk_leaf(arrays["tree_hp"], arrays["node_hp"], arrays["node_next"], int(arrays["tree_depth"][0]), t, counter)
    if int(arrays["node_hp"][k]) == LEAF:
        s = int(arrays["region_sets"][int(arrays["node_next"][k])])
        rows = _set_rows(arrays, s)
        r = _residuals(arrays, rows, t, counter)  # only the active rows' residuals
        lam = _kkt_solve(arrays, rows, r, counter)
        if lam is None:
            return UNCERTIFIED, -1, None
        return OK, s, _kkt_move(arrays, rows, lam, t, counter)
    g = int(arrays["node_next"][k])
    checked = _mask_rows(arrays["list_row_masks"][g], arrays["kkt_r"].shape[0])
    r = _residuals(arrays, checked, t, counter)
    best: tuple[float, int, list[int], list[float]] | None = None
    for e in range(int(arrays["list_offsets"][g]), int(arrays["list_offsets"][g + 1])):
        region = int(arrays["list_regions"][e])
        for s in range(int(arrays["region_sets"][region]), int(arrays["region_sets"][region + 1])):
            rows = _set_rows(arrays, s)
            lam = _kkt_solve(arrays, rows, r, counter)
            w = None if lam is None else _violation(arrays, rows, lam, r, tolerance, checked, counter)
            if w is None:
                continue
            _count(counter, 1)
            if w == 0.0:
                return OK, s, _kkt_move(arrays, rows, lam, t, counter)
            _count(counter, 1)
            if best is None or w < best[0]:
                best = (w, s, rows, lam)
    if best is None:
        return UNCERTIFIED, -1, None
    return OK, best[1], _kkt_move(arrays, best[2], best[3], t, counter)


# -- the static worst-case bound ---------------------------------------------------------------

def leaf_depths(node_hp: np.ndarray, node_next: np.ndarray) -> np.ndarray:
    """Number of splits from the root to every node, shape (K,) (children follow their parents)."""
    depth = np.zeros(node_hp.shape[0], dtype=np.int64)
    for k in np.flatnonzero(node_hp >= 0):
        c = int(node_next[k])
        depth[c] = depth[c + 1] = depth[k] + 1
    return depth


def _kkt_solve_ops(k: int) -> int:
    """Operations of :func:`_kkt_solve` for an active set of ``k`` rows (every pivot positive)."""
    ldl = sum(j + (2 * j + 1) + (k - 1 - j) * (2 * j + 1) for j in range(k))
    forward = sum(2 * i for i in range(k))
    back = sum(1 + 2 * (k - 1 - i) for i in range(k))
    return ldl + forward + back


def leaf_bounds(arrays: dict[str, np.ndarray], representation: str, n_elements: int = 1, n_keys: int = 0) -> np.ndarray:
    """The largest operation count of an evaluation ending in each leaf, shape (K,) (0 at internal nodes).

    Counts the normalisation and box test (``4 n``), the mapping into the fundamental domain
    (``2 n_keys`` per element besides the identity), the splits of the leaf's path (``2 n`` each),
    then: ``laws``: both passes over every tested row of the list (each row ``2 n + 1``,
    comparisons included) and the laws (``2 n`` per output); ``active-set``: the residuals of the
    list's rows and, per candidate, the KKT solve, the dual and primal tests (each with its
    violation), the least-violated comparison, and the move of the largest candidate.
    """
    if representation not in REPRESENTATIONS:
        raise ValueError(f"representation must be one of {REPRESENTATIONS}; got {representation!r}")
    node_hp, node_next = arrays["node_hp"], arrays["node_next"]
    n = int(arrays["tree_hp"].shape[1] - 1)
    fixed = 4 * n + 2 * n_keys * max(n_elements - 1, 0)
    bound = np.zeros(node_hp.shape[0], dtype=np.int64)
    depth = leaf_depths(node_hp, node_next)
    leaves = np.flatnonzero(node_hp < 0)
    if representation == "laws":
        n_u = int(arrays["law_offsets"].shape[0] - 1)
        law = n_u * 2 * n
        rows = _entry_row_counts(arrays)
        per_list = np.add.reduceat(rows, arrays["list_offsets"][:-1]) if rows.size else np.zeros(0, dtype=np.int64)
        per_list = np.where(np.diff(arrays["list_offsets"]) > 0, per_list, 0)
        entries = np.diff(arrays["list_offsets"])
        for k in leaves:
            cost = fixed + 2 * n * int(depth[k]) + law
            if node_hp[k] == LIST_LEAF:
                g = int(node_next[k])
                total_rows = int(per_list[g])
                # pass 1: each row 2n + 1 (the value and its test); pass 2: each row 2n plus the
                # running maximum (rows - 1 per entry) and the least-violated test (entries - 1)
                cost += (2 * n + 1) * total_rows + 2 * n * total_rows + (total_rows - int(entries[g])) + int(entries[g]) - 1
            bound[k] = cost
        return bound
    n_u = int(arrays["kkt_z"].shape[0])
    sizes = np.diff(arrays["set_offsets"]).astype(np.int64)
    move = n_u * 2 * n  # per output: Z row (2n) plus 2k for the multipliers, added per set below
    for k in leaves:
        cost = fixed + 2 * n * int(depth[k])
        if node_hp[k] == LEAF:
            s = int(arrays["region_sets"][int(node_next[k])])
            kk = int(sizes[s])
            cost += 2 * n * kk + _kkt_solve_ops(kk) + move + n_u * 2 * kk
        else:
            g = int(node_next[k])
            regions = arrays["list_regions"][arrays["list_offsets"][g] : arrays["list_offsets"][g + 1]]
            sets = np.concatenate([np.arange(arrays["region_sets"][r], arrays["region_sets"][r + 1]) for r in regions])
            ks = sizes[sets]
            u = bin(int(arrays["list_row_masks"][g])).count("1")
            cost += 2 * n * u
            # per candidate: the solve, each condition 4 (its sign; a negative one's division and
            # two comparisons), each other row's slack 2k, and the tests of its violation (zero, least)
            cost += int(sum(_kkt_solve_ops(int(kk)) + 4 * int(kk) + (u - int(kk)) * (2 * int(kk) + 4) + 2 for kk in ks))
            cost += move + n_u * 2 * int(ks.max())
        bound[k] = cost
    return bound


def _entry_row_counts(arrays: dict[str, np.ndarray]) -> np.ndarray:
    """Rows each list entry tests (its region's rows under its mask), shape (C,)."""
    ro = np.asarray(arrays["region_offsets"], dtype=np.int64)
    regions = np.asarray(arrays["list_regions"], dtype=np.int64)
    n_rows = ro[regions + 1] - ro[regions]
    tested = np.minimum(n_rows, MASK_BITS)
    masks = np.asarray(arrays["list_masks"], dtype=np.uint64)
    below = np.where(n_rows >= MASK_BITS, np.uint64(0xFFFFFFFF), (np.uint64(1) << n_rows.astype(np.uint64)) - np.uint64(1))
    bits = masks & below
    counts = np.zeros(regions.shape[0], dtype=np.int64)
    for b in range(MASK_BITS):
        counts += ((bits >> np.uint64(b)) & np.uint64(1)).astype(np.int64)
    return counts + (n_rows - tested)


def worst_case_flops(arrays: dict[str, np.ndarray], representation: str, n_elements: int = 1, n_keys: int = 0) -> int:
    """The static bound of one evaluation: the largest :func:`leaf_bounds` over the leaves."""
    return int(leaf_bounds(arrays, representation, n_elements, n_keys).max())
