"""``uqh-empc export-c``: write a table set as C99 data files for the embeddable runtime."""

from __future__ import annotations

import argparse
from pathlib import Path

from uqh_empc.commands._common import DEFAULT_TABLES, EXIT_OK, UserError


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tables", default=DEFAULT_TABLES, metavar="DIR", help=f"table set (default {DEFAULT_TABLES})")
    parser.add_argument("--out", required=True, metavar="DIR", help="directory of the generated .c/.h files")
    parser.add_argument(
        "--precision",
        default="double",
        choices=("double", "float"),
        help="storage precision of the arrays (default double; float needs -DUQH_EMPC_STORAGE_FLOAT)",
    )
    parser.add_argument(
        "--layout",
        default="fast",
        choices=("fast", "compact"),
        help="fast (default): every list entry's tested rows resolved, 6-18 %% faster first moves on the seed set "
        "for about twice the data of the coupled attitude modes; compact: without them (same results)",
    )
    parser.add_argument(
        "--representation", default="laws", choices=("laws", "active-set"),
        help="laws (default): regions' half-spaces and affine laws; active-set: each region's active set, "
        "one KKT solve per candidate (about a tenth of the data)",
    )  # fmt: skip
    parser.add_argument(
        "--with-runtime", action="store_true",
        help="also copy the runtime sources (uqh_empc.h/.c, uqh_empc_tick.h/.c) into --out: a self-contained directory",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from uqh_empc.export_c import ExportError, export_c
    from uqh_empc.runtime.tables import TableError, load_tables

    try:
        table_set = load_tables(args.tables, args.representation)
    except TableError as exc:
        raise UserError(str(exc)) from None
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a directory")
    try:
        report = export_c(table_set, out, args.precision, layout=args.layout)
    except ExportError as exc:
        raise UserError(f"{args.tables}: {exc}") from None
    except OSError as exc:
        raise UserError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
    print(f"table set {args.tables} (sha256 {table_set.sha256[:16]}...) -> {out} ({args.representation}, "
          f"{report.precision} storage, {report.layout} layout)")  # fmt: skip
    print(f"{'controller':12s} {'n_theta':>7s} {'n_u':>3s} {'regions':>7s} {'nodes':>7s} {'tests':>5s} "
          f"{'bytes double':>12s} {'bytes float':>11s}")  # fmt: skip
    for c in report.controllers:
        print(
            f"{c.loop + '-' + str(c.mode):12s} {c.n_theta:7d} {c.n_u:3d} {c.n_regions:7d} {c.n_nodes:7d} "
            f"{c.worst_case_tests:5d} {c.bytes_double:12d} {c.bytes_float:11d}"
        )
    print(f"{'total':12s} {'':7s} {'':3s} {'':7s} {'':7s} {'':5s} {report.bytes_double:12d} {report.bytes_float:11d}")
    if args.with_runtime:
        _copy_runtime(out)
    print(f"wrote {len(report.files)} files; table data {report.bytes_double} bytes in double storage, "
          f"{report.bytes_float} bytes in float storage")  # fmt: skip
    return EXIT_OK


def _copy_runtime(out: Path) -> None:
    """Copy the C runtime (the package's copy, else the repository's ``runtime/``) into ``out``."""
    import shutil

    from uqh_empc.runtime.native import RUNTIME_FILES, source_dir

    src = source_dir()
    if src is None:
        raise UserError("--with-runtime: the C runtime sources are not installed with this package")
    for name in RUNTIME_FILES:
        shutil.copyfile(src / name, out / name)
    print(f"copied the C runtime ({src}) into {out}")
