"""Hand-made degenerate mpQPs: duplicated rows, primal degeneracy, zero multipliers,
lower-dimensional regions, parallel rows, empty / partial / lower-dimensional feasible
sets, a fixed parameter and a nearly singular Hessian.

Each gets the full invariants (>= 10^4 samples plus facet probes, KKT at the centres,
the independent re-check) and, where one exists, a second oracle: a closed form or an
equivalent non-degenerate problem.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt import MPQP, SolveStatus
from mpt.examples import double_integrator

N_SAMPLES = 10_000


def projection(G, w, S, lo, hi, target=None) -> MPQP:
    """``min 1/2 |z - T theta|^2  s.t.  G z <= w + S theta`` (``T = I`` by default)."""
    G = np.atleast_2d(np.asarray(G, dtype=float))
    n_z = G.shape[1]
    lo = np.asarray(lo, dtype=float)
    T = np.eye(n_z, lo.size) if target is None else np.asarray(target, dtype=float)
    return MPQP(H=np.eye(n_z), f=np.zeros(n_z), F=-T, G=G, w=w, S=S, theta_lo=lo, theta_hi=hi)


DUP_ROWS = np.array([0, 1, 3, 7, 8, 15])  # two input rows (both active together somewhere), state rows


def duplicated(scaled: bool) -> tuple[MPQP, MPQP]:
    """The N = 3 double integrator and a copy with rows repeated exactly (or as positive multiples)."""
    base = double_integrator(3)
    c = np.linspace(0.5, 4.0, DUP_ROWS.size) if scaled else np.ones(DUP_ROWS.size)
    dup = MPQP(H=base.H, f=base.f, F=base.F, G=np.vstack([base.G, c[:, None] * base.G[DUP_ROWS]]),
               w=np.r_[base.w, c * base.w[DUP_ROWS]], S=np.vstack([base.S, c[:, None] * base.S[DUP_ROWS]]),
               theta_lo=base.theta_lo, theta_hi=base.theta_hi)  # fmt: skip
    return base, dup


def overdetermined() -> MPQP:
    """Projection onto {z1 <= 1, z2 <= 1, z1 + z2 <= 2, 2 z1 + z2 <= 3, z >= -2}.

    For theta >= (1, 1) the optimum is the vertex z = (1, 1) where four rows are
    active with n_z = 2: LICQ fails on a full-dimensional set. z* = clip(theta, -2, 1).
    """
    G = [[1, 0], [0, 1], [1, 1], [2, 1], [-1, 0], [0, -1]]
    return projection(G, [1, 1, 2, 3, 2, 2], np.zeros((6, 2)), [-3, -3], [3, 3])


def overdetermined_parametric() -> MPQP:
    """The same degenerate vertex moving with theta_3: z1, z2 <= t3, z1 + z2 <= 2 t3, z1 + 2 z2 <= 3 t3."""
    G = [[1, 0], [0, 1], [1, 1], [1, 2], [-1, 0], [0, -1]]
    S = [[0, 0, 1], [0, 0, 1], [0, 0, 2], [0, 0, 3], [0, 0, 0], [0, 0, 0]]
    return projection(G, [0, 0, 0, 0, 2, 2], S, [-2, -2, 0.2], [2, 2, 1.0], target=np.eye(2, 3))


def weakly_active() -> MPQP:
    """z* unconstrained = theta lies on z1 <= theta1 for every theta: a zero multiplier on the whole box."""
    G = [[1, 0], [0, 1], [1, 1]]
    S = [[1, 0], [0, 0], [0, 0]]
    return projection(G, [0, 0.5, 1.0], S, [-1, -1], [1, 1])


def weakly_active_pair() -> MPQP:
    """Two rows weakly active everywhere (z1 <= t1, z2 <= t2), one strongly active row, one bound."""
    G = [[1, 0], [0, 1], [1, 1], [-1, 0]]
    S = [[1, 0], [0, 1], [0, 0], [0, 0]]
    return projection(G, [0, 0, 0.8, 0.5], S, [-1, -1], [1, 1])


def lower_dimensional() -> MPQP:
    """Scalar z pushed up against z <= t1 and z <= t2: {0, 1} is optimal only on the diagonal.

    z* = min(t1, t2); the active set {0, 1} has a lower-dimensional region (and fails LICQ).
    """
    return MPQP(H=[[1.0]], f=[-5.0], F=np.zeros((1, 2)), G=[[1.0], [1.0], [-1.0]], w=[0.0, 0.0, 3.0],
                S=[[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]], theta_lo=[-1, -1], theta_hi=[1, 1])  # fmt: skip


def lower_dimensional_vertex() -> MPQP:
    """Three rows through one parametric point in z (n_z = 2): the pairwise regions meet in lower-dim sets."""
    G = [[1, 0], [0, 1], [1, 1]]
    S = [[1, 0], [0, 1], [1, 1]]
    H = np.array([[2.0, 0.3], [0.3, 1.0]])
    return MPQP(H=H, f=[-4.0, -4.0], F=np.zeros((2, 2)), G=G, w=[0.0, 0.0, 0.0], S=S,
                theta_lo=[-1, -1], theta_hi=[1, 1])  # fmt: skip


def parallel_offsets() -> MPQP:
    """Parallel rows with offsets (some redundant on part of the box), an anti-parallel band, a far copy."""
    G = [[1, 0], [1, 0], [2, 0], [-1, 0], [0, 1], [0, 1], [0, -1], [1, 0], [-1, 0]]
    w = [1.0, 1.2, 2.4, 1.0, 0.5, 0.5, 1.0, 100.0, 0.9]
    S = [[0, 0], [0.5, 0], [0.2, 0.2], [0, 0], [0, 0.3], [0.3, 0], [0, 0], [0, 0], [-0.5, 0]]
    return projection(G, w, S, [-2, -2], [2, 2])


def partly_feasible() -> MPQP:
    """|z1| <= t1 + t2 / 2, z2 <= 1 - t2, z1 + z2 <= 1.5: feasible on a wedge of the box only."""
    G = [[1, 0], [-1, 0], [0, 1], [1, 1]]
    S = [[1, 0.5], [1, 0.5], [0, -1], [0, 0]]
    return projection(G, [0, 0, 1, 1.5], S, [-1, -1], [1, 1], target=2 * np.eye(2))


def parameter_rows() -> MPQP:
    """Rows with G_i = 0 restrict the parameters only: 0 <= 1 - t1 - t2 and 0 <= 1.5 + t1 - t2."""
    G = [[1, 0], [0, 1], [0, 0], [0, 0]]
    S = [[0, 0], [0, 0], [-1, -1], [1, -1]]
    return projection(G, [0.5, 0.5, 1.0, 1.5], S, [-1, -1], [1, 1])


def nearly_singular(min_eig: float, seed: int = 0) -> MPQP:
    """A random mpQP whose Hessian has smallest eigenvalue ``min_eig`` (bounded decision box)."""
    rng = np.random.default_rng(seed)
    n_z, n_th, m = 4, 3, 10
    Q, _ = np.linalg.qr(rng.standard_normal((n_z, n_z)))
    H = (Q * np.r_[min_eig, 1.0, 2.0, 3.0]) @ Q.T
    H = 0.5 * (H + H.T)
    G0 = rng.standard_normal((m, n_z))
    S0 = rng.standard_normal((m, n_th))
    G = np.vstack([G0, np.eye(n_z), -np.eye(n_z)])
    S = np.vstack([S0, np.zeros((2 * n_z, n_th))])
    w = np.r_[np.abs(S0).sum(1) + 0.1, np.full(2 * n_z, 2.0)]
    return MPQP(H=H, f=rng.standard_normal(n_z), F=rng.standard_normal((n_z, n_th)), G=G, w=w, S=S,
                theta_lo=-np.ones(n_th), theta_hi=np.ones(n_th))  # fmt: skip


FEASIBLE_CASES = {
    "duplicated-exact": lambda: duplicated(False)[1],
    "duplicated-scaled": lambda: duplicated(True)[1],
    "overdetermined": overdetermined,
    "overdetermined-parametric": overdetermined_parametric,
    "weakly-active": weakly_active,
    "weakly-active-pair": weakly_active_pair,
    "lower-dimensional": lower_dimensional,
    "lower-dimensional-vertex": lower_dimensional_vertex,
    "parallel-offsets": parallel_offsets,
    "partly-feasible": partly_feasible,
    "parameter-rows": parameter_rows,
    "nearly-singular-1e-6": lambda: nearly_singular(1e-6),
    "nearly-singular-2e-6": lambda: nearly_singular(2e-6, seed=3),
}


@pytest.fixture(scope="module")
def solved():
    """Every feasible case solved once with default settings."""
    out = {}
    for name, make in FEASIBLE_CASES.items():
        p = make()
        out[name] = (p, mpt.solve_mpqp(p))
    return out


@pytest.mark.parametrize("name", list(FEASIBLE_CASES))
def test_degenerate_invariants(name, solved, assert_solved, cross_check, probe_points, rng):
    problem, partition = solved[name]
    report = assert_solved(problem, partition, N_SAMPLES, rng, probes=3000, what=name)
    assert report.n_feasible > 0.1 * N_SAMPLES
    # lower-dimensional sets are never stored as regions
    assert np.all(partition.radii >= partition.tolerances.min_radius)
    theta = np.vstack([rng.uniform(problem.theta_lo, problem.theta_hi, size=(2000, problem.n_theta)),
                       probe_points(partition, rng, 2000)])  # fmt: skip
    cross_check(problem, partition, theta)


def _agree(a: mpt.Partition, b_eval, theta: np.ndarray, atol: float) -> None:
    za = a.evaluate(theta)
    zb = b_eval(theta)
    np.testing.assert_array_equal(np.isnan(za).any(axis=1), np.isnan(zb).any(axis=1))
    ok = ~np.isnan(za).any(axis=1)
    assert ok.any()
    np.testing.assert_allclose(za[ok], zb[ok], atol=atol, rtol=0)


@pytest.mark.parametrize("scaled", [False, True], ids=["exact", "scaled"])
def test_duplicated_rows_give_the_same_solution(scaled, solved, rng, tol):
    base, _ = duplicated(scaled)
    _, dup_partition = solved["duplicated-scaled" if scaled else "duplicated-exact"]
    base_partition = mpt.solve_mpqp(base)
    theta = rng.uniform(base.theta_lo, base.theta_hi, size=(N_SAMPLES, 2))
    _agree(dup_partition, base_partition.evaluate, theta, tol.law_equal)
    # a duplicate is never active together with its original (their dual rows are parallel)
    m = base.n_constraints
    for r in range(len(dup_partition)):
        act = set(dup_partition.active_set(r))
        for j, i in enumerate(DUP_ROWS):
            assert not {int(i), m + j} <= act, (r, act)


def test_overdetermined_vertex_closed_form(solved, rng, tol):
    _, partition = solved["overdetermined"]
    theta = rng.uniform(-3, 3, size=(N_SAMPLES, 2))
    _agree(partition, lambda t: np.clip(t, -2.0, 1.0), theta, tol.law_equal)
    corner = partition.region(partition.locate(np.array([2.0, 2.5])))
    np.testing.assert_allclose(corner.K, 0.0, atol=1e-12)
    np.testing.assert_allclose(corner.k, [1.0, 1.0], atol=1e-12)


def test_overdetermined_parametric_closed_form(solved, rng, tol):
    _, partition = solved["overdetermined-parametric"]
    theta = rng.uniform([-2, -2, 0.2], [2, 2, 1.0], size=(N_SAMPLES, 3))
    # z1, z2 <= t3 imply the other two rows: z* = clip(theta_12, -2, t3)
    _agree(partition, lambda t: np.clip(t[:, :2], -2.0, t[:, 2:3]), theta, tol.law_equal)


def test_weakly_active_rows(solved, rng, tol):
    """Delete the weakly active rows: wherever the reduced optimum satisfies them it is the optimum."""
    for name, keep in (("weakly-active", [1, 2]), ("weakly-active-pair", [2, 3])):
        problem, partition = solved[name]
        reduced = MPQP(H=problem.H, f=problem.f, F=problem.F, G=problem.G[keep], w=problem.w[keep],
                       S=problem.S[keep], theta_lo=problem.theta_lo, theta_hi=problem.theta_hi)  # fmt: skip
        reduced_partition = mpt.solve_mpqp(reduced)
        theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(N_SAMPLES, 2))
        z_red = reduced_partition.evaluate(theta)
        slack = problem.w + theta @ problem.S.T - z_red @ problem.G.T
        usable = np.all(slack >= -1e-12, axis=1)
        assert usable.mean() > 0.5, name
        _agree(partition, reduced_partition.evaluate, theta[usable], tol.law_equal)


def test_lower_dimensional_closed_form(solved, rng, tol):
    _, partition = solved["lower-dimensional"]
    theta = rng.uniform(-1, 1, size=(N_SAMPLES, 2))
    _agree(partition, lambda t: np.min(t, axis=1, keepdims=True), theta, tol.law_equal)
    assert all(len(partition.active_set(r)) == 1 for r in range(len(partition)))  # {0, 1} is only on the diagonal
    # the diagonal itself is covered (ties resolved, no hole)
    diag = np.repeat(np.linspace(-1, 1, 101)[:, None], 2, axis=1)
    assert np.all(partition.locate(diag) >= 0)
    np.testing.assert_allclose(partition.evaluate(diag)[:, 0], diag[:, 0], atol=1e-12)


def test_partly_feasible_has_no_spurious_region(solved, rng):
    problem, partition = solved["partly-feasible"]
    theta = rng.uniform(-1, 1, size=(N_SAMPLES, 2))
    # feasible iff t1 + t2 / 2 >= 0 (then z1 in [-(t1 + t2/2), t1 + t2/2]; z2 is free below)
    feasible = theta[:, 0] + 0.5 * theta[:, 1] >= 0
    located = partition.locate(theta) >= 0
    margin = np.abs(theta[:, 0] + 0.5 * theta[:, 1]) > 1e-6
    np.testing.assert_array_equal(located[margin], feasible[margin])


def test_parameter_rows_cut_the_box(solved, rng):
    problem, partition = solved["parameter-rows"]
    theta = rng.uniform(-1, 1, size=(N_SAMPLES, 2))
    feasible = (1 - theta.sum(axis=1) >= 0) & (1.5 + theta[:, 0] - theta[:, 1] >= 0)
    located = partition.locate(theta) >= 0
    margin = (np.abs(1 - theta.sum(axis=1)) > 1e-6) & (np.abs(1.5 + theta[:, 0] - theta[:, 1]) > 1e-6)
    np.testing.assert_array_equal(located[margin], feasible[margin])


# ---------------------------------------------------------------------------
# infeasible problems: a status, not an exception
# ---------------------------------------------------------------------------
def empty() -> MPQP:
    """z <= theta - 2 and z >= 2 - theta: feasible only for theta >= 2, outside the box [-1, 1]."""
    return MPQP(H=[[1.0]], f=[0.0], F=[[0.0]], G=[[1.0], [-1.0]], w=[-2.0, -2.0], S=[[1.0], [1.0]],
                theta_lo=[-1.0], theta_hi=[1.0])  # fmt: skip


def lower_dim_feasible() -> MPQP:
    """Feasible only on the face theta_1 = 1 of the box: no full-dimensional region."""
    return MPQP(H=np.eye(1), f=[0.0], F=np.zeros((1, 2)), G=[[1.0], [-1.0]], w=[-1.0, -1.0],
                S=[[1.0, 0.0], [1.0, 0.0]], theta_lo=[-1, -1], theta_hi=[1, 1])  # fmt: skip


def constant_infeasible() -> MPQP:
    """A row 0 z <= -1."""
    return MPQP(H=np.eye(2), f=[0, 0], F=np.eye(2), G=[[1.0, 0.0], [0.0, 0.0]], w=[1.0, -1.0],
                S=np.zeros((2, 2)), theta_lo=[-1, -1], theta_hi=[1, 1])  # fmt: skip


@pytest.mark.parametrize("make", [empty, lower_dim_feasible, constant_infeasible],
                         ids=["empty", "lower-dim-feasible", "constant-row"])  # fmt: skip
@pytest.mark.parametrize("strategy", ["facet", "combinatorial"])
def test_infeasible_problem_is_a_status(make, strategy, rng):
    problem = make()
    partition = mpt.solve_mpqp(problem, mpt.SolverSettings(strategy=strategy))
    assert partition.status == SolveStatus.INFEASIBLE
    assert len(partition) == 0 and list(partition.regions) == []
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(50, problem.n_theta))
    assert np.all(partition.locate(theta) == -1)
    assert np.all(np.isnan(partition.evaluate(theta)))
    assert partition.locate(theta[0]) == -1
    assert partition.summary()["status"] == "INFEASIBLE"
    report = mpt.check_partition(problem, partition, 1000, rng)
    assert report.holes == 0 and report.spurious == 0 and report.overlaps == 0
    if make is not lower_dim_feasible:
        assert report.n_feasible == 0


# ---------------------------------------------------------------------------
# a fixed parameter
# ---------------------------------------------------------------------------
def test_fixed_parameter(assert_solved, rng, tol):
    base = double_integrator(4)
    problem = MPQP(H=base.H, f=base.f, F=base.F, G=base.G, w=base.w, S=base.S,
                   theta_lo=[-10.0, 0.5], theta_hi=[10.0, 0.5])  # fmt: skip
    partition = mpt.solve_mpqp(problem)
    assert partition.normalization.n_free == 1
    assert partition.A_unit.shape[1] == 1 and partition.centres_unit.shape[1] == 1
    assert_solved(problem, partition, N_SAMPLES, rng, probes=1000, what="fixed parameter")
    for region in partition.regions:
        assert region.A.shape == (len(region.b), 2)
        np.testing.assert_array_equal(region.A[:, 1], 0.0)
        np.testing.assert_array_equal(region.K[:, 1], 0.0)
        assert region.centre[1] == 0.5
    # agrees with the full two-parameter solution on the line x2 = 0.5
    full = mpt.solve_mpqp(base)
    theta = np.column_stack([rng.uniform(-10, 10, N_SAMPLES), np.full(N_SAMPLES, 0.5)])
    _agree(partition, full.evaluate, theta, tol.law_equal)
    # off the fixed value is outside the box
    assert partition.locate(np.array([0.0, 0.5 + 1e-6])) == -1
    assert np.isnan(partition.evaluate(np.array([0.0, 0.4]))).all()
    assert partition.in_box(np.array([0.0, 0.5])) and not partition.in_box(np.array([0.0, 0.6]))


def test_fixed_parameter_among_three(make_random_mpqp, assert_solved, rng):
    p = make_random_mpqp(np.random.default_rng(5), 3, 12, 3)
    lo, hi = p.theta_lo.copy(), p.theta_hi.copy()
    lo[1] = hi[1] = 0.25
    problem = MPQP(H=p.H, f=p.f, F=p.F, G=p.G, w=p.w, S=p.S, theta_lo=lo, theta_hi=hi)
    partition = mpt.solve_mpqp(problem)
    assert partition.normalization.n_free == 2
    assert_solved(problem, partition, N_SAMPLES, rng, probes=1000, what="fixed middle parameter")


@pytest.mark.parametrize("name", list(FEASIBLE_CASES))
def test_strategies_agree_on_degenerate_problems(name, solved, rng, tol):
    """"facet" and "combinatorial" find the same set of optimal active sets (and the same z*)."""
    problem, facet = solved[name]
    assert facet.status == SolveStatus.SOLVED
    combinatorial = mpt.solve_mpqp(problem, mpt.SolverSettings(strategy="combinatorial"))
    assert combinatorial.status == SolveStatus.SOLVED
    assert set(map(tuple, (facet.active_set(r) for r in range(len(facet))))) == set(
        map(tuple, (combinatorial.active_set(r) for r in range(len(combinatorial))))
    )
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(2000, problem.n_theta))
    _agree(facet, combinatorial.evaluate, theta, tol.law_equal)
