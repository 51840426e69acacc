"""Building the lookup tables of every controller of a configuration: :func:`build_table_set`.

Symmetry first (:func:`plan_controllers`): the modes of a loop whose mpQPs are images of each
other under signed permutations of the loop's axes (:func:`mpt.symmetry.find_orbits`) are
built once, by their orbit's representative, and every other mode stores only its model and
its map from the representative. Per representative (a pure function of the configuration,
run in any executor): condense -> exact mpQP solve -> sampled equivalence check against the
online QP -> first-move reduction (unique scalar laws per input, shared hyperplanes) -> the
regions meeting a fundamental domain of its stabiliser (:class:`mpt.symmetry.FundamentalDomain`)
-> the region search tree (:func:`mpt.kdtree.build_region_tree`) -> the arrays of both
representations (``docs/table-format.md``: ``laws`` and ``active-set``), checked on samples.

Builds run on the pinned BLAS kernels of :mod:`uqh_empc.environment` (in a worker process started
with them where this process runs others), so a set's bytes do not depend on the x86-64 processor.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

import mpt
from mpt import table_contract as contract
from mpt.active_set import active_set_arrays
from mpt.kdtree import RegionTreeSettings, build_region_tree
from mpt.cell_rows import select_cell_rows
from mpt.query_order import QueryOrderSettings, order_for_queries, sampled_tests
from mpt.reduce import reduce_partition, subset_partition
from mpt.active_set import ActiveSetError
from mpt.symmetry import FundamentalDomain, ProblemMap, SignedPermutation, find_maps, find_orbits, regions_meeting
from uqh_empc import __version__, limits
from uqh_empc.config import Config
from uqh_empc.environment import build_environment, environment_differences, runs_pinned_blas
from uqh_empc.loops import loop_spec
from uqh_empc.runtime import tableformat as fmt

__all__ = [
    "BuildSettings", "ControllerBuild", "ControllerPlan", "BuildError", "controllers_of", "plan_controllers",
    "build_controller", "mapped_controller", "build_table_set", "missing_controllers", "complete_table_set",
    "pinned_executor", "build_controllers",
]  # fmt: skip

CHECK_ERROR_TOLERANCE = 1e-7
"""Largest |z_table - z_qp| (first move, any component) the build's sampled check accepts."""


class BuildError(RuntimeError):
    """A controller could not be built correctly (incomplete solve, failed check, tree failure)."""


@dataclass(frozen=True)
class BuildSettings:
    """Settings of a table build (recorded in the manifest).

    Parameters
    ----------
    solver : mpt.SolverSettings
    tree : mpt.kdtree.RegionTreeSettings
    query_order : mpt.query_order.QueryOrderSettings
        The sampled check order of the tree's lists and of the regions' rows (fewer tests per query).
    check_samples : int
        Uniform samples of the sampled equivalence check of each controller (0: no check).
    check_seed : int
    box_tolerance : float
        Slack of the runtime box check (normalised units).
    list_tolerance : float
        Slack of the runtime's list-leaf region checks (normalised units).
    symmetry : bool
        Build each orbit of modes once (its representative, on a fundamental domain of its
        stabiliser); False builds every mode on its whole box.
    kkt_tolerance : float
        Slack of the active-set certificate, relative to the residuals' scale over the box.
    """

    solver: mpt.SolverSettings = field(default_factory=mpt.SolverSettings)
    tree: RegionTreeSettings = field(default_factory=RegionTreeSettings)
    query_order: QueryOrderSettings = field(default_factory=QueryOrderSettings)
    check_samples: int = 10_000
    check_seed: int = 0
    box_tolerance: float = fmt.BOX_TOLERANCE
    list_tolerance: float = fmt.LIST_TOLERANCE
    symmetry: bool = True
    kkt_tolerance: float = contract.KKT_TOLERANCE

    def record(self) -> dict[str, Any]:
        return {
            "solver": self.solver.record(),
            "tree": self.tree.record(),
            "query_order": self.query_order.record(),
            "check_samples": self.check_samples,
            "check_seed": self.check_seed,
            "symmetry": self.symmetry,
            "kkt_tolerance": self.kkt_tolerance,
        }


@dataclass
class ControllerBuild:
    """The result of building one controller.

    ``environment`` is the :func:`build_environment` of the process that built it. A stored
    controller (its orbit's representative) has every array of ``docs/table-format.md``,
    ``domain`` (its stabiliser and key coordinates, :meth:`mpt.symmetry.FundamentalDomain.record`
    with each element's output map) and ``bounds`` (the static worst case of each
    representation); a mapped one only its model arrays, ``representative`` (the mode whose
    tables serve it) and ``element`` (the map from the representative onto it).
    """

    loop: str
    mode: int
    arrays: dict[str, np.ndarray]
    counts: dict[str, Any]
    timings: dict[str, float]
    check: dict[str, Any]
    solver_stats: dict[str, Any]
    environment: dict[str, Any] = field(default_factory=dict)
    representative: int | None = None
    element: dict[str, Any] | None = None
    domain: dict[str, Any] | None = None
    bounds: dict[str, int] = field(default_factory=dict)

    @property
    def stored(self) -> bool:
        return self.representative is None or self.representative == self.mode


@dataclass(frozen=True, eq=False)
class ControllerPlan:
    """How one controller is built: stored (``representative == mode``, with its ``stabiliser``)
    or mapped from its representative by ``element``."""

    loop: str
    mode: int
    representative: int
    element: ProblemMap
    stabiliser: tuple[ProblemMap, ...]

    @property
    def stored(self) -> bool:
        return self.representative == self.mode


def plan_controllers(config: Config, settings: BuildSettings | None = None) -> list[ControllerPlan]:
    """The plan of every controller of ``config``, in table order.

    With ``settings.symmetry`` the modes of each loop are sorted into orbits under the signed
    permutations of the loop's axes (:meth:`uqh_empc.mpc.ParameterLayout.axis_blocks`); the
    first mode of an orbit is its representative. Without it every mode is its own
    representative with a trivial stabiliser.
    """
    from uqh_empc.mpc import condense

    settings = settings or BuildSettings()
    plans = []
    for loop in ("attitude", "altitude"):
        modes = [m for l, m in controllers_of(config) if l == loop]
        problems, layouts = zip(*(condense(config, loop, m) for m in modes))
        if settings.symmetry:
            orbits = find_orbits(problems, layouts[0].axis_blocks(), settings.solver.tolerances)
            for i, m in enumerate(modes):
                r = orbits.representative[i]
                stab = orbits.stabiliser.get(i, ())
                plans.append(ControllerPlan(loop, m, modes[r], orbits.element[i], stab))
        else:
            for i, m in enumerate(modes):
                identity = find_maps(problems[i], problems[i], ())
                plans.append(ControllerPlan(loop, m, m, identity[0], identity[:1]))
    for plan in plans:
        out = plan.element.z.perm[: _n_u(plan.loop)]
        if np.any(out >= _n_u(plan.loop)):
            raise BuildError(f"{plan.loop}-{plan.mode}: its map does not keep the first move's components together")
    return plans


def _n_u(loop: str) -> int:
    return loop_spec(loop).n_u


def _output_map(mapping: ProblemMap, n_u: int) -> SignedPermutation:
    return SignedPermutation(mapping.z.perm[:n_u], mapping.z.sign[:n_u])


def _element_record(mapping: ProblemMap, n_u: int) -> dict[str, Any]:
    return {"theta": mapping.theta.record(), "u": _output_map(mapping, n_u).record()}


def controllers_of(config: Config) -> list[tuple[str, int]]:
    """Every controller of a configuration, in table order: attitude 1..n, then altitude 1..n."""
    return [("attitude", j) for j in range(1, config.attitude.n_modes + 1)] + [
        ("altitude", j) for j in range(1, config.altitude.n_modes + 1)
    ]


def build_controller(
    config: Config,
    loop: str,
    mode: int,
    settings: BuildSettings | None = None,
    progress: Callable[[str, int, int, float], None] | None = None,
    stabiliser: tuple[ProblemMap, ...] = (),
) -> ControllerBuild:
    """Build one stored controller's tables (both representations).

    Parameters
    ----------
    config : Config
    loop : {"attitude", "altitude"}
    mode : int
    settings : BuildSettings, optional
    progress : callable, optional
        ``progress(loop, mode, regions_found, elapsed_s)`` during the solve.
    stabiliser : tuple of ProblemMap, optional
        The mode's maps onto itself (:attr:`ControllerPlan.stabiliser`); with more than the
        identity only the regions meeting a fundamental domain are stored.

    Raises
    ------
    BuildError
        If the solve does not complete, the sampled check fails, or a tree cannot be built.
    """
    from uqh_empc.mpc import condense, mpc_spec

    settings = settings or BuildSettings()
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    qp, layout = condense(config, loop, mode)
    spec = mpc_spec(config, loop, mode)
    solver = settings.solver
    if progress is not None:
        solver = replace(solver, progress=lambda r, e, q, t: progress(loop, mode, r, t))
    budget = limits.memory_budget()
    cap = None  # the regions that fit the memory this machine has free (issue 26: refuse, do not swap)
    if budget is not None and solver.max_regions is None:
        cap = max(1, budget // limits.region_bytes(qp.n_theta, qp.n_constraints))
        solver = replace(solver, max_regions=cap)
    partition = mpt.solve_mpqp(qp, solver)
    timings["solve"] = time.perf_counter() - t0
    if cap is not None and partition.status == mpt.SolveStatus.REGION_LIMIT:
        per = limits.region_bytes(qp.n_theta, qp.n_constraints)
        raise BuildError(f"{loop}-{mode}: stopped at {len(partition)} regions: more would not fit the memory free "
                         f"for the build ({budget / 1e6:,.1f} MB at about {per / 1e3:.0f} kB per region); build on a "
                         f"larger machine, or set {limits.ENV_MEMORY_BUDGET}=BYTES to allow more")  # fmt: skip
    if partition.status != mpt.SolveStatus.SOLVED:
        raise BuildError(f"{loop}-{mode}: the mpQP solve ended with {partition.status.name} after {len(partition)} regions")
    norm = partition.normalization
    if norm.n_free != qp.n_theta:
        raise BuildError(f"{loop}-{mode}: a parameter has a zero-width box; tables need every parameter free")
    check: dict[str, Any] = {}
    if settings.check_samples:
        t1 = time.perf_counter()
        report = mpt.check_partition(qp, partition, settings.check_samples, np.random.default_rng(settings.check_seed))
        timings["check"] = time.perf_counter() - t1
        check = report.as_dict()
        if not report.passed(CHECK_ERROR_TOLERANCE, partition.tolerances.kkt):
            raise BuildError(f"{loop}-{mode}: the sampled check against the online QP failed: {check}")
    t2 = time.perf_counter()
    n_u = layout.n_u
    reduced = reduce_partition(partition, slice(0, n_u))
    domain, kept = _fundamental_domain(reduced, layout, stabiliser, partition.tolerances.facet)
    if kept is not None:
        reduced = subset_partition(reduced, kept)
    regions = np.arange(len(partition)) if kept is None else kept
    timings["reduce"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    tree = build_region_tree(reduced, settings.tree)
    timings["tree"] = time.perf_counter() - t3
    t4 = time.perf_counter()
    canonical = None if domain is None else (lambda t: domain.canonical(t)[0])
    reduced, tree = order_for_queries(reduced, tree, settings.query_order, canonical)
    tree = select_cell_rows(reduced, tree)
    timings["query_order"] = time.perf_counter() - t4
    t5 = time.perf_counter()
    arrays = _arrays(reduced, tree, spec, qp)
    try:
        arrays.update(active_set_arrays(partition, reduced, tree, regions, n_u, settings.kkt_tolerance))
    except ActiveSetError as exc:
        raise BuildError(f"{loop}-{mode}: {exc}") from None
    timings["active_set"] = time.perf_counter() - t5
    domain_record = _domain_record(domain, stabiliser, n_u)
    n_elements, n_keys = (1, 0) if domain is None else (domain.order, len(domain.keys))
    bounds = {rep: contract.worst_case_flops(arrays, rep, n_elements, n_keys) for rep in contract.REPRESENTATIONS}
    if settings.check_samples:
        t6 = time.perf_counter()
        check["table_max_error"] = _check_tables(loop, mode, arrays, partition, domain, settings)
        timings["table_check"] = time.perf_counter() - t6
    timings["total"] = time.perf_counter() - t0
    st = tree.stats
    counts = {
        "regions": reduced.n_regions,
        "regions_solved": len(partition),
        "laws": [int(x) for x in reduced.n_laws],
        "joint_laws": reduced.counts["joint_laws"],
        "law_tolerance": reduced.law_tolerance,
        "hyperplanes": int(reduced.hyperplanes.shape[0]),
        "tree_nodes": tree.n_nodes,
        "tree_leaves": st["leaves"],
        "list_leaves": st["list_leaves"],
        "list_length_mean": round(st["list_length_mean"], 3),
        "list_length_max": st["list_length_max"],
        "tree_hyperplanes": st["hyperplanes"],
        "depth_max": tree.depth,
        "depth_mean": round(st["depth_mean"], 3),
        "worst_case_tests": tree.worst_case_tests,
        "sampled_tests_mean": round(sampled_tests(reduced, tree, canonical=canonical), 3),
        "active_sets": int(arrays["set_offsets"].shape[0] - 1),
        "active_rows_max": int(np.diff(arrays["set_offsets"]).max(initial=0)),
    }
    return ControllerBuild(loop, mode, arrays, counts, timings, check, partition.stats.as_dict(), build_environment(),
                           representative=mode, element=None, domain=domain_record, bounds=bounds)  # fmt: skip


def _candidate_keys(layout) -> list[tuple[int, ...]]:
    """Key coordinates of a fundamental domain to try: the k-th parameter of every axis, for each k,
    the axes in every order (the first key an element moves bounds the domain)."""
    blocks = layout.axis_blocks()
    width = min(len(b.parameters) for b in blocks)
    return [tuple(blocks[b].parameters[k] for b in order)
            for order in itertools.permutations(range(len(blocks))) for k in range(width)]  # fmt: skip


def _fundamental_domain(reduced, layout, stabiliser: tuple[ProblemMap, ...], margin: float):
    """The fundamental domain of the stabiliser that keeps the fewest regions, and those regions.

    Returns ``(None, None)`` for a trivial stabiliser; else ``(domain, kept region indices)``.
    """
    if len(stabiliser) <= 1:
        return None, None
    thetas = tuple(m.theta for m in stabiliser)
    best = None
    for keys in _candidate_keys(layout):
        domain = FundamentalDomain(thetas, keys)
        kept = np.flatnonzero(regions_meeting(reduced, domain.halfspaces, margin))
        if best is None or kept.size < best[1].size:
            best = (domain, kept)
    return best


def _domain_record(domain: FundamentalDomain | None, stabiliser: tuple[ProblemMap, ...], n_u: int) -> dict[str, Any] | None:
    if domain is None:
        return None
    return {"keys": list(domain.keys), "elements": [_element_record(m, n_u) for m in stabiliser]}


def _check_tables(loop, mode, arrays, partition, domain, settings) -> float:
    """Both representations against the partition at uniform samples mapped into the stored domain.

    Returns the largest first-move difference; raises :class:`BuildError` when it exceeds
    :data:`CHECK_ERROR_TOLERANCE` or an active-set evaluation is uncertified.
    """
    from uqh_empc.runtime.tables import stored_evaluators

    rng = np.random.default_rng(settings.check_seed + 1)
    n = partition.normalization.n_free
    t = rng.uniform(-1.0, 1.0, size=(min(settings.check_samples, 20_000), n))
    if domain is not None:
        t = domain.canonical(t)[0]
    n_u = arrays["law_offsets"].shape[0] - 1
    z = partition.evaluate(partition.normalization.from_unit(t))[:, :n_u]
    worst = 0.0
    for name, evaluate in stored_evaluators(loop, arrays, settings.list_tolerance).items():
        du0, status = evaluate(t)
        if np.any(status != 0):
            raise BuildError(f"{loop}-{mode}: {name} tables leave {int(np.count_nonzero(status))} samples without a certified move")
        ok = np.all(np.isfinite(z), axis=1)
        worst = max(worst, float(np.max(np.abs(du0[ok] - z[ok]), initial=0.0)))
    if worst > CHECK_ERROR_TOLERANCE:
        raise BuildError(f"{loop}-{mode}: the tables differ from the partition by {worst:.3g} at sampled parameters")
    return worst


def mapped_controller(config: Config, plan: ControllerPlan) -> ControllerBuild:
    """The build of a mapped controller: its model arrays and its map from its representative."""
    from uqh_empc.mpc import condense, mpc_spec

    qp, _ = condense(config, plan.loop, plan.mode)
    spec = mpc_spec(config, plan.loop, plan.mode)
    arrays = _model_arrays(spec, qp)
    return ControllerBuild(plan.loop, plan.mode, arrays, {}, {}, {}, {}, build_environment(),
                           representative=plan.representative, element=_element_record(plan.element, _n_u(plan.loop)))  # fmt: skip


@contextmanager
def pinned_executor(executor: Executor | None) -> Iterator[Executor | None]:
    """``executor``, or for an in-process build (None) where this process does not run the pinned
    BLAS kernels (:func:`uqh_empc.environment.runs_pinned_blas`) a one-worker pool that does.

    Builds whose bytes matter (a table set, a check against a manifest) go through it; an
    executor given (a process pool of :func:`uqh_empc.workers.worker_pool`, pinned itself; a Dask
    cluster, whose workers record the kernels they ran) is used as it is.

    Notes
    -----
    The worker is spawned, so it imports the calling script's main module as multiprocessing's
    ``spawn`` does: a script that builds tables (or calls :func:`uqh_empc.table_cache.seed_tables`
    on a first use) must keep its top-level work under ``if __name__ == "__main__":``.
    """
    if executor is not None or runs_pinned_blas():
        yield executor
        return
    from uqh_empc.workers import stop_pool, worker_pool

    pool = worker_pool(1)
    try:
        yield pool
    except BaseException:  # an interrupt or a failure: the worker's build is not waited for
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


def _model_arrays(spec, qp) -> dict[str, np.ndarray]:
    """The arrays every controller stores: its box and normalisation, and its prediction model."""
    norm = mpt.Normalization.from_box(qp.theta_lo, qp.theta_hi)
    arrays = {
        "center": norm.center,
        "inv_scale": 1.0 / norm.scale,
        "theta_lo": qp.theta_lo,
        "theta_hi": qp.theta_hi,
        "A_d": spec.A_d,
        "B_d": spec.B_d,
        "B_dist": spec.B_dist,
        "u_ss_map": spec.u_ss_map,
        "u_min": spec.u_min,
        "u_max": spec.u_max,
    }
    return {name: np.ascontiguousarray(arrays[name], dtype=np.dtype(fmt.ARRAYS[name][0])) for name in fmt.MODEL_ARRAYS}


def _arrays(reduced, tree, spec, qp) -> dict[str, np.ndarray]:
    n = reduced.n_theta
    arrays = {
        "center": reduced.center,
        "inv_scale": 1.0 / reduced.scale,
        "theta_lo": qp.theta_lo,
        "theta_hi": qp.theta_hi,
        "laws": np.concatenate(reduced.laws).reshape(-1, n + 1),
        "law_offsets": np.concatenate([[0], np.cumsum([t.shape[0] for t in reduced.laws])]),
        "tree_hp": tree.hyperplanes.reshape(-1, n + 1),
        "node_hp": tree.node_hp,
        "node_next": tree.node_next,
        "tree_depth": np.array([tree.depth]),
        "list_offsets": tree.list_offsets,
        "list_regions": tree.list_regions,
        "list_masks": tree.list_masks,
        "hyperplanes": reduced.hyperplanes,
        "region_offsets": reduced.region_offsets,
        "region_rows": reduced.region_rows,
        "region_law": reduced.region_law,
        "A_d": spec.A_d,
        "B_d": spec.B_d,
        "B_dist": spec.B_dist,
        "u_ss_map": spec.u_ss_map,
        "u_min": spec.u_min,
        "u_max": spec.u_max,
    }
    names = (*fmt.MODEL_ARRAYS, *fmt.TREE_ARRAYS, *fmt.LAWS_ARRAYS)
    return {name: np.ascontiguousarray(arrays[name], dtype=np.dtype(fmt.ARRAYS[name][0])) for name in names}


def _manifest(config: Config, settings: BuildSettings, builds: list[ControllerBuild]) -> dict[str, Any]:
    controllers = []
    for b in builds:
        spec = loop_spec(b.loop)
        entry = {
            "loop": b.loop,
            "mode": b.mode,
            "file": fmt.data_file_name(b.loop, b.mode),
            "n_theta": spec.n_theta,
            "n_u": spec.n_u,
            "parameter_names": list(spec.parameter_names),
            "input_names": list(spec.input_names),
            "representative": b.mode if b.stored else b.representative,
            "element": b.element if b.element is not None else _identity_record(spec.n_theta, spec.n_u),
        }
        if b.stored:
            entry.update({
                "counts": b.counts,
                "solve_status": "SOLVED",
                "check": {k: b.check[k] for k in _CHECK_KEYS if k in b.check} if b.check else {},
                "domain": b.domain,
                "worst_case_flops": {rep: int(b.bounds[rep]) for rep in contract.REPRESENTATIONS if rep in b.bounds},
            })  # fmt: skip
        controllers.append(entry)
    att, alt = config.attitude, config.altitude
    return {
        "schema": fmt.SCHEMA,
        "package_version": __version__,
        "config": config.to_dict(),
        "build": settings.record(),
        "runtime": {"box_tolerance": settings.box_tolerance, "list_tolerance": settings.list_tolerance},
        "switching": {
            "attitude": config.to_dict()["attitude"].get("grid"),
            "altitude_tilt_limit": alt.tilt_limit,
            "hysteresis": {"attitude": att.hysteresis, "altitude": alt.hysteresis},
        },
        "symmetry": {"enabled": settings.symmetry, "image_tolerance": settings.solver.tolerances.image},
        "controllers": controllers,
    }


_CHECK_KEYS = ("n_samples", "holes", "overlaps", "max_error", "max_kkt", "table_max_error")


def _identity_record(n_theta: int, n_u: int) -> dict[str, Any]:
    return {"theta": SignedPermutation.identity(n_theta).record(), "u": SignedPermutation.identity(n_u).record()}


def _builds_of(
    config: Config,
    plans: list[ControllerPlan],
    settings: BuildSettings,
    executor: Executor | None,
    store: Callable[[ControllerBuild], None],
    on_progress: Callable[[str, int, int, float], None] | None = None,
) -> None:
    """Build the controllers of ``plans``: the stored ones largest first (in ``executor``), the mapped
    ones here (their model only); each passed to ``store`` as it finishes."""
    stored = [p for p in plans if p.stored]
    schedule = sorted(stored, key=lambda p: (-_weight(config, p.loop, p.mode), plans.index(p)))
    with pinned_executor(executor) as runner:
        _run_builds(config, schedule, settings, runner, store, on_progress)
    for plan in plans:
        if not plan.stored:
            store(mapped_controller(config, plan))


def build_table_set(
    config: Config,
    out,
    settings: BuildSettings | None = None,
    executor: Executor | None = None,
    on_progress: Callable[[str, int, int, float], None] | None = None,
    on_done: Callable[[ControllerBuild], None] | None = None,
) -> tuple[Any, list[ControllerBuild]]:
    """Build every controller of ``config`` and write the table set to ``out`` (atomically).

    Parameters
    ----------
    config : Config
    out : path
    settings : BuildSettings, optional
    executor : concurrent.futures.Executor, optional
        Runs the stored controllers in parallel (largest first); None builds them one after the other.
    on_progress : callable, optional
        ``on_progress(loop, mode, regions, elapsed)`` (in-process builds only: not when an executor
        is given or the build goes to a pinned worker, :func:`pinned_executor`).
    on_done : callable, optional
        Called with each finished :class:`ControllerBuild`.

    Returns
    -------
    (Path, list of ControllerBuild)
    """
    from uqh_empc.tables import npz_bytes, write_table_set

    settings = settings or BuildSettings()
    order = controllers_of(config)
    t0 = time.perf_counter()
    plans = plan_controllers(config, settings)
    results: dict[tuple[str, int], ControllerBuild] = {}

    def store(b: ControllerBuild) -> None:
        results[(b.loop, b.mode)] = b
        if on_done:
            on_done(b)

    _builds_of(config, plans, settings, executor, store, on_progress)
    builds = [results[c] for c in order]
    manifest = _manifest(config, settings, builds)
    environment = builds[0].environment
    log = {
        "environment": environment,
        "total_seconds": time.perf_counter() - t0,
        "controllers": {
            f"{b.loop}-{b.mode}": {"timings": b.timings, "solver": b.solver_stats}
            | ({"environment": b.environment} if b.environment != environment else {})
            for b in builds
        },
    }
    files = [(fmt.data_file_name(b.loop, b.mode), npz_bytes(b.arrays)) for b in builds]
    path = write_table_set(out, manifest, files, log)
    return path, builds


def missing_controllers(path) -> list[tuple[str, int]]:
    """The controllers of the table set at ``path`` whose data files are absent, in table order.

    Raises
    ------
    uqh_empc.runtime.tables.TableError
        If ``path`` holds no valid manifest.
    """
    from pathlib import Path

    from uqh_empc.runtime.tables import read_manifest

    path = Path(path)
    manifest = read_manifest(path)
    return [(c["loop"], c["mode"]) for c in manifest["controllers"] if not (path / c["file"]).exists()]


def complete_table_set(
    config: Config,
    path,
    settings: BuildSettings | None = None,
    executor: Executor | None = None,
    on_done: Callable[[ControllerBuild], None] | None = None,
) -> list[ControllerBuild]:
    """Build the data files missing from the table set at ``path``, each checked against its manifest.

    A table set may be distributed as its manifest plus some of its data files (``tables/seed``
    commits the small ones). Each missing controller is rebuilt, and its file is written (atomically:
    a temporary file renamed into place) only if it has exactly the size and sha256 the manifest
    records, so a completed set is byte for byte the set that was built. The manifest and the
    present files are not touched. The build is deterministic on one platform, so a mismatch means
    the code or the platform's arithmetic (processor, BLAS kernels, package versions: the error
    names what differs from the environment in the set's ``build-log.json``) differs from the
    build's.

    Parameters
    ----------
    config : Config
        Must equal the manifest's configuration.
    path : path
    settings : BuildSettings, optional
        Must record as the manifest's build settings (default: those settings).
    executor, on_done
        As in :func:`build_table_set`.

    Returns
    -------
    list of ControllerBuild
        The controllers built, in table order.

    Raises
    ------
    BuildError
        If the set was built from another configuration or other settings, a present file does not
        match the manifest, or a rebuilt file differs from it.
    """
    import hashlib
    import os
    from dataclasses import replace
    from pathlib import Path

    from uqh_empc.runtime.tables import read_manifest
    from uqh_empc.tables import npz_bytes, read_build_log

    path = Path(path)
    manifest = read_manifest(path)
    if manifest["config"] != config.to_dict():
        raise BuildError(f"{path}: the table set was built from another configuration")
    if settings is None:
        record = manifest.get("build") if isinstance(manifest.get("build"), dict) else {}
        settings = replace(BuildSettings(), check_samples=record.get("check_samples", 0), check_seed=record.get("check_seed", 0),
                           symmetry=record.get("symmetry", True))  # fmt: skip
    if manifest.get("build") != settings.record():
        raise BuildError(f"{path}: the table set was built with other build settings")
    entries = {(c["loop"], c["mode"]): c for c in manifest["controllers"]}
    todo = missing_controllers(path)
    for key, entry in entries.items():
        file = path / entry["file"]
        if key not in todo and file.stat().st_size != entry["bytes"]:
            raise BuildError(f"{file}: its size does not match the manifest (rebuild the set with --force)")
    plans = [p for p in plan_controllers(config, settings) if (p.loop, p.mode) in todo]
    built: dict[tuple[str, int], ControllerBuild] = {}

    def store(b: ControllerBuild) -> None:
        entry = entries[(b.loop, b.mode)]
        blob = npz_bytes(b.arrays)
        if len(blob) != entry["bytes"] or hashlib.sha256(blob).hexdigest() != entry["sha256"]:
            raise BuildError(
                f"{b.loop}-{b.mode}: the rebuilt file differs from the manifest's sha256: the code or the "
                f"platform's arithmetic differs from the build's (build environment -> here: "
                f"{environment_differences(read_build_log(path).get('environment'), b.environment)}); "
                f"rebuild the whole set with --force"
            )
        tmp = path / f".{entry['file']}.tmp-{os.getpid()}"
        try:
            with open(tmp, "wb") as handle:
                handle.write(blob)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, path / entry["file"])
        finally:
            tmp.unlink(missing_ok=True)
        built[(b.loop, b.mode)] = b
        if on_done:
            on_done(b)

    _builds_of(config, plans, settings, executor, store)
    return [built[c] for c in todo]


def build_controllers(
    config: Config,
    which: list[tuple[str, int]],
    settings: BuildSettings | None = None,
    executor: Executor | None = None,
) -> list[ControllerBuild]:
    """Build the controllers ``which`` on the pinned BLAS kernels (:func:`pinned_executor`).

    Parameters
    ----------
    config : Config
    which : list of (loop, mode)
    settings : BuildSettings, optional
    executor : concurrent.futures.Executor, optional

    Returns
    -------
    list of ControllerBuild
        In the order of ``which`` (a mapped controller: its model and map only).
    """
    settings = settings or BuildSettings()
    done: dict[tuple[str, int], ControllerBuild] = {}
    plans = [p for p in plan_controllers(config, settings) if (p.loop, p.mode) in set(which)]
    _builds_of(config, plans, settings, executor, lambda b: done.__setitem__((b.loop, b.mode), b))
    return [done[c] for c in which]


def _run_builds(
    config: Config,
    schedule: list[ControllerPlan],
    settings: BuildSettings,
    executor: Executor | None,
    store: Callable[[ControllerBuild], None],
    on_progress: Callable[[str, int, int, float], None] | None = None,
) -> None:
    """Build the stored controllers of ``schedule`` (in order here, or in ``executor``), each passed
    to ``store`` as it finishes; the pending ones are cancelled when a build or ``store`` raises."""
    if executor is None:
        for p in schedule:
            store(build_controller(config, p.loop, p.mode, settings, on_progress, p.stabiliser))
        return
    from concurrent.futures import as_completed

    futures = [executor.submit(build_controller, config, p.loop, p.mode, settings, None, p.stabiliser) for p in schedule]
    try:
        for future in as_completed(futures):
            store(future.result())
    except BaseException:
        for f in futures:
            f.cancel()
        raise


def _weight(config: Config, loop: str, mode: int) -> float:
    if loop == "altitude":
        return 0.0
    if mode >= 6:
        return 3.0
    if mode >= 2:
        return 2.0
    return 1.0
