"""``uqh-empc build-tables``: the lookup tables of every controller of a configuration."""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path

from uqh_empc.commands._common import (DEFAULT_TABLES, EXIT_FAILED, EXIT_OK, Terminated, UserError, check_writable_parent,
                                       integer_arg, interrupt_exit, quiet_stdout, uninterruptible)
from uqh_empc import limits
from uqh_empc.workers import stop_pool, worker_pool


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="TOML configuration (default: the embedded seed configuration)")
    parser.add_argument("--out", default=DEFAULT_TABLES, metavar="DIR", help=f"output directory (default {DEFAULT_TABLES})")
    parser.add_argument("--jobs", metavar="N", help="parallel controller builds (default: the number of CPUs)")
    parser.add_argument(
        "--executor", default="local", metavar="KIND",
        help="local (a process pool, default) or dask://HOST:PORT (start the Dask workers with "
        "OPENBLAS_CORETYPE=Haswell on x86-64: the pinned BLAS kernels of a byte-exact set)",
    )  # fmt: skip
    parser.add_argument("--force", action="store_true", help="replace an output directory that holds other content")
    parser.add_argument(
        "--complete", action="store_true",
        help="build only the data files missing from the table set in --out (as distributed: its manifest and "
        "some files), each checked byte for byte against the manifest's sha256",
    )  # fmt: skip
    parser.add_argument(
        "--symmetry", choices=("on", "off"), default="on",
        help="on (default): build each orbit of modes under the axis symmetries once, on a fundamental domain; "
        "off: every mode on its whole box",
    )  # fmt: skip
    parser.add_argument(
        "--controller", action="append", metavar="NAME",
        help="build only this controller, e.g. attitude-6 (repeatable), and report it: nothing is written "
        "(a table set holds every controller; --complete fills a set's missing files)",
    )  # fmt: skip
    parser.add_argument(
        "--check-samples", default="10000", metavar="N",
        help="samples of each controller's equivalence check against the online QP (default 10000; 0: none)",
    )  # fmt: skip


def _load_config(path: str | None):
    from uqh_empc.config import ConfigError, config_from_dict, read_config_data, seed_config

    if path is None:
        return seed_config()
    try:
        data = read_config_data(path)  # read and parsed once
        if not data:
            raise UserError(f"--config {path}: the file sets no keys (empty); omit --config to build the seed configuration")
        return config_from_dict(data, source=str(path))
    except ConfigError as exc:
        raise UserError(str(exc)) from None
    except OSError as exc:
        raise UserError(f"{path}: {exc.strerror or exc}") from None


def _executor(kind: str, jobs: int) -> tuple[Executor | None, object | None]:
    """The executor to build in, and an object to close afterwards."""
    if kind == "local":
        if jobs <= 1:
            return None, None
        pool = worker_pool(jobs)
        return pool, pool
    if kind.startswith("dask://"):
        address = kind[len("dask://") :]
        if ":" not in address:
            raise UserError(f"--executor must be dask://HOST:PORT; got {kind!r}")
        try:
            from distributed import Client
        except ImportError:
            raise UserError('--executor dask:// needs the distributed package: python -m pip install "uqh-empc[dask]"') from None
        try:
            client = Client(f"tcp://{address}", timeout=10)
        except (OSError, TimeoutError) as exc:
            raise UserError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        return client.get_executor(), client
    raise UserError(f"--executor must be 'local' or dask://HOST:PORT; got {kind!r}")


class _Progress:
    """Terminal progress (one bar per controller) or one summary line per controller."""

    def __init__(self, names: list[str]) -> None:
        self.tty = sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.bars = {}
        if self.tty:
            from tqdm import tqdm

            width = max(len(n) for n in names)
            for i, name in enumerate(names):
                self.bars[name] = tqdm(total=None, desc=name.ljust(width), position=i, unit=" regions",
                                       file=sys.stderr, leave=True, dynamic_ncols=True)  # fmt: skip

    def update(self, loop: str, mode: int, regions: int, elapsed: float) -> None:
        bar = self.bars.get(f"{loop}-{mode}")
        if bar is not None:
            bar.n = regions
            bar.refresh()

    def done(self, build) -> None:
        name = f"{build.loop}-{build.mode}"
        c = build.counts
        if not build.stored:
            line = f"{name}: the image of {build.loop}-{build.representative} (its tables serve it)"
        else:
            line = (f"{name}: {c['regions']} regions, laws {'/'.join(map(str, c['laws']))}, "
                    f"tree {c['tree_nodes']} nodes depth {c['depth_max']} lists <= {c['list_length_max']}, "
                    f"{build.timings['total']:.1f} s")  # fmt: skip
        bar = self.bars.get(name)
        if bar is not None:
            bar.n = c.get("regions", 0)
            bar.set_postfix_str(f"done in {build.timings['total']:.1f} s" if build.stored else line.split(": ", 1)[1])
            bar.refresh()
        else:
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()


def run(args: argparse.Namespace) -> int:
    from uqh_empc.build import BuildSettings, build_table_set, controllers_of
    from uqh_empc.commands.info import print_summary
    from uqh_empc.runtime.tables import load_tables
    from uqh_empc.tables import OutputDirectoryError, check_output_directory

    config = _load_config(args.config)
    try:
        limits.memory_budget()  # a bad UQH_EMPC_MEMORY_BUDGET is the user's error, before any work
    except ValueError as exc:
        raise UserError(str(exc)) from None
    jobs = integer_arg("--jobs", args.jobs, 1, limits.MAX_JOBS) if args.jobs is not None else (os.cpu_count() or 1)
    check_samples = integer_arg("--check-samples", args.check_samples, 0, limits.MAX_SAMPLES)
    out = Path(args.out)
    if args.controller:
        if args.complete:
            raise UserError("--controller and --complete exclude each other")
        return _build_some(config, args.controller, jobs, args.executor,
                           BuildSettings(check_samples=check_samples, symmetry=args.symmetry == "on"))  # fmt: skip
    if args.complete:
        if args.force:
            raise UserError("--complete and --force exclude each other (--force rebuilds the whole set)")
        return _complete(config, out, jobs, args.executor)
    check_writable_parent("--out", out)  # the set is assembled beside it: fail now, not after the build
    try:
        check_output_directory(out, config.to_dict(), args.force)
    except OutputDirectoryError as exc:
        raise UserError(str(exc)) from None
    settings = BuildSettings(check_samples=check_samples, symmetry=args.symmetry == "on")
    names = [f"{loop}-{mode}" for loop, mode in controllers_of(config)]
    executor, closer = _executor(args.executor, jobs)
    progress = _Progress(names)
    if not progress.tty:  # a sign of life at once: the controllers report only as they finish
        workers = jobs if executor is not None else 1
        print(f"uqh-empc build-tables: building {len(names)} controllers into {out} with {workers} worker(s); "
              "a line per controller as it finishes", file=sys.stderr, flush=True)  # fmt: skip
    kept = f"{out} kept as it was" if out.exists() else f"{out} not created"
    result, status = _guarded(
        lambda: build_table_set(config, out, settings, executor=executor,
                                on_progress=progress.update if executor is None else None, on_done=progress.done),
        closer, progress, interrupted=f"no table set written; {kept}", failed="build failed: ",
        died="a build worker died; no table set was written",
    )  # fmt: skip
    if status is not None:
        return status
    path, builds = result
    with uninterruptible():  # the set is committed: report it (a late Ctrl-C does not make it "interrupted")
        progress.close()
        total = time.perf_counter() - progress.t0
        _say_unpinned(builds)
        print_summary(load_tables(path), sys.stdout)
        print(f"wrote {path} in {total:.1f} s", file=sys.stderr)
    return EXIT_OK


def _stopped(exc: KeyboardInterrupt) -> str:
    return "terminated" if isinstance(exc, Terminated) else "interrupted"


def _guarded(work, closer, progress: _Progress, interrupted: str, failed: str, died: str | None = None):
    """``(work(), None)``, or ``(None, exit status)`` after an interrupt (the executor stopped at once,
    one line: ``interrupted``), a :class:`BuildError` (``failed`` and the error) or a dead worker
    (``died``); the executor is shut down in every case."""
    from concurrent.futures.process import BrokenProcessPool

    from uqh_empc.build import BuildError

    try:
        with quiet_stdout():
            return work(), None
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM before anything was committed
        progress.close()
        closer = _stop(closer)
        print(f"uqh-empc build-tables: {_stopped(exc)}: {interrupted}", file=sys.stderr)
        return None, interrupt_exit(exc)
    except BuildError as exc:
        progress.close()
        print(f"uqh-empc build-tables: {failed}{exc}", file=sys.stderr)
        return None, EXIT_FAILED
    except BrokenProcessPool:
        progress.close()
        if died is None:
            raise
        print(f"uqh-empc build-tables: {died}", file=sys.stderr)
        return None, EXIT_FAILED
    finally:
        if closer is not None:
            closer.shutdown() if hasattr(closer, "shutdown") else closer.close()


def _stop(closer):
    """Stop an executor at once after an interrupt (a local pool: its workers terminated); None."""
    if closer is None:
        return None
    if isinstance(closer, ProcessPoolExecutor):
        stop_pool(closer)
    else:  # a Dask client: leave its cluster running, close our connection
        closer.close()
    return None


def _say_unpinned(builds) -> None:
    """A warning line per distinct build environment that missed the pinned BLAS kernels."""
    from uqh_empc.environment import unpinned_note

    for note in dict.fromkeys(unpinned_note(b.environment) for b in builds):
        if note:
            print(f"uqh-empc build-tables: warning: {note}", file=sys.stderr)


def _build_some(config, names: list[str], jobs: int, executor_kind: str, settings) -> int:
    """``--controller``: build the named controllers (their representatives where they are images)
    and print each one's summary line; nothing is written."""
    from uqh_empc.build import build_controllers, controllers_of

    known = {f"{loop}-{mode}": (loop, mode) for loop, mode in controllers_of(config)}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise UserError(f"--controller: no controller {unknown[0]!r} in this configuration (it has {', '.join(known)})")
    which = list(dict.fromkeys(known[n] for n in names))
    executor, closer = _executor(executor_kind, min(jobs, len(which)))
    progress = _Progress([f"{loop}-{mode}" for loop, mode in which])
    builds, status = _guarded(lambda: build_controllers(config, which, settings, executor=executor), closer, progress,
                              interrupted="nothing written", failed="build failed: ")  # fmt: skip
    if status is not None:
        return status
    for build in builds:
        progress.done(build)
    progress.close()
    print(f"built {len(builds)} controller(s) in {time.perf_counter() - progress.t0:.1f} s; nothing written "
          "(a table set holds every controller)", file=sys.stderr)  # fmt: skip
    return EXIT_OK


def _complete(config, out: Path, jobs: int, executor_kind: str) -> int:
    """``--complete``: build the missing data files of the set in ``out``."""
    from uqh_empc.build import complete_table_set, missing_controllers
    from uqh_empc.commands.info import print_summary
    from uqh_empc.runtime.tables import TableError, load_tables

    try:
        todo = missing_controllers(out)
    except TableError as exc:
        raise UserError(f"--complete needs an existing table set: {exc}") from None
    t0 = time.perf_counter()
    if todo:
        executor, closer = _executor(executor_kind, min(jobs, len(todo)))
        progress = _Progress([f"{loop}-{mode}" for loop, mode in todo])
        _, status = _guarded(lambda: complete_table_set(config, out, executor=executor, on_done=progress.done), closer,
                             progress, interrupted="the files written before it are kept (each whole)", failed="")  # fmt: skip
        if status is not None:
            return status
        progress.close()
    try:
        tables = load_tables(out)
    except TableError as exc:
        print(f"uqh-empc build-tables: the completed set does not load: {exc}", file=sys.stderr)
        return EXIT_FAILED
    print_summary(tables, sys.stdout)
    print(f"completed {out}: built {len(todo)} of {len(tables.controllers)} files in {time.perf_counter() - t0:.1f} s",
          file=sys.stderr)  # fmt: skip
    return EXIT_OK
