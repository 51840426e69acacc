"""Loading and evaluating a table set with numpy only: :func:`load_tables`, :class:`TableSet`.

A table set is refused (:class:`TableError`, naming the file and the failed check) unless
its manifest checksum, every data file's size and sha256, every array's dtype and shape and
every index are consistent, so a loaded table can never make the evaluator read out of
bounds or walk forever. See ``docs/table-format.md``.
"""

from __future__ import annotations

import hashlib
import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from uqh_empc.config import Config, config_from_dict
from uqh_empc.loops import loop_spec
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.source import ModeModel
from uqh_empc.runtime.status import Status

__all__ = ["TableError", "ControllerTable", "Evaluation", "TableSet", "load_tables", "read_manifest", "manifest_checksum", "embedded_bytes"]


_UNSET = object()
_NO_MODES = MappingProxyType({})  # the modes of a loop without any
_STATUS = tuple(Status(v) for v in range(max(Status) + 1))


ONE_SHOT_CANDIDATES = 4096
"""List-leaf candidates of a batch up to which every candidate is checked at once (one point's
list: no Python loop); larger batches are checked rank by rank, only for unresolved points."""


def _dot(rows: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Row-wise dot products ``sum_i rows[p, i] * t[p, i]`` summed left to right (the C runtime's order)."""
    s = rows[:, 0] * t[:, 0]
    for i in range(1, rows.shape[1]):
        s = s + rows[:, i] * t[:, i]
    return s


def _dot_rows(columns: np.ndarray, rows: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``sum_i columns[i][rows[k]] * t[points[k], i]`` for every k, summed left to right as :func:`_dot`
    (the same roundings), gathering one column at a time: ``columns`` is the (n + 1, H) transpose
    of the hyperplane rows, ``t`` (P, n)."""
    s = np.take(columns[0], rows) * np.take(t[:, 0], points)
    term = np.empty_like(s)
    for i in range(1, t.shape[1]):
        np.multiply(np.take(columns[i], rows), np.take(t[:, i], points), out=term)
        s += term
    return s


def _tested(masks: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Whether row ``local`` of a region is tested under list mask ``masks`` (elementwise): ``local >= 64``
    or bit ``local`` set (docs/table-format.md)."""
    bit = (masks >> np.minimum(local, 31).astype(np.uint32)) & np.uint32(1)
    return (bit == 1) | (local >= 32)


_F8 = np.dtype(np.float64)


def _real_array(theta: Any) -> np.ndarray:
    """``theta`` as a float64 array; a :class:`TypeError` naming ``theta`` if it holds no real numbers."""
    if type(theta) is np.ndarray and theta.dtype is _F8:
        return theta  # the common case, without asarray's argument handling
    try:
        return np.asarray(theta, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"theta must be an array of real numbers; got {type(theta).__name__} ({exc})") from None


class TableError(ValueError):
    """A table set or file that cannot be used; the message names the file and the check."""


def manifest_checksum(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of every manifest key except ``checksum``."""
    body = {k: v for k, v in manifest.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


@dataclass(frozen=True)
class Evaluation:
    """Result of a batch evaluation.

    Attributes
    ----------
    du0 : (P, n_u) ndarray
        First moves (NaN rows where the status is not usable).
    status : (P,) int8 ndarray
        :class:`Status` codes.
    law : (P,) int64 ndarray
        Law index (mixed-radix combination of the per-output law indices), -1 on failure.
    """

    du0: np.ndarray
    status: np.ndarray
    law: np.ndarray


@dataclass(frozen=True, eq=False)
class ControllerTable:
    """One controller's validated arrays and its evaluator (see ``docs/table-format.md``)."""

    loop: str
    mode: int
    arrays: dict[str, np.ndarray]
    box_tolerance: float
    file: str
    list_tolerance: float = fmt.LIST_TOLERANCE

    def __post_init__(self) -> None:
        a = self.arrays
        self._check(a)
        counts = np.diff(a["law_offsets"])
        radix = np.ones(counts.shape[0], dtype=np.int64)
        for j in range(1, counts.shape[0]):
            radix[j] = radix[j - 1] * max(1, int(counts[j - 1]))
        object.__setattr__(self, "_radix", radix)
        refs = a["region_rows"]
        signed = a["hyperplanes"][np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]
        object.__setattr__(self, "_signed_rows", signed)
        object.__setattr__(self, "_hyperplane_columns", np.ascontiguousarray(a["hyperplanes"].T))

    # -- validation --------------------------------------------------------------
    def _fail(self, check: str) -> None:
        raise TableError(f"{self.file}: {check}")

    def _check(self, a: dict[str, np.ndarray]) -> None:
        for name, (dtype, ndim) in fmt.ARRAYS.items():
            if name not in a:
                self._fail(f"array {name!r} is missing")
            if a[name].dtype != np.dtype(dtype) or a[name].ndim != ndim:
                self._fail(f"array {name!r} must be {np.dtype(dtype)} with {ndim} dimension(s); got {a[name].dtype} {a[name].shape}")
        for name in fmt.FLOAT_ARRAYS:
            if not np.all(np.isfinite(a[name])):
                self._fail(f"array {name!r} has non-finite values")
        spec = loop_spec(self.loop)
        n, u = spec.n_theta, spec.n_u
        for name in ("center", "inv_scale", "theta_lo", "theta_hi"):
            if a[name].shape != (n,):
                self._fail(f"array {name!r} must have shape ({n},); got {a[name].shape}")
        if np.any(a["inv_scale"] <= 0):
            self._fail("inv_scale must be positive")
        if np.any(a["theta_lo"] > a["theta_hi"]):
            self._fail("theta_lo exceeds theta_hi")
        for name in ("laws", "tree_hp", "hyperplanes"):
            if a[name].shape[1] != n + 1:
                self._fail(f"array {name!r} must have {n + 1} columns; got {a[name].shape}")
        self._check_offsets(a, "law_offsets", a["laws"].shape[0], u + 1)
        if np.any(np.diff(a["law_offsets"]) < 1):
            self._fail("every output must have at least one law")
        ro = a["region_offsets"]
        if ro.shape[0] < 2:
            self._fail("region_offsets must describe at least one region")
        self._check_offsets(a, "region_offsets", a["region_rows"].shape[0])
        N = ro.shape[0] - 1
        refs = a["region_rows"]
        if np.any(refs == 0) or np.any(np.abs(refs.astype(np.int64)) > a["hyperplanes"].shape[0]):
            self._fail("region_rows references a hyperplane out of range")
        if a["region_law"].shape != (N, u):
            self._fail(f"region_law must have shape ({N}, {u}); got {a['region_law'].shape}")
        counts = np.diff(a["law_offsets"])
        if np.any(a["region_law"] < 0) or np.any(a["region_law"] >= counts[None, :]):
            self._fail("region_law references a law out of range")
        self._check_tree(a, N)
        shapes = {"A_d": (spec.n_x, spec.n_x), "B_d": (spec.n_x, u), "B_dist": (spec.n_x, spec.n_d),
                  "u_ss_map": (u, spec.n_d), "u_min": (u,), "u_max": (u,)}  # fmt: skip
        for name, shape in shapes.items():
            if a[name].shape != shape:
                self._fail(f"array {name!r} must have shape {shape}; got {a[name].shape}")

    def _check_offsets(self, a: dict[str, np.ndarray], name: str, total: int, length: int | None = None) -> None:
        o = a[name]
        if (length is not None and o.shape != (length,)) or o.shape[0] < 1 or o[0] != 0 or o[-1] != total or np.any(np.diff(o) < 0):
            size = f"{length} " if length is not None else ""
            self._fail(f"array {name!r} must be {size}non-decreasing offsets from 0 to {total}")

    def _check_tree(self, a: dict[str, np.ndarray], n_regions: int) -> None:
        hp = a["node_hp"].astype(np.int64)
        nxt = a["node_next"].astype(np.int64)
        K = hp.shape[0]
        if K < 1 or nxt.shape != (K,):
            self._fail("node_hp and node_next must be one shape with at least one node")
        if a["tree_depth"].shape != (1,) or a["tree_depth"][0] < 0:
            self._fail("tree_depth must be one non-negative depth")
        self._check_offsets(a, "list_offsets", a["list_regions"].shape[0])
        n_lists = a["list_offsets"].shape[0] - 1
        if np.any(np.diff(a["list_offsets"]) < 1):
            self._fail("every list leaf must hold at least one region")
        if np.any(a["list_regions"] < 0) or np.any(a["list_regions"] >= n_regions):
            self._fail("list_regions references a region out of range")
        if a["list_masks"].shape != a["list_regions"].shape:
            self._fail(f"list_masks must have one mask per list entry ({a['list_regions'].shape[0]}); got {a['list_masks'].shape}")
        internal = hp >= 0
        idx = np.arange(K)
        if np.any(hp < fmt.LIST_LEAF) or np.any(hp >= a["tree_hp"].shape[0]):
            self._fail("node_hp references a hyperplane out of range")
        if np.any(internal & ((nxt <= idx) | (nxt + 1 >= K))):
            self._fail("an internal node's children must follow it and exist")
        if np.any((hp == fmt.LEAF) & ((nxt < 0) | (nxt >= n_regions))):
            self._fail("a leaf references a region out of range")
        if np.any((hp == fmt.LIST_LEAF) & ((nxt < 0) | (nxt >= n_lists))):
            self._fail("a list leaf references a list out of range")
        # children follow their parents, so the depth is found in one forward pass
        depth = np.zeros(K, dtype=np.int64)
        for k in np.flatnonzero(internal):
            depth[nxt[k]] = depth[nxt[k] + 1] = depth[k] + 1
        if depth.max(initial=0) > a["tree_depth"][0]:
            self._fail(f"a path is longer than the recorded depth {int(a['tree_depth'][0])}")

    # -- evaluation --------------------------------------------------------------
    @property
    def n_theta(self) -> int:
        return int(self.arrays["center"].shape[0])

    @property
    def n_u(self) -> int:
        return int(self.arrays["law_offsets"].shape[0] - 1)

    def unit(self, theta: np.ndarray) -> np.ndarray:
        """Normalised parameters ``(theta - center) * inv_scale``."""
        return (theta - self.arrays["center"]) * self.arrays["inv_scale"]

    def walk(self, t: np.ndarray) -> np.ndarray:
        """Region of each normalised point ``t`` (P, n) by the search tree, shape (P,)."""
        a = self.arrays
        node = np.zeros(t.shape[0], dtype=np.int64)
        for _ in range(int(a["tree_depth"][0])):
            h = a["node_hp"][node]
            live = np.flatnonzero(h >= 0)
            if live.size == 0:
                break
            rows = a["tree_hp"][h[live]]
            right = _dot(rows[:, :-1], t[live]) > rows[:, -1]
            node[live] = a["node_next"][node[live]] + right
        region = a["node_next"][node].astype(np.int64)
        listed = np.flatnonzero(a["node_hp"][node] == fmt.LIST_LEAF)
        for chunk in np.array_split(listed, max(1, listed.size // 20000)):
            if chunk.size:
                region[chunk] = self._pick_batch(region[chunk], t[chunk])
        return region

    def _worst_violation(self, entries: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Largest violation of the tested rows of list entry ``entries[i]``'s region at ``t[i]``
        (``-inf`` without tested rows), shape (P,). Only the tested rows are evaluated."""
        a = self.arrays
        cand = a["list_regions"][entries].astype(np.int64)
        ro = a["region_offsets"]
        n_rows = ro[cand + 1] - ro[cand]
        pair = np.repeat(np.arange(cand.size), n_rows)
        local = np.arange(pair.size) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows)
        keep = _tested(a["list_masks"][entries][pair], local)
        pair, row = pair[keep], (ro[cand][pair] + local)[keep]  # pairs stay in runs, ascending
        refs = a["region_rows"][row]
        h = np.abs(refs) - 1
        columns = self._hyperplane_columns
        s = _dot_rows(columns, h, t, pair)
        b = np.take(columns[-1], h)
        v = np.where(refs > 0, s - b, b - s)
        worst = np.full(cand.size, -np.inf)
        counts = np.bincount(pair, minlength=cand.size)
        has = counts > 0
        if v.size:
            worst[has] = np.maximum.reduceat(v, (np.cumsum(counts) - counts)[has])
        return worst

    def _pick_batch(self, lists: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Region of list ``lists[i]`` at ``t[i]`` for every i (the contract's two passes, vectorised).

        The candidates are checked rank by rank, each rank only for the points still unresolved,
        so a point costs the rows of the candidates up to the first that holds it (as in C);
        the least violated candidate (first of ties) is tracked for the points none holds.
        """
        a = self.arrays
        lo = a["list_offsets"][lists]
        n_cand = a["list_offsets"][lists + 1] - lo
        if int(n_cand.sum()) <= ONE_SHOT_CANDIDATES:
            return self._pick_all(lists, lo, n_cand, t)
        pick = np.full(lists.size, -1, dtype=np.int64)
        best_v = np.full(lists.size, np.inf)
        best_r = a["list_regions"][lo].astype(np.int64)
        live = np.arange(lists.size)
        rank = 0
        while live.size:
            live = live[n_cand[live] > rank]
            if not live.size:
                break
            cand = a["list_regions"][lo[live] + rank].astype(np.int64)
            worst = self._worst_violation(lo[live] + rank, t[live])
            holds = worst <= self.list_tolerance
            pick[live[holds]] = cand[holds]
            better = worst < best_v[live]
            best_v[live[better]] = worst[better]
            best_r[live[better]] = cand[better]
            live = live[~holds]
            rank += 1
        return np.where(pick >= 0, pick, best_r)

    def _pick_all(self, lists: np.ndarray, lo: np.ndarray, n_cand: np.ndarray, t: np.ndarray) -> np.ndarray:
        """:meth:`_pick_batch` for few candidates: every candidate of every point at once (no Python loop)."""
        a = self.arrays
        point = np.repeat(np.arange(lists.size), n_cand)  # one entry per (point, candidate)
        starts = np.cumsum(n_cand) - n_cand
        entries = np.arange(point.size) - starts[point] + lo[point]
        cand = a["list_regions"][entries].astype(np.int64)
        worst = self._worst_violation(entries, t[point])
        holds = worst <= self.list_tolerance
        index = np.arange(cand.size)
        big = np.iinfo(np.int64).max
        first = np.minimum.reduceat(np.where(holds, index, big), starts)
        least = np.minimum.reduceat(worst, starts)  # pass 2: the least violated, first of ties
        first_least = np.minimum.reduceat(np.where(worst == least[point], index, big), starts)
        return cand[np.where(first < big, first, first_least)]

    def violation(self, r: int, t: np.ndarray) -> float:
        """Largest violation of region ``r``'s rows at ``t`` (``-inf`` for a region without rows)."""
        lo, hi = self.arrays["region_offsets"][r], self.arrays["region_offsets"][r + 1]
        rows = self._signed_rows[lo:hi]
        return float(np.max(rows[:, :-1] @ t - rows[:, -1], initial=-np.inf))

    def _entry_row_slots(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every row of every list entry's region: (entry, index into ``region_rows``, tested under
        the entry's mask), each of shape (sum of the entries' region row counts,)."""
        a = self.arrays
        ro = a["region_offsets"]
        n_rows = (ro[1:] - ro[:-1])[a["list_regions"]]
        entry = np.repeat(np.arange(n_rows.size), n_rows)
        local = np.arange(entry.size) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows)
        return entry, ro[a["list_regions"]][entry] + local, _tested(a["list_masks"][entry], local)

    def entry_rows(self) -> np.ndarray:
        """Number of rows each list entry tests (its region's rows under its mask), shape (C,) int64."""
        entry, _, tested = self._entry_row_slots()
        return np.bincount(entry[tested], minlength=self.arrays["list_regions"].size).astype(np.int64)

    def tree_axes(self) -> np.ndarray:
        """The axis of every split row that is a unit vector, for the C runtime's ``tree_axis``.

        Returns
        -------
        (T,) int64 ndarray
            ``i`` when ``tree_hp[h, :n]`` is ``e_i`` (coefficient ``i`` exactly 1, the others exactly
            0: the split is ``t_i <= c``, the same decision as the row's sum), else -1.
        """
        d = self.arrays["tree_hp"][:, :-1]
        unit = ((d == 0.0) | (d == 1.0)).all(axis=1) & ((d == 1.0).sum(axis=1) == 1)
        return np.where(unit, np.argmax(d, axis=1), -1).astype(np.int64)

    def entry_row_refs(self) -> tuple[np.ndarray, np.ndarray]:
        """Each list entry's tested rows resolved: the region rows its mask selects, in order.

        Returns
        -------
        offsets : (C + 1,) int64 ndarray
            Entry ``e`` tests ``refs[offsets[e]:offsets[e + 1]]``.
        refs : (offsets[-1],) int64 ndarray
            ``region_rows`` references (``+(h + 1)``: ``a_h . t <= b_h``; ``-(h + 1)``: the reverse).
        """
        entry, row, tested = self._entry_row_slots()
        offsets = np.zeros(self.arrays["list_regions"].size + 1, dtype=np.int64)
        np.cumsum(np.bincount(entry[tested], minlength=offsets.size - 1), out=offsets[1:])
        return offsets, self.arrays["region_rows"][row[tested]].astype(np.int64)

    def entry_violation(self, e: int, t: np.ndarray) -> float:
        """Largest violation of the rows list entry ``e`` tests (its region's rows under its mask) at ``t``."""
        return float(self._worst_violation(np.array([e]), t[None, :])[0])

    def pick(self, g: int, t: np.ndarray) -> int:
        """Region of list ``g`` at ``t``: the first holding it within the list tolerance, else the least violated."""
        return int(self._pick_batch(np.array([g]), t[None, :])[0])

    def laws_at(self, region: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Evaluate the laws of regions ``region`` (P,) at ``t`` (P, n), shape (P, n_u)."""
        a = self.arrays
        rows = a["laws"][a["law_offsets"][:-1][None, :] + a["region_law"][region]]  # (P, u, n+1)
        return np.stack([_dot(rows[:, j, :-1], t) + rows[:, j, -1] for j in range(rows.shape[1])], axis=1)

    def evaluate(self, theta: Any) -> Evaluation:
        """Evaluate first moves at a batch of parameters ``theta`` (P, n_theta) (or one, (n_theta,)).

        Returns an :class:`Evaluation` (batched even for one parameter).
        """
        theta = _real_array(theta)
        batch = theta.reshape(1, -1) if theta.ndim == 1 else theta
        if batch.ndim != 2 or batch.shape[1] != self.n_theta:
            raise ValueError(f"theta must have shape ({self.n_theta},) or (N, {self.n_theta}); got {theta.shape}")
        P = batch.shape[0]
        du0 = np.full((P, self.n_u), np.nan)
        status = np.full(P, int(Status.OK), dtype=np.int8)
        law = np.full(P, -1, dtype=np.int64)
        finite = np.all(np.isfinite(batch), axis=1)
        status[~finite] = Status.NON_FINITE
        t = self.unit(np.where(finite[:, None], batch, 0.0))
        inside = finite & np.all(np.abs(t) <= 1.0 + self.box_tolerance, axis=1)
        status[finite & ~inside] = Status.OUTSIDE_BOX
        ok = np.flatnonzero(inside)
        if ok.size:
            region = self.walk(t[ok])
            du0[ok] = self.laws_at(region, t[ok])
            law[ok] = self.arrays["region_law"][region].astype(np.int64) @ self._radix
        return Evaluation(du0, status, law)

    def evaluate_batch(self, theta: Any) -> Evaluation:
        """:meth:`evaluate`, through the C runtime when it is available.

        One C call, or one per thread for a large batch (at least
        :data:`~uqh_empc.runtime.batch_threads.MIN_SHARE` rows per thread, up to
        ``$UQH_EMPC_THREADS`` threads, default the usable CPUs; the same results). The C runtime gives the contract's results bit for bit (the same regions, laws and
        ``du0`` as the scalar reference order); :meth:`evaluate`, the numpy walk, is the
        fallback without a compiler (or with ``UQH_EMPC_NATIVE=0``) and agrees to rounding.
        """
        theta = _real_array(theta)
        batch = theta.reshape(1, -1) if theta.ndim == 1 else theta
        if batch.ndim != 2 or batch.shape[1] != self.n_theta:
            raise ValueError(f"theta must have shape ({self.n_theta},) or (N, {self.n_theta}); got {theta.shape}")
        native = self._native_evaluator()
        if native is None:
            return self.evaluate(batch)
        return Evaluation(*native.batch(batch))

    def _native_evaluator(self):
        """The cached :class:`~uqh_empc.runtime.native.NativeEvaluator`, or None (numpy only)."""
        native = self.__dict__.get("_native", _UNSET)
        if native is _UNSET:
            from uqh_empc.runtime import native as native_module

            native = native_module.evaluator(self)
            object.__setattr__(self, "_native", native)
        return native

    def evaluate_one(self, theta: Any) -> tuple[np.ndarray, Status, int]:
        """First move at one parameter ``theta`` (n_theta,): ``(du0, status, law index)``.

        Goes through the C runtime (:mod:`uqh_empc.runtime.native`) when a compiler is
        available and ``UQH_EMPC_NATIVE`` is not 0, else through :meth:`evaluate`; the two
        give the same results (``du0`` NaN and law -1 unless the status is OK).
        """
        du0, status, law = self._one(_real_array(theta))
        return du0, _STATUS[status], law

    def _one(self, theta: np.ndarray) -> tuple[np.ndarray, int, int]:
        """``(du0, status code, law)`` at one float64 parameter: the native call when it applies."""
        native = self.__dict__.get("_native", _UNSET)
        if native is _UNSET:
            native = self._native_evaluator()
        if native is not None and theta.shape == native.shape:
            return native(theta)
        ev = self.evaluate(theta)
        if ev.du0.shape[0] != 1:
            raise ValueError(f"theta must have shape ({self.n_theta},); got {theta.shape}")
        return ev.du0[0], int(ev.status[0]), int(ev.law[0])

    def locate_regions(self, theta: np.ndarray, tol: float = 1e-8) -> np.ndarray:
        """Sequential search (the reference): first region holding each parameter, -1 if none."""
        a = self.arrays
        t = self.unit(np.atleast_2d(np.asarray(theta, dtype=np.float64)))
        refs = a["region_rows"]
        rows = a["hyperplanes"][np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]
        viol = t @ rows[:, :-1].T - rows[:, -1]  # (P, Q)
        ro = a["region_offsets"]
        first = np.full(t.shape[0], -1, dtype=np.int64)
        for r in range(ro.shape[0] - 1):
            lo, hi = ro[r], ro[r + 1]
            hit = (first < 0) & (np.max(viol[:, lo:hi], axis=1, initial=-np.inf) <= tol)
            first[hit] = r
        return first

    def mode_model(self) -> ModeModel:
        a = self.arrays
        return ModeModel(
            loop=self.loop, j=self.mode, A_d=a["A_d"], B_d=a["B_d"], B_dist=a["B_dist"], u_ss_map=a["u_ss_map"],
            theta_lo=a["theta_lo"], theta_hi=a["theta_hi"], u_min=a["u_min"], u_max=a["u_max"],
        )  # fmt: skip


class TableSet:
    """A loaded table set: the configuration, the per-mode models and the explicit first-move laws.

    Implements the controller's law-source protocol (:class:`uqh_empc.runtime.LawSource`).

    Attributes
    ----------
    path : Path
    manifest : dict
    config : Config
        The configuration the tables were built from.
    sha256 : str
        Identity of the set (the manifest checksum).
    """

    def __init__(self, path: Path, manifest: dict[str, Any], controllers: dict[tuple[str, int], ControllerTable]):
        self.path = path
        self.manifest = manifest
        self._controllers = controllers
        self._single: dict[str, dict[int, Any]] = {}  # loop -> mode -> native first_move, or None
        self._config = config_from_dict(manifest["config"], source=str(path / fmt.MANIFEST))
        self.sha256 = manifest["checksum"]

    @property
    def config(self) -> Config:
        return self._config

    def controller(self, loop: str, mode: int) -> ControllerTable:
        """The table of one controller; ``KeyError`` naming it if absent, ``TypeError`` if ``mode`` is no integer."""
        if isinstance(mode, bool) or not isinstance(mode, (int, np.integer)):
            raise TypeError(f"mode must be an integer; got {mode!r}")
        try:
            return self._controllers[(loop, int(mode))]
        except KeyError:
            known = ", ".join(f"{l}-{m}" for l, m in self._controllers)
            raise KeyError(f"no controller {loop}-{mode} in {self.path} (it has {known})") from None

    @property
    def controllers(self) -> tuple[tuple[str, int], ...]:
        return tuple(self._controllers)

    def mode_model(self, loop: str, j: int) -> ModeModel:
        return self.controller(loop, j).mode_model()

    def evaluate(self, loop: str, j: int, theta: np.ndarray) -> tuple[np.ndarray, Status, int]:
        """First move at one parameter: ``(du0, status, law index)`` (the law-source protocol).

        Through the C runtime when available (see :meth:`ControllerTable.evaluate_one`).
        """
        # the dict shortcut only for exact ints: True would find mode 1 (True == 1)
        table = (self._controllers.get((loop, j)) if type(j) is int else None) or self.controller(loop, j)
        return table.evaluate_one(theta)

    def first_move(self, loop: str, mode: int, theta: Any) -> np.ndarray:
        """First move ``du0`` at ``theta`` (``(n_theta,)`` or a batch ``(N, n_theta)``).

        Rows outside the box or with non-finite input are NaN; :meth:`evaluate_batch` gives
        the status codes. One parameter goes through the C runtime when available (see
        :meth:`ControllerTable.evaluate_one`), a batch too, in one call
        (:meth:`ControllerTable.evaluate_batch`); without it, the vectorised numpy walk.
        """
        if type(mode) is int and type(theta) is np.ndarray and theta.dtype is _F8:  # ints only: True == 1
            one = self._single.get(loop, _NO_MODES).get(mode, _UNSET)  # the single call's short way
            if one is _UNSET and (loop, mode) in self._controllers:
                native = self._controllers[(loop, mode)]._native_evaluator()
                one = self._single.setdefault(loop, {})[mode] = None if native is None else native.first_move_fn()
            if one is not None and one is not _UNSET:
                du0 = one(theta)  # None: another shape
                if du0 is not None:
                    return du0
        theta = _real_array(theta)
        table = (self._controllers.get((loop, mode)) if type(mode) is int else None) or self.controller(loop, mode)
        if theta.ndim == 1:
            return table._one(theta)[0]
        return table.evaluate_batch(theta).du0

    def evaluate_batch(self, loop: str, mode: int, theta: Any) -> Evaluation:
        """First moves, status codes and law indices at a batch of parameters (:meth:`ControllerTable.evaluate_batch`)."""
        return self.controller(loop, mode).evaluate_batch(theta)


def read_manifest(path: Path) -> dict[str, Any]:
    """The validated manifest of the table set directory ``path`` (its data files are not read).

    Raises
    ------
    TableError
        Naming the file and the check that failed.
    """
    path = Path(path)
    file = path / fmt.MANIFEST
    if not path.is_dir():
        raise TableError(f"{path}: not a table set directory")
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TableError(f"{file}: missing (not a table set, or an interrupted build)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TableError(f"{file}: unreadable ({exc})") from None

    def no_constant(name: str):
        raise TableError(f"{file}: not valid JSON ({name} is not a JSON number)")

    try:
        manifest = json.loads(text, parse_constant=no_constant)
    except json.JSONDecodeError as exc:
        raise TableError(f"{file}: not valid JSON ({exc})") from None
    except RecursionError:
        raise TableError(f"{file}: not valid JSON (nested too deeply)") from None
    if not isinstance(manifest, dict):
        raise TableError(f"{file}: the manifest must be a JSON object")
    if type(manifest.get("schema")) is not int or manifest["schema"] != fmt.SCHEMA:  # 2.0 and True are not 2
        raise TableError(f"{file}: schema {manifest.get('schema')!r} is not the supported schema {fmt.SCHEMA}")
    for key in ("checksum", "config", "controllers", "runtime"):
        if key not in manifest:
            raise TableError(f"{file}: key {key!r} is missing")
    if manifest["checksum"] != manifest_checksum(manifest):
        raise TableError(f"{file}: checksum mismatch (the manifest was modified)")
    if text != fmt.json_text(manifest):
        raise TableError(f"{file}: not in the canonical form the builder writes (the file was edited)")
    _check_entries(file, manifest["controllers"])
    return manifest


_COUNTS = ("regions", "joint_laws", "tree_nodes", "depth_max", "list_length_max", "worst_case_tests")
"""The integer ``counts`` of a controller entry that the tools read (``laws`` is a list of integers)."""


def _count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _check_entries(file: Path, entries: Any) -> None:
    """Check the types of the manifest's controller entries (what every reader of a manifest relies on)."""
    if not isinstance(entries, list) or not entries:
        raise TableError(f"{file}: controllers must be a non-empty list")
    seen = set()
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict) or not all(k in entry for k in ("loop", "mode", "file", "bytes", "sha256")):
            raise TableError(f"{file}: controllers[{i}] lacks loop/mode/file/bytes/sha256")
        loop, mode = entry["loop"], entry["mode"]
        if (
            not isinstance(loop, str) or loop not in fmt.LOOPS or not _count(mode)
            or entry["file"] != fmt.data_file_name(loop, mode)
        ):  # fmt: skip
            raise TableError(f"{file}: controllers[{i}] has an invalid loop, mode or file name")
        if not _count(entry["bytes"]) or not isinstance(entry["sha256"], str):
            raise TableError(f"{file}: controllers[{i}] needs an integer bytes and a string sha256")
        counts = entry.get("counts")
        if (
            not isinstance(counts, dict) or not all(_count(counts.get(k)) for k in _COUNTS)
            or not isinstance(counts.get("laws"), list) or not all(_count(n) for n in counts["laws"])
        ):  # fmt: skip
            raise TableError(f"{file}: controllers[{i}].counts must hold the integer counts {', '.join(('laws',) + _COUNTS)}")
        if (loop, mode) in seen:
            raise TableError(f"{file}: controller {loop}-{mode} listed twice")
        seen.add((loop, mode))


def _read_arrays(file: Path, expected_bytes: int, expected_sha: str) -> dict[str, np.ndarray]:
    try:
        blob = file.read_bytes()
    except FileNotFoundError:
        raise TableError(f"{file}: missing") from None
    except OSError as exc:
        raise TableError(f"{file}: unreadable ({exc})") from None
    if len(blob) != expected_bytes:
        raise TableError(f"{file}: size {len(blob)} bytes does not match the manifest's {expected_bytes}")
    if hashlib.sha256(blob).hexdigest() != expected_sha:
        raise TableError(f"{file}: sha256 does not match the manifest (the file was modified or truncated)")
    try:  # the bytes whose sha256 was checked, not the file again
        data = np.load(io.BytesIO(blob), allow_pickle=False)
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise TableError(f"{file}: not an array archive (.npz)")
        with data:
            unknown = sorted(set(data.files) - set(fmt.ARRAYS))
            if unknown:
                raise TableError(f"{file}: entries {unknown} are not arrays of schema {fmt.SCHEMA}")
            if len(set(data.files)) != len(data.files):
                raise TableError(f"{file}: an array is stored twice")
            if any(info.compress_type != zipfile.ZIP_STORED for info in data.zip.infolist()):
                raise TableError(f"{file}: compressed entries (the format stores them uncompressed)")
            return {name: np.array(data[name]) for name in data.files}
    except TableError:
        raise
    except Exception as exc:  # the zip and npy parsers raise many kinds on crafted bytes (and MemoryError)
        raise TableError(f"{file}: not a readable array archive ({type(exc).__name__}: {exc})") from None


def load_tables(path: str | Path) -> TableSet:
    """Load and validate a table set directory.

    Raises
    ------
    TableError
        Naming the file and the check that failed.
    """
    path = Path(path)
    manifest = read_manifest(path)
    runtime = manifest["runtime"] if isinstance(manifest["runtime"], dict) else {}
    box_tol, list_tol = runtime.get("box_tolerance"), runtime.get("list_tolerance")
    for key, value in (("box_tolerance", box_tol), ("list_tolerance", list_tol)):
        if not isinstance(value, float) or not 0 <= value < 1e-3:
            raise TableError(f"{path / fmt.MANIFEST}: runtime.{key} must be a small non-negative float")
    controllers: dict[tuple[str, int], ControllerTable] = {}
    for entry in manifest["controllers"]:  # types checked by read_manifest
        loop, mode, name = entry["loop"], entry["mode"], entry["file"]
        arrays = _read_arrays(path / name, entry["bytes"], entry["sha256"])
        controllers[(loop, mode)] = ControllerTable(loop, mode, arrays, box_tol, str(path / name), list_tol)
    try:
        return TableSet(path, manifest, controllers)
    except ValueError as exc:
        raise TableError(f"{path / fmt.MANIFEST}: invalid configuration ({exc})") from None


EMBEDDED_ARRAYS = ("center", "inv_scale", "laws", "law_offsets", "tree_hp", "node_hp", "node_next", "list_offsets",
                   "list_regions", "list_masks", "hyperplanes", "region_offsets", "region_rows", "region_law")  # fmt: skip
"""The arrays an embedded evaluator needs (``uqh-empc export-c`` writes these)."""


def embedded_bytes(table: ControllerTable, precision: str = "double") -> int:
    """Bytes of the arrays an embedded evaluator stores, with floats in ``precision`` ("double"/"float")."""
    if precision not in ("double", "float"):
        raise ValueError(f"precision must be 'double' or 'float'; got {precision!r}")
    size = 8 if precision == "double" else 4
    total = 0
    for name in EMBEDDED_ARRAYS:
        a = table.arrays[name]
        total += a.size * (size if a.dtype.kind == "f" else 4)  # indices int32, masks uint32
    return int(total)
