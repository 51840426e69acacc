"""A critical region: a polytope of parameters with one optimal active set and its affine laws."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class CriticalRegion:
    r"""One critical region of a :class:`mpt.Partition`, in original parameter coordinates.

    .. math::

        \mathcal{R} = \{\theta : A\theta \le b\} \cap [\theta_{lo}, \theta_{hi}], \qquad
        z^*(\theta) = K\theta + k, \qquad \lambda_{\mathcal{A}}(\theta) = L\theta + l \quad (\theta \in \mathcal{R}).

    Attributes
    ----------
    index : int
        Position in the partition.
    active_set : tuple of int
        Rows of ``G z <= w + S theta`` active in the region.
    A : (q, n_theta) ndarray
        Non-redundant half-spaces (the minimal representation; box faces that
        are facets are included as rows).
    b : (q,) ndarray
    K : (n_z, n_theta) ndarray
        Optimiser law.
    k : (n_z,) ndarray
    L : (len(active_set), n_theta) ndarray
        Multiplier law of the active rows.
    l : (len(active_set),) ndarray
    lambda_centre : (len(active_set),) ndarray
        The multipliers at ``centre`` (solved there by the solver).
    centre : (n_theta,) ndarray
        Chebyshev centre.
    radius : float
        Chebyshev radius in the normalised (unit-box) coordinates.
    facet_ids : (q,) ndarray of int
        For each row of ``A``: the constraint index (``< m``) whose multiplier
        or slack defines it, or ``m + j`` / ``m + n + j`` for the upper / lower
        face of normalised parameter ``j``.
    """

    index: int
    active_set: tuple[int, ...]
    A: np.ndarray
    b: np.ndarray
    K: np.ndarray
    k: np.ndarray
    L: np.ndarray
    l: np.ndarray
    lambda_centre: np.ndarray
    centre: np.ndarray
    radius: float
    facet_ids: np.ndarray

    def __post_init__(self) -> None:
        for name in ("A", "b", "K", "k", "L", "l", "lambda_centre", "centre", "facet_ids"):
            getattr(self, name).setflags(write=False)

    def contains(self, theta: np.ndarray, tol: float = 1e-8) -> bool:
        """Whether ``theta`` satisfies every half-space within ``tol`` (original units, scaled by row norms)."""
        theta = np.asarray(theta, dtype=float)
        norms = np.linalg.norm(self.A, axis=1)
        return bool(np.all(self.A @ theta - self.b <= tol * norms))

    def evaluate(self, theta: np.ndarray) -> np.ndarray:
        """The optimiser law at ``theta`` (no containment check)."""
        return self.K @ np.asarray(theta, dtype=float) + self.k

    def multipliers(self, theta: np.ndarray) -> np.ndarray:
        """The multipliers of the active rows at ``theta``: ``lambda_centre + L (theta - centre)``.

        The same affine law as ``L theta + l``, evaluated about the centre: in a
        thin region the law can be steep, and ``L theta + l`` then cancels to
        ``eps |L| |theta|``, where the centred form errs by ``eps |L| |theta - centre|``.
        """
        return self.lambda_centre + self.L @ (np.asarray(theta, dtype=float) - self.centre)
