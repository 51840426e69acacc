"""The floating-point environment of a table build, recorded beside the tables (``build-log.json``).

A build is deterministic on one platform, but its last bits depend on the platform's arithmetic:
the processor and the BLAS/LAPACK kernels numpy and scipy dispatch to on it (the discretisation,
the condensing and the mpQP's linear algebra). Two machines can therefore build a set that differs
in the last bits of its matrices, and then in regions of the thinnest slivers (seen: ``tables/seed``
built on one machine, completed on an AMD EPYC with the same code and packages, differed in
``B_d`` by 1.2e-16 relative and in 2 of 16,779 corner-mode regions). The record tells a mismatch
of ``build-tables --complete`` caused by another platform from one caused by other code.
"""

from __future__ import annotations

import platform
from importlib import metadata
from pathlib import Path

__all__ = ["build_environment", "environment_differences"]

_PACKAGES = ("numpy", "scipy", "highspy", "clarabel", "osqp", "daqp")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _blas() -> str:
    import numpy as np

    try:
        blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
    except Exception:  # noqa: BLE001 - the record is informative only: never fail a build on it
        return "unknown"
    return str(blas.get("openblas configuration") or blas.get("name") or "unknown")


def build_environment() -> dict[str, object]:
    """What sets the last bits of a build on this machine.

    Returns
    -------
    dict
        ``machine`` (the architecture), ``cpu`` (the processor's model name), ``python``, ``blas``
        (numpy's BLAS and its configuration) and ``packages`` (the version of each numerical
        package the build uses, or None when it is absent).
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
        items = {k: v for k, v in record.items() if k != "packages"}
        packages = record.get("packages")
        if isinstance(packages, dict):
            items.update({f"package {k}": v for k, v in packages.items()})
        return items

    a, b = flat(recorded), flat(here)
    changes = [f"{k}: {a.get(k)} -> {b.get(k)}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    return "; ".join(changes) if changes else "the same platform and packages"
