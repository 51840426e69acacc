"""The native fast path: single evaluations through the C runtime (``runtime/uqh_empc.c``).

A tree walk for one parameter costs well under a microsecond in C but tens of microseconds
through numpy's per-call overhead, so :meth:`TableSet.first_move` / :meth:`TableSet.evaluate`
on one parameter call the C evaluator. On first use this module compiles
``uqh_empc.c`` (double compute, double storage) and a small layout shim with the system C
compiler (``$CC``, else ``cc``) into a per-user cache directory (``$UQH_EMPC_CACHE_DIR``,
else ``$XDG_CACHE_HOME/uqh-empc``, else ``~/.cache/uqh-empc``), keyed by the hash of the
sources, the flags and the compiler; the library is written to a temporary file and
renamed into place, so concurrent first uses never load a half-written file. Descriptors
point at the loaded float arrays (no copy) and at int32 copies of the int64 offsets.
Single calls keep the GIL (a GIL round trip would cost more than the walk); batches go
through a second, GIL-releasing handle and a large one is split over threads
(:mod:`uqh_empc.runtime.batch_threads`, ``$UQH_EMPC_THREADS``).

Without a compiler (or with ``UQH_EMPC_NATIVE=0``) nothing is compiled and the callers use
the numpy evaluator, which gives the same results: the same region and law, and ``du0`` equal
to rounding (the C sums run left to right as in the contract; numpy's ``einsum`` and ``@`` may
sum in another order, so a parameter within rounding of a split or a facet may, in principle,
take the neighbouring region, whose law agrees there). Stdlib ``ctypes`` and numpy only; imported lazily by :mod:`uqh_empc.runtime.tables`.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from uqh_empc.runtime import batch_threads, tick_layout

__all__ = [
    "descriptor_dims",
    "MAX_ELEMENTS",
    "ENV_SWITCH",
    "RUNTIME_FILES",
    "ENV_CACHE",
    "MAX_THETA",
    "MAX_OUTPUTS",
    "NativeEvaluator",
    "available",
    "unavailable_reason",
    "evaluator",
    "library_path",
    "source_dir",
    "cache_dir",
]

RUNTIME_FILES = ("uqh_empc.h", "uqh_empc.c", "uqh_empc_tick.h", "uqh_empc_tick.c")
"""The C runtime's sources: the evaluator and the controller tick (``runtime/``; in a wheel ``uqh_empc/runtime/_c``)."""
_RUNTIME_SOURCES = tuple(name for name in RUNTIME_FILES if name.endswith(".c"))

ENV_SWITCH = "UQH_EMPC_NATIVE"
"""``UQH_EMPC_NATIVE=0`` forces the numpy path."""
ENV_CACHE = "UQH_EMPC_CACHE_DIR"
"""Directory of the compiled library (default: the XDG cache)."""

MAX_THETA = 16
MAX_OUTPUTS = 4
"""``UQH_EMPC_MAX_THETA`` / ``UQH_EMPC_MAX_OUTPUTS`` of the compiled runtime (the header defaults)."""

CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

_INTS = ("n_theta", "n_u", "n_laws", "n_tree_hp", "n_nodes", "tree_depth", "n_lists", "n_hyperplanes", "n_regions",
         "len_center", "len_laws", "len_tree_hp", "len_nodes", "len_list_offsets", "len_list_regions",
         "len_hyperplanes", "len_region_offsets", "len_region_rows", "len_region_law", "len_list_rows",
         "len_tree_axis")  # fmt: skip
_POINTERS = ("center", "inv_scale", "theta_lo", "theta_hi", "laws", "tree_hp", "tree_axis", "node_hp", "node_next",
             "list_offsets", "list_regions", "list_masks", "list_row_offsets", "list_rows", "hyperplanes",
             "region_offsets", "region_rows", "region_law")  # fmt: skip
"""The int32 dimensions and lengths, and the arrays, of ``uqh_empc_controller`` in its field order."""
_KKT_INTS = ("representation", "n_rows", "n_sets", "len_set_rows")
_KKT_POINTERS = ("region_sets", "set_offsets", "set_rows", "list_regions16", "list_row_masks", "kkt_r", "kkt_m",
                 "kkt_k", "kkt_z", "kkt_scale")  # fmt: skip
"""The active-set fields (runtime 6.0), in field order."""
_POINTER_DTYPES = {"list_masks": np.uint32, "set_rows": np.uint8, "list_regions16": np.uint16, "list_row_masks": np.uint64}
"""The arrays that are not int32 or float64 in the descriptor."""
MAX_ELEMENTS = 16
"""``UQH_EMPC_MAX_ELEMENTS`` of the compiled runtime (the header default)."""


class _Element(ctypes.Structure):
    """ctypes mirror of ``uqh_empc_element``."""

    _fields_ = [("perm", ctypes.c_int8 * MAX_THETA), ("sign", ctypes.c_int8 * MAX_THETA),
                ("u_perm", ctypes.c_int8 * MAX_OUTPUTS), ("u_sign", ctypes.c_int8 * MAX_OUTPUTS)]  # fmt: skip


class _Controller(ctypes.Structure):
    """ctypes mirror of ``uqh_empc_controller`` (double storage, double compute)."""

    _fields_ = (
        [(name, ctypes.c_int32) for name in _INTS]
        + [("box_tol", ctypes.c_double), ("list_tol", ctypes.c_double)]
        + [(name, ctypes.c_void_p) for name in _POINTERS]
        + [("law_offsets", ctypes.c_int32 * (MAX_OUTPUTS + 1))]
        + [(name, ctypes.c_int32) for name in _KKT_INTS]
        + [("kkt_tol", ctypes.c_double)]
        + [(name, ctypes.c_void_p) for name in _KKT_POINTERS]
        + [("n_elements", ctypes.c_int32), ("n_keys", ctypes.c_int32), ("keys", ctypes.c_int8 * MAX_THETA),
           ("elements", ctypes.c_void_p), ("representative", ctypes.c_void_p), ("image", _Element)]
    )


_FIELDS = len(_Controller._fields_)


class _Frame(ctypes.Structure):
    """ctypes mirror of the shim's ``uqh_empc_native_frame`` (one per thread and controller)."""

    _fields_ = [("c", ctypes.c_void_p), ("du0", ctypes.c_double * MAX_OUTPUTS), ("law", ctypes.c_int64)]

# Reports the C layouts of uqh_empc_controller and of the single call's frame, so that the ctypes
# mirrors are checked, not trusted.
_LAYOUT = _FIELDS + 7  # the controller's field offsets, four limits, the frame's two offsets and size
_SHIM = f"""
#include <math.h>
#include <stddef.h>
#include <string.h>
#include "uqh_empc.h"

/* The Python single call's per-thread frame: the controller, then du0 and the law index. */
typedef struct {{
    const uqh_empc_controller *c;
    double du0[UQH_EMPC_MAX_OUTPUTS];
    int64_t law; /* -1 unless OK */
}} uqh_empc_native_frame;

size_t uqh_empc_native_layout(size_t *offsets, size_t n)
{{
    const size_t o[{_LAYOUT}] = {{
        {", ".join(f"offsetof(uqh_empc_controller, {name})" for name, _ in _Controller._fields_)},
        (size_t)UQH_EMPC_MAX_THETA, (size_t)UQH_EMPC_MAX_OUTPUTS, (size_t)UQH_EMPC_MAX_ELEMENTS,
        sizeof(uqh_empc_element), offsetof(uqh_empc_native_frame, du0),
        offsetof(uqh_empc_native_frame, law), sizeof(uqh_empc_native_frame)}};
    size_t i;
    for (i = 0; i < n && i < {_LAYOUT}; ++i) {{
        offsets[i] = o[i];
    }}
    return sizeof(uqh_empc_controller);
}}

/* One parameter for the Python single call, with as few ctypes arguments as possible (each
 * costs about 0.1 us): the results in the frame; OK (0) or the negated status. */
int uqh_empc_native_one(uqh_empc_native_frame *f, const double *theta)
{{
    int64_t index = -1;
    const int r = uqh_empc_evaluate(f->c, theta, f->du0, NULL, &index);
    f->law = index;
    return r;
}}

/* A batch of n parameters (row-major, n_theta each) in one call: du0 (n x n_u; NaN unless OK),
 * the status of each (uqh_empc_status values) and its law index (-1 unless OK). */
void uqh_empc_native_batch(const uqh_empc_controller *c, long long n, const double *theta, double *du0,
                           signed char *status, long long *law)
{{
    const int n_theta = c->n_theta, n_u = c->n_u;
    long long p;
    int j;
    for (p = 0; p < n; ++p) {{
        int64_t index = -1;
        double *out = du0 + (size_t)p * (size_t)n_u;
        int r = uqh_empc_evaluate(c, theta + (size_t)p * (size_t)n_theta, out, NULL, &index);
        status[p] = (signed char)(r == 0 ? 0 : -r);
        law[p] = r == 0 ? (long long)index : -1;
        if (r != 0) {{
            for (j = 0; j < n_u; ++j) {{
                out[j] = NAN; /* a macro: no libm */
            }}
        }}
    }}
}}
"""


_lock = threading.Lock()
_state: dict[str, Any] = {}  # "lib" (ctypes library) or "reason" (why there is none)


def source_dir() -> Path | None:
    """Directory holding ``uqh_empc.c`` and ``uqh_empc.h``: inside the installed package
    (a wheel carries them in ``uqh_empc/runtime/_c``), else the repository's ``runtime/``."""
    try:
        packaged = resources.files("uqh_empc.runtime") / "_c"
        if packaged.is_dir() and all((packaged / name).is_file() for name in RUNTIME_FILES):
            return Path(str(packaged))
    except (ModuleNotFoundError, OSError, TypeError):  # pragma: no cover - exotic loaders
        pass
    repo = Path(__file__).resolve().parents[3] / "runtime"
    if all((repo / name).is_file() for name in RUNTIME_FILES):
        return repo
    return None


def cache_dir() -> Path:
    """Where the compiled library is kept."""
    explicit = os.environ.get(ENV_CACHE)
    if explicit:
        return Path(explicit)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg else Path.home() / ".cache"
    return base / "uqh-empc"


def _compiler() -> str | None:
    return shutil.which(os.environ.get("CC") or "cc")


AVX_LANES_FLAGS = ("-DUQH_EMPC_SUM_LANES=4", "-mavx")
"""The build of the C runtime with the four-lane sums in AVX registers (decision R-5)."""
_AVX_PROBE = """#include <immintrin.h>
int main(void)
{
    volatile double x = 1.0;
    __m256d v = _mm256_set1_pd(x);
    v = _mm256_hadd_pd(_mm256_mul_pd(v, v), v);
    return _mm256_movemask_pd(v) == 0 && _mm_cvtsd_f64(_mm256_castpd256_pd128(v)) == 2.0 ? 0 : 1;
}
"""


def avx_lanes_runs(cc: str | None = None) -> bool:
    """Whether the C compiler ``cc`` (default ``$CC``, else ``cc``) builds with :data:`AVX_LANES_FLAGS`
    and this processor runs AVX code: a probe program is compiled and run in a temporary directory.

    Returns
    -------
    bool
        False without a compiler, for a compiler that cannot target AVX (not x86) or a processor
        without AVX (the probe stops on an illegal instruction).
    """
    cc = cc or _compiler()
    if cc is None:
        return False
    with tempfile.TemporaryDirectory(prefix="uqh-empc-avx-") as tmp:
        src, exe = Path(tmp) / "probe.c", Path(tmp) / "probe"
        src.write_text(_AVX_PROBE, encoding="ascii")
        try:
            built = subprocess.run([cc, "-std=c99", *AVX_LANES_FLAGS, str(src), "-o", str(exe)], capture_output=True, timeout=60)
            return built.returncode == 0 and subprocess.run([str(exe)], capture_output=True, timeout=60).returncode == 0
        except (OSError, subprocess.SubprocessError):
            return False


def _suffix() -> str:
    return ".dll" if sys.platform == "win32" else ".dylib" if sys.platform == "darwin" else ".so"


def library_path() -> Path | None:
    """Path of the compiled library for the current sources and compiler (None without either)."""
    src, cc = source_dir(), _compiler()
    if src is None or cc is None:
        return None
    digest = hashlib.sha256()
    for part in (*((src / name).read_bytes() for name in RUNTIME_FILES), _SHIM.encode(), tick_layout.SHIM.encode(),
                 " ".join(CFLAGS).encode(), cc.encode(), sys.platform.encode(), str(ctypes.sizeof(ctypes.c_void_p)).encode()):  # fmt: skip
        digest.update(hashlib.sha256(part).digest())
    return cache_dir() / f"libuqh_empc-{digest.hexdigest()[:20]}{_suffix()}"


def _compile(target: Path, src: Path, cc: str) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        shim, tick_shim = Path(tmp) / "uqh_empc_native_shim.c", Path(tmp) / "uqh_empc_native_tick_shim.c"
        shim.write_text(_SHIM, encoding="ascii")
        tick_shim.write_text(tick_layout.SHIM, encoding="ascii")
        out = Path(tmp) / f"lib{_suffix()}"
        sources = [str(src / name) for name in _RUNTIME_SOURCES]
        cmd = [cc, *CFLAGS, f"-I{src}", *sources, str(shim), str(tick_shim), "-o", str(out), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0 or not out.is_file():
            raise OSError(f"{' '.join(cmd)} failed: {(proc.stderr or proc.stdout).strip()[:500]}")
        os.replace(out, target)  # atomic: a concurrent loader sees the old file or the new one


def _load() -> ctypes.CDLL:
    src, cc = source_dir(), _compiler()
    if src is None:
        raise OSError(f"the C runtime sources ({', '.join(RUNTIME_FILES)}) are not installed")
    if cc is None:
        raise OSError(f"no C compiler ({os.environ.get('CC') or 'cc'}) on PATH")
    target = library_path()
    assert target is not None
    if not target.is_file():
        _compile(target, src, cc)
    try:
        lib = ctypes.PyDLL(str(target))  # keeps the GIL: the call is far shorter than a GIL round trip
    except OSError:  # a damaged cache entry: build it again, once
        _compile(target, src, cc)
        lib = ctypes.PyDLL(str(target))
    lib.uqh_empc_native_layout.restype = ctypes.c_size_t
    lib.uqh_empc_native_layout.argtypes = [ctypes.POINTER(ctypes.c_size_t), ctypes.c_size_t]
    offsets = (ctypes.c_size_t * _LAYOUT)()
    size = lib.uqh_empc_native_layout(offsets, _LAYOUT)
    mirror = [getattr(_Controller, name).offset for name, _ in _Controller._fields_]
    frame = [_Frame.du0.offset, _Frame.law.offset, ctypes.sizeof(_Frame)]
    limits = [MAX_THETA, MAX_OUTPUTS, MAX_ELEMENTS, ctypes.sizeof(_Element)]
    if size != ctypes.sizeof(_Controller) or list(offsets) != [*mirror, *limits, *frame]:
        raise OSError(f"{target}: the C descriptor or frame layout does not match the ctypes mirrors")
    tick_layout.check(lib)
    # int uqh_empc_native_one(frame, theta): OK (0) or the negated status; called without argument
    # conversion (with ctypes objects and bytes only): faster than declared argtypes
    lib.uqh_empc_native_one.restype = ctypes.c_int
    # the batch through a second handle of the same library, a CDLL: its calls release the GIL,
    # so the shares of a large batch run at once (batch_threads); the dlopen is shared
    batch = ctypes.CDLL(str(target)).uqh_empc_native_batch
    batch.restype = None
    batch.argtypes = [ctypes.c_void_p, ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                      ctypes.c_void_p]  # fmt: skip
    _state["batch"] = batch
    return lib


def _library() -> ctypes.CDLL | None:
    if "lib" in _state or "reason" in _state:
        return _state.get("lib")
    with _lock:
        if "lib" in _state or "reason" in _state:
            return _state.get("lib")
        if os.environ.get(ENV_SWITCH, "1").strip().lower() in ("0", "false", "no", "off"):
            _state["reason"] = f"disabled by {ENV_SWITCH}={os.environ[ENV_SWITCH]}"
            return None
        try:
            _state["lib"] = _load()
        except (OSError, subprocess.SubprocessError, ValueError) as exc:
            _state["reason"] = str(exc)
            return None
        return _state["lib"]


def available() -> bool:
    """Whether the native path is in use (compiling it on the first call)."""
    return _library() is not None


def unavailable_reason() -> str | None:
    """Why the numpy path is used (None when the native path is available)."""
    _library()
    return _state.get("reason")


def _reset() -> None:
    """Forget the loaded library and the decision (for tests)."""
    with _lock:
        _state.clear()


def _active_set_dims(table: Any) -> dict[str, int]:
    """The int32 dimensions and array lengths of an active-set table's descriptor, by field name."""
    a = table.arrays
    n_nodes = a["node_hp"].shape[0]
    return {
        "n_theta": table.n_theta, "n_u": table.n_u, "n_tree_hp": a["tree_hp"].shape[0], "n_nodes": n_nodes,
        "tree_depth": int(a["tree_depth"][0]), "n_lists": a["list_offsets"].shape[0] - 1,
        "n_regions": a["region_sets"].shape[0] - 1, "len_center": table.n_theta, "len_tree_hp": int(a["tree_hp"].size),
        "len_nodes": n_nodes, "len_list_offsets": a["list_offsets"].shape[0], "len_list_regions": a["list_regions"].shape[0],
        "len_region_offsets": a["region_sets"].shape[0], "len_tree_axis": a["tree_hp"].shape[0],
        "representation": 1, "n_rows": a["kkt_r"].shape[0], "n_sets": a["set_offsets"].shape[0] - 1,
        "len_set_rows": a["set_rows"].shape[0],
    }  # fmt: skip


def descriptor_dims(table: Any, len_list_rows: int) -> dict[str, int]:
    """The int32 dimensions and array lengths of a controller's ``uqh_empc_controller``, by field name.

    Parameters
    ----------
    table : ControllerTable
    len_list_rows : int
        Entries of the resolved list rows (``list_rows``: :meth:`ControllerTable.entry_row_refs`),
        0 for a descriptor without them (the compact layout).

    Returns
    -------
    dict
        ``n_theta``, ``n_u``, ..., ``len_list_rows``, ``len_tree_axis``: every int32 field, in the
        field order (the axis marks of :meth:`ControllerTable.tree_axes` are always given).
    """
    a = table.arrays
    dims = {
        "n_theta": table.n_theta, "n_u": table.n_u, "n_laws": a["laws"].shape[0], "n_tree_hp": a["tree_hp"].shape[0],
        "n_nodes": a["node_hp"].shape[0], "tree_depth": int(a["tree_depth"][0]),
        "n_lists": a["list_offsets"].shape[0] - 1, "n_hyperplanes": a["hyperplanes"].shape[0],
        "n_regions": a["region_offsets"].shape[0] - 1, "len_center": table.n_theta, "len_nodes": a["node_hp"].shape[0],
        "len_list_rows": len_list_rows, "len_tree_axis": a["tree_hp"].shape[0],
    }  # fmt: skip
    for name in ("laws", "tree_hp", "list_offsets", "list_regions", "hyperplanes", "region_offsets", "region_rows",
                 "region_law"):  # fmt: skip
        dims[f"len_{name}"] = int(a[name].size)
    return {name: int(dims[name]) for name in _INTS}


def _elements(perm: np.ndarray, sign: np.ndarray, u_perm: np.ndarray, u_sign: np.ndarray) -> ctypes.Array:
    """ctypes ``uqh_empc_element`` s of the rows of the given maps."""
    out = (_Element * perm.shape[0])()
    for e in range(perm.shape[0]):
        n, u = perm.shape[1], u_perm.shape[1]
        out[e].perm[:n], out[e].sign[:n] = [int(x) for x in perm[e]], [int(x) for x in sign[e]]
        out[e].u_perm[:u], out[e].u_sign[:u] = [int(x) for x in u_perm[e]], [int(x) for x in u_sign[e]]
    return out


class NativeEvaluator:
    """One controller's C descriptor over its numpy arrays, and its single evaluation.

    Parameters
    ----------
    table : ControllerTable, ActiveSetTable or MappedTable
    lib : ctypes library from :func:`_library`
    resolved : (offsets, refs), optional
        A laws table's resolved list rows (:meth:`ControllerTable.entry_row_refs`).
    representative : NativeEvaluator, optional
        A mapped table's: the descriptor it evaluates through.
    """

    def __init__(self, table: Any, lib: ctypes.CDLL, resolved: tuple[np.ndarray, np.ndarray] | None = None,
                 representative: NativeEvaluator | None = None) -> None:  # fmt: skip
        a = dict(table.arrays)
        keep: dict[str, Any] = {}
        if representative is not None:  # a mapped controller: its box and its image map
            d = _Controller(n_theta=table.n_theta, n_u=table.n_u, len_center=table.n_theta, box_tol=table.box_tolerance)
            for name in ("center", "inv_scale", "theta_lo", "theta_hi"):
                keep[name] = np.ascontiguousarray(a[name], dtype=np.float64)
                setattr(d, name, keep[name].ctypes.data)
            d.representative = ctypes.addressof(representative._desc)
            d.image = _elements(table.theta_perm, table.theta_sign, table.u_perm, table.u_sign)[0]
            keep["representative"] = representative
        else:
            d = self._stored(table, a, keep, resolved)
        self._keep = keep  # the descriptor points into these arrays
        self._desc = d
        self._desc_arg = ctypes.c_void_p(ctypes.addressof(d))
        self._fn = lib.uqh_empc_native_one
        self._batch = _state["batch"]  # the GIL-releasing handle (set by _load with lib)
        self._local = threading.local()  # per-thread argument buffers: the call is reentrant
        self.n_theta, self.n_u = table.n_theta, table.n_u
        self.shape = (self.n_theta,)

    @staticmethod
    def _stored(table: Any, a: dict[str, Any], keep: dict[str, Any], resolved) -> _Controller:
        """The descriptor of a stored table (either representation, with its domain)."""
        laws = table.representation == "laws"
        a["tree_axis"] = table.tree_axes()
        if laws:
            # the resolved list rows (the faster lists): (offsets, refs) of ControllerTable.entry_row_refs
            a["list_row_offsets"], a["list_rows"] = table.entry_row_refs() if resolved is None else resolved
            names = _POINTERS
        else:
            a["list_regions16"] = a["list_regions"]
            names = ("center", "inv_scale", "theta_lo", "theta_hi", "tree_hp", "tree_axis", "node_hp", "node_next",
                     "list_offsets", *_KKT_POINTERS)  # fmt: skip
        for name in names:
            # int64 offsets: exact in int32 (checked); the list masks stay uint32
            dtype = _POINTER_DTYPES.get(name, np.float64 if a[name].dtype.kind == "f" else np.int32)
            arr = np.ascontiguousarray(a[name], dtype=dtype)
            keep[name] = arr if arr.size else np.zeros(1, dtype=dtype)
        if laws:
            d = _Controller(**descriptor_dims(table, a["list_rows"].size), box_tol=table.box_tolerance,
                            list_tol=table.list_tolerance)  # fmt: skip
            d.law_offsets[: table.n_u + 1] = [int(v) for v in a["law_offsets"]]
        else:
            d = _Controller(**_active_set_dims(table), box_tol=table.box_tolerance, kkt_tol=table.tolerance)
        for name in names:
            setattr(d, name, keep[name].ctypes.data)
        domain = table.domain
        d.n_elements = domain.order
        if domain.order > 1:
            keep["elements"] = _elements(domain.theta_perm, domain.theta_sign, domain.u_perm, domain.u_sign)
            d.elements = ctypes.addressof(keep["elements"])
            d.n_keys = len(domain.keys)
            d.keys[: len(domain.keys)] = list(domain.keys)
        return d

    def _buffers(self) -> tuple[np.ndarray, _Frame, ctypes.c_void_p]:
        """This thread's frame of the single call: ``(du0 view, frame, frame pointer)``."""
        frame = _Frame(c=self._desc_arg.value)  # the descriptor stays alive with self
        du0 = np.ctypeslib.as_array(frame.du0)[: self.n_u]  # shares the frame's memory (and keeps it alive)
        buffers = (du0, frame, ctypes.c_void_p(ctypes.addressof(frame)))
        self._local.buffers = buffers
        return buffers

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, int, int]:
        """``(du0, status, law)`` at one parameter ``theta`` (float64, shape (n_theta,)).

        ``du0`` is a new array, NaN with law -1 unless the status is OK (as in the numpy
        evaluator); ``law`` is the law index (a Python int: it may exceed 2^31).
        """
        try:
            du0, frame, arg = self._local.buffers
        except AttributeError:
            du0, frame, arg = self._buffers()
        # theta goes in as bytes: ctypes passes a bytes object's buffer without a copy, and
        # tobytes() is cheaper than filling a fixed buffer; the results land in this thread's frame
        r = self._fn(arg, theta.tobytes())  # OK (0) or the negated status
        if r == 0:
            return du0.copy(), 0, frame.law
        return np.full(self.n_u, np.nan), -r, -1

    def first_move_fn(self):
        """A function ``first_move(theta)``: ``du0`` at one float64 ``theta`` (NaN unless OK), None
        if ``theta`` is not of shape (n_theta,). The single call with the fewest Python steps."""
        fn, shape, local, make = self._fn, self.shape, self._local, self._buffers
        nan = np.full(self.n_u, np.nan)

        def first_move(theta: np.ndarray) -> np.ndarray | None:
            if theta.shape != shape:
                return None
            try:
                du0, _, arg = local.buffers
            except AttributeError:
                du0, _, arg = make()
            return du0.copy() if fn(arg, theta.tobytes()) == 0 else nan.copy()

        return first_move

    def batch(self, theta: np.ndarray, threads: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(du0, status, law)`` at every row of ``theta`` (float64, (P, n_theta)).

        One C call per share: a large batch is split over ``threads`` threads (default
        :func:`~uqh_empc.runtime.batch_threads.batch_threads`), each share writing its own
        rows, so the results do not depend on the split.

        Returns ``du0`` (P, n_u) float64 (NaN unless OK), ``status`` (P,) int8, ``law`` (P,) int64
        (-1 unless OK), as :meth:`ControllerTable.evaluate` does.
        """
        theta = np.ascontiguousarray(theta, dtype=np.float64)
        P = theta.shape[0]
        du0 = np.empty((P, self.n_u))
        status = np.empty(P, dtype=np.int8)
        law = np.empty(P, dtype=np.int64)
        addresses = (theta.ctypes.data, du0.ctypes.data, status.ctypes.data, law.ctypes.data)
        row_bytes = (8 * self.n_theta, 8 * self.n_u, 1, 8)

        def run(lo: int, hi: int) -> None:
            if hi > lo:
                th, du, st, lw = (base + lo * size for base, size in zip(addresses, row_bytes))
                self._batch(self._desc_arg, hi - lo, th, du, st, lw)

        batch_threads.run_split(run, P, threads)
        return du0, status, law


def evaluator(table: Any) -> NativeEvaluator | None:
    """The native evaluator of a controller table, or None (use numpy).

    None without the compiled runtime, beyond its ``MAX_THETA`` / ``MAX_OUTPUTS``, when an
    array has more entries than int32 indices reach, when the product of the law counts
    (the range of the int64 law index) exceeds ``2**63 - 1``, or (active-set) with more
    regions than 16-bit list entries name.

    Parameters
    ----------
    table : ControllerTable, ActiveSetTable or MappedTable

    Returns
    -------
    NativeEvaluator or None
    """
    lib = _library()
    if lib is None or table.n_theta > MAX_THETA or table.n_u > MAX_OUTPUTS:
        return None
    if hasattr(table, "representative"):
        rep = table.representative._native_evaluator()
        return None if rep is None else NativeEvaluator(table, lib, representative=rep)
    if table.domain.order > MAX_ELEMENTS:
        return None
    a = table.arrays
    try:
        if table.representation == "active-set":
            largest = max(a[name].size for name in ("tree_hp", "node_hp", "list_regions", "set_rows", "kkt_m"))
            if a["region_sets"].shape[0] - 1 > 65535 or largest > 2**31 - 1:
                return None
            return NativeEvaluator(table, lib)
        counts = np.diff(a["law_offsets"]).astype(object)
        resolved = table.entry_row_refs()
        largest = max([a[name].size for name in _POINTERS if name in a] + [resolved[1].size])
        if int(np.prod(counts)) * table.domain.order > 2**63 - 1 or largest > 2**31 - 1:
            return None  # the law index does not fit the runtime's int64, or an index its int32
        return NativeEvaluator(table, lib, resolved)
    except (ValueError, TypeError, OverflowError):
        return None
