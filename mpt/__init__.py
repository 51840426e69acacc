"""mpt: a multiparametric quadratic programming toolbox.

Generic: it knows nothing of quadrotors. The problem class is :class:`MPQP`;
:func:`solve_mpqp` returns a :class:`Partition` of critical regions.
"""

from mpt.problem import MPQP
from mpt.tolerances import Tolerances

__all__ = ["MPQP", "Tolerances"]
