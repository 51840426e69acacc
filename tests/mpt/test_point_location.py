"""Complexity reduction and point location: reduce_partition, merge_regions, the facet tree, the region tree.

The oracle is the partition itself (its sequential search and its laws) at seeded uniform samples
and at probe points next to every facet, where location errors live.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt.kdtree import LEAF, LIST_LEAF, RegionTreeSettings, build_region_tree
from mpt.merge import merge_regions
from mpt.reduce import reduce_partition
from mpt.tree import TreeSettings, build_tree

SEED = 20261212
LAW_ERROR = 1e-7
"""Largest |u_tree - u_partition| accepted at a sample (the table check's tolerance)."""


def _samples(reduced, partition, rng, n_uniform=4000, probe_points=None):
    unit = rng.uniform(-1.0, 1.0, (n_uniform, reduced.n_theta))
    if probe_points is not None:
        theta = probe_points(partition, rng, max_points=4000)
        unit = np.vstack([unit, partition.normalization.to_unit(theta)])
    return np.clip(unit, -1.0, 1.0)


def _first_move(reduced, region, unit):
    """Per-output values of region ``region``'s laws at ``unit``, shape (P, n_out)."""
    ext = np.hstack([unit, np.ones((unit.shape[0], 1))])
    cols = [np.einsum("pj,pj->p", reduced.laws[j][reduced.region_law[region, j]], ext) for j in range(reduced.n_outputs)]
    return np.stack(cols, axis=1)


def _assert_tree_shape(tree):
    hp, nxt = tree.node_hp, tree.node_next
    internal = np.flatnonzero(hp >= 0)
    assert np.all(nxt[internal] > internal) and np.all(nxt[internal] + 1 < hp.shape[0])  # children follow
    assert set(np.unique(hp[hp < 0])) <= {LEAF, LIST_LEAF}
    assert np.all(np.diff(tree.list_offsets) >= 1)


def _assert_tree_matches(tree, reduced, unit, tree_reduced=None):
    """The region tree's first move equals the sequential search's wherever that finds a region.

    ``tree_reduced``: the partition the tree locates in, if not ``reduced`` (the same regions with
    their rows reordered, :func:`mpt.query_order.order_for_queries`)."""
    tree_reduced = reduced if tree_reduced is None else tree_reduced
    seq = reduced.locate(unit, 1e-9)
    ok = seq >= 0
    got = tree.locate(unit[ok], tree_reduced)
    err = np.abs(_first_move(tree_reduced, got, unit[ok]) - _first_move(reduced, seq[ok], unit[ok]))
    assert err.max() <= LAW_ERROR


@pytest.fixture(scope="module")
def di5():
    from mpt.examples import double_integrator

    p = double_integrator(5)
    part = mpt.solve_mpqp(p)
    return p, part, reduce_partition(part, slice(0, 1))


def test_reduction_keeps_the_first_move_and_reports_counts(di5):
    p, part, red = di5
    rng = np.random.default_rng(SEED)
    unit = rng.uniform(-1, 1, (3000, red.n_theta))
    region = red.locate(unit, 1e-9)
    ok = region >= 0
    theta = part.normalization.from_unit(unit[ok])
    z = part.evaluate(theta)[:, :1]
    np.testing.assert_allclose(_first_move(red, region[ok], unit[ok]), z, atol=1e-9)
    c = red.counts
    assert c["regions"] == len(part) and red.n_laws[0] <= len(part)
    assert red.hyperplanes.shape[0] < red.region_rows.shape[0]  # neighbours share facets


@pytest.mark.parametrize("N", [2, 5, 8])
def test_region_tree_equals_the_sequential_search(double_integrators, probe_points, N):
    p, part = double_integrators[N]
    red = reduce_partition(part, slice(0, 1))
    tree = build_region_tree(red)
    _assert_tree_shape(tree)
    rng = np.random.default_rng(SEED + N)
    unit = _samples(red, part, rng, probe_points=probe_points)
    _assert_tree_matches(tree, red, unit)
    assert tree.depth == tree.stats["depth_max"] and tree.worst_case_tests >= tree.depth


@pytest.mark.parametrize("seed", range(4))
def test_region_tree_on_random_mpqps(make_random_mpqp, seed):
    rng = np.random.default_rng(SEED + 100 + seed)
    p = make_random_mpqp(rng, n_z=4, m=16, n_theta=3)
    part = mpt.solve_mpqp(p)
    red = reduce_partition(part, slice(0, 2))
    tree = build_region_tree(red, RegionTreeSettings(leaf_size=2))
    _assert_tree_shape(tree)
    _assert_tree_matches(tree, red, rng.uniform(-1, 1, (5000, red.n_theta)))


def test_region_tree_beats_the_sequential_search_on_the_hard_attitude_variant(hard_attitude):
    p, part = hard_attitude
    red = reduce_partition(part, slice(0, 3))
    # splits taken while they cut the larger child to 90 % (the default, 80 %, keeps lists longer
    # for a five times smaller tree: decision T-5); the worst query then tests at most a hundredth
    # of the rows the sequential search may test
    tree = build_region_tree(red, RegionTreeSettings(progress=0.9))
    assert 100 * tree.worst_case_tests <= red.region_rows.shape[0]
    rng = np.random.default_rng(SEED)
    _assert_tree_matches(tree, red, rng.uniform(-1, 1, (4000, red.n_theta)))


def test_facet_tree_on_merged_pieces(di5):
    p, part, red = di5
    pieces = merge_regions(part, red, 0)
    assert pieces.n_regions <= red.n_regions
    tree = build_tree(pieces, 0, TreeSettings())
    rng = np.random.default_rng(SEED)
    unit = rng.uniform(-1, 1, (4000, red.n_theta))
    seq = red.locate(unit, 1e-9)
    ok = seq >= 0
    law = tree.locate(unit[ok])
    ext = np.hstack([unit[ok], np.ones((ok.sum(), 1))])
    got = np.einsum("pj,pj->p", red.laws[0][law], ext)
    assert np.abs(got - _first_move(red, seq[ok], unit[ok])[:, 0]).max() <= LAW_ERROR
    assert tree.n_nodes == tree.stats["nodes"] and tree.depth >= 1


def test_settings_validate_their_fields():
    with pytest.raises(ValueError, match="leaf_size"):
        RegionTreeSettings(leaf_size=0)
    with pytest.raises(ValueError, match="progress"):
        RegionTreeSettings(progress=1.0)
    for bad in (0.3, -0.5, 5.0, True, "1"):
        with pytest.raises(ValueError, match="duplicate_weight"):
            RegionTreeSettings(duplicate_weight=bad)
    with pytest.raises(ValueError, match="duplicate_min_regions"):
        RegionTreeSettings(duplicate_min_regions=0)
    with pytest.raises(ValueError, match="long_list"):
        RegionTreeSettings(long_list=0)
    for bad in (0.5, 65.0, True, "8"):
        with pytest.raises(ValueError, match="refine_growth"):
            RegionTreeSettings(refine_growth=bad)
    with pytest.raises(ValueError, match="leaf_size"):
        TreeSettings(leaf_size=True)
    with pytest.raises(TypeError, match="ReducedPartition"):
        build_region_tree("not a partition")


def test_a_split_is_taken_whenever_one_makes_progress():
    """The duplicate-penalised score may prefer a split that fails the progress rule; another must be taken."""
    from mpt.kdtree import _best_split

    k = 300  # above duplicate_min_regions: duplicates are penalised
    lo, hi = np.empty((k, 2)), np.empty((k, 2))
    # direction 0: 271 | 29 without duplicates (score 271, but 271 > 0.9 k)
    lo[:271, 0], hi[:271, 0] = -1.0, 0.0
    lo[271:, 0], hi[271:, 0] = 0.5, 1.0
    # direction 1: 225 | 225 with 150 duplicates (score 225 + 0.5 * 150 = 300, progress made)
    lo[:75, 1], hi[:75, 1] = -1.0, -0.5
    lo[75:150, 1], hi[75:150, 1] = 0.5, 1.0
    lo[150:, 1], hi[150:, 1] = -1.0, 1.0
    cell = np.ones(2)
    assert _best_split(lo, hi, -cell, cell, RegionTreeSettings()) == (1, -0.5)
    # without the progressive alternative no split is taken
    assert _best_split(lo[:, :1], hi[:, :1], -cell[:1], cell[:1], RegionTreeSettings()) is None


@pytest.fixture(scope="module")
def seed_altitude():
    """The seed configuration's altitude mode 1 (its lists of up to 36 regions), reduced."""
    mpc = pytest.importorskip("uqh_empc.mpc")
    from uqh_empc.config import seed_config

    qp, layout = mpc.condense(seed_config(), "altitude", 1)
    part = mpt.solve_mpqp(qp)
    return part, reduce_partition(part, slice(0, layout.n_u))


def test_long_lists_are_refined_where_that_shortens_the_longest(seed_altitude, probe_points):
    part, red = seed_altitude
    off = build_region_tree(red, RegionTreeSettings(long_list=10**6))
    tree = build_region_tree(red)  # long_list 16, refine_growth 8
    lens = np.diff(tree.list_offsets)
    assert tree.stats["refined_nodes"] >= 1 and tree.stats["list_length_max"] == lens.max()
    assert 2 * lens.max() <= np.diff(off.list_offsets).max()  # measured 36 -> 17
    # only leaves longer than long_list were refined, each within refine_growth times its regions
    refined_extra = tree.stats["list_regions"] - off.stats["list_regions"]
    assert 0 < refined_extra <= 8 * np.diff(off.list_offsets)[np.diff(off.list_offsets) > 16].sum()
    assert tree.worst_case_tests < off.worst_case_tests
    _assert_tree_shape(tree)
    rng = np.random.default_rng(SEED)
    _assert_tree_matches(tree, red, _samples(red, part, rng, probe_points=probe_points))
    # a budget too small for any refinement leaves the tree as it was
    same = build_region_tree(red, RegionTreeSettings(refine_growth=1.0))
    assert same.stats["refined_nodes"] == 0 and np.array_equal(same.node_hp, off.node_hp)
    assert np.array_equal(same.hyperplanes, off.hyperplanes)

    def lists(t):  # the list of every list leaf, by node (lists are numbered in another order)
        leaves = np.flatnonzero(t.node_hp == LIST_LEAF)
        return [t.list_regions[t.list_offsets[g] : t.list_offsets[g + 1]].tolist() for g in t.node_next[leaves]]

    assert lists(same) == lists(off)
