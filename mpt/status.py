"""Status codes of the mpQP solver and of candidate active sets."""

from __future__ import annotations

from enum import IntEnum


class SolveStatus(IntEnum):
    """How a call of :func:`mpt.solve_mpqp` ended."""

    SOLVED = 0
    """The exploration completed: the partition covers the feasible part of the box."""
    TIME_LIMIT = 1
    """The time limit ended the exploration; the partition is partial."""
    REGION_LIMIT = 2
    """The region limit ended the exploration; the partition is partial."""
    INFEASIBLE = 3
    """No parameter of the box admits a feasible point with a full-dimensional region."""


class CandidateStatus(IntEnum):
    """Outcome of evaluating one candidate active set (mirrors ``EVAL_*`` in the C kernels)."""

    FULL = 0
    LOWER = 1
    EMPTY = 2
    LICQ = 3
    WEAK = 4
    LP_FAIL = 5
