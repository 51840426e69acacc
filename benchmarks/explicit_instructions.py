"""x86-64 instructions of the explicit C first move, per sample (callgrind), beside DAQP's.

The runtime (``runtime/uqh_empc.c``), the files of ``uqh-empc export-c`` (one representation, one
storage precision) and ``benchmarks/explicit_c/harness.c`` are compiled with
:data:`daqp_instructions.CFLAGS` (the flags of DAQP's build, so that both are counted alike).
Each sample's ``uqh_empc_evaluate`` lies between the callgrind client requests and is counted
exactly as DAQP's solve is (:func:`daqp_instructions._callgrind_totals`: one profile part per
sample, its ``totals:`` line, the bracket's constant overhead subtracted).

Usage::

    python benchmarks/explicit_instructions.py --tables tables/seed --representation active-set \\
        --loop attitude --mode 6 --samples 2000
"""

from __future__ import annotations

import argparse
import hashlib
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from daqp_instructions import CALIBRATION, CC, CFLAGS, _callgrind_totals, _require, _run  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HARNESS = Path(__file__).resolve().parent / "explicit_c" / "harness.c"
PRECISION_FLAGS = {"double": (), "float": ("-DUQH_EMPC_STORAGE_FLOAT", "-DUQH_EMPC_USE_FLOAT"),
                   "float-storage": ("-DUQH_EMPC_STORAGE_FLOAT",)}  # fmt: skip
"""The builds: double compute and storage, float compute and storage, float storage only."""


def build_harness(export_dir: Path, precision: str = "double", extra_flags: tuple[str, ...] = ()) -> Path:
    """Compile the runtime, the exported tables in ``export_dir`` and the harness (cached beside them).

    Parameters
    ----------
    export_dir : Path
        The output of ``uqh-empc export-c`` (its ``--precision`` must match ``precision``).
    precision : {"double", "float", "float-storage"}
    extra_flags : tuple of str
        More compiler flags (e.g. the four-lane sums).

    Returns
    -------
    Path
        The executable.
    """
    cc = _require(CC, "to compile the runtime and the harness")
    flags = (*CFLAGS, *PRECISION_FLAGS[precision], *extra_flags, "-DHARNESS_REQUIRE_CALLGRIND")
    sources = [HARNESS, ROOT / "runtime" / "uqh_empc.c", *sorted(Path(export_dir).glob("uqh_empc_*.c"))]
    key = hashlib.sha256(" ".join(flags).encode())
    for path in [*sources, HARNESS.parent.parent / "callgrind_bracket.h", ROOT / "runtime" / "uqh_empc.h"]:
        key.update(path.read_bytes())
    exe = Path(export_dir) / f".harness-{key.hexdigest()[:16]}"
    if not exe.is_file():
        cmd = [cc, *flags, "-I", str(ROOT / "runtime"), "-I", str(export_dir), *map(str, sources), "-o", str(exe)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"compiling the explicit harness failed:\n{done.stderr}")
    return exe


def explicit_counts(export_dir: Path, loop: str, mode: int, theta: np.ndarray, precision: str = "double",
                    extra_flags: tuple[str, ...] = (), count: bool = True, exhaustive: bool = False) -> dict:  # fmt: skip
    """The exported C first move of ``(loop, mode)`` at each parameter of ``theta``, counted.

    ``exhaustive`` (with ``-DUQH_EMPC_MEASURE`` among ``extra_flags``) runs every evaluation
    exhaustively (``uqh_empc_exhaustive``): its counts are the dearest work of the leaf reached.

    Returns
    -------
    dict
        ``du0`` (N, n_u), ``status`` (N,) (0 or the negated status), ``law`` (N,), and
        ``instructions`` (N,) (Ir per sample, the bracket overhead subtracted; None without
        ``count``), ``bracket_overhead``, ``native_seconds``, ``callgrind_seconds``.
    """
    exe = build_harness(Path(export_dir), precision, extra_flags)
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    with tempfile.TemporaryDirectory(prefix="explicit-counts-") as tmp:
        tmp = Path(tmp)
        with open(tmp / "samples.bin", "wb") as fh:
            fh.write(np.array(theta.shape, dtype=np.int32).tobytes() + theta.tobytes())
        cmd = [str(exe), str(0 if loop == "attitude" else 1), str(mode), str(tmp / "samples.bin")]
        t0 = time.perf_counter()
        tail = ["--exhaustive"] if exhaustive else []
        _run([*cmd, str(tmp / "native.bin"), *tail])
        native_seconds = time.perf_counter() - t0
        out = np.fromfile(tmp / "native.bin").reshape(len(theta), -1)
        instructions = overhead = callgrind_seconds = None
        if count:
            t0 = time.perf_counter()
            totals = _callgrind_totals([*cmd, str(tmp / "callgrind.bin"), "--calibrate", str(CALIBRATION), *tail],
                                       tmp / "profile.fifo", tmp / "valgrind.log")  # fmt: skip
            callgrind_seconds = time.perf_counter() - t0
            if len(totals) != CALIBRATION + len(theta) + 1:
                raise RuntimeError(f"expected {CALIBRATION + len(theta) + 1} callgrind parts, got {len(totals)}")
            if len(set(totals[:CALIBRATION])) != 1:
                raise RuntimeError(f"the empty brackets cost different counts {totals[:CALIBRATION]}")
            overhead = totals[0]
            instructions = np.array(totals[CALIBRATION:-1], dtype=np.int64) - overhead
            if np.fromfile(tmp / "callgrind.bin").tobytes() != out.tobytes():
                raise RuntimeError("the run under valgrind gave other results than the native run")
    n_u = out.shape[1] - 2
    return {
        "du0": out[:, :n_u], "status": out[:, n_u].astype(int), "law": out[:, n_u + 1].astype(np.int64),
        "instructions": instructions, "bracket_overhead": overhead, "native_seconds": native_seconds,
        "callgrind_seconds": callgrind_seconds,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> None:
    from uqh_empc.export_c import export_c
    from uqh_empc.runtime import load_tables

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", type=Path, default=ROOT / "tables" / "seed")
    ap.add_argument("--representation", choices=("laws", "active-set"), default="active-set")
    ap.add_argument("--precision", choices=tuple(PRECISION_FLAGS), default="double")
    ap.add_argument("--loop", choices=("attitude", "altitude"), required=True)
    ap.add_argument("--mode", type=int, required=True)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    tables = load_tables(args.tables, args.representation)
    table = tables.controller(args.loop, args.mode)
    lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
    theta = np.random.default_rng(args.seed).uniform(lo, hi, (args.samples, lo.size))
    with tempfile.TemporaryDirectory(prefix="explicit-export-") as export:
        export_c(tables, export, "double" if args.precision == "double" else "float")
        r = explicit_counts(Path(export), args.loop, args.mode, theta, args.precision)
    ins = r["instructions"]
    ref = table.evaluate(theta)
    ok = r["status"] == 0
    print(f"{args.loop}-{args.mode} {args.representation} {args.precision}: instructions median {np.median(ins):.0f} "
          f"max {ins.max()}; statuses {np.unique(r['status']).tolist()}; max |du0 - numpy| "
          f"{np.nanmax(np.abs(r['du0'][ok] - ref.du0[ok])):.3g}; callgrind {r['callgrind_seconds']:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
