"""The checker and its oracles: check_partition must see what it is meant to see
(holes, overlaps, spurious points, wrong laws), and the online oracles must be right."""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt.examples import double_integrator


@pytest.fixture(scope="module")
def di5(double_integrators):
    return double_integrators[5]


def test_report_of_a_correct_partition(di5, rng):
    problem, partition = di5
    report = mpt.check_partition(problem, partition, 3000, rng)
    assert report.passed()
    assert report.n_samples == 3000 and 0 < report.n_feasible < 3000
    assert report.oracle == "daqp"
    assert report.errors.shape == (3000,)
    d = report.as_dict()
    assert d["holes"] == 0 and set(d) >= {"max_error", "max_kkt", "worst_theta", "oracle_failures"}


def test_same_seed_same_report(di5):
    problem, partition = di5
    a = mpt.check_partition(problem, partition, 500, np.random.default_rng(3))
    b = mpt.check_partition(problem, partition, 500, np.random.default_rng(3))
    assert a.as_dict() == b.as_dict()


def test_detects_a_missing_region(di5, sub_partition, rng):
    problem, partition = di5
    r0 = partition.locate(np.zeros(2))  # the unconstrained region: a large one
    keep = [r for r in range(len(partition)) if r != r0]
    report = mpt.check_partition(problem, sub_partition(partition, keep), 3000, rng)
    assert report.holes > 0 and not report.passed()


def test_detects_an_overlap(di5, sub_partition, rng):
    problem, partition = di5
    r0 = partition.locate(np.zeros(2))
    report = mpt.check_partition(problem, sub_partition(partition, [r0, *range(len(partition))]), 3000, rng)
    assert report.overlaps > 0 and not report.passed()


def test_detects_a_wrong_law(di5, sub_partition, rng):
    import dataclasses

    problem, partition = di5
    r0 = partition.locate(np.zeros(2))
    laws = np.array(partition.laws_unit)
    laws[r0, 0, -1] += 1e-5
    bad = dataclasses.replace(partition, laws_unit=laws)
    report = mpt.check_partition(problem, bad, 3000, rng)
    assert report.max_error == pytest.approx(1e-5, rel=1e-3)
    assert report.max_kkt > 1e-7
    assert report.worst_kkt_region == r0
    assert not report.passed()


def test_detects_spurious_points(rng):
    """A partition of a looser problem checked against a tighter one claims infeasible points."""
    loose, tight = double_integrator(3, x_bound=10.0), double_integrator(3, x_bound=8.0)
    report = mpt.check_partition(tight, mpt.solve_mpqp(loose), 3000, rng)
    assert report.spurious > 0 and not report.passed()


def test_extra_points_are_clipped_and_counted(di5, rng):
    problem, partition = di5
    extra = np.array([[0.0, 0.0], [100.0, -100.0], [1.0, 2.0]])
    report = mpt.check_partition(problem, partition, 0, rng, extra_points=extra)
    assert report.n_samples == 3
    assert report.holes == 0 and report.spurious == 0


def test_kkt_residuals_shape(di5):
    problem, partition = di5
    res, worst = mpt.kkt_residuals(problem, partition)
    assert res.shape == (len(partition),) and 0 <= worst < len(partition)
    assert res.max() <= 1e-9


@pytest.mark.filterwarnings("ignore:The default value of raise_error")
def test_the_three_oracles_agree(rng):
    problem = double_integrator(3)
    oracles = [mpt.QPOracle(problem, m) for m in mpt.ORACLES]
    for theta in rng.uniform(problem.theta_lo, problem.theta_hi, size=(200, 2)):
        sols = [o.solve(theta) for o in oracles]
        assert len({s.solved for s in sols}) == 1
        if sols[0].solved:
            for s in sols[1:]:
                np.testing.assert_allclose(s.z, sols[0].z, atol=1e-5)
            assert sols[0].active_set(1e-9) == sols[1].active_set(1e-6)


# ---------------------------------------------------------------------------
# oracle defects found while writing these tests (minimal reproducers)
# ---------------------------------------------------------------------------
def test_clarabel_insufficient_progress_is_not_infeasibility():
    problem = double_integrator(10)
    theta = np.array([-3.805718737150552, 0.4640993806916178])
    assert mpt.QPOracle(problem, "daqp").solve(theta).solved
    report = mpt.check_partition(problem, mpt.solve_mpqp(problem), 0, np.random.default_rng(0),
                                 oracle="clarabel", extra_points=theta[None])  # fmt: skip
    assert report.spurious == 0, report.as_dict()


def _roll_axis():
    bp = pytest.importorskip("uqh_empc.benchmark_problems")
    return bp.hard_attitude_axis("roll")


def test_daqp_oracle_on_badly_scaled_rows_feasibility():
    problem = _roll_axis()
    theta = np.array([1.5707878118714842, 0.0033544276724560528, 0.000960681796609447])
    clarabel = mpt.QPOracle(problem, "clarabel").solve(theta)
    assert clarabel.solved and problem.constraint_slack(clarabel.z, theta).min() >= -1e-12
    assert mpt.QPOracle(problem, "daqp").solve(theta).solved


def test_daqp_oracle_on_badly_scaled_rows_solution():
    problem = _roll_axis()
    theta = np.array([1.5706975324546824, 0.03221519988860436, -9.817990181999999])
    sol = mpt.QPOracle(problem, "daqp").solve(theta)
    assert sol.solved
    assert problem.constraint_slack(sol.z, theta).min() >= -1e-9


def test_a_second_solver_answers_where_the_oracle_gives_no_verdict(di5, monkeypatch):
    from mpt import oracle as oracle_module

    problem, partition = di5
    setup = oracle_module.QPOracle._setup_daqp

    def flaky_daqp(self):
        solve = setup(self)
        calls = {"n": 0}

        def every_third_fails(theta):
            calls["n"] += 1
            if calls["n"] % 3 == 0:  # no verdict: neither solved nor infeasible
                return oracle_module.QPSolution(np.full(problem.n_z, np.nan), np.full(problem.n_constraints, np.nan), False)
            return solve(theta)

        return every_third_fails

    monkeypatch.setattr(oracle_module.QPOracle, "_setup_daqp", flaky_daqp)
    refereed = mpt.check_partition(problem, partition, 600, np.random.default_rng(4))
    assert refereed.refereed == 200 and refereed.oracle_failures == 0 and refereed.passed()
    alone = mpt.check_partition(problem, partition, 600, np.random.default_rng(4), referee=None)
    assert alone.refereed == 0 and alone.oracle_failures == 200
    with pytest.raises(ValueError, match="referee"):
        mpt.check_partition(problem, partition, 10, np.random.default_rng(4), referee="gurobi")
