"""The ``uqh-empc`` command line.

Only this module configures logging or touches the process environment.
User errors exit with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


class UserError(Exception):
    """An error caused by the user's input: reported as one line, exit status 2."""


def _not_implemented(name: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        raise UserError(f"'{name}' is not implemented yet")

    return run


COMMANDS: dict[str, tuple[str, Callable[[argparse.Namespace], int]]] = {
    "build-tables": ("build the lookup tables of every controller of a configuration", _not_implemented("build-tables")),
    "verify": ("check a table set against the online MPC (equivalence and coverage)", _not_implemented("verify")),
    "simulate": ("run a closed-loop scenario of the paper (S0-S5)", _not_implemented("simulate")),
    "export-c": ("write a table set as C99 data files for the embedded runtime", _not_implemented("export-c")),
    "info": ("print regions, laws, bytes and build time of a table set", _not_implemented("info")),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="uqh-empc",
        description="Explicit switching MPC for the UPATcopter quadrotor.",
    )
    from uqh_empc import __version__

    parser.add_argument("--version", action="version", version=f"uqh-empc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (help_text, _) in COMMANDS.items():
        sub.add_parser(name, help=help_text, description=help_text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    _, run = COMMANDS[args.command]
    try:
        return run(args)
    except UserError as exc:
        print(f"uqh-empc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"uqh-empc {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
