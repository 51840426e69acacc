r"""The active-set representation of an explicit table: :func:`active_set_arrays`.

Region-free explicit MPC (Borrelli, Baotic, Pekar, Stewart, Automatica 2010; Kvasnica et al.,
CDC 2015): instead of each region's half-spaces and laws, a table stores each region's optimal
active set and the QP's data once (:func:`mpt.table_contract.kkt_data`); at query time a
candidate's multipliers and slacks follow from one small KKT solve, and the KKT conditions
certify it (:func:`mpt.table_contract.evaluate_active_set`).

The search tree is the region tree of :func:`mpt.kdtree.build_region_tree` (with the list
order of :mod:`mpt.query_order` and the lists pruned by :mod:`mpt.cell_rows`): every region
containing a point of a leaf's cell is in the leaf's list (the tree's exactness, proved by
the LPs of the regions' support intervals), so the list's active sets contain the optimal one
at every point of the cell. A resolved leaf (one first-move law on its cell) stores one of its
regions' active sets, whose KKT law extends that first-move law to the whole cell.
"""

from __future__ import annotations

import itertools

import numpy as np

from mpt.kdtree import RegionTree
from mpt.partition import Partition
from mpt.reduce import ReducedPartition
from mpt.table_contract import ACTIVE_SET_ARRAYS, KKT_TOLERANCE, MAX_ACTIVE, MAX_ROWS, kkt_data

__all__ = ["ActiveSetError", "active_set_arrays", "ACTIVE_SET_ARRAYS"]

class ActiveSetError(ValueError):
    """A partition whose active sets cannot be stored (too many rows, a dependent active set)."""


def _bases(M: np.ndarray, active: tuple[int, ...], licq: float) -> list[tuple[int, ...]]:
    """The active set itself when its rows are independent, else every basis of its rows.

    Rows are independent when every LDL' pivot of their block of the unit-diagonal Gram matrix is
    at least ``licq`` (each pivot is a row's squared relative residual after orthogonalisation
    against the earlier rows). A dependent set's optimal point is the KKT point of any basis of its
    rows (the same equalities), and wherever the set is optimal some basis has non-negative
    multipliers (a vertex of the set's multiplier polytope), so its bases together certify it.
    """
    if not active:
        return [()]
    pivots = _ldl_pivots(M[np.ix_(active, active)])
    if pivots.shape[0] == len(active) and pivots.min() >= licq:
        return [tuple(active)]
    rank = int(np.linalg.matrix_rank(M[np.ix_(active, active)], tol=licq))
    bases = []
    for subset in itertools.combinations(active, rank):
        p = _ldl_pivots(M[np.ix_(subset, subset)])
        if p.shape[0] == rank and p.min() >= licq:
            bases.append(subset)
    return bases


def _ldl_pivots(M: np.ndarray) -> np.ndarray:
    k = M.shape[0]
    L = np.eye(k)
    d = np.zeros(k)
    for j in range(k):
        d[j] = M[j, j] - np.sum(L[j, :j] ** 2 * d[:j])
        if d[j] <= 0:
            return d[: j + 1]
        for i in range(j + 1, k):
            L[i, j] = (M[i, j] - np.sum(L[i, :j] * L[j, :j] * d[:j])) / d[j]
    return d


def active_set_arrays(
    partition: Partition,
    reduced: ReducedPartition,
    tree: RegionTree,
    regions: np.ndarray,
    n_out: int,
    tolerance: float = KKT_TOLERANCE,
) -> dict[str, np.ndarray]:
    """The arrays of the active-set table of a region tree.

    Parameters
    ----------
    partition : Partition
        The solved mpQP (its problem, normalisation and active sets).
    reduced : ReducedPartition
        The regions the tree was built on.
    tree : RegionTree
        The tree, its lists in query order (and pruned, :func:`mpt.cell_rows.select_cell_rows`).
    regions : (N,) int ndarray
        The partition region of each region of ``reduced``.
    n_out : int
        The leading decisions that form the first move.
    tolerance : float
        The certificate's slack relative to each row's residual scale over the box.

    Returns
    -------
    dict
        :data:`~mpt.table_contract.ACTIVE_SET_ARRAYS`: region ``r``'s sets follow each other in
        region order (at most :data:`~mpt.table_contract.MAX_ACTIVE` rows each); a list's row mask
        is the union of its regions' active sets (bit ``i``: row ``i``).

    Notes
    -----
    Every stored set is checked for linear independence: the LDL' pivots of its block of the
    unit-diagonal Gram matrix (each the squared relative residual of a row after
    orthogonalisation against the earlier ones) must be at least ``Tolerances.licq_pivot``; a
    region whose active set fails it (LICQ) gets every basis of its rows (:func:`_bases`).

    Raises
    ------
    ActiveSetError
        More constraint rows than :data:`~mpt.table_contract.MAX_ROWS`, a parameter fixed by the
        box, or an active set without a basis.
    """
    problem, norm = partition.problem, partition.normalization
    if norm.n_free != problem.n_theta:
        raise ActiveSetError("an active-set table needs every parameter free (no zero-width box)")
    if problem.n_constraints > MAX_ROWS:
        raise ActiveSetError(f"the QP has {problem.n_constraints} rows; an active-set table holds at most {MAX_ROWS}")
    regions = np.asarray(regions, dtype=np.int64)
    if regions.shape != (reduced.n_regions,):
        raise ActiveSetError(f"regions must name the partition region of each of the {reduced.n_regions} regions")
    data = kkt_data(problem.H, problem.f, problem.F, problem.G, problem.w, problem.S, norm.center, norm.scale, n_out)
    region_sets = [0]
    offsets = [0]
    rows: list[int] = []
    masks = []
    Ms = data["kkt_m"]
    licq = partition.tolerances.licq_pivot
    for r in range(reduced.n_regions):
        a = partition.active_set(int(regions[r]))
        if len(a) > MAX_ACTIVE:
            raise ActiveSetError(f"an active set of {len(a)} rows exceeds {MAX_ACTIVE}")
        bases = _bases(Ms, a, licq)
        if not bases:
            raise ActiveSetError(f"the active set {a} of region {int(regions[r])} has no basis of independent rows")
        for basis in bases:
            rows.extend(basis)
            offsets.append(len(rows))
        region_sets.append(len(offsets) - 1)
        masks.append(sum(1 << i for i in a))
    row_masks = np.zeros(tree.list_offsets.shape[0] - 1, dtype=np.uint64)
    for g in range(row_masks.shape[0]):
        union = 0
        for r in tree.list_regions[tree.list_offsets[g] : tree.list_offsets[g + 1]]:
            union |= masks[int(r)]
        row_masks[g] = np.uint64(union)
    arrays = {
        "region_sets": np.array(region_sets),
        "set_offsets": np.array(offsets),
        "set_rows": np.array(rows),
        "list_row_masks": row_masks,
        "kkt_r": data["kkt_r"],
        "kkt_m": data["kkt_m"],
        "kkt_k": data["kkt_k"],
        "kkt_z": data["kkt_z"],
        "kkt_scale": data["kkt_scale"],
        "kkt_tolerance": np.array([tolerance]),
    }
    return {name: np.ascontiguousarray(arrays[name], dtype=np.dtype(dtype)) for name, (dtype, _) in ACTIVE_SET_ARRAYS.items()}
