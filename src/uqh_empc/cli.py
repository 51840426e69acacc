"""The ``uqh-empc`` command line: the subcommand table and the dispatcher.

Only this module configures logging or touches the process environment. Each subcommand lives
in :mod:`uqh_empc.commands` (``configure(parser)``, ``run(args) -> exit status``) and is imported
only when it runs. User errors exit with status 2 and one line on stderr, never a traceback.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from importlib import import_module

from uqh_empc.commands._common import (EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED, EXIT_USAGE, Parser,
                                      Terminated, UserError, interrupt_exit, terminate_as_interrupt)

__all__ = ["COMMANDS", "EXIT_FAILED", "EXIT_OK", "EXIT_USAGE", "build_parser", "main"]

COMMANDS: dict[str, tuple[str, str]] = {
    "build-tables": ("build the lookup tables of every controller of a configuration", "build_tables"),
    "verify": ("check a table set against the online MPC (equivalence and coverage)", "verify"),
    "simulate": ("run a closed-loop scenario of the paper (S0-S5)", "simulate"),
    "export-c": ("write a table set as C99 data files for the embedded runtime", "export_c"),
    "info": ("print regions, laws, bytes and build time of a table set", "info"),
}
"""name -> (help, module in uqh_empc.commands)."""


def _module(name: str):
    try:
        return import_module(f"uqh_empc.commands.{COMMANDS[name][1]}")
    except ModuleNotFoundError as exc:
        if exc.name == f"uqh_empc.commands.{COMMANDS[name][1]}":
            return None  # not implemented yet
        raise


def build_parser() -> Parser:
    from uqh_empc import __version__

    parser = Parser(prog="uqh-empc", description="Explicit switching MPC for the UPATcopter quadrotor.")
    parser.add_argument("--version", action="version", version=f"uqh-empc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name, (help_text, _) in COMMANDS.items():
        command = sub.add_parser(name, help=help_text, description=help_text)
        module = _module(name)
        if module is not None:
            module.configure(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    try:
        module = _module(args.command)
        if module is None:
            raise UserError(f"'{args.command}' is not implemented yet")
        with terminate_as_interrupt():
            return module.run(args)
    except UserError as exc:
        print(f"uqh-empc {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # the reader of stdout left (`uqh-empc info | head`): stop quietly, as Unix tools do
        _silence_stdout()
        return EXIT_FAILED
    except OSError as exc:  # a full disk, a vanished directory, a permission: the file and the reason
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"uqh-empc {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        print(f"uqh-empc {args.command}: {'terminated' if isinstance(exc, Terminated) else 'interrupted'}", file=sys.stderr)
        return interrupt_exit(exc)


def _silence_stdout() -> None:
    """Point stdout at the null device, so that the interpreter's final flush cannot fail again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no real file descriptor (a test's captured stream)
        pass


def entry() -> None:
    """The console script: :func:`main`, then exit. After an interrupt (exit 130 or 143, its line
    printed, every file committed or untouched) the process leaves at once, without waiting for
    worker threads still inside a task (a thread pool's shutdown would wait for them)."""
    code = main()
    if code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    entry()
