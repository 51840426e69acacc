"""Helpers of the C-runtime tests (imported by conftest.py and the test modules): compiling
and loading the runtime with ctypes, sampling, and the reference evaluators in the contract's
operation order (docs/table-format.md, "Point location")."""

from __future__ import annotations

import ctypes
import functools
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from mpt import table_contract as contract
from uqh_empc.export_c import law_scale  # noqa: F401  (re-exported for the test modules)
from uqh_empc.runtime.native import AVX_LANES_FLAGS
from uqh_empc.runtime.tableformat import LIST_LEAF

ROOT = Path(__file__).resolve().parents[2]
RUNTIME = ROOT / "runtime"
SHIM_DIR = Path(__file__).resolve().parent / "c"
SEED_TABLES = ROOT / "tables" / "seed"

SEED = 20240611
"""Base seed of every random sample of these tests."""

STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off"]
"""The flags of ARCHITECTURE.md section 6."""

MINI_CONTROLLERS = (("altitude", 1), ("attitude", 1))

PRECISIONS = {
    # name: (defines, export precision)
    "double": ([], "double"),
    "float-compute": (["-DUQH_EMPC_USE_FLOAT"], "double"),
    "float-storage": (["-DUQH_EMPC_STORAGE_FLOAT"], "float"),
    "float": (["-DUQH_EMPC_USE_FLOAT", "-DUQH_EMPC_STORAGE_FLOAT"], "float"),
    "double-lanes": (["-DUQH_EMPC_SUM_LANES=4"], "double"),
    # the four-lane sums in AVX registers (needs avx_runs), and the scalar lanes they must equal
    "double-lanes-avx": ([*AVX_LANES_FLAGS], "double"),
    "float-storage-lanes": (["-DUQH_EMPC_SUM_LANES=4", "-DUQH_EMPC_STORAGE_FLOAT"], "float"),
    "float-storage-lanes-avx": ([*AVX_LANES_FLAGS, "-DUQH_EMPC_STORAGE_FLOAT"], "float"),
}


@functools.lru_cache(maxsize=None)
def avx_runs(cc: str) -> bool:
    """Whether ``cc -mavx`` builds and this processor runs AVX code (``native.avx_lanes_runs``, once per compiler)."""
    from uqh_empc.runtime import native

    return native.avx_lanes_runs(cc)


def _compiler() -> str | None:
    return shutil.which("cc")


def _loads(path: Path):
    from uqh_empc.runtime import TableError, load_tables

    try:
        return load_tables(path)
    except (TableError, OSError, KeyError, ValueError):
        return None


def _build_mini(path: Path) -> None:
    import uqh_empc
    from uqh_empc.build import BuildSettings, _manifest, build_controller
    from uqh_empc.runtime import tableformat as fmt
    from uqh_empc.tables import npz_bytes, write_table_set

    cfg = uqh_empc.seed_config()
    settings = BuildSettings(check_samples=0)
    builds = [build_controller(cfg, loop, mode, settings) for loop, mode in MINI_CONTROLLERS]
    files = [(fmt.data_file_name(b.loop, b.mode), npz_bytes(b.arrays)) for b in builds]
    write_table_set(path, _manifest(cfg, settings, builds), files)  # atomic: concurrent runs never see half a set


def data_sources(path: Path) -> list[str]:
    """The exported .c files of an export directory."""
    return sorted(str(p) for p in path.glob("uqh_empc_*.c"))


def run(cmd: list[str], **kwargs) -> subprocess.CompletedProcess:
    """Run a command; fail the test with its output when it fails."""
    proc = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    if proc.returncode != 0:
        pytest.fail(f"{' '.join(map(str, cmd))} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
    return proc


FIELDS = ("N_THETA N_U N_LAWS N_TREE_HP N_NODES TREE_DEPTH N_LISTS N_HYPERPLANES N_REGIONS LEN_CENTER LEN_LAWS "
          "LEN_TREE_HP LEN_NODES LEN_LIST_OFFSETS LEN_LIST_REGIONS LEN_HYPERPLANES LEN_REGION_OFFSETS LEN_REGION_ROWS "
          "LEN_REGION_LAW LEN_LIST_ROWS LEN_TREE_AXIS LAW_OFFSET NODE_HP NODE_NEXT LIST_OFFSETS LIST_REGIONS "
          "LIST_ROW_OFFSETS LIST_ROWS REGION_OFFSETS REGION_ROWS TREE_AXIS REGION_LAW "
          "BOX_TOL LIST_TOL CENTER INV_SCALE THETA_LO THETA_HI LAWS TREE_HP HYPERPLANES").split()  # fmt: skip
"""The field codes of tests/runtime/c/test_shim.h, in order (``FIELD[name]`` is the code)."""
FIELD = {name: code for code, name in enumerate(FIELDS)}


@dataclass
class CLib:
    """The runtime + exported tables + test shim as a ctypes library."""

    name: str
    lib: ctypes.CDLL
    path: Path

    def controller(self, loop: str, mode: int) -> int:
        ptr = self.lib.shim_controller(0 if loop == "attitude" else 1, mode)
        assert ptr, f"{loop}-{mode} missing from the exported tables"
        return ptr

    def evaluate(self, desc: int, theta: np.ndarray, n_u: int):
        """Batch through the C runtime: (result (P,) int64, du0 (P, n_u) NaN on failure, laws (P, n_u), region (P,)),
        ``result`` the law index or the negated status (``shim_eval``), ``region`` from ``uqh_empc_region``."""
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        P, n = theta.shape
        du0 = np.full((P, n_u), np.nan)
        laws = np.full((P, n_u), -1, dtype=np.int32)
        result = np.empty(P, dtype=np.int64)
        region = np.empty(P, dtype=np.int32)
        self.lib.shim_batch(desc, P, n, n_u, theta.ctypes.data, du0.ctypes.data, laws.ctypes.data, result.ctypes.data,
                            region.ctypes.data)  # fmt: skip
        return result, du0, laws, region


def _declare(lib: ctypes.CDLL) -> None:
    p, i, d, i64 = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_int64
    sigs = {
        "shim_real_size": (i, []),
        "shim_store_size": (i, []),
        "shim_field_count": (i, []),
        "shim_controller": (p, [i, i]),
        "shim_sha256": (ctypes.c_char_p, []),
        "shim_eval": (i64, [p, p, i, p, p]),
        "shim_region": (i, [p, p, i]),
        "shim_batch": (None, [p, i, i, i, p, p, p, p, p]),
        "shim_clip": (i, [p, p, i, p, p]),
        "shim_attitude_mode": (i, [d, d, i]),
        "shim_altitude_mode": (i, [d, d, i]),
        "shim_attitude_mode_with": (i, [p, d, d, i]),
        "shim_altitude_mode_with": (i, [p, d, d, i]),
        "shim_switching_size": (i, []),
        "shim_clone_new": (p, [p]),
        "shim_clone_free": (None, [p]),
        "shim_clone_descriptor": (p, [p]),
        "shim_clone_length": (i, [p, i]),
        "shim_get_int": (ctypes.c_int32, [p, i]),
        "shim_clone_set_int": (i, [p, i, i, ctypes.c_int32]),
        "shim_clone_set_real": (i, [p, i, i, d]),
        "shim_clone_set_null": (i, [p, i]),
        "shim_clone_set_masks": (None, [p, p]),
        "uqh_empc_evaluate": (i, [p, p, p, p, p]),
        "uqh_empc_region": (i, [p, p]),
        "uqh_empc_check": (i, [p]),
        "uqh_empc_worst_case_tests": (i, [p]),
    }
    for name, (restype, argtypes) in sigs.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    assert lib.shim_field_count() == len(FIELDS), "FIELDS does not mirror test_shim.h"


def compile_library(cc: str, export_dir: Path, out: Path, defines: list[str], extra: list[str] = ()) -> Path:
    """Compile runtime + exported tables + test shim into a shared library with the strict flags."""
    cmd = [cc, *STRICT, "-O2", "-fPIC", "-shared", *defines, *extra, f"-I{RUNTIME}", f"-I{export_dir}", f"-I{SHIM_DIR}",
           str(RUNTIME / "uqh_empc.c"), str(SHIM_DIR / "test_shim.c"), *data_sources(export_dir), "-o", str(out)]  # fmt: skip
    run(cmd)
    return out


def sample_box(table, rng: np.random.Generator, count: int) -> np.ndarray:
    """Uniform parameters in the box of a controller."""
    lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
    return lo + (hi - lo) * rng.uniform(size=(count, lo.size))


def python_env(**extra: str) -> dict[str, str]:
    """The environment for a Python subprocess of the installed package."""
    env = dict(os.environ)
    env.update(extra)
    return env


PYTHON = sys.executable


def radix(table) -> np.ndarray:
    """Mixed-radix weights of the per-output laws in the law index."""
    counts = np.diff(table.arrays["law_offsets"])
    return np.concatenate([[1], np.cumprod(counts[:-1])]).astype(np.int64)


# -- the contract in its operation order (docs/table-format.md, "Point location") ----------


def lane_sum(terms: list, lanes: int = 1):
    """The C runtime's sum of the products ``terms`` (Python floats or elementwise numpy arrays):
    left to right (``lanes`` 1, the contract), or as a build with ``UQH_EMPC_SUM_LANES=4`` sums
    (``lanes`` 4): lane k the terms i = k mod 4 left to right, then (s0 + s1) + (s2 + s3); fewer
    than 4 terms left to right."""
    if lanes == 1 or len(terms) < 4:
        s = terms[0]
        for x in terms[1:]:
            s = s + x
        return s
    assert lanes == 4, lanes
    s = list(terms[:4])
    for i in range(4, len(terms)):
        s[i % 4] = s[i % 4] + terms[i]
    return (s[0] + s[1]) + (s[2] + s[3])


def reference_scalar(table, theta, lanes: int = 1) -> tuple[int, list[float], list[int], int]:
    """The contract's point location for one parameter, in Python floats, operation for operation
    (the sums as :func:`lane_sum` with ``lanes``).

    Returns (law index or negated status, du0, per-output laws, region (-1 on failure)).
    """
    a = table.arrays
    n = table.n_theta
    theta = [float(x) for x in theta]
    if not all(x - x == 0.0 for x in theta):
        return -3, [], [], -1
    t = [(theta[i] - c) * s for i, (c, s) in enumerate(zip(a["center"].tolist(), a["inv_scale"].tolist()))]
    limit = 1.0 + table.box_tolerance
    if any(not (-limit <= x <= limit) for x in t):
        return -2, [], [], -1
    d = table.domain  # the fundamental domain: the lexicographically largest image of t (exact)
    e = contract.canonical_element(np.array(t), d.keys, d.theta_perm, d.theta_sign)
    t = [float(d.theta_sign[e, i]) * t[int(d.theta_perm[e, i])] for i in range(n)]

    def dot(row: list[float]) -> float:
        return lane_sum([row[i] * t[i] for i in range(n)], lanes)

    def worst(e: int) -> float:  # the largest violation of the rows list entry e tests
        r, mask = int(a["list_regions"][e]), int(a["list_masks"][e])
        v = []
        for i, ref in enumerate(a["region_rows"][a["region_offsets"][r] : a["region_offsets"][r + 1]].tolist()):
            if i < 32 and not (mask >> i) & 1:
                continue  # a row the entry does not test
            row = a["hyperplanes"][abs(ref) - 1].tolist()
            v.append(dot(row) - row[n] if ref > 0 else row[n] - dot(row))
        return max(v, default=-math.inf)

    k = 0
    for _ in range(int(a["tree_depth"][0])):
        h = int(a["node_hp"][k])
        if h < 0:
            break
        row = a["tree_hp"][h].tolist()
        k = int(a["node_next"][k]) + (0 if dot(row) <= row[n] else 1)
    if int(a["node_hp"][k]) >= 0:
        return -4, [], [], -1
    region = int(a["node_next"][k])
    if int(a["node_hp"][k]) == LIST_LEAF:
        g = region
        entries = range(int(a["list_offsets"][g]), int(a["list_offsets"][g + 1]))
        held = [e for e in entries if worst(e) <= table.list_tolerance]
        region = int(a["list_regions"][held[0] if held else min(entries, key=worst)])  # min: the first of ties
    du0, laws = [], []
    for j in range(table.n_u):
        law = int(a["region_law"][region, j])
        row = a["laws"][int(a["law_offsets"][j]) + law].tolist()
        du0.append(dot(row) + row[n])
        laws.append(law)
    back = [0.0] * table.n_u  # the move at t before the domain map: du0[u_perm[j]] = u_sign[j] * du0_D[j]
    for j in range(table.n_u):
        back[int(d.u_perm[e, j])] = float(d.u_sign[e, j]) * du0[j]
    index = int(np.dot(laws, radix(table)))
    return (index * d.order + e if d.order > 1 else index), back, laws, region


def _dot_gather(M: np.ndarray, rows: np.ndarray, t: np.ndarray, points: np.ndarray, lanes: int) -> np.ndarray:
    """``sum_i M[rows, i] * t[points, i]`` as :func:`lane_sum` (elementwise numpy: the C roundings)."""
    return lane_sum([M[rows, i] * t[points, i] for i in range(t.shape[1])], lanes)


def _segments(starts: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For segments [starts, starts + counts): (segment of each element, element index)."""
    seg = np.repeat(np.arange(starts.size), counts)
    first = np.cumsum(counts) - counts
    return seg, starts[seg] + np.arange(seg.size) - first[seg]


def _pick_lists(table, t: np.ndarray, lists: np.ndarray, lanes: int) -> tuple[np.ndarray, np.ndarray]:
    """Region and decision margin of the list leaves ``lists`` (P,) at ``t`` (P, n), vectorised.

    Margin: the smallest |largest violation - list tolerance| of the regions checked up to the
    one holding t (0 when none holds: pass 2)."""
    a = table.arrays
    tol = table.list_tolerance
    lo = a["list_offsets"][lists]
    length = a["list_offsets"][lists + 1] - lo
    chosen = np.full(lists.size, -1, dtype=np.int64)
    margin = np.full(lists.size, np.inf)
    least_v = np.full(lists.size, np.inf)
    least_r = a["list_regions"][lo].astype(np.int64)
    live = np.arange(lists.size)
    rank = 0
    while live.size:  # rank by rank, each only for the points no earlier candidate holds
        live = live[length[live] > rank]
        if not live.size:
            break
        cand = a["list_regions"][lo[live] + rank].astype(np.int64)
        r0 = a["region_offsets"][cand]
        pair, q = _segments(r0, a["region_offsets"][cand + 1] - r0)  # one element per (point, region row)
        ref = a["region_rows"][q].astype(np.int64)
        h = np.abs(ref) - 1
        s = _dot_gather(a["hyperplanes"], h, t, live[pair], lanes)
        b = a["hyperplanes"][h, -1]
        v = np.where(ref > 0, s - b, b - s)
        local = q - r0[pair]  # the row's index in its region: tested if >= 32 or its mask bit is set
        mask = a["list_masks"][lo[live] + rank][pair]
        v[(local < 32) & ((mask >> np.minimum(local, 31).astype(np.uint32)) & np.uint32(1) == 0)] = -np.inf
        worst = np.full(cand.size, -np.inf)
        np.maximum.at(worst, pair, v)
        margin[live] = np.minimum(margin[live], np.abs(worst - tol))
        held = worst <= tol
        chosen[live[held]] = cand[held]
        better = worst < least_v[live]  # strict: the first of ties stays
        least_v[live[better]] = worst[better]
        least_r[live[better]] = cand[better]
        live = live[~held]
        rank += 1
    none = chosen < 0  # pass 2: the least violated, margin 0
    chosen[none] = least_r[none]
    margin[none] = 0.0
    return chosen, margin


def reference_ordered(table, theta: np.ndarray, chunk: int = 20_000, lanes: int = 1):
    """:func:`reference_scalar` vectorised over a batch (elementwise numpy: the same roundings).

    Returns (result (P,), du0 (P, u) NaN on failure, laws (P, u), region (P,), margin (P,)),
    ``margin`` the smallest margin of the point location's decisions: |a't - c| of the splits
    on the path and, at a list leaf, that of :func:`_pick_lists` (inf when there is none).
    """
    if hasattr(table, "representative"):  # a mapped mode: its representative's at T^-1 theta, du0 mapped by P
        theta = np.asarray(theta, dtype=np.float64)
        rep = np.empty_like(theta)
        rep[:, table.theta_perm[0]] = theta * table.theta_sign[0]
        result, du0, laws, region, margin = reference_ordered(table.representative, rep, chunk, lanes)
        return result, du0[:, table.u_perm[0]] * table.u_sign[0], laws, region, margin
    a = table.arrays
    theta = np.asarray(theta, dtype=np.float64)
    P, n = theta.shape
    u = table.n_u
    result = np.zeros(P, dtype=np.int64)
    du0 = np.full((P, u), np.nan)
    laws = np.full((P, u), -1, dtype=np.int64)
    region = np.full(P, -1, dtype=np.int64)
    margin = np.full(P, np.inf)
    finite = np.all(np.isfinite(theta), axis=1)
    t = (np.where(finite[:, None], theta, 0.0) - a["center"]) * a["inv_scale"]
    limit = 1.0 + table.box_tolerance
    inside = finite & np.all((t <= limit) & (t >= -limit), axis=1)
    result[~finite] = -3
    result[finite & ~inside] = -2
    ok = np.flatnonzero(inside)
    tt, element = table.domain.into(t[ok])  # the exact map into the fundamental domain
    node = np.zeros(ok.size, dtype=np.int64)
    for _ in range(int(a["tree_depth"][0])):
        h = a["node_hp"][node].astype(np.int64)
        live = np.flatnonzero(h >= 0)
        if live.size == 0:
            break
        s = _dot_gather(a["tree_hp"], h[live], tt, live, lanes)
        c = a["tree_hp"][h[live], n]
        margin[ok[live]] = np.minimum(margin[ok[live]], np.abs(s - c))
        node[live] = a["node_next"][node[live]] + np.where(s <= c, 0, 1)
    assert np.all(a["node_hp"][node] < 0)
    reg = a["node_next"][node].astype(np.int64)
    at_list = np.flatnonzero(a["node_hp"][node] == LIST_LEAF)
    for k in range(0, at_list.size, chunk):
        idx = at_list[k : k + chunk]
        reg[idx], m = _pick_lists(table, tt[idx], reg[idx], lanes)
        margin[ok[idx]] = np.minimum(margin[ok[idx]], m)
    region[ok] = reg
    all_points = np.arange(ok.size)
    for j in range(u):
        law = a["region_law"][reg, j].astype(np.int64)
        rows = a["law_offsets"][j] + law
        du0[ok, j] = _dot_gather(a["laws"], rows, tt, all_points, lanes) + a["laws"][rows, n]
        laws[ok, j] = law
    result[ok] = laws[ok] @ radix(table)
    d = table.domain
    if d.order > 1:
        du0[ok] = d.back(du0[ok], element)
        result[ok] = result[ok] * d.order + element
    return result, du0, laws, region, margin
