r"""Region search tree along facet-normal directions, with list leaves: :func:`build_region_tree`.

The facet tree of :func:`mpt.tree.build_tree` splits by the regions' own facets. For
strongly coupled partitions whose facets all differ slightly (the coupled attitude
modes: about one hyperplane per region) each facet split cuts most regions of a node,
and that tree grows without bound. Their facet normals do cluster, though, into a few
hundred directions (the constraints of each axis, tilted a little by the coupling).

This tree splits along those directions: each region's exact *support interval*
``[min d'x, max d'x]`` along every direction ``d`` is computed once (two LPs), and a
node splits at the threshold ``d' t <= c`` that balances its children (a k-d tree in
the basis of the facet normals plus the coordinate axes). A region goes to a child
when its interval reaches that side, so the child holds every region that can contain
a point of its cell: exact, and a region that meets the cell's slabs without meeting
the cell only costs a test. A node becomes a leaf when its regions share one law
(a *law leaf*, labelled by one of its regions), or when at most ``leaf_size`` remain
or no split makes progress (a *list leaf*: its regions are checked by their own
half-spaces at query time, the first holding the point within the tolerance wins,
else the least violated).

A query costs one dot product per level plus the list checks; the tree resolves a
region, whose laws give every output at once.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpt._validate import require_positive_ints
from mpt.reduce import ReducedPartition
from mpt.tree import region_support, walk

LEAF = -1
"""``node_hp`` of a leaf labelled by one region (``node_next`` is the region)."""
LIST_LEAF = -2
"""``node_hp`` of a list leaf (``node_next`` is the list)."""


@dataclass(frozen=True)
class RegionTreeSettings:
    """Settings of :func:`build_region_tree`.

    Parameters
    ----------
    leaf_size : int
        A node with at most this many regions (of more than one law) is a list leaf.
    progress : float
        A split is taken only if its larger child has at most ``progress`` times the
        node's regions; otherwise the node is a list leaf.
    duplicate_weight : float
        At nodes of more than ``duplicate_min_regions`` regions a split scores its larger
        child plus this weight (a multiple of 1/2) times the regions it sends to both sides.
    duplicate_min_regions : int
    direction_cos : float
        Facet normals with ``|cos| >= direction_cos`` share one split direction.
    max_directions : int
        Most populous normal clusters kept as directions (besides the axes).
    split_tolerance : float
        A region goes to the left of ``d' t <= c`` only if it reaches ``c - split_tolerance``
        and to the right only if it reaches ``c + split_tolerance`` (normalised units), so
        regions that merely touch a split plane (a fan of regions around a common vertex)
        are not duplicated; one lying within the band goes left. A point within the band
        of such a region is then located in a neighbour, whose law agrees there within the
        law's Lipschitz constant times this tolerance (the optimiser is continuous).
    long_list : int
        After the tree is grown, a list leaf of more than this many regions is refined further by
        any split whose larger child is smaller than the node, if that refinement (simulated
        first) shortens its longest list while its lists hold at most ``refine_growth`` times the
        node's regions in all, and if the leaf is longer than every long list that refinement
        cannot shorten: the longest list is the main term of the worst case of a query, and
        shortening a list shorter than it only costs memory. A fan of regions around a common
        point (every cell containing the point meets them all) cannot be shortened.
    refine_growth : float
    max_depth : int
    max_lp_iterations : int
    """

    leaf_size: int = 8
    progress: float = 0.8
    long_list: int = 16
    refine_growth: float = 8.0
    duplicate_weight: float = 0.5
    duplicate_min_regions: int = 256
    direction_cos: float = 0.99999
    max_directions: int = 64
    split_tolerance: float = 1e-9
    max_depth: int = 64
    max_lp_iterations: int = 2000

    def __post_init__(self) -> None:
        require_positive_ints(
            self, ("leaf_size", "long_list", "max_directions", "max_depth", "max_lp_iterations", "duplicate_min_regions")
        )
        g = self.refine_growth
        if isinstance(g, bool) or not isinstance(g, (int, float)) or not (1.0 <= g <= 64.0):
            raise ValueError(f"RegionTreeSettings.refine_growth must lie in [1, 64]; got {g!r}")
        if not (0.5 <= self.progress < 1.0):
            raise ValueError(f"RegionTreeSettings.progress must lie in [0.5, 1); got {self.progress!r}")
        w = self.duplicate_weight
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not (0 <= w <= 4) or 2 * w != int(2 * w):
            raise ValueError(f"RegionTreeSettings.duplicate_weight must be a multiple of 1/2 in [0, 4]; got {w!r}")
        if not (0.0 <= self.split_tolerance < 1e-6):
            raise ValueError(f"RegionTreeSettings.split_tolerance must lie in [0, 1e-6); got {self.split_tolerance!r}")
        if not (0.9 <= self.direction_cos <= 1.0):
            raise ValueError(f"RegionTreeSettings.direction_cos must lie in [0.9, 1]; got {self.direction_cos!r}")

    def record(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass(frozen=True, eq=False)
class RegionTree:
    """A binary search tree resolving the region of a point of the unit box.

    Attributes
    ----------
    hyperplanes : (T, n + 1) ndarray
        Split hyperplanes ``[d, c]`` (left: ``d' t <= c``).
    node_hp : (K,) int32 ndarray
        Split of an internal node; :data:`LEAF` or :data:`LIST_LEAF`.
    node_next : (K,) int32 ndarray
        Internal node: its left child (the right child is the next index; children come
        after parents); leaf: its region; list leaf: its list.
    list_offsets : (M + 1,) int64 ndarray
    list_regions : (C,) int32 ndarray
        List ``g`` holds the regions ``list_regions[list_offsets[g]:list_offsets[g + 1]]``, checked in order.
    depth : int
        Largest number of split tests on a root-to-leaf path.
    worst_case_tests : int
        Largest number of hyperplane tests of a query (splits plus every tested row of a list).
    stats : dict
    list_masks : (C,) uint32 ndarray or None
        Rows of each list entry's region that are tested in its leaf's cell
        (:func:`mpt.cell_rows.select_cell_rows`): row ``i`` of the region is tested when
        ``i >= 32`` or bit ``i`` is set. None: every row.
    """

    hyperplanes: np.ndarray
    node_hp: np.ndarray
    node_next: np.ndarray
    list_offsets: np.ndarray
    list_regions: np.ndarray
    depth: int
    worst_case_tests: int
    stats: dict[str, Any] = field(default_factory=dict)
    list_masks: np.ndarray | None = None

    @property
    def n_nodes(self) -> int:
        return int(self.node_hp.shape[0])

    def node_depths(self) -> np.ndarray:
        """Number of split tests from the root to every node, shape (K,)."""
        depth = np.zeros(self.n_nodes, dtype=np.int64)
        for k in np.flatnonzero(self.node_hp >= 0):  # children come after their parent
            c = int(self.node_next[k])
            depth[c] = depth[c + 1] = depth[k] + 1
        return depth

    def tested_masks(self, entries: np.ndarray, n_cols: int) -> np.ndarray:
        """Whether row ``i < n_cols`` of list entry ``entries[p]``'s region is tested, shape (P, n_cols)."""
        masks = None if self.list_masks is None else self.list_masks[entries]
        return masked_rows(masks, n_cols, np.size(entries))

    def leaf_of(self, unit: np.ndarray) -> np.ndarray:
        """Leaf node of each normalised point, vectorised over ``(P, n)``."""
        unit = np.atleast_2d(np.asarray(unit, dtype=float))
        return walk(self.hyperplanes, self.node_hp, self.node_next, self.depth, unit)

    def locate(self, unit: np.ndarray, reduced: ReducedPartition, tol: float = 1e-9) -> np.ndarray:
        """Region of each normalised point (no box check), shape ``(P,)``.

        Parameters
        ----------
        unit : (P, n) ndarray
        reduced : ReducedPartition
            The partition the tree was built on (for the list checks).
        tol : float
            A list region holds a point when no row is violated by more than ``tol``.
        """
        unit = np.atleast_2d(np.asarray(unit, dtype=float))
        node = self.leaf_of(unit)
        region = self.node_next[node].astype(np.int64)
        for i in np.flatnonzero(self.node_hp[node] == LIST_LEAF):
            g = int(region[i])
            lo, hi = self.list_offsets[g], self.list_offsets[g + 1]
            masks = None if self.list_masks is None else self.list_masks[lo:hi]
            region[i] = pick_region(reduced, self.list_regions[lo:hi], unit[i], tol, masks)
        return region


def masked_rows(masks: np.ndarray | None, n_cols: int, count: int = 1) -> np.ndarray:
    """Whether row ``i < n_cols`` of each list entry's region is tested under its mask, shape (P, n_cols).

    Row ``i`` is tested when ``i >= 32`` or bit ``i`` of the entry's mask is set; ``masks``
    None means every row (of ``count`` entries).
    """
    if masks is None:
        return np.ones((count, n_cols), dtype=bool)
    i = np.arange(n_cols, dtype=np.uint32)
    bits = (np.asarray(masks, dtype=np.uint32).reshape(-1)[:, None] >> np.minimum(i, np.uint32(31))[None, :]) & np.uint32(1)
    return (bits == 1) | (i >= 32)[None, :]


def pick_region(
    reduced: ReducedPartition, candidates: np.ndarray, t: np.ndarray, tol: float, masks: np.ndarray | None = None
) -> int:
    """The first candidate region holding ``t`` within ``tol``, else the least violated (first of ties).

    ``masks[i]`` selects the tested rows of candidate ``i`` (:func:`masked_rows`; None: every row).
    """
    best, best_v = int(candidates[0]), np.inf
    for i, r in enumerate(candidates):
        rows = reduced.region_halfspaces(int(r))
        rows = rows[masked_rows(None if masks is None else masks[i : i + 1], rows.shape[0])[0]]
        v = float(np.max(rows[:, :-1] @ t - rows[:, -1])) if rows.shape[0] else -np.inf
        if v <= tol:
            return int(r)
        if v < best_v:
            best, best_v = int(r), v
    return best


def split_directions(reduced: ReducedPartition, settings: RegionTreeSettings) -> tuple[np.ndarray, np.ndarray]:
    """The coordinate axes, then representatives of the facet-normal clusters, largest first.

    Returns
    -------
    directions : (D, n) ndarray
        Unit rows.
    of_hyperplane : (H,) int64 ndarray
        The direction of each hyperplane of ``reduced`` (its cluster's, -1 if not kept; box
        faces map to their axis).
    """
    n = reduced.n_theta
    A = reduced.hyperplanes[:, :-1]
    axis = (np.abs(A) > 1e-12).sum(axis=1) == 1
    cluster = np.full(A.shape[0], -1, dtype=np.int64)
    reps = np.empty((64, n))  # the first n_reps rows: cluster representatives (grown by doubling)
    n_reps = 0
    sizes: list[int] = []
    for h in np.flatnonzero(~axis):
        a = A[h]
        if n_reps:
            cos = np.abs(reps[:n_reps] @ a)
            i = int(np.argmax(cos))
            if cos[i] >= settings.direction_cos:
                sizes[i] += 1
                cluster[h] = i
                continue
        if n_reps == reps.shape[0]:
            reps = np.vstack([reps, np.empty_like(reps)])
        cluster[h] = n_reps
        reps[n_reps] = a / np.linalg.norm(a)
        n_reps += 1
        sizes.append(1)
    order = sorted(range(n_reps), key=lambda i: (-sizes[i], i))[: settings.max_directions]
    rank = np.full(n_reps + 1, -1, dtype=np.int64)
    rank[order] = n + np.arange(len(order))
    of_hp = np.where(cluster >= 0, rank[cluster], -1)
    of_hp[axis] = np.argmax(np.abs(A[axis]), axis=1)
    return np.vstack([np.eye(n), reps[order].reshape(-1, n)]), of_hp


def build_region_tree(reduced: ReducedPartition, settings: RegionTreeSettings | None = None) -> RegionTree:
    """Build the region search tree of a reduced partition (leaves decided by the joint law).

    Parameters
    ----------
    reduced : ReducedPartition
    settings : RegionTreeSettings, optional

    Returns
    -------
    RegionTree
    """
    if not isinstance(reduced, ReducedPartition):
        raise TypeError(f"reduced must be an mpt.ReducedPartition; got {type(reduced).__name__}")
    settings = settings or RegionTreeSettings()
    n, N = reduced.n_theta, reduced.n_regions
    dirs, _ = split_directions(reduced, settings)
    lp_stats = np.zeros(4, dtype=np.longlong)
    support = region_support(reduced, dirs, settings.max_lp_iterations, lp_stats)
    lo_all, hi_all = support[:, 0, :], support[:, 1, :]
    _, joint = np.unique(reduced.region_law, axis=0, return_inverse=True)
    joint = joint.reshape(-1)
    n_rows = np.diff(reduced.region_offsets)
    clip = np.abs(dirs).sum(axis=1)

    nodes = _NodeSplits(lo_all, hi_all, joint, settings)
    used: dict[tuple[int, float], int] = {}
    node_hp: list[int] = [LEAF]
    node_next: list[int] = [0]
    list_off: list[int] = [0]
    list_regions: list[int] = []
    worst = depth_max = leaves = empty = 0
    depth_sum = 0.0

    def leaf(node: int, depth: int, members: np.ndarray) -> None:
        nonlocal worst, depth_max, leaves, empty, depth_sum
        leaves += 1
        depth_sum += depth
        depth_max = max(depth_max, depth)
        if np.unique(joint[members]).size <= 1:
            empty += members.size == 0
            node_hp[node], node_next[node] = LEAF, int(members[0]) if members.size else 0
            worst = max(worst, depth)
        else:
            order = sorted(members.tolist(), key=lambda r: (-float(reduced.radii[r]), r))  # likelier first
            node_hp[node], node_next[node] = LIST_LEAF, len(list_off) - 1
            list_regions.extend(order)
            list_off.append(len(list_regions))
            worst = max(worst, depth + int(n_rows[members].sum()))

    def grow(queue: deque, pending: list | None) -> None:
        """Split the queued nodes breadth first; long lists go to ``pending`` (None: leaves)."""
        while queue:
            node, depth, clo, chi, members, deep = queue.popleft()
            split, deeper = nodes.split(members, clo, chi, depth, deep)
            if split is None:
                if pending is not None and nodes.long(members, depth):
                    pending.append((node, depth, clo, chi, members))
                else:
                    leaf(node, depth, members)
                continue
            d, c = split
            h = used.setdefault((d, c), len(used))
            left = len(node_hp)
            node_hp[node], node_next[node] = h, left
            node_hp.extend((LEAF, LEAF))
            node_next.extend((0, 0))
            (lm, lhi), (rm, rlo) = nodes.children(members, clo, chi, d, c)
            queue.append((left, depth + 1, clo, lhi, lm, deeper))
            queue.append((left + 1, depth + 1, rlo, chi, rm, deeper))

    pending: list = []
    grow(deque([(0, 0, -clip, clip.copy(), np.arange(N), False)]), pending)
    # The long lists: those that refinement shortens are refined only if they are longer than every
    # list that stays (the longest list bounds the query; shortening a shorter one only costs memory).
    refines = [nodes.refines(m, clo, chi, depth) for _, depth, clo, chi, m in pending]
    kept = max((m.size for (*_, m), r in zip(pending, refines) if not r), default=0)
    refine = deque()
    for (node, depth, clo, chi, members), r in zip(pending, refines):
        if r and members.size > kept:
            refine.append((node, depth, clo, chi, members, True))
        else:
            leaf(node, depth, members)
    refined = len(refine)
    grow(refine, None)
    hps = np.zeros((len(used), n + 1))
    for (d, c), h in used.items():
        hps[h, :n], hps[h, n] = dirs[d], c
    lens = np.diff(np.array(list_off))
    stats = {
        "nodes": len(node_hp),
        "leaves": leaves,
        "list_leaves": len(list_off) - 1,
        "list_regions": len(list_regions),
        "list_length_mean": float(lens.mean()) if lens.size else 0.0,
        "list_length_max": int(lens.max()) if lens.size else 0,
        "hyperplanes": len(used),
        "directions": int(dirs.shape[0]),
        "depth_max": depth_max,
        "depth_mean": depth_sum / max(leaves, 1),
        "empty_leaves": int(empty),
        "lps": int(lp_stats[0]),
        "lp_failures": int(lp_stats[2]),
        "worst_case_tests": worst,
        "refined_nodes": int(refined),
    }
    arrays = [
        hps, np.array(node_hp, dtype=np.int32), np.array(node_next, dtype=np.int32),
        np.array(list_off, dtype=np.int64), np.array(list_regions, dtype=np.int32),
    ]  # fmt: skip
    for a in arrays:
        a.setflags(write=False)
    return RegionTree(*arrays, depth=depth_max, worst_case_tests=worst, stats=stats)


class _NodeSplits:
    """The split of a node (the rule of :func:`build_region_tree`) and the regions of its children."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray, joint: np.ndarray, settings: RegionTreeSettings):
        self.lo, self.hi, self.joint, self.settings = lo, hi, joint, settings

    def children(self, members: np.ndarray, clo: np.ndarray, chi: np.ndarray, d: int, c: float):
        """``((left members, left upper ends), (right members, right lower ends))`` of ``d' t <= c``."""
        tol = self.settings.split_tolerance
        lhi, rlo = chi.copy(), clo.copy()
        lhi[d] = rlo[d] = c
        right = self.hi[members, d] > c + tol
        to_left = (self.lo[members, d] < c - tol) | ~right
        return (members[to_left], lhi), (members[right], rlo)

    def split(self, members: np.ndarray, clo: np.ndarray, chi: np.ndarray, depth: int, deep: bool):
        """``(split or None, deep)``: the node's ``(direction, threshold)`` and whether its children
        are refined by any progress (``settings.long_list``)."""
        st = self.settings
        k = members.size
        if k <= st.leaf_size or depth >= st.max_depth or np.unique(self.joint[members]).size <= 1:
            return None, False
        lo, hi = self.lo[members], self.hi[members]
        split = _best_split(lo, hi, clo, chi, st)
        if split is not None or not deep or k <= st.long_list:
            return split, deep and split is not None
        split = _best_split(lo, hi, clo, chi, st, progress=(k - 0.5) / k)
        return split, split is not None

    def long(self, members: np.ndarray, depth: int) -> bool:
        """Whether a node that the rule leaves a list leaf is long enough to refine."""
        st = self.settings
        return members.size > st.long_list and depth < st.max_depth and np.unique(self.joint[members]).size > 1

    def refines(self, members: np.ndarray, clo: np.ndarray, chi: np.ndarray, depth: int) -> bool:
        """Whether refining the node (any progress) shortens its longest list within ``refine_growth``
        times its regions in all lists (simulated; given up as soon as either fails)."""
        k = members.size
        budget = self.settings.refine_growth * k
        entries = longest = 0
        stack = [(members, clo, chi, depth, True)]
        while stack:
            m, lo, hi, dep, deep = stack.pop()
            split, deeper = self.split(m, lo, hi, dep, deep)
            if split is None:
                if np.unique(self.joint[m]).size > 1:
                    entries += m.size
                    longest = max(longest, m.size)
                if entries > budget or longest >= k:
                    return False
                continue
            (lm, lhi), (rm, rlo) = self.children(m, lo, hi, *split)
            stack += [(lm, lo, lhi, dep + 1, deeper), (rm, rlo, hi, dep + 1, deeper)]
        return True


MAX_THRESHOLDS = 48
"""Candidate thresholds per direction at a node with many regions (quantiles of the upper ends)."""


def _best_split(lo: np.ndarray, hi: np.ndarray, clo: np.ndarray, chi: np.ndarray, settings: RegionTreeSettings,
                progress: float | None = None):
    """The direction and threshold minimising the larger child, duplicates penalised at large nodes.

    Thresholds are the upper ends of the regions' intervals inside the cell (at most
    :data:`MAX_THRESHOLDS` quantiles of them per direction), scored without the regions that
    fall inside the tolerance band on both sides (they go left). The score is the larger child
    ``max(n_left, n_right)``, plus ``settings.duplicate_weight`` times the duplicated regions
    ``n_left + n_right - k`` at nodes of more than ``settings.duplicate_min_regions`` regions
    (there a duplicate is copied into a whole subtree; near the leaves balance matters more);
    ties go to fewer duplicates, then to the first direction. All directions are scored at
    once: the sorted columns are shifted apart so that one search serves them all. Returns
    None when no split leaves the larger child at most ``settings.progress`` times the node.
    """
    tol = settings.split_tolerance
    k, D = lo.shape
    lo_s, hi_s = np.sort(lo, axis=0), np.sort(hi, axis=0)
    cand = hi_s if k <= MAX_THRESHOLDS else hi_s[np.linspace(0, k - 1, MAX_THRESHOLDS).astype(np.int64)]
    shift = (float(np.abs(clo).max() + np.abs(chi).max()) + 1.0) * 2.0 * np.arange(D)
    lo_flat = (lo_s + shift).T.reshape(-1)  # sorted: columns ascending, then shifted apart
    hi_flat = (hi_s + shift).T.reshape(-1)
    base = np.arange(D, dtype=np.int64) * k
    q = cand + shift
    n_left = np.searchsorted(lo_flat, (q - tol).reshape(-1), side="left").reshape(q.shape) - base
    n_right = k - (np.searchsorted(hi_flat, (q + tol).reshape(-1), side="right").reshape(q.shape) - base)
    larger = np.maximum(n_left, n_right)
    weight = settings.duplicate_weight if k > settings.duplicate_min_regions else 0.0
    # integer keys (exact ties): score scaled by 2 (weights are multiples of 1/2) then duplicates
    key = np.rint(2.0 * (larger + weight * (n_left + n_right - k))).astype(np.int64) * (2 * k + 1) + (n_left + n_right)
    ok = (cand > clo) & (cand < chi) & (larger <= (settings.progress if progress is None else progress) * k)
    key = np.where(ok, key, np.iinfo(np.int64).max)
    i, d = np.unravel_index(int(np.argmin(key)), key.shape)
    if not ok[i, d]:
        return None
    return int(d), float(cand[i, d])
