"""Re-check the regions a CDC benchmark run flagged as "wrong at their own Chebyshev centre".

The benchmark (``mpqp_vs_ppopt.py``) compares every region's law at its centre with DAQP. On nearly
singular problems DAQP itself fails or is inaccurate there; this script re-solves the problem (the
solver is deterministic, so region indices match the run) and, for every flagged region, reports
the table's own KKT residual at the centre (a residual near rounding proves the table's point
optimal: the QP is convex) next to DAQP's and the KKT-verified Clarabel answer (``mpt.oracle``).

Usage::

    python benchmarks/adjudicate_centres.py --json benchmarks/results/cdc_mpt_600s.json --problem cdc-050
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import mpt
import mpt.formats
from mpt.check import kkt_residual
from mpt.oracle import QPOracle

CDC_PATH = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "cdc24-mpqp" / "test_set.mat"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, required=True, help="JSON written by mpqp_vs_ppopt.py --out")
    parser.add_argument("--problem", required=True, help="problem name in that run, e.g. cdc-050")
    parser.add_argument("--cdc-path", type=Path, default=CDC_PATH)
    args = parser.parse_args()
    rows = {r["name"]: r for r in json.loads(args.json.read_text())["rows"]}
    if args.problem not in rows:
        raise SystemExit(f"--problem: {args.problem!r} is not in {args.json}")
    run = rows[args.problem]["mpt"]
    flagged = run["centre_check"]["wrong_indices"]
    index = int(args.problem.split("-")[1])
    problem = mpt.formats.read_pop_mat(args.cdc_path)[index]
    # the exploration order is deterministic: a run stopped by its time limit holds the first
    # `regions` regions of the full solve, so a region limit reproduces it (and its indices)
    settings = mpt.SolverSettings(max_regions=int(run["regions"])) if run["status"] != "SOLVED" else None
    t0 = time.perf_counter()
    partition = mpt.solve_mpqp(problem, settings)
    print(f"{args.problem}: {len(partition)} regions, {partition.status.name}, {time.perf_counter() - t0:.1f} s")
    daqp, clarabel = QPOracle(problem, "daqp"), QPOracle(problem, "clarabel")
    print("region  radius     table KKT  DAQP (solved, infeasible, |dz|)  Clarabel+refine (solved, |dz|)")
    for r in flagged:
        reg = partition.region(r)
        theta = reg.centre
        z = reg.evaluate(theta)
        kkt = kkt_residual(problem, theta, z, reg.active_set, reg.multipliers(theta))
        d, c = daqp.solve(theta), clarabel.solve(theta)
        dz_d = f"{np.max(np.abs(d.z - z)):.1e}" if d.solved else "-"
        dz_c = f"{np.max(np.abs(c.z - z)):.1e}" if c.solved else "-"
        print(f"{r:7d} {reg.radius:.2e}  {kkt:.1e}   {d.solved!s:5} {d.infeasible!s:5} {dz_d:>8}   {c.solved!s:5} {dz_c:>8}")


if __name__ == "__main__":
    main()
