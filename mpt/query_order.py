r"""Check order of a region tree's list leaves, from sampled queries: :func:`order_for_queries`.

A query that ends in a list leaf tests the leaf's regions one after the other, each by its
half-spaces until the first violated row, and stops at the first region that holds the
point; that region's rows are all tested. Neither the order of a list nor the order of a
region's rows changes the result (the region holding the point; on a shared facet, a
neighbour whose law agrees there), only the number of tests. This module chooses both
from uniform samples of the unit box:

- every list is sorted by the number of samples its regions hold (most first; ties keep
  the tree's order, largest Chebyshev radius first), so a query usually meets its region
  after few rejections;
- every region's rows are sorted greedily so that the rows rejecting the most sampled
  queries that test the region without being in it come first (greedy min-sum set cover:
  each next row rejects the most of the queries no earlier row rejects). Rows that never
  reject a sample keep their order, after those.

The samples are a seeded uniform sample (the volume measure of the box), so the order and
the tables built from it are reproducible.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mpt import native
from mpt.kdtree import LIST_LEAF, RegionTree
from mpt.reduce import ReducedPartition


@dataclass(frozen=True)
class QueryOrderSettings:
    """Settings of :func:`order_for_queries`.

    Parameters
    ----------
    samples : int
        Uniform samples of the unit box (0: keep the tree's order).
    seed : int
        Seed of the samples.
    tolerance : float
        A region holds a sample, and a row rejects it, beyond this slack (normalised units).
    """

    samples: int = 200_000
    seed: int = 1
    tolerance: float = 1e-9

    def __post_init__(self) -> None:
        s = self.samples
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ValueError(f"QueryOrderSettings.samples must be an int >= 0; got {s!r}")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"QueryOrderSettings.seed must be an int >= 0; got {self.seed!r}")
        if not (0.0 <= float(self.tolerance) < 1e-6):
            raise ValueError(f"QueryOrderSettings.tolerance must lie in [0, 1e-6); got {self.tolerance!r}")

    def record(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def order_for_queries(
    reduced: ReducedPartition,
    tree: RegionTree,
    settings: QueryOrderSettings | None = None,
    canonical: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[ReducedPartition, RegionTree]:
    """Reorder the lists of ``tree`` and the rows of ``reduced``'s regions for fewer tests per query.

    Parameters
    ----------
    reduced : ReducedPartition
        The partition ``tree`` was built on.
    tree : RegionTree
    settings : QueryOrderSettings, optional
    canonical : callable, optional
        Maps uniform samples ``(P, n)`` into the part of the box the tree serves (a fundamental
        domain, :meth:`mpt.symmetry.FundamentalDomain.canonical`), as the runtime maps queries.

    Returns
    -------
    reduced : ReducedPartition
        The same regions, hyperplanes and laws; each region's rows permuted.
    tree : RegionTree
        The same nodes; each list permuted; ``stats["query_order"]`` records the settings and
        the samples used (:func:`sampled_tests` measures the tests per query on other samples).
    """
    if not isinstance(reduced, ReducedPartition):
        raise TypeError(f"reduced must be an mpt.ReducedPartition; got {type(reduced).__name__}")
    if not isinstance(tree, RegionTree):
        raise TypeError(f"tree must be an mpt.kdtree.RegionTree; got {type(tree).__name__}")
    settings = settings or QueryOrderSettings()
    if tree.list_masks is not None:
        raise ValueError("tree already has list masks (mpt.cell_rows.select_cell_rows): order its lists before selecting rows")
    if settings.samples == 0 or tree.list_regions.size == 0:
        return reduced, tree
    t = _samples(settings.samples, settings.seed, reduced.n_theta, canonical)
    leaf = tree.leaf_of(t)
    in_list = tree.node_hp[leaf] == LIST_LEAF
    rows = reduced.all_halfspaces()
    offsets = reduced.region_offsets.astype(np.int64)
    tol = float(settings.tolerance)

    samples = np.flatnonzero(in_list)
    lists = tree.node_next[leaf[samples]].astype(np.int64)
    held = _held(samples, lists, t, tree, reduced, rows, tol)  # position in its list, -1 in a gap
    new_lists = tree.list_regions.copy()
    position = held.copy()
    for g, members in _groups(lists):
        lo, hi = int(tree.list_offsets[g]), int(tree.list_offsets[g + 1])
        hits = np.bincount(held[members][held[members] >= 0], minlength=hi - lo)
        perm = np.argsort(-hits, kind="stable")
        new_lists[lo:hi] = tree.list_regions[lo:hi][perm]
        inverse = np.empty_like(perm)
        inverse[perm] = np.arange(perm.size)
        h = held[members]
        position[members] = np.where(h >= 0, inverse[np.maximum(h, 0)], -1)

    pairs = _rejections(samples, lists, position, tree.list_offsets, new_lists)
    new_rows = reduced.region_rows.copy()
    perms = _row_orders(pairs, t, rows, offsets, tol)
    for r, perm in perms.items():
        new_rows[offsets[r] : offsets[r + 1]] = reduced.region_rows[offsets[r] : offsets[r + 1]][perm]
    stats = dict(tree.stats)
    stats["query_order"] = {
        **settings.record(),
        "list_samples": int(samples.size),
        "reordered_regions": int(sum(1 for r, p in perms.items() if np.any(p != np.arange(p.size)))),
    }
    new_rows.setflags(write=False)
    new_lists.setflags(write=False)
    return replace(reduced, region_rows=new_rows), replace(tree, list_regions=new_lists, stats=stats)


def _groups(keys: np.ndarray):
    """``(key, indices)`` of every distinct key of ``keys``, keys ascending."""
    order = np.argsort(keys, kind="stable")
    sorted_keys = keys[order]
    cuts = np.flatnonzero(np.diff(sorted_keys)) + 1
    for part in np.split(order, cuts):
        if part.size:
            yield int(keys[part[0]]), part


def _held(samples, lists, t, tree, reduced, rows, tol) -> np.ndarray:
    """Position, in its list, of the first region holding each sample (-1: none, a numerical gap)."""
    held = np.full(samples.size, -1, dtype=np.int64)
    for g, members in _groups(lists):
        regions = tree.list_regions[tree.list_offsets[g] : tree.list_offsets[g + 1]].astype(np.int64)
        idx, sub = reduced.rows_of(regions)
        first, _ = native.locate(sub, rows[idx, :-1], rows[idx, -1], t[samples[members]], tol, tol)
        held[members] = first
    return held


def _rejections(samples, lists, position, list_offsets, list_regions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(sample, region, list entry)`` of every region a sampled query tests and leaves (before its own)."""
    lo = list_offsets[lists].astype(np.int64)
    length = list_offsets[lists + 1].astype(np.int64) - lo
    tested = np.where(position >= 0, position, length)  # a gap: every region is left
    owner = np.repeat(np.arange(samples.size), tested)
    rank = np.arange(owner.size) - np.repeat(np.cumsum(tested) - tested, tested)
    entry = lo[owner] + rank
    return samples[owner], list_regions[entry].astype(np.int64), entry


def _violations(t_pairs: np.ndarray, r: int, rows: np.ndarray, offsets: np.ndarray, tol: float) -> np.ndarray:
    """Whether each row of region ``r`` rejects each point, shape (P, q)."""
    H = rows[offsets[r] : offsets[r + 1]]
    return t_pairs @ H[:, :-1].T - H[:, -1] > tol


def _row_orders(pairs, t, rows, offsets, tol) -> dict[int, np.ndarray]:
    """Greedy row order of every region some sampled query leaves: ``{region: permutation}``."""
    sample, region, _ = pairs
    perms: dict[int, np.ndarray] = {}
    for r, members in _groups(region):
        V = _violations(t[sample[members]], r, rows, offsets, tol)
        q = V.shape[1]
        live = np.ones(V.shape[0], dtype=bool)
        chosen: list[int] = []
        taken = np.zeros(q, dtype=bool)
        while live.any():
            count = V[live].sum(axis=0)
            count[taken] = -1
            j = int(np.argmax(count))
            if count[j] <= 0:
                break  # the rest are in gaps (no row rejects them)
            chosen.append(j)
            taken[j] = True
            live &= ~V[:, j]
        perms[r] = np.concatenate([np.array(chosen, dtype=np.int64), np.flatnonzero(~taken)])
    return perms


def _list_rows(samples, lists, position, t, tree, rows, offsets, tol) -> float:
    """Total list rows the sampled queries test: the tested rows up to the first violated one of every
    region left, every tested row of the region holding the query (pass 2 in a gap: every tested row
    of the list once more)."""
    list_regions = tree.list_regions
    n_rows = np.diff(offsets)
    list_offsets = tree.list_offsets
    sample, region, entry = _rejections(samples, lists, position, list_offsets, list_regions)
    total = 0.0
    for r, members in _groups(region):
        V = _violations(t[sample[members]], r, rows, offsets, tol)
        M = tree.tested_masks(entry[members], V.shape[1])
        V &= M
        has = V.any(axis=1)
        first = np.argmax(V, axis=1)
        upto = np.cumsum(M, axis=1)[np.arange(V.shape[0]), first]
        total += float(np.where(has, upto, M.sum(axis=1)).sum())
    tested = n_rows[list_regions] if tree.list_masks is None else _tested_counts(tree, n_rows)
    ok = position >= 0
    lo = list_offsets[lists].astype(np.int64)
    total += float(tested[lo[ok] + position[ok]].sum())
    for i in np.flatnonzero(~ok):  # pass 2: every tested row of the list once more
        g = int(lists[i])
        total += float(tested[list_offsets[g] : list_offsets[g + 1]].sum())
    return total


def _tested_counts(tree: RegionTree, n_rows: np.ndarray) -> np.ndarray:
    """Number of tested rows of every list entry, shape (C,)."""
    counts = n_rows[tree.list_regions]
    width = int(counts.max(initial=0))
    M = tree.tested_masks(np.arange(tree.list_regions.size), width)
    return (M & (np.arange(width)[None, :] < counts[:, None])).sum(axis=1)


def _samples(samples: int, seed: int, n: int, canonical: Callable[[np.ndarray], np.ndarray] | None) -> np.ndarray:
    t = np.random.default_rng(seed).uniform(-1.0, 1.0, size=(samples, n))
    return t if canonical is None else canonical(t)


def sampled_tests(
    reduced: ReducedPartition,
    tree: RegionTree,
    samples: int = 100_000,
    seed: int = 2,
    canonical: Callable[[np.ndarray], np.ndarray] | None = None,
) -> float:
    """Mean half-space tests of a query (tree splits plus list rows, as the runtime counts them) over
    ``samples`` seeded uniform points of the unit box (mapped by ``canonical``, as in
    :func:`order_for_queries`), honouring the tree's list masks."""
    t = _samples(samples, seed, reduced.n_theta, canonical)
    leaf = tree.leaf_of(t)
    depth = tree.node_depths()[leaf]
    points = np.flatnonzero(tree.node_hp[leaf] == LIST_LEAF)
    if points.size == 0:
        return float(depth.mean())
    lists = tree.node_next[leaf[points]].astype(np.int64)
    rows = reduced.all_halfspaces()
    offsets = reduced.region_offsets.astype(np.int64)
    held = _held(points, lists, t, tree, reduced, rows, 1e-9)
    total = _list_rows(points, lists, held, t, tree, rows, offsets, 1e-9)
    return (float(depth.sum()) + total) / samples
