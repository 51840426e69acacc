r"""The rows a list leaf's regions need inside the leaf's cell: :func:`select_cell_rows`.

A list leaf of :func:`mpt.kdtree.build_region_tree` checks its regions by their own
half-spaces, but a query reaching the leaf already lies in the leaf's *cell*: the unit box
cut by the splits on the tree path, ``s_k d_k' t <= s_k c_k``. A row ``a' t <= b`` of a
region that holds on the whole cell cannot reject such a query, so it need not be tested
there; a region with a row that fails on the whole cell (by more than a margin) can never
hold such a query, so it leaves the list. Both are decided by a certificate, not an LP:
for ``lambda >= 0`` and any path split ``p' t <= c`` (``p = s_k d_k``),

.. math::

    a' t = \lambda\, p' t + (a - \lambda p)' t \le \lambda c + \lVert a - \lambda p \rVert_1
    \qquad (t \in \text{cell} \subseteq [-1, 1]^n),

with ``lambda = max(0, a' p) / p' p`` (and ``lambda = 0``: the box alone). The facet
normals of the regions cluster into the split directions of the tree, so this bound is
nearly tight for the rows that matter. It is an upper bound of ``max a' t`` over the cell:
a row is skipped only when the bound proves it, so the selection never changes which region
holds a query (it is conservative: some skippable rows stay tested).

The result is one 32-bit mask per list entry: row ``i`` of the entry's region is tested when
``i >= 32`` or bit ``i`` is set (:func:`mpt.kdtree.masked_rows`); regions rarely have more
rows (at most 42 in the seed set, 0.6 % of the regions of a corner attitude mode above 32).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mpt.kdtree import LIST_LEAF, RegionTree
from mpt.reduce import ReducedPartition

MASK_BITS = 32
"""Rows of a region covered by its list mask (later rows are always tested)."""

EMPTY_MARGIN = 1e-7
"""A region leaves a list when one of its rows fails by more than this on the whole cell
(normalised units; far above any list tolerance, so such a region never holds a query there
and is never the least violated one of a numerical gap)."""


def leaf_paths(tree: RegionTree) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The path splits of every leaf as ``p' t <= c`` rows: ``{leaf: (P (k, n), c (k,))}``."""
    n = tree.hyperplanes.shape[1] - 1
    paths: dict[int, list[tuple[int, float]]] = {0: []}
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k in range(tree.n_nodes):  # children come after their parent
        path = paths.pop(k)
        h = int(tree.node_hp[k])
        if h >= 0:
            left = int(tree.node_next[k])
            paths[left], paths[left + 1] = path + [(h, 1.0)], path + [(h, -1.0)]
            continue
        if path:
            idx = np.array([h for h, _ in path])
            sign = np.array([s for _, s in path])
            out[k] = (tree.hyperplanes[idx, :n] * sign[:, None], tree.hyperplanes[idx, n] * sign)
        else:
            out[k] = (np.zeros((0, n)), np.zeros(0))
    return out


def cell_upper_bounds(A: np.ndarray, P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Upper bounds of ``max a' t`` over ``{t in [-1, 1]^n : P t <= c}`` for every row ``a`` of ``A``.

    Parameters
    ----------
    A : (m, n) ndarray
    P : (k, n) ndarray
    c : (k,) ndarray

    Returns
    -------
    (m,) ndarray
        ``min(|a|_1, min_j lambda_j c_j + |a - lambda_j p_j|_1)`` with ``lambda_j = max(0, a' p_j) / p_j' p_j``.
    """
    bound = np.abs(A).sum(axis=1)
    if P.shape[0] == 0 or A.shape[0] == 0:
        return bound
    lam = np.maximum(A @ P.T, 0.0) / np.einsum("ij,ij->i", P, P)[None, :]  # (m, k)
    rest = np.abs(A[:, None, :] - lam[:, :, None] * P[None, :, :]).sum(axis=2)
    return np.minimum(bound, (lam * c[None, :] + rest).min(axis=1))


def select_cell_rows(reduced: ReducedPartition, tree: RegionTree) -> RegionTree:
    """The tree with a row mask per list entry, and without the entries that cannot hold a query of their cell.

    Parameters
    ----------
    reduced : ReducedPartition
        The partition the tree was built on.
    tree : RegionTree

    Returns
    -------
    RegionTree
        Same nodes and list order; ``list_masks`` set, ``list_offsets`` / ``list_regions``
        without the dropped entries, ``worst_case_tests`` over the tested rows,
        ``stats["cell_rows"]``.
    """
    if not isinstance(reduced, ReducedPartition):
        raise TypeError(f"reduced must be an mpt.ReducedPartition; got {type(reduced).__name__}")
    if not isinstance(tree, RegionTree):
        raise TypeError(f"tree must be an mpt.kdtree.RegionTree; got {type(tree).__name__}")
    paths = leaf_paths(tree)
    n = reduced.n_theta
    n_lists = tree.list_offsets.shape[0] - 1
    leaf_of_list = np.full(n_lists, -1, dtype=np.int64)
    is_list = tree.node_hp == LIST_LEAF
    leaf_of_list[tree.node_next[is_list]] = np.flatnonzero(is_list)
    regions_out: list[np.ndarray] = []
    masks_out: list[np.ndarray] = []
    lengths = np.zeros(n_lists, dtype=np.int64)
    tested = np.zeros(n_lists, dtype=np.int64)
    rows_before = dropped = 0
    for g in range(n_lists):
        regions = tree.list_regions[tree.list_offsets[g] : tree.list_offsets[g + 1]].astype(np.int64)
        P, c = paths[int(leaf_of_list[g])]
        idx, sub = reduced.rows_of(regions)
        counts = np.diff(sub)
        refs = reduced.region_rows[idx].astype(np.int64)
        hps, inverse = np.unique(np.abs(refs) - 1, return_inverse=True)
        H = reduced.hyperplanes[hps]
        up = cell_upper_bounds(H[:, :n], P, c)  # max a' t over the cell (bound)
        down = cell_upper_bounds(-H[:, :n], P, c)  # max -a' t
        pos = refs > 0
        hi = np.where(pos, up[inverse], down[inverse])  # bound of the row's left side
        lo = np.where(pos, -down[inverse], -up[inverse])  # bound below of it
        b = np.where(pos, H[inverse, n], -H[inverse, n])
        keep_row = hi > b  # not proven to hold on the cell
        fails = lo > b + EMPTY_MARGIN  # proven to fail on the whole cell
        entry = np.repeat(np.arange(regions.size), counts)
        local = np.arange(refs.size) - np.repeat(np.cumsum(counts) - counts, counts)
        keep_entry = ~np.bincount(entry, weights=fails, minlength=regions.size).astype(bool)
        if not keep_entry.any():
            keep_entry[:] = True  # cannot happen for a complete partition; stay exact anyway
        shift = np.minimum(local, MASK_BITS - 1).astype(np.uint32)
        bits = np.where(keep_row & (local < MASK_BITS), np.left_shift(np.uint32(1), shift), np.uint32(0)).astype(np.uint32)
        mask = np.bitwise_or.reduceat(bits, np.cumsum(counts) - counts) if bits.size else np.zeros(0, np.uint32)
        mask = np.where(counts > 0, mask, np.uint32(0))
        n_tested = np.bincount(entry, weights=keep_row | (local >= MASK_BITS), minlength=regions.size)
        regions_out.append(regions[keep_entry])
        masks_out.append(mask[keep_entry].astype(np.uint32))
        lengths[g] = int(keep_entry.sum())
        tested[g] = int(n_tested[keep_entry].sum())
        rows_before += int(counts.sum())
        dropped += int((~keep_entry).sum())
    list_offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    list_regions = np.concatenate(regions_out).astype(np.int32) if regions_out else tree.list_regions.copy()
    list_masks = np.concatenate(masks_out).astype(np.uint32) if masks_out else np.zeros(0, np.uint32)
    depth = tree.node_depths()
    worst = int(depth[tree.node_hp < 0].max(initial=0))
    if n_lists:
        worst = max(worst, int((depth[leaf_of_list] + tested).max()))
    stats = dict(tree.stats)
    stats["cell_rows"] = {
        "entries_before": int(tree.list_regions.size),
        "entries_dropped": dropped,
        "rows_before": rows_before,
        "rows_tested": int(tested.sum()),
        "worst_case_tests_before": int(tree.worst_case_tests),
    }
    stats["list_regions"] = int(list_regions.size)
    stats["list_length_mean"] = float(lengths.mean()) if n_lists else 0.0
    stats["list_length_max"] = int(lengths.max()) if n_lists else 0
    stats["worst_case_tests"] = worst
    for a in (list_offsets, list_regions, list_masks):
        a.setflags(write=False)
    return replace(
        tree, list_offsets=list_offsets, list_regions=list_regions, list_masks=list_masks,
        worst_case_tests=worst, stats=stats,
    )  # fmt: skip

