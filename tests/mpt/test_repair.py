"""The coverage repair skips facets that bound the feasible parameter set only with a Farkas certificate.

The certificate (``mpt.explore._Exploration._infeasible_beyond``) replaces an online QP solve per
facet on problems whose feasible set ends inside the box (on the CDC problem 6, 31,703 of its 31,708
probes were such facets). Here every certified facet is checked against the online QP beyond it, and
the partitions against the oracle (no holes).
"""

from __future__ import annotations

import numpy as np

import mpt
from mpt import SolveStatus
from mpt import explore as explore_module
from mpt.oracle import QPOracle


def _bounded_feasible_set() -> mpt.MPQP:
    """-theta_1 <= z_1 <= theta_1 (feasible iff theta_1 >= 0), |z_2| <= 1, pulled towards 2 theta + e_1."""
    G = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]])
    S = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.5]])
    w = np.array([0.0, 0.0, 1.0, 1.0, 1.2])
    return mpt.MPQP(
        H=np.eye(2), f=np.array([-1.0, 0.0]), F=-2.0 * np.eye(2), G=G, w=w, S=S,
        theta_lo=-np.ones(2), theta_hi=np.ones(2),
    )  # fmt: skip


def _record_certificates(monkeypatch) -> list[tuple[np.ndarray, mpt.MPQP]]:
    """Wrap the certificate: for every facet it certifies, keep the online QP's verdict beyond it."""
    seen: list = []
    original = explore_module._Exploration._infeasible_beyond

    def recording(self, r, i):
        certified = original(self, r, i)
        if certified:
            j = int(np.flatnonzero(self.store.row_ids(r) == i)[0])
            point = self._probe_point(r, j)
            if point is not None and np.all(np.abs(point) <= 1.0):
                seen.append(self.norm.from_unit(point))
        return certified

    monkeypatch.setattr(explore_module._Exploration, "_infeasible_beyond", recording)
    return seen


def _assert_infeasible_beyond(problem: mpt.MPQP, points: list[np.ndarray]) -> None:
    oracle = QPOracle(problem, "daqp")
    for theta in points:
        sol = oracle.solve(theta)
        assert sol.infeasible and not sol.solved, f"certified infeasible, but the QP at {theta} is not"


def test_certified_boundary_facets_are_infeasible_beyond(monkeypatch, assert_solved, rng):
    problem = _bounded_feasible_set()
    points = _record_certificates(monkeypatch)
    partition = mpt.solve_mpqp(problem)
    assert partition.status == SolveStatus.SOLVED
    stats = partition.stats
    assert stats.boundary_facets >= 1 and len(points) >= 1
    assert stats.repair_probes == 0  # every facet on theta_1 = 0 is certified, none probed by a QP
    _assert_infeasible_beyond(problem, points)
    assert_solved(problem, partition, 4000, rng)


def test_certificate_needs_nonpositive_coefficients():
    # rows 0 and 1 are parallel (alpha = +1: beyond the facet of row 1 the QP is feasible, row 1 is
    # active instead), row 2 anti-parallel to row 0 (alpha = -1: infeasible beyond), row 3 independent
    G = np.array([[1.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    problem = mpt.MPQP(
        H=np.eye(2), f=np.zeros(2), F=np.zeros((2, 1)), G=G, w=np.ones(4), S=np.zeros((4, 1)),
        theta_lo=-np.ones(1), theta_hi=np.ones(1),
    )  # fmt: skip
    norm = mpt.Normalization.from_box(problem.theta_lo, problem.theta_hi)
    walk = explore_module._Exploration(problem, norm, mpt.SolverSettings(), None)
    walk.store.active_set = [(0,), (0, 3), ()].__getitem__
    assert walk._infeasible_beyond(0, 2) and walk._infeasible_beyond(1, 2)
    assert not walk._infeasible_beyond(0, 1)  # same direction: not a certificate
    assert not walk._infeasible_beyond(0, 3)  # not in the span of the active rows
    assert not walk._infeasible_beyond(0, 0)  # an active row's facet is a multiplier facet
    assert not walk._infeasible_beyond(2, 1)  # no active rows


def test_certificates_on_a_cdc_problem(monkeypatch, cdc_problems):
    problem = cdc_problems[6]
    points = _record_certificates(monkeypatch)
    partition = mpt.solve_mpqp(problem)
    assert partition.status == SolveStatus.SOLVED
    # measured: 31,7xx facets certified, about a hundred left to the online QP (31,802 probes before)
    assert partition.stats.boundary_facets > 30_000 and partition.stats.repair_probes < 1_000
    picks = np.random.default_rng(6).choice(len(points), size=min(300, len(points)), replace=False)
    _assert_infeasible_beyond(problem, [points[k] for k in picks])


def test_hyperplane_keys_are_odd():
    rows = np.random.default_rng(0).normal(size=(50, 5))
    rows /= np.linalg.norm(rows[:, :-1], axis=1, keepdims=True)
    keys = explore_module._hyperplane_keys(rows[:, :-1], rows[:, -1])
    assert np.array_equal(explore_module._hyperplane_keys(-rows[:, :-1], -rows[:, -1]), -keys)
    assert np.unique(keys).size == 50


def test_hyperplane_index_owner_lookup_matches_sets():
    rng = np.random.default_rng(3)
    counts = rng.integers(1, 6, size=400)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    keys = rng.integers(-5, 6, size=int(offsets[-1])).astype(np.int64)  # few keys: long runs
    index = explore_module._HyperplaneIndex(keys, offsets)
    owner_of_row = np.repeat(np.arange(400), counts)
    for key in range(-5, 6):
        lo, hi = index.spans(np.array([key]))
        owners = set(owner_of_row[keys == key].tolist())
        assert set(index.owners(int(lo[0]), int(hi[0]))) == owners
        for _ in range(20):
            regions = set(rng.integers(0, 400, size=int(rng.integers(0, 4))).tolist())
            assert index.owns_any(int(lo[0]), int(hi[0]), regions) == bool(regions & owners)
