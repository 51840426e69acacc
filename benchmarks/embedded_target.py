"""The explicit first move and DAQP on emulated flight-controller processors, side by side.

A closed-loop run of a scenario (S4, S5: ``uqh_empc.sim.simulate`` with the explicit controller
on the active-set tables) is recorded as a replay: per tick the attitude and altitude modes and
the parameters the controller evaluated (clipped to the mode's box as ``Controller._first_move``
clips them). The bare-metal firmware of ``benchmarks/embedded/`` replays it on QEMU's MPS2
boards, one image per core and backend:

* ``m7``: Cortex-M7 with the double-precision FPU (``mps2-an500``; ``-mcpu=cortex-m7
  -mfpu=fpv5-d16 -mfloat-abi=hard``), the explicit tables exported and computed in double;
* ``m4``: Cortex-M4F with the single-precision FPU (``mps2-an386``; ``-mcpu=cortex-m4
  -mfpu=fpv4-sp-d16 -mfloat-abi=hard``), the float build (``-DUQH_EMPC_STORAGE_FLOAT
  -DUQH_EMPC_USE_FLOAT``, ``export-c --precision float``; the active-set KKT part stays double,
  which this core runs in software);

and the backends ``explicit`` (``uqh_empc_evaluate`` of the exported active-set tables per loop
and tick), ``daqp`` (DAQP's C solve of the same condensed QP, warm-started per loop and mode, with
the sources and tolerances of ``benchmarks/daqp_instructions.py``; double on both cores) and
``null`` (the scaffold alone: its flash and RAM are subtracted). Everything is compiled with
``daqp_instructions.CFLAGS`` (``-std=c99 -O2 -ffp-contract=off``) for the target and, from the same
sources, for the host (gcc, ``-DPLAT_HOST``): the results (every first move's IEEE bits, status,
law index / exit flag and iterations) of host and target must be the same bytes. The host results
are also compared with the existing host harnesses (``explicit_instructions.explicit_counts``,
``daqp_instructions.daqp_counts``, natively) and the law indices with the Python closed loop's.

**Counting.** QEMU 7.2 as packaged by Debian ships no TCG plugins (no libinsn), and QEMU models no
cycle counter (DWT). With ``-icount shift=S`` the virtual clock advances exactly 2^S ns per guest
instruction, and the boards' CMSDK APB timer 0 counts that clock at 25 MHz (40 ns per tick). At
``shift=0`` one tick would be 40 instructions; the default ``shift=10`` (the largest QEMU accepts)
makes one instruction 25.6 ticks, so ``ticks * 40 / 2^S`` is the count of instructions to within a
tick: rounded, exact (checked on every count: within 0.25 of a whole number; shifts 8, 9 and 10 give
the same counts). Each job runs between two reads of the timer (one
function, ``bracketed`` in ``replay.c``); the empty brackets run first (``CALIBRATION``) give the
bracket's own count, which is subtracted. These are instructions, not cycles (QEMU has no timing
model of the cores' pipelines or memories).

**Memory.** ``arm-none-eabi-size -A``: flash = .vectors + .text + .rodata + .ARM.exidx + .data
(its initial values), RAM = .data + .bss; the heap (DAQP's workspaces, set up once per loop and
mode) and the stack's high-water mark (painted at reset and before each job, scanned after) are
measured at run time; "per call" is the stack one bracketed job used below the replay loop.

Usage::

    python benchmarks/embedded_target.py --scenario S4 S5 [--ticks N] [--json FILE] [--targets m7 m4]
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from daqp_instructions import (  # noqa: E402
    CALIBRATION,
    CC,
    CFLAGS,
    DAQP_VERSION,
    DUAL_TOL,
    PRIMAL_TOL,
    _require,
    _run,
    daqp_counts,
    fetch_daqp_sources,
)
from explicit_instructions import PRECISION_FLAGS, explicit_counts  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIRMWARE = Path(__file__).resolve().parent / "embedded"
CROSS_CC = "arm-none-eabi-gcc"
CROSS_SIZE = "arm-none-eabi-size"
QEMU = "qemu-system-arm"
REPRESENTATION = "active-set"
WARNINGS = ("-Wall", "-Wextra")
TARGET_FLAGS = ("-ffunction-sections", "-fdata-sections")
"""Only where the code goes (each function its own section, for --gc-sections): no effect on the arithmetic."""
LINK_FLAGS = ("-nostartfiles", "--specs=nano.specs", "-Wl,--gc-sections")
TIMER_NS = 40
"""Period of the boards' APB timer clock (25 MHz PCLK in QEMU's mps2.c), ns."""
SHIFT = 10
"""Default ``-icount shift``: 2^10 ns of virtual time per instruction, 25.6 timer ticks."""
TIMEOUT = 1200.0
"""Seconds one QEMU run may take."""
BACKENDS = ("null", "explicit", "daqp")
LOOPS = ("attitude", "altitude")
REPLAY_MAGIC = b"UQHRPL01"
REPLAY_KIND_FIRST_MOVE = 1
N_THETA = {"attitude": 12, "altitude": 5}


@dataclass(frozen=True)
class Target:
    """One emulated core: QEMU board, compiler flags and the explicit tables' precision."""

    name: str
    core: str
    board: str
    cpu_flags: tuple[str, ...]
    precision: str  # a key of explicit_instructions.PRECISION_FLAGS: "double" or "float"


TARGETS = {
    "m7": Target("m7", "Cortex-M7 (FPv5-D16, double-precision FPU)", "mps2-an500",
                 ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb"), "double"),
    "m4": Target("m4", "Cortex-M4F (FPv4-SP-D16, single-precision FPU)", "mps2-an386",
                 ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"), "float"),
}  # fmt: skip
"""The cores (``--targets``)."""


def default_cache_dir() -> Path:
    """``$XDG_CACHE_HOME/uqh-empc/embedded`` (``~/.cache`` without ``XDG_CACHE_HOME``)."""
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "uqh-empc" / "embedded"


def toolchain_missing() -> list[str]:
    """The programs of the cross build and the emulation that are not on PATH."""
    return [p for p in (CROSS_CC, CROSS_SIZE, QEMU) if shutil.which(p) is None]


def _version(program: str) -> str:
    out = subprocess.run([program, "--version"], capture_output=True, text=True).stdout
    return out.splitlines()[0].strip() if out else "?"


# ------------------------------------------------------------------------------------------------
# the replay


@dataclass(frozen=True)
class Replay:
    """Recorded ticks of one closed-loop run (see the module docstring).

    Attributes
    ----------
    scenario : str
    seed : int
    mode_att, mode_alt : (N,) ndarray of int32
        The tick's mode of each loop; 0 where the loop was not evaluated (off or held).
    theta_att : (N, 12) ndarray
    theta_alt : (N, 5) ndarray
        The parameters evaluated: clipped to the mode's box (0 where the mode is 0).
    clipped_att, clipped_alt : (N,) ndarray of bool
        Whether clipping changed the parameter.
    law_att, law_alt : (N,) ndarray of int64
        The law index the Python controller got (``Command.region_att``; -1 where not evaluated).
    """

    scenario: str
    seed: int
    mode_att: np.ndarray
    mode_alt: np.ndarray
    theta_att: np.ndarray
    theta_alt: np.ndarray
    clipped_att: np.ndarray
    clipped_alt: np.ndarray
    law_att: np.ndarray
    law_alt: np.ndarray

    def __len__(self) -> int:
        return len(self.mode_att)

    def loop(self, loop: str) -> tuple[np.ndarray, np.ndarray]:
        """``(mode, theta)`` of ``loop``."""
        return (self.mode_att, self.theta_att) if loop == "attitude" else (self.mode_alt, self.theta_alt)


@functools.lru_cache(maxsize=2)
def _table_set(tables: Path | None):
    """The active-set table set at ``tables`` (default ``tables/seed``), loaded once."""
    from uqh_empc.runtime import load_tables

    return load_tables(tables if tables is not None else ROOT / "tables" / "seed", REPRESENTATION)


def record_replay(scenario: str, seed: int = 0, ticks: int | None = None, tables: Path | None = None) -> Replay:
    """Run ``scenario`` in closed loop with the explicit controller (active-set tables) and record it.

    Parameters
    ----------
    scenario : str
        A scenario of ``uqh_empc.sim.SCENARIOS`` (S4, S5, ...).
    seed : int
        Wind and sensor seed.
    ticks : int, optional
        Keep only the first ``ticks`` ticks (the whole run is simulated).
    tables : Path, optional
        The table set (default ``tables/seed``).

    Returns
    -------
    Replay
    """
    from uqh_empc.runtime import Controller
    from uqh_empc.sim.scenarios import simulate

    table_set = _table_set(tables)
    result = simulate(scenario, "explicit", seed=seed, tables=table_set)
    log = result.log
    n = len(log) if ticks is None else min(int(ticks), len(log))
    if n < 1:
        raise ValueError(f"ticks must be >= 1; got {ticks!r}")
    boxes = Controller(table_set, altitude=result.altitude_loop)
    out = {}
    for loop, key in (("attitude", "att"), ("altitude", "alt")):
        mode = np.asarray(getattr(log, f"mode_{key}")[:n], dtype=np.int32).copy()
        raw = np.asarray(getattr(log, f"theta_{key}")[:n], dtype=np.float64)
        theta = np.zeros_like(raw)
        clipped = np.zeros(n, dtype=bool)
        for k in range(n):
            if mode[k] <= 0 or not np.all(np.isfinite(raw[k])):
                mode[k] = 0
                continue
            model = boxes.mode_model(loop, int(mode[k]))
            theta[k] = np.clip(raw[k], model.theta_lo, model.theta_hi)  # as Controller._first_move
            clipped[k] = bool(np.any(theta[k] != raw[k]))
        law = np.where(mode > 0, np.asarray(getattr(log, f"region_{key}")[:n], dtype=np.int64), -1)
        out.update({f"mode_{key}": mode, f"theta_{key}": theta, f"clipped_{key}": clipped, f"law_{key}": law})
    return Replay(scenario=scenario, seed=seed, **out)


def write_replay(path: Path, replay: Replay) -> None:
    """The firmware's replay file (format in ``benchmarks/embedded/replay.c``)."""
    n = len(replay)
    head = REPLAY_MAGIC + np.array([n, REPLAY_KIND_FIRST_MOVE, N_THETA["attitude"], N_THETA["altitude"]],
                                   dtype="<i4").tobytes()  # fmt: skip
    rec = np.zeros(n, dtype=[("modes", "<i4", 2), ("att", "<f8", 12), ("alt", "<f8", 5)])
    rec["modes"] = np.stack([replay.mode_att, replay.mode_alt], axis=1)
    rec["att"], rec["alt"] = replay.theta_att, replay.theta_alt
    Path(path).write_bytes(head + rec.tobytes())


# ------------------------------------------------------------------------------------------------
# generated sources


def daqp_problems_source() -> str:
    """C data of every loop's and mode's condensed QP (``embedded/daqp_problems.h``) and DAQP's tolerances.

    The arrays are those ``daqp_instructions.write_problem`` writes for the host harness (H, f,
    F, G, w, S of ``uqh_empc.mpc.condense(seed_config(), loop, mode)``, row-major), as C99
    hexadecimal literals: the same doubles bit for bit.
    """
    from uqh_empc import seed_config
    from uqh_empc.mpc import condense

    cfg = seed_config()
    body, entries = [], []
    for loop in LOOPS:
        for j in range(1, cfg.loop(loop).n_modes + 1):
            qp, layout = condense(cfg, loop, j)
            arrays = {"H": qp.H, "f": qp.f, "F": qp.F, "G": qp.G, "w": qp.w, "S": qp.S}
            for name, a in arrays.items():
                values = np.ascontiguousarray(a, dtype=np.float64).ravel()
                if not np.all(np.isfinite(values)):
                    raise ValueError(f"{loop}-{j}: {name} is not finite")
                rows = (", ".join(float(v).hex() for v in values[i : i + 4]) for i in range(0, values.size, 4))
                text = ",\n    ".join(rows)
                body.append(f"static const double {loop}_{j}_{name}[{values.size}] = {{\n    {text}\n}};\n")
            n, m, n_theta = qp.H.shape[0], qp.G.shape[0], qp.F.shape[1]
            refs = ", ".join(f"{loop}_{j}_{name}" for name in arrays)
            entries.append(f'    {{"{loop}", {j}, {n}, {m}, {n_theta}, {layout.n_u}, {refs}}}')
    return (
        "/* daqp_problems.c - generated by benchmarks/embedded_target.py from\n"
        " * uqh_empc.mpc.condense(seed_config(), loop, mode). Data only: do not edit. */\n"
        "#include \"daqp_problems.h\"\n\n" + "\n".join(body)
        + "\nconst daqp_problem daqp_problems[] = {\n" + ",\n".join(entries) + "\n};\n"
        + f"const int daqp_n_problems = {len(entries)};\n"
        + f"const double daqp_primal_tol = {float(PRIMAL_TOL).hex()}; /* {PRIMAL_TOL!r} */\n"
        + f"const double daqp_dual_tol = {float(DUAL_TOL).hex()}; /* {DUAL_TOL!r} */\n"
    )  # fmt: skip


def _tree_key(paths: list[Path]) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:16]


def export_tables(precision: str, cache_dir: Path, tables: Path | None = None) -> Path:
    """The active-set table set exported as C (``uqh_empc.export_c``, storage ``precision``), cached.

    The cache key is the table set's checksum and the exporter's source.
    """
    import uqh_empc.export_c as exporter

    table_set = _table_set(tables)
    key = hashlib.sha256(f"{table_set.sha256}\0{precision}\0{REPRESENTATION}".encode())
    key.update(Path(exporter.__file__).read_bytes())
    out = cache_dir / f"export-{precision}-{key.hexdigest()[:16]}"
    if not (out / "uqh_empc_tables.h").is_file():
        tmp = Path(tempfile.mkdtemp(prefix="export-", dir=cache_dir))
        exporter.export_c(table_set, tmp, precision)
        shutil.rmtree(out, ignore_errors=True)
        os.replace(tmp, out)
    return out


# ------------------------------------------------------------------------------------------------
# builds


@dataclass(frozen=True)
class Build:
    """One compiled image: the ELF (target) or executable (host) and how it was made."""

    path: Path
    backend: str
    target: str  # a key of TARGETS, or "host"
    precision: str
    command: str
    warnings: str = ""


def _sources(backend: str, export_dir: Path | None, daqp: Path | None, gen_dir: Path) -> tuple[list[Path], list[Path]]:
    """``(C sources, include directories)`` of ``backend`` (the platform file added by the caller)."""
    common = [FIRMWARE / "replay.c", FIRMWARE / f"backend_{backend}.c"]
    includes = [FIRMWARE]
    if backend == "explicit":
        common += [ROOT / "runtime" / "uqh_empc.c", *sorted(export_dir.glob("uqh_empc_*.c"))]
        includes += [ROOT / "runtime", export_dir]
    elif backend == "daqp":
        common += [gen_dir / "daqp_problems.c", *sorted((daqp / "src").glob("*.c"))]
        includes += [daqp / "include", gen_dir]
    return common, includes


def _compile_all(cc: str, flags: list[str], sources: list[Path], obj_dir: Path, jobs: int) -> tuple[list[Path], str]:
    """Compile every source into ``obj_dir``; return the objects and the compilers' warnings."""
    objs = [obj_dir / f"{i:03d}-{s.stem}.o" for i, s in enumerate(sources)]

    def one(pair) -> str:
        src, obj = pair
        cmd = [cc, *flags, "-c", str(src), "-o", str(obj)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr}")
        return done.stderr

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        warnings = "".join(pool.map(one, zip(sources, objs)))
    return objs, warnings


def build_image(target: str, backend: str, cache_dir: Path, jobs: int = 2, tables: Path | None = None) -> Build:
    """Compile and link the firmware of ``backend`` for ``target``, cached by a hash of every input.

    Parameters
    ----------
    target : str
        A key of :data:`TARGETS`, or ``"host-double"`` / ``"host-float"``: the host build (gcc,
        ``-DPLAT_HOST``) with the explicit tables in that precision.
    backend : {"null", "explicit", "daqp"}
    cache_dir : Path
        Where the exports, the generated DAQP data and the builds are kept.
    jobs : int
        Parallel compilations.
    tables : Path, optional
        The table set (default ``tables/seed``).

    Returns
    -------
    Build
    """
    host = target.startswith("host")
    precision = target.split("-", 1)[1] if host else TARGETS[target].precision
    cc = _require(CC if host else CROSS_CC, "to compile the replay firmware")
    export_dir = None
    if backend == "explicit":
        export_dir = export_tables("double" if precision == "double" else "float", cache_dir, tables)
    daqp = fetch_daqp_sources() if backend == "daqp" else None  # daqp_instructions' cache: one download
    gen_dir = cache_dir / "generated"
    gen_dir.mkdir(parents=True, exist_ok=True)
    if backend == "daqp":
        text = daqp_problems_source()
        gen = gen_dir / "daqp_problems.c"
        if not gen.is_file() or gen.read_text() != text:
            tmp = gen.with_name(f"daqp_problems.{os.getpid()}.tmp")
            tmp.write_text(text)
            os.replace(tmp, gen)
    sources, includes = _sources(backend, export_dir, daqp, gen_dir)
    sources.append(FIRMWARE / ("platform_host.c" if host else "platform_mps2.c"))
    if not host:
        sources.append(FIRMWARE / "startup.c")
    defines = list(PRECISION_FLAGS[precision]) if backend == "explicit" else []
    if backend == "daqp":
        defines.append(f'-DDAQP_BENCH_VERSION="{DAQP_VERSION}"')
    if host:
        defines.append("-DPLAT_HOST")
    flags = [*CFLAGS, *WARNINGS, *defines, *([] if host else [*TARGETS[target].cpu_flags, *TARGET_FLAGS])]
    flags += [f"-I{d}" for d in includes]
    headers = sorted({h for d in includes for h in d.glob("*.h")})
    key = hashlib.sha256("\0".join([_version(cc), *flags, backend, target]).encode())
    key.update(_tree_key([*sources, *headers, FIRMWARE / "mps2.ld"]).encode())
    out_dir = cache_dir / f"build-{target}-{backend}-{key.hexdigest()[:16]}"
    exe = out_dir / ("replay" if host else "firmware.elf")
    if not exe.is_file():
        tmp = Path(tempfile.mkdtemp(prefix="build-", dir=cache_dir))
        objs, warnings = _compile_all(cc, flags, sources, tmp, jobs)
        link = [cc, *CFLAGS]
        if not host:
            link += [*TARGETS[target].cpu_flags, *LINK_FLAGS, f"-T{FIRMWARE / 'mps2.ld'}"]
            link.append(f"-Wl,-Map={tmp / 'firmware.map'}")
        link += [*map(str, objs), "-lm", "-o", str(tmp / exe.name)]
        done = subprocess.run(link, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"linking {target} {backend} failed:\n{done.stderr}")
        (tmp / "warnings.txt").write_text(warnings + done.stderr)
        for obj in objs:
            obj.unlink()
        shutil.rmtree(out_dir, ignore_errors=True)
        os.replace(tmp, out_dir)
        for stale in cache_dir.glob(f"build-{target}-{backend}-*"):  # builds of other sources or flags
            if stale != out_dir:
                shutil.rmtree(stale, ignore_errors=True)
    command = " ".join([Path(cc).name, *(f for f in flags if not f.startswith("-I"))])
    warnings = (out_dir / "warnings.txt").read_text() if (out_dir / "warnings.txt").is_file() else ""
    return Build(path=exe, backend=backend, target=target, precision=precision, command=command, warnings=warnings)


def image_sizes(elf: Path) -> dict:
    """Bytes per section (``arm-none-eabi-size -A``) and the flash and static RAM they add up to."""
    out = subprocess.run([_require(CROSS_SIZE, "to read the image sizes"), "-A", str(elf)], capture_output=True,
                         text=True, check=True).stdout  # fmt: skip
    sections = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith(".") and parts[1].isdigit():
            sections[parts[0]] = int(parts[1])
    get = sections.get
    text = get(".vectors", 0) + get(".text", 0)
    rodata = get(".rodata", 0) + get(".ARM.exidx", 0)
    return {
        "text": text, "rodata": rodata, "data": get(".data", 0), "bss": get(".bss", 0),
        "stack_reserved": get(".stack", 0),
        "flash": text + rodata + get(".data", 0), "ram": get(".data", 0) + get(".bss", 0),
    }  # fmt: skip


# ------------------------------------------------------------------------------------------------
# runs


def run_target(build: Build, replay_file: Path, work: Path, shift: int = SHIFT, timeout: float = TIMEOUT) -> dict:
    """Run a target image under QEMU on ``replay_file``; return its outputs (see :func:`parse_outputs`)."""
    qemu = _require(QEMU, "to emulate the MPS2 boards")
    tag = f"{build.target}-{build.backend}"
    results, measures = f"results-{tag}.txt", f"measures-{tag}.txt"
    local = work / replay_file.name
    if not local.exists():
        shutil.copyfile(replay_file, local)
    args = ["replay", local.name, results, measures, str(CALIBRATION)]
    cmd = [qemu, "-M", TARGETS[build.target].board, "-nographic", "-monitor", "none", "-serial", "null",
           "-icount", f"shift={shift},align=off,sleep=off",
           "-semihosting-config", "enable=on,target=native," + ",".join(f"arg={a}" for a in args),
           "-kernel", str(build.path)]  # fmt: skip
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{' '.join(cmd)} did not finish within {timeout:.0f} s") from None
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited with {done.returncode}:\n{done.stdout}\n{done.stderr}")
    out = parse_outputs(work / results, work / measures)
    out.update(seconds=seconds, command=" ".join(cmd))
    return out


def run_host(build: Build, replay_file: Path, work: Path) -> dict:
    """Run a host build on ``replay_file``; return its outputs."""
    tag = f"{build.target}-{build.backend}"
    results, measures = work / f"results-{tag}.txt", work / f"measures-{tag}.txt"
    t0 = time.perf_counter()
    _run([str(build.path), str(replay_file), str(results), str(measures), str(CALIBRATION)])
    out = parse_outputs(results, measures)
    out["seconds"] = time.perf_counter() - t0
    return out


def parse_outputs(results: Path, measures: Path) -> dict:
    """The result lines (bytes and parsed) and the measurement file of one run.

    Returns
    -------
    dict
        ``results_bytes``; ``rows``: per job ``(tick, label, fields...)`` as strings; ``counts``,
        ``stack``: (jobs,) int arrays; ``labels``: (jobs,) str; ``calibration``: list of
        ``(counts, stack)``; ``stack_high_water``, ``stack_size``, ``heap_used``; ``backend``, ``info``.
    """
    raw = results.read_bytes()
    rows = [line.split(" ") for line in raw.decode().splitlines()]
    info: dict = {"calibration": []}
    ticks, labels, counts, stack = [], [], [], []
    ended = False
    for line in measures.read_text().splitlines():
        parts = line.split(" ")
        if parts[0] == "calibration":
            info["calibration"].append((int(parts[1]), int(parts[2])))
        elif parts[0] in ("backend", "info"):
            info[parts[0]] = " ".join(parts[1:])
        elif parts[0] in ("stack_high_water", "stack_size", "heap_used", "jobs"):
            info[parts[0]] = int(parts[1])
        elif parts[0] == "end":
            ended = True
        else:
            ticks.append(int(parts[0]))
            labels.append(parts[1])
            counts.append(int(parts[2]))
            stack.append(int(parts[3]))
    if not ended or info.get("jobs") != len(rows) or len(rows) != len(counts):
        raise RuntimeError(f"{measures}: incomplete output ({len(rows)} results, {len(counts)} measures)")
    info.update(results_bytes=raw, rows=rows, ticks=np.array(ticks, dtype=np.int64), labels=np.array(labels),
                counts=np.array(counts, dtype=np.int64), stack=np.array(stack, dtype=np.int64))  # fmt: skip
    return info


def instructions(counts: np.ndarray, shift: int) -> np.ndarray:
    """Timer ticks to instructions (``ticks * 40 ns / 2^shift``), checked to be whole numbers."""
    exact = np.asarray(counts, dtype=np.float64) * TIMER_NS / float(2**shift)
    whole = np.rint(exact)
    worst = float(np.max(np.abs(exact - whole))) if exact.size else 0.0
    if worst > 0.25:
        raise RuntimeError(f"the timer does not resolve single instructions at shift={shift} (off by {worst:.2f})")
    return whole.astype(np.int64)


def _stats(values: np.ndarray) -> dict:
    v = np.asarray(values)
    if v.size == 0:
        return {"n": 0, "median": None, "max": None, "mean": None, "min": None}
    return {"n": int(v.size), "median": float(np.median(v)), "max": int(v.max()), "mean": float(v.mean()),
            "min": int(v.min())}  # fmt: skip


def summarize(out: dict, shift: int) -> dict:
    """Instructions per job (the empty bracket subtracted) per label and per (label, mode); stacks."""
    cal = [c for c, _ in out["calibration"]]
    if not cal or len(set(cal)) != 1:
        raise RuntimeError(f"the empty brackets gave different counts {cal}: the overhead is not constant")
    if out["stack_size"] and out["stack_high_water"] >= out["stack_size"]:
        raise RuntimeError(f"the stack overflowed its {out['stack_size']} bytes (STACK_SIZE in embedded/mps2.ld)")
    overhead = int(instructions(np.array(cal[:1]), shift)[0])
    ins = instructions(out["counts"], shift) - overhead
    modes = np.array([int(r[2]) for r in out["rows"]], dtype=np.int64) if out["rows"] else np.zeros(0, np.int64)
    per_label, per_mode = {}, {}
    for label in sorted(set(out["labels"].tolist())):
        sel = out["labels"] == label
        per_label[label] = _stats(ins[sel]) | {"stack_max": int(out["stack"][sel].max())}
        for m in sorted(set(modes[sel].tolist())):
            per_mode[f"{label}-{m}"] = _stats(ins[sel & (modes == m)])
    return {
        "bracket_overhead": overhead, "bracket_stack": int(out["calibration"][0][1]),
        "instructions": per_label, "per_mode": per_mode, "stack_high_water": out["stack_high_water"],
        "stack_size": out["stack_size"], "heap_used": out["heap_used"], "jobs": int(ins.size),
        "stack_per_call_max": int(out["stack"].max()) if out["stack"].size else 0,
        "qemu_seconds": out.get("seconds"), "_instructions": ins,
    }  # fmt: skip


# ------------------------------------------------------------------------------------------------
# cross-checks of the host build against the existing harnesses and the Python closed loop


def _columns(rows, loop: str, precision: str) -> tuple[np.ndarray, ...] | None:
    """``(ticks, modes, field 3, field 4, values)`` of ``loop``'s result rows (:func:`parse_outputs`):
    status and law index (explicit) or exit flag and iterations (DAQP), the values from their bits."""
    mine = [r for r in rows if r[1] == loop]
    if not mine:
        return None
    ints = np.array([[int(v) for v in (r[0], r[2], r[3], r[4])] for r in mine], dtype=np.int64)
    bits = np.array([[int(h, 16) for h in r[5:]] for r in mine], dtype=np.uint64)
    if precision == "double":
        return ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3], bits.view(np.float64)
    values = bits.astype(np.uint32).view(np.float32).astype(np.float64)
    return ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3], values


def crosscheck_explicit(rows, replay: Replay, precision: str, export_dir: Path) -> dict:
    """The explicit results against ``explicit_instructions.explicit_counts`` (the host harness,
    natively, on each mode's ticks) bit for bit, and the law indices against the Python loop's."""
    mismatches, law_equal, law_total = 0, 0, 0
    for loop in LOOPS:
        cols = _columns(rows, loop, precision)
        if cols is None:
            continue
        ticks, modes, status, law, du0 = cols
        law_equal += int(np.sum(law == (replay.law_att if loop == "attitude" else replay.law_alt)[ticks]))
        law_total += len(law)
        for m in np.unique(modes):
            sel = modes == m
            ref = explicit_counts(export_dir, loop, int(m), replay.loop(loop)[1][ticks[sel]], precision, count=False)
            ok = ref["status"] == 0
            same = (ref["status"] == status[sel]) & (np.where(ok, ref["law"], -1) == law[sel])
            same &= np.all((ref["du0"] == du0[sel]) | ~ok[:, None], axis=1)
            mismatches += int(np.sum(~same))
    return {"harness_mismatches": mismatches, "law_equal_python": law_equal, "law_total": law_total}


def crosscheck_daqp(rows, replay: Replay) -> dict:
    """The DAQP results against ``daqp_instructions.daqp_counts`` (the host harness, natively, warm,
    on each mode's ticks in order) bit for bit: exit flags, iterations and first moves."""
    mismatches = 0
    for loop in LOOPS:
        cols = _columns(rows, loop, "double")
        if cols is None:
            continue
        ticks, modes, flag, iterations, z = cols
        for m in np.unique(modes):
            sel = modes == m
            ref = daqp_counts(loop, int(m), replay.loop(loop)[1][ticks[sel]], warm=True, count=False)
            ok = ref["exitflag"] > 0
            same = (ref["exitflag"] == flag[sel]) & (ref["iterations"] == iterations[sel])
            same &= np.all((ref["du0"].view(np.uint64) == z[sel].view(np.uint64)) | ~ok[:, None], axis=1)
            mismatches += int(np.sum(~same))
    return {"harness_mismatches": mismatches}


def _tally(values) -> dict[str, int]:
    keys, counts = np.unique(np.asarray(values), return_counts=True)
    return {str(k): int(c) for k, c in zip(keys.tolist(), counts.tolist())}


# ------------------------------------------------------------------------------------------------
# the whole benchmark


def benchmark(replay: Replay, targets=("m7", "m4"), cache_dir: Path | None = None, shift: int = SHIFT,
              timeout: float = TIMEOUT, crosscheck: bool = True, work_dir: Path | None = None, jobs: int = 2,
              log=print) -> dict:  # fmt: skip
    """Build, run and compare everything for one replay (see the module docstring).

    Returns
    -------
    dict
        ``targets``: per target ``sizes``, ``runs`` (per backend: :func:`summarize` without the
        per-job array), ``bit_equal`` (per backend: host results == target results, byte for
        byte), ``ratios`` (DAQP / explicit); ``crosscheck``; the tools' versions and settings.
    """
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache_dir.mkdir(parents=True, exist_ok=True)
    missing = toolchain_missing()
    if missing:
        raise RuntimeError(f"missing on PATH: {', '.join(missing)} (apt-get install gcc-arm-none-eabi "
                           "libnewlib-arm-none-eabi qemu-system-arm)")  # fmt: skip
    own = work_dir is None
    work = Path(tempfile.mkdtemp(prefix="embedded-")) if own else Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    report: dict = {
        "scenario": replay.scenario, "seed": replay.seed, "ticks": len(replay),
        "evaluations": {"attitude": int(np.sum(replay.mode_att > 0)), "altitude": int(np.sum(replay.mode_alt > 0))},
        "clipped_ticks": {"attitude": int(replay.clipped_att.sum()), "altitude": int(replay.clipped_alt.sum())},
        "representation": REPRESENTATION, "qemu": _version(_require(QEMU, "")), "cross_compiler": _version(CROSS_CC),
        "host_compiler": _version(CC), "machine": platform.machine(), "icount_shift": shift,
        "counting": f"qemu -icount shift={shift} (2^{shift} ns of virtual time per instruction), CMSDK APB timer 0 "
                    f"at 25 MHz ({TIMER_NS} ns per tick); instructions = ticks * {TIMER_NS} / 2^{shift}, "
                    f"the empty bracket subtracted ({CALIBRATION} calibration brackets)",
        "cflags": " ".join(CFLAGS), "daqp_version": DAQP_VERSION, "daqp_tolerances": [PRIMAL_TOL, DUAL_TOL],
        "targets": {}, "crosscheck": {},
    }  # fmt: skip
    try:
        replay_file = work / "replay.bin"
        write_replay(replay_file, replay)
        host_runs: dict[tuple[str, str], dict] = {}

        def host(backend: str, precision: str) -> dict:
            key = (backend, precision if backend == "explicit" else "double")
            if key not in host_runs:
                b = build_image(f"host-{key[1]}", backend, cache_dir, jobs)
                host_runs[key] = run_host(b, replay_file, work) | {"command": b.command}
            return host_runs[key]

        for name in targets:
            t = TARGETS[name]
            entry = {"core": t.core, "board": t.board, "precision": t.precision, "sizes": {}, "runs": {},
                     "bit_equal": {}, "compiler_flags": {}, "warnings": {}}  # fmt: skip
            for backend in BACKENDS:
                t0 = time.perf_counter()
                b = build_image(name, backend, cache_dir, jobs)
                entry["sizes"][backend] = image_sizes(b.path)
                entry["compiler_flags"][backend] = b.command
                entry["warnings"][backend] = b.warnings.count("warning:")
                if b.warnings:
                    log(b.warnings.rstrip())
                out = run_target(b, replay_file, work, shift, timeout)
                summary = summarize(out, shift)
                summary.pop("_instructions")
                entry["runs"][backend] = summary | {"backend_name": out.get("backend"), "info": out.get("info")}
                if backend != "null":
                    h = host(backend, t.precision)
                    entry["bit_equal"][backend] = h["results_bytes"] == out["results_bytes"]
                    entry["runs"][backend]["host_seconds"] = h["seconds"]
                    third = np.array([int(r[3]) for r in out["rows"]])  # status / exit flag
                    if backend == "daqp":
                        iters = np.array([int(r[4]) for r in out["rows"]])
                        entry["runs"][backend]["exitflags"] = _tally(third)
                        entry["runs"][backend]["iterations"] = {
                            lab: _stats(iters[out["labels"] == lab]) for lab in LOOPS if np.any(out["labels"] == lab)}
                    else:
                        entry["runs"][backend]["statuses"] = _tally(third)
                log(f"  {name} {backend}: built and run in {time.perf_counter() - t0:.1f} s"
                    + (f"; host == target: {entry['bit_equal'][backend]}" if backend in entry["bit_equal"] else ""))
            null = entry["sizes"]["null"]
            for backend in ("explicit", "daqp"):
                s = entry["sizes"][backend]
                s["net_flash"], s["net_ram"] = s["flash"] - null["flash"], s["ram"] - null["ram"]
            entry["ratios"] = _ratios(entry)
            report["targets"][name] = entry
        if crosscheck:
            for (backend, precision), h in sorted(host_runs.items()):
                try:
                    if backend == "explicit":
                        r = crosscheck_explicit(h["rows"], replay, precision, export_tables(precision, cache_dir))
                    else:
                        r = crosscheck_daqp(h["rows"], replay)
                except RuntimeError as exc:  # e.g. no valgrind headers for the harnesses' builds
                    r = {"skipped": str(exc).splitlines()[0]}
                report["crosscheck"][f"{backend}-{precision}"] = r
    finally:
        if own:
            shutil.rmtree(work, ignore_errors=True)
    return report


def _ratios(entry: dict) -> dict:
    ex, dq = entry["runs"]["explicit"], entry["runs"]["daqp"]
    out = {}
    for label in LOOPS:
        if label in ex["instructions"] and label in dq["instructions"]:
            a, b = ex["instructions"][label], dq["instructions"][label]
            out[f"{label}_median"] = b["median"] / a["median"] if a["median"] else None
            out[f"{label}_max"] = b["max"] / a["max"] if a["max"] else None
    se, sd = entry["sizes"]["explicit"], entry["sizes"]["daqp"]
    out["net_flash"] = sd["net_flash"] / se["net_flash"] if se["net_flash"] else None
    out["stack_per_call"] = dq["stack_per_call_max"] / ex["stack_per_call_max"] if ex["stack_per_call_max"] else None
    return out


def format_report(report: dict) -> str:
    """The side-by-side table of :func:`benchmark`'s report."""
    lines = [f"{report['scenario']} seed {report['seed']}: {report['ticks']} ticks, "
             f"{report['evaluations']['attitude']} attitude and {report['evaluations']['altitude']} altitude "
             f"evaluations ({report['clipped_ticks']['attitude']} / {report['clipped_ticks']['altitude']} clipped); "
             f"{report['representation']} tables",
             f"{report['qemu']}; {report['cross_compiler']}; counting: {report['counting']}"]  # fmt: skip
    for name, e in report["targets"].items():
        ex, dq = e["runs"]["explicit"], e["runs"]["daqp"]
        se, sd, sn = e["sizes"]["explicit"], e["sizes"]["daqp"], e["sizes"]["null"]
        lines.append("")
        lines.append(f"{name}: {e['core']}, QEMU {e['board']}; explicit in {e['precision']}, DAQP in double")
        lines.append(f"  {'':34s} {'explicit':>12s} {'DAQP':>12s} {'DAQP/expl.':>11s}   (scaffold alone)")

        def row(title, a, b, base=None, ratio=True):
            r = f"{b / a:11.2f}" if ratio and a else f"{'':11s}"
            tail = f"   ({base})" if base is not None else ""
            lines.append(f"  {title:34s} {a:12,d} {b:12,d} {r}{tail}")

        row("flash (text+rodata+data), bytes", se["flash"], sd["flash"], sn["flash"])
        row("  of which the backend", se["net_flash"], sd["net_flash"])
        row("  .text", se["text"], sd["text"], sn["text"])
        row("  .rodata", se["rodata"], sd["rodata"], sn["rodata"])
        row("RAM .data+.bss, bytes", se["ram"], sd["ram"], sn["ram"], ratio=False)
        row("heap (malloc), bytes", ex["heap_used"], dq["heap_used"], ratio=False)
        row("stack high-water mark, bytes", ex["stack_high_water"], dq["stack_high_water"],
            e["runs"]["null"]["stack_high_water"])
        row("stack per call (max), bytes", ex["stack_per_call_max"], dq["stack_per_call_max"],
            e["runs"]["null"]["bracket_stack"])
        for label in LOOPS:
            if label in ex["instructions"] and label in dq["instructions"]:
                a, b = ex["instructions"][label], dq["instructions"][label]
                lines.append(f"  {label + ' instructions median':34s} {a['median']:12,.0f} {b['median']:12,.0f} "
                             f"{b['median'] / a['median']:11.2f}")  # fmt: skip
                row(f"{label} instructions max", a["max"], b["max"])
        for key, a in ex["per_mode"].items():
            b = dq["per_mode"].get(key)
            if b is not None and len(ex["per_mode"]) > 2:
                lines.append(f"    {key:9s} ({a['n']:5d} calls) median / max: explicit {a['median']:9,.0f} / "
                             f"{a['max']:9,d}   DAQP {b['median']:9,.0f} / {b['max']:9,d}")  # fmt: skip
        its = dq.get("iterations", {})
        lines.append("  DAQP iterations median/max: " + ", ".join(
            f"{lab} {v['median']:.0f}/{v['max']}" for lab, v in its.items()) + f"; exit flags {dq.get('exitflags')}")
        lines.append(f"  explicit statuses {ex.get('statuses')}; bracket overhead {ex['bracket_overhead']} / "
                     f"{dq['bracket_overhead']} instructions (subtracted)")
        equal = e["bit_equal"]
        lines.append(f"  host == target bit for bit: explicit {equal.get('explicit')}, DAQP {equal.get('daqp')}; "
                     f"QEMU {ex['qemu_seconds']:.1f} s / {dq['qemu_seconds']:.1f} s")  # fmt: skip
    if report["crosscheck"]:
        lines.append("")
        lines.append("host build vs the host harnesses (bit for bit) and the Python loop's law indices: "
                     + "; ".join(f"{k}: {v}" for k, v in report["crosscheck"].items()))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", nargs="+", default=["S4", "S5"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ticks", type=int, default=None, help="replay only the first N ticks")
    ap.add_argument("--targets", nargs="+", choices=tuple(TARGETS), default=list(TARGETS))
    ap.add_argument("--shift", type=int, default=SHIFT, help=f"QEMU -icount shift (default {SHIFT})")
    ap.add_argument("--timeout", type=float, default=TIMEOUT, help="seconds per QEMU run")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--work-dir", type=Path, default=None, help="keep the replay and the outputs here")
    ap.add_argument("--no-crosscheck", action="store_true")
    ap.add_argument("--jobs", type=int, default=2, help="parallel compilations")
    ap.add_argument("--json", type=Path, default=None, help="write the reports as JSON to this file ('-': stdout)")
    args = ap.parse_args(argv)
    if not 8 <= args.shift <= 10:  # QEMU's largest is 10; below 8 the timer's tick is too coarse to round
        ap.error("--shift must be 8, 9 or 10")
    say = functools.partial(print, file=sys.stderr if str(args.json) == "-" else sys.stdout, flush=True)
    say("python benchmarks/embedded_target.py " + " ".join(sys.argv[1:] if argv is None else argv))
    reports = []
    ok = True
    t_all = time.perf_counter()
    for name in args.scenario:
        t0 = time.perf_counter()
        replay = record_replay(name, args.seed, args.ticks)
        say(f"{name}: recorded {len(replay)} ticks in {time.perf_counter() - t0:.1f} s")
        work = args.work_dir / name if args.work_dir else None
        rep = benchmark(replay, args.targets, args.cache_dir, args.shift, args.timeout, not args.no_crosscheck, work,
                        args.jobs, log=say)  # fmt: skip
        rep["seconds"] = time.perf_counter() - t0
        say(format_report(rep) + "\n")
        ok &= all(all(e["bit_equal"].values()) for e in rep["targets"].values())
        ok &= all(v.get("harness_mismatches", 0) == 0 for v in rep["crosscheck"].values())
        reports.append(rep)
    say(f"total {time.perf_counter() - t_all:.0f} s; {'all host == target' if ok else 'MISMATCHES'}")
    if args.json is not None:
        text = json.dumps({"reports": reports, "passed": ok}, indent=1, default=_json_default)
        if str(args.json) == "-":
            print(text)
        else:
            args.json.write_text(text + "\n")
    return 0 if ok else 1


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, bytes):
        return None
    raise TypeError(type(o).__name__)


if __name__ == "__main__":
    sys.exit(main())
