"""Shared fixtures of the ``mpt`` tests: tolerances, problem generators, checks.

The oracle of every partition test is the one fixed in ARCHITECTURE.md section 7:
agreement with a tight online QP at sampled parameters plus the partition
invariants (no holes, no overlaps beyond the facet tolerance, no spurious points,
KKT at every Chebyshev centre). A region count is never an oracle on its own.

Helpers are exposed as fixtures (session-scoped where they are pure functions,
so that hypothesis tests may use them):

``tol``             the named test tolerances (:class:`TestTolerances`)
``assert_solved``   run :func:`mpt.check_partition` and assert every invariant
``tight_qp``        the tests' own verified online QP (:class:`TightQP`)
``cross_check``     an independent re-implementation of the invariants in
                    original coordinates (region() objects, own containment test)
``probe_points``    points just inside / just outside every facet (targets the
                    boundaries, where holes and overlaps live)
``make_random_mpqp``  random strictly convex mpQPs, feasible by construction
``sub_partition``   a partition made of a subset of another's regions (to test the checker)
``assert_table``    the invariants at given points with :class:`TightQP` only (no mpt oracle)

Session-scoped solves: ``double_integrators`` (N = 2..10), ``hard_attitude`` (~7 s),
``hard_attitude_axes``, ``cdc_problems`` (skips without the CDC file, see ``cdc_path``).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

import mpt
from mpt import MPQP, Partition, SolveStatus

SEED = 20240917
"""Base seed of every random sample in these tests."""

CDC_ENV = "MPT_CDC24_MAT"
CDC_DEFAULT = "/work/shared/benchmarks/cdc24-mpqp/test_set.mat"


@dataclass(frozen=True)
class TestTolerances:
    """Named thresholds of the tests (acceptance numbers of issue 3)."""

    __test__ = False  # not a test class

    error: float = 1e-7
    """max |z_table - z_qp|_inf against the tight DAQP oracle."""
    kkt: float = 1e-7
    """scaled KKT residual at every Chebyshev centre."""
    error_clarabel: float = 2e-5
    """max |z_table - z_qp|_inf / (1 + |z_qp|_inf) against Clarabel: an interior-point
    method at 1e-12 gap/feasibility tolerances lands ~1e-6 from the vertex solution on
    the N = 10 double integrator (its own accuracy, not the table's)."""
    law_equal: float = 1e-9
    """two affine laws evaluated at the same point (relative to 1 + |z|)."""
    probe_step: float = 1e-6
    """normalised distance of the facet probe points from their facet."""
    strict_margin: float = 1e-6
    """normalised margin inside every facet for the independent overlap test."""
    cover_margin: float = 1e-7
    """normalised slack of the independent coverage (hole) test."""
    infeasible: float = 1e-8
    """least uniform violation of the unit-norm rows (phase-1 LP) that makes a QP infeasible
    (absolute: the CDC problems carry big-M right-hand sides of 1e7)."""


TOL = TestTolerances()


@pytest.fixture(scope="session")
def tol() -> TestTolerances:
    """The named test tolerances."""
    return TOL


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator (same stream in every test)."""
    return np.random.default_rng(SEED)


# ---------------------------------------------------------------------------
# checks
# ---------------------------------------------------------------------------
def _facet_probes(partition: Partition, rng: np.random.Generator, max_points: int | None, step: float) -> np.ndarray:
    """Feet of the normals from each region's centre on its facets, moved ``step`` out and in."""
    if len(partition) == 0:
        return np.zeros((0, partition.problem.n_theta))
    A, b = np.asarray(partition.A_unit), np.asarray(partition.b_unit)
    owner = np.repeat(np.arange(len(partition)), np.diff(partition.row_offsets))
    c = partition.centres_unit[owner]
    foot = c + (b - np.einsum("ij,ij->i", A, c))[:, None] * A
    points = np.vstack([foot + step * A, foot - step * A])
    points = points[np.all(np.abs(points) <= 1.0, axis=1)]
    if max_points is not None and len(points) > max_points:
        points = points[rng.choice(len(points), size=max_points, replace=False)]
    return partition.normalization.from_unit(points)


@pytest.fixture(scope="session")
def probe_points():
    """``probe_points(partition, rng, max_points=None, step=TOL.probe_step) -> (P, n_theta)``."""

    def probe(partition, rng, max_points=None, step=TOL.probe_step):
        return _facet_probes(partition, rng, max_points, step)

    return probe


class TightQP:
    """The tests' own online QP: DAQP on row-normalised constraints, verified.

    ``mpt.QPOracle("daqp")`` passes ``G`` as given; with rows of norm ~3e-4 (the
    hard attitude problems) DAQP then misreports feasible QPs as infeasible and
    returns infeasible "optima". Here every row is scaled to unit norm (zero rows
    are checked directly), a DAQP solution is checked for feasibility, and a DAQP
    infeasibility verdict is confirmed by a phase-1 LP (HiGHS), falling back to
    Clarabel when the LP finds the QP feasible. ``failures`` counts the points
    where no method gave a verified answer. ``solve(theta, confirm=False)``
    skips the LP (about 3 ms) where the caller only needs it on disagreement,
    e.g. where the table holds no region either.
    """

    def __init__(self, problem: MPQP) -> None:
        self.p = problem
        G = np.asarray(problem.G)
        norms = np.linalg.norm(G, axis=1) if G.shape[0] else np.zeros(0)
        self.zero = norms <= 1e-14 * max(1.0, float(norms.max(initial=0.0)))
        keep = ~self.zero
        self.keep = keep
        self.norms = norms[keep]
        self.G = np.ascontiguousarray(G[keep] / self.norms[:, None])
        self.H = np.array(problem.H, order="C")
        self.failures = 0
        self.fallbacks = 0

    def rhs(self, theta: np.ndarray) -> np.ndarray:
        return self.p.w + self.p.S @ theta

    def solve(self, theta: np.ndarray, confirm: bool = True) -> tuple[bool, np.ndarray, np.ndarray]:
        """``(feasible, z, lam)`` with ``lam`` the multipliers of the original rows."""
        import daqp

        p = self.p
        rhs = self.rhs(theta)
        nan = (np.full(p.n_z, np.nan), np.full(p.n_constraints, np.nan))
        if np.any(rhs[self.zero] < -1e-12 * (1.0 + np.abs(rhs[self.zero]))):
            return (False, *nan)
        b = rhs[self.keep] / self.norms
        m = b.size
        q = p.f + p.F @ theta
        x, _, flag, info = daqp.solve(self.H, q, self.G, b, np.full(m, -1e30), np.zeros(m, dtype=np.int32),
                                      primal_tol=1e-12, dual_tol=1e-14, iter_limit=100000)  # fmt: skip
        if flag in (1, 2):
            z = np.asarray(x, dtype=float)
            if np.all(self.G @ z - b <= 1e-9 * (1.0 + np.abs(b))):
                lam = np.zeros(p.n_constraints)
                lam[self.keep] = np.maximum(np.asarray(info["lam"], dtype=float), 0.0) / self.norms
                return True, z, lam
        elif flag == -1 and not confirm:
            return (False, *nan)
        # infeasible verdict (or an unverified solution): decide feasibility by an LP
        from scipy.optimize import linprog

        n = p.n_z
        c = np.r_[np.zeros(n), 1.0]  # min t  s.t.  G z - t <= b,  t >= 0
        res = linprog(c, A_ub=np.hstack([self.G, -np.ones((m, 1))]), b_ub=b,
                      bounds=[(None, None)] * n + [(0, None)], method="highs")  # fmt: skip
        if res.status == 0 and res.fun > TOL.infeasible:
            return (False, *nan)  # the least uniform violation of the unit-norm rows is positive
        self.fallbacks += 1
        sol = mpt.QPOracle(p, "clarabel").solve(theta)
        if sol.solved and np.all(p.G @ sol.z - rhs <= 1e-8 * (1.0 + np.abs(rhs))):
            return True, sol.z, sol.lam
        self.failures += 1
        return (False, *nan)


@pytest.fixture(scope="session")
def tight_qp():
    """``tight_qp(problem) -> TightQP``."""
    return TightQP


def _probe_check(problem: MPQP, partition: Partition, theta: np.ndarray, n_strict: int = 0) -> dict:
    """Holes, overlaps, spurious points (and the error at the first ``n_strict`` points) through the
    public queries and :class:`TightQP` (an infeasibility verdict is LP-confirmed where the table
    claims a region)."""
    qp = TightQP(problem)
    first, inner = partition.locate_all(theta)
    located = first >= 0
    # boundary points are ambiguous within the tolerances: a hole is a feasible point that no
    # region holds within +cover_margin, a spurious point an infeasible one that a region holds
    # with cover_margin inside (the same rule as cross_check)
    _, near = partition.locate_all(theta, inner_tol=-TOL.cover_margin)
    _, deep = partition.locate_all(theta, inner_tol=TOL.cover_margin)
    z_table = partition.evaluate_in(first, theta)
    feasible = np.zeros(len(theta), dtype=bool)
    err = np.zeros(len(theta))
    for i, t in enumerate(theta):
        feasible[i], z, _ = qp.solve(t, confirm=bool(near[i] > 0))
        if feasible[i] and located[i]:
            err[i] = np.max(np.abs(z_table[i] - z))
    holes = np.flatnonzero(feasible & (near == 0))
    spurious = np.flatnonzero(~feasible & (deep > 0))
    return {
        "points": len(theta),
        "n_feasible": int(feasible.sum()),
        "holes": int(holes.size),
        "overlaps": int(np.count_nonzero(inner >= 2)),
        "spurious": int(spurious.size),
        "oracle_failures": qp.failures,
        "max_error": float(err[:n_strict].max()) if n_strict else 0.0,
        "example_hole": theta[holes[0]].tolist() if holes.size else None,
        "example_spurious": theta[spurious[0]].tolist() if spurious.size else None,
    }


@pytest.fixture(scope="session")
def assert_table():
    """``assert_table(problem, partition, theta, n_strict=len(theta), error_tol=TOL.error)``:
    the invariants at ``theta`` with :class:`TightQP` as the oracle (no mpt oracle involved);
    the error bound applies to the first ``n_strict`` points (uniform samples, not probes)."""

    def check(problem, partition, theta, n_strict=None, error_tol=TOL.error, what="partition"):
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        out = _probe_check(problem, partition, theta, len(theta) if n_strict is None else n_strict)
        assert out["holes"] == out["overlaps"] == out["spurious"] == out["oracle_failures"] == 0, f"{what}: {out}"
        assert out["max_error"] <= error_tol, f"{what}: {out}"
        return out

    return check


@pytest.fixture(scope="session")
def assert_solved():
    """Check a partition against the online QP and assert every invariant.

    ``assert_solved(problem, partition, n_samples, rng, *, oracle="daqp", error_tol=TOL.error,
    kkt_tol=TOL.kkt, relative=False, probes=0, extra_points=None, status=SolveStatus.SOLVED)``

    :func:`mpt.check_partition` runs on the uniform samples plus ``extra_points``:
    no holes, overlaps, spurious points or oracle failures, error <= ``error_tol``,
    KKT <= ``kkt_tol``. ``probes`` facet probe points (see :func:`_facet_probes`)
    are then checked for holes / overlaps / spurious points with :class:`TightQP`
    (not for the error: a probe 1e-6 from one facet may lie within the facet
    tolerance, 1e-8, of another, where ``locate`` may pick the neighbour -- ties
    go to the lowest index -- whose law extended by <= 1e-8 can differ from z* by
    more than 1e-7 when the laws are steep; ``cross_check`` checks probe errors
    with the deepest containing region). Returns the :class:`mpt.CheckReport`.
    """

    def check(problem, partition, n_samples, rng, *, oracle="daqp", error_tol=TOL.error, kkt_tol=TOL.kkt,
              relative=False, probes=0, extra_points=None, status=SolveStatus.SOLVED, what="partition",
              max_oracle_failures=0):  # fmt: skip
        assert partition.status == status, f"{what}: status {partition.status.name}, expected {status.name}"
        report = mpt.check_partition(problem, partition, n_samples, rng, oracle=oracle, extra_points=extra_points)
        info = f"{what}: {report.as_dict()}"
        assert report.oracle_failures <= max_oracle_failures, info
        assert report.holes == 0, "holes: " + info
        assert report.overlaps == 0, "overlaps: " + info
        assert report.spurious == 0, "spurious points: " + info
        err = report.max_error_relative if relative else report.max_error
        assert err <= error_tol, f"max error {err:.3g} > {error_tol:.1e}: " + info
        assert report.max_kkt <= kkt_tol, f"KKT {report.max_kkt:.3g} > {kkt_tol:.1e}: " + info
        if probes:
            out = _probe_check(problem, partition, _facet_probes(partition, rng, probes, TOL.probe_step))
            ok = out["holes"] == out["overlaps"] == out["spurious"] == out["oracle_failures"] == 0
            assert ok, f"{what}: facet probes: {out}"
        return report

    return check


def _cross_check(problem: MPQP, partition: Partition, theta: np.ndarray, error_tol: float) -> dict:
    """Independent invariants in original coordinates through :meth:`Partition.region`.

    Containment is decided here from each region's ``A theta <= b`` (original
    coordinates) measured as a distance in the unit box, the law is that of the
    region holding the point deepest inside, and the QP is :class:`TightQP`.
    A hole is a feasible point no region holds within ``cover_margin``; a
    spurious point an infeasible one some region holds with that margin inside;
    an overlap a point two regions hold with ``strict_margin`` inside.
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    lo, hi = problem.theta_lo, problem.theta_hi
    half = 0.5 * (hi - lo)
    free = half > 0
    regions = list(partition.regions)
    covered = np.zeros(len(theta), dtype=np.int64)  # regions holding the point within +cover_margin
    deep = np.zeros(len(theta), dtype=np.int64)  # ... with a margin of cover_margin inside
    strict = np.zeros(len(theta), dtype=np.int64)  # ... with a margin of strict_margin inside
    best = np.full(len(theta), -1)  # the region holding the point deepest inside
    depth = np.full(len(theta), -np.inf)
    for r, reg in enumerate(regions):
        assert reg.index == r
        a_unit = reg.A[:, free] * half[free]  # the rows in unit-box coordinates
        norms = np.linalg.norm(a_unit, axis=1)
        assert np.all(norms > 0), f"region {r} has a zero row"
        dist = (theta @ reg.A.T - reg.b) / norms  # (P, q) signed distance in unit coordinates
        worst = dist.max(axis=1)
        inside = worst <= TOL.cover_margin
        covered += inside
        deep += worst <= -TOL.cover_margin
        strict += worst <= -TOL.strict_margin
        deeper = inside & (-worst > depth)
        best[deeper] = r
        depth[deeper] = -worst[deeper]
    qp = TightQP(problem)
    z_qp = np.full((len(theta), problem.n_z), np.nan)
    feasible = np.zeros(len(theta), dtype=bool)
    for i, t in enumerate(theta):  # an infeasibility verdict is LP-confirmed where a region is near
        feasible[i], z_qp[i], _ = qp.solve(t, confirm=bool(covered[i] > 0))
    ok = feasible & (best >= 0)
    err = np.zeros(len(theta))
    for i in np.flatnonzero(ok):
        z = regions[best[i]].evaluate(theta[i])
        err[i] = np.max(np.abs(z - z_qp[i]))
    holes = np.flatnonzero(feasible & (covered == 0))
    overlaps = np.flatnonzero(strict >= 2)
    spurious = np.flatnonzero(~feasible & (deep > 0))
    return {
        "holes": int(holes.size),
        "overlaps": int(overlaps.size),
        "spurious": int(spurious.size),
        "examples": {k: theta[v[:3]].tolist() for k, v in (("holes", holes), ("overlaps", overlaps),
                                                           ("spurious", spurious)) if v.size},  # fmt: skip
        "max_error": float(err.max()) if err.size else 0.0,
        "worst_theta": theta[int(np.argmax(err))].tolist() if err.size else None,
        "n_feasible": int(feasible.sum()),
        "oracle_failures": qp.failures,
        "error_tol": error_tol,
    }


@pytest.fixture(scope="session")
def cross_check():
    """``cross_check(problem, partition, theta, error_tol=TOL.error)``: assert the independent invariants."""

    def check(problem, partition, theta, error_tol=TOL.error):
        out = _cross_check(problem, partition, theta, error_tol)
        assert out["holes"] == 0 and out["overlaps"] == 0 and out["spurious"] == 0, str(out)
        assert out["oracle_failures"] == 0, str(out)
        assert out["max_error"] <= error_tol, str(out)
        return out

    return check


# ---------------------------------------------------------------------------
# problem generators
# ---------------------------------------------------------------------------
def random_mpqp(
    rng: np.random.Generator,
    n_z: int,
    m: int,
    n_theta: int,
    *,
    feasible: str = "box",
    general_box: bool = False,
    min_eig: float | None = None,
    margin: float = 0.1,
    duplicates: int = 0,
    zero_rows: int = 0,
    part_scale: float = 3.0,
) -> MPQP:
    r"""A random strictly convex mpQP, feasible by construction.

    ``w = alpha |S| r + margin`` with ``r`` the largest |theta| of the box makes
    ``z = 0`` strictly feasible at every theta of the box for ``alpha = 1``
    (``feasible="box"``); ``feasible="part"`` takes ``alpha = 0.2`` and a wider
    box so that only part of it is feasible (``z = 0`` is still strictly
    feasible at the box centre, which is theta = 0 there). ``general_box`` draws
    an off-centre box with unequal widths (tests the normalisation).
    ``min_eig`` sets the smallest Hessian eigenvalue (nearly singular H).
    ``duplicates`` rows are appended as positive multiples (exact copies for
    every other one) of randomly chosen rows; ``zero_rows`` rows have ``G_i = 0``
    (pure parameter constraints ``0 <= w_i + S_i theta``, feasible at theta = 0).
    """
    B = rng.standard_normal((n_z, n_z))
    if min_eig is None:
        H = B @ B.T + 0.5 * np.eye(n_z)
    else:
        Q, _ = np.linalg.qr(B)
        eig = np.r_[min_eig, rng.uniform(0.5, 3.0, n_z - 1)] if n_z > 1 else np.array([min_eig])
        H = (Q * eig) @ Q.T
        H = 0.5 * (H + H.T)
    f = rng.standard_normal(n_z)
    F = 2.0 * rng.standard_normal((n_z, n_theta))
    G = rng.standard_normal((m, n_z))
    S = rng.standard_normal((m, n_theta))
    if general_box:
        lo = -rng.uniform(0.2, 3.0, n_theta)
        hi = rng.uniform(0.2, 3.0, n_theta)
        # an off-centre box that still contains theta = 0
    else:
        lo, hi = -np.ones(n_theta), np.ones(n_theta)
    if feasible == "box":
        alpha = 1.0
    elif feasible == "part":
        alpha = 0.2
        lo, hi = part_scale * lo, part_scale * hi
    else:
        raise ValueError(feasible)
    reach = np.maximum(np.abs(lo), np.abs(hi))
    w = alpha * np.abs(S) @ reach + margin
    if zero_rows:
        Sz = rng.standard_normal((zero_rows, n_theta))
        G = np.vstack([G, np.zeros((zero_rows, n_z))])
        S = np.vstack([S, Sz])
        w = np.r_[w, 0.5 * np.abs(Sz) @ reach + margin]
    if duplicates and G.shape[0]:
        src = rng.integers(0, G.shape[0], size=duplicates)
        scale = np.where(np.arange(duplicates) % 2 == 0, 1.0, rng.uniform(0.1, 10.0, duplicates))
        G = np.vstack([G, scale[:, None] * G[src]])
        S = np.vstack([S, scale[:, None] * S[src]])
        w = np.r_[w, scale * w[src]]
    return MPQP(H=H, f=f, F=F, G=G, w=w, S=S, theta_lo=lo, theta_hi=hi)


@pytest.fixture(scope="session")
def make_random_mpqp():
    """:func:`random_mpqp` as a fixture."""
    return random_mpqp


def _sub_partition(partition: Partition, keep) -> Partition:
    """A partition holding regions ``keep`` of ``partition`` (in that order)."""
    keep = [int(r) for r in keep]
    ro, ao = partition.row_offsets, partition.active_offsets
    rows = [np.arange(ro[r], ro[r + 1]) for r in keep]
    acts = [np.arange(ao[r], ao[r + 1]) for r in keep]
    rows_i = np.concatenate(rows) if rows else np.zeros(0, dtype=int)
    acts_i = np.concatenate(acts) if acts else np.zeros(0, dtype=int)
    return dataclasses.replace(
        partition,
        row_offsets=np.concatenate([[0], np.cumsum([len(x) for x in rows])]).astype(np.int64),
        active_offsets=np.concatenate([[0], np.cumsum([len(x) for x in acts])]).astype(np.int64),
        A_unit=np.array(partition.A_unit[rows_i]).reshape(-1, partition.A_unit.shape[1]),
        b_unit=np.array(partition.b_unit[rows_i]),
        facet_ids=np.array(partition.facet_ids[rows_i]),
        active_indices=np.array(partition.active_indices[acts_i]),
        lambdas_unit=np.array(partition.lambdas_unit[acts_i]).reshape(-1, partition.lambdas_unit.shape[1]),
        lambda_centres=np.array(partition.lambda_centres[acts_i]),
        centres_unit=np.array(partition.centres_unit[keep]).reshape(len(keep), -1),
        radii=np.array(partition.radii[keep]),
        laws_unit=np.array(partition.laws_unit[keep]).reshape(len(keep), *partition.laws_unit.shape[1:]),
    )


@pytest.fixture(scope="session")
def sub_partition():
    """``sub_partition(partition, keep) -> Partition`` with only the regions ``keep``."""
    return _sub_partition


# ---------------------------------------------------------------------------
# shared problems and solves (session-scoped: solved once)
# ---------------------------------------------------------------------------
@pytest.fixture(scope="session")
def double_integrators() -> dict[int, tuple[MPQP, Partition]]:
    """Double integrator MPC for N = 2..10 with its default-settings partition."""
    from mpt.examples import double_integrator

    out = {}
    for N in range(2, 11):
        p = double_integrator(N)
        out[N] = (p, mpt.solve_mpqp(p))
    return out


@pytest.fixture(scope="session")
def cdc_path() -> Path:
    """The CDC 2024 benchmark set (``$MPT_CDC24_MAT``, default the shared copy); skips if absent."""
    path = Path(os.environ.get(CDC_ENV, CDC_DEFAULT))
    if not path.is_file():
        pytest.skip(f"CDC 2024 mpQP set not found at {path} (set ${CDC_ENV} to test_set.mat)")
    return path


@pytest.fixture(scope="session")
def cdc_problems(cdc_path) -> list[MPQP]:
    """The 100 mpQPs of the CDC 2024 set."""
    from mpt.formats import read_pop_mat

    return read_pop_mat(cdc_path)


@pytest.fixture(scope="session")
def hard_attitude():
    """The hard attitude variant and its partition (about 7 s), solved once per session."""
    bp = pytest.importorskip("uqh_empc.benchmark_problems")
    p = bp.hard_attitude_variant()
    return p, mpt.solve_mpqp(p)


@pytest.fixture(scope="session")
def hard_attitude_axes():
    """The three axis problems of the hard attitude variant with their partitions."""
    bp = pytest.importorskip("uqh_empc.benchmark_problems")
    out = {}
    for axis in bp.AXES:
        p = bp.hard_attitude_axis(axis)
        out[axis] = (p, mpt.solve_mpqp(p))
    return out
