"""The affine map between the parameter box and the unit box the solver works in."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mpt._validate import readonly


@dataclass(frozen=True, eq=False)
class Normalization:
    r"""Parameters normalised to the unit box, fixed parameters eliminated.

    .. math::

        \theta_{free} = c_{free} + s_{free} \odot \vartheta, \qquad \vartheta \in [-1, 1]^{n_{free}},

    with ``c = (lo + hi) / 2`` and ``s = (hi - lo) / 2``. Parameters with
    ``lo == hi`` are fixed at ``c`` and are not solver coordinates.

    Parameters
    ----------
    center : (n_theta,) ndarray
    scale : (n_theta,) ndarray
        Half-widths; zero for a fixed parameter.
    """

    center: np.ndarray
    scale: np.ndarray

    def __post_init__(self) -> None:
        center = readonly(np.array(self.center, dtype=float))
        scale = readonly(np.array(self.scale, dtype=float))
        if center.shape != scale.shape or center.ndim != 1:
            raise ValueError(f"center and scale must be vectors of one shape; got {center.shape} and {scale.shape}")
        if np.any(scale < 0) or not np.all(np.isfinite(scale)):
            raise ValueError("scale must be finite and non-negative")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "scale", scale)

    @classmethod
    def from_box(cls, lo: np.ndarray, hi: np.ndarray) -> Normalization:
        """The normalisation of the box ``[lo, hi]``."""
        lo = np.asarray(lo, dtype=float)
        hi = np.asarray(hi, dtype=float)
        return cls(center=0.5 * (lo + hi), scale=0.5 * (hi - lo))

    @property
    def free(self) -> np.ndarray:
        """Indices of the free (non-fixed) parameters, shape ``(n_free,)``."""
        return np.flatnonzero(self.scale > 0)

    @property
    def n_theta(self) -> int:
        return self.center.shape[0]

    @property
    def n_free(self) -> int:
        return int(np.count_nonzero(self.scale > 0))

    def to_unit(self, theta: np.ndarray) -> np.ndarray:
        """Map ``theta`` of shape ``(..., n_theta)`` to unit-box coordinates ``(..., n_free)``."""
        free = self.free
        theta = np.asarray(theta, dtype=float)
        return (theta[..., free] - self.center[free]) / self.scale[free]

    def from_unit(self, unit: np.ndarray) -> np.ndarray:
        """Map unit-box coordinates ``(..., n_free)`` back to parameters ``(..., n_theta)``."""
        unit = np.asarray(unit, dtype=float)
        theta = np.broadcast_to(self.center, unit.shape[:-1] + (self.n_theta,)).copy()
        free = self.free
        theta[..., free] = self.center[free] + self.scale[free] * unit
        return theta

    def halfspaces_to_original(self, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewrite ``A vartheta <= b`` (``A``: ``(q, n_free)``) as ``A' theta <= b'`` (``A'``: ``(q, n_theta)``)."""
        free = self.free
        A_orig = np.zeros((A.shape[0], self.n_theta))
        A_orig[:, free] = A / self.scale[free]
        return A_orig, b + A_orig[:, free] @ self.center[free]

    def law_to_original(self, law: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rewrite an affine law ``L [vartheta; 1]`` (``(r, n_free + 1)``) as ``K theta + k``."""
        free = self.free
        K = np.zeros((law.shape[0], self.n_theta))
        K[:, free] = law[:, :-1] / self.scale[free]
        return K, law[:, -1] - K[:, free] @ self.center[free]

    def as_dict(self) -> dict[str, list[float]]:
        return {"center": self.center.tolist(), "scale": self.scale.tolist()}
