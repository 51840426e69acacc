"""Partition queries: locate / evaluate (single and batch), outside points, region() in
original coordinates, the tie rule on shared facets, read-only storage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import mpt


@pytest.fixture(scope="module", params=["double-integrator", "off-centre-box"])
def case(request, double_integrators, make_random_mpqp):
    if request.param == "double-integrator":
        return double_integrators[5]
    p = make_random_mpqp(np.random.default_rng(77), 3, 16, 3, general_box=True, feasible="part", part_scale=1.5)
    return p, mpt.solve_mpqp(p)


def _unit_contains(partition, X_unit, tol):
    """(P, N) boolean: region r holds unit point p within ``tol`` (brute force from the stored rows)."""
    out = np.zeros((len(X_unit), len(partition)), dtype=bool)
    for r in range(len(partition)):
        lo, hi = partition.row_offsets[r], partition.row_offsets[r + 1]
        out[:, r] = np.all(X_unit @ partition.A_unit[lo:hi].T <= partition.b_unit[lo:hi] + tol, axis=1)
    return out


def test_single_and_batch_shapes(case, rng):
    problem, partition = case
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(7, problem.n_theta))
    idx = partition.locate(theta)
    z = partition.evaluate(theta)
    assert isinstance(idx, np.ndarray) and idx.shape == (7,) and np.issubdtype(idx.dtype, np.integer)
    assert z.shape == (7, problem.n_z)
    for i in range(7):
        one = partition.locate(theta[i])
        assert isinstance(one, int) and one == idx[i]
        zi = partition.evaluate(theta[i])
        assert zi.shape == (problem.n_z,)
        np.testing.assert_array_equal(zi, z[i])
    # list input, a batch of one, an empty batch
    assert partition.locate(theta[0].tolist()) == idx[0]
    np.testing.assert_array_equal(partition.locate(theta[:1]), idx[:1])
    assert partition.locate(np.zeros((0, problem.n_theta))).shape == (0,)
    assert partition.evaluate(np.zeros((0, problem.n_theta))).shape == (0, problem.n_z)


@pytest.mark.parametrize("shape", [(1,), (4,), (3, 1), (3, 4), (2, 2, 2), ()])
def test_wrong_theta_shape_is_rejected(case, shape):
    problem, partition = case
    bad = np.zeros(shape)
    if bad.shape in {(problem.n_theta,), (3, problem.n_theta)}:
        pytest.skip("a valid shape for this problem")
    for query in (partition.locate, partition.evaluate, partition.in_box):
        with pytest.raises(ValueError, match=r"^theta must have shape"):
            query(bad)


def test_outside_points_give_minus_one_and_nan(case):
    problem, partition = case
    n = problem.n_theta
    centre = 0.5 * (problem.theta_lo + problem.theta_hi)
    half = 0.5 * (problem.theta_hi - problem.theta_lo)
    bad = []
    for j in range(n):
        for value in (np.nan, np.inf, -np.inf, problem.theta_hi[j] + 1e-6 * (1 + half[j]),
                      problem.theta_lo[j] - 1e-6 * (1 + half[j]), problem.theta_hi[j] + 10 * half[j]):  # fmt: skip
            t = centre.copy()
            t[j] = value
            bad.append(t)
    bad = np.array(bad)
    assert np.all(partition.locate(bad) == -1)
    assert np.all(np.isnan(partition.evaluate(bad)))
    assert not np.any(partition.in_box(bad))
    for t in bad:
        assert partition.locate(t) == -1
        assert np.isnan(partition.evaluate(t)).all()
    first, inner = partition.locate_all(bad)
    assert np.all(first == -1) and np.all(inner == 0)


def test_box_boundary_and_box_tolerance(double_integrators):
    problem, partition = double_integrators[4]
    t = np.array([problem.theta_hi[0], -3.0])  # a feasible point on the face x1 = 10
    assert partition.in_box(t)
    r = partition.locate(t)
    assert r >= 0
    assert r == partition.locate(t * (1 + 1e-13))  # within tolerances.box of the face
    nudged = np.array([problem.theta_hi[0] * (1 + 1e-7), -3.0])
    assert partition.locate(nudged) == -1


def test_evaluate_in(case, rng):
    problem, partition = case
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(50, problem.n_theta))
    idx = partition.locate(theta)
    np.testing.assert_array_equal(partition.evaluate_in(idx, theta), partition.evaluate(theta))
    forced = np.where(np.arange(50) % 3 == 0, -1, 0)
    z = partition.evaluate_in(forced, theta)
    assert np.isnan(z[forced < 0]).all() and not np.isnan(z[forced >= 0]).any()


def test_region_in_original_coordinates(case, rng, tol):
    problem, partition = case
    assert len(partition.regions) == len(partition) > 3
    X = rng.uniform(problem.theta_lo, problem.theta_hi, size=(500, problem.n_theta))
    X_unit = partition.normalization.to_unit(X)
    brute = _unit_contains(partition, X_unit, 0.0)
    for r, region in enumerate(partition.regions):
        assert region.index == r
        assert region.active_set == partition.active_set(r)
        assert region.radius == partition.radii[r] > 0
        q = partition.row_offsets[r + 1] - partition.row_offsets[r]
        assert region.A.shape == (q, problem.n_theta) and region.b.shape == (q,)
        assert region.facet_ids.shape == (q,)
        assert region.K.shape == (problem.n_z, problem.n_theta) and region.k.shape == (problem.n_z,)
        k = len(region.active_set)
        assert region.L.shape == (k, problem.n_theta) and region.l.shape == (k,)
        # the centre: inside the box, inside the region, located there, law equals evaluate
        c = region.centre
        assert np.all(c >= problem.theta_lo) and np.all(c <= problem.theta_hi)
        assert region.contains(c)
        np.testing.assert_allclose(partition.normalization.to_unit(c), partition.centres_unit[r], atol=1e-12)
        assert partition.locate(c) == r
        np.testing.assert_allclose(region.evaluate(c), partition.evaluate(c), atol=1e-12, rtol=1e-12)
        assert np.all(region.multipliers(c) >= -tol.kkt)
        assert np.all(problem.constraint_slack(region.evaluate(c), c) >= -1e-9)
        # the original-coordinate half-spaces select the same points as the normalised ones
        orig = np.all(X @ region.A.T <= region.b + 1e-12 * (1 + np.abs(region.b)), axis=1)
        margin = np.min(np.abs(X_unit @ partition.A_unit[partition.row_offsets[r]:partition.row_offsets[r + 1]].T
                               - partition.b_unit[partition.row_offsets[r]:partition.row_offsets[r + 1]]), axis=1)  # fmt: skip
        clear = margin > 1e-9
        np.testing.assert_array_equal(orig[clear], brute[clear, r])
        # facet ids: constraints (< m) or box faces (m + j upper, m + n + j lower)
        m, n = problem.n_constraints, partition.normalization.n_free
        assert np.all((region.facet_ids >= 0) & (region.facet_ids < m + 2 * n))


def test_region_law_matches_normalised_law(case, rng):
    problem, partition = case
    X = rng.uniform(problem.theta_lo, problem.theta_hi, size=(20, problem.n_theta))
    Xu = partition.normalization.to_unit(X)
    for r in range(0, len(partition), max(1, len(partition) // 25)):
        region = partition.region(r)
        law = partition.laws_unit[r]
        np.testing.assert_allclose(X @ region.K.T + region.k, Xu @ law[:, :-1].T + law[:, -1], atol=1e-9, rtol=1e-9)
        lo, hi = partition.active_offsets[r], partition.active_offsets[r + 1]
        lam = partition.lambdas_unit[lo:hi]
        np.testing.assert_allclose(X @ region.L.T + region.l, Xu @ lam[:, :-1].T + lam[:, -1], atol=1e-8, rtol=1e-9)


def test_region_index_errors_and_sequence_view(case):
    _, partition = case
    n = len(partition)
    for bad in (-1, n, n + 5):
        with pytest.raises(IndexError):
            partition.region(bad)
    view = partition.regions
    assert view[-1].index == n - 1
    assert [r.index for r in view[1:4]] == [1, 2, 3]
    assert sum(1 for _ in view) == n
    with pytest.raises(IndexError):
        view[n]


def test_ties_on_shared_facets_go_to_the_lowest_index(case):
    """A point on a shared facet (within tolerances.facet) is located in the lowest-indexed region holding it."""
    problem, partition = case
    A, b = np.asarray(partition.A_unit), np.asarray(partition.b_unit)
    owner = np.repeat(np.arange(len(partition)), np.diff(partition.row_offsets))
    c = partition.centres_unit[owner]
    feet = c + (b - np.einsum("ij,ij->i", A, c))[:, None] * A  # exactly on a facet hyperplane
    feet = feet[np.all(np.abs(feet) <= 1.0, axis=1)]
    holders = _unit_contains(partition, feet, partition.tolerances.facet)
    theta = partition.normalization.from_unit(feet)
    idx = partition.locate(theta)
    expected = np.where(holders.any(axis=1), np.argmax(holders, axis=1), -1)
    # points within 1e-12 of some other facet are ambiguous at round-off: leave them out
    loose = _unit_contains(partition, feet, partition.tolerances.facet * (1 + 1e-3))
    tight = _unit_contains(partition, feet, partition.tolerances.facet * (1 - 1e-3))
    clear = np.all(loose == tight, axis=1)
    np.testing.assert_array_equal(idx[clear], expected[clear])
    ties = holders.sum(axis=1) >= 2
    assert ties[clear].sum() > len(partition) // 2  # the test does meet shared facets
    assert np.all(expected[ties] < np.array([np.flatnonzero(h)[-1] for h in holders[ties]]))
    # on a facet nobody holds the point with a margin (the overlap count of check_partition)
    _, inner = partition.locate_all(theta[clear & ties])
    assert np.all(inner == 0)
    # ... while a negative margin (a loose test) counts every holder
    _, loose_count = partition.locate_all(theta[clear & ties], inner_tol=-2 * partition.tolerances.facet)
    assert np.all(loose_count >= 2)


def test_locate_all_inner_count_at_centres(case):
    _, partition = case
    centres = partition.normalization.from_unit(partition.centres_unit)
    first, inner = partition.locate_all(centres)
    np.testing.assert_array_equal(first, np.arange(len(partition)))
    assert np.all(inner == 1)


def test_storage_is_read_only_and_frozen(case):
    _, partition = case
    for name in ("A_unit", "b_unit", "laws_unit", "lambdas_unit", "centres_unit", "radii", "row_offsets",
                 "active_offsets", "active_indices", "facet_ids"):  # fmt: skip
        arr = getattr(partition, name)
        assert not arr.flags.writeable, name
    region = partition.region(0)
    for name in ("A", "b", "K", "k", "L", "l", "centre", "facet_ids"):
        assert not getattr(region, name).flags.writeable, name
    with pytest.raises(dataclasses.FrozenInstanceError):
        partition.status = mpt.SolveStatus.SOLVED  # type: ignore[misc]


def test_partition_rejects_inconsistent_arrays(case):
    _, partition = case
    with pytest.raises(ValueError, match=r"Partition\.radii|Partition\.\w+ has an inconsistent shape"):
        dataclasses.replace(partition, radii=np.zeros(len(partition) + 1))
    with pytest.raises(ValueError, match=r"Partition\.laws_unit"):
        dataclasses.replace(partition, laws_unit=np.zeros((len(partition), partition.problem.n_z + 1, 2)))
