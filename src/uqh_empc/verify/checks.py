"""The equivalence, KKT and closed-loop checks of :mod:`uqh_empc.verify`, per controller and per set."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mpt import table_contract as contract
from mpt.check import kkt_residual
from mpt.oracle import QPOracle
from mpt.problem import MPQP
from uqh_empc.verify.coverage import Progress, _Geometry, check_coverage, chebyshev_centres
from uqh_empc.verify.report import (
    CLOSED_LOOP_SCENARIOS,
    CLOSED_LOOP_SEED,
    MAX_LISTED,
    TOLERANCES,
    ControllerReport,
    Failure,
    VerifyReport,
    VerifyTolerances,
    _num,
    _theta_tuple,
)

__all__ = ["ORACLES", "DEFAULT_SAMPLES", "NEAR_FACET_SHARE", "Oracle", "verify_controller", "verify_tables",
           "closed_loop_parameters"]  # fmt: skip

ORACLES = ("osqp", "clarabel", "daqp")
"""``osqp``: :class:`uqh_empc.online.OnlineMPC` (the project's reference); ``clarabel``, ``daqp``:
:class:`mpt.oracle.QPOracle` on the same condensed QP."""

DEFAULT_SAMPLES = 10_000
"""Sampled parameters per controller."""

NEAR_FACET_SHARE = 0.25
"""Share of the samples placed in pairs next to facet centres (the rest is uniform in the box)."""


class Oracle:
    """The full optimiser of one mode's condensed QP at single parameters.

    Parameters
    ----------
    config : Config
    loop : {"attitude", "altitude"}
    mode : int
    method : {"osqp", "clarabel", "daqp"}
        ``osqp``: :class:`uqh_empc.online.OnlineMPC` (eps 1e-9, polishing, the KKT-verified
        refinement where polishing fails); ``daqp``, ``clarabel``: :class:`mpt.oracle.QPOracle`
        on ``problem`` (whose Clarabel answers are KKT-verified active-set refinements,
        :func:`mpt.refine.refine`; unverified answers are no verdict).

    Attributes
    ----------
    problem : mpt.MPQP
    n_u : int
    """

    def __init__(self, config, loop: str, mode: int, method: str = "osqp") -> None:
        if method not in ORACLES:
            raise ValueError(f"oracle must be one of {', '.join(ORACLES)}; got {method!r}")
        from uqh_empc.mpc import condense

        self.method = method
        self.problem, layout = condense(config, loop, mode)
        self.n_u = layout.n_u
        if method == "osqp":
            from uqh_empc.online import OnlineMPC

            self._online = OnlineMPC(config, loop, mode)
        else:
            self._qp = QPOracle(self.problem, method)

    def solve(self, theta: np.ndarray) -> np.ndarray | None:
        """The optimiser ``z*`` ``(n_z,)`` at ``theta`` ``(n_theta,)``, or None without an accepted solution."""
        if self.method == "osqp":
            from uqh_empc.online import OnlineStatus

            sol = self._online.solve(theta)
            return np.array(sol.z) if sol.status == OnlineStatus.SOLVED else None
        sol = self._qp.solve(theta)
        return np.array(sol.z) if sol.solved else None


# ------------------------------------------------------------------------------------------
# one controller


def _referee_of(oracle: str, referee: str | None) -> str | None:
    """The referee of ``oracle``: ``"auto"`` is DAQP (exact), or OSQP when the oracle is DAQP."""
    if referee is None or referee == "none":
        return None
    if referee == "auto":
        return "daqp" if oracle != "daqp" else "osqp"
    if referee not in ORACLES:
        raise ValueError(f"referee must be 'auto', 'none' or one of {', '.join(ORACLES)}; got {referee!r}")
    return None if referee == oracle else referee


class _Judge:
    """The oracle and its referee at a batch of parameters (see :func:`verify_controller`)."""

    def __init__(self, table_set, loop: str, mode: int, oracle: str, referee: str | None, tol: VerifyTolerances) -> None:
        self.primary = Oracle(table_set.config, loop, mode, oracle)
        self.problem = self.primary.problem
        self.n_u = self.primary.n_u
        self._config, self._loop, self._mode = table_set.config, loop, mode
        self.referee_name = referee
        self._referee: Oracle | None = None
        self.tol = tol

    @property
    def referee(self) -> Oracle | None:
        if self._referee is None and self.referee_name is not None:
            self._referee = Oracle(self._config, self._loop, self._mode, self.referee_name)
        return self._referee

    def first_moves(self, theta: np.ndarray, du0: np.ndarray, ok: np.ndarray, scale: np.ndarray,
                    progress: Progress | None, name: str, stage: str) -> dict[str, np.ndarray]:  # fmt: skip
        """Errors of the table's first moves ``du0`` (P, n_u) at ``theta`` (P, n), where ``ok``.

        Returns ``err`` (the table's error: against the oracle, or against the referee where the
        referee agrees with the table and the oracle does not), ``oracle_err`` (against the
        oracle alone, NaN where it gave no solution), ``answered`` (some solution accepted) and
        ``disputed`` (the oracle failed or disagreed, the referee agreed with the table).
        """
        P = theta.shape[0]
        err = np.zeros(P)
        oracle_err = np.full(P, np.nan)
        answered = np.zeros(P, dtype=bool)
        disputed = np.zeros(P, dtype=bool)
        step = max(1, P // 100)
        for i in range(P):
            if progress is not None and i % step == 0:
                progress(name, stage, i, P)
            if not ok[i]:
                continue
            z = self.primary.solve(theta[i])
            e_p = float(np.max(np.abs(du0[i] - z[: self.n_u]) / scale)) if z is not None else math.nan
            oracle_err[i] = e_p
            if z is not None and e_p <= self.tol.referee_share * self.tol.error:
                err[i], answered[i] = e_p, True
                continue
            z_r = self.referee.solve(theta[i]) if self.referee is not None else None
            e_r = float(np.max(np.abs(du0[i] - z_r[: self.n_u]) / scale)) if z_r is not None else math.nan
            if z is not None or z_r is not None:
                err[i], answered[i] = float(np.nanmin([e_p, e_r])), True
                disputed[i] = not (z is not None and e_p <= self.tol.error) and e_r <= self.tol.error
        if progress is not None:
            progress(name, stage, P, P)
        return {"err": err, "oracle_err": oracle_err, "answered": answered, "disputed": disputed}


def _grouped(check: str, name: str, err: np.ndarray, bad: np.ndarray, regions: np.ndarray, theta: np.ndarray,
             detail: str) -> list[Failure]:  # fmt: skip
    """One failure per region (its worst sample; every sample in no region), worst first."""
    idx = np.flatnonzero(bad)
    if idx.size == 0:
        return []
    order = idx[np.argsort(-err[idx], kind="stable")]
    seen: set[int] = set()
    out = []
    for i in order:
        reg = int(regions[i])
        if reg >= 0 and reg in seen:
            continue
        seen.add(reg)
        out.append(Failure(check, name, reg if reg >= 0 else None, _theta_tuple(theta[i]), _num(err[i]), detail))
        if len(out) >= MAX_LISTED:
            break
    return out


def _evaluate(table_set, loop: str, mode: int, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runtime evaluator at ``theta`` (P, n): first moves (P, n_u) and the OK mask (P,)."""
    from uqh_empc.runtime.status import Status

    ev = table_set.evaluate_batch(loop, mode, theta)
    return ev.du0, ev.status == int(Status.OK)


def _regions(g: _Geometry, table, theta: np.ndarray, ok: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    """The region the search tree finds for the ``wanted`` parameters that evaluated OK (-1 elsewhere),
    in the stored table that serves ``table``."""
    regions = np.full(theta.shape[0], -1, dtype=np.int64)
    idx = np.flatnonzero(wanted & ok)
    if idx.size:
        regions[idx] = g.table.walk(_stored_unit(table, theta[idx]))
    return regions


def _stored_unit(table, theta: np.ndarray) -> np.ndarray:
    """Parameters of ``table`` (P, n) as normalised points of the stored table that serves it, in its domain."""
    return table.stored_unit(table.unit(np.atleast_2d(theta)))[1]


def _stored_geometry(table) -> tuple[_Geometry, Any]:
    """The geometry of the stored table that serves ``table`` (its regions cut by its fundamental
    domain), and that stored table; a laws view of an active-set table's arrays (both are stored)."""
    from uqh_empc.runtime.tables import ControllerTable

    stored, _ = table.stored_unit(np.zeros((1, table.n_theta)))
    laws = stored
    if stored.representation != "laws":
        laws = ControllerTable(stored.loop, stored.mode, stored.arrays, stored.box_tolerance, stored.file,
                               domain=stored.domain)  # fmt: skip
    return _Geometry(laws), stored


def _kkt_at(problem: MPQP, theta: np.ndarray, z: np.ndarray, tol: VerifyTolerances) -> float:
    """:func:`mpt.check.kkt_residual` of ``z`` with multipliers fitted (NNLS) on its nearly active rows."""
    from scipy.optimize import nnls

    q = problem.f + problem.F @ theta
    rhs = problem.w + problem.S @ theta
    slack = rhs - problem.G @ z
    row_scale = 1.0 + np.abs(rhs) + np.abs(problem.G) @ np.abs(z)
    cand = np.flatnonzero(slack / row_scale <= tol.active)
    lam = np.zeros(0)
    if cand.size:
        lam, _ = nnls(problem.G[cand].T, -(problem.H @ z + q))
    carry = lam > 0.0
    return kkt_residual(problem, theta, z, tuple(int(i) for i in cand[carry]), lam[carry])


def _kkt(table, g: _Geometry, judge: _Judge, centres: np.ndarray, radii: np.ndarray, tol: VerifyTolerances,
         progress: Progress | None, name: str) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """KKT residual at each region's centre with the table's first move (NaN: thin region or no answer).

    The first move is completed by the oracle's other components, and where that residual
    exceeds the tolerance by the referee's too; the smaller residual counts (either completion
    that satisfies the KKT conditions certifies the stored first move).
    """
    res = np.full(g.N, np.nan)
    no_answer = np.zeros(g.N, dtype=bool)
    step = max(1, g.N // 100)
    for r in range(g.N):
        if progress is not None and r % step == 0:
            progress(name, "kkt", r, g.N)
        if not radii[r] >= tol.min_radius:
            continue
        t = centres[r]
        theta = g.theta(t)
        du0 = table.laws_at(np.array([r]), t[None, :])[0]
        best = math.inf
        for source in (judge.primary, judge.referee):
            if source is None or best <= tol.referee_share * tol.kkt:
                continue
            z = source.solve(theta)
            if z is None:
                continue
            z = z.copy()
            z[: judge.n_u] = du0
            best = min(best, _kkt_at(judge.problem, theta, z, tol))
        if math.isfinite(best):
            res[r] = best
        else:
            no_answer[r] = True
    if progress is not None:
        progress(name, "kkt", g.N, g.N)
    return res, no_answer


def verify_controller(
    table_set,
    loop: str,
    mode: int,
    oracle: str = "osqp",
    samples: int = DEFAULT_SAMPLES,
    rng: np.random.Generator | None = None,
    closed_loop_theta: np.ndarray | None = None,
    tolerances: VerifyTolerances = TOLERANCES,
    progress: Progress | None = None,
    referee: str | None = "auto",
    shared: dict | None = None,
) -> ControllerReport:
    """Verify one controller of a table set (the four checks of the module docstring).

    A mapped controller (the image of its orbit's representative) is checked at its own samples
    against its own QP; its regions are its representative's, whose coverage and KKT checks count
    once, in the representative's report (the near-facet samples are the representative's facet
    points mapped to the mode).

    Parameters
    ----------
    table_set : uqh_empc.runtime.TableSet
    loop : {"attitude", "altitude"}
    mode : int
    oracle : {"osqp", "clarabel", "daqp"}
    samples : int
        Sampled parameters (>= 1), of which about :data:`NEAR_FACET_SHARE` next to facets.
    rng : numpy.random.Generator, optional
        Source of the samples (default: ``default_rng(0)``).
    closed_loop_theta : (P, n_theta) ndarray, optional
        Parameters visited in closed loop in this mode (None: the closed-loop check is skipped).
    tolerances : VerifyTolerances
    progress : callable, optional
        ``progress(controller, stage, done, total)``.
    referee : {"auto", "none", "osqp", "clarabel", "daqp"}
        Where the oracle gives no solution or disagrees with the table, the referee solves
        again; if it agrees with the table the sample is a *dispute* (charged to the oracle,
        counted, not a failure). ``"auto"``: DAQP, or OSQP for the DAQP oracle.
    shared : dict, optional
        Results of the stored tables' geometric checks, reused across the controllers they serve.

    Returns
    -------
    ControllerReport
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer; got {samples!r}")
    if not isinstance(tolerances, VerifyTolerances):
        raise TypeError(f"tolerances must be a VerifyTolerances; got {type(tolerances).__name__}")
    name = f"{loop}-{mode}"
    rng = np.random.default_rng(0) if rng is None else rng
    tol = tolerances
    table = table_set.controller(loop, mode)
    a = table.arrays
    seconds: dict[str, float] = {}
    failures: list[Failure] = []
    counted = 0
    t0 = time.perf_counter()
    judge = _Judge(table_set, loop, mode, oracle, _referee_of(oracle, referee), tol)
    problem = judge.problem
    box_matches = bool(np.array_equal(problem.theta_lo, a["theta_lo"]) and np.array_equal(problem.theta_hi, a["theta_hi"]))
    if not box_matches:
        failures.append(Failure("box", name, None, None, None,
                                "the table's parameter box differs from the condensed problem's (another configuration?)"))  # fmt: skip
        counted += 1
    scale = a["u_max"] - a["u_min"]
    shared = {} if shared is None else shared
    g, stored = _stored_geometry(table)
    key = (stored.loop, stored.mode)
    mapped = stored is not table  # its regions are its representative's: checked there, once
    if key not in shared:
        centres, radii = chebyshev_centres(g)
        shared[key] = {"centres": (centres, radii)}
    centres, radii = shared[key]["centres"]
    seconds["setup"] = time.perf_counter() - t0

    # 2. coverage (first: its facet points seed the near-facet samples)
    t1 = time.perf_counter()
    if "cover" not in shared[key]:
        shared[key]["cover"] = check_coverage(g, tol, f"{stored.loop}-{stored.mode}", progress, centres=(centres, radii))
    cover = shared[key]["cover"]
    if not mapped:
        failures.extend(cover.failures)
        counted += cover.n_failures
    seconds["coverage"] = time.perf_counter() - t1

    # 1. sampled equivalence, holes, overlaps
    t2 = time.perf_counter()
    n_pairs = min(cover.centres.shape[0], int(samples * NEAR_FACET_SHARE) // 2)
    uniform = rng.uniform(a["theta_lo"], a["theta_hi"], size=(samples - 2 * n_pairs, table.n_theta))
    pick = rng.choice(cover.centres.shape[0], size=n_pairs, replace=False) if n_pairs else np.zeros(0, dtype=np.int64)
    c, nrm = cover.centres[pick], cover.normals[pick]
    near_t = np.clip(np.vstack([c - tol.near_facet * nrm, c + tol.near_facet * nrm]), -1.0, 1.0)
    if mapped:  # the representative's facet points, mapped to this mode (theta_mode = T theta_rep)
        near_t = contract.apply_elements(near_t, np.zeros(near_t.shape[0], dtype=np.int64), table.theta_perm,
                                         table.theta_sign)  # fmt: skip
    theta = np.vstack([uniform, table.arrays["center"] + near_t / table.arrays["inv_scale"]]) if n_pairs else uniform
    du0, ok = _evaluate(table_set, loop, mode, theta)
    res = judge.first_moves(theta, du0, ok, scale, progress, name, "samples")
    err, answered, disputed = res["err"], res["answered"], res["disputed"]
    first, inner = g.locate(_stored_unit(table, theta), tol.facet)
    holes, overlaps, bad = first < 0, inner >= 2, err > tol.error
    no_answer = ok & ~answered
    worst = int(np.argmax(err)) if err.size else -1
    wanted = bad | no_answer
    if worst >= 0:
        wanted[worst] = True
    regions = _regions(g, table, theta, ok, wanted)  # attribution of the failures (and of the worst sample)
    failures += _grouped("equivalence", name, err, bad, regions, theta, "|du0 error| / input range")
    failures += _grouped("evaluator", name, np.ones(theta.shape[0]), ~ok, regions, theta, "no first move inside the box")
    failures += _grouped("hole", name, np.ones(theta.shape[0]), holes, first, theta, "sample in no region")
    failures += _grouped("overlap", name, inner.astype(float), overlaps, first, theta, "sample inside several regions")
    failures += _grouped("oracle", name, np.ones(theta.shape[0]), no_answer, regions, theta, "no oracle gave a solution")
    counted += int(bad.sum() + (~ok).sum() + holes.sum() + overlaps.sum())
    oracle_fail = int(no_answer.sum())
    n_disputed = int(disputed.sum())
    oracle_err = res["oracle_err"]
    seconds["samples"] = time.perf_counter() - t2

    # 3. KKT at the Chebyshev centres (of a stored table: a mapped one's are its representative's)
    t3 = time.perf_counter()
    if mapped:
        kkt, kkt_none = np.full(g.N, np.nan), np.zeros(g.N, dtype=bool)
    else:
        kkt, kkt_none = _kkt(g.table, g, judge, centres, radii, tol, progress, name)
    oracle_fail += int(kkt_none.sum())
    failures += _grouped("oracle", name, np.ones(g.N), kkt_none, np.arange(g.N), g.theta(centres),
                         "no oracle gave a solution at the region's centre")  # fmt: skip
    thin = int(np.count_nonzero(~(radii >= tol.min_radius)))
    checked = np.isfinite(kkt)
    kkt_bad = checked & (kkt > tol.kkt)
    kkt_vals = np.where(checked, kkt, -np.inf)
    failures += _grouped("kkt", name, kkt_vals, kkt_bad, np.arange(g.N), g.theta(centres),
                         "scaled KKT residual at the centre")  # fmt: skip
    counted += int(kkt_bad.sum())
    max_kkt = float(kkt[checked].max()) if checked.any() else 0.0
    worst_kkt = int(np.argmax(kkt_vals)) if checked.any() else None
    seconds["kkt"] = time.perf_counter() - t3

    # 4. closed loop
    cl_points = cl_max = cl_worst = None
    if closed_loop_theta is not None:
        t4 = time.perf_counter()
        raw = np.asarray(closed_loop_theta, dtype=float).reshape(-1, table.n_theta)
        cl_theta = np.clip(raw, a["theta_lo"], a["theta_hi"])  # what the controller evaluates
        cl_points, cl_max = int(cl_theta.shape[0]), 0.0
        if cl_points:
            cl_du0, cl_ok = _evaluate(table_set, loop, mode, cl_theta)
            cl = judge.first_moves(cl_theta, cl_du0, cl_ok, scale, progress, name, "closed-loop")
            cl_bad = cl["err"] > tol.error
            cl_none = cl_ok & ~cl["answered"]
            cl_regions = _regions(g, table, cl_theta, cl_ok, cl_bad | cl_none)
            failures += _grouped("closed-loop", name, cl["err"], cl_bad, cl_regions, cl_theta, "|du0 error| / input range")
            failures += _grouped("evaluator", name, np.ones(cl_points), ~cl_ok, cl_regions, cl_theta,
                                 "no first move at a closed-loop parameter")  # fmt: skip
            failures += _grouped("oracle", name, np.ones(cl_points), cl_none, cl_regions, cl_theta,
                                 "no oracle gave a solution (closed loop)")  # fmt: skip
            counted += int(cl_bad.sum() + (~cl_ok).sum())
            oracle_fail += int(cl_none.sum())
            n_disputed += int(cl["disputed"].sum())
            k = int(np.argmax(cl["err"]))
            cl_max, cl_worst = float(cl["err"][k]), _theta_tuple(cl_theta[k])
        seconds["closed_loop"] = time.perf_counter() - t4
    if oracle_fail > tol.oracle_failures:
        counted += oracle_fail
    seconds["total"] = time.perf_counter() - t0
    max_err = float(err.max()) if err.size else 0.0
    return ControllerReport(
        controller=name,
        regions=g.N,
        samples=int(theta.shape[0]),
        samples_near_facet=2 * n_pairs,
        max_error=max_err,
        p99_error=float(np.percentile(err, 99)) if err.size else 0.0,
        worst_theta=_theta_tuple(theta[worst]) if worst >= 0 else None,
        worst_region=int(regions[worst]) if worst >= 0 and regions[worst] >= 0 else None,
        oracle_max_error=float(np.nanmax(oracle_err)) if np.any(np.isfinite(oracle_err)) else None,
        disputed=n_disputed,
        holes=int(holes.sum()),
        overlaps=int(overlaps.sum()),
        evaluator_failures=int(ok.size - ok.sum()),
        facets=cover.facets,
        facet_pieces=cover.pieces,
        facet_failures=cover.n_failures,
        facet_slivers=cover.slivers,
        kkt_regions=int(checked.sum()),
        thin_regions=thin,
        max_kkt=max_kkt,
        worst_kkt_region=worst_kkt,
        closed_loop_points=cl_points,
        closed_loop_max_error=cl_max,
        closed_loop_worst_theta=cl_worst,
        oracle_failures=oracle_fail,
        box_matches=box_matches,
        failures=tuple(failures),
        n_failures=counted,
        seconds=seconds,
        passed=bool(counted == 0),
    )


# ------------------------------------------------------------------------------------------
# the closed loop and the whole set


def closed_loop_parameters(table_set, scenarios: Sequence = CLOSED_LOOP_SCENARIOS, seed: int = CLOSED_LOOP_SEED,
                           progress: Progress | None = None) -> dict[tuple[str, int], np.ndarray]:  # fmt: skip
    """Every parameter the explicit controller on ``table_set`` evaluates in the scenarios.

    Parameters
    ----------
    table_set : uqh_empc.runtime.TableSet
        Built from the seed configuration (the scenarios' configuration); any law source with
        its interface (e.g. :class:`uqh_empc.online_source.OnlineLawSource`) will do.
    scenarios : sequence of str or Scenario
    seed : int
    progress : callable, optional
        ``progress("closed-loop", "simulate", done, total)``.

    Returns
    -------
    dict
        ``(loop, mode) -> (P, n_theta)`` parameters before clipping, in tick order.

    Raises
    ------
    ValueError
        If the table set's configuration is not a scenario's.
    """
    from uqh_empc.sim.scenarios import simulate

    found: dict[tuple[str, int], list[np.ndarray]] = {}
    for i, name in enumerate(scenarios):
        if progress is not None:
            progress("closed-loop", "simulate", i, len(scenarios))
        log = simulate(name, "explicit", seed=seed, tables=table_set).log
        for loop, theta, modes in (("attitude", log.theta_att, log.mode_att), ("altitude", log.theta_alt, log.mode_alt)):
            live = (modes > 0) & np.all(np.isfinite(theta), axis=1)
            for j in np.unique(modes[live]):
                found.setdefault((loop, int(j)), []).append(theta[live & (modes == j)])
    if progress is not None:
        progress("closed-loop", "simulate", len(scenarios), len(scenarios))
    return {key: np.vstack(parts) for key, parts in found.items()}


def verify_tables(
    table_set,
    samples: int = DEFAULT_SAMPLES,
    oracle: str = "osqp",
    seed: int = 0,
    closed_loop: bool = True,
    controllers: Iterable[tuple[str, int]] | None = None,
    tolerances: VerifyTolerances = TOLERANCES,
    progress: Progress | None = None,
    on_done: Callable[[ControllerReport], None] | None = None,
    referee: str | None = "auto",
) -> VerifyReport:
    """Verify every controller of a table set (the checks of the module docstring).

    Parameters
    ----------
    table_set : uqh_empc.runtime.TableSet or path
    samples : int
        Sampled parameters per controller (>= 1).
    oracle : {"osqp", "clarabel", "daqp"}
    seed : int
        Seed of the samples (controller ``i`` of the set draws from the ``i``-th child of
        ``SeedSequence(seed)``, so a controller's samples do not depend on ``controllers``).
    closed_loop : bool
        Run the closed-loop check (skipped with a note for a non-seed configuration).
    controllers : iterable of (loop, mode), optional
        Verify only these (default: all).
    tolerances : VerifyTolerances
    progress : callable, optional
        ``progress(controller, stage, done, total)``.
    on_done : callable, optional
        Called with each :class:`ControllerReport` as it is finished.
    referee : {"auto", "none", "osqp", "clarabel", "daqp"}
        The second solver consulted where the oracle fails or disagrees with the table
        (see :func:`verify_controller`).

    Returns
    -------
    VerifyReport

    Raises
    ------
    ValueError
        On a bad ``samples``, ``seed`` or ``oracle``, or an unknown controller.
    """
    from uqh_empc.config import seed_config
    from uqh_empc.runtime.tables import TableSet, load_tables

    t0 = time.perf_counter()
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < 1:
        raise ValueError(f"samples must be a positive integer; got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    if oracle not in ORACLES:
        raise ValueError(f"oracle must be one of {', '.join(ORACLES)}; got {oracle!r}")
    referee_name = _referee_of(oracle, referee)
    if not isinstance(tolerances, VerifyTolerances):
        raise TypeError(f"tolerances must be a VerifyTolerances; got {type(tolerances).__name__}")
    if not isinstance(table_set, TableSet):
        table_set = load_tables(Path(table_set))
    every = list(table_set.controllers)
    chosen = every if controllers is None else [(str(l), int(m)) for l, m in controllers]
    for key in chosen:
        if key not in every:
            table_set.controller(*key)  # KeyError naming the known controllers
    cl_params = None
    note = None
    if closed_loop:
        if table_set.config != seed_config():
            note = ("skipped: the table set was not built from the seed configuration, "
                    "for which the scenarios S1-S5 are defined")  # fmt: skip
        else:
            cl_params = closed_loop_parameters(table_set, progress=progress)
    else:
        note = "skipped (not requested)"
    children = np.random.SeedSequence(int(seed)).spawn(len(every))
    reports = []
    shared: dict = {}
    for key in chosen:
        rng = np.random.default_rng(children[every.index(key)])
        cl = None if cl_params is None else cl_params.get(key, np.zeros((0, table_set.controller(*key).n_theta)))
        report = verify_controller(table_set, key[0], key[1], oracle, int(samples), rng, cl, tolerances, progress, referee,
                                   shared)  # fmt: skip
        reports.append(report)
        if on_done is not None:
            on_done(report)
    return VerifyReport(
        path=str(table_set.path),
        sha256=table_set.sha256,
        oracle=oracle,
        referee=referee_name,
        seed=int(seed),
        samples=int(samples),
        tolerances=tolerances,
        controllers=tuple(reports),
        closed_loop=cl_params is not None,
        closed_loop_note=note,
        wall_seconds=time.perf_counter() - t0,
        passed=all(r.passed for r in reports),
        representation=table_set.representation,
    )
