"""mpt: a multiparametric quadratic programming toolbox.

Generic: it knows nothing of quadrotors. The problem class is :class:`MPQP`;
:func:`solve_mpqp` returns a :class:`Partition` of critical regions, and
:func:`check_partition` verifies one against an online QP.
"""

from mpt.normalization import Normalization
from mpt.oracle import ORACLES, QPOracle, QPSolution
from mpt.partition import Partition, SolveStats
from mpt.problem import MPQP
from mpt.region import CriticalRegion
from mpt.settings import SolverSettings
from mpt.status import CandidateStatus, SolveStatus
from mpt.tolerances import Tolerances
from mpt.explore import solve_mpqp
from mpt.check import CheckReport, check_partition, kkt_residuals

__all__ = [
    "MPQP",
    "ORACLES",
    "CandidateStatus",
    "CheckReport",
    "CriticalRegion",
    "Normalization",
    "Partition",
    "QPOracle",
    "QPSolution",
    "SolveStats",
    "SolveStatus",
    "SolverSettings",
    "Tolerances",
    "solve_mpqp",
    "check_partition",
    "kkt_residuals",
]
