"""x86-64 instructions of DAQP's C solve of the condensed QPs, per sample (callgrind).

DAQP's C sources (the sdist of :data:`DAQP_VERSION`, fetched with pip into a cache directory)
and ``benchmarks/daqp_c/harness.c`` are compiled with :data:`CFLAGS`. The harness sets DAQP up
once and then, per sample, forms ``f + F theta`` and ``w + S theta``, updates DAQP's LDP (``v``
and ``d``) and solves, either from the previous sample's working set (warm start) or from an
empty one (cold start). Each sample's work lies between the client requests
``CALLGRIND_ZERO_STATS`` and ``CALLGRIND_DUMP_STATS``; under ``valgrind --tool=callgrind
--combine-dumps=yes`` every dump is one part of the profile, whose ``totals:`` line is that
sample's instruction count (Ir: guest x86-64 instructions executed). The profile is streamed
through a FIFO and only the ``totals:`` lines are kept, so nothing is written to disk. The
bracket's own cost (the same for every sample: the harness calls one function between the two
requests) is measured by empty brackets run first and subtracted. The harness also runs
natively; its outputs (first move, exit flag, iterations) must equal the run under valgrind bit
for bit, which shows that the counted run took the native run's path.

Usage::

    python benchmarks/daqp_instructions.py --loop attitude --mode 1 --samples 2000 --seed 0
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import selectors
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

DAQP_VERSION = "0.11.0"
"""The DAQP release whose C sources are built (the version of the ``daqp`` Python package)."""
CC = "gcc"
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off")
"""Flags of every build of DAQP and the harness (those of ``benchmarks/runtime.py``; no fast math)."""
HARNESS = Path(__file__).resolve().parent / "daqp_c" / "harness.c"
CALIBRATION = 4
"""Empty brackets before the samples; their (equal) count is the bracket's overhead."""
CALLGRIND = ("--tool=callgrind", "--combine-dumps=yes", "--dump-instr=no", "--dump-line=no",
             "--compress-strings=yes", "--compress-pos=yes")  # fmt: skip
PRIMAL_TOL, DUAL_TOL = 1e-12, 1e-14
"""DAQP's ``primal_tol`` and ``dual_tol`` (set in the harness; the defaults are too loose)."""
_TOTALS = re.compile(rb"^totals: (\d+)$", re.MULTILINE)


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/uqh-empc/daqp-src`` (``~/.cache`` without ``XDG_CACHE_HOME``)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "uqh-empc" / "daqp-src"


def _require(program: str, purpose: str) -> str:
    path = shutil.which(program)
    if path is None:
        raise RuntimeError(f"{program!r} not found on PATH; it is needed {purpose}")
    return path


def fetch_daqp_sources(cache_dir: Path | None = None) -> Path:
    """DAQP's C sources (the ``csrc`` directory of its sdist), downloaded once with pip.

    Parameters
    ----------
    cache_dir : Path, optional
        Where the sdist is downloaded and unpacked (default :func:`default_cache_dir`).

    Returns
    -------
    Path
        The directory holding ``include/`` and ``src/``.
    """
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    csrc = cache_dir / f"daqp-{DAQP_VERSION}" / "csrc"
    if (csrc / "include" / "api.h").is_file():
        return csrc
    cache_dir.mkdir(parents=True, exist_ok=True)
    sdist = cache_dir / f"daqp-{DAQP_VERSION}.tar.gz"
    if not sdist.is_file():
        cmd = [sys.executable, "-m", "pip", "download", f"daqp=={DAQP_VERSION}", "--no-binary", "daqp",
               "--no-deps", "--quiet", "-d", str(cache_dir)]  # fmt: skip
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0 or not sdist.is_file():
            raise RuntimeError(f"could not download DAQP's sdist ({' '.join(cmd)}):\n{done.stderr}")
    with tempfile.TemporaryDirectory(dir=cache_dir) as tmp:
        with tarfile.open(sdist) as tar:
            if hasattr(tarfile, "data_filter"):  # Python >= 3.11.4
                tar.extractall(tmp, filter="data")
            else:
                tar.extractall(tmp)
        if not (Path(tmp) / f"daqp-{DAQP_VERSION}" / "csrc" / "include" / "api.h").is_file():
            raise RuntimeError(f"{sdist} holds no csrc/include/api.h")
        shutil.rmtree(csrc.parent, ignore_errors=True)
        os.replace(Path(tmp) / f"daqp-{DAQP_VERSION}", csrc.parent)
    return csrc


def build_harness(cache_dir: Path | None = None) -> tuple[Path, str]:
    """Compile DAQP and the harness into one executable, cached by a hash of what goes in.

    Parameters
    ----------
    cache_dir : Path, optional
        As in :func:`fetch_daqp_sources`; the build is ``cache_dir/build-<hash>/harness``.

    Returns
    -------
    tuple of (Path, str)
        The executable and the compiler command (with the compiler's version).
    """
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    csrc = fetch_daqp_sources(cache_dir)
    cc = _require(CC, "to compile DAQP and the harness")
    version = subprocess.run([cc, "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    sources = [HARNESS, *sorted((csrc / "src").glob("*.c"))]
    key = hashlib.sha256("\0".join([version, *CFLAGS, DAQP_VERSION]).encode())
    for path in [*sources, HARNESS.parent.parent / "callgrind_bracket.h"]:
        key.update(path.read_bytes())
    exe = cache_dir / f"build-{key.hexdigest()[:16]}" / "harness"
    cmd = [cc, *CFLAGS, "-DHARNESS_REQUIRE_CALLGRIND", "-I", str(csrc / "include"), *map(str, sources), "-lm", "-o"]
    if not exe.is_file():
        exe.parent.mkdir(parents=True, exist_ok=True)
        tmp = exe.with_name(f"harness.{os.getpid()}.tmp")
        done = subprocess.run([*cmd, str(tmp)], capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"compiling the DAQP harness failed ({' '.join(cmd)} ...):\n{done.stderr}")
        os.replace(tmp, exe)
    return exe, f"{' '.join([CC, *CFLAGS])} ({version})"


def write_problem(path: Path, qp, n_u: int) -> None:
    """Write the harness's problem file (format in ``harness.c``) for ``qp`` (an ``mpt.MPQP``)."""
    n, m, n_theta = qp.H.shape[0], qp.G.shape[0], qp.F.shape[1]
    with open(path, "wb") as fh:
        fh.write(b"UQHDAQP1" + np.array([n, m, n_theta, n_u], dtype=np.int32).tobytes())
        for a in (qp.H, qp.f, qp.F, qp.G, qp.w, qp.S):
            fh.write(np.ascontiguousarray(a, dtype=np.float64).tobytes())


def _run(cmd: list[str]) -> None:
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")


def _callgrind_totals(cmd: list[str], fifo: Path, log: Path) -> list[int]:
    """Run ``cmd`` under callgrind with the profile written into ``fifo``; return every part's total.

    Callgrind opens the output file for each dump (append) and closes it after; holding the FIFO
    open for writing too keeps it from signalling the end of the stream between dumps.
    """
    valgrind = _require("valgrind", "to count instructions (valgrind with its callgrind tool)")
    os.mkfifo(fifo)
    fd = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)
    totals, tail = [], b""
    try:
        args = [valgrind, *CALLGRIND, f"--callgrind-out-file={fifo}", f"--log-file={log}", *cmd]
        proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
        with selectors.DefaultSelector() as sel:
            sel.register(fd, selectors.EVENT_READ)
            while True:
                exited = proc.poll() is not None  # before the select: then an empty one means drained
                if sel.select(timeout=0.05):
                    buf = tail + os.read(fd, 1 << 20)
                    cut = buf.rfind(b"\n") + 1
                    totals.extend(int(t) for t in _TOTALS.findall(buf, 0, cut))
                    tail = buf[cut:]
                elif exited:
                    break
    finally:
        os.close(fd)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({proc.returncode}):\n{log.read_text() if log.exists() else ''}")
    return totals


def daqp_counts(loop: str, mode: int, theta: np.ndarray, warm: bool = True, cache_dir: Path | None = None,
                count: bool = True) -> dict:  # fmt: skip
    """DAQP's C solve of the condensed QP of ``(loop, mode)`` at each parameter of ``theta``.

    Parameters
    ----------
    loop : str
        ``"attitude"`` or ``"altitude"``.
    mode : int
        The mode of ``loop`` (``uqh_empc.mpc.condense`` of ``seed_config()``).
    theta : numpy.ndarray
        Parameters, shape ``(N, n_theta)``, solved in this order.
    warm : bool
        Start each solve from the previous sample's working set (else from an empty one).
    cache_dir : Path, optional
        Where DAQP's sources and the build are kept (default :func:`default_cache_dir`).
    count : bool
        Also run under callgrind (else ``instructions`` is None).

    Returns
    -------
    dict
        ``du0`` (N, n_u): the first move (NaN where DAQP failed); ``exitflag``, ``iterations``
        (N,) int; ``instructions`` (N,) int: Ir of each sample's work, the bracket overhead
        subtracted; ``bracket_overhead``: that overhead; ``compiler``: the compiler command;
        ``native_seconds``, ``callgrind_seconds``: wall times of the two runs.
    """
    from uqh_empc import seed_config
    from uqh_empc.mpc import condense

    qp, layout = condense(seed_config(), loop, mode)
    n_u = layout.n_u
    theta = np.ascontiguousarray(theta, dtype=np.float64)
    if theta.ndim != 2 or theta.shape[1] != qp.F.shape[1]:
        raise ValueError(f"theta must have shape (N, {qp.F.shape[1]}); got {theta.shape}")
    exe, compiler = build_harness(cache_dir)
    with tempfile.TemporaryDirectory(prefix="daqp-counts-") as tmp:
        tmp = Path(tmp)
        write_problem(tmp / "problem.bin", qp, n_u)
        with open(tmp / "samples.bin", "wb") as fh:
            fh.write(np.array(theta.shape, dtype=np.int32).tobytes() + theta.tobytes())
        cmd = [str(exe), str(tmp / "problem.bin"), str(tmp / "samples.bin")]
        flags = [] if warm else ["--cold"]
        t0 = time.perf_counter()
        _run([*cmd, str(tmp / "native.bin"), *flags])
        native_seconds = time.perf_counter() - t0
        out = np.fromfile(tmp / "native.bin").reshape(len(theta), n_u + 2)
        instructions = overhead = callgrind_seconds = None
        if count:
            t0 = time.perf_counter()
            totals = _callgrind_totals([*cmd, str(tmp / "callgrind.bin"), *flags, "--calibrate", str(CALIBRATION)],
                                       tmp / "profile.fifo", tmp / "valgrind.log")  # fmt: skip
            callgrind_seconds = time.perf_counter() - t0
            if len(totals) != CALIBRATION + len(theta) + 1:  # + the part written at exit
                raise RuntimeError(f"expected {CALIBRATION + len(theta) + 1} callgrind parts, got {len(totals)}")
            calibration = totals[:CALIBRATION]
            if len(set(calibration)) != 1:
                raise RuntimeError(f"the empty brackets cost different counts {calibration}: the overhead is not constant")
            overhead = calibration[0]
            instructions = np.array(totals[CALIBRATION:-1], dtype=np.int64) - overhead
            if np.fromfile(tmp / "callgrind.bin").tobytes() != out.tobytes():
                raise RuntimeError("the run under valgrind gave other results than the native run")
    return {
        "du0": out[:, :n_u],
        "exitflag": out[:, n_u].astype(int),
        "iterations": out[:, n_u + 1].astype(int),
        "instructions": instructions,
        "bracket_overhead": overhead,
        "compiler": compiler,
        "native_seconds": native_seconds,
        "callgrind_seconds": callgrind_seconds,
    }


def reference_first_moves(loop: str, mode: int, theta: np.ndarray, method: str = "daqp") -> np.ndarray:
    """First moves at ``theta`` from Python: DAQP solved from scratch per sample (``daqp.solve``,
    the same tolerances) or ``uqh_empc.online.OnlineMPC`` (OSQP, eps 1e-9, refined and verified).

    Parameters
    ----------
    loop, mode, theta
        As in :func:`daqp_counts`.
    method : str
        ``"daqp"`` or ``"online"``.

    Returns
    -------
    numpy.ndarray
        (N, n_u); NaN where the solver failed.
    """
    from uqh_empc import seed_config
    from uqh_empc.mpc import condense

    qp, layout = condense(seed_config(), loop, mode)
    du0 = np.full((len(theta), layout.n_u), np.nan)
    if method == "online":
        from uqh_empc.online import OnlineMPC

        mpc = OnlineMPC(seed_config(), loop, mode)
        for k, th in enumerate(theta):
            du0[k] = mpc.first_move(th)
        return du0
    if method != "daqp":
        raise ValueError(f"method must be 'daqp' or 'online'; got {method!r}")
    import daqp

    H, G = np.array(qp.H, order="C"), np.array(qp.G, order="C")
    blower, sense = np.full(G.shape[0], -1e30), np.zeros(G.shape[0], dtype=np.intc)
    for k, th in enumerate(theta):
        x, _, flag, _ = daqp.solve(H, qp.f + qp.F @ th, G, qp.w + qp.S @ th, blower, sense,
                                   primal_tol=PRIMAL_TOL, dual_tol=DUAL_TOL)  # fmt: skip
        if flag > 0:
            du0[k] = np.asarray(x)[: layout.n_u]
    return du0


def main(argv: list[str] | None = None) -> None:
    """Print median and maximum instructions and iterations, warm and cold, and the first-move error."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--loop", choices=("attitude", "altitude"), required=True)
    ap.add_argument("--mode", type=int, required=True)
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", choices=("warm", "cold", "both"), default="both")
    ap.add_argument("--reference", choices=("daqp", "online"), default="daqp")
    ap.add_argument("--cache-dir", type=Path, default=None)
    args = ap.parse_args(argv)

    from uqh_empc import seed_config
    from uqh_empc.mpc import condense

    qp, _ = condense(seed_config(), args.loop, args.mode)
    theta = np.random.default_rng(args.seed).uniform(qp.theta_lo, qp.theta_hi, (args.samples, qp.F.shape[1]))
    t0 = time.perf_counter()
    ref = reference_first_moves(args.loop, args.mode, theta, args.reference)
    print(f"{args.loop}-{args.mode}: {args.samples} samples (seed {args.seed}); reference {args.reference} "
          f"({time.perf_counter() - t0:.1f} s, {np.isnan(ref[:, 0]).sum()} failed)")  # fmt: skip
    for warm in {"warm": [True], "cold": [False], "both": [True, False]}[args.start]:
        r = daqp_counts(args.loop, args.mode, theta, warm=warm, cache_dir=args.cache_dir)
        ins, it = r["instructions"], r["iterations"]
        flags, counts = np.unique(r["exitflag"], return_counts=True)
        print(f"  {'warm' if warm else 'cold'}: instructions median {np.median(ins):.0f} max {ins.max()} "
              f"(mean {ins.mean():.0f}); iterations median {np.median(it):.0f} max {it.max()}; "
              f"exit flags {dict(zip(flags.tolist(), counts.tolist()))}; "
              f"max |du0 - reference| {np.nanmax(np.abs(r['du0'] - ref)):.3g}")  # fmt: skip
        print(f"        wall {r['native_seconds']:.2f} s native, {r['callgrind_seconds']:.1f} s callgrind "
              f"({1e5 * r['callgrind_seconds'] / args.samples:.0f} s per 1e5 samples); "
              f"bracket overhead {r['bracket_overhead']} subtracted; {r['compiler']}")  # fmt: skip


if __name__ == "__main__":
    main()
