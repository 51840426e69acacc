"""The floating-point environment of a table build: pinned where it can be, recorded beside the tables.

A build is deterministic on one platform, but its last bits depend on the platform's arithmetic:
above all the BLAS/LAPACK kernels numpy and scipy dispatch to (the discretisation, the condensing
and the mpQP's linear algebra). OpenBLAS, which the numpy and scipy wheels bundle, picks its kernels
by processor at load time (``SkylakeX`` on an AVX-512 Intel Xeon or AMD Zen 4, ``Haswell`` on an AVX2
AMD Zen 2/3), and two kernel sets give sets that differ in the last bits of their matrices and then
in regions of the thinnest slivers (seen: one controller's 16,779 corner-mode regions against 16,777).
Builds therefore run with OpenBLAS pinned to :data:`PINNED_BLAS_CORE` on every x86-64 processor
that has its instructions (:func:`pinned_blas_variables`, applied by
:func:`uqh_empc.workers.worker_pool`), which makes a set byte-exact across those machines (decision
T-4). The record (:func:`build_environment`) names the kernels a build actually ran on, so a
mismatch of ``build-tables --complete`` caused by another platform is told from one caused by
other code.
"""

from __future__ import annotations

import ctypes
import os
import platform
from importlib import metadata
from pathlib import Path

__all__ = [
    "PINNED_BLAS_CORE", "blas_kernels", "pinned_blas_variables", "runs_pinned_blas", "unpinned_note", "build_environment",
    "environment_differences",
]  # fmt: skip

PINNED_BLAS_CORE = "Haswell"
"""The OpenBLAS kernel set every build uses on an x86-64 processor with AVX2 and FMA (Intel since
2013, AMD since Zen): the widest set all of them run, so the same on every such machine."""

_PACKAGES = ("numpy", "scipy", "highspy", "clarabel", "osqp", "daqp")

_BLAS_OWNERS = ("numpy", "scipy")
"""The packages whose bundled OpenBLAS a build's linear algebra runs on."""

_CORENAME_SYMBOLS = (
    "scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename64_", "openblas_get_corename",
)  # fmt: skip


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _blas() -> str:
    import numpy as np

    try:
        blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
    except Exception:  # noqa: BLE001 - the record is informative only: never fail a build on it
        return "unknown"
    return " ".join(str(blas[k]) for k in ("name", "version") if blas.get(k)) or "unknown"


def _loaded_openblas() -> list[str]:
    """Paths of the OpenBLAS libraries loaded in this process (Linux: from /proc/self/maps)."""
    try:
        lines = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return []
    fields = (line.split(None, 5) for line in lines)
    paths = {f[5] for f in fields if len(f) == 6}  # address, perms, offset, dev, inode, path
    return sorted(p for p in paths if "openblas" in os.path.basename(p).lower() and ".so" in p)


def _corename(path: str) -> str:
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return "unknown"
    for symbol in _CORENAME_SYMBOLS:
        function = getattr(lib, symbol, None)
        if function is not None:
            function.restype = ctypes.c_char_p
            name = function()
            return name.decode() if name else "unknown"
    return "unknown"


def blas_kernels() -> dict[str, str]:
    """The kernel set ("core") each OpenBLAS library numpy and scipy loaded runs on in this process.

    Only the libraries of numpy and scipy count: they carry a build's linear algebra. Other
    packages may bundle an OpenBLAS of their own (scs, a cvxpy dependency, does); whether it is
    loaded depends on what the process imported before, not on the build, so it is left out.

    Returns
    -------
    dict
        ``{"numpy": "Haswell", "scipy": "Haswell"}`` for the wheels' bundled libraries (keyed by the
        package whose directory holds the library); empty when neither uses OpenBLAS (another BLAS:
        nothing to pin) or the loaded libraries cannot be listed.
    """
    import numpy  # noqa: F401 - loads numpy's BLAS
    import scipy.linalg  # noqa: F401 - loads scipy's

    kernels: dict[str, str] = {}
    for path in _loaded_openblas():
        owner = next((p for p in _BLAS_OWNERS if f"{os.sep}{p}." in path or f"{os.sep}{p}{os.sep}" in path), None)
        if owner is not None:
            kernels[owner] = _corename(path)
    return kernels


def pinned_blas_variables() -> dict[str, str]:
    """The environment variables that pin a new process's OpenBLAS to :data:`PINNED_BLAS_CORE`.

    Returns
    -------
    dict
        ``{"OPENBLAS_CORETYPE": "Haswell"}`` on an x86-64 processor with AVX2 and FMA, else empty (no
        pin: on other processors a set is byte-exact for the platform that built it).
    """
    pin = _pinned_core()
    return {} if pin is None else {"OPENBLAS_CORETYPE": pin}


def _pinned_core() -> str | None:
    """:data:`PINNED_BLAS_CORE` where this processor runs it (x86-64 with AVX2 and FMA), else None."""
    if platform.machine().lower() not in ("x86_64", "amd64") or not {"avx2", "fma"} <= _cpu_flags():
        return None
    return PINNED_BLAS_CORE


def runs_pinned_blas() -> bool:
    """Whether a build in this process uses the pinned kernels (or there is nothing to pin).

    False when a pin applies here and an OpenBLAS library of this process runs other kernels (it
    chose them when it was loaded): builds then go to processes started with
    :func:`pinned_blas_variables`.
    """
    pin = _pinned_core()
    return pin is None or all(core == pin for core in blas_kernels().values())


def unpinned_note(recorded: object) -> str | None:
    """A sentence for a build that did not run on the pinned kernels where this machine pins them.

    Parameters
    ----------
    recorded : dict
        A build's :func:`build_environment` (e.g. from a Dask worker, whose environment this
        package does not start).

    Returns
    -------
    str or None
        None when the build ran on the pinned kernels, no pin applies here, or nothing is known.
    """
    pin = _pinned_core()
    kernels = recorded.get("blas_kernels") if isinstance(recorded, dict) else None
    if pin is None or not isinstance(kernels, dict):
        return None
    other = sorted({str(v) for v in kernels.values()} - {pin})
    if not other:
        return None
    return (f"the build ran on OpenBLAS {'/'.join(other)} kernels, not the pinned {pin}: its files are byte-exact "
            f"only where those kernels run (start Dask workers with OPENBLAS_CORETYPE={pin})")  # fmt: skip


def build_environment() -> dict[str, object]:
    """What sets the last bits of a build on this machine.

    Returns
    -------
    dict
        ``machine`` (the architecture), ``cpu`` (the processor's model name), ``python``, ``blas``
        (numpy's BLAS library and version), ``blas_kernels`` (:func:`blas_kernels` of this process)
        and ``packages`` (the version of each numerical package the build uses, or None when it is
        absent).
    """
    versions: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "machine": platform.machine(),
        "cpu": _cpu_model(),
        "python": platform.python_version(),
        "blas": _blas(),
        "blas_kernels": blas_kernels(),
        "packages": versions,
    }


def environment_differences(recorded: object, here: dict[str, object] | None = None) -> str:
    """A short account of how this machine differs from a recorded build environment.

    Parameters
    ----------
    recorded : dict or None
        The ``environment`` entry of a ``build-log.json`` (None or not a dict: unknown).
    here : dict, optional
        This machine's :func:`build_environment` (computed when omitted).

    Returns
    -------
    str
        ``"key: recorded -> here; ..."``, ``"the same platform and packages"``, or a sentence
        saying that the set records no environment.
    """
    if not isinstance(recorded, dict):
        return "the set records no build environment"
    here = build_environment() if here is None else here

    def flat(record: dict) -> dict[str, object]:
        nested = {"packages": "package", "blas_kernels": "blas kernels"}
        items = {k: v for k, v in record.items() if k not in nested or not isinstance(v, dict)}
        for key, label in nested.items():
            if isinstance(record.get(key), dict):
                items.update({f"{label} {k}": v for k, v in record[key].items()})
        return items

    a, b = flat(recorded), flat(here)
    changes = [f"{k}: {a.get(k)} -> {b.get(k)}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    return "; ".join(changes) if changes else "the same platform and packages"
