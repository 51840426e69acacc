r"""Symmetries of mpQP families: signed permutations that map one problem onto another.

A *signed permutation* ``g`` acts on a vector by ``(g x)_i = s_i x_{p_i}``: exact in floating
point (a copy and a sign). A :class:`ProblemMap` from a source mpQP to a target one is a
triple (``theta`` map ``T``, decision map ``P``, row permutation ``pi``) with

.. math::

    H' = P H P^\top, \quad f' = P f, \quad F' = P F T^\top, \quad
    G'_r = (G P^\top)_{\pi_r}, \quad w'_r = w_{\pi_r}, \quad S'_r = (S T^\top)_{\pi_r},
    \quad [\theta'_{lo}, \theta'_{hi}] = T [\theta_{lo}, \theta_{hi}],

so that ``z'*(T theta) = P z*(theta)`` for every ``theta`` of the source box: one solved
problem serves every problem of its orbit. Candidate maps are the signed permutations of
declared :class:`Block` s (parameters and decisions that move together, such as the three
axes of a vehicle); each is *verified* entry by entry within :attr:`Tolerances.image` of each column's magnitude.

:func:`find_orbits` sorts a family into orbits (the first member of each is its
representative) with every member's map from its representative and every representative's
stabiliser (its maps onto itself). :class:`FundamentalDomain` then lets a representative be
stored on a part of its box only: every point is mapped into the domain by an element of
the stabiliser (the lexicographically largest image over the domain's key coordinates: an
exact comparison, no arithmetic), and the domain's closure is a polyhedral cone,
:attr:`FundamentalDomain.halfspaces`.

Anchors: Danielson & Borrelli, "Symmetric Linear Model Predictive Control", IEEE TAC 60(5),
2015 (the fundamental-domain controller).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mpt._validate import readonly
from mpt.lp import LP_ABOVE, LP_OPTIMAL, maximise
from mpt.problem import MPQP
from mpt.reduce import ReducedPartition
from mpt.table_contract import canonical_elements
from mpt.tolerances import Tolerances

__all__ = [
    "SymmetryError", "SignedPermutation", "Block", "ProblemMap", "block_maps", "map_error", "image", "find_maps",
    "Orbits", "find_orbits", "FundamentalDomain", "regions_meeting",
]  # fmt: skip


class SymmetryError(ValueError):
    """Invalid blocks, maps or domains (the message names the argument)."""


def _index_vector(name: str, value: Any, n: int | None = None) -> np.ndarray:
    try:
        array = np.array(value, dtype=np.int64).reshape(-1)
    except (TypeError, ValueError):
        raise SymmetryError(f"{name} must be a sequence of integers; got {value!r}") from None
    if n is not None and array.shape != (n,):
        raise SymmetryError(f"{name} must have {n} entries; got {array.shape[0]}")
    return readonly(array)


@dataclass(frozen=True, eq=False)
class SignedPermutation:
    """``(g x)_i = sign[i] * x[perm[i]]``: a permutation with signs, exact in floating point.

    Parameters
    ----------
    perm : (n,) array_like of int
        A permutation of ``0..n-1``.
    sign : (n,) array_like of {-1, +1}
    """

    perm: np.ndarray
    sign: np.ndarray

    def __post_init__(self) -> None:
        perm = _index_vector("perm", self.perm)
        n = perm.shape[0]
        if not np.array_equal(np.sort(perm), np.arange(n)):
            raise SymmetryError(f"perm must be a permutation of 0..{n - 1}; got {perm.tolist()}")
        sign = _index_vector("sign", self.sign, n)
        if not np.all(np.abs(sign) == 1):
            raise SymmetryError(f"sign must hold only -1 and +1; got {sign.tolist()}")
        object.__setattr__(self, "perm", perm)
        object.__setattr__(self, "sign", sign)

    @classmethod
    def identity(cls, n: int) -> SignedPermutation:
        return cls(np.arange(n), np.ones(n, dtype=np.int64))

    @property
    def n(self) -> int:
        return int(self.perm.shape[0])

    @property
    def is_identity(self) -> bool:
        return bool(np.array_equal(self.perm, np.arange(self.n)) and np.all(self.sign == 1))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """``g x`` along the last axis of ``x`` (shape ``(..., n)``): exact."""
        x = np.asarray(x)
        if x.shape[-1] != self.n:
            raise SymmetryError(f"x must have {self.n} entries on its last axis; got shape {x.shape}")
        return x[..., self.perm] * self.sign.astype(x.dtype if x.dtype.kind == "f" else np.float64)

    def inverse(self) -> SignedPermutation:
        perm = np.empty_like(self.perm)
        perm[self.perm] = np.arange(self.n)
        sign = np.empty_like(self.sign)
        sign[self.perm] = self.sign
        return SignedPermutation(perm, sign)

    def compose(self, other: SignedPermutation) -> SignedPermutation:
        """``self o other``: first ``other``, then ``self``."""
        if other.n != self.n:
            raise SymmetryError(f"cannot compose permutations of {self.n} and {other.n} entries")
        return SignedPermutation(other.perm[self.perm], self.sign * other.sign[self.perm])

    def matrix(self) -> np.ndarray:
        """The orthogonal matrix ``M`` with ``M x = g x``, shape (n, n)."""
        m = np.zeros((self.n, self.n))
        m[np.arange(self.n), self.perm] = self.sign
        return m

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SignedPermutation):
            return NotImplemented
        return bool(np.array_equal(self.perm, other.perm) and np.array_equal(self.sign, other.sign))

    def __hash__(self) -> int:
        return hash((self.perm.tobytes(), self.sign.tobytes()))

    def record(self) -> dict[str, list[int]]:
        """JSON form ``{"perm": [...], "sign": [...]}``."""
        return {"perm": self.perm.tolist(), "sign": self.sign.tolist()}

    @classmethod
    def from_record(cls, record: Any) -> SignedPermutation:
        if not isinstance(record, dict) or set(record) != {"perm", "sign"}:
            raise SymmetryError(f"a signed permutation record must hold exactly 'perm' and 'sign'; got {record!r}")
        return cls(record["perm"], record["sign"])


@dataclass(frozen=True)
class Block:
    """Parameters and decisions that move together under a symmetry (one axis of a vehicle).

    Blocks of one shape may be permuted onto each other (component ``k`` onto component
    ``k``) and each block may flip its sign.

    Parameters
    ----------
    parameters : tuple of int
        Indices into theta.
    decisions : tuple of int
        Indices into z.
    """

    parameters: tuple[int, ...]
    decisions: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        for name in ("parameters", "decisions"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not all(isinstance(i, int) and not isinstance(i, bool) and i >= 0 for i in value):
                raise SymmetryError(f"Block.{name} must be a tuple of non-negative ints; got {value!r}")
        if not self.parameters:
            raise SymmetryError("Block.parameters must name at least one parameter")

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.parameters), len(self.decisions)


@dataclass(frozen=True, eq=False)
class ProblemMap:
    """A map of a source mpQP onto a target mpQP: ``z'*(theta.apply(t)) = z.apply(z*(t))``.

    Attributes
    ----------
    theta : SignedPermutation
        On the parameters.
    z : SignedPermutation
        On the decisions.
    rows : (m,) int ndarray
        Row ``r`` of the target is row ``rows[r]`` of the source.
    """

    theta: SignedPermutation
    z: SignedPermutation
    rows: np.ndarray

    def __post_init__(self) -> None:
        rows = _index_vector("rows", self.rows)
        if not np.array_equal(np.sort(rows), np.arange(rows.shape[0])):
            raise SymmetryError("rows must be a permutation of the constraint rows")
        object.__setattr__(self, "rows", rows)

    @property
    def is_identity(self) -> bool:
        return self.theta.is_identity and self.z.is_identity and bool(np.array_equal(self.rows, np.arange(self.rows.shape[0])))

    def record(self) -> dict[str, Any]:
        return {"theta": self.theta.record(), "z": self.z.record(), "rows": self.rows.tolist()}


def _block_permutations(blocks: Sequence[Block], n_theta: int, n_z: int):
    """Every signed permutation of the blocks, as (theta map, z map), the identity first."""
    blocks = list(blocks)
    seen_p: set[int] = set()
    seen_z: set[int] = set()
    for b in blocks:
        for name, idx, n, seen in (("parameters", b.parameters, n_theta, seen_p), ("decisions", b.decisions, n_z, seen_z)):
            for i in idx:
                if i >= n:
                    raise SymmetryError(f"Block.{name} index {i} is out of range (n = {n})")
                if i in seen:
                    raise SymmetryError(f"Block.{name} index {i} appears in two blocks")
                seen.add(i)
    shapes = sorted({b.shape for b in blocks})
    groups = [[k for k, b in enumerate(blocks) if b.shape == s] for s in shapes]
    per_group = [list(itertools.permutations(g)) for g in groups]
    for images in itertools.product(*per_group):
        target_of = {}
        for g, image in zip(groups, images):
            target_of.update(dict(zip(g, image)))  # block k goes where block target_of[k] was
        for signs in itertools.product((1, -1), repeat=len(blocks)):
            tp, ts = np.arange(n_theta), np.ones(n_theta, dtype=np.int64)
            zp, zs = np.arange(n_z), np.ones(n_z, dtype=np.int64)
            for k, b in enumerate(blocks):
                dst = blocks[target_of[k]]
                for i, j in zip(dst.parameters, b.parameters):  # (g x)_i = s x_j
                    tp[i], ts[i] = j, signs[k]
                for i, j in zip(dst.decisions, b.decisions):
                    zp[i], zs[i] = j, signs[k]
            yield SignedPermutation(tp, ts), SignedPermutation(zp, zs)


def block_maps(blocks: Sequence[Block], n_theta: int, n_z: int) -> list[tuple[SignedPermutation, SignedPermutation]]:
    """Every signed permutation of the blocks as ``(theta map, z map)``, the identity first.

    Blocks of equal shape (parameter and decision counts) may trade places; every block
    may flip its sign; indices outside every block stay fixed.
    """
    return list(_block_permutations(blocks, n_theta, n_z))


def _close(a: np.ndarray, b: np.ndarray) -> float:
    """The largest ``|a - b|`` relative to the largest magnitude of its column in ``a`` or ``b``.

    Column scales (a parameter's or a decision's) make the test independent of units, and
    entries that are zero by symmetry but rounding noise in one problem (1e-12 beside entries
    of 1e2) do not count as differences. A vector is one column. Zero columns must agree exactly.
    """
    a2, b2 = np.atleast_2d(a.T).T, np.atleast_2d(b.T).T  # vectors: one column
    if a2.size == 0:
        return 0.0
    scale = np.maximum(np.abs(a2).max(axis=0), np.abs(b2).max(axis=0))
    diff = np.abs(a2 - b2).max(axis=0)
    if np.any((scale == 0) & (diff > 0)):
        return np.inf
    return float(np.max(np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), 0.0)))


def _box_image(T: SignedPermutation, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = T.apply(lo), T.apply(hi)
    return np.minimum(a, b), np.maximum(a, b)


def _match_rows(source: np.ndarray, target: np.ndarray, tol: float) -> np.ndarray | None:
    """A permutation ``pi`` with ``target[r] ~ source[pi[r]]`` within ``tol`` of each column's scale, or None."""
    m = source.shape[0]
    if m == 0:
        return np.zeros(0, dtype=np.int64)
    scale = np.maximum(np.abs(source).max(axis=0), np.abs(target).max(axis=0))
    diff = np.abs(target[:, None, :] - source[None, :, :])
    ok = np.all(diff <= tol * scale[None, None, :], axis=2)  # (target row, source row)
    pi = np.full(m, -1, dtype=np.int64)
    used = np.zeros(m, dtype=bool)
    for r in range(m):
        free = np.flatnonzero(ok[r] & ~used)
        if free.size == 0:
            return None
        pi[r] = free[0]
        used[free[0]] = True
    return pi


def map_error(source: MPQP, target: MPQP, mapping: ProblemMap) -> float:
    """Largest relative difference between ``target`` and the image of ``source``.

    Every entry of ``H, f, F, G, w, S`` and of the box is compared with its image, relative
    to the largest magnitude of its column in either (a vector is one column).
    """
    T, P, pi = mapping.theta, mapping.z, mapping.rows
    if (T.n, P.n, pi.shape[0]) != (source.n_theta, source.n_z, source.n_constraints) or (
        source.n_theta, source.n_z, source.n_constraints) != (target.n_theta, target.n_z, target.n_constraints):  # fmt: skip
        raise SymmetryError("the map, the source and the target must have the same dimensions")
    Pm, Tm = P.matrix(), T.matrix()
    lo, hi = _box_image(T, source.theta_lo, source.theta_hi)
    pairs = [
        (Pm @ source.H @ Pm.T, target.H), (P.apply(source.f), target.f), (Pm @ source.F @ Tm.T, target.F),
        ((source.G @ Pm.T)[pi], target.G), (source.w[pi], target.w), ((source.S @ Tm.T)[pi], target.S),
        (lo, target.theta_lo), (hi, target.theta_hi),
    ]  # fmt: skip
    return max(_close(a, b) for a, b in pairs)


def image(source: MPQP, mapping: ProblemMap) -> MPQP:
    """The exact image of ``source`` under ``mapping`` (the mpQP that :func:`map_error` compares with).

    Signed permutations are exact in floating point: ``H' = P H P'``, ``f' = P f``, ``F' = P F T'``,
    the rows ``G' = (G P')[rows]``, ``w' = w[rows]``, ``S' = (S T')[rows]`` and the box mapped by ``T``.

    Parameters
    ----------
    source : MPQP
    mapping : ProblemMap
        Of ``source``'s dimensions.

    Returns
    -------
    MPQP

    Raises
    ------
    SymmetryError
        If the map's dimensions are not the problem's.
    """
    if not isinstance(source, MPQP):
        raise TypeError(f"source must be an mpt.MPQP; got {type(source).__name__}")
    T, P, pi = mapping.theta, mapping.z, mapping.rows
    if (T.n, P.n, pi.shape[0]) != (source.n_theta, source.n_z, source.n_constraints):
        raise SymmetryError("the map must have the problem's dimensions")
    lo, hi = _box_image(T, source.theta_lo, source.theta_hi)
    return MPQP(H=P.apply(P.apply(source.H).T).T, f=P.apply(source.f), F=T.apply(P.apply(source.F.T).T),
                G=P.apply(source.G)[pi], w=source.w[pi], S=T.apply(source.S)[pi], theta_lo=lo, theta_hi=hi)  # fmt: skip


def find_maps(source: MPQP, target: MPQP, blocks: Sequence[Block], tolerances: Tolerances | None = None) -> list[ProblemMap]:
    """Every signed block permutation that maps ``source`` onto ``target`` (verified).

    Parameters
    ----------
    source, target : MPQP
    blocks : sequence of Block
    tolerances : Tolerances, optional
        ``image``: the largest entrywise relative difference accepted (default ``Tolerances()``).

    Returns
    -------
    list of ProblemMap
        In the order of :func:`block_maps` (the identity first); empty if none maps.
    """
    for name, p in (("source", source), ("target", target)):
        if not isinstance(p, MPQP):
            raise TypeError(f"{name} must be an mpt.MPQP; got {type(p).__name__}")
    tol = (tolerances or Tolerances()).image
    if (source.n_theta, source.n_z, source.n_constraints) != (target.n_theta, target.n_z, target.n_constraints):
        return []
    found = []
    rows_src = np.hstack([source.G, source.w[:, None], source.S])
    rows_tgt = np.hstack([target.G, target.w[:, None], target.S])
    for T, P in block_maps(blocks, source.n_theta, source.n_z):
        lo, hi = _box_image(T, source.theta_lo, source.theta_hi)
        if _close(lo, target.theta_lo) > tol or _close(hi, target.theta_hi) > tol:
            continue
        Pm, Tm = P.matrix(), T.matrix()
        image = np.hstack([rows_src[:, : source.n_z] @ Pm.T, source.w[:, None], source.S @ Tm.T])
        pi = _match_rows(image, rows_tgt, tol)
        if pi is None:
            continue
        mapping = ProblemMap(T, P, pi)
        if map_error(source, target, mapping) <= tol:
            found.append(mapping)
    return found


@dataclass(frozen=True, eq=False)
class Orbits:
    """The orbits of a family of mpQPs under the signed permutations of some blocks.

    Attributes
    ----------
    representative : tuple of int
        For every member, the index of its orbit's representative (the orbit's first member).
    element : tuple of ProblemMap
        For every member, a map from its representative onto it (the identity for a representative).
    stabiliser : dict of int to tuple of ProblemMap
        For every representative, its maps onto itself (the identity first).
    errors : tuple of float
        For every member, :func:`map_error` of its ``element``.
    """

    representative: tuple[int, ...]
    element: tuple[ProblemMap, ...]
    stabiliser: dict[int, tuple[ProblemMap, ...]] = field(default_factory=dict)
    errors: tuple[float, ...] = ()

    @property
    def representatives(self) -> tuple[int, ...]:
        return tuple(sorted(self.stabiliser))

    def orbit(self, rep: int) -> tuple[int, ...]:
        return tuple(i for i, r in enumerate(self.representative) if r == rep)


def find_orbits(problems: Sequence[MPQP], blocks: Sequence[Block], tolerances: Tolerances | None = None) -> Orbits:
    """Sort ``problems`` into orbits of the signed block permutations.

    A problem joins the orbit of the first earlier representative that maps onto it (the
    first map found, in :func:`block_maps` order); otherwise it is a new representative.

    Returns
    -------
    Orbits
    """
    reps: list[int] = []
    representative: list[int] = []
    element: list[ProblemMap] = []
    errors: list[float] = []
    stabiliser: dict[int, tuple[ProblemMap, ...]] = {}
    for i, p in enumerate(problems):
        for r in reps:
            maps = find_maps(problems[r], p, blocks, tolerances)
            if maps:
                representative.append(r)
                element.append(maps[0])
                errors.append(map_error(problems[r], p, maps[0]))
                break
        else:
            own = find_maps(p, p, blocks, tolerances)
            if not own or not own[0].is_identity:
                raise SymmetryError(f"problem {i} is not mapped onto itself by the identity (a block is malformed)")
            reps.append(i)
            representative.append(i)
            element.append(own[0])
            errors.append(0.0)
            stabiliser[i] = tuple(own)
    return Orbits(tuple(representative), tuple(element), stabiliser, tuple(errors))


@dataclass(frozen=True, eq=False)
class FundamentalDomain:
    """A fundamental domain of a group of signed permutations of the parameters.

    A point ``t`` is mapped into the domain by the element whose image ``g t`` is the
    largest in the lexicographic order of the ``keys`` coordinates (the first such element
    of ``elements`` on ties): sign flips and permutations compared exactly. The closure of
    the domain is the cone :attr:`halfspaces` (``a' t <= 0`` for every row ``a``): for each
    element, the first key coordinate on which ``t - g t`` is not identically zero must be
    non-negative.

    Parameters
    ----------
    elements : tuple of SignedPermutation
        The group (closed under composition), the identity first.
    keys : tuple of int
        Coordinates compared in order; every element other than the identity must move one.
    """

    elements: tuple[SignedPermutation, ...]
    keys: tuple[int, ...]
    halfspaces: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        elements = tuple(self.elements)
        if not elements or not all(isinstance(g, SignedPermutation) for g in elements):
            raise SymmetryError("elements must be a non-empty tuple of SignedPermutation")
        n = elements[0].n
        if any(g.n != n for g in elements) or not elements[0].is_identity:
            raise SymmetryError("elements must act on one dimension, the identity first")
        if len(set(elements)) != len(elements):
            raise SymmetryError("elements must be distinct")
        group = set(elements)
        if any(a.compose(b) not in group for a in elements for b in elements):
            raise SymmetryError("elements must be closed under composition (a group)")
        keys = tuple(int(k) for k in self.keys)
        if not keys or any(not 0 <= k < n for k in keys) or len(set(keys)) != len(keys):
            raise SymmetryError(f"keys must be distinct coordinates in 0..{n - 1}; got {self.keys!r}")
        rows = []
        for g in elements[1:]:
            form = np.eye(n) - g.matrix()  # row k: (t - g t)_k
            nonzero = [k for k in keys if np.any(form[k] != 0)]
            if not nonzero:
                raise SymmetryError(f"an element moves none of the key coordinates {keys}: add keys")
            a = -form[nonzero[0]]
            rows.append(a / np.linalg.norm(a))
        unique = np.unique(np.round(np.array(rows).reshape(-1, n), 15), axis=0) if rows else np.zeros((0, n))
        object.__setattr__(self, "elements", elements)
        object.__setattr__(self, "keys", keys)
        object.__setattr__(self, "halfspaces", readonly(np.ascontiguousarray(unique)))

    @property
    def n(self) -> int:
        return self.elements[0].n

    @property
    def order(self) -> int:
        return len(self.elements)

    def canonical_element(self, t: np.ndarray) -> np.ndarray:
        """Index into :attr:`elements` of the element mapping each point into the domain, shape (P,).

        The rule of :func:`mpt.table_contract.canonical_element` (the tables' contract).

        Parameters
        ----------
        t : (n,) or (P, n) ndarray
        """
        perms = np.array([g.perm for g in self.elements])
        signs = np.array([g.sign for g in self.elements])
        return canonical_elements(t, self.keys, perms, signs)

    def canonical(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each point mapped into the domain, and the element used: ``(g_i t_i, i)``."""
        t = np.atleast_2d(np.asarray(t, dtype=np.float64))
        index = self.canonical_element(t)
        out = np.empty_like(t)
        for e in np.unique(index):
            rows = index == e
            out[rows] = self.elements[e].apply(t[rows])
        return out, index

    def record(self) -> dict[str, Any]:
        return {"keys": list(self.keys), "elements": [g.record() for g in self.elements]}


def regions_meeting(reduced: ReducedPartition, halfspaces: np.ndarray, margin: float) -> np.ndarray:
    """Whether each region meets the cone ``{t : a' t <= 0 for every row a of halfspaces}``.

    One LP per region (the largest ``s`` with ``a' t + s <= 0`` for every row over the region,
    from its Chebyshev centre); a region meets the cone when ``s >= -margin``.

    Parameters
    ----------
    reduced : ReducedPartition
    halfspaces : (q, n) ndarray
    margin : float
        Normalised distance (the domain's boundary is kept within it).

    Returns
    -------
    (N,) bool ndarray
    """
    D = np.atleast_2d(np.asarray(halfspaces, dtype=np.float64))
    n = reduced.n_theta
    if D.shape[0] == 0:
        return np.ones(reduced.n_regions, dtype=bool)
    if D.shape[1] != n:
        raise SymmetryError(f"halfspaces must have {n} columns; got shape {D.shape}")
    keep = np.zeros(reduced.n_regions, dtype=bool)
    box = np.hstack([np.vstack([np.eye(n), -np.eye(n)]), np.zeros((2 * n, 1))])
    cone = np.hstack([D, np.ones((D.shape[0], 1))])
    top = np.r_[np.zeros(n), 1.0][None, :]
    c = np.r_[np.zeros(n), 1.0]
    for r in range(reduced.n_regions):
        centre = reduced.centres[r]
        s0 = float(np.min(-D @ centre))
        if s0 >= -margin:
            keep[r] = True
            continue
        rows = reduced.region_halfspaces(r)
        A = np.vstack([np.hstack([rows[:, :-1], np.zeros((rows.shape[0], 1))]), cone, box, top])
        b = np.concatenate([rows[:, -1], np.zeros(D.shape[0]), np.ones(2 * n), [1.0]])
        result = maximise(A, b, c, np.r_[centre, s0], stop_above=-margin)
        keep[r] = result.status == LP_ABOVE or (result.status == LP_OPTIMAL and result.objective >= -margin)
    return keep
