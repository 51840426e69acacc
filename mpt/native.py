"""Build and load the native kernels of :mod:`mpt` (C99 through ctypes).

The C sources ship in ``mpt/_native``. On first use they are compiled with the
system C compiler (``$CC``, else ``cc``) into a per-user cache directory
(``$MPT_CACHE_DIR``, else ``$XDG_CACHE_HOME/mpt``, else ``~/.cache/mpt``), named by
the hash of the sources and flags, so concurrent processes and later sessions
reuse one build. Nothing is compiled or loaded at import time.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np

SOURCE_DIR = Path(__file__).resolve().parent / "_native"
SOURCES = ("lp.c", "kkt.c", "mpqp.c", "tree.c")
HEADERS = ("mpt_kernels.h",)
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")

_lock = threading.Lock()
_library: ctypes.CDLL | None = None

c_int_p = ctypes.POINTER(ctypes.c_int)
c_double_p = ctypes.POINTER(ctypes.c_double)
c_ll_p = ctypes.POINTER(ctypes.c_longlong)


class NativeBuildError(RuntimeError):
    """The C kernels could not be compiled or loaded."""


class Problem(ctypes.Structure):
    """Mirror of ``mpt_problem`` in ``mpt_kernels.h``."""

    _fields_ = [
        ("m", ctypes.c_int),
        ("n", ctypes.c_int),
        ("nz", ctypes.c_int),
        ("M", c_double_p),
        ("Mnorm", c_double_p),
        ("D", c_double_p),
        ("Rinv", c_double_p),
        ("Zf", c_double_p),
        ("dnorm", c_double_p),
        ("H", c_double_p),
        ("G", c_double_p),
        ("C", c_double_p),
        ("E", c_double_p),
        ("tol_zero", ctypes.c_double),
        ("tol_licq", ctypes.c_double),
        ("tol_radius", ctypes.c_double),
        ("tol_feas", ctypes.c_double),
        ("tol_red", ctypes.c_double),
        ("tol_dup", ctypes.c_double),
        ("max_lp_iter", ctypes.c_int),
    ]


def cache_dir() -> Path:
    """Return the directory holding compiled kernels."""
    explicit = os.environ.get("MPT_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "mpt"


def _compiler() -> str:
    cc = os.environ.get("CC") or "cc"
    if shutil.which(cc) is None:
        raise NativeBuildError(
            f"no C compiler found (tried {cc!r}); mpt compiles its kernels on first use: install gcc or set CC"
        )
    return cc


def _flags() -> tuple[str, ...]:
    """The compiler flags; ``$MPT_EXTRA_CFLAGS`` appends more (e.g. sanitizers while debugging)."""
    return CFLAGS + tuple(os.environ.get("MPT_EXTRA_CFLAGS", "").split())


def _digest(cc: str) -> str:
    h = hashlib.sha256()
    for name in (*SOURCES, *HEADERS):
        h.update(name.encode())
        h.update((SOURCE_DIR / name).read_bytes())
    h.update(" ".join((cc, *_flags())).encode())
    return h.hexdigest()[:16]


def build() -> Path:
    """Compile the kernels into the cache (if not there yet) and return the library path."""
    cc = _compiler()
    target_dir = cache_dir()
    target = target_dir / f"mpt_kernels-{_digest(cc)}.so"
    if target.exists():
        return target
    target_dir.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=".mpt_kernels-", suffix=".so", dir=target_dir)
    os.close(fd)
    cmd = [cc, *_flags(), *(str(SOURCE_DIR / s) for s in SOURCES), "-o", tmp, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling the mpt kernels failed ({' '.join(cmd)}):\n{proc.stderr.strip()}")
        os.replace(tmp, target)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return target


def library() -> ctypes.CDLL:
    """Return the loaded kernel library (compiled on first call)."""
    global _library
    with _lock:
        if _library is None:
            path = build()
            try:
                lib = ctypes.CDLL(str(path))
            except OSError as exc:
                raise NativeBuildError(f"loading the mpt kernels from {path} failed: {exc}") from exc
            _declare(lib)
            _library = lib
        return _library


def _declare(lib: ctypes.CDLL) -> None:
    lib.mpt_work_doubles.restype = ctypes.c_size_t
    lib.mpt_work_doubles.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.mpt_work_ints.restype = ctypes.c_size_t
    lib.mpt_work_ints.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.lp_work_doubles.restype = ctypes.c_size_t
    lib.lp_work_doubles.argtypes = [ctypes.c_int, ctypes.c_int]
    lib.lp_work_ints.restype = ctypes.c_size_t
    lib.lp_work_ints.argtypes = [ctypes.c_int, ctypes.c_int]
    lib.lp_maximise.restype = ctypes.c_int
    lib.lp_maximise.argtypes = [
        ctypes.c_int, ctypes.c_int, c_double_p, c_double_p, c_double_p, ctypes.c_void_p,
        c_double_p, ctypes.c_double, ctypes.c_int, c_double_p, c_int_p, c_double_p, c_int_p,
    ]  # fmt: skip
    lib.mpt_evaluate_batch.restype = ctypes.c_int
    lib.mpt_evaluate_batch.argtypes = [
        ctypes.POINTER(Problem), ctypes.c_int, c_int_p, c_int_p, ctypes.c_int,
        c_int_p, c_double_p, c_double_p, c_int_p, c_int_p, c_double_p, c_double_p, c_double_p, c_double_p,
        c_int_p, c_int_p, c_double_p, c_int_p, c_ll_p,
    ]  # fmt: skip
    lib.mpt_tree_work_doubles.restype = ctypes.c_size_t
    lib.mpt_tree_work_doubles.argtypes = [ctypes.c_int, ctypes.c_int]
    lib.mpt_tree_work_ints.restype = ctypes.c_size_t
    lib.mpt_tree_work_ints.argtypes = [ctypes.c_int, ctypes.c_int]
    lib.mpt_tree_classify.restype = None
    lib.mpt_tree_classify.argtypes = [
        ctypes.c_int, c_double_p, c_ll_p, c_int_p, ctypes.c_int, c_double_p, c_double_p, ctypes.c_int, c_int_p,
        c_double_p, ctypes.c_double, ctypes.c_double, ctypes.c_int, c_int_p, c_double_p, c_double_p, c_double_p,
        c_int_p, c_ll_p,
    ]  # fmt: skip
    lib.mpt_build_tree.restype = ctypes.c_int
    lib.mpt_build_tree.argtypes = [
        ctypes.c_int, ctypes.c_int, c_double_p, ctypes.c_int, c_ll_p, c_int_p, c_int_p, ctypes.c_int, c_double_p,
        c_double_p, c_double_p, ctypes.c_int, ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_int,
        ctypes.c_ulonglong, ctypes.c_int, ctypes.c_int, c_int_p, ctypes.c_longlong, c_ll_p, c_int_p, c_int_p, c_int_p,
        c_int_p, c_double_p, c_int_p, c_int_p, c_ll_p,
    ]  # fmt: skip
    lib.mpt_primal_work_doubles.restype = ctypes.c_size_t
    lib.mpt_primal_work_doubles.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.mpt_primal_laws.restype = ctypes.c_int
    lib.mpt_primal_laws.argtypes = [
        ctypes.POINTER(Problem), ctypes.c_int, c_int_p, ctypes.c_int, c_double_p, c_double_p, c_double_p,
        c_double_p, c_double_p, c_int_p,
    ]  # fmt: skip
    lib.mpt_region_support.restype = None
    lib.mpt_region_support.argtypes = [
        ctypes.c_int, c_double_p, ctypes.c_int, c_ll_p, c_int_p, c_double_p, ctypes.c_int, c_double_p, ctypes.c_int,
        c_double_p, c_double_p, c_int_p, c_ll_p,
    ]  # fmt: skip
    lib.mpt_rows_valid.restype = None
    lib.mpt_rows_valid.argtypes = [
        ctypes.c_int, c_double_p, ctypes.c_int, c_ll_p, c_int_p, c_int_p, c_double_p, ctypes.c_double, ctypes.c_int,
        c_int_p, c_double_p, c_int_p, c_ll_p,
    ]  # fmt: skip
    lib.mpt_locate.restype = None
    lib.mpt_locate.argtypes = [
        ctypes.c_int, ctypes.c_longlong, c_ll_p, c_double_p, c_double_p, ctypes.c_longlong, c_double_p,
        ctypes.c_double, ctypes.c_double, c_int_p, c_int_p,
    ]  # fmt: skip


def ptr(array, ctype=ctypes.c_double):
    """A ctypes pointer to the data of a C-contiguous numpy array (kept alive by the caller)."""
    return array.ctypes.data_as(ctypes.POINTER(ctype))


LOCATE_THREADS_MIN_WORK = 10**8
"""Region-point pairs above which :func:`locate` splits the points over threads (one per core)."""


def locate(offsets, A, b, points, tol_out: float, tol_in: float):
    """Sequential search over polytopes (:c:func:`mpt_locate`): first region and strict-interior count per point.

    Parameters
    ----------
    offsets : (N + 1,) int array_like
        Region ``r``'s rows are ``A[offsets[r]:offsets[r + 1]]``, ``b[...]``.
    A : (rows, n) ndarray
    b : (rows,) ndarray
    points : (P, n) ndarray
    tol_out, tol_in : float
        A point is in a region within ``tol_out`` of every row, strictly inside by ``tol_in``.

    Returns
    -------
    first : (P,) intc ndarray
        Lowest region holding each point, -1 if none.
    inner : (P,) intc ndarray
        Number of regions holding it with margin ``tol_in``.

    Large searches (more than :data:`LOCATE_THREADS_MIN_WORK` pairs) run on one thread per core
    (the kernel releases the interpreter while it runs); the result does not depend on it.
    """
    from concurrent.futures import ThreadPoolExecutor

    lib = library()
    offsets = np.ascontiguousarray(offsets, dtype=np.longlong)
    A = np.ascontiguousarray(A, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    X = np.ascontiguousarray(points, dtype=np.float64)
    n_regions, P, n = offsets.shape[0] - 1, X.shape[0], A.shape[1]
    first = np.empty(P, dtype=np.intc)
    inner = np.empty(P, dtype=np.intc)

    def run(lo: int, hi: int) -> None:
        lib.mpt_locate(
            n, n_regions, ptr(offsets, ctypes.c_longlong), ptr(A), ptr(b), hi - lo, ptr(X[lo:hi]), tol_out, tol_in,
            ptr(first[lo:hi], ctypes.c_int), ptr(inner[lo:hi], ctypes.c_int),
        )  # fmt: skip

    threads = min(os.cpu_count() or 1, P) if n_regions * P > LOCATE_THREADS_MIN_WORK else 1
    if threads <= 1:
        run(0, P)
    else:
        bounds = np.linspace(0, P, threads + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(run, bounds[:-1], bounds[1:]))
    return first, inner
