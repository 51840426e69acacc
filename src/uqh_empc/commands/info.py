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
    (:func:`uqh_empc.tables.read_build_log`; read when omitted).

    A mapped controller (the image of its orbit's representative) has no tables of its own: its
    counts are zero, ``representative`` names the controller whose tables serve it, and its bytes
    are its own normalisation's.
    """
    from uqh_empc.export_c import resolved_bytes
    from uqh_empc.runtime.tables import embedded_bytes
    from uqh_empc.tables import read_build_log

    log = (read_build_log(table_set.path) if log is None else log).get("controllers", {})
    out = []
    for entry in table_set.manifest["controllers"]:
        name = f"{entry['loop']}-{entry['mode']}"
        table = table_set.controller(entry["loop"], entry["mode"])
        stored = entry["representative"] == entry["mode"]
        c = entry["counts"] if stored else {}
        domain = entry.get("domain") if stored else None
        row = {
            "controller": name,
            "representative": f"{entry['loop']}-{entry['representative']}",
            "stabiliser": len(domain["elements"]) if domain else 1,
            "domain_keys": [entry["parameter_names"][k] for k in domain["keys"]] if domain else [],
            "regions": c.get("regions", 0),
            "laws": c.get("laws", []),
            "joint_laws": c.get("joint_laws", 0),
            "tree_nodes": c.get("tree_nodes", 0),
            "depth_max": c.get("depth_max", 0),
            "list_length_max": c.get("list_length_max", 0),
            "worst_case_tests": c.get("worst_case_tests", 0),
            "sampled_tests_mean": c.get("sampled_tests_mean"),
            "worst_case_flops": dict(entry["worst_case_flops"]) if stored else {},
            "file_bytes": entry["bytes"],
            "build_seconds": log.get(name, {}).get("timings", {}).get("total"),
        }
        for rep in ("laws", "active-set"):
            for precision in ("double", "float"):
                key = f"embedded_bytes_{precision}" if rep == "laws" else f"active_set_bytes_{precision}"
                row[key] = embedded_bytes(table, precision, rep)
        row["resolved_rows_bytes"] = resolved_bytes(table) if stored and table.representation == "laws" else 0
        out.append(row)
    return out


def print_summary(table_set, stream: TextIO, log: dict | None = None) -> None:
    """The human table of :func:`rows`, with a total line.

    Columns: the group (``stab k``: a stored table with a stabiliser of ``k`` elements; ``= name``:
    the image of that controller, which has no tables of its own), regions, laws, tree nodes,
    depth, longest list, mean tests of a sampled query, the static worst case of one first move in
    floating-point operations of each representation (laws, AS: active-set), the embedded C data
    in float storage of each, and the build time.
    """
    data = rows(table_set, log)
    header = (f"{'controller':12s} {'group':>12s} {'regions':>8s} {'laws':>14s} {'nodes':>6s} {'depth':>5s} "
              f"{'list':>4s} {'mean':>5s} {'flops laws':>10s} {'flops AS':>10s} {'C float':>9s} {'AS float':>9s} "
              f"{'build s':>7s}")  # fmt: skip
    print(header, file=stream)
    for r in data:
        build = "-" if r["build_seconds"] is None else f"{r['build_seconds']:.1f}"
        mean = "-" if r["sampled_tests_mean"] is None else f"{r['sampled_tests_mean']:.1f}"
        if r["representative"] != r["controller"]:
            group = f"= {r['representative']}"
            print(f"{r['controller']:12s} {group:>12s} {'':>8s} {'':>14s} {'':>6s} {'':>5s} {'':>4s} {'':>5s} {'':>10s} "
                  f"{'':>10s} {r['embedded_bytes_float']:9d} {r['active_set_bytes_float']:9d} {'':>7s}", file=stream)  # fmt: skip
            continue
        group = f"stab {r['stabiliser']}"
        flops = r["worst_case_flops"]
        print(
            f"{r['controller']:12s} {group:>12s} {r['regions']:8d} {'/'.join(map(str, r['laws'])):>14s} "
            f"{r['tree_nodes']:6d} {r['depth_max']:5d} {r['list_length_max']:4d} {mean:>5s} {flops['laws']:10d} "
            f"{flops['active-set']:10d} {r['embedded_bytes_float']:9d} {r['active_set_bytes_float']:9d} {build:>7s}",
            file=stream,
        )
    total_build = sum(r["build_seconds"] or 0.0 for r in data)
    print(
        f"{'total':12s} {'':>12s} {sum(r['regions'] for r in data):8d} {'':>14s} {sum(r['tree_nodes'] for r in data):6d} "
        f"{'':>38s} {sum(r['embedded_bytes_float'] for r in data):9d} {sum(r['active_set_bytes_float'] for r in data):9d} "
        f"{total_build:7.1f}",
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
