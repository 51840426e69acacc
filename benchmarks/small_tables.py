"""Issue 23 side by side: the size, the static worst case and the instructions of the explicit
first move, in both representations, against DAQP's C solve of the same QPs.

For every stored controller of a table set (the symmetric seed set by default):

- **bytes**: the table's C data as compiled objects (``uqh-empc export-c``, float storage,
  ``gcc -O2 -c``, the ``size`` of the objects: text + data), per representation, for the
  laws in both layouts;
- **bound**: the static worst case of one first move in floating-point operations (the
  manifest's ``worst_case_flops``, :func:`mpt.table_contract.worst_case_flops`), and in
  instructions: the runtime built with ``-DUQH_EMPC_MEASURE`` and run exhaustively
  (``uqh_empc_exhaustive``: every candidate of a list checked in full, none accepted early, the
  domain map comparing every key) at one point of every leaf the fundamental domain reaches
  (:func:`leaf_points`), counted by callgrind. In that build an evaluation ending in a leaf
  executes at most its leaf's exhaustive instructions (the same compiled code, the early exits
  runtime decisions), which is checked on every sample (``within``); the largest over the leaves
  is the static instruction bound. The production build (no ``UQH_EMPC_MEASURE``) is what the
  medians and maxima below count; it runs a few instructions fewer per decision (0.98-1.0 of the
  measurement build's counts);
- **instructions**: callgrind counts of ``uqh_empc_evaluate`` per sample
  (:mod:`explicit_instructions`) and of DAQP's C solve (:mod:`daqp_instructions`, warm start,
  primal_tol 1e-12 / dual_tol 1e-14) on the same uniform samples of the mode's box: medians and
  maxima, the ratios side by side.

Usage::

    python benchmarks/small_tables.py [--tables tables/seed] [--samples 100000]
        [--json results/small_tables.json] [--sizes-only]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from daqp_instructions import daqp_counts  # noqa: E402
from explicit_instructions import explicit_counts  # noqa: E402

from mpt import table_contract as contract  # noqa: E402
from uqh_empc.export_c import export_c  # noqa: E402
from uqh_empc.runtime import load_tables  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MEASURE = ("-DUQH_EMPC_MEASURE",)
"""The measurement build: the same code with the early exits as runtime decisions."""


def compiled_bytes(tables, representation: str, layout: str = "compact") -> dict[str, int]:
    """``size`` (text + data) of each controller's compiled data object, float storage."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="small-tables-") as tmp:
        export_c(tables, tmp, "float", layout=layout)
        for c in sorted([*Path(tmp).glob("uqh_empc_attitude_*.c"), *Path(tmp).glob("uqh_empc_altitude_*.c")]):
            obj = c.with_suffix(".o")
            subprocess.run(["gcc", "-std=c99", "-O2", "-DUQH_EMPC_STORAGE_FLOAT", f"-I{ROOT / 'runtime'}", f"-I{tmp}",
                            "-c", str(c), "-o", str(obj)], check=True)  # fmt: skip
            text, data = subprocess.run(["size", str(obj)], capture_output=True, text=True, check=True).stdout.splitlines()[1].split()[:2]
            out[c.stem.removeprefix("uqh_empc_").replace("_", "-")] = int(text) + int(data)
    return out


def _paths(a: dict) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """The split rows ``P t <= c`` of every leaf's path (children follow their parents)."""
    n = a["tree_hp"].shape[1] - 1
    paths = {0: []}
    out = {}
    for k in range(a["node_hp"].shape[0]):
        path = paths.pop(k)
        h = int(a["node_hp"][k])
        if h >= 0:
            left = int(a["node_next"][k])
            paths[left], paths[left + 1] = path + [(h, 1.0)], path + [(h, -1.0)]
        else:
            rows = [a["tree_hp"][hh, :n] * sg for hh, sg in path]
            out[k] = (np.array(rows).reshape(-1, n), np.array([a["tree_hp"][hh, n] * sg for hh, sg in path]))
    return out


def leaf_points(stored, rng: np.random.Generator, samples: int = 100_000) -> dict[int, np.ndarray]:
    """A normalised point of every leaf cell that the stored table's domain reaches: the first of
    ``samples`` uniform points mapped into the domain, else the cell's Chebyshev centre (an LP over
    the path, the box and the domain's cone); leaves whose cell misses the domain are never reached."""
    from scipy.optimize import linprog

    from mpt.symmetry import FundamentalDomain, SignedPermutation

    a = stored.arrays
    n = stored.n_theta
    t = stored.domain.into(rng.uniform(-1.0, 1.0, (samples, n)))[0]
    reached = stored.walk_leaves(t)
    points = {int(k): t[np.flatnonzero(reached == k)[0]] for k in np.unique(reached)}
    d = stored.domain
    cone = np.zeros((0, n))
    if d.order > 1:
        elements = tuple(SignedPermutation(d.theta_perm[e], d.theta_sign[e]) for e in range(d.order))
        cone = FundamentalDomain(elements, d.keys).halfspaces
    for k, (P, c) in _paths(a).items():
        if k in points:
            continue
        A = np.vstack([P, cone, np.eye(n), -np.eye(n)])
        b = np.concatenate([c, np.zeros(cone.shape[0]), np.ones(2 * n)])
        res = linprog(np.r_[np.zeros(n), -1.0], A_ub=np.c_[A, np.linalg.norm(A, axis=1)], b_ub=b,
                      bounds=[(None, None)] * n + [(0, 1)], method="highs")  # fmt: skip
        if res.status == 0 and res.x[-1] > 1e-9 and stored.walk_leaves(res.x[None, :n])[0] == k:
            points[k] = res.x[:n]
    return points


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", type=Path, default=ROOT / "tables" / "seed")
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--sizes-only", action="store_true", help="only the compiled data sizes (seconds, no callgrind)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    sets = {rep: load_tables(args.tables, rep) for rep in contract.REPRESENTATIONS}
    sizes = {("laws", "compact"): compiled_bytes(sets["laws"], "laws", "compact"),
             ("laws", "fast"): compiled_bytes(sets["laws"], "laws", "fast"),
             ("active-set", "fast"): compiled_bytes(sets["active-set"], "active-set")}  # fmt: skip
    totals = {f"{rep} ({layout})": sum(v.values()) for (rep, layout), v in sizes.items()}
    stored = [k for k in sets["laws"].controllers if sets["laws"].manifest_entry(*k)["representative"] == k[1]]
    rows = []
    for loop, mode in [] if args.sizes_only else stored:
        name = f"{loop}-{mode}"
        laws = sets["laws"].controller(loop, mode)
        lo, hi = laws.arrays["theta_lo"], laws.arrays["theta_hi"]
        theta = np.random.default_rng([args.seed, mode, len(loop)]).uniform(lo, hi, (args.samples, lo.size))
        daqp = daqp_counts(loop, mode, theta, warm=True)
        entry = sets["laws"].manifest_entry(loop, mode)
        for rep in contract.REPRESENTATIONS:
            table = sets[rep].controller(loop, mode)
            with tempfile.TemporaryDirectory(prefix="small-tables-export-") as export:
                export_c(sets[rep], export, "double")
                r = explicit_counts(Path(export), loop, mode, theta)
                measured = explicit_counts(Path(export), loop, mode, theta, extra_flags=MEASURE)["instructions"]
                points = leaf_points(table, np.random.default_rng(args.seed + 7))
                leaves = np.array(sorted(points))
                at = np.array([points[k] for k in leaves])
                exhaustive = explicit_counts(Path(export), loop, mode, table.arrays["center"] + at / table.arrays["inv_scale"],
                                             extra_flags=MEASURE, exhaustive=True)["instructions"]  # fmt: skip
            ok = r["status"] == 0
            ref = table.evaluate(theta)
            err = float(np.max(np.abs(r["du0"][ok] - daqp["du0"][ok]) / (laws.arrays["u_max"] - laws.arrays["u_min"])))
            per_leaf = dict(zip(leaves.tolist(), exhaustive.tolist()))
            sample_leaves = table.walk_leaves(table.stored_unit(table.unit(theta))[1])
            within = [ins <= per_leaf.get(int(k), np.inf) for ins, k in zip(measured, sample_leaves)]
            bound = int(entry["worst_case_flops"][rep])
            ins = r["instructions"]
            static = int(exhaustive.max())
            rows.append({
                "controller": name, "representation": rep, "bytes_float": sizes[(rep, "compact" if rep == "laws" else "fast")][name],
                "bound_flops": bound, "bound_instructions": static, "leaves_reached": int(leaves.size),
                "samples_within_their_leaf_bound": float(np.mean(within)),
                "median": float(np.median(ins)), "max": int(ins.max()),
                "measure_build_median": float(np.median(measured)), "measure_build_max": int(measured.max()), "daqp_median": float(np.median(daqp["instructions"])),
                "daqp_max": int(daqp["instructions"].max()), "daqp_iterations_max": int(daqp["iterations"].max()),
                "statuses_ok": bool(np.all(ok)), "max_err_vs_daqp": err,
                "numpy_equal": bool(np.array_equal(r["status"], -ref.status.astype(int)) and np.all(ref.status == 0)),
            })  # fmt: skip
            print(f"{name:11s} {rep:10s} bytes {rows[-1]['bytes_float']:8d}  bound {bound:8d} flops {static:9d} instr  "
                  f"median {np.median(ins):8.0f} max {ins.max():8d}  DAQP median {np.median(daqp['instructions']):8.0f} "
                  f"max {daqp['instructions'].max():8d}  DAQP/median {np.median(daqp['instructions']) / np.median(ins):5.2f}x  "
                  f"bound/DAQP max {static / daqp['instructions'].max():6.2f}  within {np.mean(within):.4f}  err {err:.1e}",
                  flush=True)  # fmt: skip
    result = {
        "tables": str(args.tables), "sha256": sets["laws"].sha256, "samples": args.samples, "seed": args.seed,
        "machine": f"{platform.machine()} {platform.processor() or ''}".strip(), "bytes_total": totals,
        "bytes": {f"{rep} ({layout})": v for (rep, layout), v in sizes.items()}, "controllers": rows,
        "seconds": time.perf_counter() - t0,
    }  # fmt: skip
    print("compiled C data (float storage):", ", ".join(f"{k} {v} B" for k, v in totals.items()))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
