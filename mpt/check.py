"""Verification of a partition against an online QP and its own invariants: :func:`check_partition`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpt.oracle import ORACLES, QPOracle
from mpt.partition import Partition
from mpt.problem import MPQP


@dataclass(frozen=True)
class CheckReport:
    """Outcome of :func:`check_partition`.

    Attributes
    ----------
    n_samples : int
        Parameters sampled (uniform in the box, plus any extra points given).
    n_feasible : int
        Samples at which the online QP is feasible.
    holes : int
        Feasible samples in no region.
    overlaps : int
        Samples strictly inside (beyond the facet tolerance) two or more regions.
    spurious : int
        Samples located in a region although the online QP is infeasible there.
    max_error : float
        max over located feasible samples of ``|z_table - z_qp|_inf``.
    max_error_relative : float
        The same, divided by ``1 + |z_qp|_inf``.
    worst_theta : (n_theta,) ndarray or None
        Parameter of the largest error.
    max_kkt : float
        Largest scaled KKT residual over the regions' Chebyshev centres.
    worst_kkt_region : int
        Region of that residual (-1 without regions).
    oracle : str
        Online solver used.
    oracle_failures : int
        Samples where the oracle (and the referee, if any) reported neither a solution nor
        infeasibility reliably.
    refereed : int
        Samples the referee solver answered because the oracle gave no verdict.
    """

    n_samples: int
    n_feasible: int
    holes: int
    overlaps: int
    spurious: int
    max_error: float
    max_error_relative: float
    worst_theta: np.ndarray | None
    max_kkt: float
    worst_kkt_region: int
    oracle: str
    oracle_failures: int = 0
    refereed: int = 0
    errors: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    def passed(self, error_tol: float = 1e-7, kkt_tol: float = 1e-7) -> bool:
        """True when there are no holes, overlaps or spurious points and the errors are within tolerance."""
        return (
            self.holes == 0
            and self.overlaps == 0
            and self.spurious == 0
            and self.max_error <= error_tol
            and self.max_kkt <= kkt_tol
        )

    def as_dict(self) -> dict[str, Any]:
        return {
            "n_samples": self.n_samples,
            "n_feasible": self.n_feasible,
            "holes": self.holes,
            "overlaps": self.overlaps,
            "spurious": self.spurious,
            "max_error": self.max_error,
            "max_error_relative": self.max_error_relative,
            "worst_theta": None if self.worst_theta is None else self.worst_theta.tolist(),
            "max_kkt": self.max_kkt,
            "worst_kkt_region": self.worst_kkt_region,
            "oracle": self.oracle,
            "oracle_failures": self.oracle_failures,
            "refereed": self.refereed,
        }


def check_partition(
    problem: MPQP,
    partition: Partition,
    n_samples: int,
    rng: np.random.Generator,
    oracle: str = "daqp",
    extra_points: np.ndarray | None = None,
    referee: str | None = "auto",
) -> CheckReport:
    """Compare a partition with a tight online QP at sampled parameters and check its invariants.

    Parameters
    ----------
    problem : MPQP
        The problem the partition claims to solve.
    partition : Partition
    n_samples : int
        Uniform samples in the parameter box.
    rng : numpy.random.Generator
        Source of the samples (seed it for reproducible checks).
    oracle : {"daqp", "clarabel", "osqp"}
        The online solver.
    extra_points : (P, n_theta) array_like, optional
        More parameters to check (e.g. closed-loop trajectories, facet neighbourhoods).
    referee : {"auto", "daqp", "clarabel", "osqp"} or None
        A second solver asked where the oracle gives no verdict (an active-set solver can
        cycle or misjudge feasibility on nearly degenerate QPs); ``"auto"``: Clarabel, or
        DAQP when the oracle is Clarabel; None: no referee.

    Returns
    -------
    CheckReport
    """
    if not isinstance(problem, MPQP):
        raise TypeError(f"problem must be an mpt.MPQP; got {type(problem).__name__}")
    if not isinstance(partition, Partition):
        raise TypeError(f"partition must be an mpt.Partition; got {type(partition).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator; got {type(rng).__name__}")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
        raise ValueError(f"n_samples must be a non-negative integer; got {n_samples!r}")
    theta = rng.uniform(problem.theta_lo, problem.theta_hi, size=(int(n_samples), problem.n_theta))
    if extra_points is not None:
        extra = np.asarray(extra_points, dtype=float).reshape(-1, problem.n_theta)
        theta = np.vstack([theta, np.clip(extra, problem.theta_lo, problem.theta_hi)])
    if referee is not None and referee != "auto" and referee not in ORACLES:
        raise ValueError(f"referee must be 'auto', one of {ORACLES} or None; got {referee!r}")
    qp = QPOracle(problem, oracle)
    if referee == "auto":
        referee = "daqp" if oracle == "clarabel" else "clarabel"
    second: QPOracle | None = None
    refereed = 0
    z_qp = np.full((theta.shape[0], problem.n_z), np.nan)
    feasible = np.zeros(theta.shape[0], dtype=bool)
    infeasible = np.zeros(theta.shape[0], dtype=bool)
    for i, t in enumerate(theta):
        sol = qp.solve(t)
        if not sol.solved and not sol.infeasible and referee is not None:
            second = second or QPOracle(problem, referee)
            sol = second.solve(t)
            refereed += 1
        feasible[i], infeasible[i] = sol.solved, sol.infeasible
        if sol.solved:
            z_qp[i] = sol.z
    first, inner = partition.locate_all(theta)
    located = first >= 0
    z_tab = partition.evaluate_in(first, theta)
    ok = located & feasible
    err = np.zeros(theta.shape[0])
    err[ok] = np.max(np.abs(z_tab[ok] - z_qp[ok]), axis=1)
    rel = np.zeros(theta.shape[0])
    rel[ok] = err[ok] / (1.0 + np.max(np.abs(z_qp[ok]), axis=1))
    worst = int(np.argmax(err)) if ok.any() else -1
    kkt, worst_region = kkt_residuals(problem, partition)
    return CheckReport(
        n_samples=int(theta.shape[0]),
        n_feasible=int(feasible.sum()),
        holes=int(np.count_nonzero(feasible & ~located)),
        overlaps=int(np.count_nonzero(inner >= 2)),
        spurious=int(np.count_nonzero(located & infeasible)),
        max_error=float(err.max()) if ok.any() else 0.0,
        max_error_relative=float(rel.max()) if ok.any() else 0.0,
        worst_theta=theta[worst].copy() if worst >= 0 else None,
        max_kkt=float(kkt.max()) if kkt.size else 0.0,
        worst_kkt_region=int(worst_region),
        oracle=oracle,
        errors=err,
        oracle_failures=int(np.count_nonzero(~feasible & ~infeasible)),
        refereed=refereed,
    )


def kkt_residual(
    problem: MPQP, theta: np.ndarray, z: np.ndarray, active: tuple[int, ...] | list[int], lam: np.ndarray
) -> float:
    """Scaled KKT residual of a primal-dual pair ``(z, lam)`` of the QP at one parameter.

    The residual is the largest of: stationarity ``|Hz + f + F theta + G_A' lambda|``
    (relative to the magnitude of its terms), primal infeasibility of any row,
    the slack of the active rows and negative multipliers (relative to
    ``1 + |rhs|`` and ``1 + |lambda|``).

    Parameters
    ----------
    problem : MPQP
    theta : (n_theta,) ndarray
    z : (n_z,) ndarray
    active : sequence of int
        Rows ``A`` of ``G z <= w + S theta`` that carry the multipliers.
    lam : (len(active),) ndarray
        Their multipliers.

    Returns
    -------
    float
    """
    act = np.asarray(list(active), dtype=np.intp)
    z = np.asarray(z, dtype=float)[None, :]
    theta = np.asarray(theta, dtype=float)[None, :]
    return float(_kkt_batch(problem, theta, z, np.zeros(act.size, dtype=np.intp), act, np.asarray(lam, dtype=float))[0])


def _kkt_batch(
    problem: MPQP, theta: np.ndarray, z: np.ndarray, owner: np.ndarray, act: np.ndarray, lam: np.ndarray
) -> np.ndarray:
    """:func:`kkt_residual` of ``P`` pairs at once: ``theta`` (P, n_theta), ``z`` (P, n_z); multiplier
    ``lam[k]`` of row ``act[k]`` belongs to pair ``owner[k]`` (non-decreasing). Returns (P,)."""
    H, G, F, f, S, w = problem.H, problem.G, problem.F, problem.f, problem.S, problem.w
    P = z.shape[0]
    q = f + theta @ F.T
    Hz = z @ H.T
    GtLam = np.zeros_like(z)
    np.add.at(GtLam, owner, G[act] * lam[:, None])
    scale = 1.0 + np.abs(Hz).max(axis=1) + np.abs(q).max(axis=1) + np.abs(GtLam).max(axis=1)
    res = np.abs(Hz + q + GtLam).max(axis=1) / scale
    if G.shape[0]:
        rhs = w + theta @ S.T
        slack = rhs - z @ G.T
        row_scale = 1.0 + np.abs(rhs) + np.abs(z) @ np.abs(G).T
        res = np.maximum(res, np.max(np.maximum(-slack, 0.0) / row_scale, axis=1))
        if act.size:
            tight = np.abs(slack[owner, act]) / row_scale[owner, act]
            lam_scale = np.zeros(P)
            np.maximum.at(lam_scale, owner, np.abs(lam))
            negative = np.maximum(-lam, 0.0) / (1.0 + lam_scale[owner])
            np.maximum.at(res, owner, np.maximum(tight, negative))
    return res


def kkt_residuals(problem: MPQP, partition: Partition, chunk: int = 16384) -> tuple[np.ndarray, int]:
    """Scaled KKT residual (:func:`kkt_residual`) of every region's laws at its Chebyshev centre.

    The laws are evaluated as the partition evaluates them (the optimiser law in the normalised
    coordinates, the multipliers as solved at the centre, :attr:`Partition.lambda_centres`), in
    chunks of ``chunk`` regions at once.

    Returns
    -------
    residuals : (N,) ndarray
    worst : int
        Region of the largest residual, -1 without regions.
    """
    N = len(partition)
    out = np.zeros(N)
    offsets = partition.active_offsets
    for lo in range(0, N, chunk):
        hi = min(N, lo + chunk)
        c = partition.centres_unit[lo:hi]
        laws = partition.laws_unit[lo:hi]
        z = np.einsum("pij,pj->pi", laws[:, :, :-1], c) + laws[:, :, -1]
        a_lo, a_hi = int(offsets[lo]), int(offsets[hi])
        owner = np.repeat(np.arange(hi - lo), np.diff(offsets[lo : hi + 1]))
        out[lo:hi] = _kkt_batch(
            problem, partition.normalization.from_unit(c), z, owner,
            partition.active_indices[a_lo:a_hi].astype(np.intp), partition.lambda_centres[a_lo:a_hi],
        )  # fmt: skip
    return out, (int(np.argmax(out)) if N else -1)
