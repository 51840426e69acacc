"""Paired timing of C runtime variants: which version of ``uqh_empc.c`` is faster, on this machine.

The speed of the development machine drifts by up to 2x within minutes (BENCHMARKS.md), far
more than most changes to the evaluator gain or lose, so timing one build after another says
little. This script builds every variant into its own shared library (with the seed tables
exported once), loads them all into one process and times them in alternation: in every round
each variant runs the same C loop over the same parameters once, and the ratio of each variant
to the first is taken *within* the round. The median of those ratios is the figure to quote.

Usage::

    python benchmarks/c_variants.py VARIANT VARIANT [VARIANT ...]
        [--tables tables/seed] [--controllers attitude-1,attitude-6] [--rounds 24]
        [--points 2000] [--reps 20] [--seed 0] [--sample uniform|s4|repeat] [--json FILE]

A variant is a path to a ``uqh_empc.c`` (the header of ``runtime/`` is used), or ``REV:``, a git
revision whose ``runtime/uqh_empc.c`` and ``runtime/uqh_empc.h`` are taken (``HEAD:``,
``bf1b91c:``), optionally followed by ``@fast`` or ``@compact``: the layout of the exported tables
(``uqh-empc export-c --layout``; default fast). The tables are exported by the installed package,
except for a revision whose header differs from the current one: its tables are exported by that
revision's own ``export_c`` (its ``src/`` taken with ``git archive``; default layout unless one is
given), so that a descriptor of another runtime version (4.x before 5.0) builds. The first variant
is the reference of the ratios. The libraries are compiled with
the flags of ``benchmarks/runtime.py`` (``-std=c99 -O2 -ffp-contract=off``) and time
``bench_loop`` of ``benchmarks/runtime_bench.c``: the mean nanoseconds of one
``uqh_empc_evaluate`` over uniform samples of each controller's box. The last column tells
whether a variant's loop checksum (the sum of the first components of all first moves) equals
the first variant's: a change meant to keep the results must keep it.
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

def _runtime_benchmark():
    """``benchmarks/runtime.py`` as a module (its paths, flags and the C loop's signatures), loaded
    by file path: the name ``runtime`` also names the repository's C directory."""
    spec = importlib.util.spec_from_file_location("uqh_empc_runtime_benchmark", Path(__file__).with_name("runtime.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_BENCH = _runtime_benchmark()
ROOT, RUNTIME, BENCH_C = _BENCH.ROOT, _BENCH.RUNTIME, _BENCH.BENCH_C
C_FLAGS = _BENCH.OBJECT_FLAGS  # objects first, then one library each


def _split_layout(spec: str) -> tuple[str, str | None]:
    """(source spec, layout or None when the variant names none) of a variant ``SPEC[@fast|@compact]``."""
    base, at, layout = spec.rpartition("@")
    if at and layout in ("fast", "compact"):
        return base, layout
    return spec, None


def _variant_sources(spec: str, current: str) -> tuple[str, str]:
    """(C source text, header text) of a variant: a file path (with ``current``, the text of the
    runtime's header, read once), or ``REV:`` for a git revision."""
    if spec.endswith(":") and not Path(spec).exists():
        rev = spec[:-1]

        def show(path: str) -> str:
            try:
                return subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{path}"], check=True,
                                      capture_output=True, text=True).stdout  # fmt: skip
            except (OSError, subprocess.CalledProcessError) as exc:
                raise SystemExit(f"variant {spec!r}: cannot read {path} at revision {rev!r} ({exc})") from None

        return show("runtime/uqh_empc.c"), show("runtime/uqh_empc.h")
    path = Path(spec)
    if not path.is_file():
        raise SystemExit(f"variant {spec!r}: not a file (nor REV: for a git revision)")
    return path.read_text(), current


def _export_at_revision(rev: str, tables_dir, out: Path, layout: str | None, work: Path) -> None:
    """Export ``tables_dir`` with the ``export_c`` of git revision ``rev`` (its ``src/`` unpacked into
    ``work``), in double storage and, if given, ``layout``."""
    src = work / f"src-{hashlib.sha256(rev.encode()).hexdigest()[:8]}"
    if not src.exists():
        src.mkdir()
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "src"], check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(src)], input=archive, check=True)
    args = "" if layout is None else f", layout={layout!r}"
    code = (f"import sys; sys.path.insert(0, {str(src / 'src')!r}); from uqh_empc.export_c import export_c; "
            f"from uqh_empc.runtime import load_tables; export_c(load_tables({str(tables_dir)!r}), {str(out)!r}, 'double'{args})")  # fmt: skip
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"exporting the tables with the exporter of {rev!r} failed:\n{done.stderr}")


def _compile(cc: str, args: list[str]) -> None:
    done = subprocess.run([cc, *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"{cc} {' '.join(args)} failed:\n{done.stderr}")


def _build(variants: list[str], tables, work: Path) -> list[ctypes.CDLL]:
    """One shared library per variant; the exported tables are compiled once per distinct header."""
    from uqh_empc.export_c import export_c

    cc = shutil.which(os.environ.get("CC") or "cc")
    if cc is None:
        raise SystemExit("benchmarks/c_variants.py needs a C compiler (cc)")
    objects: dict[str, list[str]] = {}
    libs = []
    current = (RUNTIME / "uqh_empc.h").read_text()
    for i, spec in enumerate(variants):
        spec, layout = _split_layout(spec)
        source, header = _variant_sources(spec, current)
        key = hashlib.sha256(header.encode()).hexdigest()[:12] + "-" + (layout or "default")
        exported = work / f"tables-{key}"
        if not exported.exists():
            if header == current:
                export_c(tables, exported, "double", layout=layout or "fast")
            else:  # another runtime version (a REV: variant): its own exporter writes its descriptors
                _export_at_revision(spec[:-1], tables.path, exported, layout, work)
        table_sources = sorted(exported.glob("uqh_empc_*.c"))
        include = work / f"include-{key}"
        if key not in objects:
            include.mkdir()
            (include / "uqh_empc.h").write_text(header)
            out = work / f"obj-{key}"
            out.mkdir()
            paths = _BENCH.compile_objects(cc, [*C_FLAGS, f"-I{include}", f"-I{exported}"], [*table_sources, BENCH_C], out)
            objects[key] = [str(p) for p in paths]
        src = work / f"variant{i}.c"
        src.write_text(source)
        lib = work / f"libvariant{i}.so"
        _compile(cc, [*C_FLAGS, "-shared", f"-I{include}", str(src), *objects[key], "-o", str(lib)])
        libs.append(_BENCH.bench_signatures(ctypes.CDLL(str(lib), mode=os.RTLD_LOCAL)))
    return libs


def _paired(libs, loop: str, mode: int, theta: np.ndarray, rounds: int, reps: int) -> list[dict]:
    """Per variant: median and minimum ns per first move, the median within-round ratio to the first,
    and whether its loop's checksum (the sum of every first move's first component, in the loop's
    order) equals the first variant's: a quick sign of the same results."""
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    descs = [lib.bench_controller(0 if loop == "attitude" else 1, mode) for lib in libs]
    checksum = ctypes.c_double()
    times = np.empty((rounds, len(libs)))
    sums = np.empty((rounds, len(libs)))
    for r in range(rounds):
        for v, (lib, desc) in enumerate(zip(libs, descs)):
            times[r, v] = lib.bench_loop(desc, theta.shape[0], theta.ctypes.data, reps, ctypes.byref(checksum))
            sums[r, v] = checksum.value
    if times.min() < 0:
        raise SystemExit(f"{loop}-{mode}: an evaluation failed in the C loop")
    ratios = times / times[:, :1]
    return [{"median_ns": float(np.median(times[:, v])), "min_ns": float(times[:, v].min()),
             "ratio": float(np.median(ratios[:, v])), "same_checksum": bool(np.array_equal(sums[:, v], sums[:, 0]))}
            for v in range(len(libs))]  # fmt: skip


def _closed_loop_theta(tables, log, loop: str, mode: int) -> np.ndarray:
    """The parameters of the ticks of the S4 run ``log`` in which ``loop`` used ``mode``, in tick
    order, clipped to the box as ``Controller`` does."""
    theta, modes = _BENCH.closed_loop_ticks(tables, log, loop)
    if not np.any(modes == mode):
        raise SystemExit(f"--sample s4: the S4 run never uses {loop}-{mode}; choose a mode it visits")
    return theta[modes == mode]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("variants", nargs="+", metavar="VARIANT", help="uqh_empc.c path or REV: (at least two)")
    parser.add_argument("--tables", default=str(ROOT / "tables" / "seed"))
    parser.add_argument("--controllers", default="attitude-1,attitude-6",
                        help="comma-separated loop-mode list (default attitude-1,attitude-6)")  # fmt: skip
    parser.add_argument("--rounds", type=int, default=24)
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--reps", type=int, default=20, help="passes over the points per timed loop")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--sample", choices=("uniform", "s4", "repeat"), default="uniform",
                        help="uniform: --points uniform samples of each controller's box (default); s4: the "
                             "parameters of the controller's ticks of the S4 closed-loop run, in tick order "
                             "(the tables and the branch predictors warm, as on a flight controller); repeat: "
                             "the first uniform sample --points times (every decision predicted: the walk's "
                             "floor without mispredictions)")  # fmt: skip
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if len(args.variants) < 2:
        parser.error("give at least two variants (the first is the reference)")
    for name in ("rounds", "points", "reps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name} must be at least 1; got {getattr(args, name)}")

    from uqh_empc.runtime import TableError, load_tables

    try:
        tables = load_tables(args.tables)
    except TableError as exc:
        raise SystemExit(f"--tables: {exc}") from None
    wanted = []
    for item in args.controllers.split(","):
        loop, _, mode = item.strip().partition("-")
        if not mode.isdigit() or (loop, int(mode)) not in tables.controllers:
            raise SystemExit(f"--controllers: {item.strip()!r} is not a controller of {args.tables}")
        wanted.append((loop, int(mode)))
    rng = np.random.default_rng(args.seed)
    log = _BENCH.closed_loop_log(tables) if args.sample == "s4" else None
    if args.sample == "s4" and log is None:
        raise SystemExit(f"--sample s4: {args.tables} does not hold every mode, so S4 cannot run")
    samples = []  # before compiling: a mode the closed loop never visits is a quick error
    for loop, mode in wanted:
        a = tables.controller(loop, mode).arrays
        lo, hi = a["theta_lo"], a["theta_hi"]
        if args.sample == "repeat":
            samples.append(np.repeat(lo + (hi - lo) * rng.uniform(size=(1, lo.size)), args.points, axis=0))
        elif log is None:
            samples.append(lo + (hi - lo) * rng.uniform(size=(args.points, lo.size)))
        else:
            samples.append(_closed_loop_theta(tables, log, loop, mode))
    work = Path(tempfile.mkdtemp(prefix="uqh-empc-variants-"))
    try:
        print(f"compiling {len(args.variants)} variants ...", file=sys.stderr, flush=True)
        libs = _build(args.variants, tables, work)
        results = []
        print("| controller | variant | median ns | min ns | median ratio to the first | checksum as the first's |")
        print("|---|---|---|---|---|---|")
        for (loop, mode), theta in zip(wanted, samples):
            for spec, row in zip(args.variants, _paired(libs, loop, mode, theta, args.rounds, args.reps)):
                results.append({"controller": f"{loop}-{mode}", "variant": spec, **row})
                same = "yes" if row["same_checksum"] else "**no**"
                print(f"| {loop}-{mode} | `{spec}` | {row['median_ns']:.1f} | {row['min_ns']:.1f} | {row['ratio']:.3f} | {same} |",
                      flush=True)  # fmt: skip
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps({"rounds": args.rounds, "points": args.points, "reps": args.reps,
                                               "seed": args.seed, "results": results}, indent=1) + "\n")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
