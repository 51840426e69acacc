"""mpt: a multiparametric quadratic programming toolbox.

Generic: it knows nothing of quadrotors. The problem class is :class:`MPQP`;
:func:`solve_mpqp` returns a :class:`Partition` of critical regions, and
:func:`check_partition` verifies one against an online QP.

The names below are imported on first access (PEP 562), so that a numpy-only submodule such as
:mod:`mpt.table_contract` (what an embedded evaluator needs) can be imported without the solver.
"""

from importlib import import_module

_EXPORTS = {
    "Normalization": "mpt.normalization",
    "ORACLES": "mpt.oracle",
    "QPOracle": "mpt.oracle",
    "QPSolution": "mpt.oracle",
    "Partition": "mpt.partition",
    "SolveStats": "mpt.partition",
    "MPQP": "mpt.problem",
    "CriticalRegion": "mpt.region",
    "SolverSettings": "mpt.settings",
    "CandidateStatus": "mpt.status",
    "SolveStatus": "mpt.status",
    "Tolerances": "mpt.tolerances",
    "solve_mpqp": "mpt.explore",
    "CheckReport": "mpt.check",
    "check_partition": "mpt.check",
    "kkt_residuals": "mpt.check",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'mpt' has no attribute {name!r}") from None
    value = getattr(import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
