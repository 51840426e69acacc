"""The solver's region store: growable flat arrays that hand the partition its arrays without copies."""

from __future__ import annotations

import numpy as np

from mpt.store import GrowableArray, RegionStore


def test_growable_array_appends_and_trims():
    rng = np.random.default_rng(1)
    g = GrowableArray((3,), np.float64, capacity=2)
    items = rng.normal(size=(1000, 3))
    g.append(items[0])
    g.extend(items[1:700])
    for row in items[700:]:
        g.append(row)
    assert len(g) == 1000 and np.array_equal(g.view, items)
    out = g.finish()
    assert out.shape == (1000, 3) and out.flags.c_contiguous and out.flags.owndata
    assert np.array_equal(out, items)
    assert len(g) == 0


def test_region_store_round_trip():
    rng = np.random.default_rng(2)
    n, n_z = 3, 2
    store = RegionStore(n, n_z)
    regions = []
    for r in range(300):
        q, k = int(rng.integers(n + 1, 9)), int(rng.integers(0, n_z + 1))
        active = tuple(sorted(rng.choice(10, size=k, replace=False).tolist()))
        data = dict(
            mask=sum(1 << i for i in active), active=active, centre=rng.normal(size=n), radius=float(rng.random()),
            rows=rng.normal(size=(q, n + 1)), row_ids=rng.integers(0, 16, size=q).astype(np.int32),
            lambdas=rng.normal(size=(k, n + 1)), lambda_centres=rng.normal(size=k), law=rng.normal(size=(n_z, n + 1)),
        )
        store.append(**data)
        regions.append(data)
    assert len(store) == 300
    for r in (0, 17, 299):
        A, b = store.halfspaces(r)
        assert np.array_equal(np.column_stack([A, b]), regions[r]["rows"])
        assert np.array_equal(store.row_ids(r), regions[r]["row_ids"])
        assert store.active_set(r) == regions[r]["active"]
        assert np.array_equal(store.centre(r), regions[r]["centre"])
        point = regions[r]["centre"]
        rows = regions[r]["rows"]
        assert store.contains(r, point, 0.0) == bool(np.all(rows[:, :-1] @ point <= rows[:, -1]))
    arrays = store.finish()
    assert arrays["A_unit"].shape == (sum(len(d["rows"]) for d in regions), n)
    assert np.array_equal(arrays["row_offsets"], np.concatenate([[0], np.cumsum([len(d["rows"]) for d in regions])]))
    assert np.array_equal(arrays["laws_unit"], np.array([d["law"] for d in regions]))
    assert np.array_equal(arrays["lambda_centres"], np.concatenate([d["lambda_centres"] for d in regions]))
    assert np.array_equal(arrays["active_indices"], np.array([i for d in regions for i in d["active"]]))
