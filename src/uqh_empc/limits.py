"""Upper bounds on every size a configuration or a command line sets (issue 26), in one place.

A size beyond its bound is refused when it is read, with a message naming the key or flag, the
value and the bound, instead of a build or a check that grows without bound. The bounds are far
above anything the project builds (the seed: p = 5, m = 2, 3 rate cells per axis) and below what
would exhaust a machine before the first progress line.
"""

from __future__ import annotations

MAX_PREDICTION_HORIZON = 100
"""``p``: the condensed QP has ``2 p`` soft rows per bounded state; at 100 the attitude QP has over
a thousand rows, far beyond an explicit solution's reach."""
MAX_CONTROL_HORIZON = 10
"""``m``: ``m n_u + 1`` decisions (31 for the attitude loop at 10); the number of critical regions
grows combinatorially with them (the seed's m = 2: 7 decisions, 94,794 regions)."""
MAX_RATE_CELLS = 8
"""Rate cells per axis of the attitude grid (``len(edges) + 1``): the C runtime's
``UQH_EMPC_MAX_RATE_CELLS`` (64 attitude modes)."""
MAX_SAMPLES = 10**8
"""``verify --samples``, ``build-tables --check-samples``: per controller (10^8 parameters of 12
doubles are 9.6 GB)."""
MAX_JOBS = 1024
"""``--jobs``: worker processes."""
MAX_SEED = 2**63 - 1
"""``--seed``: numpy's seeds are unbounded, a file name or a JSON integer is not."""

ENV_MEMORY_BUDGET = "UQH_EMPC_MEMORY_BUDGET"
"""Bytes a controller's build may use for its regions (default: :data:`MEMORY_FRACTION` of the
memory the system has available when the build starts)."""
MEMORY_FRACTION = 0.8
REGION_COPIES = 8
"""Copies of a region's rows a build holds at once (the store, the reduction, the tree's supports,
the checks): the estimate of a region's bytes is ``REGION_COPIES * 8 * rows * (n_theta + 1)`` with
every constraint row counted, an upper bound of the rows a region keeps."""


def positive_int_env(name: str) -> int | None:
    """The positive integer in the environment variable ``name`` (None when unset or empty).

    Raises
    ------
    ValueError
        If it is set but not a positive integer (the message names the variable and the value).
    """
    import os

    raw = os.environ.get(name, "").strip()
    if not raw:
        return None
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value < 1:
        raise ValueError(f"{name} must be a positive integer; got {raw!r}")
    return value


def memory_budget() -> int | None:
    """The bytes a build may use for its regions: ``$UQH_EMPC_MEMORY_BUDGET``, else
    :data:`MEMORY_FRACTION` of ``MemAvailable`` (Linux ``/proc/meminfo``), else None (unknown).

    Raises
    ------
    ValueError
        If the variable is set but not a positive integer.
    """
    explicit = positive_int_env(ENV_MEMORY_BUDGET)
    if explicit is not None:
        return explicit
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(int(line.split()[1]) * 1024 * MEMORY_FRACTION)
    except (OSError, ValueError, IndexError):
        return None
    return None


def region_bytes(n_theta: int, n_rows: int) -> int:
    """The estimate of one region's bytes in a build (:data:`REGION_COPIES`)."""
    return REGION_COPIES * 8 * n_rows * (n_theta + 1)
