"""``uqh-empc info``: regions, laws, tree depth, bytes and build time of each controller of a table set."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TextIO

from uqh_empc.commands._common import DEFAULT_TABLES, EXIT_OK, UserError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tables", default=DEFAULT_TABLES, metavar="DIR", help=f"table set (default {DEFAULT_TABLES})")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def rows(table_set, log: dict | None = None) -> list[dict]:
    """One summary dict per controller (the columns of the info table); ``log``: the set's build log
    (:func:`uqh_empc.tables.read_build_log`; read when omitted)."""
    from uqh_empc.export_c import resolved_bytes
    from uqh_empc.runtime.tables import embedded_bytes
    from uqh_empc.tables import read_build_log

    log = (read_build_log(table_set.path) if log is None else log).get("controllers", {})
    out = []
    for entry in table_set.manifest["controllers"]:
        name = f"{entry['loop']}-{entry['mode']}"
        table = table_set.controller(entry["loop"], entry["mode"])
        c = entry["counts"]
        out.append({
            "controller": name,
            "regions": c["regions"],
            "laws": c["laws"],
            "joint_laws": c["joint_laws"],
            "tree_nodes": c["tree_nodes"],
            "depth_max": c["depth_max"],
            "list_length_max": c["list_length_max"],
            "worst_case_tests": c["worst_case_tests"],
            "sampled_tests_mean": c.get("sampled_tests_mean"),  # schema 3 builds record it
            "file_bytes": entry["bytes"],
            "embedded_bytes_double": embedded_bytes(table, "double"),
            "embedded_bytes_float": embedded_bytes(table, "float"),
            "resolved_rows_bytes": resolved_bytes(table),  # added by export-c --layout fast (the default)
            "build_seconds": log.get(name, {}).get("timings", {}).get("total"),
        })  # fmt: skip
    return out


def print_summary(table_set, stream: TextIO, log: dict | None = None) -> None:
    """The human table of :func:`rows`, with a total line."""
    data = rows(table_set, log)
    header = (f"{'controller':12s} {'regions':>8s} {'laws':>14s} {'nodes':>8s} {'depth':>5s} {'list':>4s} "
              f"{'tests':>6s} {'mean':>6s} {'C double':>10s} {'C float':>9s} {'+fast':>9s} {'build s':>8s}")  # fmt: skip
    print(header, file=stream)
    for r in data:
        build = "-" if r["build_seconds"] is None else f"{r['build_seconds']:.1f}"
        mean = "-" if r["sampled_tests_mean"] is None else f"{r['sampled_tests_mean']:.1f}"
        print(
            f"{r['controller']:12s} {r['regions']:8d} {'/'.join(map(str, r['laws'])):>14s} "
            f"{r['tree_nodes']:8d} {r['depth_max']:5d} {r['list_length_max']:4d} {r['worst_case_tests']:6d} {mean:>6s} "
            f"{r['embedded_bytes_double']:10d} {r['embedded_bytes_float']:9d} {r['resolved_rows_bytes']:9d} {build:>8s}",
            file=stream,
        )
    total_build = sum(r["build_seconds"] or 0.0 for r in data)
    print(
        f"{'total':12s} {sum(r['regions'] for r in data):8d} {'':>14s} {sum(r['tree_nodes'] for r in data):8d} {'':>25s} "
        f"{sum(r['embedded_bytes_double'] for r in data):10d} {sum(r['embedded_bytes_float'] for r in data):9d} "
        f"{sum(r['resolved_rows_bytes'] for r in data):9d} {total_build:8.1f}",
        file=stream,
    )


def run(args: argparse.Namespace) -> int:
    from uqh_empc.runtime.tables import TableError, load_tables
    from uqh_empc.tables import read_build_log

    try:
        table_set = load_tables(args.tables)
    except TableError as exc:
        raise UserError(str(exc)) from None
    log = read_build_log(table_set.path)
    env = log.get("environment")
    if args.json:
        print(json.dumps({"tables": str(args.tables), "sha256": table_set.sha256, "build_environment": env,
                          "controllers": rows(table_set, log)}))  # fmt: skip
    else:
        print(f"table set {args.tables} (sha256 {table_set.sha256[:16]}...)")
        if isinstance(env, dict):
            kernels = env.get("blas_kernels")
            cores = sorted(set(kernels.values())) if isinstance(kernels, dict) else []
            on = f" ({'/'.join(cores)} kernels)" if cores else ""
            print(f"built on {env.get('machine')} {env.get('cpu')}, {env.get('blas')}{on}")
        print_summary(table_set, sys.stdout, log)
    return EXIT_OK
