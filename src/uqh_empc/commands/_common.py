"""Shared pieces of the command implementations: exit codes, user errors, output helpers."""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator
from pathlib import Path

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
"""128 + SIGINT: stopped by Ctrl-C."""
EXIT_TERMINATED = 143
"""128 + SIGTERM: stopped by a termination request."""

DEFAULT_TABLES = "tables/seed"
"""Default table-set directory (ARCHITECTURE.md section 4)."""


class UserError(Exception):
    """An error caused by the user's input: reported as one line, exit status 2."""


class Terminated(KeyboardInterrupt):
    """``SIGTERM`` raised as an interrupt (:func:`terminate_as_interrupt`): the same clean stop as Ctrl-C."""


def interrupt_exit(exc: KeyboardInterrupt) -> int:
    """The exit status of an interrupt: 143 for ``SIGTERM``, else 130."""
    return EXIT_TERMINATED if isinstance(exc, Terminated) else EXIT_INTERRUPTED


def _raise_terminated(signum, frame) -> None:
    raise Terminated()


@contextlib.contextmanager
def terminate_as_interrupt() -> Iterator[None]:
    """``SIGTERM`` raises :class:`Terminated` in the main thread while inside (then the old handler)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def uninterruptible() -> Iterator[None]:
    """``SIGINT`` and ``SIGTERM`` ignored while inside (the work is committed: report it whole)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in saved.items():
            signal.signal(sig, handler)


def integer_arg(flag: str, text: str, minimum: int, maximum: int | None = None) -> int:
    """The integer value of command-line flag ``flag`` (in ``minimum..maximum``), else a :class:`UserError`."""
    try:
        value = int(text)
    except (TypeError, ValueError):
        raise UserError(f"{flag} must be an integer >= {minimum}; got {text!r}") from None
    if value < minimum:
        raise UserError(f"{flag} must be an integer >= {minimum}; got {text!r}")
    if maximum is not None and value > maximum:
        raise UserError(f"{flag} must be at most {maximum} (uqh_empc.limits); got {text!r}")
    return value


def check_writable_parent(flag: str, path: str | os.PathLike) -> None:
    """Refuse (:class:`UserError`) an output ``path`` whose directory cannot be created or written.

    The nearest existing ancestor of ``path`` must be a writable directory, so that a long
    computation is not run only to fail when its result is written.
    """
    ancestor = Path(path).absolute().parent
    try:
        while not ancestor.exists() and ancestor != ancestor.parent:
            ancestor = ancestor.parent
        is_dir = ancestor.is_dir()
    except OSError as exc:  # e.g. a directory on the way that may not be searched
        raise UserError(f"{flag} {path}: cannot write ({exc.strerror or exc})") from None
    if not is_dir:
        raise UserError(f"{flag} {path}: cannot write ({ancestor} is not a directory)")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise UserError(f"{flag} {path}: cannot write ({ancestor} is not writable)")


def check_output_file(flag: str, path: str | os.PathLike) -> None:
    """Refuse (:class:`UserError`) an output file ``path`` that is a directory or cannot be created."""
    check_writable_parent(flag, path)
    if Path(path).is_dir():
        raise UserError(f"{flag} {path}: is a directory, not a file")


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line (exit status 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def flush_c_stdio() -> None:
    """``fflush(NULL)``: push out what C code buffered in its ``stdout`` (no-op where libc is not reachable)."""
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError, TypeError):
        pass


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence stdout around the solves: OSQP prints "Polishing not needed" even with verbose off.

    OSQP writes through Python's ``sys.stdout`` (``PySys_WriteStdout``), which is redirected to
    /dev/null; the file descriptor 1 is redirected too, for anything C code prints with ``printf``.
    """
    sys.stdout.flush()
    flush_c_stdio()
    with open(os.devnull, "w", encoding="utf-8") as sink, contextlib.redirect_stdout(sink):
        try:
            saved = os.dup(1)
        except OSError:  # no real fd 1 (e.g. an embedded interpreter)
            yield
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, 1)
            yield
        finally:
            flush_c_stdio()  # what C code buffered goes to /dev/null, not to the restored stdout
            os.dup2(saved, 1)
            os.close(saved)
            os.close(devnull)


