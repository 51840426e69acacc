"""The explicit solution of an mpQP: critical regions with affine laws over the parameter box."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpt import native
from mpt.normalization import Normalization
from mpt.problem import MPQP
from mpt.region import CriticalRegion
from mpt.status import SolveStatus
from mpt.tolerances import Tolerances


@dataclass(frozen=True)
class SolveStats:
    """Counters and timings of one solve.

    Attributes
    ----------
    solve_time : float
        Wall-clock seconds of the whole solve.
    candidates : int
        Active sets evaluated.
    by_status : dict
        Candidates per :class:`mpt.status.CandidateStatus` name.
    lps, lp_iterations, lp_failures : int
        LPs solved by the native kernels, their iterations, and LPs that hit the iteration limit.
    repair_probes : int
        Facets probed by the coverage repair.
    repair_regions : int
        Regions the coverage repair found (0 on a complete exploration).
    unresolved_facets : int
        Probed facets beyond which no optimal active set could be identified.
    small_facets : int
        Facets too small (inscribed radius below ~1e-7) to probe beyond.
    boundary_facets : int
        Facets the coverage repair did not probe because a Farkas certificate shows the QP
        infeasible beyond them (they bound the feasible parameter set).
    rounds : int
        Exploration rounds (chunks).
    """

    solve_time: float = 0.0
    candidates: int = 0
    by_status: dict[str, int] = field(default_factory=dict)
    lps: int = 0
    lp_iterations: int = 0
    lp_failures: int = 0
    repair_probes: int = 0
    repair_regions: int = 0
    unresolved_facets: int = 0
    small_facets: int = 0
    boundary_facets: int = 0
    rounds: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {
            "solve_time": self.solve_time,
            "candidates": self.candidates,
            "by_status": dict(self.by_status),
            "lps": self.lps,
            "lp_iterations": self.lp_iterations,
            "lp_failures": self.lp_failures,
            "repair_probes": self.repair_probes,
            "repair_regions": self.repair_regions,
            "unresolved_facets": self.unresolved_facets,
            "small_facets": self.small_facets,
            "boundary_facets": self.boundary_facets,
            "rounds": self.rounds,
        }


@dataclass(frozen=True, eq=False)
class Partition:
    """Critical regions covering the feasible part of the parameter box.

    Regions are stored in the normalised coordinates the solver worked in
    (``normalization``; unit box, unit-norm half-space rows) as flat arrays;
    :attr:`regions` presents them one by one in original coordinates.

    Attributes
    ----------
    problem : MPQP
    normalization : Normalization
    status : SolveStatus
    tolerances : Tolerances
    active_offsets : (N + 1,) int64 ndarray
        Region ``r``'s active rows are ``active_indices[active_offsets[r]:active_offsets[r + 1]]``.
    active_indices : (sum |A_r|,) int32 ndarray
    row_offsets : (N + 1,) int64 ndarray
        Region ``r``'s half-spaces are rows ``row_offsets[r]:row_offsets[r + 1]`` of ``A_unit``, ``b_unit``.
    A_unit : (sum q_r, n_free) ndarray
    b_unit : (sum q_r,) ndarray
    facet_ids : (sum q_r,) int32 ndarray
    centres_unit : (N, n_free) ndarray
    radii : (N,) ndarray
    laws_unit : (N, n_z, n_free + 1) ndarray
        Optimiser laws ``z = laws_unit[r] @ [vartheta; 1]``.
    lambdas_unit : (sum |A_r|, n_free + 1) ndarray
        Multiplier laws, aligned with ``active_indices``.
    lambda_centres : (sum |A_r|,) ndarray, optional
        The multipliers at each region's Chebyshev centre, solved there by the
        solver (not evaluated from the law: in a thin region the law can be steep,
        and its rounded coefficients lose ``eps |law| |theta|`` to cancellation);
        :meth:`CriticalRegion.multipliers` evaluates the law about the centre from
        them. Default: the laws evaluated at the centres.
    stats : SolveStats
    """

    problem: MPQP
    normalization: Normalization
    status: SolveStatus
    tolerances: Tolerances
    active_offsets: np.ndarray
    active_indices: np.ndarray
    row_offsets: np.ndarray
    A_unit: np.ndarray
    b_unit: np.ndarray
    facet_ids: np.ndarray
    centres_unit: np.ndarray
    radii: np.ndarray
    laws_unit: np.ndarray
    lambdas_unit: np.ndarray
    lambda_centres: np.ndarray | None = None
    stats: SolveStats = field(default_factory=SolveStats)

    def __post_init__(self) -> None:
        n_free = self.normalization.n_free
        N = self.radii.shape[0]
        checks = {
            "active_offsets": (self.active_offsets.shape == (N + 1,)),
            "row_offsets": (self.row_offsets.shape == (N + 1,)),
            "A_unit": (self.A_unit.ndim == 2 and self.A_unit.shape[1] == n_free),
            "b_unit": (self.b_unit.shape == (self.A_unit.shape[0],)),
            "facet_ids": (self.facet_ids.shape == (self.A_unit.shape[0],)),
            "centres_unit": (self.centres_unit.shape == (N, n_free)),
            "laws_unit": (self.laws_unit.shape == (N, self.problem.n_z, n_free + 1)),
            "lambdas_unit": (self.lambdas_unit.shape == (self.active_indices.shape[0], n_free + 1)),
        }
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"Partition.{name} has an inconsistent shape {getattr(self, name).shape}")
        if N and (self.row_offsets[-1] != self.A_unit.shape[0] or self.active_offsets[-1] != self.active_indices.shape[0]):
            raise ValueError("Partition offsets do not match the stored rows")
        if self.lambda_centres is None:  # the laws evaluated at the centres
            owner = np.repeat(np.arange(N), np.diff(self.active_offsets))
            at_centre = np.einsum("ij,ij->i", self.lambdas_unit[:, :-1], self.centres_unit[owner])
            object.__setattr__(self, "lambda_centres", at_centre + self.lambdas_unit[:, -1])
        elif np.shape(self.lambda_centres) != (self.active_indices.shape[0],):
            raise ValueError(f"Partition.lambda_centres has an inconsistent shape {np.shape(self.lambda_centres)}")
        for name in ("active_offsets", "active_indices", "row_offsets", "A_unit", "b_unit", "facet_ids",
                     "centres_unit", "radii", "laws_unit", "lambdas_unit", "lambda_centres"):  # fmt: skip
            getattr(self, name).setflags(write=False)

    # -- size -----------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.radii.shape[0])

    @property
    def n_regions(self) -> int:
        return len(self)

    @property
    def regions(self) -> Sequence[CriticalRegion]:
        """The regions as :class:`CriticalRegion` objects (built on access)."""
        return _RegionView(self)

    def active_set(self, r: int) -> tuple[int, ...]:
        """Active rows of region ``r``."""
        return tuple(int(i) for i in self.active_indices[self.active_offsets[r] : self.active_offsets[r + 1]])

    def region(self, r: int) -> CriticalRegion:
        """Region ``r`` in original coordinates."""
        if not 0 <= r < len(self):
            raise IndexError(f"region index {r} out of range for {len(self)} regions")
        norm = self.normalization
        lo, hi = self.row_offsets[r], self.row_offsets[r + 1]
        A, b = norm.halfspaces_to_original(self.A_unit[lo:hi], self.b_unit[lo:hi])
        K, k = norm.law_to_original(self.laws_unit[r])
        alo, ahi = self.active_offsets[r], self.active_offsets[r + 1]
        L, l = norm.law_to_original(self.lambdas_unit[alo:ahi])
        return CriticalRegion(
            index=r,
            active_set=self.active_set(r),
            A=A,
            b=b,
            K=K,
            k=k,
            L=L,
            l=l,
            lambda_centre=self.lambda_centres[alo:ahi].copy(),
            centre=norm.from_unit(self.centres_unit[r]),
            radius=float(self.radii[r]),
            facet_ids=self.facet_ids[lo:hi].copy(),
        )

    # -- queries --------------------------------------------------------------
    def _as_batch(self, theta: Any) -> tuple[np.ndarray, bool]:
        theta = np.asarray(theta, dtype=float)
        n = self.problem.n_theta
        single = theta.ndim == 1
        batch = theta.reshape(1, -1) if single else theta
        if batch.ndim != 2 or batch.shape[1] != n:
            raise ValueError(f"theta must have shape ({n},) or (N, {n}); got {theta.shape}")
        return batch, single

    def in_box(self, theta: Any) -> np.ndarray | bool:
        """Whether each ``theta`` lies in the parameter box (within ``tolerances.box``)."""
        batch, single = self._as_batch(theta)
        result = self._in_box(batch)
        return bool(result[0]) if single else result

    def _in_box(self, batch: np.ndarray) -> np.ndarray:
        norm = self.normalization
        tol = self.tolerances.box
        ok = np.all(np.isfinite(batch), axis=1)
        fixed = np.flatnonzero(norm.scale == 0)
        if fixed.size:
            dev = np.abs(batch[:, fixed] - norm.center[fixed])
            ok &= np.all(dev <= tol * (1.0 + np.abs(norm.center[fixed])), axis=1)
        with np.errstate(invalid="ignore"):
            ok &= np.all(np.abs(norm.to_unit(batch)) <= 1.0 + tol, axis=1)
        return ok

    def locate(self, theta: Any) -> int | np.ndarray:
        """Index of the first region containing ``theta`` (sequential search), -1 outside.

        Parameters
        ----------
        theta : (n_theta,) or (N, n_theta) array_like

        Returns
        -------
        int or (N,) int ndarray
            Ties on shared facets go to the lowest region index; points
            outside the box, in no region, or non-finite give -1.
        """
        batch, single = self._as_batch(theta)
        first, _ = self.locate_all(batch)
        return int(first[0]) if single else first

    def locate_all(self, theta: Any, inner_tol: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Sequential search reporting, per point, the first region and how many regions hold it strictly.

        Returns
        -------
        first : (N,) int ndarray
            As :meth:`locate`.
        inner : (N,) int ndarray
            Number of regions containing the point with a margin of
            ``inner_tol`` (default ``tolerances.facet``) inside every facet:
            more than one means the regions overlap beyond the facet tolerance.
        """
        batch, _ = self._as_batch(theta)
        inside = self._in_box(batch)
        N = batch.shape[0]
        first = np.full(N, -1, dtype=np.intc)
        inner = np.zeros(N, dtype=np.intc)
        idx = np.flatnonzero(inside)
        if idx.size and len(self):
            f, c = native.locate(
                self.row_offsets, self.A_unit, self.b_unit, self.normalization.to_unit(batch[idx]),
                self.tolerances.facet, self.tolerances.facet if inner_tol is None else inner_tol,
            )  # fmt: skip
            first[idx] = f
            inner[idx] = c
        return first, inner

    def evaluate(self, theta: Any) -> np.ndarray:
        """The optimiser ``z*(theta)`` from the region found by :meth:`locate` (NaN outside).

        Returns
        -------
        (n_z,) or (N, n_z) ndarray
        """
        batch, single = self._as_batch(theta)
        region = np.atleast_1d(self.locate(batch))
        z = self.evaluate_in(region, batch)
        return z[0] if single else z

    def evaluate_in(self, region: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Evaluate the law of ``region[i]`` at ``theta[i]`` (NaN where ``region[i] < 0``)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        region = np.asarray(region)
        out = np.full((theta.shape[0], self.problem.n_z), np.nan)
        ok = region >= 0
        if np.any(ok):
            unit = self.normalization.to_unit(theta[ok])
            laws = self.laws_unit[region[ok]]
            out[ok] = np.einsum("pij,pj->pi", laws[:, :, :-1], unit) + laws[:, :, -1]
        return out

    def summary(self) -> dict[str, Any]:
        """Counts for reports: regions, rows, active-set sizes, status and stats."""
        q = np.diff(self.row_offsets)
        k = np.diff(self.active_offsets)
        return {
            "status": self.status.name,
            "regions": len(self),
            "halfspaces": int(q.sum()),
            "mean_halfspaces": float(q.mean()) if len(self) else 0.0,
            "max_active": int(k.max()) if len(self) else 0,
            "min_radius": float(self.radii.min()) if len(self) else 0.0,
            **self.stats.as_dict(),
        }


class _RegionView(Sequence):
    def __init__(self, partition: Partition) -> None:
        self._p = partition

    def __len__(self) -> int:
        return len(self._p)

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return [self._p.region(j) for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        return self._p.region(i)

    def __iter__(self) -> Iterator[CriticalRegion]:
        for i in range(len(self)):
            yield self._p.region(i)
