"""Building the lookup tables of every controller of a configuration: :func:`build_table_set`.

Per controller (a pure function of the configuration, run in any executor):
condense -> exact mpQP solve -> sampled equivalence check against the online QP ->
first-move reduction (unique scalar laws per input, shared hyperplanes) -> the region search
tree (:func:`mpt.kdtree.build_region_tree`) -> the arrays of ``docs/table-format.md``.

Builds run on the pinned BLAS kernels of :mod:`uqh_empc.environment` (in a worker process started
with them where this process runs others), so a set's bytes do not depend on the x86-64 processor.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from concurrent.futures import Executor
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import mpt
from mpt.kdtree import RegionTreeSettings, build_region_tree
from mpt.cell_rows import select_cell_rows
from mpt.query_order import QueryOrderSettings, order_for_queries, sampled_tests
from mpt.reduce import reduce_partition
from uqh_empc import __version__
from uqh_empc.config import Config
from uqh_empc.environment import build_environment, environment_differences, runs_pinned_blas
from uqh_empc.loops import loop_spec
from uqh_empc.runtime import tableformat as fmt

__all__ = [
    "BuildSettings", "ControllerBuild", "BuildError", "controllers_of", "build_controller", "build_table_set",
    "missing_controllers", "complete_table_set", "pinned_executor", "build_controllers",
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
    """

    solver: mpt.SolverSettings = field(default_factory=mpt.SolverSettings)
    tree: RegionTreeSettings = field(default_factory=RegionTreeSettings)
    query_order: QueryOrderSettings = field(default_factory=QueryOrderSettings)
    check_samples: int = 10_000
    check_seed: int = 0
    box_tolerance: float = fmt.BOX_TOLERANCE
    list_tolerance: float = fmt.LIST_TOLERANCE

    def record(self) -> dict[str, Any]:
        return {
            "solver": self.solver.record(),
            "tree": self.tree.record(),
            "query_order": self.query_order.record(),
            "check_samples": self.check_samples,
            "check_seed": self.check_seed,
        }


@dataclass
class ControllerBuild:
    """The result of building one controller (``environment``: the :func:`build_environment` of the
    process that built it)."""

    loop: str
    mode: int
    arrays: dict[str, np.ndarray]
    counts: dict[str, Any]
    timings: dict[str, float]
    check: dict[str, Any]
    solver_stats: dict[str, Any]
    environment: dict[str, Any] = field(default_factory=dict)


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
) -> ControllerBuild:
    """Build one controller's tables.

    Parameters
    ----------
    config : Config
    loop : {"attitude", "altitude"}
    mode : int
    settings : BuildSettings, optional
    progress : callable, optional
        ``progress(loop, mode, regions_found, elapsed_s)`` during the solve.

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
        from dataclasses import replace

        solver = replace(solver, progress=lambda r, e, q, t: progress(loop, mode, r, t))
    partition = mpt.solve_mpqp(qp, solver)
    timings["solve"] = time.perf_counter() - t0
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
    timings["reduce"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    tree = build_region_tree(reduced, settings.tree)
    timings["tree"] = time.perf_counter() - t3
    t4 = time.perf_counter()
    reduced, tree = order_for_queries(reduced, tree, settings.query_order)
    tree = select_cell_rows(reduced, tree)
    timings["query_order"] = time.perf_counter() - t4
    arrays = _arrays(reduced, tree, spec, qp)
    timings["total"] = time.perf_counter() - t0
    st = tree.stats
    counts = {
        "regions": len(partition),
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
        "sampled_tests_mean": round(sampled_tests(reduced, tree), 3),
    }
    return ControllerBuild(loop, mode, arrays, counts, timings, check, partition.stats.as_dict(), build_environment())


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
    from uqh_empc.workers import worker_pool

    with worker_pool(1) as pool:
        yield pool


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
    return {name: np.ascontiguousarray(arrays[name], dtype=np.dtype(dtype)) for name, (dtype, _) in fmt.ARRAYS.items()}


def _manifest(config: Config, settings: BuildSettings, builds: list[ControllerBuild]) -> dict[str, Any]:
    controllers = []
    for b in builds:
        spec = loop_spec(b.loop)
        controllers.append({
            "loop": b.loop,
            "mode": b.mode,
            "file": fmt.data_file_name(b.loop, b.mode),
            "n_theta": spec.n_theta,
            "n_u": spec.n_u,
            "parameter_names": list(spec.parameter_names),
            "input_names": list(spec.input_names),
            "counts": b.counts,
            "solve_status": "SOLVED",
            "check": {k: b.check[k] for k in ("n_samples", "holes", "overlaps", "max_error", "max_kkt")} if b.check else {},
        })  # fmt: skip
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
        "controllers": controllers,
    }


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
        Runs the controllers in parallel (largest first); None builds them one after the other.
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
    # largest first: the rate-cell corners, then the edges, then the rest
    schedule = sorted(order, key=lambda c: (-_weight(config, *c), order.index(c)))
    t0 = time.perf_counter()
    results: dict[tuple[str, int], ControllerBuild] = {}

    def store(b: ControllerBuild) -> None:
        results[(b.loop, b.mode)] = b
        if on_done:
            on_done(b)

    with pinned_executor(executor) as runner:
        _run_builds(config, schedule, settings, runner, store, on_progress)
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
        settings = replace(BuildSettings(), check_samples=record.get("check_samples", 0), check_seed=record.get("check_seed", 0))
    if manifest.get("build") != settings.record():
        raise BuildError(f"{path}: the table set was built with other build settings")
    entries = {(c["loop"], c["mode"]): c for c in manifest["controllers"]}
    todo = missing_controllers(path)
    for key, entry in entries.items():
        file = path / entry["file"]
        if key not in todo and file.stat().st_size != entry["bytes"]:
            raise BuildError(f"{file}: its size does not match the manifest (rebuild the set with --force)")
    schedule = sorted(todo, key=lambda c: (-_weight(config, *c), todo.index(c)))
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

    with pinned_executor(executor) as runner:
        _run_builds(config, schedule, settings, runner, store)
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
        In the order of ``which``.
    """
    settings = settings or BuildSettings()
    done: dict[tuple[str, int], ControllerBuild] = {}
    with pinned_executor(executor) as runner:
        _run_builds(config, list(which), settings, runner, lambda b: done.__setitem__((b.loop, b.mode), b))
    return [done[c] for c in which]


def _run_builds(
    config: Config,
    schedule: list[tuple[str, int]],
    settings: BuildSettings,
    executor: Executor | None,
    store: Callable[[ControllerBuild], None],
    on_progress: Callable[[str, int, int, float], None] | None = None,
) -> None:
    """Build the controllers of ``schedule`` (in order here, or in ``executor``), each passed to
    ``store`` as it finishes; the pending ones are cancelled when a build or ``store`` raises."""
    if executor is None:
        for loop, mode in schedule:
            store(build_controller(config, loop, mode, settings, on_progress))
        return
    from concurrent.futures import as_completed

    futures = [executor.submit(build_controller, config, loop, mode, settings) for loop, mode in schedule]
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
