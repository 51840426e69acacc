"""Runtime benchmark: the explicit first move in C, from Python (native and numpy), in numpy
batches, against the online solvers (OSQP reference, DAQP) and a full ``Controller.step``.

Everything is measured side by side in one run on the same parameters (uniform samples in
each controller's box, fixed seed), and every ratio of issue 5's goals is reported:

- C runtime (called in a C loop): <= 0.2 us per attitude first move and >= 7x faster than
  DAQP's internal solve time on the same QPs; the worst case over the half-plane tests (the tree
  path and the region checks of a list leaf);
- Python single call (native path): <= 3 us and >= 3x faster than DAQP called from Python;
  >= 100x faster than the online OSQP ``first_move``;
- batch: >= 2e6 first moves per second (``TableSet.first_move`` on a batch: the C runtime split
  over the usable CPUs, and on one thread with ``UQH_EMPC_THREADS=1``; and the numpy walk that is
  its fallback; all three measured).

Usage::

    python benchmarks/runtime.py [--tables tables/seed] [--json benchmarks/results/runtime.json]
                                 [--markdown benchmarks/results/runtime.md]

The C loop is compiled with ``cc -std=c99 -O2 -ffp-contract=off`` (the flags of the tests,
as an embedded build would use) against the tables exported by ``uqh-empc export-c`` (default
``--layout fast``). Timings are medians over repeats of loops over the sampled parameters; DAQP's
internal time is the median of its ``info["solve_time"]``. Because the machine's speed drifts
within minutes, the ratio of DAQP's internal solve to the C first move is also measured paired
(C loop and DAQP pass in alternation, median of the per-round ratios: column "paired"), and
at the end the C loops of all controllers run again in interleaved rounds (column
"interleaved rounds"), so that a fast or slow phase of the machine falls on every mode alike
instead of on whichever modes it met in the sequential pass; the build with the four-lane sums
(``-DUQH_EMPC_SUM_LANES=4``, decision R-3) runs in the same rounds, beside the default build, and
so does, where the compiler and the processor have AVX, the four-lane build in AVX registers
(``-DUQH_EMPC_SUM_LANES=4 -mavx``, decision R-5), whose ratio to DAQP's internal solve is paired too.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RUNTIME = ROOT / "runtime"
BENCH_C = Path(__file__).resolve().parent / "runtime_bench.c"
C_FLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared"]
"""Flags of the timed C library (``benchmarks/c_variants.py`` compiles with them too)."""

GOALS = {
    "c_attitude_ns": 200.0,
    "c_vs_daqp_internal": 7.0,
    "python_single_us": 3.0,
    "python_vs_daqp_python": 3.0,
    "batch_per_s": 2e6,
    "python_vs_osqp": 100.0,
}


@contextlib.contextmanager
def _threads_env(threads: str | None):
    """``UQH_EMPC_THREADS`` set to ``threads`` for the block (None: left as it is)."""
    if threads is None:
        yield
        return
    old = os.environ.get("UQH_EMPC_THREADS")
    os.environ["UQH_EMPC_THREADS"] = threads
    try:
        yield
    finally:
        if old is None:
            del os.environ["UQH_EMPC_THREADS"]
        else:
            os.environ["UQH_EMPC_THREADS"] = old


def _median_per_call(fn, items, repeats: int) -> float:
    """Median over ``repeats`` of the mean seconds of ``fn(item)`` over ``items``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for x in items:
            fn(x)
        times.append((time.perf_counter() - t0) / len(items))
    return statistics.median(times)


def _tests_on_path(table, theta: np.ndarray) -> np.ndarray:
    """Half-plane tests of each parameter's evaluation, as the C runtime makes them: the splits on
    the tree path, then at a list leaf the tested rows (list masks) of the regions checked (a region
    is left at its first violated row; pass 2, when no region holds, tests them all again)."""
    from uqh_empc.runtime.tableformat import LIST_LEAF
    from uqh_empc.runtime.tables import _tested

    a = table.arrays
    count = np.zeros(theta.shape[0], dtype=np.int64)
    for p, t in enumerate(table.unit(theta)):
        k = 0
        while a["node_hp"][k] >= 0:  # a validated tree: at most tree_depth steps
            row = a["tree_hp"][a["node_hp"][k]]
            k = int(a["node_next"][k]) + int(row[:-1] @ t > row[-1])
            count[p] += 1
        if a["node_hp"][k] != LIST_LEAF:
            continue
        g = int(a["node_next"][k])
        all_rows = 0
        for e in range(int(a["list_offsets"][g]), int(a["list_offsets"][g + 1])):
            r = a["list_regions"][e]
            refs = a["region_rows"][a["region_offsets"][r] : a["region_offsets"][r + 1]]
            refs = refs[_tested(a["list_masks"][e], np.arange(refs.size))]
            rows = a["hyperplanes"][np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]
            violated = np.flatnonzero(rows[:, :-1] @ t - rows[:, -1] > table.list_tolerance)
            count[p] += violated[0] + 1 if violated.size else refs.size
            all_rows += refs.size
            if not violated.size:
                break
        else:
            count[p] += all_rows  # pass 2
    return count


def bench_signatures(lib: ctypes.CDLL) -> ctypes.CDLL:
    """``lib`` with the ctypes signatures of the functions of ``runtime_bench.c``."""
    lib.bench_controller.restype = ctypes.c_void_p
    lib.bench_controller.argtypes = [ctypes.c_int, ctypes.c_int]
    lib.bench_loop.restype = ctypes.c_double
    lib.bench_loop.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_double)]
    lib.bench_modes.restype = ctypes.c_double
    lib.bench_modes.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
    lib.bench_sequence.restype = ctypes.c_double
    lib.bench_sequence.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                                   ctypes.POINTER(ctypes.c_double)]  # fmt: skip
    return lib


BUILDS = {"default": [], "lanes": ["-DUQH_EMPC_SUM_LANES=4"]}
"""The C builds timed in the interleaved rounds: the default and the four-lane sums (decision R-3);
also ``avx``, the four-lane sums in AVX registers (decision R-5), where the compiler and the
processor have AVX (:func:`c_builds`)."""
OBJECT_FLAGS = [flag for flag in C_FLAGS if flag != "-shared"]
"""C_FLAGS for object files (compiled once, then linked into one library per build or variant)."""


def compile_objects(cc: str, flags: list[str], sources: list[Path], out: Path) -> list[Path]:
    """``out/<stem>.o`` of every source, compiled with ``flags`` in parallel over the CPUs; a failed
    compilation stops the benchmark with the compiler's message."""

    def one(src: Path) -> Path:
        obj = out / (src.stem + ".o")
        done = subprocess.run([cc, *flags, "-c", str(src), "-o", str(obj)], capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"{cc} {' '.join(flags)} -c {src} failed:\n{done.stderr}")
        return obj

    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        return list(pool.map(one, sources))


def c_builds(cc: str) -> dict[str, list[str]]:
    """:data:`BUILDS`, and ``avx`` (``native.AVX_LANES_FLAGS``) where ``cc`` targets AVX and this processor runs it."""
    from uqh_empc.runtime import native

    return {**BUILDS, "avx": list(native.AVX_LANES_FLAGS)} if native.avx_lanes_runs(cc) else dict(BUILDS)


def _build_c(table_set, work: Path) -> tuple[dict, dict]:
    """The benchmark library over the exported tables, one per entry of :data:`BUILDS` (the table
    data compiled once, shared by all): ``(build name -> library, controller -> export report)``."""
    from uqh_empc.export_c import export_c

    cc = shutil.which(os.environ.get("CC") or "cc")
    if cc is None:
        raise SystemExit("benchmarks/runtime.py needs a C compiler (cc)")
    report = export_c(table_set, work / "tables", "double")
    include = [f"-I{RUNTIME}", f"-I{work / 'tables'}"]
    objects = compile_objects(cc, [*OBJECT_FLAGS, *include], sorted((work / "tables").glob("uqh_empc_*.c")), work)
    libs = {}
    for name, defines in c_builds(cc).items():
        lib_path = work / f"libbench-{name}.so"
        subprocess.run([cc, *C_FLAGS, *defines, *include, str(RUNTIME / "uqh_empc.c"), str(BENCH_C), *map(str, objects),
                        "-o", str(lib_path)], check=True)  # fmt: skip
        libs[name] = bench_signatures(ctypes.CDLL(str(lib_path)))
    return libs, {(c.loop, c.mode): c for c in report.controllers}


def _c_ns(lib, desc, theta: np.ndarray, reps: int, repeats: int) -> float:
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    checksum = ctypes.c_double()
    times = [lib.bench_loop(desc, theta.shape[0], theta.ctypes.data, reps, ctypes.byref(checksum)) for _ in range(repeats)]
    if min(times) < 0:
        raise RuntimeError("an evaluation failed in the C loop")
    return statistics.median(times)


def _interleaved_c(builds: dict, cases: dict, reps: int, rounds: int) -> dict:
    """The C loops of every controller and build in alternation, ``rounds`` times (``builds``: name
    -> library; ``cases``: controller name -> ``(loop, mode, theta)``), so that the machine's phases
    of speed fall on every controller and build alike (the per-controller column times each
    controller once, minutes apart); each timed loop follows an untimed pass over the same
    parameters (the caches warm, as there). Returns ``{"rounds", "reps", "c_ns": build -> name ->
    median over the rounds, "medians_per_round": build -> loop -> the median over its modes in each
    round, "ratio_to_first": build -> name -> median of the per-round ratios to the first build}``."""
    checksum = ctypes.c_double()
    descs = {b: {name: lib.bench_controller(0 if loop == "attitude" else 1, mode) for name, (loop, mode, _) in cases.items()}
             for b, lib in builds.items()}  # fmt: skip
    times = {b: {name: [] for name in cases} for b in builds}
    for _ in range(rounds):
        for name, (_, _, theta) in cases.items():
            for b, lib in builds.items():
                desc = descs[b][name]
                lib.bench_loop(desc, theta.shape[0], theta.ctypes.data, 1, ctypes.byref(checksum))  # warm
                times[b][name].append(lib.bench_loop(desc, theta.shape[0], theta.ctypes.data, reps, ctypes.byref(checksum)))
    if min(min(t) for per in times.values() for t in per.values()) < 0:
        raise RuntimeError("an evaluation failed in the C loop")
    first = next(iter(builds))
    per_round: dict = {}
    for b in builds:
        per_round[b] = {}
        for loop in ("attitude", "altitude"):
            names = [name for name in cases if name.startswith(loop + "-")]
            if names:
                per_round[b][loop] = [statistics.median(times[b][name][i] for name in names) for i in range(rounds)]
    return {"rounds": rounds, "reps": reps,
            "c_ns": {b: {name: statistics.median(t) for name, t in per.items()} for b, per in times.items()},
            "medians_per_round": per_round,
            "ratio_to_first": {b: {name: statistics.median(x / y for x, y in zip(times[b][name], times[first][name]))
                                   for name in cases} for b in builds}}  # fmt: skip


def _daqp_pass(qp, theta: np.ndarray, n_u: int):
    """DAQP on the condensed QP: a Model set up once, updated per parameter. Returns ``one_pass()``,
    which solves every parameter once and returns (Python seconds per update+solve, the internal solve
    seconds of each parameter, du0 (P, n_u))."""
    import daqp

    H = np.array(qp.H, dtype=np.float64, order="C")
    G = np.array(qp.G, dtype=np.float64, order="C")
    f0 = np.array(qp.f, dtype=np.float64)
    F = np.array(qp.F, dtype=np.float64)
    w = np.array(qp.w, dtype=np.float64)
    S = np.array(qp.S, dtype=np.float64)
    blower = np.full(G.shape[0], -1e30)
    sense = np.zeros(G.shape[0], dtype=np.int32)
    model = daqp.Model()
    model.setup(H, f0 + F @ theta[0], G, w + S @ theta[0], blower, sense)
    fs = [np.ascontiguousarray(f0 + F @ th) for th in theta]
    bs = [np.ascontiguousarray(w + S @ th) for th in theta]

    def one_pass():
        du0 = np.full((theta.shape[0], n_u), np.nan)
        internal = []
        t0 = time.perf_counter()
        for p in range(theta.shape[0]):
            model.update(f=fs[p], bupper=bs[p])
            x, _, flag, info = model.solve()
            if flag > 0:
                du0[p] = x[:n_u]
            internal.append(info["solve_time"])
        return (time.perf_counter() - t0) / theta.shape[0], internal, du0

    return one_pass


def _daqp(one_pass):
    """Returns (median Python seconds per update+solve, median internal solve seconds, du0 (P, n_u))
    over three passes of ``one_pass`` (:func:`_daqp_pass`)."""
    py, internal = [], []
    for _ in range(3):
        seconds, times, du0 = one_pass()
        py.append(seconds)
        internal.extend(times)
    return statistics.median(py), statistics.median(internal), du0


def _paired_daqp_ratio(lib, desc, one_pass, theta: np.ndarray, c_reps: int, rounds: int) -> float:
    """DAQP's median internal solve time over the C first move, measured in alternation: in each round
    one C loop over the parameters, then one DAQP pass over them; the median of the per-round ratios.
    The machine's speed drifts within minutes (BENCHMARKS.md s.3), so the two times of a ratio are
    taken seconds apart, not at the two ends of a controller's measurements. ``one_pass``: the
    :func:`_daqp_pass` of the same ``theta``."""
    ratios = []
    for _ in range(rounds):
        c_ns = _c_ns(lib, desc, theta, c_reps, 1)
        _, internal, _ = one_pass()
        ratios.append(1e9 * statistics.median(internal) / c_ns)
    return statistics.median(ratios)


def closed_loop_log(table_set):
    """The log of a closed-loop run (scenario S4, the explicit controller), or None when the set
    does not hold every mode."""
    cfg = table_set.config
    complete = all((loop, j) in table_set.controllers for loop in ("attitude", "altitude")
                   for j in range(1, cfg.loop(loop).n_modes + 1))  # fmt: skip
    if not complete:
        return None
    from uqh_empc.sim import simulate

    return simulate("S4", "explicit", tables=table_set, seed=0).log


def closed_loop_ticks(table_set, log, loop: str) -> tuple[np.ndarray, np.ndarray]:
    """(theta, modes) of the ticks of the closed-loop run ``log`` with a finite parameter and a
    mode, in tick order: ``theta`` (ticks, n_theta) clipped to the box of each tick's controller
    as ``Controller`` does, ``modes`` (ticks,) int32. Also used by ``benchmarks/c_variants.py``."""
    theta_all, modes = (log.theta_att, log.mode_att) if loop == "attitude" else (log.theta_alt, log.mode_alt)
    keep = np.all(np.isfinite(theta_all), axis=1) & (modes >= 1)
    theta, modes = theta_all[keep].copy(), modes[keep].astype(np.int32)
    for j in np.unique(modes):
        a = table_set.controller(loop, int(j)).arrays
        theta[modes == j] = np.clip(theta[modes == j], a["theta_lo"], a["theta_hi"])
    return np.ascontiguousarray(theta), modes


def _closed_loop_c(lib, table_set, log, reps: int, repeats: int) -> dict | None:
    """Per loop: mean ns of one C first move over the run's parameters in tick order, each with the
    controller of its tick's mode (clipped to the box as ``Controller`` does), and the ticks per mode."""
    if log is None:
        return None
    out = {}
    for code, loop in enumerate(("attitude", "altitude")):
        theta, modes = closed_loop_ticks(table_set, log, loop)
        checksum = ctypes.c_double()
        times = [lib.bench_sequence(code, modes.size, modes.ctypes.data, theta.ctypes.data, theta.shape[1], reps,
                                    ctypes.byref(checksum)) for _ in range(repeats)]  # fmt: skip
        if min(times) < 0:
            raise RuntimeError(f"an evaluation failed in the closed-loop C sequence ({loop})")
        out[loop] = {"ns": statistics.median(times), "ticks": int(modes.size),
                     "ticks_per_mode": {int(j): int(np.sum(modes == j)) for j in np.unique(modes)}}  # fmt: skip
    return out


def _controller_step(table_set, log, repeats: int) -> dict | None:
    """Median seconds of one ``Controller.step`` (attitude + altitude) on the measurements of the
    closed-loop run ``log`` (:func:`closed_loop_log`), native and numpy paths."""
    if log is None:
        return None
    from uqh_empc.runtime import Controller, Measurement, load_tables

    meas = []
    for row in log.measurement:
        sonar = None if np.isnan(row[7]) else float(row[7])
        meas.append(Measurement(*(float(v) for v in row[:7]), sonar))
    out = {}
    for path in ("native", "numpy"):
        tables = table_set if path == "native" else load_tables(table_set.path)
        if path == "numpy":
            for key in tables.controllers:
                object.__setattr__(tables.controller(*key), "_native", None)  # force the numpy path
        times = []
        for _ in range(repeats):
            ctrl = Controller(tables)
            ctrl.set_reference(z=1.0)
            t0 = time.perf_counter()
            for m in meas:
                ctrl.step(m)
            times.append((time.perf_counter() - t0) / len(meas))
        out[path] = statistics.median(times)
    out["ticks"] = len(meas)
    return out


def run(args) -> dict:
    from uqh_empc.commands._common import quiet_stdout
    from uqh_empc.mpc import condense
    from uqh_empc.online import OnlineMPC, OsqpSettings
    from uqh_empc.runtime import batch_threads, load_tables, native

    table_set = load_tables(args.tables)
    cfg = table_set.config
    rng = np.random.default_rng(args.seed)
    work = Path(tempfile.mkdtemp(prefix="uqh-empc-bench-"))
    try:
        builds, exported = _build_c(table_set, work)
        lib = builds["default"]
        if not native.available():
            print(f"warning: native path unavailable ({native.unavailable_reason()})", file=sys.stderr)
        rows, cases = [], {}
        for loop, mode in table_set.controllers:
            table = table_set.controller(loop, mode)
            lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
            theta = lo + (hi - lo) * rng.uniform(size=(args.points, lo.size))
            batch = lo + (hi - lo) * rng.uniform(size=(args.batch, lo.size))
            desc = lib.bench_controller(0 if loop == "attitude" else 1, mode)
            r = {"controller": f"{loop}-{mode}", "loop": loop, "mode": mode}
            # C in a C loop: the sampled parameters, and the evaluation of most tests among more samples
            r["c_ns"] = _c_ns(lib, desc, theta, args.c_reps, args.repeats)
            cases[r["controller"]] = (loop, mode, np.ascontiguousarray(theta))
            search = batch[: args.worst_points]
            tests = _tests_on_path(table, search)
            worst = int(np.argmax(tests))
            r["tests_mean"] = float(np.mean(_tests_on_path(table, theta)))
            r["tests_worst_sampled"] = int(tests[worst])
            r["tests_bound"] = exported[(loop, mode)].worst_case_tests
            r["c_ns_worst_sampled"] = _c_ns(lib, desc, search[worst : worst + 1], args.c_reps * args.points, args.repeats)
            r["c_ns_worst_bound"] = r["c_ns_worst_sampled"] * r["tests_bound"] / max(r["tests_worst_sampled"], 1)
            # Python single calls: the native path (TableSet.first_move) and the numpy path
            items = list(theta)
            table_set.first_move(loop, mode, items[0])  # compile / build the descriptor outside the timing
            r["py_native_us"] = 1e6 * _median_per_call(lambda th: table_set.first_move(loop, mode, th), items, args.repeats)
            r["py_numpy_us"] = 1e6 * _median_per_call(table.evaluate, items[: args.numpy_points], args.repeats)
            # batches: TableSet.first_move (the C runtime over the threads, then on one) and the numpy walk
            for key, threads, fn in (("batch_per_s", None, lambda: table_set.first_move(loop, mode, batch)),
                                     ("batch_1t_per_s", "1", lambda: table_set.first_move(loop, mode, batch)),
                                     ("numpy_batch_per_s", None, lambda: table.evaluate(batch).du0)):  # fmt: skip
                times = []
                with _threads_env(threads):
                    for _ in range(max(1, args.repeats // 3) if key == "numpy_batch_per_s" else args.repeats):
                        t0 = time.perf_counter()
                        du_batch = fn()
                        times.append(time.perf_counter() - t0)
                r[key] = args.batch / statistics.median(times)
                assert np.all(np.isfinite(du_batch))
            # the online solvers on the same parameters
            qp, _ = condense(cfg, loop, mode)
            online = OnlineMPC(cfg, loop, mode, OsqpSettings(verify=False))  # OSQP as before O-8: no KKT check
            few = items[: args.osqp_points]
            with quiet_stdout():
                online.first_move(few[0])
                osqp_s = _median_per_call(online.first_move, few, max(1, args.repeats // 3))
                checked = few[:20]  # the first moves compared with the table's
                osqp_du0 = np.array([online.first_move(th) for th in checked])
            r["osqp_us"] = 1e6 * osqp_s
            daqp_pass = _daqp_pass(qp, theta, table.n_u)
            daqp_py, daqp_internal, daqp_du0 = _daqp(daqp_pass)
            r["daqp_python_us"] = 1e6 * daqp_py
            r["daqp_internal_us"] = 1e6 * daqp_internal
            r["daqp_internal_over_c_paired"] = _paired_daqp_ratio(lib, desc, daqp_pass, theta, max(1, args.c_reps // 4),
                                                                  args.repeats)  # fmt: skip
            if "avx" in builds:  # the same pairing with the AVX lanes build (decision R-5)
                avx = builds["avx"]
                r["daqp_internal_over_c_avx_paired"] = _paired_daqp_ratio(
                    avx, avx.bench_controller(0 if loop == "attitude" else 1, mode), daqp_pass, theta,
                    max(1, args.c_reps // 4), args.repeats)  # fmt: skip
            table_du0 = table.evaluate(theta).du0
            r["max_diff_daqp"] = float(np.nanmax(np.abs(daqp_du0 - table_du0)))
            r["max_diff_osqp"] = float(np.max(np.abs(osqp_du0 - table_du0[: len(checked)])))
            r["bytes_double"] = exported[(loop, mode)].bytes_double  # what export-c writes
            r["bytes_float"] = exported[(loop, mode)].bytes_float
            rows.append(r)
            print(f"{r['controller']:12s} C {r['c_ns']:6.1f} ns (worst sampled {r['c_ns_worst_sampled']:6.1f}, "
                  f"{r['tests_worst_sampled']}/{r['tests_bound']} tests)  py native {r['py_native_us']:5.2f} us  "
                  f"numpy {r['py_numpy_us']:6.1f} us  batch {r['batch_per_s'] / 1e6:5.2f} M/s "
                  f"(numpy {r['numpy_batch_per_s'] / 1e6:5.2f})  "
                  f"OSQP {r['osqp_us']:7.1f} us  DAQP {r['daqp_python_us']:5.2f} us ({r['daqp_internal_us']:5.2f} internal)",
                  flush=True)  # fmt: skip
        interleaved = _interleaved_c(builds, cases, max(1, args.c_reps // 10), 4 * args.repeats)
        for r in rows:
            r["c_ns_interleaved"] = interleaved["c_ns"]["default"][r["controller"]]
            for build in ("lanes", "avx") if "avx" in builds else ("lanes",):
                r[f"c_ns_{build}_interleaved"] = interleaved["c_ns"][build][r["controller"]]
                r[f"{build}_over_default"] = interleaved["ratio_to_first"][build][r["controller"]]
        rates = rng.uniform(-0.05, 0.05, size=(args.points, 2))
        mode_ns = statistics.median(lib.bench_modes(args.points, np.ascontiguousarray(rates).ctypes.data, args.c_reps)
                                    for _ in range(args.repeats))  # fmt: skip
        log = closed_loop_log(table_set)
        closed_loop = _closed_loop_c(lib, table_set, log, max(1, args.c_reps // 20), args.repeats)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    step = _controller_step(table_set, log, max(1, args.repeats // 3))
    return {
        "tables": str(args.tables),
        "sha256": table_set.sha256,
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
                    "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},  # fmt: skip
        "settings": vars(args) | {"tables": str(args.tables)},
        "native": {"available": native.available(), "reason": native.unavailable_reason()},
        "batch_threads": batch_threads.batch_threads(),
        "controllers": rows,
        "mode_selection_ns": mode_ns,
        "controller_step": step,
        "closed_loop_c": closed_loop,
        "interleaved_c": interleaved,
    }


def summarise(result: dict) -> dict:
    """Per loop: medians over the modes, and the ratios to the goals."""
    out = {}
    for loop in ("attitude", "altitude"):
        rows = [r for r in result["controllers"] if r["loop"] == loop]
        if not rows:
            continue
        med = {k: statistics.median(r[k] for r in rows) for k in rows[0] if isinstance(rows[0][k], (int, float)) and k != "mode"}
        med["c_ns_max"] = max(r["c_ns"] for r in rows)
        for build, key in (("default", "c_ns_interleaved"), ("lanes", "c_ns_lanes_interleaved"), ("avx", "c_ns_avx_interleaved")):
            if build not in result["interleaved_c"]["medians_per_round"]:
                continue
            per_round = result["interleaved_c"]["medians_per_round"][build][loop]
            med[f"{key}_round_min"], med[f"{key}_round_max"] = min(per_round), max(per_round)
        med["c_ns_worst_sampled_max"] = max(r["c_ns_worst_sampled"] for r in rows)
        med["c_ns_worst_bound_max"] = max(r["c_ns_worst_bound"] for r in rows)
        med["py_native_us_max"] = max(r["py_native_us"] for r in rows)
        ratios = {
            "c_ns_vs_goal_200ns": med["c_ns"] / GOALS["c_attitude_ns"],
            "c_ns_interleaved_vs_goal_200ns": med["c_ns_interleaved"] / GOALS["c_attitude_ns"],
            "c_ns_lanes_interleaved_vs_goal_200ns": med["c_ns_lanes_interleaved"] / GOALS["c_attitude_ns"],
            "c_ns_avx_interleaved_vs_goal_200ns": med.get("c_ns_avx_interleaved", float("nan")) / GOALS["c_attitude_ns"],
            "daqp_internal_over_c": 1e3 * med["daqp_internal_us"] / med["c_ns"],
            "py_native_us_vs_goal_3us": med["py_native_us"] / GOALS["python_single_us"],
            "daqp_python_over_py_native": med["daqp_python_us"] / med["py_native_us"],
            "daqp_python_over_py_numpy": med["daqp_python_us"] / med["py_numpy_us"],
            "osqp_over_py_native": med["osqp_us"] / med["py_native_us"],
            "osqp_over_py_numpy": med["osqp_us"] / med["py_numpy_us"],
            "batch_vs_goal_2e6": med["batch_per_s"] / GOALS["batch_per_s"],
            "batch_1t_vs_goal_2e6": med["batch_1t_per_s"] / GOALS["batch_per_s"],
            "numpy_batch_vs_goal_2e6": med["numpy_batch_per_s"] / GOALS["batch_per_s"],
            "py_numpy_over_py_native": med["py_numpy_us"] / med["py_native_us"],
            "py_native_over_c": 1e3 * med["py_native_us"] / med["c_ns"],
            "osqp_over_c": 1e3 * med["osqp_us"] / med["c_ns"],
        }
        out[loop] = {"modes": len(rows), "median": med, "ratios": ratios}
    return out


def _avx_cell(r: dict) -> str:
    """The AVX build's ns (ratio to the default build), or "-" where it was not built."""
    return f"{r['c_ns_avx_interleaved']:.1f} ({r['avx_over_default']:.3f})" if "c_ns_avx_interleaved" in r else "-"


def markdown(result: dict, summary: dict) -> str:
    lines = [
        f"Command: `python benchmarks/runtime.py --tables {result['tables']}` "
        f"(tables sha256 {result['sha256'][:16]}..., {result['machine']['platform']}, Python {result['machine']['python']}, "
        f"{result['machine']['cpus']} CPUs, load average at the end {', '.join(f'{x:.1f}' for x in result['machine']['load_average'] or [])})",
        "",
        "| controller | C ns | C ns, interleaved rounds | C ns, 4 lanes, interleaved (ratio) | C ns, 4 lanes in AVX, interleaved (ratio) | C ns worst sampled (tests) | C ns bound (tests) | Python native us | Python numpy us | "
        "batch M/s (C) | batch M/s (C, 1 thread) | batch M/s (numpy) | OSQP us | DAQP Python us | DAQP internal us | "
        "DAQP internal / C, paired | bytes double | bytes float |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["controllers"]:
        lines.append(
            f"| {r['controller']} | {r['c_ns']:.1f} | {r['c_ns_interleaved']:.1f} | {r['c_ns_lanes_interleaved']:.1f} ({r['lanes_over_default']:.3f}) | {_avx_cell(r)} | {r['c_ns_worst_sampled']:.1f} ({r['tests_worst_sampled']}) | "
            f"{r['c_ns_worst_bound']:.1f} ({r['tests_bound']}) | {r['py_native_us']:.2f} | {r['py_numpy_us']:.1f} | "
            f"{r['batch_per_s'] / 1e6:.2f} | {r['batch_1t_per_s'] / 1e6:.2f} | {r['numpy_batch_per_s'] / 1e6:.3f} | {r['osqp_us']:.0f} | {r['daqp_python_us']:.2f} | {r['daqp_internal_us']:.2f} | "
            f"{r['daqp_internal_over_c_paired']:.1f}x | {r['bytes_double']} | {r['bytes_float']} |"
        )
    total_d = sum(r["bytes_double"] for r in result["controllers"])
    total_f = sum(r["bytes_float"] for r in result["controllers"])
    lines += ["", f"Exported C data of the set: {total_d} bytes in double storage, {total_f} bytes in float storage.",
              f"C mode selection (attitude + altitude): {result['mode_selection_ns']:.1f} ns.", ""]  # fmt: skip
    closed = result.get("closed_loop_c")
    if closed:
        lines.append("C first move along the closed loop (S4, the ticks in order, each with its mode's controller; "
                     "the tables warm in cache, as on a core that runs only the controller): "
                     + ", ".join(f"{loop} {v['ns']:.1f} ns ({v['ticks']} ticks, per mode {v['ticks_per_mode']})"
                                 for loop, v in closed.items()) + ".")  # fmt: skip
    step = result["controller_step"]
    if step:
        lines.append(f"`Controller.step` (estimator, switching, both loops, mixer; {step['ticks']} ticks of S4): "
                     f"{1e6 * step['native']:.1f} us native path, {1e6 * step['numpy']:.1f} us numpy path.")  # fmt: skip
    else:
        lines.append("`Controller.step`: not measured (the table set does not hold every mode).")
    lines += ["", "| goal (issue 5) | attitude | altitude |", "|---|---|---|"]
    att, alt = summary.get("attitude"), summary.get("altitude")

    def cell(s, fmt_fn):
        return fmt_fn(s) if s else "-"

    goal_rows = [
        ("C first move <= 0.2 us (median over modes)", lambda s: f"{s['median']['c_ns']:.1f} ns ({s['ratios']['c_ns_vs_goal_200ns']:.2f} of the goal)"),
        (f"C first move, the controllers in {result['interleaved_c']['rounds']} interleaved rounds (median over modes of their medians; the rounds' medians from / to)",
         lambda s: f"{s['median']['c_ns_interleaved']:.1f} ns ({s['ratios']['c_ns_interleaved_vs_goal_200ns']:.2f} of the goal); {s['median']['c_ns_interleaved_round_min']:.1f} / {s['median']['c_ns_interleaved_round_max']:.1f} ns"),
        ("the same, the build with UQH_EMPC_SUM_LANES=4 (decision R-3; median of the per-mode paired ratios to the default build)",
         lambda s: f"{s['median']['c_ns_lanes_interleaved']:.1f} ns ({s['ratios']['c_ns_lanes_interleaved_vs_goal_200ns']:.2f} of the goal); {s['median']['c_ns_lanes_interleaved_round_min']:.1f} / {s['median']['c_ns_lanes_interleaved_round_max']:.1f} ns; {s['median']['lanes_over_default']:.3f}"),
        ("the same, the build with UQH_EMPC_SUM_LANES=4 -mavx (decision R-5: the lanes in AVX registers; median of the per-mode paired ratios to the default build)",
         lambda s: (f"{s['median']['c_ns_avx_interleaved']:.1f} ns ({s['ratios']['c_ns_avx_interleaved_vs_goal_200ns']:.2f} of the goal); {s['median']['c_ns_avx_interleaved_round_min']:.1f} / {s['median']['c_ns_avx_interleaved_round_max']:.1f} ns; {s['median']['avx_over_default']:.3f}"
                    if "c_ns_avx_interleaved" in s["median"] else "not built (no AVX)")),
        ("C worst case over the half-plane tests (sampled / bound)", lambda s: f"{s['median']['c_ns_worst_sampled_max']:.1f} / {s['median']['c_ns_worst_bound_max']:.1f} ns"),
        ("C >= 7x faster than DAQP's internal solve (ratio of the medians; median of the paired per-mode ratios)",
         lambda s: f"{s['ratios']['daqp_internal_over_c']:.1f}x; {s['median']['daqp_internal_over_c_paired']:.1f}x paired"),
        ("the same against the AVX lanes build (median of the paired per-mode ratios)",
         lambda s: f"{s['median']['daqp_internal_over_c_avx_paired']:.1f}x paired" if "daqp_internal_over_c_avx_paired" in s["median"] else "not built (no AVX)"),
        ("Python single call <= 3 us (native)", lambda s: f"{s['median']['py_native_us']:.2f} us ({s['ratios']['py_native_us_vs_goal_3us']:.2f} of the goal)"),
        ("Python single >= 3x faster than DAQP from Python", lambda s: f"{s['ratios']['daqp_python_over_py_native']:.1f}x (numpy path {s['ratios']['daqp_python_over_py_numpy']:.2f}x)"),
        (f"batch >= 2e6 first moves/s (C, {result['batch_threads']} threads)", lambda s: f"{s['median']['batch_per_s'] / 1e6:.2f} M/s ({s['ratios']['batch_vs_goal_2e6']:.2f} of the goal)"),
        ("batch, C on one thread", lambda s: f"{s['median']['batch_1t_per_s'] / 1e6:.2f} M/s ({s['ratios']['batch_1t_vs_goal_2e6']:.2f} of the goal)"),
        ("batch, numpy walk (the fallback)", lambda s: f"{s['median']['numpy_batch_per_s'] / 1e6:.3f} M/s ({s['ratios']['numpy_batch_vs_goal_2e6']:.3f} of the goal)"),
        (">= 100x faster than online OSQP", lambda s: f"{s['ratios']['osqp_over_py_native']:.0f}x native, {s['ratios']['osqp_over_py_numpy']:.1f}x numpy path, {s['ratios']['osqp_over_c']:.0f}x C"),
        ("numpy single / native single", lambda s: f"{s['ratios']['py_numpy_over_py_native']:.0f}x"),
        ("native single / C loop (ctypes + numpy overhead)", lambda s: f"{s['ratios']['py_native_over_c']:.0f}x"),
    ]  # fmt: skip
    for name, fn in goal_rows:
        lines.append(f"| {name} | {cell(att, fn)} | {cell(alt, fn)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", default=str(ROOT / "tables" / "seed"))
    ap.add_argument("--points", type=int, default=1000, help="sampled parameters per controller")
    ap.add_argument("--numpy-points", type=int, default=200, help="of them, for the (slow) numpy single call")
    ap.add_argument("--osqp-points", type=int, default=100, help="of them, for OSQP")
    ap.add_argument("--batch", type=int, default=100_000, help="batch size of the numpy batch")
    ap.add_argument("--worst-points", type=int, default=5000, help="of the batch, searched for the most tests")
    ap.add_argument("--c-reps", type=int, default=200, help="passes of the C loop over the parameters")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None, help="write the raw results here")
    ap.add_argument("--markdown", default=None, help="write the tables here")
    args = ap.parse_args(argv)
    result = run(args)
    summary = summarise(result)
    result["summary"] = summary
    text = markdown(result, summary)
    print()
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1, default=float) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
