"""The whole controller tick, the explicit first move and DAQP on emulated flight-controller processors.

A closed-loop run of a scenario (S4, S5) is recorded with ``uqh_empc.sim.replay.record``: per tick
the measurement the numpy :class:`~uqh_empc.runtime.Controller` (on the seed's active-set tables)
received. Replaying it through a fresh numpy controller gives its commands (modes, parameters
before clipping, law indices, U), from which the first-move replay is made: per tick the modes and
the parameters clipped to the mode's box (as ``Controller._first_move`` clips them). The
bare-metal firmware of ``benchmarks/embedded/`` replays either on QEMU's MPS2 boards:

* ``m7``: Cortex-M7 with the double-precision FPU (``mps2-an500``; ``-mcpu=cortex-m7
  -mfpu=fpv5-d16 -mfloat-abi=hard``): double compute, the tables stored in float
  (``-DUQH_EMPC_STORAGE_FLOAT``, ``export-c --precision float``) and in double;
* ``m4``: Cortex-M4F with the single-precision FPU (``mps2-an386``; ``-mcpu=cortex-m4
  -mfpu=fpv4-sp-d16 -mfloat-abi=hard``): the float build (``-DUQH_EMPC_STORAGE_FLOAT
  -DUQH_EMPC_USE_FLOAT``; the active-set KKT part and the tick's cos stay double, which this core
  runs in software).

The images (backends of ``embedded/backend.h``):

* ``tick``: one ``uqh_empc_controller_step`` per tick (``runtime/uqh_empc_tick.c`` on the tables
  and the tick data of ``export-c``) on the text replay of ``uqh_empc.sim.replay.replay_text``
  (the input of ``runtime/example/replay_tick.c``): both Kalman filters, mode selection,
  parameters, clipping, both first moves, feed-forward, mixer, time updates;
* ``tick_rest``: the same tick with its two first moves replayed (``--wrap=uqh_empc_evaluate``:
  the real evaluation runs on a copy of the state before the bracket, the bracketed tick gets its
  results), the same commands bit for bit: the rest of the tick, which an online controller also
  runs around its QP solves;
* ``daqp``: DAQP's C solve of the condensed QPs of both loops at each tick's mode and clipped
  parameter, warm-started per loop and mode (the sources and tolerances of
  ``benchmarks/daqp_instructions.py``; double on both cores); per tick the sum of both solves;
* ``explicit``: ``uqh_empc_evaluate`` of the first move alone per loop and tick (the first stage);
* ``null``: the scaffold alone (its flash and RAM are subtracted).

Everything is compiled with ``daqp_instructions.CFLAGS`` (``-std=c99 -O2 -ffp-contract=off``) for
the target and, from the same sources, for the host (gcc, ``-DPLAT_HOST``): the results (every
command's or first move's IEEE bits, status, modes, law indices / exit flags and iterations) of
host and target must be the same bytes. The host tick builds are compared with
``runtime/example/replay_tick.c`` built from the same sources (the same commands bit for bit) and
with the numpy controller (max |dU|); the first-move builds with the host harnesses of
``benchmarks/`` (``explicit_instructions.explicit_counts``, ``daqp_instructions.daqp_counts``).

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
(its initial values), RAM = .data + .bss; split by component (tables, evaluator, tick, tick data,
DAQP, QP data, libraries, scaffold) from the linker map. The heap (DAQP's workspaces, set up once
per loop and mode) and the stack's high-water mark (painted at reset and before each job, scanned
after) are measured at run time; "per call" is the stack one bracketed job used below the replay
loop.

Usage::

    python benchmarks/embedded_target.py --scenario S4 S5 [--ticks N] [--json FILE] [--targets m7 m4]
        [--representations active-set laws]
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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
"""The tables of the first-move images, of the recorded closed loop and of the DAQP comparison."""
REPRESENTATIONS = ("active-set", "laws")
LAYOUTS = {"active-set": "fast", "laws": "compact"}
"""``export-c --layout`` per representation (the laws' compact layout is the one that can fit the boards)."""
FLASH_2MB = 2 * 1024 * 1024
"""The flash of the larger Cortex-M7 flight controllers (STM32H743: 2 MB): the budget reported."""
CODE_MEMORY = 4 * 1024 * 1024
"""The boards' ZBT SSRAM1 (``embedded/mps2.ld``: CODE), which an image must fit to run at all."""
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
"""The first-move images (one per core)."""
TICK_BACKENDS = ("tick", "tick_rest")
"""The whole tick, and the tick with its first moves replayed (``embedded/backend_tick.c``)."""
TICK_DEFINES = {"tick": (), "tick_rest": ("-DTICK_REPLAYED_MOVES",)}
TICK_LINK = {"tick": (), "tick_rest": ("-Wl,--wrap=uqh_empc_evaluate",)}
LOOPS = ("attitude", "altitude")
REPLAY_MAGIC = b"UQHRPL01"
REPLAY_KIND_FIRST_MOVE = 1
N_THETA = {"attitude": 12, "altitude": 5}


@dataclass(frozen=True)
class Target:
    """One emulated core: QEMU board, compiler flags and the builds' precisions (keys of
    ``explicit_instructions.PRECISION_FLAGS``: "double", "float" or "float-storage")."""

    name: str
    core: str
    board: str
    cpu_flags: tuple[str, ...]
    precision: str  # the first-move image's
    tick_precisions: tuple[str, ...]  # the tick images'


TARGETS = {
    "m7": Target("m7", "Cortex-M7 (FPv5-D16, double-precision FPU)", "mps2-an500",
                 ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb"), "double",
                 ("float-storage", "double")),
    "m4": Target("m4", "Cortex-M4F (FPv4-SP-D16, single-precision FPU)", "mps2-an386",
                 ("-mcpu=cortex-m4", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard", "-mthumb"), "float", ("float",)),
}  # fmt: skip
"""The cores (``--targets``)."""


def storage(precision: str) -> str:
    """The tables' storage precision (``export-c --precision``) of a build precision."""
    return "double" if precision == "double" else "float"


def compute(precision: str) -> str:
    """The compute precision (``uqh_empc_real``) of a build precision."""
    return "float" if precision == "float" else "double"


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
# the replays


@dataclass(frozen=True)
class Replay:
    """The first-move replay: per tick the modes and clipped parameters (see the module docstring).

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


@dataclass(frozen=True, eq=False)
class TickReplay:
    """One recorded closed loop, as the tick images and the first-move images replay it.

    Attributes
    ----------
    recording : uqh_empc.sim.replay.Recording
        The measurements (the tick images' input, written by ``replay_text``) and set-points.
    first_move : Replay
        The modes and clipped parameters of the numpy controller's commands on the recording
        (the first-move and DAQP images' input).
    python : dict of str to uqh_empc.sim.replay.Commands
        Per representation, the numpy controller's commands on the recording.
    """

    recording: Any
    first_move: Replay
    python: dict

    @property
    def scenario(self) -> str:
        return self.first_move.scenario

    @property
    def seed(self) -> int:
        return self.first_move.seed

    def __len__(self) -> int:
        return len(self.recording)


@functools.lru_cache(maxsize=4)
def _table_set(tables: Path | None, representation: str = REPRESENTATION):
    """The table set at ``tables`` (default ``tables/seed``) in ``representation``, loaded once."""
    from uqh_empc.runtime import load_tables

    return load_tables(tables if tables is not None else ROOT / "tables" / "seed", representation)


class _Keeping:
    """A controller that keeps the commands it returns (for ``uqh_empc.sim.replay.replay_python``)."""

    def __init__(self, controller: Any) -> None:
        self.controller, self.commands = controller, []

    def set_reference(self, *args: float) -> None:
        self.controller.set_reference(*args)

    def step(self, measurement: Any) -> Any:
        command = self.controller.step(measurement)
        self.commands.append(command)
        return command


def python_commands(recording: Any, representation: str = REPRESENTATION, tables: Path | None = None):
    """The numpy controller on ``representation``'s tables replaying ``recording``.

    Returns
    -------
    (uqh_empc.sim.replay.Commands, list of uqh_empc.runtime.Command)
    """
    from uqh_empc.runtime import Controller
    from uqh_empc.sim.replay import replay_python

    keeper = _Keeping(Controller(_table_set(tables, representation), altitude=recording.altitude))
    return replay_python(recording, keeper), keeper.commands


def first_move_replay(scenario: str, seed: int, commands: list, altitude: bool, tables: Path | None = None) -> Replay:
    """The modes and parameters of the numpy controller's ``commands`` (``uqh_empc.runtime.Command``),
    clipped to each mode's box as ``Controller._first_move`` clips them."""
    from uqh_empc.runtime import Controller

    n = len(commands)
    boxes = Controller(_table_set(tables), altitude=altitude)
    out = {}
    for loop, key in (("attitude", "att"), ("altitude", "alt")):
        mode = np.array([getattr(c, f"mode_{key}") for c in commands], dtype=np.int32).reshape(n)
        raw = np.array([getattr(c, f"theta_{key}") for c in commands], dtype=np.float64).reshape(n, N_THETA[loop])
        theta = np.zeros_like(raw)
        clipped = np.zeros(n, dtype=bool)
        for k in range(n):
            if mode[k] <= 0 or not np.all(np.isfinite(raw[k])):
                mode[k] = 0
                continue
            model = boxes.mode_model(loop, int(mode[k]))
            theta[k] = np.clip(raw[k], model.theta_lo, model.theta_hi)  # as Controller._first_move
            clipped[k] = bool(np.any(theta[k] != raw[k]))
        region = np.array([getattr(c, f"region_{key}") for c in commands], dtype=np.int64).reshape(n)
        law = np.where(mode > 0, region, -1)
        out.update({f"mode_{key}": mode, f"theta_{key}": theta, f"clipped_{key}": clipped, f"law_{key}": law})
    return Replay(scenario=scenario, seed=seed, **out)


def record_tick_replay(scenario: str, seed: int = 0, ticks: int | None = None, tables: Path | None = None,
                       representations=(REPRESENTATION,)) -> TickReplay:  # fmt: skip
    """Run ``scenario`` in closed loop with the numpy controller (active-set tables) and record it.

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
    representations : sequence of str
        The representations whose numpy commands are computed (the active-set's always are).

    Returns
    -------
    TickReplay
    """
    from uqh_empc.sim.replay import record

    recording = record(scenario, _table_set(tables), seed=seed, ticks=ticks)
    python, first = {}, None
    for representation in dict.fromkeys((REPRESENTATION, *representations)):
        commands, full = python_commands(recording, representation, tables)
        python[representation] = commands
        if representation == REPRESENTATION:
            if not np.array_equal(commands.U, recording.U):
                raise RuntimeError(f"{scenario}: the numpy controller does not repeat its recorded commands")
            first = first_move_replay(scenario, seed, full, recording.altitude, tables)
    return TickReplay(recording=recording, first_move=first, python=python)


def record_replay(scenario: str, seed: int = 0, ticks: int | None = None, tables: Path | None = None) -> Replay:
    """The first-move replay of :func:`record_tick_replay` (modes and clipped parameters per tick)."""
    return record_tick_replay(scenario, seed, ticks, tables).first_move


def write_replay(path: Path, replay: Replay) -> None:
    """The firmware's replay file (format in ``benchmarks/embedded/replay.c``)."""
    n = len(replay)
    head = REPLAY_MAGIC + np.array([n, REPLAY_KIND_FIRST_MOVE, N_THETA["attitude"], N_THETA["altitude"]],
                                   dtype="<i4").tobytes()  # fmt: skip
    rec = np.zeros(n, dtype=[("modes", "<i4", 2), ("att", "<f8", 12), ("alt", "<f8", 5)])
    rec["modes"] = np.stack([replay.mode_att, replay.mode_alt], axis=1)
    rec["att"], rec["alt"] = replay.theta_att, replay.theta_alt
    Path(path).write_bytes(head + rec.tobytes())


def write_tick_replay(path: Path, recording: Any) -> None:
    """The tick images' replay file: ``uqh_empc.sim.replay.replay_text`` (what ``replay_tick.c`` reads)."""
    from uqh_empc.sim.replay import replay_text

    Path(path).write_text(replay_text(recording))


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


def _is_cached_of(path: Path, prefix: str) -> bool:
    """Whether ``path`` is a cache entry ``<prefix><16 hex digits>`` (another version of the same thing)."""
    return path.name.startswith(prefix) and re.fullmatch(r"[0-9a-f]{16}", path.name[len(prefix):]) is not None


def export_tables(precision: str, cache_dir: Path, tables: Path | None = None,
                  representation: str = REPRESENTATION) -> Path:  # fmt: skip
    """The table set exported as C (``uqh_empc.export_c``: the tables and the tick data), cached.

    Parameters
    ----------
    precision : {"double", "float"}
        The storage precision (``export-c --precision``).
    cache_dir : Path
    tables : Path, optional
        The table set (default ``tables/seed``).
    representation : {"active-set", "laws"}
        Exported with the layout of :data:`LAYOUTS`.

    The cache key is the table set's checksum and the sources of the exporter and the tick data.
    """
    import uqh_empc.export_c as exporter
    import uqh_empc.runtime.tick_data as tick_data

    table_set = _table_set(tables, representation)
    layout = LAYOUTS[representation]
    key = hashlib.sha256(f"{table_set.sha256}\0{precision}\0{representation}\0{layout}".encode())
    key.update(Path(exporter.__file__).read_bytes() + Path(tick_data.__file__).read_bytes())
    prefix = f"export-{representation}-{precision}-"
    out = cache_dir / f"{prefix}{key.hexdigest()[:16]}"
    if not (out / "uqh_empc_tables.h").is_file():
        tmp = Path(tempfile.mkdtemp(prefix="export-", dir=cache_dir))
        exporter.export_c(table_set, tmp, precision, layout=layout)
        shutil.rmtree(out, ignore_errors=True)
        os.replace(tmp, out)
        for stale in cache_dir.glob(f"{prefix}*"):  # exports of other tables or exporters
            if stale != out and _is_cached_of(stale, prefix):
                shutil.rmtree(stale, ignore_errors=True)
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
    representation: str = REPRESENTATION
    parts: tuple[tuple[str, str], ...] = ()  # (object file name, component): the link map's objects

    @property
    def tag(self) -> str:
        """A name of the image unique among a benchmark's (for its output files)."""
        if self.backend in ("explicit", *TICK_BACKENDS):
            return f"{self.target}-{self.backend}-{self.representation}-{self.precision}"
        return f"{self.target}-{self.backend}"


class ImageTooLarge(RuntimeError):
    """The image does not fit the boards' code memory (the linker's "region `CODE' overflowed")."""

    def __init__(self, message: str, overflow: int) -> None:
        super().__init__(message)
        self.overflow = overflow


def _sources(backend: str, export_dir: Path | None, daqp: Path | None,
             gen_dir: Path) -> tuple[list[tuple[Path, str]], list[Path]]:  # fmt: skip
    """``([(C source, component)], include directories)`` of ``backend`` (the platform files added
    by the caller); the components are those of :func:`image_components`."""
    ticked = backend in TICK_BACKENDS
    common = [(FIRMWARE / "replay.c", "scaffold"), (FIRMWARE / f"backend_{'tick' if ticked else backend}.c", "backend")]
    includes = [FIRMWARE]
    if backend == "explicit" or ticked:
        common.append((ROOT / "runtime" / "uqh_empc.c", "evaluator"))
        if ticked:
            common.append((ROOT / "runtime" / "uqh_empc_tick.c", "tick"))
        for src in sorted(export_dir.glob("uqh_empc_*.c")):
            if src.stem != "uqh_empc_tick_data":
                common.append((src, "tables"))
            elif ticked:
                common.append((src, "tick data"))
        includes += [ROOT / "runtime", export_dir]
    elif backend == "daqp":
        common.append((gen_dir / "daqp_problems.c", "QP data"))
        common += [(src, "DAQP") for src in sorted((daqp / "src").glob("*.c"))]
        includes += [daqp / "include", gen_dir]
    return common, includes


def _object_name(index: int, source: Path) -> str:
    return f"{index:03d}-{source.stem}.o"


def _compile_all(cc: str, flags: list[str], sources: list[Path], obj_dir: Path, jobs: int) -> tuple[list[Path], str]:
    """Compile every source into ``obj_dir``; return the objects and the compilers' warnings."""
    objs = [obj_dir / _object_name(i, s) for i, s in enumerate(sources)]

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


_OVERFLOW = re.compile(r"region `CODE' overflowed by (\d+) bytes")


def build_image(target: str, backend: str, cache_dir: Path, jobs: int = 2, tables: Path | None = None,
                precision: str | None = None, representation: str = REPRESENTATION) -> Build:  # fmt: skip
    """Compile and link the firmware of ``backend`` for ``target``, cached by a hash of every input.

    Parameters
    ----------
    target : str
        A key of :data:`TARGETS`, or ``"host"`` / ``"host-<precision>"``: the host build (gcc,
        ``-DPLAT_HOST``).
    backend : {"null", "explicit", "daqp", "tick", "tick_rest"}
    cache_dir : Path
        Where the exports, the generated DAQP data and the builds are kept.
    jobs : int
        Parallel compilations.
    tables : Path, optional
        The table set (default ``tables/seed``).
    precision : str, optional
        A key of ``PRECISION_FLAGS`` (the explicit and tick builds'; default: the target's first,
        or the ``host-<precision>`` suffix).
    representation : {"active-set", "laws"}
        The tables of the explicit and tick builds.

    Returns
    -------
    Build

    Raises
    ------
    ImageTooLarge
        When the image does not fit the boards' code memory (remembered in the cache).
    """
    host = target == "host" or target.startswith("host-")
    if precision is None:
        if host:
            precision = target.split("-", 1)[1] if "-" in target else "double"
        else:
            precision = TARGETS[target].tick_precisions[0] if backend in TICK_BACKENDS else TARGETS[target].precision
    target = "host" if host else target
    tabled = backend == "explicit" or backend in TICK_BACKENDS
    if not tabled:
        precision, representation = "double", REPRESENTATION  # no tables: one image
    cc = _require(CC if host else CROSS_CC, "to compile the replay firmware")
    export_dir = export_tables(storage(precision), cache_dir, tables, representation) if tabled else None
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
    parts, includes = _sources(backend, export_dir, daqp, gen_dir)
    parts.append((FIRMWARE / ("platform_host.c" if host else "platform_mps2.c"), "scaffold"))
    if not host:
        parts.append((FIRMWARE / "startup.c", "scaffold"))
    sources = [src for src, _ in parts]
    defines = list(PRECISION_FLAGS[precision]) if tabled else []
    defines += TICK_DEFINES.get(backend, ())
    if backend == "daqp":
        defines.append(f'-DDAQP_BENCH_VERSION="{DAQP_VERSION}"')
    if host:
        defines.append("-DPLAT_HOST")
    flags = [*CFLAGS, *WARNINGS, *defines, *([] if host else [*TARGETS[target].cpu_flags, *TARGET_FLAGS])]
    flags += [f"-I{d}" for d in includes]
    link_extra = list(TICK_LINK.get(backend, ()))
    headers = sorted({h for d in includes for h in d.glob("*.h")})
    key = hashlib.sha256("\0".join([_version(cc), *flags, *link_extra, backend, target]).encode())
    key.update(_tree_key([*sources, *headers, FIRMWARE / "mps2.ld"]).encode())
    prefix = f"build-{target}-{backend}-" + (f"{representation}-{precision}-" if tabled else "")
    out_dir = cache_dir / f"{prefix}{key.hexdigest()[:16]}"
    exe = out_dir / ("replay" if host else "firmware.elf")
    too_large = out_dir / "too-large.txt"
    if not exe.is_file() and not too_large.is_file():
        tmp = Path(tempfile.mkdtemp(prefix="build-", dir=cache_dir))
        objs, warnings = _compile_all(cc, flags, sources, tmp, jobs)
        link = [cc, *CFLAGS]
        if not host:
            link += [*TARGETS[target].cpu_flags, *LINK_FLAGS, f"-T{FIRMWARE / 'mps2.ld'}"]
            link.append(f"-Wl,-Map={tmp / 'firmware.map'}")
        link += [*link_extra, *map(str, objs), "-lm", "-o", str(tmp / exe.name)]
        done = subprocess.run(link, capture_output=True, text=True)
        overflow = _OVERFLOW.search(done.stderr)
        if done.returncode != 0 and overflow is None:
            raise RuntimeError(f"linking {target} {backend} failed:\n{done.stderr}")
        (tmp / "warnings.txt").write_text(warnings + ("" if overflow else done.stderr))
        if overflow is not None:
            (tmp / too_large.name).write_text(overflow.group(0) + "\n")
        for obj in objs:
            obj.unlink()
        shutil.rmtree(out_dir, ignore_errors=True)
        os.replace(tmp, out_dir)
        for stale in cache_dir.glob(f"{prefix}*"):  # builds of other sources or flags
            if stale != out_dir and _is_cached_of(stale, prefix):
                shutil.rmtree(stale, ignore_errors=True)
    if too_large.is_file():
        text = too_large.read_text().strip()
        raise ImageTooLarge(f"{target} {backend} {representation} {precision}: {text}",
                            int(_OVERFLOW.search(text).group(1)))  # fmt: skip
    command = " ".join([Path(cc).name, *(f for f in flags if not f.startswith("-I")), *link_extra])
    warnings = (out_dir / "warnings.txt").read_text() if (out_dir / "warnings.txt").is_file() else ""
    names = tuple((_object_name(i, src), part) for i, (src, part) in enumerate(parts))
    return Build(path=exe, backend=backend, target=target, precision=precision, command=command, warnings=warnings,
                 representation=representation, parts=names)  # fmt: skip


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


FLASH_SECTIONS = (".vectors", ".text", ".rodata", ".ARM.exidx", ".data")
RAM_SECTIONS = (".data", ".bss")
_MAP_INPUT = re.compile(r"^ (\S+)(?:\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+))?$")
_MAP_CONTINUED = re.compile(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)$")


def link_map_sections(map_file: Path) -> list[tuple[str, str, int, str]]:
    """The input sections the linker placed (``-Wl,-Map``): ``(output section, input section, bytes,
    object)``, the object as its file name or ``archive(member)``."""
    text = map_file.read_text()
    start = text.find("Linker script and memory map")
    out, output, pending = [], None, None
    for line in text[start:].splitlines():
        if line.startswith("."):
            output, pending = line.split()[0], None
            continue
        m = _MAP_INPUT.match(line)
        if m and m.group(1).startswith((".", "COMMON")) and output is not None:
            if m.group(2) is None:
                pending = m.group(1)
            else:
                out.append((output, m.group(1), int(m.group(3), 16), Path(m.group(4)).name))
                pending = None
            continue
        m = _MAP_CONTINUED.match(line)
        if m and pending is not None:
            out.append((output, pending, int(m.group(2), 16), Path(m.group(3)).name))
        pending = None
    return out


def image_components(build: Build) -> dict[str, dict[str, int]]:
    """Flash and RAM bytes per component of a target image, from its link map.

    Components: those of :func:`_sources` ("tables", "evaluator", "tick", "tick data", "DAQP",
    "QP data", "backend", "scaffold"), "libraries" (newlib, libm, libgcc) and "other" (alignment).
    """
    parts = dict(build.parts)
    sizes = image_sizes(build.path)
    comps: dict[str, dict[str, int]] = {}
    for output, _, size, obj in link_map_sections(build.path.parent / "firmware.map"):
        part = parts.get(obj, "libraries" if "(" in obj or obj.endswith(".a") else "other")
        c = comps.setdefault(part, {"flash": 0, "ram": 0})
        c["flash"] += size if output in FLASH_SECTIONS else 0
        c["ram"] += size if output in RAM_SECTIONS else 0
    other = comps.setdefault("other", {"flash": 0, "ram": 0})
    other["flash"] += sizes["flash"] - sum(c["flash"] for c in comps.values())
    other["ram"] += sizes["ram"] - sum(c["ram"] for c in comps.values())
    return comps


REST_OF_TICK = {
    "tick": None, "tick data": None,  # every section
    "evaluator": ("uqh_empc_clip", "uqh_empc_attitude_mode", "uqh_empc_altitude_mode", "uqh_empc_rate_cell_hyst"),
    "tables": ("uqh_empc_switching_data",),
}  # fmt: skip
"""What of a tick image an online controller keeps around its QP solves: the tick, its data, the
clipping and the mode selection of ``uqh_empc.c`` and the switching data (sections by function or
array name; libm's ``fmod``, which the DAQP image does not have, besides)."""


def rest_of_tick_flash(build: Build) -> int:
    """Flash bytes of a tick image's :data:`REST_OF_TICK` (the tick without its tables and evaluator)."""
    parts, total = dict(build.parts), 0
    for output, section, size, obj in link_map_sections(build.path.parent / "firmware.map"):
        if output not in FLASH_SECTIONS:
            continue
        part = parts.get(obj)
        names = REST_OF_TICK.get(part, ())
        name = section.split(".")[2] if section.count(".") >= 2 else ""
        if names is None or name in (names or ()) or ("fmod" in obj and "(" in obj):
            total += size
    return total


# ------------------------------------------------------------------------------------------------
# runs


def run_target(build: Build, replay_file: Path, work: Path, shift: int = SHIFT, timeout: float = TIMEOUT,
               args: tuple[str, ...] = ()) -> dict:  # fmt: skip
    """Run a target image under QEMU on ``replay_file`` (``args``: the backend's arguments); return
    its outputs (see :func:`parse_outputs`)."""
    qemu = _require(QEMU, "to emulate the MPS2 boards")
    results, measures = f"results-{build.tag}.txt", f"measures-{build.tag}.txt"
    local = work / replay_file.name
    if not local.exists():
        shutil.copyfile(replay_file, local)
    argv = ["replay", local.name, results, measures, str(CALIBRATION), *args]
    cmd = [qemu, "-M", TARGETS[build.target].board, "-nographic", "-monitor", "none", "-serial", "null",
           "-icount", f"shift={shift},align=off,sleep=off",
           "-semihosting-config", "enable=on,target=native," + ",".join(f"arg={a}" for a in argv),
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


def run_host(build: Build, replay_file: Path, work: Path, args: tuple[str, ...] = ()) -> dict:
    """Run a host build on ``replay_file``; return its outputs."""
    results, measures = work / f"results-{build.tag}.txt", work / f"measures-{build.tag}.txt"
    t0 = time.perf_counter()
    _run([str(build.path), str(replay_file), str(results), str(measures), str(CALIBRATION), *args])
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


def _mode_key(row: list[str]) -> str:
    """The mode of a result row: the loop's (first-move rows), or ``<attitude>/<altitude>`` (tick rows)."""
    return f"{row[3]}/{row[4]}" if row[1] == "tick" else row[2]


def summarize(out: dict, shift: int) -> dict:
    """Instructions per job (the empty bracket subtracted) per label and per (label, mode); stacks.

    The per-job instructions and ticks are ``_instructions`` and ``_ticks`` (not for the report).
    """
    cal = [c for c, _ in out["calibration"]]
    if not cal or len(set(cal)) != 1:
        raise RuntimeError(f"the empty brackets gave different counts {cal}: the overhead is not constant")
    if out["stack_size"] and out["stack_high_water"] >= out["stack_size"]:
        raise RuntimeError(f"the stack overflowed its {out['stack_size']} bytes (STACK_SIZE in embedded/mps2.ld)")
    overhead = int(instructions(np.array(cal[:1]), shift)[0])
    ins = instructions(out["counts"], shift) - overhead
    modes = np.array([_mode_key(r) for r in out["rows"]], dtype=str)
    per_label, per_mode = {}, {}
    for label in sorted(set(out["labels"].tolist())):
        sel = out["labels"] == label
        per_label[label] = _stats(ins[sel]) | {"stack_max": int(out["stack"][sel].max())}
        for m in sorted(set(modes[sel].tolist()), key=lambda k: [int(v) for v in k.split("/")]):
            per_mode[f"{label}-{m}"] = _stats(ins[sel & (modes == m)])
    return {
        "bracket_overhead": overhead, "bracket_stack": int(out["calibration"][0][1]),
        "instructions": per_label, "per_mode": per_mode, "stack_high_water": out["stack_high_water"],
        "stack_size": out["stack_size"], "heap_used": out["heap_used"], "jobs": int(ins.size),
        "stack_per_call_max": int(out["stack"].max()) if out["stack"].size else 0,
        "qemu_seconds": out.get("seconds"), "_instructions": ins, "_ticks": out["ticks"],
    }  # fmt: skip


def per_tick(summary: dict, n_ticks: int) -> np.ndarray:
    """The instructions of each tick: the sum of its jobs' (0 for a tick without jobs)."""
    return np.bincount(summary["_ticks"], weights=summary["_instructions"], minlength=n_ticks).astype(np.int64)


def _public(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if not k.startswith("_")}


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


def tick_columns(rows, precision: str) -> dict[str, np.ndarray]:
    """The tick result rows (:func:`parse_outputs`) as arrays: ``tick``, ``status``, ``mode_att``,
    ``mode_alt``, ``region_att``, ``region_alt``, ``startup`` (int64: the attitude filter's start-up
    recursion ran) and ``U`` ((N, 4) float64 from the bits of the build's ``uqh_empc_real``)."""
    mine = [r for r in rows if r[1] == "tick"]
    ints = np.array([[int(v) for v in (r[0], *r[2:7])] for r in mine], dtype=np.int64).reshape(-1, 6)
    bits = np.array([[int(h, 16) for h in r[7:11]] for r in mine], dtype=np.uint64).reshape(-1, 4)
    U = bits.view(np.float64) if compute(precision) == "double" else bits.astype(np.uint32).view(np.float32)
    cols = dict(zip(("tick", "status", "mode_att", "mode_alt", "region_att", "region_alt"), ints.T))
    startup = np.array([int(r[11]) for r in mine], dtype=np.int64)
    return cols | {"U": U.astype(np.float64), "startup": startup}


def crosscheck_tick_python(rows, python: Any, precision: str) -> dict:
    """The host tick's commands against the numpy controller's (``uqh_empc.sim.replay.Commands`` on
    the same tables): max |dU| (overall, per input, and over each input's range) and the ticks with
    the same status, modes and law indices."""
    t = tick_columns(rows, precision)
    if len(t["tick"]) != len(python.U) or not np.array_equal(t["tick"], np.arange(len(python.U))):
        return {"ticks": int(len(t["tick"])), "error": f"{len(t['tick'])} commands for {len(python.U)} ticks"}
    dU = np.abs(t["U"] - python.U)
    spread = np.ptp(python.U, axis=0)
    same = {key: int(np.sum(t[key] == getattr(python, key)))
            for key in ("status", "mode_att", "mode_alt", "region_att", "region_alt")}  # fmt: skip
    return {"ticks": int(len(dU)), "max_abs_dU": float(dU.max()), "max_abs_dU_per_input": dU.max(axis=0).tolist(),
            "max_dU_over_range": float(np.max(dU.max(axis=0) / np.where(spread > 0, spread, 1.0))),
            "equal": same}  # fmt: skip


def build_replay_tick(precision: str, cache_dir: Path, tables: Path | None = None,
                      representation: str = REPRESENTATION) -> Path:  # fmt: skip
    """``runtime/example/replay_tick.c`` on the host, from the sources and flags of the host tick build."""
    export_dir = export_tables(storage(precision), cache_dir, tables, representation)
    sources = [ROOT / "runtime" / "example" / "replay_tick.c", ROOT / "runtime" / "uqh_empc.c",
               ROOT / "runtime" / "uqh_empc_tick.c", *sorted(export_dir.glob("uqh_empc_*.c"))]  # fmt: skip
    flags = [*CFLAGS, *PRECISION_FLAGS[precision], f"-I{ROOT / 'runtime'}", f"-I{export_dir}"]
    headers = sorted({*export_dir.glob("*.h"), *(ROOT / "runtime").glob("*.h")})
    key = hashlib.sha256("\0".join([_version(CC), *flags]).encode() + _tree_key([*sources, *headers]).encode())
    prefix = f"replay_tick-{representation}-{precision}-"
    exe = cache_dir / f"{prefix}{key.hexdigest()[:16]}"
    if not exe.is_file():
        tmp = exe.with_name(f"{exe.name}.{os.getpid()}.tmp")
        _run([_require(CC, "to compile replay_tick.c"), *flags, *map(str, sources), "-lm", "-o", str(tmp)])
        os.replace(tmp, exe)
        for stale in cache_dir.glob(f"{prefix}*"):
            if stale != exe and _is_cached_of(stale, prefix):
                stale.unlink()
    return exe


def crosscheck_replay_tick(rows, exe: Path, replay_file: Path, altitude: bool, precision: str) -> dict:
    """The host tick's commands against ``replay_tick.c``'s (:func:`build_replay_tick`) on the same
    text replay: the ticks whose status, modes, law indices or U bits differ."""
    from uqh_empc.sim.replay import read_commands

    with open(replay_file) as fh:
        done = subprocess.run([str(exe), *([] if altitude else ["--attitude-only"])], stdin=fh, capture_output=True,
                              text=True)  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"{exe} exited with {done.returncode}: {done.stderr}")
    ref, t = read_commands(done.stdout), tick_columns(rows, precision)
    if len(ref.U) != len(t["U"]):
        return {"ticks": int(len(t["U"])), "mismatches": abs(len(ref.U) - len(t["U"])), "reference_ticks": len(ref.U)}
    same = np.all(ref.U.view(np.uint64) == t["U"].view(np.uint64), axis=1)
    for key in ("status", "mode_att", "mode_alt", "region_att", "region_alt"):
        same &= getattr(ref, key) == t[key]
    return {"ticks": int(len(same)), "mismatches": int(np.sum(~same))}


# ------------------------------------------------------------------------------------------------
# the whole benchmark


def benchmark(replay: TickReplay, targets=("m7", "m4"), cache_dir: Path | None = None, shift: int = SHIFT,
              timeout: float = TIMEOUT, crosscheck: bool = True, work_dir: Path | None = None, jobs: int = 2,
              log=print, representations=(REPRESENTATION,), tables: Path | None = None) -> dict:  # fmt: skip
    """Build, run and compare everything for one recorded closed loop (see the module docstring).

    Parameters
    ----------
    replay : TickReplay
        From :func:`record_tick_replay` (with the numpy commands of every representation asked for).
    targets : sequence of str
        Keys of :data:`TARGETS`.
    representations : sequence of str
        The tables of the tick images (each core's :attr:`Target.tick_precisions`).

    Returns
    -------
    dict
        ``targets``: per target the first-move images (``sizes``, ``runs``: :func:`summarize`
        without the per-job arrays, ``bit_equal``: host results == target results byte for byte,
        ``ratios``: DAQP / explicit per loop), ``daqp_per_tick`` (both solves of each tick) and
        ``ticks``: per tick variant ``<representation>-<precision>`` the entry of
        :func:`_tick_variant`; ``crosscheck``: the host builds against the host harnesses,
        ``replay_tick.c`` and the numpy controller; the tools' versions and settings.
    """
    if not isinstance(replay, TickReplay):
        raise TypeError(f"replay must be a TickReplay (record_tick_replay); got {type(replay).__name__}")
    cache_dir = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache_dir.mkdir(parents=True, exist_ok=True)
    missing = toolchain_missing()
    if missing:
        raise RuntimeError(f"missing on PATH: {', '.join(missing)} (apt-get install gcc-arm-none-eabi "
                           "libnewlib-arm-none-eabi qemu-system-arm)")  # fmt: skip
    own = work_dir is None
    work = Path(tempfile.mkdtemp(prefix="embedded-")) if own else Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    first, n = replay.first_move, len(replay.first_move)
    altitude = bool(replay.recording.altitude)
    report: dict = {
        "scenario": replay.scenario, "seed": replay.seed, "ticks": n, "altitude": altitude,
        "evaluations": {"attitude": int(np.sum(first.mode_att > 0)), "altitude": int(np.sum(first.mode_alt > 0))},
        "clipped_ticks": {"attitude": int(first.clipped_att.sum()), "altitude": int(first.clipped_alt.sum())},
        "representation": REPRESENTATION, "tick_representations": list(representations),
        "qemu": _version(_require(QEMU, "")), "cross_compiler": _version(CROSS_CC),
        "host_compiler": _version(CC), "machine": platform.machine(), "icount_shift": shift,
        "counting": f"qemu -icount shift={shift} (2^{shift} ns of virtual time per instruction), CMSDK APB timer 0 "
                    f"at 25 MHz ({TIMER_NS} ns per tick); instructions = ticks * {TIMER_NS} / 2^{shift}, "
                    f"the empty bracket subtracted ({CALIBRATION} calibration brackets)",
        "cflags": " ".join(CFLAGS), "daqp_version": DAQP_VERSION, "daqp_tolerances": [PRIMAL_TOL, DUAL_TOL],
        "targets": {}, "crosscheck": {},
    }  # fmt: skip
    try:
        files = {"first_move": work / "replay.bin", "tick": work / "replay.txt"}
        write_replay(files["first_move"], first)
        write_tick_replay(files["tick"], replay.recording)
        tick_args = () if altitude else ("--attitude-only",)
        host_runs: dict[str, dict] = {}

        def inputs(backend: str) -> tuple[Path, tuple[str, ...]]:
            return (files["tick"], tick_args) if backend in TICK_BACKENDS else (files["first_move"], ())

        def host(backend: str, precision: str, representation: str) -> dict:
            b = build_image("host", backend, cache_dir, jobs, tables, precision, representation)
            if b.tag not in host_runs:
                file, args = inputs(backend)
                host_runs[b.tag] = run_host(b, file, work, args) | {"build": b}
            return host_runs[b.tag]

        def run(name: str, backend: str, precision: str | None = None,
                representation: str = REPRESENTATION) -> tuple[Build, dict, dict]:  # fmt: skip
            """One image on the target and (not null) on the host: (build, summary, target outputs)."""
            t0 = time.perf_counter()
            b = build_image(name, backend, cache_dir, jobs, tables, precision, representation)
            if b.warnings:
                log(b.warnings.rstrip())
            file, args = inputs(backend)
            out = run_target(b, file, work, shift, timeout, args)
            summary = summarize(out, shift) | {"backend_name": out.get("backend"), "info": out.get("info")}
            text = ""
            if backend != "null":
                h = host(backend, b.precision, b.representation)
                summary["_bit_equal"] = h["results_bytes"] == out["results_bytes"]
                summary["host_seconds"] = h["seconds"]
                text = f"; host == target: {summary['_bit_equal']}"
            log(f"  {b.tag}: built and run in {time.perf_counter() - t0:.1f} s{text}")
            return b, summary, out

        for name in targets:
            entry = _first_move_entry(name, run)
            daqp = per_tick(entry.pop("_daqp"), n)
            entry["daqp_per_tick"] = _stats(daqp)
            entry["ticks"] = {}
            for representation in representations:
                for precision in TARGETS[name].tick_precisions:
                    entry["ticks"][f"{representation}-{precision}"] = _tick_variant(
                        name, representation, precision, run, entry, daqp, n, log)
            report["targets"][name] = entry
        if crosscheck:
            report["crosscheck"] = _crosscheck(host_runs, replay, cache_dir, tables, files["tick"])
    finally:
        if own:
            shutil.rmtree(work, ignore_errors=True)
    return report


def _first_move_entry(name: str, run) -> dict:
    """The first-move images of one core (:data:`BACKENDS`); ``_daqp``: the DAQP run's summary."""
    t = TARGETS[name]
    entry = {"core": t.core, "board": t.board, "precision": t.precision, "sizes": {}, "runs": {}, "bit_equal": {},
             "compiler_flags": {}, "warnings": {}}  # fmt: skip
    for backend in BACKENDS:
        b, summary, out = run(name, backend)
        entry["sizes"][backend] = image_sizes(b.path)
        entry["compiler_flags"][backend] = b.command
        entry["warnings"][backend] = b.warnings.count("warning:")
        if backend != "null":
            entry["bit_equal"][backend] = summary["_bit_equal"]
            third = np.array([int(r[3]) for r in out["rows"]])  # status / exit flag
            if backend == "daqp":
                iters = np.array([int(r[4]) for r in out["rows"]])
                summary["exitflags"] = _tally(third)
                summary["iterations"] = {
                    lab: _stats(iters[out["labels"] == lab]) for lab in LOOPS if np.any(out["labels"] == lab)}
                entry["_daqp"] = summary
            else:
                summary["statuses"] = _tally(third)
        entry["runs"][backend] = _public(summary)
    null = entry["sizes"]["null"]
    for backend in ("explicit", "daqp"):
        s = entry["sizes"][backend]
        s["net_flash"], s["net_ram"] = s["flash"] - null["flash"], s["ram"] - null["ram"]
    entry["ratios"] = _ratios(entry)
    return entry


def _tick_variant(name: str, representation: str, precision: str, run, entry: dict, daqp: np.ndarray, n: int,
                  log) -> dict:  # fmt: skip
    """The tick images of one core, representation and precision.

    Returns
    -------
    dict
        ``sizes``, ``runs``, ``bit_equal`` per backend of :data:`TICK_BACKENDS`; ``components``
        (flash and RAM of the tick image by component); ``rest_equals_tick`` (the tick with its
        first moves replayed gave the same results, byte for byte); ``fits_code_memory``,
        ``fits_flash_2mb``; ``per_tick``: instructions per tick of the tick, the rest of the tick,
        the first moves (tick - rest), DAQP's solves and the online controller (DAQP + rest);
        ``per_tick_after_startup`` the same without the ``startup_ticks`` (the attitude filter's
        start-up covariance recursion, decision O-3);
        ``ratios``; ``online``: flash, RAM and heap of the online controller. An image too large
        for the boards gives ``fits_code_memory`` False and ``overflow_bytes`` only.
    """
    v: dict = {"representation": representation, "precision": precision, "storage": storage(precision),
               "compute": compute(precision), "sizes": {}, "runs": {}, "bit_equal": {}, "compiler_flags": {},
               "warnings": {}}  # fmt: skip
    counts, results = {}, {}
    null = entry["sizes"]["null"]
    for backend in TICK_BACKENDS:
        try:
            b, summary, out = run(name, backend, precision, representation)
        except ImageTooLarge as exc:
            log(f"  {exc}")
            return v | {"fits_code_memory": False, "fits_flash_2mb": False, "overflow_bytes": exc.overflow,
                        "flash_at_least": CODE_MEMORY + exc.overflow}  # fmt: skip
        sizes = image_sizes(b.path)
        sizes["net_flash"], sizes["net_ram"] = sizes["flash"] - null["flash"], sizes["ram"] - null["ram"]
        v["sizes"][backend] = sizes
        v["compiler_flags"][backend] = b.command
        v["warnings"][backend] = b.warnings.count("warning:")
        v["bit_equal"][backend] = summary["_bit_equal"]
        if backend == "tick":
            v["components"] = image_components(b)
            v["rest_of_tick_flash"] = rest_of_tick_flash(b)
        summary["statuses"] = _tally([int(r[2]) for r in out["rows"]])
        counts[backend] = per_tick(summary, n)
        cols = tick_columns(out["rows"], precision)
        startup = np.zeros(n, dtype=bool)
        startup[cols["tick"]] = cols["startup"] != 0
        results[backend] = out["results_bytes"]
        v["runs"][backend] = _public(summary)
    v["rest_equals_tick"] = results["tick"] == results["tick_rest"]
    v["fits_code_memory"] = True
    v["fits_flash_2mb"] = v["sizes"]["tick"]["flash"] <= FLASH_2MB
    tick, rest = counts["tick"], counts["tick_rest"]
    series = {"tick": tick, "rest": rest, "first_moves": tick - rest, "daqp": daqp, "online": daqp + rest}
    pt = {k: _stats(a) for k, a in series.items()}
    v["per_tick"] = pt
    v["startup_ticks"] = int(startup.sum())
    v["per_tick_after_startup"] = {k: _stats(a[~startup]) for k, a in series.items()}
    v["ratios"] = {f"{what}_{stat}{tail}": d[what][stat] / d["tick"][stat] if d["tick"][stat] else None
                   for tail, d in (("", pt), ("_after_startup", v["per_tick_after_startup"]))
                   for what in ("daqp", "online") for stat in ("median", "max")}  # fmt: skip
    dq, tk = entry["sizes"]["daqp"], v["sizes"]["tick"]
    v["online"] = {"net_flash": dq["net_flash"] + v["rest_of_tick_flash"], "net_ram": dq["net_ram"] + tk["net_ram"],
                   "heap_used": entry["runs"]["daqp"]["heap_used"],
                   "stack_per_call_bound": entry["runs"]["daqp"]["stack_per_call_max"]
                   + v["runs"]["tick_rest"]["stack_per_call_max"]}  # fmt: skip
    return v


def _crosscheck(host_runs: dict, replay: TickReplay, cache_dir: Path, tables: Path | None, tick_file: Path) -> dict:
    """The host builds against the host harnesses (first moves), ``replay_tick.c`` and the numpy
    controller (ticks); a check that cannot run (e.g. no valgrind headers) says why."""
    out = {}
    for tag, h in sorted(host_runs.items()):
        b = h["build"]
        try:
            if b.backend == "explicit":
                r = crosscheck_explicit(h["rows"], replay.first_move, b.precision,
                                        export_tables(storage(b.precision), cache_dir, tables))  # fmt: skip
            elif b.backend == "daqp":
                r = crosscheck_daqp(h["rows"], replay.first_move)
            else:
                exe = build_replay_tick(b.precision, cache_dir, tables, b.representation)
                r = {"replay_tick_c": crosscheck_replay_tick(h["rows"], exe, tick_file, replay.recording.altitude,
                                                             b.precision)}  # fmt: skip
                if b.representation in replay.python:
                    r["python"] = crosscheck_tick_python(h["rows"], replay.python[b.representation], b.precision)
        except RuntimeError as exc:  # e.g. no valgrind headers for the harnesses' builds
            r = {"skipped": str(exc).splitlines()[0]}
        out[tag.removeprefix('host-')] = r
    return out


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
        for key, v in e.get("ticks", {}).items():
            _format_tick(lines, e, v)
    checks = report["crosscheck"]
    first = {k: v for k, v in checks.items() if k.startswith(("explicit", "daqp"))}
    if first:
        lines.append("")
        lines.append("first-move host builds vs the host harnesses (bit for bit) and the Python loop's law indices: "
                     + "; ".join(f"{k}: {v}" for k, v in first.items()))
    for k, v in checks.items():
        if k in first:
            continue
        if "skipped" in v:
            lines.append(f"{k}: skipped ({v['skipped']})")
            continue
        rt, py = v["replay_tick_c"], v.get("python")
        text = f"{k}: vs replay_tick.c {rt['mismatches']} of {rt['ticks']} ticks differ"
        if py is not None and "error" not in py:
            eq = py["equal"]
            text += (f"; vs numpy max |dU| {py['max_abs_dU']:.3g} ({py['max_dU_over_range']:.3g} of the range), "
                     f"same modes {min(eq['mode_att'], eq['mode_alt'])}, laws {min(eq['region_att'], eq['region_alt'])}"
                     f", statuses {eq['status']} of {py['ticks']}")  # fmt: skip
        elif py is not None:
            text += f"; vs numpy: {py['error']}"
        lines.append(text)
    return "\n".join(lines)


def _format_tick(lines: list[str], e: dict, v: dict) -> None:
    """The whole-tick table of one core and variant (:func:`_tick_variant`)."""
    what = (f"whole tick, {v['representation']} tables stored in {v['storage']}, computed in {v['compute']}; "
            f"DAQP in double")  # fmt: skip
    lines.append("")
    if not v["fits_code_memory"]:
        lines.append(f"  {what}: does not fit the boards' {CODE_MEMORY // 2**20} MB code memory (overflow "
                     f"{v['overflow_bytes']:,d} bytes: flash >= {v['flash_at_least']:,d})")  # fmt: skip
        return
    st, sr = v["sizes"]["tick"], v["sizes"]["tick_rest"]
    rt, rr, dq = v["runs"]["tick"], v["runs"]["tick_rest"], e["runs"]["daqp"]
    pt, on = v["per_tick"], v["online"]
    fits = "fits" if v["fits_flash_2mb"] else "does NOT fit"
    lines.append(f"  {what}: image {st['flash']:,d} bytes of flash ({fits} 2 MB)")
    cols = ("explicit tick", "DAQP 2 solves", "rest of tick", "DAQP + rest", "DAQP/tick", "(D+r)/tick")
    lines.append(f"  {'':30s}" + "".join(f"{c:>14s}" for c in cols))

    def row(title, values, ratios=None):
        cells = "".join(f"{x:14,.0f}" if x is not None else f"{'-':>14s}" for x in values)
        if ratios is not None:
            cells += "".join(f"{x:14.2f}" if x is not None else f"{'':14s}" for x in ratios)
        lines.append(f"  {title:30s}{cells}")

    sd = e["sizes"]["daqp"]
    row("flash (net of scaffold), B", (st["net_flash"], sd["net_flash"], v["rest_of_tick_flash"], on["net_flash"]),
        (sd["net_flash"] / st["net_flash"], on["net_flash"] / st["net_flash"]))
    row("RAM .data+.bss (net), B", (st["net_ram"], sd["net_ram"], sr["net_ram"], on["net_ram"]))
    row("heap (malloc), B", (rt["heap_used"], dq["heap_used"], rr["heap_used"], on["heap_used"]))
    row("stack high-water mark, B", (rt["stack_high_water"], dq["stack_high_water"], rr["stack_high_water"], None))
    row("stack per tick (max), B", (rt["stack_per_call_max"], dq["stack_per_call_max"], rr["stack_per_call_max"],
                                    on["stack_per_call_bound"]))  # fmt: skip
    for stat in ("median", "max"):
        row(f"instructions per tick {stat}", [pt[k][stat] for k in ("tick", "daqp", "rest", "online")],
            (v["ratios"][f"daqp_{stat}"], v["ratios"][f"online_{stat}"]))
    after = v["per_tick_after_startup"]
    if after["tick"]["n"]:
        lines.append(f"  after the attitude filter's start-up ({v['startup_ticks']} start-up ticks left out):")
        for stat in ("median", "max"):
            values = [after[k][stat] for k in ("tick", "daqp", "rest", "online")]
            row(f"  instructions per tick {stat}", values, (values[1] / values[0], values[3] / values[0]))
    fm = pt["first_moves"]
    comps = ", ".join(f"{k} {c['flash']:,d}" for k, c in sorted(v["components"].items(), key=lambda kv: -kv[1]["flash"])
                      if c["flash"])  # fmt: skip
    lines.append(f"    first moves in the tick (tick - rest) median / max: {fm['median']:,.0f} / {fm['max']:,d}; "
                 f"tick statuses {rt['statuses']}")  # fmt: skip
    modes = "; ".join(f"{key.removeprefix('tick-')} {a['n']} ticks {a['median']:,.0f} / {a['max']:,d}"
                      for key, a in rt["per_mode"].items())  # fmt: skip
    lines.append(f"    tick per mode (attitude/altitude) median / max: {modes}")
    lines.append(f"    tick image flash by component: {comps}")
    lines.append(f"    host == target bit for bit: tick {v['bit_equal']['tick']}, rest {v['bit_equal']['tick_rest']}; "
                 f"rest == tick: {v['rest_equals_tick']}; QEMU {rt['qemu_seconds']:.1f} s / {rr['qemu_seconds']:.1f} s")


NUMPY_TOL = 1e-12
"""Largest |dU| of the double build (double storage and compute) from the numpy controller."""
FLOAT_RANGE_TOL = 5e-3
"""Largest |dU| of a float-storage or float build from the numpy controller, over each input's range
(the criterion of the runtime's tests of the float tick)."""


def failures(report: dict) -> list[str]:
    """What of :func:`benchmark`'s report did not pass: host != target, rest != tick, a host build
    != its reference (host harnesses, ``replay_tick.c``), the commands too far from numpy's."""
    bad = []
    for name, e in report["targets"].items():
        bad += [f"{name} {k}: host != target" for k, ok in e["bit_equal"].items() if not ok]
        for key, v in e.get("ticks", {}).items():
            bad += [f"{name} {b} {key}: host != target" for b, ok in v["bit_equal"].items() if not ok]
            if v["fits_code_memory"] and not v["rest_equals_tick"]:
                bad.append(f"{name} {key}: the tick with replayed first moves gave other results")
    for k, v in report["crosscheck"].items():
        if v.get("harness_mismatches", 0) or v.get("replay_tick_c", {}).get("mismatches", 0):
            bad.append(f"{k}: the host build differs from its reference")
        py = v.get("python")
        if py is not None:
            double = k.endswith("-double")
            if "error" in py or (py["max_abs_dU"] > NUMPY_TOL if double else py["max_dU_over_range"] > FLOAT_RANGE_TOL):
                bad.append(f"{k}: the commands differ from the numpy controller's ({py})")
    return bad


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", nargs="+", default=["S4", "S5"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ticks", type=int, default=None, help="replay only the first N ticks")
    ap.add_argument("--targets", nargs="+", choices=tuple(TARGETS), default=list(TARGETS))
    ap.add_argument("--representations", nargs="+", choices=REPRESENTATIONS, default=[REPRESENTATION],
                    help="the tables of the tick images (default: active-set)")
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
    reports, bad = [], []
    t_all = time.perf_counter()
    for name in args.scenario:
        t0 = time.perf_counter()
        replay = record_tick_replay(name, args.seed, args.ticks, representations=args.representations)
        say(f"{name}: recorded {len(replay)} ticks in {time.perf_counter() - t0:.1f} s")
        work = args.work_dir / name if args.work_dir else None
        rep = benchmark(replay, args.targets, args.cache_dir, args.shift, args.timeout, not args.no_crosscheck, work,
                        args.jobs, log=say, representations=args.representations)  # fmt: skip
        rep["seconds"] = time.perf_counter() - t0
        say(format_report(rep) + "\n")
        rep["failures"] = failures(rep)
        bad += [f"{name}: {f}" for f in rep["failures"]]
        reports.append(rep)
    verdict = "all passed" if not bad else "FAILED:\n  " + "\n  ".join(bad)
    say(f"total {time.perf_counter() - t_all:.0f} s; {verdict}")
    if args.json is not None:
        text = json.dumps({"reports": reports, "passed": not bad}, indent=1, default=_json_default)
        if str(args.json) == "-":
            print(text)
        else:
            args.json.write_text(text + "\n")
    return 0 if not bad else 1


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
