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
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from mpt import table_contract as contract
from uqh_empc.config import Config, config_from_dict
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.source import ModeModel
from uqh_empc.runtime.status import Status
from uqh_empc.runtime.table_base import Domain, Evaluation, TableBase, TableError, dot_rows, real_array

__all__ = [
    "TableError", "ControllerTable", "Evaluation", "TableSet", "load_tables", "read_manifest", "manifest_checksum",
    "embedded_bytes", "stored_evaluators",
]  # fmt: skip


_UNSET = object()
_NO_MODES = MappingProxyType({})  # the modes of a loop without any


ONE_SHOT_CANDIDATES = 4096
"""List-leaf candidates of a batch up to which every candidate is checked at once (one point's
list: no Python loop); larger batches are checked rank by rank, only for unresolved points."""


def _dot_rows(columns: np.ndarray, rows: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``sum_i columns[i][rows[k]] * t[points[k], i]`` for every k, summed left to right as :func:`dot_rows`
    (the same roundings), gathering one column at a time: ``columns`` is the (n + 1, H) transpose
    of the hyperplane rows, ``t`` (P, n)."""
    s = np.take(columns[0], rows) * np.take(t[:, 0], points)
    term = np.empty_like(s)
    for i in range(1, t.shape[1]):
        np.multiply(np.take(columns[i], rows), np.take(t[:, i], points), out=term)
        s += term
    return s


def _tested(masks: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Whether row ``local`` of a region is tested under list mask ``masks`` (elementwise): the rule of
    :func:`mpt.table_contract.row_tested` (``local >= MASK_BITS`` or bit ``local`` set)."""
    bit = (masks >> np.minimum(local, contract.MASK_BITS - 1).astype(np.uint32)) & np.uint32(1)
    return (bit == 1) | (local >= contract.MASK_BITS)


_F8 = np.dtype(np.float64)
_real_array = real_array


_LOCATE_BYTES = 64 * 2**20
"""The row values :meth:`ControllerTable.locate_regions` holds at once (points are taken in chunks)."""


def manifest_checksum(manifest: dict[str, Any]) -> str:
    """sha256 of the canonical JSON of every manifest key except ``checksum``."""
    body = {k: v for k, v in manifest.items() if k != "checksum"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


class ControllerTable(TableBase):
    """One stored controller's ``laws`` table and its evaluator (see ``docs/table-format.md``).

    Parameters
    ----------
    loop, mode, arrays, box_tolerance, file
        As :class:`~uqh_empc.runtime.table_base.TableBase` (``arrays``: the model and every
        stored array).
    list_tolerance : float
    domain : Domain, optional
        The fundamental domain the table holds (default: the whole box).
    """

    representation = "laws"

    def __init__(self, loop: str, mode: int, arrays: dict[str, np.ndarray], box_tolerance: float, file: str,
                 list_tolerance: float = fmt.LIST_TOLERANCE, domain: Domain | None = None) -> None:  # fmt: skip
        super().__init__(loop, mode, arrays, box_tolerance, file)
        self.list_tolerance = list_tolerance
        self._check(arrays)
        self.domain = domain or Domain.trivial(self.n_theta, self.n_u)
        counts = np.diff(arrays["law_offsets"])
        radix = np.ones(counts.shape[0], dtype=np.int64)
        for j in range(1, counts.shape[0]):
            radix[j] = radix[j - 1] * max(1, int(counts[j - 1]))
        self._radix = radix
        refs = arrays["region_rows"]
        self._signed_rows = arrays["hyperplanes"][np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]
        self._hyperplane_columns = np.ascontiguousarray(arrays["hyperplanes"].T)

    # -- validation --------------------------------------------------------------
    def _check(self, a: dict[str, np.ndarray]) -> None:
        for name, (dtype, ndim) in fmt.ARRAYS.items():
            if name not in a:
                self._fail(f"array {name!r} is missing")
            if a[name].dtype != np.dtype(dtype) or a[name].ndim != ndim:
                self._fail(f"array {name!r} must be {np.dtype(dtype)} with {ndim} dimension(s); got {a[name].dtype} {a[name].shape}")
        for name in fmt.FLOAT_ARRAYS:
            if not np.all(np.isfinite(a[name])):
                self._fail(f"array {name!r} has non-finite values")
        self._check_model()
        n, u = self.n_theta, self.n_u
        for name in ("laws", "tree_hp", "hyperplanes"):
            if a[name].shape[1] != n + 1:
                self._fail(f"array {name!r} must have {n + 1} columns; got {a[name].shape}")
        self._check_offsets("law_offsets", a["laws"].shape[0], u + 1)
        if np.any(np.diff(a["law_offsets"]) < 1):
            self._fail("every output must have at least one law")
        ro = a["region_offsets"]
        if ro.shape[0] < 2:
            self._fail("region_offsets must describe at least one region")
        self._check_offsets("region_offsets", a["region_rows"].shape[0])
        N = ro.shape[0] - 1
        refs = a["region_rows"]
        if np.any(refs == 0) or np.any(np.abs(refs.astype(np.int64)) > a["hyperplanes"].shape[0]):
            self._fail("region_rows references a hyperplane out of range")
        if a["region_law"].shape != (N, u):
            self._fail(f"region_law must have shape ({N}, {u}); got {a['region_law'].shape}")
        counts = np.diff(a["law_offsets"])
        if np.any(a["region_law"] < 0) or np.any(a["region_law"] >= counts[None, :]):
            self._fail("region_law references a law out of range")
        self._check_tree(N)
        if a["list_masks"].shape != a["list_regions"].shape:
            self._fail(f"list_masks must have one mask per list entry ({a['list_regions'].shape[0]}); got {a['list_masks'].shape}")

    # -- evaluation --------------------------------------------------------------
    def walk(self, t: np.ndarray) -> np.ndarray:
        """Region of each normalised point ``t`` (P, n) of the stored domain by the search tree, shape (P,)."""
        a = self.arrays
        node = self.walk_leaves(t)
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

    def embedded_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(region_offsets, region_rows, list_masks)`` as embedded (``export-c``): only the region rows
        some list entry tests (:func:`mpt.table_contract.tested_rows_only`: the same tests, fewer rows)."""
        pruned = self.__dict__.get("_embedded_rows")
        if pruned is None:
            a = self.arrays
            pruned = contract.tested_rows_only(a["region_offsets"], a["region_rows"], a["list_regions"], a["list_masks"])
            for array in pruned:
                array.setflags(write=False)
            self.__dict__["_embedded_rows"] = pruned
        return pruned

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
        return np.stack([dot_rows(rows[:, j, :-1], t) + rows[:, j, -1] for j in range(rows.shape[1])], axis=1)

    def evaluate_unit(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First moves at normalised points of the box: mapped into the stored domain, located, mapped back."""
        t_d, e = self.domain.into(t)
        region = self.walk(t_d)
        du0 = self.domain.back(self.laws_at(region, t_d), e)
        law = (self.arrays["region_law"][region].astype(np.int64) @ self._radix) * self.domain.order + e
        return du0, np.zeros(t.shape[0], dtype=np.int8), law

    def locate_regions(self, theta: np.ndarray, tol: float = 1e-8) -> np.ndarray:
        """Sequential search (the reference): first region holding each parameter (mapped into the
        stored domain), -1 if none."""
        a = self.arrays
        t = self.domain.into(self.unit(np.atleast_2d(_real_array(theta))))[0]
        refs = a["region_rows"]
        rows = a["hyperplanes"][np.abs(refs) - 1] * np.where(refs > 0, 1.0, -1.0)[:, None]
        ro = a["region_offsets"]
        first = np.full(t.shape[0], -1, dtype=np.int64)
        chunk = max(1, _LOCATE_BYTES // (8 * max(rows.shape[0], 1)))  # points per pass: bounded memory
        for start in range(0, t.shape[0], chunk):
            viol = t[start : start + chunk] @ rows[:, :-1].T - rows[:, -1]  # (points, Q)
            found = first[start : start + chunk]  # a view: filled in place
            for r in range(ro.shape[0] - 1):
                lo, hi = ro[r], ro[r + 1]
                hit = (found < 0) & (np.max(viol[:, lo:hi], axis=1, initial=-np.inf) <= tol)
                found[hit] = r
        return first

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
    representation : str
        The representation the stored controllers evaluate with (``"laws"`` or ``"active-set"``).
    """

    def __init__(self, path: Path, manifest: dict[str, Any], controllers: dict[tuple[str, int], TableBase],
                 representation: str = "laws") -> None:  # fmt: skip
        self.path = path
        self.manifest = manifest
        self.representation = representation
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

    def manifest_entry(self, loop: str, mode: int) -> dict[str, Any]:
        """The manifest's entry of one controller (``KeyError`` naming it if absent)."""
        for entry in self.manifest["controllers"]:
            if entry["loop"] == loop and entry["mode"] == mode:
                return entry
        raise KeyError(f"no controller {loop}-{mode} in {self.path}")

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
        _check_symmetry(file, i, entry)
        if entry.get("representative") == mode:
            counts = entry.get("counts")
            if (
                not isinstance(counts, dict) or not all(_count(counts.get(k)) for k in _COUNTS)
                or not isinstance(counts.get("laws"), list) or not all(_count(n) for n in counts["laws"])
            ):  # fmt: skip
                raise TableError(f"{file}: controllers[{i}].counts must hold the integer counts {', '.join(('laws',) + _COUNTS)}")
            bounds = entry.get("worst_case_flops")
            if not isinstance(bounds, dict) or set(bounds) != set(fmt.REPRESENTATIONS) or not all(_count(v) for v in bounds.values()):
                raise TableError(f"{file}: controllers[{i}].worst_case_flops must hold an integer per representation {fmt.REPRESENTATIONS}")
        if (loop, mode) in seen:
            raise TableError(f"{file}: controller {loop}-{mode} listed twice")
        seen.add((loop, mode))
    stored = {(e["loop"], e["mode"]) for e in entries if e["representative"] == e["mode"]}
    for i, entry in enumerate(entries):
        if (entry["loop"], entry["representative"]) not in stored:
            raise TableError(f"{file}: controllers[{i}]'s representative {entry['loop']}-{entry['representative']} is not a stored controller of the set")


def _signed_permutation(value: Any, n: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(perm, sign)`` of a ``{"perm", "sign"}`` record of ``n`` entries, or None if invalid."""
    if not isinstance(value, dict) or set(value) != {"perm", "sign"}:
        return None
    perm, sign = value["perm"], value["sign"]
    if not (isinstance(perm, list) and isinstance(sign, list) and len(perm) == n and len(sign) == n):
        return None
    if not all(type(x) is int for x in perm + sign) or sorted(perm) != list(range(n)) or any(x not in (-1, 1) for x in sign):
        return None
    return np.array(perm, dtype=np.int64), np.array(sign, dtype=np.int64)


def _element(value: Any, n: int, n_u: int) -> tuple[np.ndarray, ...] | None:
    """``(theta_perm, theta_sign, u_perm, u_sign)`` of an element record ``{"theta", "u"}``, or None."""
    if not isinstance(value, dict) or set(value) != {"theta", "u"}:
        return None
    theta, u = _signed_permutation(value["theta"], n), _signed_permutation(value["u"], n_u)
    return None if theta is None or u is None else (*theta, *u)


def _check_symmetry(file: Path, i: int, entry: dict[str, Any]) -> None:
    """The ``representative``, ``element`` and (stored) ``domain`` of controller entry ``i``."""
    from uqh_empc.loops import loop_spec

    spec = loop_spec(entry["loop"])
    if not _count(entry.get("representative")):
        raise TableError(f"{file}: controllers[{i}].representative must be a mode number")
    if _element(entry.get("element"), spec.n_theta, spec.n_u) is None:
        raise TableError(f"{file}: controllers[{i}].element must map theta and u by signed permutations")
    if entry["representative"] != entry["mode"]:
        return
    domain = entry.get("domain")
    if domain is None:
        return
    keys = domain.get("keys") if isinstance(domain, dict) else None
    elements = domain.get("elements") if isinstance(domain, dict) else None
    if (
        not isinstance(keys, list) or not keys or not all(type(k) is int and 0 <= k < spec.n_theta for k in keys)
        or not isinstance(elements, list) or not 1 <= len(elements) <= contract.MAX_ELEMENTS
        or any(_element(e, spec.n_theta, spec.n_u) is None for e in elements)
    ):  # fmt: skip
        raise TableError(f"{file}: controllers[{i}].domain must hold key coordinates and 1..{contract.MAX_ELEMENTS} elements")
    first = _element(elements[0], spec.n_theta, spec.n_u)
    if not (np.array_equal(first[0], np.arange(spec.n_theta)) and np.all(first[1] == 1)):
        raise TableError(f"{file}: controllers[{i}].domain must list the identity first")


def _domain(entry: dict[str, Any]) -> Domain | None:
    """The :class:`Domain` of a stored entry (None: the whole box)."""
    from uqh_empc.loops import loop_spec

    record = entry.get("domain")
    if record is None:
        return None
    spec = loop_spec(entry["loop"])
    parts = [_element(e, spec.n_theta, spec.n_u) for e in record["elements"]]
    return Domain(tuple(record["keys"]), *(np.stack([p[k] for p in parts]) for k in range(4)))


def _read_arrays(file: Path, expected_bytes: int, expected_sha: str, stored: bool = True) -> dict[str, np.ndarray]:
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
            expected = set(fmt.ARRAYS) if stored else set(fmt.MODEL_ARRAYS)
            missing, extra = sorted(expected - set(data.files)), sorted(set(data.files) - expected)
            if missing:
                raise TableError(f"{file}: array {missing[0]!r} is missing ({'a stored' if stored else 'a mapped'} controller)")
            if extra:
                raise TableError(f"{file}: arrays {extra} belong to a stored controller, not to a mapped one")
            if any(info.compress_type != zipfile.ZIP_STORED for info in data.zip.infolist()):
                raise TableError(f"{file}: compressed entries (the format stores them uncompressed)")
            return {name: np.array(data[name]) for name in data.files}
    except TableError:
        raise
    except Exception as exc:  # the zip and npy parsers raise many kinds on crafted bytes (and MemoryError)
        raise TableError(f"{file}: not a readable array archive ({type(exc).__name__}: {exc})") from None


def load_tables(path: str | Path, representation: str = "laws") -> TableSet:
    """Load and validate a table set directory.

    Parameters
    ----------
    path : path
    representation : {"laws", "active-set"}
        The representation the stored controllers evaluate with (both are in every set).

    Raises
    ------
    TableError
        Naming the file and the check that failed.
    ValueError
        If ``representation`` is not one of :data:`mpt.table_contract.REPRESENTATIONS`.
    """
    from uqh_empc.runtime.active_set import ActiveSetTable
    from uqh_empc.runtime.mapped import MappedTable

    if representation not in fmt.REPRESENTATIONS:
        raise ValueError(f"representation must be one of {fmt.REPRESENTATIONS}; got {representation!r}")
    path = Path(path)
    manifest = read_manifest(path)
    runtime = manifest["runtime"] if isinstance(manifest["runtime"], dict) else {}
    box_tol, list_tol = runtime.get("box_tolerance"), runtime.get("list_tolerance")
    for key, value in (("box_tolerance", box_tol), ("list_tolerance", list_tol)):
        if not isinstance(value, float) or not 0 <= value < 1e-3:
            raise TableError(f"{path / fmt.MANIFEST}: runtime.{key} must be a small non-negative float")
    entries = manifest["controllers"]  # types checked by read_manifest
    stored: dict[tuple[str, int], TableBase] = {}
    for entry in entries:
        if entry["representative"] != entry["mode"]:
            continue
        loop, mode, name = entry["loop"], entry["mode"], entry["file"]
        arrays = _read_arrays(path / name, entry["bytes"], entry["sha256"], stored=True)
        if representation == "laws":
            table = ControllerTable(loop, mode, arrays, box_tol, str(path / name), list_tol, _domain(entry))
        else:
            table = ActiveSetTable(loop, mode, arrays, box_tol, str(path / name), _domain(entry))
        _check_counts(path / name, entry, arrays)
        stored[(loop, mode)] = table
    controllers: dict[tuple[str, int], TableBase] = {}
    for entry in entries:
        loop, mode, name = entry["loop"], entry["mode"], entry["file"]
        if (loop, mode) in stored:
            controllers[(loop, mode)] = stored[(loop, mode)]
            continue
        spec_n = len(entry["parameter_names"]) if isinstance(entry.get("parameter_names"), list) else None
        arrays = _read_arrays(path / name, entry["bytes"], entry["sha256"], stored=False)
        rep = stored[(loop, entry["representative"])]
        element = _element(entry["element"], rep.n_theta, rep.n_u)
        if spec_n is not None and spec_n != rep.n_theta:
            raise TableError(f"{path / name}: its parameters differ from its representative's")
        controllers[(loop, mode)] = MappedTable(loop, mode, arrays, box_tol, str(path / name), rep, *element)
    try:
        return TableSet(path, manifest, controllers, representation)
    except ValueError as exc:
        raise TableError(f"{path / fmt.MANIFEST}: invalid configuration ({exc})") from None


DERIVED_COUNTS = ("regions", "tree_nodes", "depth_max", "list_length_max", "laws")
"""The manifest counts every stored controller records and its arrays determine."""


def data_counts(arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """The counts a stored controller's arrays determine (:data:`DERIVED_COUNTS`, and the tree's,
    the hyperplanes' and the active sets' sizes): what the manifest must record."""
    counts = {
        "regions": arrays["region_offsets"].shape[0] - 1,
        "tree_nodes": arrays["node_hp"].shape[0],
        "depth_max": int(arrays["tree_depth"][0]),
        "list_length_max": int(np.diff(arrays["list_offsets"]).max(initial=0)),
        "laws": [int(x) for x in np.diff(arrays["law_offsets"])],
        "hyperplanes": arrays["hyperplanes"].shape[0],
        "list_leaves": arrays["list_offsets"].shape[0] - 1,
        "tree_leaves": int(np.count_nonzero(arrays["node_hp"] < 0)),
        "tree_hyperplanes": arrays["tree_hp"].shape[0],
    }
    if "set_offsets" in arrays:  # the active-set representation's
        counts["active_sets"] = arrays["set_offsets"].shape[0] - 1
        counts["active_rows_max"] = int(np.diff(arrays["set_offsets"]).max(initial=0))
    return counts


def _check_counts(file: Path, entry: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """The manifest's counts that the arrays determine must be the arrays' (an edited manifest is refused):
    :data:`DERIVED_COUNTS` always, the others where the manifest records them (every build does)."""
    counts = entry["counts"]
    for key, value in data_counts(arrays).items():
        if (key in DERIVED_COUNTS or key in counts) and counts.get(key) != value:
            raise TableError(f"{file}: the manifest's counts.{key} = {counts.get(key)!r} is not the data's {value!r}")


def stored_evaluators(loop: str, arrays: dict[str, np.ndarray], list_tolerance: float = fmt.LIST_TOLERANCE):
    """The evaluators of both representations of one stored controller's arrays, on normalised points.

    Returns
    -------
    dict
        ``{representation: f}`` with ``f(t (P, n)) -> (du0 (P, n_u), status (P,))`` (no domain mapping).
    """
    from uqh_empc.runtime.active_set import ActiveSetTable

    tables = {
        "laws": ControllerTable(loop, 0, arrays, 0.0, "(build)", list_tolerance),
        "active-set": ActiveSetTable(loop, 0, arrays, 0.0, "(build)"),
    }
    return {name: (lambda t, table=table: table.evaluate_unit(t)[:2]) for name, table in tables.items()}


EMBEDDED_ARRAYS = ("center", "inv_scale", "laws", "law_offsets", "tree_hp", "node_hp", "node_next", "list_offsets",
                   "list_regions", "list_masks", "hyperplanes", "region_offsets", "region_rows", "region_law")  # fmt: skip
"""The arrays an embedded ``laws`` evaluator needs (``uqh-empc export-c`` writes these)."""

EMBEDDED_ACTIVE_SET: dict[str, int] = {
    "center": 0, "inv_scale": 0, "tree_hp": 0, "node_hp": 4, "node_next": 4, "list_offsets": 4, "list_regions": 2,
    "list_row_masks": 8, "region_sets": 4, "set_offsets": 4, "set_rows": 1, "kkt_r": 8, "kkt_m": 8, "kkt_k": 8,
    "kkt_z": 8, "kkt_scale": 8,
}  # fmt: skip
"""The arrays an embedded ``active-set`` evaluator needs and the bytes of an entry (0: a float of the
storage precision): list entries are 16-bit region indices, set rows 8-bit row indices, the KKT
data double in every build."""

EMBEDDED_MAPPED = ("center", "inv_scale")
"""The arrays a mapped controller's descriptor adds to its representative's."""


def embedded_bytes(table: TableBase, precision: str = "double", representation: str | None = None) -> int:
    """Bytes of the arrays an embedded evaluator stores for ``table``, with floats in ``precision``.

    ``representation`` (default: the table's) selects the stored arrays counted (a stored table
    holds both). A mapped controller counts only its own normalisation (it shares its
    representative's tables).
    """
    if precision not in ("double", "float"):
        raise ValueError(f"precision must be 'double' or 'float'; got {precision!r}")
    representation = representation or table.representation
    if representation not in fmt.REPRESENTATIONS:
        raise ValueError(f"representation must be one of {fmt.REPRESENTATIONS}; got {representation!r}")
    size = 8 if precision == "double" else 4
    a = table.arrays
    if representation == "active-set" and not hasattr(table, "representative"):
        return int(sum(a[name].size * (width or size) for name, width in EMBEDDED_ACTIVE_SET.items()))
    names = EMBEDDED_MAPPED if hasattr(table, "representative") else EMBEDDED_ARRAYS
    if names is EMBEDDED_ARRAYS:  # the region rows as embedded: only those some list entry tests
        a = dict(a)
        a["region_offsets"], a["region_rows"], a["list_masks"] = table.embedded_rows()
    total = 0
    for name in names:
        total += a[name].size * (size if a[name].dtype.kind == "f" else 4)  # indices int32, masks uint32
    return int(total)
