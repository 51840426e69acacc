"""mpt.table_contract: the scalar reference evaluators, their operation counts and the static bound.

The scalar evaluators (the contract, operation for operation) agree with the numpy runtime on
the stored tables of the small symmetric set; an instrumented evaluation never counts more
operations than the bound of its leaf, on samples and at the tree's extremes (the deepest leaf,
the longest list, the leaf of the largest bound); the laws bound is attained exactly by a query
that takes both passes over every row; the C header's limits are the contract's constants.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mpt import table_contract as contract
from uqh_empc.runtime import load_tables

SEED = 5
SAMPLES = 60
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def stored(symmetric_set):
    """Every stored table of the symmetric set, in both representations: [(laws table, active-set table)]."""
    laws, active = load_tables(symmetric_set, "laws"), load_tables(symmetric_set, "active-set")
    keys = [k for k in laws.controllers if not hasattr(laws.controller(*k), "representative")]
    return [(laws.controller(*k), active.controller(*k)) for k in keys]


def _points(table, rng, count):
    """Uniform points of the unit box mapped into the table's fundamental domain."""
    return table.domain.into(rng.uniform(-1.0, 1.0, (count, table.n_theta)))[0]


def _leaf_points(table, leaves, rng):
    """A point of each leaf's cell: rejection from the tree walk of many uniform points."""
    t = _points(table, rng, 200_000)
    reached = table.walk_leaves(t)
    return {int(k): t[np.flatnonzero(reached == k)[0]] for k in leaves if np.any(reached == k)}


def test_scalar_evaluators_agree_with_the_runtime(stored):
    rng = np.random.default_rng(SEED)
    for laws, active in stored:
        t = _points(laws, rng, SAMPLES)
        du_laws, _, law_index = laws.evaluate_unit(t)
        du_as, status, sets = active.evaluate_unit(t)
        for i in range(SAMPLES):
            region, _, du = contract.evaluate_laws(laws.arrays, t[i], laws.list_tolerance)
            assert np.array_equal(du, du_laws[i]), (laws.mode, i)  # the same sums in the same order
            st, s, du = contract.evaluate_active_set(active.arrays, t[i], active.tolerance)
            assert st == contract.OK and status[i] == 0
            assert s * active.domain.order == sets[i] - (sets[i] % active.domain.order)
            assert np.max(np.abs(du - du_as[i])) <= 1e-9 * (1 + np.max(np.abs(du)))
            assert np.max(np.abs(du - du_laws[i])) <= 1e-9 * (1 + np.max(np.abs(du)))


@pytest.mark.parametrize("representation", contract.REPRESENTATIONS)
def test_counts_never_exceed_the_bound_of_their_leaf(stored, representation):
    rng = np.random.default_rng(SEED + 1)
    for laws, active in stored:
        table = laws if representation == "laws" else active
        a = table.arrays
        bounds = contract.leaf_bounds(a, representation, table.domain.order, len(table.domain.keys))
        assert int(bounds.max()) == contract.worst_case_flops(a, representation, table.domain.order, len(table.domain.keys))
        depth = contract.leaf_depths(a["node_hp"], a["node_next"])
        lists = np.flatnonzero(a["node_hp"] == contract.LIST_LEAF)
        lengths = np.diff(a["list_offsets"])[a["node_next"][lists]] if lists.size else np.zeros(0)
        extremes = {int(np.argmax(np.where(a["node_hp"] < 0, depth, -1))), int(np.argmax(bounds))}
        if lists.size:
            extremes.add(int(lists[np.argmax(lengths)]))
        points = list(_points(table, rng, SAMPLES)) + list(_leaf_points(table, extremes, rng).values())
        assert len(points) > SAMPLES  # at least one extreme leaf was reached
        fixed = 4 * table.n_theta + 2 * len(table.domain.keys) * (table.domain.order - 1)
        for t in points:
            counter = contract.OpCount()
            if representation == "laws":
                contract.evaluate_laws(a, t, table.list_tolerance, counter)
            else:
                contract.evaluate_active_set(a, t, table.tolerance, counter)
            leaf = contract.walk_leaf(a["tree_hp"], a["node_hp"], a["node_next"], int(a["tree_depth"][0]), t)
            # the bound adds the normalisation and the domain map, which the stored evaluators leave out
            assert 0 < counter.n + fixed <= bounds[leaf], (table.mode, leaf)
            assert counter.n >= 2 * table.n_theta * int(depth[leaf])  # every split on the path was paid


def _gap_table(n: int = 2) -> dict:
    """A laws table of one list leaf with two regions and a gap between them at t = 0: each region's
    first row holds there and its second is violated, so a query at 0 takes pass 1 over every row
    and pass 2 over every row again: the bound, attained."""
    hp = np.zeros((3, n + 1))
    hp[0, 0], hp[0, -1] = 1.0, 1.0  # t0 <= 1
    hp[1, 1], hp[1, -1] = 1.0, -0.5  # t1 <= -0.5
    hp[2, 1], hp[2, -1] = 1.0, 0.5  # t1 <= 0.5 (used reversed: t1 >= 0.5)
    return {
        "tree_hp": np.zeros((0, n + 1)), "node_hp": np.array([contract.LIST_LEAF]), "node_next": np.array([0]),
        "tree_depth": np.array([0]), "list_offsets": np.array([0, 2]), "list_regions": np.array([0, 1]),
        "list_masks": np.array([3, 3], dtype=np.uint32), "hyperplanes": hp, "region_offsets": np.array([0, 2, 4]),
        "region_rows": np.array([1, 2, 1, -3]), "region_law": np.array([[0], [1]]),
        "laws": np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), "law_offsets": np.array([0, 2]),
    }  # fmt: skip


def test_the_laws_bound_is_attained_by_a_query_in_a_gap():
    a = _gap_table()
    counter = contract.OpCount()
    region, _, _ = contract.evaluate_laws(a, np.zeros(2), contract.LIST_TOLERANCE, counter)
    assert region == 0  # both violated by 0.5: the first of the tie
    assert counter.n + 4 * 2 == contract.worst_case_flops(a, "laws")


def test_the_c_header_holds_the_contract_limits():
    header = (ROOT / "runtime" / "uqh_empc.h").read_text()

    def macro(name: str) -> int:
        found = re.search(rf"#define UQH_EMPC_{name} \(?(-?\d+)\)?", header)
        assert found, name
        return int(found.group(1))

    assert macro("MAX_THETA") == contract.MAX_THETA and macro("MAX_OUTPUTS") == contract.MAX_OUTPUTS
    assert macro("MAX_ELEMENTS") == contract.MAX_ELEMENTS and macro("MAX_ROWS") == contract.MAX_ROWS
    assert macro("MAX_ACTIVE") == contract.MAX_ACTIVE
    assert macro("LEAF") == contract.LEAF and macro("LIST_LEAF") == contract.LIST_LEAF
    assert [macro("REP_LAWS"), macro("REP_ACTIVE_SET")] == [contract.REPRESENTATIONS.index(r) for r in ("laws", "active-set")]
    assert macro("STATUS_OK") == contract.OK and macro("STATUS_UNCERTIFIED") == contract.UNCERTIFIED
