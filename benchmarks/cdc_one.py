"""One CDC 2024 mpQP to completion: solve, then ``check_partition`` (10^4 samples) and a JSON record.

For the largest problems of the set, where the side-by-side benchmark (``mpqp_vs_ppopt.py``) is too
slow to repeat: the record has the solve's wall and CPU time, peak resident memory, the solver's
statistics, its progress every 30 s (elapsed s, regions, explored sets, pending candidates, peak
RSS GB) and the check report.

Usage::

    python benchmarks/cdc_one.py 32 --time-limit 3600 --out benchmarks/results/cdc_032_full.json
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

import mpt
from mpt.formats import read_pop_mat

CDC_PATH = Path("/work/shared/benchmarks/cdc24-mpqp/test_set.mat")


def _rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("index", type=int, help="problem index, 0-99")
    ap.add_argument("--time-limit", type=float, default=3600.0, help="solver time limit, s (default 3600)")
    ap.add_argument("--samples", type=int, default=10_000, help="check_partition samples (default 10000)")
    ap.add_argument("--cdc-path", type=Path, default=CDC_PATH, help="the CDC 2024 test_set.mat")
    ap.add_argument("--out", type=Path, required=True, help="JSON record to write")
    args = ap.parse_args(argv)
    problems = read_pop_mat(args.cdc_path)
    if not 0 <= args.index < len(problems):
        ap.error(f"index must be in [0, {len(problems)}); got {args.index}")
    problem = problems[args.index]
    trace: list[list[float]] = []

    def progress(regions: int, explored: int, pending: int, elapsed: float) -> None:
        if not trace or elapsed - trace[-1][0] >= 30.0:
            trace.append([round(elapsed, 1), regions, explored, pending, round(_rss_gb(), 2)])
            print("progress", trace[-1], flush=True)

    cpu0, wall0 = time.process_time(), time.perf_counter()
    partition = mpt.solve_mpqp(problem, mpt.SolverSettings(time_limit=args.time_limit, progress=progress))
    record = {
        "problem": f"cdc-{args.index:03d}", "n_z": problem.n_z, "m": problem.n_constraints, "n_theta": problem.n_theta,
        "status": partition.status.name, "regions": len(partition), "solve_wall_s": time.perf_counter() - wall0,
        "solve_cpu_s": time.process_time() - cpu0, "maxrss_gb_after_solve": _rss_gb(),
        "stats": partition.stats.as_dict(), "progress": trace,
    }  # fmt: skip
    print(json.dumps({k: v for k, v in record.items() if k != "progress"}), flush=True)
    if partition.status == mpt.SolveStatus.SOLVED and args.samples:
        wall1 = time.perf_counter()
        report = mpt.check_partition(problem, partition, args.samples, np.random.default_rng(args.index))
        record["check"] = report.as_dict() | {"passed": report.passed()}
        record["check_wall_s"] = time.perf_counter() - wall1
        print(json.dumps(record["check"]), flush=True)
    record["maxrss_gb"] = _rss_gb()
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
