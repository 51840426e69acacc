"""Python ``Controller.step`` on the C tick (``backend="native"``) against the numpy controller, paired.

Per scenario, the closed loop runs with the numpy controller (the reference) while a second
controller on the C tick receives the same measurement at every tick, interleaved; the script times
each ``step`` call (``time.perf_counter_ns``) and compares the commands. Reported per scenario and
representation: the median and the 99th percentile of the time per tick of each, their ratio, and
the largest |dU| between them.

Usage::

    python benchmarks/controller_tick.py [--tables tables/seed] [--scenarios S0 S1 ...]
        [--representation laws active-set] [--json results/controller_tick.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from uqh_empc.runtime import load_tables
from uqh_empc.runtime.controller import Controller
from uqh_empc.sim.scenarios import SCENARIOS, simulate

ROOT = Path(__file__).resolve().parents[1]


class _Paired:
    """The numpy controller drives the loop; the native one gets the same measurement each tick."""

    def __init__(self, tables, altitude: bool) -> None:
        self.numpy = Controller(tables, altitude=altitude)
        self.native = Controller(tables, altitude=altitude, backend="native")
        self.t_numpy: list[int] = []
        self.t_native: list[int] = []
        self.err = 0.0

    def set_reference(self, **values) -> None:
        self.numpy.set_reference(**values)
        self.native.set_reference(**values)

    def mode_model(self, loop: str, j: int):
        return self.numpy.mode_model(loop, j)

    def step(self, measurement):
        t0 = time.perf_counter_ns()
        a = self.numpy.step(measurement)
        t1 = time.perf_counter_ns()
        b = self.native.step(measurement)
        t2 = time.perf_counter_ns()
        self.t_numpy.append(t1 - t0)
        self.t_native.append(t2 - t1)
        self.err = max(self.err, float(np.abs(a.U - b.U).max()))
        return a


def run(tables, scn: str) -> dict:
    """One paired closed loop of ``scn``: times (us) and the largest |dU|."""
    holder: list[_Paired] = []

    def factory(config, altitude: bool) -> _Paired:
        holder.append(_Paired(tables, altitude))
        return holder[0]

    factory.__name__ = "paired"
    simulate(scn, factory, tables=tables)
    p = holder[0]
    tn, tc = np.array(p.t_numpy) / 1e3, np.array(p.t_native) / 1e3
    return {
        "scenario": scn, "ticks": int(tn.size), "numpy_us_median": float(np.median(tn)),
        "numpy_us_p99": float(np.percentile(tn, 99)), "native_us_median": float(np.median(tc)),
        "native_us_p99": float(np.percentile(tc, 99)), "speedup_median": float(np.median(tn) / np.median(tc)),
        "max_abs_dU": p.err,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", type=Path, default=ROOT / "tables" / "seed")
    ap.add_argument("--scenarios", nargs="+", default=[s for s in SCENARIOS if s != "S5-lit"])
    ap.add_argument("--representation", nargs="+", default=["laws", "active-set"])
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for rep in args.representation:
        tables = load_tables(args.tables, rep)
        for scn in args.scenarios:
            row = {"representation": rep, **run(tables, scn)}
            rows.append(row)
            print(f"{rep:10s} {scn:9s} ticks {row['ticks']:5d}  numpy {row['numpy_us_median']:7.1f} us "
                  f"(p99 {row['numpy_us_p99']:7.1f})  C tick {row['native_us_median']:5.2f} us "
                  f"(p99 {row['native_us_p99']:5.2f})  {row['speedup_median']:5.1f}x  max |dU| {row['max_abs_dU']:.1e}",
                  flush=True)  # fmt: skip
    result = {"machine": f"{platform.machine()} {platform.processor() or ''}".strip(),
              "python": platform.python_version(), "rows": rows}  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return result


if __name__ == "__main__":
    main()
