"""Side-by-side benchmark of the mpQP solver ``mpt`` against PPOPT 1.6.12.

For every selected mpQP the script solves it with ``mpt.solve_mpqp`` and then with
PPOPT (one after the other, never in parallel), and reports for each solver the
wall time, the number of critical regions, the seconds per region and the status,
the ratios PPOPT / mpt of the seconds per region and of the total time, and
whether the two solutions agree: equal region counts and, at sampled parameters,
the same optimiser (within ``--agree-tol``), both also compared with a tight
online QP (DAQP) so that a disagreement can be blamed on the right solver, and
every region's own law at its own Chebyshev centre against that QP (this finds
wrong sliver regions that no random sample falls into).

PPOPT has no time limit of its own. It runs in a child process; the child stops
the exploration at the first LP or region after ``--ppopt-time-limit`` seconds
and returns the regions found so far (still checked at the sampled parameters),
and the parent kills it if it does not return in time (then only the number of
regions found is known). Seconds per region stay comparable either way.

PPOPT's mpQP form is ``min 1/2 x'Qx + theta'H'x + c'x  s.t.  Ax <= b + F theta,
A_t theta <= b_t``; ours is ``min 1/2 z'Hz + (f + F theta)'z  s.t.  Gz <= w + S theta``
with a box, so PPOPT's ``(Q, c, H, A, b, F)`` are our ``(H, f, F, G, w, S)`` and the
box becomes ``A_t = [I; -I]``, ``b_t = [hi; -lo]``. PPOPT needs Gurobi for its LPs
(the pip ``gurobipy`` comes with a size-limited license that needs no network);
its QPs go to ``--ppopt-qp`` (DAQP by default).

Examples::

    python benchmarks/mpqp_vs_ppopt.py --problems di,hard-axes,random --out di.json
    python benchmarks/mpqp_vs_ppopt.py --problems hard-attitude --ppopt-time-limit 300 \\
        --ppopt-algorithm combinatorial_graph,graph,geometric
    python benchmarks/mpqp_vs_ppopt.py --problems cdc --ppopt-time-limit 20 --cdc-subset 0-19
    python benchmarks/mpqp_vs_ppopt.py --problems seed --ppopt-time-limit 60
    python benchmarks/mpqp_vs_ppopt.py --problems cdc --no-ppopt       # mpt only
    python benchmarks/mpqp_vs_ppopt.py --problems seed --names altitude --ppopt-time-limit 400
    python benchmarks/mpqp_vs_ppopt.py --report-from run1.json run2.json --markdown tables.md
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import multiprocessing
import os
import pickle
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mpt

CDC_PATH = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "cdc24-mpqp" / "test_set.mat"
REPEAT_BELOW_S = 2.0  # runs shorter than this are repeated and the median of 3 is reported
REPEATS = 3
KILL_GRACE_S = 60.0  # time given to the PPOPT child beyond its limit before it is killed


# ----------------------------------------------------------------------------- problems
@dataclass(frozen=True)
class Case:
    """One benchmark problem: its family, a name unique within the run, and the mpQP."""

    family: str
    name: str
    problem: mpt.MPQP


def di_cases(args: argparse.Namespace) -> Iterator[Case]:
    """Double-integrator MPC (``mpt.examples.double_integrator``) with horizons 2, 5, 10."""
    from mpt.examples import double_integrator

    for N in (2, 5, 10):
        yield Case("di", f"di-N{N}", double_integrator(N))


def hard_attitude_cases(args: argparse.Namespace) -> Iterator[Case]:
    """The hard-constrained attitude variant (9 parameters, 6 decisions, 62 rows)."""
    from uqh_empc.benchmark_problems import hard_attitude_variant

    yield Case("hard-attitude", "hard-attitude", hard_attitude_variant())


def hard_axes_cases(args: argparse.Namespace) -> Iterator[Case]:
    """The three axes of the hard attitude variant, solved separately."""
    from uqh_empc.benchmark_problems import AXES, hard_attitude_axis

    for axis in AXES:
        yield Case("hard-axes", f"hard-{axis}", hard_attitude_axis(axis))


def random_mpqp(n_z: int, m: int, n_theta: int, rng: np.random.Generator) -> mpt.MPQP:
    """A strictly convex mpQP feasible by construction on ``theta in [-1, 1]^n_theta``.

    ``H = A A' + 0.1 I``; ``f, F, G, S`` standard normal; ``w = |S| 1 + U(0.1, 1)``,
    so ``z = 0`` satisfies ``G z <= w + S theta`` strictly for every ``theta`` in the box.
    """
    A = rng.standard_normal((n_z, n_z))
    S = rng.standard_normal((m, n_theta))
    return mpt.MPQP(
        H=A @ A.T + 0.1 * np.eye(n_z),
        f=rng.standard_normal(n_z),
        F=rng.standard_normal((n_z, n_theta)),
        G=rng.standard_normal((m, n_z)),
        w=np.abs(S).sum(axis=1) + rng.uniform(0.1, 1.0, m),
        S=S,
        theta_lo=-np.ones(n_theta),
        theta_hi=np.ones(n_theta),
    )


RANDOM_SIZES = ((4, 20, 3), (5, 25, 4), (6, 30, 5))  # (n_z, m, n_theta)
RANDOM_SEEDS = (1, 2)


def random_cases(args: argparse.Namespace) -> Iterator[Case]:
    """Seeded random feasible mpQPs, two per size in :data:`RANDOM_SIZES`."""
    for n_z, m, n_theta in RANDOM_SIZES:
        for seed in RANDOM_SEEDS:
            rng = np.random.default_rng([seed, n_z, m, n_theta])
            yield Case("random", f"rand-z{n_z}-m{m}-t{n_theta}-s{seed}", random_mpqp(n_z, m, n_theta, rng))


def parse_subset(text: str | None, n: int) -> list[int]:
    """``None`` -> all; ``"0-19"``, ``"3,7,42"`` or a mix (``"0-4,10"``) -> those indices."""
    if not text:
        return list(range(n))
    picked: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        picked.extend(range(int(lo), int(hi or lo) + 1))
    bad = [i for i in picked if not 0 <= i < n]
    if bad:
        raise SystemExit(f"--cdc-subset: indices {bad} are outside 0..{n - 1}")
    return picked


def cdc_cases(args: argparse.Namespace) -> Iterator[Case]:
    """The 100 mpQPs of the CDC 2024 benchmark set (POP format), or ``--cdc-subset`` of them."""
    import mpt.formats

    problems = mpt.formats.read_pop_mat(args.cdc_path)
    for i in parse_subset(args.cdc_subset, len(problems)):
        yield Case("cdc", f"cdc-{i:03d}", problems[i])


def seed_cases(args: argparse.Namespace) -> Iterator[Case]:
    """The 11 seed controllers: attitude modes 1..9 and altitude modes 1..2 of ``seed_config()``."""
    from uqh_empc import seed_config
    from uqh_empc.mpc import condense

    config = seed_config()
    for loop, modes in (("attitude", range(1, 10)), ("altitude", range(1, 3))):
        for j in modes:
            yield Case("seed", f"{loop}-{j}", condense(config, loop, j)[0])


FAMILIES: dict[str, Callable[[argparse.Namespace], Iterator[Case]]] = {
    "di": di_cases,
    "hard-axes": hard_axes_cases,
    "hard-attitude": hard_attitude_cases,
    "random": random_cases,
    "cdc": cdc_cases,
    "seed": seed_cases,
}


# ----------------------------------------------------------------------------- timing helpers
def timed(fn: Callable[[], object]) -> tuple[float, object]:
    """Wall time of one call and its result."""
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def timed_median(fn: Callable[[], object]) -> tuple[float, list[float], object]:
    """Run ``fn`` once; if it took less than :data:`REPEAT_BELOW_S`, twice more.

    Returns the median time, all times, and the result of the last run.
    """
    elapsed, out = timed(fn)
    times = [elapsed]
    if elapsed < REPEAT_BELOW_S:
        for _ in range(REPEATS - 1):
            elapsed, out = timed(fn)
            times.append(elapsed)
    return statistics.median(times), times, out


def per_region(seconds: float, regions: int) -> float:
    return seconds / regions if regions else math.nan


def ratio(num: float, den: float) -> float:
    return num / den if den and not math.isnan(num) and not math.isnan(den) else math.nan


# ----------------------------------------------------------------------------- mpt
def warm_up_mpt() -> None:
    """Build/load the native kernels once so that no timed solve pays for it."""
    from mpt.examples import double_integrator

    mpt.solve_mpqp(double_integrator(2))


PROGRESS_EVERY_S = 10.0  # spacing of the recorded (time, regions, explored, pending) samples of a solve


def run_mpt(problem: mpt.MPQP, time_limit: float, executor=None) -> tuple[dict, mpt.Partition]:
    trace: list[list[float]] = []

    def progress(regions: int, explored: int, pending: int, elapsed: float) -> None:
        if not trace or elapsed - trace[-1][0] >= PROGRESS_EVERY_S:
            trace.append([round(elapsed, 3), regions, explored, pending])

    def solve() -> mpt.Partition:
        trace.clear()
        return mpt.solve_mpqp(problem, settings, executor=executor)

    settings = mpt.SolverSettings(time_limit=time_limit, progress=progress)
    seconds, times, partition = timed_median(solve)
    n = len(partition)
    return {
        "time": seconds,
        "times": times,
        "regions": n,
        "s_per_region": per_region(seconds, n),
        "status": partition.status.name,
        "stats": partition.stats.as_dict(),
        # growth of the walk: [elapsed s, regions, active sets explored, candidates pending] every ~10 s;
        # a frontier (pending) that still grows at the limit means the problem is far from finished
        "progress": trace[:],
    }, partition


# ----------------------------------------------------------------------------- PPOPT (child process)
class _PPOPTTimeLimit(Exception):
    """Raised inside the PPOPT child to stop its exploration at the time limit."""


def _ppopt_program(arrays: dict, qp_backend: str):
    from ppopt.mpqp_program import MPQP_Program
    from ppopt.solver import Solver

    n_theta = arrays["S"].shape[1]
    col = lambda v: np.asarray(v, dtype=float).reshape(-1, 1)  # noqa: E731
    return MPQP_Program(
        A=arrays["G"], b=col(arrays["w"]), c=col(arrays["f"]), H=arrays["F"], Q=arrays["H"],
        A_t=np.vstack([np.eye(n_theta), -np.eye(n_theta)]),
        b_t=col(np.concatenate([arrays["theta_hi"], -arrays["theta_lo"]])),
        F=arrays["S"], solver=Solver({"lp": "gurobi", "qp": qp_backend}),
    )  # fmt: skip


# min 1/2 z^2 + theta z  s.t.  |z| <= 1,  theta in [-2, 2]: three regions, solved once untimed in each child
_WARM_UP = {"H": np.eye(1), "f": np.zeros(1), "F": np.eye(1), "G": np.array([[1.0], [-1.0]]), "w": np.ones(2),
            "S": np.zeros((2, 1)), "theta_lo": -2 * np.ones(1), "theta_hi": 2 * np.ones(1)}  # fmt: skip


def _instrument_ppopt(deadline: list[float], found: multiprocessing.Value, last: dict) -> None:
    """Count PPOPT's regions as they are added and stop it (by an exception) past ``deadline[0]``.

    Wraps ``Solution.add_region`` and ``Solver.solve_lp``/``solve_qp`` of the child's PPOPT;
    the originals are called unchanged.
    """
    from ppopt.solution import Solution
    from ppopt.solver import Solver

    def check() -> None:
        if time.perf_counter() > deadline[0]:
            raise _PPOPTTimeLimit

    add_region = Solution.add_region

    def counted_add_region(self, region):
        add_region(self, region)
        last["solution"] = self
        found.value = len(self.critical_regions)
        check()

    def guarded(method):
        def wrapper(self, *a, **k):
            check()
            return method(self, *a, **k)

        return wrapper

    Solution.add_region = counted_add_region
    Solver.solve_lp = guarded(Solver.solve_lp)
    Solver.solve_qp = guarded(Solver.solve_qp)


def _ppopt_evaluate(regions: list, points: np.ndarray, tol: float) -> np.ndarray:
    """PPOPT's point location (first region with ``E theta - f < tol``), vectorised; NaN outside."""
    n_z = regions[0].A.shape[0] if regions else 0
    z = np.full((points.shape[0], n_z), np.nan)
    todo = np.ones(points.shape[0], dtype=bool)
    for cr in regions:
        if not todo.any():
            break
        inside = todo.copy()
        inside[todo] = np.all(points[todo] @ cr.E.T - cr.f.ravel() < tol, axis=1)
        if inside.any():
            z[inside] = points[inside] @ cr.A.T + cr.b.ravel()
            todo &= ~inside
    return z


def _ppopt_centres(regions: list, n_theta: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chebyshev centre and radius of each PPOPT region (PPOPT's own LP) and the region's own law there."""
    from ppopt.utils.chebyshev_ball import chebyshev_ball

    n_z = regions[0].A.shape[0] if regions else 0
    centres = np.full((len(regions), n_theta), np.nan)
    radii = np.full(len(regions), -np.inf)
    z = np.full((len(regions), n_z), np.nan)
    for i, cr in enumerate(regions):
        ball = chebyshev_ball(cr.E, cr.f, deterministic_solver="gurobi")
        if ball is not None:
            centres[i], radii[i] = ball.sol[:n_theta].ravel(), float(ball.sol[n_theta])
            z[i] = (cr.A @ centres[i].reshape(-1, 1) + cr.b).ravel()
    return centres, radii, z


def _ppopt_child(arrays, algorithm, qp_backend, time_limit, points, found, out_path, check_centres) -> None:
    """Body of the PPOPT child: build, solve (repeated if short), evaluate, pickle the result."""
    warnings.simplefilter("ignore")
    import gurobipy

    from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm, solve_mpqp

    with contextlib.redirect_stdout(io.StringIO()):
        gurobipy.Model().dispose()  # license banner and environment set-up, untimed
        solve_mpqp(_ppopt_program(_WARM_UP, qp_backend), mpqp_algorithm[algorithm])  # first-call costs, untimed
    deadline = [math.inf]
    last: dict = {}
    _instrument_ppopt(deadline, found, last)
    algo = mpqp_algorithm[algorithm]
    result = {"status": "SOLVED", "times": [], "build_times": [], "counts": []}

    def once():
        t0 = time.perf_counter()
        deadline[0] = t0 + time_limit
        found.value = 0
        last.clear()
        with contextlib.redirect_stdout(io.StringIO()):
            program = _ppopt_program(arrays, qp_backend)
            t1 = time.perf_counter()
            try:
                solution = solve_mpqp(program, algo)
                regions, status = solution.critical_regions, "SOLVED"
                tol = solution.point_location_tolerance
            except _PPOPTTimeLimit:
                sol = last.get("solution")
                regions, status = (sol.critical_regions if sol else []), "TIME_LIMIT"
                tol = sol.point_location_tolerance if sol else 1e-5
        t2 = time.perf_counter()
        result["build_times"].append(t1 - t0)
        result["times"].append(t2 - t0)
        result["counts"].append(len(regions))
        return regions, status, tol, program.num_constraints()

    regions, status, tol, m_kept = once()
    if status == "SOLVED" and result["times"][0] < REPEAT_BELOW_S:
        for _ in range(REPEATS - 1):
            regions, status, tol, m_kept = once()
    result.update(
        status=status,
        time=statistics.median(result["times"]),
        regions=len(regions),
        rows_kept=m_kept,
        z=_ppopt_evaluate(regions, points, tol),
    )
    if check_centres:
        result["centres"], result["radii"], result["z_centres"] = _ppopt_centres(regions, points.shape[1])
    with open(out_path, "wb") as fh:
        pickle.dump(result, fh)


def run_ppopt(problem: mpt.MPQP, algorithm: str, qp_backend: str, time_limit: float, points: np.ndarray,
              check_centres: bool) -> dict:
    """Solve with PPOPT in a child process (spawned) and return its timings, counts and z at ``points``."""
    arrays = {k: np.array(getattr(problem, k)) for k in ("H", "f", "F", "G", "w", "S", "theta_lo", "theta_hi")}
    ctx = multiprocessing.get_context("spawn")
    found = ctx.Value("i", 0)
    with tempfile.TemporaryDirectory() as tmp:
        out_path = os.path.join(tmp, "ppopt.pkl")
        child = ctx.Process(target=_ppopt_child, args=(arrays, algorithm, qp_backend, time_limit, points, found, out_path, check_centres))
        t0 = time.perf_counter()
        child.start()
        child.join(time_limit + REPEATS * REPEAT_BELOW_S + KILL_GRACE_S)
        if child.is_alive():  # did not stop itself: kill it and keep only the count
            child.kill()
            child.join()
            n = int(found.value)
            elapsed = time.perf_counter() - t0
            return {"status": "KILLED", "time": elapsed, "regions": n, "s_per_region": per_region(elapsed, n),
                    "z": None}  # fmt: skip
        if child.exitcode != 0 or not os.path.exists(out_path):
            return {"status": f"ERROR(exit {child.exitcode})", "time": math.nan, "regions": int(found.value),
                    "s_per_region": math.nan, "z": None}  # fmt: skip
        with open(out_path, "rb") as fh:
            result = pickle.load(fh)
    result["s_per_region"] = per_region(result["time"], result["regions"])
    return result


# ----------------------------------------------------------------------------- agreement
def sample_points(case: Case, n: int) -> np.ndarray:
    rng = np.random.default_rng(zlib.crc32(case.name.encode()))
    p = case.problem
    return rng.uniform(p.theta_lo, p.theta_hi, size=(n, p.n_theta))


def online_qp(problem: mpt.MPQP, points: np.ndarray) -> np.ndarray:
    """Optimiser of the tight online QP (DAQP through ``mpt.QPOracle``) at each point; NaN if infeasible."""
    oracle = mpt.QPOracle(problem, "daqp")
    return np.array([oracle.solve(t).z for t in points]).reshape(points.shape[0], problem.n_z)


def compare(z_a: np.ndarray, z_b: np.ndarray) -> dict:
    """Points where exactly one side has a value (``one_sided``) and the max |z_a - z_b| where both do."""
    has_a, has_b = ~np.isnan(z_a).any(axis=1), ~np.isnan(z_b).any(axis=1)
    both = has_a & has_b
    return {
        "both": int(both.sum()),
        "only_first": int((has_a & ~has_b).sum()),
        "only_second": int((~has_a & has_b).sum()),
        "max_diff": float(np.max(np.abs(z_a[both] - z_b[both]))) if both.any() else 0.0,
    }


def centre_check(problem: mpt.MPQP, centres: np.ndarray, radii: np.ndarray, z_own: np.ndarray, tol: float) -> dict:
    """Each region's own law at its own Chebyshev centre against the online QP there.

    The centre lies in the region, so a correct region's law gives the optimiser there; a wrong
    one (a spurious sliver, a wrong active set) shows up even when no random sample falls into it.
    Where DAQP gives no optimum, Clarabel decides: DAQP cycles (exit flag -2) at some degenerate
    vertices of the CDC problems and once (CDC 50, region 11301) declared a feasible QP infeasible
    (the region's own active set solves the KKT system there with slacks >= 0 and multipliers >= 0.44);
    those centres are counted apart (``daqp_failures_at_centre``: no verdict,
    ``daqp_infeasible_at_centre``: an infeasibility verdict) so that an oracle failure is not
    mistaken for a wrong law.
    """
    ok = np.isfinite(centres).all(axis=1)
    err = np.full(len(radii), np.inf)
    failures = infeasible = 0
    if ok.any():
        theta = np.clip(centres[ok], problem.theta_lo, problem.theta_hi)
        daqp, clarabel = mpt.QPOracle(problem, "daqp"), None
        z_qp = np.full((theta.shape[0], problem.n_z), np.nan)
        for i, t in enumerate(theta):
            sol = daqp.solve(t)
            if not sol.solved:
                failures += not sol.infeasible
                infeasible += sol.infeasible
                clarabel = clarabel or mpt.QPOracle(problem, "clarabel")
                sol = clarabel.solve(t)
            if sol.solved:
                z_qp[i] = sol.z
        e = np.max(np.abs(z_own[ok] - z_qp), axis=1)
        err[ok] = np.where(np.isnan(e), np.inf, e)
    wrong = err > tol
    return {
        "regions": int(len(radii)),
        "empty_or_flat": int(np.count_nonzero(radii <= 0)),
        "radius_below_1e-6": int(np.count_nonzero(radii < 1e-6)),
        "daqp_failures_at_centre": failures,
        "daqp_infeasible_at_centre": infeasible,
        "wrong_at_centre": int(wrong.sum()),
        "max_error_at_centre": float(np.max(err[ok & ~wrong], initial=0.0)),
        "wrong_indices": np.flatnonzero(wrong)[:20].tolist(),
        "wrong_radii": radii[wrong][:20].tolist(),
        "wrong_errors": [e if np.isfinite(e) else None for e in err[wrong][:20].tolist()],
    }


def mpt_centres(partition: mpt.Partition) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chebyshev centres (original coordinates), radii (unit box) and each region's own law at its centre."""
    n = len(partition)
    if n == 0:
        return np.zeros((0, partition.problem.n_theta)), np.zeros(0), np.zeros((0, partition.problem.n_z))
    centres = partition.normalization.from_unit(np.asarray(partition.centres_unit))
    return centres, np.asarray(partition.radii), partition.evaluate_in(np.arange(n), centres)


def agreement(mpt_res: dict, pp_res: dict, z_mpt: np.ndarray, z_qp: np.ndarray, tol: float) -> dict:
    """Compare mpt and PPOPT with each other and with the online QP; list every disagreement found."""
    out = {"mpt_vs_qp": compare(z_mpt, z_qp)}
    z_pp = pp_res.get("z")
    if z_pp is not None:
        out["ppopt_vs_qp"] = compare(z_pp, z_qp)
        out["mpt_vs_ppopt"] = compare(z_mpt, z_pp)
    out["issues"] = find_issues(mpt_res, pp_res, out, tol)
    out["agree"] = not out["issues"]
    return out


def find_issues(mpt_res: dict, pp_res: dict, ag: dict, tol: float) -> list[str]:
    """Disagreements from the stored comparisons; holes count only against a solver that claims to be done."""
    issues = []
    for who, res, key in (("mpt", mpt_res, "mpt_vs_qp"), ("PPOPT", pp_res, "ppopt_vs_qp")):
        cmp_qp = ag.get(key)
        if cmp_qp is None:
            continue
        if cmp_qp["max_diff"] > tol:
            issues.append(f"{who} differs from the online QP by {cmp_qp['max_diff']:.2g}")
        if res.get("status") == "SOLVED" and cmp_qp["only_second"]:
            issues.append(f"{who} has holes ({cmp_qp['only_second']} feasible samples in no region)")
        if cmp_qp["only_first"]:
            issues.append(f"{who} has {cmp_qp['only_first']} samples located although the online QP is infeasible")
        cc = res.get("centre_check")
        if cc and cc["wrong_at_centre"]:
            issues.append(f"{who}: {cc['wrong_at_centre']} of {cc['regions']} regions have a law that is wrong at their "
                          f"own Chebyshev centre")  # fmt: skip
    if "mpt_vs_ppopt" in ag and ag["mpt_vs_ppopt"]["max_diff"] > tol:
        issues.append(f"mpt and PPOPT optimisers differ by {ag['mpt_vs_ppopt']['max_diff']:.2g}")
    if pp_res.get("status") == "SOLVED" and mpt_res["status"] == "SOLVED" and pp_res["regions"] != mpt_res["regions"]:
        issues.append(f"region counts differ (mpt {mpt_res['regions']}, PPOPT {pp_res['regions']})")
    return issues


# ----------------------------------------------------------------------------- report
def fmt(x: float, spec: str = ".3g") -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def bound(res: dict) -> str:
    """'>' marks PPOPT totals that are lower bounds (it did not finish)."""
    return "" if res.get("status") == "SOLVED" else ">"


MPT_COLUMNS = ("problem", "n_z", "m", "n_theta", "mpt regions", "mpt s", "mpt s/region", "mpt status")
PPOPT_COLUMNS = ("PPOPT algorithm", "PPOPT regions", "PPOPT s", "PPOPT s/region", "PPOPT status", "s/region ratio",
                 "time ratio")  # fmt: skip


def coverage_note(row: dict) -> list[str]:
    """For a partition mpt did not finish: how many feasible samples its regions already hold."""
    cmp_qp = row.get("agreement", {}).get("mpt_vs_qp")
    if row["mpt"]["status"] == "SOLVED" or not cmp_qp:
        return []
    feasible = cmp_qp["both"] + cmp_qp["only_second"]
    return [f"partial: {cmp_qp['both']} of {feasible} feasible samples in a region"]


def markdown_table(rows: list[dict]) -> str:
    """One line per problem (and PPOPT algorithm); the PPOPT columns only if some row has PPOPT."""
    with_pp = any(r.get("ppopt") for r in rows)
    columns = (*MPT_COLUMNS, *(PPOPT_COLUMNS if with_pp else ()), "agree", "notes")
    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    for r in rows:
        m, pp, ag = r["mpt"], r.get("ppopt"), r.get("agreement", {})
        cells = [r["name"], r["n_z"], r["m"], r["n_theta"], m["regions"], fmt(m["time"]), fmt(m["s_per_region"]),
                 m["status"]]  # fmt: skip
        if pp:
            cells += [r["algorithm"], pp["regions"], bound(pp) + fmt(pp["time"]), fmt(pp["s_per_region"]), pp["status"],
                      fmt(r["s_per_region_ratio"]), bound(pp) + fmt(r["time_ratio"])]  # fmt: skip
        elif with_pp:
            cells += ["-"] * len(PPOPT_COLUMNS)
        cells += ["yes" if ag.get("agree") else "**no**", "; ".join([*ag.get("issues", []), *coverage_note(r)])]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines)


def family_totals(rows: list[dict]) -> list[dict]:
    """Per family and PPOPT algorithm: totals over all problems and over those both solvers finished."""
    out = []
    for key in sorted({(r["family"], r.get("algorithm")) for r in rows}, key=str):
        sel = [r for r in rows if (r["family"], r.get("algorithm")) == key]
        t = {"family": key[0], "algorithm": key[1], "problems": len(sel),
             "mpt_time": sum(r["mpt"]["time"] for r in sel), "mpt_regions": sum(r["mpt"]["regions"] for r in sel),
             "mpt_unsolved": sum(r["mpt"]["status"] != "SOLVED" for r in sel),
             "disagreements": sum(not r.get("agreement", {}).get("agree", True) for r in sel)}  # fmt: skip
        with_pp = [r for r in sel if r.get("ppopt")]
        if with_pp:
            done = [r for r in with_pp if r["ppopt"]["status"] == "SOLVED" and r["mpt"]["status"] == "SOLVED"]
            t.update(
                ppopt_time_lower_bound=sum(r["ppopt"]["time"] for r in with_pp),
                ppopt_regions=sum(r["ppopt"]["regions"] for r in with_pp),
                ppopt_unfinished=len(with_pp) - sum(r["ppopt"]["status"] == "SOLVED" for r in with_pp),
                finished_by_both=len(done),
                mpt_time_finished=sum(r["mpt"]["time"] for r in done),
                ppopt_time_finished=sum(r["ppopt"]["time"] for r in done),
            )
            if not done:
                t.update(mpt_time_finished=math.nan, ppopt_time_finished=math.nan)
            t["time_ratio_finished"] = ratio(t["ppopt_time_finished"], t["mpt_time_finished"])
            t["time_ratio_all_lower_bound"] = ratio(t["ppopt_time_lower_bound"], t["mpt_time"])
            t["s_per_region_ratio_all"] = ratio(per_region(t["ppopt_time_lower_bound"], t["ppopt_regions"]),
                                                per_region(t["mpt_time"], t["mpt_regions"]))  # fmt: skip
        out.append(t)
    return out


def totals_table(totals: list[dict]) -> str:
    head = ("| family | PPOPT algorithm | problems | mpt total s | mpt regions | mpt unfinished | PPOPT total s "
            "(unfinished at their limit) | PPOPT regions | PPOPT unfinished | finished by both | mpt s on those | "
            "PPOPT s on those | time ratio on those | s/region ratio (all) | disagreements |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for t in totals:
        lines.append("| " + " | ".join(str(c) for c in [
            t["family"], t["algorithm"] or "-", t["problems"], fmt(t["mpt_time"], ".4g"), t["mpt_regions"],
            t["mpt_unsolved"], fmt(t.get("ppopt_time_lower_bound"), ".4g"), t.get("ppopt_regions", "-"),
            t.get("ppopt_unfinished", "-"), t.get("finished_by_both", "-"), fmt(t.get("mpt_time_finished"), ".4g"),
            fmt(t.get("ppopt_time_finished"), ".4g"), fmt(t.get("time_ratio_finished"), ".3g"),
            fmt(t.get("s_per_region_ratio_all"), ".3g"), t["disagreements"]]) + " |")  # fmt: skip
    return "\n".join(lines)


def environment() -> dict:
    def cmd(*c: str) -> str:
        try:
            return subprocess.run(c, capture_output=True, text=True, check=False).stdout.strip()
        except OSError:
            return ""

    root = Path(__file__).resolve().parents[1]
    model = next((ln.split(":", 1)[1].strip() for ln in cmd("lscpu").splitlines() if ln.startswith("Model name")), "")
    try:
        from importlib.metadata import version

        ppopt_version = version("ppopt")
    except Exception:  # noqa: BLE001 - PPOPT is optional (--no-ppopt)
        ppopt_version = None
    mpt_dir = Path(mpt.__file__).resolve().parent
    digest = hashlib.sha256()
    for f in sorted([*mpt_dir.glob("*.py"), *mpt_dir.glob("_native/*.[ch]")]):
        digest.update(f.name.encode() + f.read_bytes())
    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": cmd("git", "-C", str(root), "rev-parse", "--short", "HEAD"),
        "dirty_mpt_src": (cmd("git", "-C", str(root), "status", "--porcelain", "--", "mpt", "src")
                          if mpt_dir.is_relative_to(root) else f"n/a: mpt imported from {mpt_dir}"),
        "mpt_path": str(mpt_dir),
        "mpt_sources_sha256": digest.hexdigest()[:16],
        "load_average_at_start": os.getloadavg(),
        "cpu": model,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "ppopt": ppopt_version,
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


# ----------------------------------------------------------------------------- main
def run_case(case: Case, args: argparse.Namespace, algorithms: list[str], executor=None) -> list[dict]:
    p = case.problem
    mpt_res, partition = run_mpt(p, args.mpt_time_limit, executor)
    mpt_res["jobs"] = args.mpt_jobs
    points = sample_points(case, args.n_check)
    z_mpt = partition.evaluate(points)
    z_qp = online_qp(p, points)
    if args.check_centres:
        mpt_res["centre_check"] = centre_check(p, *mpt_centres(partition), args.agree_tol)
    base = {"family": case.family, "name": case.name, "n_z": p.n_z, "m": p.n_constraints, "n_theta": p.n_theta,
            "mpt": mpt_res, "load_average": os.getloadavg()}  # fmt: skip
    if args.no_ppopt:
        return [{**base, "agreement": agreement(mpt_res, {"status": "-"}, z_mpt, z_qp, args.agree_tol)}]
    rows = []
    for algorithm in algorithms:
        pp = run_ppopt(p, algorithm, args.ppopt_qp, args.ppopt_time_limit, points, args.check_centres)
        if "centres" in pp:
            pp["centre_check"] = centre_check(p, pp.pop("centres"), pp.pop("radii"), pp.pop("z_centres"), args.agree_tol)
        ag = agreement(mpt_res, pp, z_mpt, z_qp, args.agree_tol)
        pp.pop("z", None)
        rows.append({**base, "algorithm": algorithm, "ppopt": pp, "agreement": ag,
                     "s_per_region_ratio": ratio(pp["s_per_region"], mpt_res["s_per_region"]),
                     "time_ratio": ratio(pp["time"], mpt_res["time"])})  # fmt: skip
    return rows


def progress_line(row: dict) -> str:
    m, pp = row["mpt"], row.get("ppopt")
    text = f"{row['name']:>24}  mpt {m['regions']:>6} regions {m['time']:9.3f} s {m['status']}"
    if pp:
        text += (f" | PPOPT[{row['algorithm']}] {pp['regions']:>6} regions {pp['time']:9.3f} s {pp['status']}"
                 f" | s/region x{fmt(row['s_per_region_ratio'], '.0f')}")  # fmt: skip
    issues = row["agreement"]["issues"]
    text += "".join(f" | {note}" for note in coverage_note(row))
    return text + (f" | DISAGREE: {'; '.join(issues)}" if issues else " | agree")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--problems", default="di,hard-axes,random",
                    help=f"comma-separated families from {sorted(FAMILIES)} or 'all' (default: %(default)s)")
    ap.add_argument("--mpt-time-limit", type=float, default=100.0, help="mpt time limit per problem, s (default 100)")
    ap.add_argument("--mpt-jobs", type=int, default=1,
                    help="worker processes of mpt's exploration (a process pool as solve_mpqp's executor; default 1: none)")
    ap.add_argument("--ppopt-time-limit", type=float, default=100.0, help="PPOPT time limit per problem, s (default 100)")
    ap.add_argument("--ppopt-algorithm", default="combinatorial_graph",
                    help="PPOPT mpqp_algorithm name(s), comma-separated (default: %(default)s)")
    ap.add_argument("--ppopt-qp", default="daqp", choices=("daqp", "gurobi", "quadprog"),
                    help="PPOPT's QP backend; its LPs always use Gurobi (default: %(default)s)")
    ap.add_argument("--no-ppopt", action="store_true", help="run mpt only")
    ap.add_argument("--cdc-subset", default=None, help="indices of the CDC problems, e.g. '0-19' or '0,5,7' (default: all)")
    ap.add_argument("--names", default=None,
                    help="run only problems whose name contains one of these comma-separated strings")
    ap.add_argument("--no-check-centres", dest="check_centres", action="store_false",
                    help="skip evaluating every region's law at its Chebyshev centre against the online QP")
    ap.add_argument("--cdc-path", type=Path, default=CDC_PATH, help="the CDC 2024 test_set.mat")
    ap.add_argument("--n-check", type=int, default=300, help="sampled parameters for the agreement check (default 300)")
    ap.add_argument("--agree-tol", type=float, default=1e-6, help="max |z difference| for agreement (default 1e-6)")
    ap.add_argument("--out", type=Path, default=None, help="write all results as JSON here")
    ap.add_argument("--markdown", type=Path, default=None, help="write the result tables as Markdown here")
    ap.add_argument("--report-from", type=Path, nargs="+", default=None, metavar="JSON",
                    help="solve nothing: rebuild the tables (and --markdown) from the JSON of earlier runs")
    args = ap.parse_args(argv)
    names = list(FAMILIES) if args.problems == "all" else [s.strip() for s in args.problems.split(",") if s.strip()]
    unknown = sorted(set(names) - set(FAMILIES))
    if unknown:
        ap.error(f"unknown problem families {unknown}; choose from {sorted(FAMILIES)} or 'all'")
    if args.mpt_jobs < 1:
        ap.error(f"--mpt-jobs must be >= 1; got {args.mpt_jobs}")
    args.families = names
    return args


def write_json(path: Path | None, env: dict, rows: list[dict], totals: list[dict] | None = None) -> None:
    if path is not None:
        payload = {"environment": env, "rows": rows, "totals": totals if totals is not None else family_totals(rows)}
        path.write_text(json.dumps(payload, indent=1, default=float))


def report_from(args: argparse.Namespace) -> int:
    """Tables of earlier runs, with the disagreements re-derived from their stored comparisons."""
    runs = [json.loads(path.read_text()) for path in args.report_from]
    rows = [row for run in runs for row in run["rows"]]
    for row in rows:
        ag = row["agreement"]
        ag["issues"] = find_issues(row["mpt"], row.get("ppopt") or {"status": "-"}, ag, args.agree_tol)
        ag["agree"] = not ag["issues"]
    tables = markdown_table(rows) + "\n\n" + totals_table(family_totals(rows))
    print(tables)
    if args.markdown:
        sources = "; ".join(f"`{r['environment']['command']}` (commit {r['environment']['commit']}, "
                            f"{r['environment']['wall_time']:.0f} s)" for r in runs)  # fmt: skip
        args.markdown.write_text(f"From: {sources}\n\n{tables}\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.report_from:
        return report_from(args)
    algorithms = [] if args.no_ppopt else [a.strip() for a in args.ppopt_algorithm.split(",") if a.strip()]
    if algorithms:
        from ppopt.mp_solvers.solve_mpqp import mpqp_algorithm

        bad = [a for a in algorithms if a not in mpqp_algorithm.__members__]
        if bad:
            raise SystemExit(f"--ppopt-algorithm: unknown {bad}; PPOPT has {list(mpqp_algorithm.__members__)}")
    env = environment()
    print(f"# {env['command']}\n# commit {env['commit']}, mpt from {env['mpt_path']} (sources {env['mpt_sources_sha256']}), "
          f"{env['cpu']}, {env['cores']} cores, load {env['load_average_at_start'][0]:.1f}, PPOPT {env['ppopt']}",
          flush=True)  # fmt: skip
    t_start = time.perf_counter()
    warm_up_mpt()
    rows: list[dict] = []
    with contextlib.ExitStack() as stack:
        executor = stack.enter_context(ProcessPoolExecutor(args.mpt_jobs)) if args.mpt_jobs > 1 else None
        for family in args.families:
            for case in FAMILIES[family](args):
                if args.names and not any(key in case.name for key in args.names.split(",")):
                    continue
                for row in run_case(case, args, algorithms, executor):
                    rows.append(row)
                    print(progress_line(row), flush=True)
                env["wall_time"] = time.perf_counter() - t_start
                write_json(args.out, env, rows)  # after every problem, so a long run that is stopped keeps its results
    totals = family_totals(rows)
    tables = markdown_table(rows) + "\n\n" + totals_table(totals)
    print("\n" + tables + f"\n\nwall time of the run: {env['wall_time']:.1f} s")
    write_json(args.out, env, rows, totals)
    if args.markdown:
        args.markdown.write_text(f"Command: `{env['command']}` (commit {env['commit']}, run {env['started']}, "
                                 f"{env['wall_time']:.0f} s)\n\n{tables}\n")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
