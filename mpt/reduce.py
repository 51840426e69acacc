r"""Complexity reduction of a partition for lookup tables: :func:`reduce_partition`.

Keeps only some outputs of the optimiser law (the first move) and, **per
output component**, merges the scalar laws that agree within a tolerance, so
that regions sharing a component law share one stored law. Near-decoupled
problems (such as the three attitude axes) have few distinct laws per
component even when the joint first move has many: the number of joint laws
is close to the product of the per-component counts. Region half-spaces are
stored as references to deduplicated hyperplanes (neighbouring regions share
their common facet).

All data stays in the normalised coordinates of the partition
(``vartheta = (theta - center) / scale``, unit box, unit-norm rows).

.. math::

    u_j(\vartheta) = \ell_{j, l_j(r)}^\top [\vartheta; 1] \quad (\vartheta \in \text{region } r), \qquad
    \text{region } r = \{\vartheta : s_{rk}\, h_{i_{rk}}^\top [\vartheta; -1] \le 0\ \forall k\}.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpt.partition import Partition
from mpt.tolerances import Tolerances


@dataclass(frozen=True, eq=False)
class ReducedPartition:
    """A partition reduced to unique output laws over shared hyperplanes.

    Attributes
    ----------
    center, scale : (n,) ndarray
        The normalisation (free parameters only; the box is ``center +- scale``).
    laws : tuple of (L_j, n + 1) ndarray
        Unique scalar laws of each output ``j``, ``u_j = laws[j][l] @ [vartheta; 1]``,
        in order of first use.
    hyperplanes : (H, n + 1) ndarray
        Unique hyperplanes ``[a, b]`` (``|a| = 1``, first component above 1e-9 in
        magnitude positive), in order of first use.
    region_offsets : (N + 1,) int64 ndarray
    region_rows : (Q,) int32 ndarray
        Signed references: ``+(h + 1)`` is ``a_h' x <= b_h``, ``-(h + 1)`` is ``-a_h' x <= -b_h``.
    region_law : (N, n_out) int32 ndarray
        Law of each region for each output.
    centres : (N, n) ndarray
        An interior point of each region (its Chebyshev centre).
    radii : (N,) ndarray
    law_tolerance, hyperplane_tolerance : float
        The absolute tolerances used to merge laws (the largest over the outputs: a merged law
        differs from a region's own law by at most this anywhere in the unit box) and hyperplanes.
    counts : dict
        Before/after counts: regions, laws, halfspace rows, hyperplanes.
    """

    center: np.ndarray
    scale: np.ndarray
    laws: tuple[np.ndarray, ...]
    hyperplanes: np.ndarray
    region_offsets: np.ndarray
    region_rows: np.ndarray
    region_law: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    law_tolerance: float
    hyperplane_tolerance: float
    counts: dict[str, Any] = field(default_factory=dict)

    @property
    def n_regions(self) -> int:
        return int(self.region_law.shape[0])

    @property
    def n_outputs(self) -> int:
        return len(self.laws)

    @property
    def n_laws(self) -> tuple[int, ...]:
        """Distinct laws per output."""
        return tuple(int(l.shape[0]) for l in self.laws)

    @property
    def n_theta(self) -> int:
        return int(self.center.shape[0])

    def region_halfspaces(self, r: int) -> np.ndarray:
        """Half-spaces ``[a, b]`` of region ``r``, shape ``(q, n + 1)``."""
        refs = self.region_rows[self.region_offsets[r] : self.region_offsets[r + 1]]
        return _signed_rows(self.hyperplanes, refs)

    def rows_of(self, regions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices into ``region_rows`` of the rows of ``regions`` (K,) concatenated, and their offsets (K + 1,)."""
        regions = np.asarray(regions, dtype=np.int64)
        offsets = self.region_offsets.astype(np.int64)
        counts = offsets[regions + 1] - offsets[regions]
        sub = np.concatenate([[0], np.cumsum(counts)])
        return np.repeat(offsets[regions] - sub[:-1], counts) + np.arange(int(sub[-1])), sub

    def all_halfspaces(self) -> np.ndarray:
        """Half-spaces of every region, concatenated in region order, shape ``(Q, n + 1)``."""
        return _signed_rows(self.hyperplanes, self.region_rows)

    def locate(self, unit: np.ndarray, tol: float) -> np.ndarray:
        """Sequential search: first region holding each normalised point (-1 if none).

        Parameters
        ----------
        unit : (P, n) ndarray
        tol : float
            Facet slack (normalised distance).
        """
        from mpt import native

        rows = self.all_halfspaces()
        return native.locate(self.region_offsets, rows[:, :-1], rows[:, -1], np.atleast_2d(unit), tol, tol)[0]

    def evaluate(self, laws: np.ndarray, unit: np.ndarray) -> np.ndarray:
        """Evaluate per-output laws ``laws[i, j]`` at ``unit[i]`` (NaN where negative), shape ``(P, n_out)``.

        Parameters
        ----------
        laws : (P, n_out) int ndarray
            Law index per point and output (e.g. ``region_law[region]``).
        unit : (P, n) ndarray
        """
        unit = np.atleast_2d(unit)
        laws = np.atleast_2d(np.asarray(laws))
        out = np.full(laws.shape, np.nan)
        for j, table in enumerate(self.laws):
            ok = laws[:, j] >= 0
            L = table[laws[ok, j]]
            out[ok, j] = np.einsum("pj,pj->p", L[:, :-1], unit[ok]) + L[:, -1]
        return out


def _signed_rows(hyperplanes: np.ndarray, refs: np.ndarray) -> np.ndarray:
    refs = np.asarray(refs)
    sign = np.where(refs > 0, 1.0, -1.0)
    return hyperplanes[np.abs(refs) - 1] * sign[:, None]


def _canonical_sign(rows: np.ndarray) -> np.ndarray:
    """+1 or -1 per row so that the first coefficient above 1e-9 in magnitude becomes positive."""
    a = rows[:, :-1]
    big = np.abs(a) > 1e-9
    first = np.argmax(big, axis=1)
    lead = a[np.arange(a.shape[0]), first]
    return np.where(lead >= 0, 1.0, -1.0)


def _dedup(rows: np.ndarray, tol: float, norm: str = "max") -> tuple[np.ndarray, np.ndarray]:
    """Merge rows (flattened vectors) that agree within ``tol``; first occurrence wins.

    ``norm`` is "max" (largest difference) or "l1" (sum of differences: for laws ``[a, b]`` it bounds
    the difference of the two laws anywhere in the unit box).

    Returns the unique rows (in order of first occurrence) and the index of each input row's
    representative. Rows are bucketed on a grid 1000 times coarser than ``tol``; rows that
    agree within ``tol`` but straddle a grid line stay separate (harmless: one more copy).
    """
    if rows.shape[0] == 0:
        return rows.copy(), np.zeros(0, dtype=np.int64)
    quantum = 1e3 * tol if tol > 0 else 0.0
    keys = np.round(rows / quantum).astype(np.int64) if quantum > 0 else None
    buckets: dict[bytes, list[int]] = {}
    rep = np.empty(rows.shape[0], dtype=np.int64)
    unique: list[int] = []
    for i in range(rows.shape[0]):
        key = keys[i].tobytes() if keys is not None else rows[i].tobytes()
        members = buckets.setdefault(key, [])
        for u in members:
            diff = np.abs(rows[unique[u]] - rows[i])
            if (diff.sum() if norm == "l1" else diff.max()) <= tol:
                rep[i] = u
                break
        else:
            members.append(len(unique))
            rep[i] = len(unique)
            unique.append(i)
    return rows[unique].copy(), rep


def reduce_partition(
    partition: Partition,
    outputs: slice | np.ndarray | None = None,
    tolerances: Tolerances | None = None,
) -> ReducedPartition:
    """Reduce a partition to unique output laws over deduplicated hyperplanes.

    Parameters
    ----------
    partition : Partition
    outputs : slice or index array, optional
        Rows of the optimiser law to keep (e.g. ``slice(0, n_u)`` for the
        first move); all by default.
    tolerances : Tolerances, optional
        ``law`` (the largest difference of two merged laws anywhere in the unit box, relative
        to the output's largest magnitude at the region centres, at least 1) and
        ``hyperplane`` (absolute, unit rows) merge tolerances; the partition's by default.

    Returns
    -------
    ReducedPartition
    """
    if not isinstance(partition, Partition):
        raise TypeError(f"partition must be an mpt.Partition; got {type(partition).__name__}")
    tol = tolerances or partition.tolerances
    outputs = slice(None) if outputs is None else outputs
    laws_full = partition.laws_unit[:, outputs, :]
    N, n_out = laws_full.shape[0], laws_full.shape[1]
    centres = np.hstack([partition.centres_unit, np.ones((N, 1))])
    laws = []
    region_law = np.zeros((N, n_out), dtype=np.int32)
    law_tols = []
    for j in range(n_out):
        size = float(np.max(np.abs(np.einsum("rk,rk->r", laws_full[:, j, :], centres)))) if N else 1.0
        law_tols.append(tol.law * max(size, 1.0))
        unique, rep = _dedup(laws_full[:, j, :], law_tols[-1], "l1")
        laws.append(np.ascontiguousarray(unique))
        region_law[:, j] = rep
    rows = np.column_stack([partition.A_unit, partition.b_unit])
    sign = _canonical_sign(rows) if rows.shape[0] else np.zeros(0)
    hps, rep = _dedup(rows * sign[:, None], tol.hyperplane)
    refs = ((rep + 1) * sign).astype(np.int32)
    norm = partition.normalization
    free = norm.free
    joint = np.unique(region_law, axis=0).shape[0] if N else 0
    counts = {
        "regions": N,
        "laws_before": N,
        "laws": [int(l.shape[0]) for l in laws],
        "joint_laws": int(joint),
        "halfspaces": int(rows.shape[0]),
        "hyperplanes": int(hps.shape[0]),
    }
    arrays = dict(
        center=norm.center[free].copy(),
        scale=norm.scale[free].copy(),
        hyperplanes=np.ascontiguousarray(hps),
        region_offsets=partition.row_offsets.astype(np.int64).copy(),
        region_rows=refs,
        region_law=region_law,
        centres=partition.centres_unit.copy(),
        radii=partition.radii.copy(),
    )
    for a in (*arrays.values(), *laws):
        a.setflags(write=False)
    return ReducedPartition(**arrays, laws=tuple(laws), law_tolerance=max(law_tols, default=tol.law),
                            hyperplane_tolerance=tol.hyperplane, counts=counts)  # fmt: skip


def subset_partition(reduced: ReducedPartition, regions: np.ndarray) -> ReducedPartition:
    """The reduced partition of the regions ``regions`` only (in that order).

    Hyperplanes and laws no kept region uses are dropped (the others keep their order), so a
    table of a part of the box stores only what that part needs.

    Parameters
    ----------
    reduced : ReducedPartition
    regions : (K,) int array_like
        Distinct region indices.

    Returns
    -------
    ReducedPartition
    """
    regions = np.asarray(regions, dtype=np.int64).reshape(-1)
    if regions.size and (regions.min() < 0 or regions.max() >= reduced.n_regions or np.unique(regions).size != regions.size):
        raise ValueError(f"regions must be distinct region indices below {reduced.n_regions}")
    rows, offsets = reduced.rows_of(regions)
    refs = reduced.region_rows[rows].astype(np.int64)
    used_hp, hp_index = np.unique(np.abs(refs) - 1, return_inverse=True)
    new_refs = ((hp_index.reshape(-1) + 1) * np.sign(refs)).astype(np.int32)
    region_law = reduced.region_law[regions]
    laws, new_law = [], np.zeros_like(region_law)
    for j, table in enumerate(reduced.laws):
        used, index = np.unique(region_law[:, j], return_inverse=True)
        laws.append(np.ascontiguousarray(table[used]))
        new_law[:, j] = index.reshape(-1)
    arrays = dict(
        center=reduced.center, scale=reduced.scale,
        hyperplanes=np.ascontiguousarray(reduced.hyperplanes[used_hp]), region_offsets=offsets.astype(np.int64),
        region_rows=new_refs, region_law=new_law.astype(np.int32), centres=reduced.centres[regions].copy(),
        radii=reduced.radii[regions].copy(),
    )  # fmt: skip
    for a in (*arrays.values(), *laws):
        if a.flags.writeable:
            a.setflags(write=False)
    counts = dict(reduced.counts)
    counts.update(regions=int(regions.size), laws=[int(l.shape[0]) for l in laws],
                  joint_laws=int(np.unique(new_law, axis=0).shape[0]) if regions.size else 0,
                  halfspaces=int(new_refs.size), hyperplanes=int(used_hp.size))  # fmt: skip
    return ReducedPartition(**arrays, laws=tuple(laws), law_tolerance=reduced.law_tolerance,
                            hyperplane_tolerance=reduced.hyperplane_tolerance, counts=counts)  # fmt: skip
