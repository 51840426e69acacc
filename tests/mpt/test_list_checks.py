"""The check order of list leaves (mpt.query_order) and the per-cell row masks (mpt.cell_rows).

Neither may change which law a query gets: the oracle is the partition's own sequential search
at seeded uniform samples and at probe points next to every facet. Both must cut the tests a
query makes, counted as the runtime counts them.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt.cell_rows import cell_upper_bounds, leaf_paths, select_cell_rows
from mpt.kdtree import LIST_LEAF, build_region_tree, masked_rows
from mpt.query_order import QueryOrderSettings, order_for_queries, sampled_tests
from mpt.reduce import reduce_partition

from test_point_location import _assert_tree_matches

SEED = 20261213


def _pipeline(reduced, tree, samples=20_000):
    red2, tree2 = order_for_queries(reduced, tree, QueryOrderSettings(samples=samples, seed=3))
    return red2, tree2, select_cell_rows(red2, tree2)


def _assert_same_laws(reduced, red2, tree3, unit):
    _assert_tree_matches(tree3, reduced, unit, red2)


@pytest.fixture(scope="module")
def attitude(hard_attitude):
    p, part = hard_attitude
    red = reduce_partition(part, slice(0, 3))
    return part, red, build_region_tree(red)


def test_order_and_masks_keep_every_law_and_cut_the_tests(attitude, probe_points):
    part, red, tree = attitude
    red2, tree2, tree3 = _pipeline(red, tree)
    rng = np.random.default_rng(SEED)
    unit = rng.uniform(-1.0, 1.0, (6000, red.n_theta))
    probes = np.clip(part.normalization.to_unit(probe_points(part, rng, max_points=6000)), -1.0, 1.0)
    for pts in (unit, probes):
        _assert_same_laws(red, red2, tree2, pts)
        _assert_same_laws(red, red2, tree3, pts)
    # same regions, hyperplanes and laws; each region keeps its own rows (permuted)
    assert np.array_equal(red2.region_law, red.region_law) and red2.hyperplanes is red.hyperplanes
    ro = red.region_offsets
    for r in range(0, red.n_regions, 97):
        assert sorted(red2.region_rows[ro[r] : ro[r + 1]]) == sorted(red.region_rows[ro[r] : ro[r + 1]])
    plain, ordered, masked = (sampled_tests(r, t, 20_000, seed=9) for r, t in ((red, tree), (red2, tree2), (red2, tree3)))
    assert masked < ordered < plain  # measured on other samples than the ones that chose the order
    assert tree3.worst_case_tests <= tree.worst_case_tests
    assert tree3.stats["cell_rows"]["rows_tested"] < tree3.stats["cell_rows"]["rows_before"]


def test_masks_on_random_mpqps(make_random_mpqp):
    for seed in range(3):
        rng = np.random.default_rng(SEED + seed)
        p = make_random_mpqp(rng, n_z=4, m=16, n_theta=3)
        red = reduce_partition(mpt.solve_mpqp(p), slice(0, 2))
        tree = build_region_tree(red, mpt.kdtree.RegionTreeSettings(leaf_size=2))
        red2, _, tree3 = _pipeline(red, tree, samples=5_000)
        _assert_same_laws(red, red2, tree3, rng.uniform(-1.0, 1.0, (5000, red.n_theta)))


def test_a_masked_row_holds_on_its_whole_cell(attitude):
    """Every row a mask leaves out holds at every sampled point of the leaf's cell (the certificate is sound)."""
    _, red, tree = attitude
    red2, _, tree3 = _pipeline(red, tree)
    rng = np.random.default_rng(SEED + 7)
    unit = rng.uniform(-1.0, 1.0, (40_000, red.n_theta))
    leaf = tree3.leaf_of(unit)
    checked = 0
    for k in np.unique(leaf[tree3.node_hp[leaf] == LIST_LEAF])[:60]:
        pts = unit[leaf == k]
        g = int(tree3.node_next[k])
        for e in range(int(tree3.list_offsets[g]), int(tree3.list_offsets[g + 1])):
            rows = red2.region_halfspaces(int(tree3.list_regions[e]))
            skipped = ~masked_rows(tree3.list_masks[e : e + 1], rows.shape[0])[0]
            if skipped.any():
                v = pts @ rows[skipped, :-1].T - rows[skipped, -1]
                assert v.max() <= 1e-12
                checked += int(skipped.sum())
    assert checked > 0


def test_cell_upper_bounds_are_upper_bounds():
    rng = np.random.default_rng(SEED)
    P = rng.standard_normal((5, 4))
    c = rng.uniform(0.1, 1.0, 5)
    A = np.vstack([P[0] * 2.0 + 1e-3 * rng.standard_normal(4), rng.standard_normal((20, 4))])
    bound = cell_upper_bounds(A, P, c)
    pts = rng.uniform(-1.0, 1.0, (200_000, 4))
    inside = pts[np.all(pts @ P.T <= c, axis=1)]
    assert inside.shape[0] > 100
    assert np.all((inside @ A.T).max(axis=0) <= bound + 1e-12)
    assert bound[0] <= 2.0 * c[0] + 0.01  # a row along a split direction is bounded by that split
    assert np.array_equal(cell_upper_bounds(A, P[:0], c[:0]), np.abs(A).sum(axis=1))


def test_leaf_paths_describe_the_cells(attitude):
    _, _, tree = attitude
    paths = leaf_paths(tree)
    rng = np.random.default_rng(SEED + 1)
    unit = rng.uniform(-1.0, 1.0, (3000, tree.hyperplanes.shape[1] - 1))
    leaf = tree.leaf_of(unit)
    for i in range(0, unit.shape[0], 7):
        P, c = paths[int(leaf[i])]
        assert np.all(P @ unit[i] <= c + 1e-12)


def test_bad_arguments_are_named(attitude):
    _, red, tree = attitude
    with pytest.raises(TypeError, match="reduced"):
        order_for_queries(tree, tree)
    with pytest.raises(TypeError, match="tree"):
        select_cell_rows(red, red)
    with pytest.raises(ValueError, match="samples"):
        QueryOrderSettings(samples=-1)
    with pytest.raises(ValueError, match="tolerance"):
        QueryOrderSettings(tolerance=1.0)
    masked = select_cell_rows(red, tree)
    with pytest.raises(ValueError, match="list masks"):
        order_for_queries(red, masked)
    same_red, same_tree = order_for_queries(red, tree, QueryOrderSettings(samples=0))
    assert same_red is red and same_tree is tree
