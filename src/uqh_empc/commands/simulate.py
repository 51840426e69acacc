"""``uqh-empc simulate``: the closed-loop scenarios S0-S5 with the explicit or the online controller."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from uqh_empc import limits
from uqh_empc.commands._common import DEFAULT_TABLES, EXIT_FAILED, EXIT_OK, UserError, check_output_file, quiet_stdout

ALL_SEEDS = (0, 1, 2, 3, 4)
"""Seeds of ``simulate --all``."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", metavar="NAME", help="S0, S1, S2, S3, S4, S5, S5-lit or S5-stress")
    parser.add_argument("--controller", default="explicit", metavar="KIND",
                        help="explicit (default: the numpy controller on the tables), explicit-c (the whole "
                        "tick in C on the same tables) or online")  # fmt: skip
    parser.add_argument("--seed", default="0", metavar="N", help="seed of the wind and sensor noise (default 0)")
    parser.add_argument("--tables", default=DEFAULT_TABLES, metavar="DIR", help=f"table set (default {DEFAULT_TABLES})")
    parser.add_argument("--plot", metavar="FILE.png", help="write the paper-style figure")
    parser.add_argument("--csv", metavar="FILE", help="write the 100 Hz true-state log")
    parser.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    parser.add_argument("--all", action="store_true", help="run every scenario for seeds 0-4; print a pass/fail table")


def _seed(text: str) -> int:
    try:
        seed = int(text)
    except (TypeError, ValueError):
        raise UserError(f"--seed must be a non-negative integer; got {text!r}") from None
    if seed < 0 or seed > limits.MAX_SEED:
        raise UserError(f"--seed must be a non-negative integer at most {limits.MAX_SEED} (uqh_empc.limits); got {text!r}")
    return seed


def _scenario_names(args: argparse.Namespace) -> list[str]:
    from uqh_empc.sim.scenarios import SCENARIO_NAMES

    if args.all:
        if args.scenario is not None:
            raise UserError("--scenario cannot be combined with --all (it runs every scenario)")
        if args.csv or args.plot:
            raise UserError("--csv and --plot need a single run: use --scenario instead of --all")
        return list(SCENARIO_NAMES)
    if args.scenario is None:
        raise UserError("--scenario is required (or --all)")
    if args.scenario not in SCENARIO_NAMES:
        raise UserError(f"unknown scenario {args.scenario!r}; known: {', '.join(SCENARIO_NAMES)}")
    return [args.scenario]


def _controller(args: argparse.Namespace):
    """``("online", None)``, ``("explicit", table_set)`` or ``("explicit-c", table_set)``."""
    if args.controller == "online":
        return "online", None
    if args.controller not in ("explicit", "explicit-c"):
        raise UserError(f"--controller must be 'explicit', 'explicit-c' or 'online'; got {args.controller!r}")
    from uqh_empc import runtime

    load_tables = getattr(runtime, "load_tables", None)
    if load_tables is None:
        raise UserError("explicit tables are not available yet: use --controller online")
    path = Path(args.tables)
    if not path.is_dir():
        raise UserError(f"table set not found: {args.tables} is not a directory")
    try:
        return args.controller, load_tables(path)
    except (OSError, ValueError, TypeError, KeyError) as exc:
        hint = ""
        from uqh_empc.build import missing_controllers

        try:
            missing = missing_controllers(path)
        except (OSError, ValueError):
            missing = []
        if missing:
            hint = f" ({len(missing)} data files are not built yet: run uqh-empc build-tables --complete --out {args.tables})"
        raise UserError(f"cannot load the table set {args.tables}: {exc}{hint}") from None


def _run_one(name: str, seed: int, kind: str, tables):
    from uqh_empc.sim.metrics import evaluate
    from uqh_empc.sim.scenarios import simulate

    try:
        with quiet_stdout():
            result = simulate(name, kind, seed=seed, tables=tables)
    except ValueError as exc:  # e.g. a table set built from another configuration
        raise UserError(f"{name}: {exc}") from None
    return result, evaluate(result)


def _print_metrics(metrics) -> None:
    status = "PASS" if metrics.passed else "FAIL"
    print(f"{metrics.scenario} seed {metrics.seed} ({metrics.controller}): {status}")
    for c in metrics.criteria:
        mark = {True: "ok  ", False: "FAIL", None: "n/a "}[c.passed]
        value = "-" if c.value is None else f"{c.value:.6g}"
        print(f"  {mark} {c.id:26s} {value:>12s} {c.relation} {c.threshold:g}   (reference {c.reference})")


def run(args: argparse.Namespace) -> int:
    names = _scenario_names(args)
    seeds = list(ALL_SEEDS) if args.all else [_seed(args.seed)]
    if args.all and args.seed != "0":
        raise UserError("--seed cannot be combined with --all (it runs seeds 0-4)")
    for flag, target in (("--csv", args.csv), ("--plot", args.plot)):
        if target is not None:
            check_output_file(flag, target)
    kind, tables = _controller(args)
    runs = [(name, seed) for name in names for seed in seeds]
    progress = None
    if args.all and sys.stderr.isatty():
        from tqdm import tqdm

        progress = tqdm(total=len(runs), file=sys.stderr, unit="run")
    all_metrics = []
    for name, seed in runs:
        result, metrics = _run_one(name, seed, kind, tables)
        all_metrics.append(metrics)
        if progress is not None:
            progress.set_postfix_str(f"{name} seed {seed}")
            progress.update()
        if args.csv:
            from uqh_empc.sim.result import write_csv

            try:
                write_csv(result, args.csv)
            except OSError as exc:
                raise UserError(f"--csv {args.csv}: cannot write ({exc.strerror or exc})") from None
        if args.plot:
            from uqh_empc.plots import plot_result

            try:
                plot_result(result, args.plot)
            except OSError as exc:
                raise UserError(f"--plot {args.plot}: cannot write ({exc.strerror or exc})") from None
            except ValueError as exc:  # matplotlib: an unknown file format
                raise UserError(f"--plot {args.plot}: {exc}") from None
    if progress is not None:
        progress.close()
    passed = all(m.passed for m in all_metrics)
    if args.json:
        if args.all:
            payload = {"passed": passed, "controller": kind, "runs": [m.to_dict() for m in all_metrics]}
        else:
            payload = all_metrics[0].to_dict()
        print(json.dumps(payload, allow_nan=False))
    elif args.all:
        print(f"{'scenario':10s} {'seed':>4s}  result  failed criteria")
        for m in all_metrics:
            failed = ", ".join(c.id for c in m.failed)
            print(f"{m.scenario:10s} {m.seed:4d}  {'pass' if m.passed else 'FAIL':6s}  {failed}")
        n_pass = sum(m.passed for m in all_metrics)
        print(f"{n_pass}/{len(all_metrics)} runs passed ({kind} controller)")
    else:
        _print_metrics(all_metrics[0])
    return EXIT_OK if passed else EXIT_FAILED


