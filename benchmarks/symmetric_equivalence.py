"""Issue 23 acceptance: the symmetric table set equals a ``--symmetry off`` build of the same
configuration, per controller, in both representations.

Every controller of both sets is evaluated, in the same representation, at the same uniform
samples of its box (numpy evaluators: the contract's reference); the first moves must agree within ``--tolerance`` (1e-12)
of the input range, except at **facet ties**: samples within the facet tolerance
(``mpt.Tolerances().facet``, 1e-8 in normalised units) of a facet of the region the full build
locates them in, where two exact tables may take the two neighbours of a facet, whose laws agree
on it only within their slope times that distance. Ties are counted and their largest difference
reported; a difference beyond the tolerance at a sample that is not a tie fails the run (exit 1).

Usage::

    python benchmarks/symmetric_equivalence.py --full DIR [--tables tables/seed] [--samples 100000]
        [--json results/symmetric_equivalence.json]

``--full DIR``: a table set of the same configuration built with ``uqh-empc build-tables
--symmetry off --out DIR [--config FILE]`` (for the seed configuration built there first when DIR
does not exist: about 3 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import mpt
from mpt import table_contract as contract
from uqh_empc.runtime import load_tables

ROOT = Path(__file__).resolve().parents[1]


def compare(sym, full, geometry, loop: str, mode: int, samples: int, seed: int, tolerance: float, facet: float) -> dict:
    """Differences of one controller at ``samples`` uniform parameters (see the module docstring);
    ``geometry``: the full build's laws tables (the regions, for the facet ties)."""
    table, reference = sym.controller(loop, mode), full.controller(loop, mode)
    regions_of = geometry.controller(loop, mode)
    lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
    theta = np.random.default_rng([seed, mode, len(loop)]).uniform(lo, hi, (samples, lo.size))
    got, want = table.evaluate(theta), reference.evaluate(theta)
    scale = table.arrays["u_max"] - table.arrays["u_min"]
    ok = (got.status == 0) & (want.status == 0)
    diff = np.max(np.abs(got.du0 - want.du0) / scale, axis=1)
    diff[~ok] = np.inf
    beyond = np.flatnonzero(diff > tolerance)
    ties = []
    if beyond.size:
        t = regions_of.unit(theta[beyond])
        regions = regions_of.locate_regions(theta[beyond])
        ties = [i for i, r, x in zip(beyond, regions, t) if r >= 0 and regions_of.violation(int(r), x) > -facet]
    failures = np.setdiff1d(beyond, ties)
    return {
        "controller": f"{loop}-{mode}", "representative": int(sym.manifest_entry(loop, mode)["representative"]),
        "samples": samples, "statuses_ok": bool(np.all(ok)), "max_error": float(np.max(diff, initial=0.0)),
        "max_error_outside_ties": float(np.max(np.delete(diff, ties), initial=0.0)),
        "p99": float(np.quantile(diff[np.isfinite(diff)], 0.99)) if np.isfinite(diff).any() else float("inf"),
        "facet_ties": len(ties), "failures": int(failures.size),
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", type=Path, default=ROOT / "tables" / "seed")
    ap.add_argument("--full", type=Path, required=True)
    ap.add_argument("--samples", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tolerance", type=float, default=1e-12)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if not args.full.exists():  # the seed configuration's (another's: build it with --config first)
        subprocess.run([sys.executable, "-m", "uqh_empc.cli", "build-tables", "--symmetry", "off", "--out", str(args.full)],
                       check=True)  # fmt: skip
    if load_tables(args.full).manifest["config"] != load_tables(args.tables).manifest["config"]:
        raise SystemExit(f"{args.full} was built from another configuration than {args.tables}")
    facet = mpt.Tolerances().facet
    geometry = load_tables(args.full, "laws")
    rows = []
    for rep in contract.REPRESENTATIONS:  # each representation against the full build's same one
        sym, full = load_tables(args.tables, rep), load_tables(args.full, rep)
        for loop, mode in sym.controllers:
            r = compare(sym, full, geometry, loop, mode, args.samples, args.seed, args.tolerance, facet)
            r["representation"] = rep
            rows.append(r)
            print(f"{r['controller']:11s} {rep:10s} (stored: mode {r['representative']}) max {r['max_error']:.2e} "
                  f"(outside ties {r['max_error_outside_ties']:.2e}, p99 {r['p99']:.1e})  facet ties {r['facet_ties']}  "
                  f"failures {r['failures']}", flush=True)  # fmt: skip
    passed = all(r["failures"] == 0 and r["statuses_ok"] for r in rows)
    result = {
        "tables": str(args.tables), "sha256": load_tables(args.tables).sha256, "full": str(args.full),
        "full_sha256": geometry.sha256, "samples": args.samples, "seed": args.seed, "tolerance": args.tolerance,
        "facet_tolerance": facet, "machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
        "passed": passed, "controllers": rows, "seconds": time.perf_counter() - t0,
    }  # fmt: skip
    print("PASS" if passed else "FAIL", f"({time.perf_counter() - t0:.0f} s)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0 if passed else 1


if __name__ == "__main__":
    sys.exit(main())
