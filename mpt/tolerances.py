"""Named numerical tolerances of the mpQP toolbox, in one place.

Every comparison against a float threshold in :mod:`mpt` goes through a field of
:class:`Tolerances`; the instance used for a solve is recorded in the resulting
:class:`mpt.Partition` (and, downstream, in every table manifest).

All geometric tolerances are expressed in the *normalised* parameter space, in
which the parameter box is the unit box ``[-1, 1]^n_theta`` and every half-space
row has unit Euclidean norm, so that they are distances.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    """Tolerances of the mpQP solver, the partition queries and the checks.

    Parameters
    ----------
    zero_row : float
        A half-space row whose coefficient vector has a norm below this is a
        constant (sign) test instead of a hyperplane.
    licq_pivot : float
        Relative residual of an active dual row ``M_i`` (``M = G R^{-1}``) after
        orthogonalisation against the other active rows; a smaller residual
        means the active rows are linearly dependent (LICQ fails).
    min_radius : float
        Chebyshev radius (normalised units) below which a region is treated as
        lower-dimensional and is not stored.
    feasibility : float
        A region is non-empty when its Chebyshev radius is at least ``-feasibility``.
    redundancy : float
        A half-space ``a' x <= b`` is non-redundant when some point of the other
        half-spaces reaches ``a' x > b + redundancy``.
    facet : float
        Point-location slack: a point is inside a region when it violates none
        of its half-spaces by more than this (normalised distance).
    box : float
        Slack of the parameter-box check in point location (normalised units).
    active : float
        A constraint counts as active in an online QP solution when its slack is
        below this (scaled by ``1 + |rhs|``).
    symmetry : float
        Relative asymmetry ``max|H - H'| / max|H|`` tolerated in a Hessian.
    law : float
        Two affine laws of one output are the same law when they differ by at
        most this anywhere in the unit box (sum of the coefficient differences),
        relative to the output's largest magnitude at the region centres (at
        least 1): law deduplication.
    hyperplane : float
        Two unit-norm hyperplanes are the same when their coefficients differ by
        at most this (hyperplane deduplication).
    kkt : float
        Maximum KKT residual (scaled) accepted at a region's Chebyshev centre.
    image : float
        Largest entrywise relative difference between an mpQP and the image of another
        under a signed permutation for the two to count as images of each other
        (:mod:`mpt.symmetry`).
    """

    zero_row: float = 1e-11
    licq_pivot: float = 1e-9
    min_radius: float = 1e-8
    feasibility: float = 1e-10
    redundancy: float = 1e-10
    facet: float = 1e-8
    box: float = 1e-10
    active: float = 1e-9
    symmetry: float = 1e-10
    law: float = 1e-10
    hyperplane: float = 1e-10
    kkt: float = 1e-7
    image: float = 1e-12

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"Tolerances.{field.name} must be a float; got {type(value).__name__}")
            if not (value >= 0.0 and value < 1.0):
                raise ValueError(f"Tolerances.{field.name} must lie in [0, 1); got {value!r}")
            object.__setattr__(self, field.name, float(value))

    def as_dict(self) -> dict[str, float]:
        """Return the tolerances as a plain ``{name: value}`` mapping (for manifests)."""
        return dataclasses.asdict(self)
