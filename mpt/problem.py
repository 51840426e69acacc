"""The multiparametric quadratic program (mpQP) problem class."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mpt._validate import as_float_array, require_shape
from mpt.tolerances import Tolerances


@dataclass(frozen=True, eq=False)
class MPQP:
    r"""A strictly convex multiparametric QP over a parameter box.

    .. math::

        z^*(\theta) = \arg\min_z \tfrac12 z^\top H z + (f + F\theta)^\top z
        \quad \text{s.t.} \quad G z \le w + S\theta,
        \qquad \theta_{lo} \le \theta \le \theta_{hi}.

    Parameters
    ----------
    H : (n_z, n_z) array_like
        Symmetric positive definite Hessian.
    f : (n_z,) array_like
        Linear cost term.
    F : (n_z, n_theta) array_like
        Parametric linear cost term.
    G : (m, n_z) array_like
        Constraint matrix (``m`` may be 0).
    w : (m,) array_like
        Constraint right-hand side.
    S : (m, n_theta) array_like
        Parametric right-hand side.
    theta_lo, theta_hi : (n_theta,) array_like
        Finite parameter box, ``theta_lo <= theta_hi`` (equal bounds fix a parameter).

    Raises
    ------
    TypeError
        If an argument is not a real array.
    ValueError
        On a wrong shape, a non-finite entry, a non-symmetric or non-positive
        definite ``H``, or an empty box. The message names the argument.
    """

    H: np.ndarray
    f: np.ndarray
    F: np.ndarray
    G: np.ndarray
    w: np.ndarray
    S: np.ndarray
    theta_lo: np.ndarray
    theta_hi: np.ndarray
    tolerances: Tolerances = field(default_factory=Tolerances, repr=False)

    def __post_init__(self) -> None:
        H = as_float_array("H", self.H, 2)
        n_z = H.shape[0]
        require_shape("H", H, (n_z, n_z))
        if n_z == 0:
            raise ValueError("H must have at least one decision variable; got shape (0, 0)")
        f = as_float_array("f", self.f, 1)
        require_shape("f", f, (n_z,))
        theta_lo = as_float_array("theta_lo", self.theta_lo, 1)
        n_theta = theta_lo.shape[0]
        if n_theta == 0:
            raise ValueError("theta_lo must have at least one parameter; got shape (0,)")
        theta_hi = as_float_array("theta_hi", self.theta_hi, 1)
        require_shape("theta_hi", theta_hi, (n_theta,))
        F = _matrix("F", self.F, n_z, n_theta)
        G = as_float_array("G", self.G, 2) if np.size(self.G) else np.zeros((0, n_z))
        m = G.shape[0]
        require_shape("G", G, (m, n_z))
        w = as_float_array("w", self.w, 1) if np.size(self.w) else np.zeros(0)
        require_shape("w", w, (m,))
        S = _matrix("S", self.S, m, n_theta) if m else np.zeros((0, n_theta))
        if not isinstance(self.tolerances, Tolerances):
            raise TypeError(f"tolerances must be a Tolerances; got {type(self.tolerances).__name__}")

        scale = float(np.max(np.abs(H)))
        asym = float(np.max(np.abs(H - H.T)))
        if asym > self.tolerances.symmetry * scale:
            raise ValueError(
                f"H must be symmetric; max |H - H'| = {asym:.3g} exceeds "
                f"{self.tolerances.symmetry:.1e} * max |H| = {self.tolerances.symmetry * scale:.3g}"
            )
        H = 0.5 * (H + H.T)
        eig_min = float(np.linalg.eigvalsh(H)[0])
        if not eig_min > 0.0:
            raise ValueError(f"H must be positive definite; its smallest eigenvalue is {eig_min:.6g}")
        try:
            np.linalg.cholesky(H)
        except np.linalg.LinAlgError as exc:
            raise ValueError("H must be positive definite; its Cholesky factorisation failed") from exc
        bad = np.flatnonzero(theta_lo > theta_hi)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"theta_lo must not exceed theta_hi; component {i} has lo = {theta_lo[i]!r} > hi = {theta_hi[i]!r}"
            )
        for name, value in (("H", H), ("F", F), ("G", G), ("w", w), ("S", S)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "f", f)
        object.__setattr__(self, "theta_lo", theta_lo)
        object.__setattr__(self, "theta_hi", theta_hi)

    @property
    def n_z(self) -> int:
        """Number of decision variables."""
        return self.H.shape[0]

    @property
    def n_theta(self) -> int:
        """Number of parameters."""
        return self.theta_lo.shape[0]

    @property
    def n_constraints(self) -> int:
        """Number of inequality rows ``m``."""
        return self.G.shape[0]

    def objective(self, z: np.ndarray, theta: np.ndarray) -> float:
        """Return the cost ``1/2 z'Hz + (f + F theta)'z`` at one point."""
        z = np.asarray(z, dtype=float)
        return float(0.5 * z @ self.H @ z + (self.f + self.F @ np.asarray(theta, dtype=float)) @ z)

    def constraint_slack(self, z: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Return ``w + S theta - G z`` (non-negative where feasible), shape ``(m,)``."""
        return self.w + self.S @ np.asarray(theta, dtype=float) - self.G @ np.asarray(z, dtype=float)


def _matrix(name: str, value, rows: int, cols: int) -> np.ndarray:
    array = np.array(value, dtype=np.float64) if np.size(value) else np.zeros((rows, cols))
    if array.ndim == 1 and cols == 1 and array.shape == (rows,):
        array = array.reshape(rows, 1)
    array = as_float_array(name, array, 2)
    require_shape(name, array, (rows, cols))
    return array
