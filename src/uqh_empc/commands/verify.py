"""``uqh-empc verify``: a table set against the online QP (equivalence, coverage, KKT, closed loop).

The checks live in :mod:`uqh_empc.verify`; this module parses the flags, shows progress and
prints the report (a table, or one JSON object with ``--json``). Exit status 0 when every
check of every controller is within its tolerance, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from uqh_empc import limits
from uqh_empc.commands._common import integer_arg, DEFAULT_TABLES, EXIT_FAILED, EXIT_OK, UserError, quiet_stdout


def configure(parser: argparse.ArgumentParser) -> None:
    from uqh_empc.verify import DEFAULT_SAMPLES, ORACLES

    parser.add_argument("--tables", default=DEFAULT_TABLES, metavar="DIR", help=f"table set (default {DEFAULT_TABLES})")
    parser.add_argument("--samples", default=None, metavar="N",
                        help=f"sampled parameters per controller (default {DEFAULT_SAMPLES}; {QUICK_SAMPLES} with --quick)")  # fmt: skip
    parser.add_argument("--oracle", default=None, metavar="NAME",
                        help=f"online solver: {', '.join(ORACLES)} (default osqp, the project's reference OnlineMPC; "
                             "daqp with --quick)")  # fmt: skip
    parser.add_argument("--quick", action="store_true",
                        help=f"about a minute on 2 cores: {QUICK_SAMPLES} samples per controller, the daqp oracle, no "
                             "closed-loop check (the coverage of every facet stays complete)")  # fmt: skip
    parser.add_argument("--referee", default="auto", metavar="NAME",
                        help="solver consulted where the oracle fails or disagrees: auto (daqp; osqp for the daqp "
                             f"oracle), none, {', '.join(ORACLES)}")  # fmt: skip
    parser.add_argument("--seed", default="0", metavar="N", help="seed of the samples (default 0)")
    parser.add_argument("--controller", action="append", metavar="NAME",
                        help="verify only this controller, e.g. attitude-1 (repeatable; default: all)")  # fmt: skip
    parser.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop check (scenarios S1-S5)")
    parser.add_argument("--representation", default="laws", choices=("laws", "active-set"),
                        help="the tables' representation the first moves are evaluated with (default laws)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


QUICK_SAMPLES = 1000
"""``verify --quick``: sampled parameters per controller."""


def _load(path_text: str, representation: str = "laws"):
    from uqh_empc.runtime.tables import TableError, load_tables

    path = Path(path_text)
    if not path.exists():
        raise UserError(f"--tables: table set not found: {path_text} does not exist")
    if not path.is_dir():
        raise UserError(f"--tables: {path_text} is a file, not a table set directory")
    try:
        return load_tables(path, representation)
    except TableError as exc:
        raise UserError(f"--tables: {exc}") from None


def _controllers(names: list[str] | None, table_set) -> list[tuple[str, int]] | None:
    if not names:
        return None
    known = {f"{loop}-{mode}": (loop, mode) for loop, mode in table_set.controllers}
    out = []
    for name in names:
        if name not in known:
            raise UserError(f"--controller: no controller {name!r} in the table set (it has {', '.join(known)})")
        out.append(known[name])
    return out


class _Progress:
    """Bars on a terminal (one per controller, the stage as postfix); one summary line per controller otherwise."""

    def __init__(self, names: list[str], closed_loop: bool, weights: dict[str, float] | None = None) -> None:
        self.tty = sys.stderr.isatty()
        self.bars = {}
        self.stage = {}
        self.t0 = time.perf_counter()
        self.weights = weights or {name: 1.0 for name in names}  # the estimate of the time left: by weight
        self.finished: set[str] = set()
        if self.tty:
            from tqdm import tqdm

            rows = (["closed-loop"] if closed_loop else []) + names
            width = max(len(n) for n in rows)
            for i, name in enumerate(rows):
                self.bars[name] = tqdm(total=1, desc=name.ljust(width), position=i, file=sys.stderr, leave=True,
                                       dynamic_ncols=True, bar_format="{desc} {percentage:3.0f}%|{bar}| {postfix}")  # fmt: skip

    def update(self, name: str, stage: str, done: int, total: int) -> None:
        bar = self.bars.get(name)
        if bar is None:
            return
        if self.stage.get(name) != stage:
            self.stage[name] = stage
            bar.reset(total=max(total, 1))
            bar.set_postfix_str(stage, refresh=False)
        bar.n = done
        bar.refresh()

    def done(self, report) -> None:
        bar = self.bars.get(report.controller)
        if bar is not None:
            bar.n = bar.total
            bar.set_postfix_str(f"{'PASS' if report.passed else 'FAIL'} in {report.seconds['total']:.1f} s")
            bar.refresh()
            return
        r = report
        self.finished.add(r.controller)
        cl = "skipped" if r.closed_loop_points is None else f"{r.closed_loop_points} points max err {r.closed_loop_max_error:.2g}"
        print(f"{r.controller}: {r.samples} samples, max err {r.max_error:.2g}, p99 {r.p99_error:.2g}, "
              f"disputed {r.disputed}, holes {r.holes}, overlaps {r.overlaps}, "
              f"facet failures {r.facet_failures}/{r.facets}, max KKT {r.max_kkt:.2g}, closed loop {cl}, "
              f"{'PASS' if r.passed else 'FAIL'} ({r.seconds['total']:.1f} s) {self.eta()}", file=sys.stderr, flush=True)  # fmt: skip

    def eta(self) -> str:
        """``[k/N, elapsed, about T left]``: the time left in proportion to the controllers' weights."""
        done = sum(w for n, w in self.weights.items() if n in self.finished)
        left = sum(w for n, w in self.weights.items() if n not in self.finished)
        elapsed = time.perf_counter() - self.t0
        tail = f", about {elapsed * left / done:.0f} s left" if done > 0 and left > 0 else ""
        return f"[{len(self.finished)}/{len(self.weights)}, {elapsed:.0f} s elapsed{tail}]"

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def _weights(table_set, names: list[str], samples: int, oracle: str) -> dict[str, float]:
    """Each controller's share of the work, for the estimate of the time left (rough): its samples
    (an iterative oracle about ten times DAQP's cost per sample) plus, for a stored table, ten per
    facet hyperplane (the coverage check; a mapped controller's is its representative's, done once)."""
    per_sample = 1.0 if oracle == "daqp" else 10.0
    weights = {}
    for name in names:
        loop, mode = name.rsplit("-", 1)
        entry = table_set.manifest_entry(loop, int(mode))
        stored = entry.get("representative", int(mode)) == int(mode)
        facets = entry.get("counts", {}).get("hyperplanes", 0) if stored else 0
        weights[name] = samples * per_sample + 10.0 * facets
    return weights


def _fmt(value, spec: str = ".2e") -> str:
    return "-" if value is None else format(value, spec)


def print_report(report, stream) -> None:
    """The human table of a :class:`uqh_empc.verify.VerifyReport`."""
    tol = report.tolerances
    referee = report.referee or "none"
    print(f"table set {report.path} (sha256 {report.sha256[:16]}...), {report.representation} representation, "
          f"oracle {report.oracle}, referee {referee}, seed {report.seed}", file=stream)  # fmt: skip
    header = (f"{'controller':12s} {'samples':>8s} {'max err':>9s} {'p99':>9s} {'disputed':>8s} {'holes':>5s} "
              f"{'overlaps':>8s} {'facet fails':>11s} {'max KKT':>9s} {'closed loop':>11s} {'pass':>4s}")  # fmt: skip
    print(header, file=stream)
    for r in report.controllers:
        print(f"{r.controller:12s} {r.samples:8d} {_fmt(r.max_error):>9s} {_fmt(r.p99_error):>9s} {r.disputed:8d} "
              f"{r.holes:5d} {r.overlaps:8d} {r.facet_failures:11d} {_fmt(r.max_kkt):>9s} "
              f"{_fmt(r.closed_loop_max_error):>11s} {'yes' if r.passed else 'NO':>4s}", file=stream)  # fmt: skip
    print(f"tolerances: |du0 err| <= {tol.error:g} of the input range (u_max - u_min); KKT residual <= {tol.kkt:g}; "
          f"facet slack {tol.facet:g}, gaps below {tol.gap:g} ignored (normalised units); "
          f"oracle failures <= {tol.oracle_failures}", file=stream)  # fmt: skip
    if report.closed_loop:
        print("closed loop: scenarios S1-S5, seed 0, explicit controller on this table set", file=stream)
    else:
        print(f"closed loop: {report.closed_loop_note}", file=stream)
    failures = report.failures
    if failures:
        total = sum(r.n_failures for r in report.controllers)
        print(f"failures ({total}; the first {min(len(failures), 20)} listed):", file=stream)
        for f in failures[:20]:
            where = "no region" if f.region is None else f"region {f.region}"
            theta = "" if f.theta is None else " at theta [" + ", ".join(f"{x:.6g}" for x in f.theta) + "]"
            value = "" if f.value is None else f" {f.value:.3g}"
            print(f"  {f.controller} {where}: {f.check}{value} ({f.detail}){theta}", file=stream)
    verdict = "PASS" if report.passed else "FAIL"
    print(f"verify: {verdict} ({len(report.controllers)} controllers, {report.wall_seconds:.1f} s)", file=stream)


def run(args: argparse.Namespace) -> int:
    from uqh_empc.verify import DEFAULT_SAMPLES, ORACLES, verify_tables

    samples = integer_arg("--samples", args.samples, 1, limits.MAX_SAMPLES) if args.samples is not None else (
        QUICK_SAMPLES if args.quick else DEFAULT_SAMPLES)  # fmt: skip
    seed = integer_arg("--seed", args.seed, 0, limits.MAX_SEED)
    if args.oracle is None:
        args.oracle = "daqp" if args.quick else "osqp"
    closed_loop = not (args.no_closed_loop or args.quick)
    if args.oracle not in ORACLES:
        raise UserError(f"--oracle must be one of {', '.join(ORACLES)}; got {args.oracle!r}")
    if args.referee not in ("auto", "none", *ORACLES):
        raise UserError(f"--referee must be auto, none or one of {', '.join(ORACLES)}; got {args.referee!r}")
    table_set = _load(args.tables, args.representation)
    chosen = _controllers(args.controller, table_set)
    names = [f"{l}-{m}" for l, m in (chosen or table_set.controllers)]
    if args.quick:
        print(f"uqh-empc verify: quick: {samples} samples per controller (default {DEFAULT_SAMPLES}), the {args.oracle} "
              "oracle, no closed-loop check; the coverage of every facet (holes, overlaps) stays complete",
              file=sys.stderr)  # fmt: skip
    progress = _Progress(names, closed_loop=closed_loop, weights=_weights(table_set, names, samples, args.oracle))
    t0 = time.perf_counter()
    try:
        with quiet_stdout():
            report = verify_tables(
                table_set, samples=samples, oracle=args.oracle, seed=seed, closed_loop=closed_loop,
                controllers=chosen, progress=progress.update, on_done=progress.done, referee=args.referee,
            )  # fmt: skip
    finally:
        progress.close()
    if args.json:
        print(json.dumps(report.as_dict(), allow_nan=False))
    else:
        print_report(report, sys.stdout)
    if not progress.tty and not args.json:
        print(f"verified {args.tables} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return EXIT_OK if report.passed else EXIT_FAILED
