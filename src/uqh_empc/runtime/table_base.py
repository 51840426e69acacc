"""What every controller table shares: its model arrays, the parameter checks, the batch API.

A controller's table (:class:`TableBase`) normalises a parameter with its own box, refuses a
non-finite one or one outside the box (a status), and hands the normalised points to its
evaluation (:meth:`TableBase.evaluate_unit`): a stored representation
(:class:`uqh_empc.runtime.tables.ControllerTable`, laws; :class:`uqh_empc.runtime.active_set.ActiveSetTable`)
or the image of another mode's table (:class:`uqh_empc.runtime.mapped.MappedTable`).
A stored table may hold a fundamental domain of its stabiliser only (:class:`Domain`): it maps
each point into the domain first and the move back (the rule of
:func:`mpt.table_contract.canonical_element`). Numpy only.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mpt import table_contract as contract
from uqh_empc.loops import loop_spec
from uqh_empc.runtime.source import ModeModel
from uqh_empc.runtime.status import Status

__all__ = ["TableError", "Evaluation", "Domain", "TableBase", "real_array"]

_UNSET = object()
_STATUS = tuple(Status(v) for v in range(max(Status) + 1))
_F8 = np.dtype(np.float64)


class TableError(ValueError):
    """A table set or file that cannot be used; the message names the file and the check."""


_REAL_KINDS = frozenset("fiu")
"""numpy dtype kinds taken as real numbers (float, signed and unsigned integers): complex values
would lose their imaginary part, strings and objects are not numbers, booleans not parameters."""


def real_array(theta: Any) -> np.ndarray:
    """``theta`` as a float64 array; a :class:`TypeError` naming ``theta`` if it holds no real numbers
    (complex, string, boolean or object entries included)."""
    if type(theta) is np.ndarray and theta.dtype is _F8:
        return theta  # the common case, without asarray's argument handling
    try:
        array = np.asarray(theta)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"theta must be an array of real numbers; got {type(theta).__name__} ({exc})") from None
    if array.dtype.kind not in _REAL_KINDS:
        raise TypeError(f"theta must be an array of real numbers; got {type(theta).__name__} of dtype {array.dtype}")
    return array.astype(np.float64, copy=False)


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
        Law index (laws: the mixed-radix combination of the per-output law indices; active-set:
        the active set), times the stabiliser's order plus the element that mapped the point
        into the stored domain; -1 on failure.
    """

    du0: np.ndarray
    status: np.ndarray
    law: np.ndarray


@dataclass(frozen=True, eq=False)
class Domain:
    """A stored table's fundamental domain: its stabiliser (theta and first-move maps) and key coordinates.

    Attributes
    ----------
    keys : tuple of int
    theta_perm, theta_sign : (E, n) int64 ndarray
        Element ``e`` maps ``t`` to ``theta_sign[e] * t[theta_perm[e]]`` (the identity first).
    u_perm, u_sign : (E, n_u) int64 ndarray
        Its first-move map.
    """

    keys: tuple[int, ...]
    theta_perm: np.ndarray
    theta_sign: np.ndarray
    u_perm: np.ndarray
    u_sign: np.ndarray

    @property
    def order(self) -> int:
        return int(self.theta_perm.shape[0])

    @classmethod
    def trivial(cls, n: int, n_u: int) -> Domain:
        return cls((), np.arange(n)[None, :], np.ones((1, n), dtype=np.int64), np.arange(n_u)[None, :],
                   np.ones((1, n_u), dtype=np.int64))  # fmt: skip

    def into(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each point mapped into the domain and the element used: ``(t_D (P, n), e (P,))``."""
        if self.order == 1:
            return t, np.zeros(t.shape[0], dtype=np.int64)
        e = contract.canonical_elements(t, self.keys, self.theta_perm, self.theta_sign)
        return contract.apply_elements(t, e, self.theta_perm, self.theta_sign), e

    def back(self, du0: np.ndarray, e: np.ndarray) -> np.ndarray:
        """The moves at the points before :meth:`into`: each element's first-move map inverted."""
        if self.order == 1:
            return du0
        return contract.invert_elements(du0, e, self.u_perm, self.u_sign)


class TableBase:
    """One controller's table: model arrays, parameter checks and the batch/single-call API.

    Parameters
    ----------
    loop : str
    mode : int
    arrays : dict
        At least :data:`uqh_empc.runtime.tableformat.MODEL_ARRAYS` (validated by the loader).
    box_tolerance : float
    file : str
        Named in errors.
    """

    representation = "laws"

    def __init__(self, loop: str, mode: int, arrays: dict[str, np.ndarray], box_tolerance: float, file: str) -> None:
        self.loop = loop
        self.mode = mode
        self.arrays = arrays
        self.box_tolerance = box_tolerance
        self.file = file

    def _fail(self, check: str) -> None:
        raise TableError(f"{self.file}: {check}")

    @property
    def n_theta(self) -> int:
        return int(self.arrays["center"].shape[0])

    @property
    def n_u(self) -> int:
        return int(self.arrays["u_min"].shape[0])

    def unit(self, theta: np.ndarray) -> np.ndarray:
        """Normalised parameters ``(theta - center) * inv_scale``."""
        return (theta - self.arrays["center"]) * self.arrays["inv_scale"]

    def evaluate_unit(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First moves at normalised points of the box ``t`` (P, n): ``(du0 (P, n_u), status (P,), law (P,))``."""
        raise NotImplementedError

    def stored_unit(self, t: np.ndarray) -> tuple[TableBase, np.ndarray]:
        """The stored table that evaluates this one and each normalised point ``t`` (P, n) in its
        fundamental domain (a stored table: itself, the points mapped into its domain)."""
        return self, self.domain.into(t)[0]

    def evaluate(self, theta: Any) -> Evaluation:
        """Evaluate first moves at a batch of parameters ``theta`` (P, n_theta) (or one, (n_theta,)).

        Returns an :class:`Evaluation` (batched even for one parameter).
        """
        theta = real_array(theta)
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
            d, s, l = self.evaluate_unit(t[ok])
            good = s == int(Status.OK)
            du0[ok[good]] = d[good]
            law[ok[good]] = l[good]
            status[ok] = s
        return Evaluation(du0, status, law)

    def evaluate_batch(self, theta: Any) -> Evaluation:
        """:meth:`evaluate`, through the C runtime when it is available (the same results to rounding)."""
        theta = real_array(theta)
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

            native = self._native = native_module.evaluator(self)
        return native

    def evaluate_one(self, theta: Any) -> tuple[np.ndarray, Status, int]:
        """First move at one parameter ``theta`` (n_theta,): ``(du0, status, law index)``.

        Goes through the C runtime (:mod:`uqh_empc.runtime.native`) when a compiler is
        available and ``UQH_EMPC_NATIVE`` is not 0, else through :meth:`evaluate`; the two
        give the same results (``du0`` NaN and law -1 unless the status is OK).
        """
        du0, status, law = self._one(real_array(theta))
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

    def mode_model(self) -> ModeModel:
        a = self.arrays
        return ModeModel(
            loop=self.loop, j=self.mode, A_d=a["A_d"], B_d=a["B_d"], B_dist=a["B_dist"], u_ss_map=a["u_ss_map"],
            theta_lo=a["theta_lo"], theta_hi=a["theta_hi"], u_min=a["u_min"], u_max=a["u_max"],
        )  # fmt: skip

    # -- checks shared by the loaders of every kind --------------------------------
    def _check_model(self) -> None:
        a = self.arrays
        spec = loop_spec(self.loop)
        n, u = spec.n_theta, spec.n_u
        for name in ("center", "inv_scale", "theta_lo", "theta_hi"):
            if a[name].shape != (n,):
                self._fail(f"array {name!r} must have shape ({n},); got {a[name].shape}")
        if np.any(a["inv_scale"] <= 0):
            self._fail("inv_scale must be positive")
        if np.any(a["theta_lo"] > a["theta_hi"]):
            self._fail("theta_lo exceeds theta_hi")
        shapes = {"A_d": (spec.n_x, spec.n_x), "B_d": (spec.n_x, u), "B_dist": (spec.n_x, spec.n_d),
                  "u_ss_map": (u, spec.n_d), "u_min": (u,), "u_max": (u,)}  # fmt: skip
        for name, shape in shapes.items():
            if a[name].shape != shape:
                self._fail(f"array {name!r} must have shape {shape}; got {a[name].shape}")

    def _check_offsets(self, name: str, total: int, length: int | None = None) -> None:
        o = self.arrays[name]
        if (length is not None and o.shape != (length,)) or o.shape[0] < 1 or o[0] != 0 or o[-1] != total or np.any(np.diff(o) < 0):
            size = f"{length} " if length is not None else ""
            self._fail(f"array {name!r} must be {size}non-decreasing offsets from 0 to {total}")

    def _check_tree(self, n_payload: int) -> None:
        """The tree and its lists (:data:`mpt.table_contract.TREE_ARRAYS`) against ``n_payload`` regions/sets."""
        a = self.arrays
        if a["tree_hp"].shape[1] != self.n_theta + 1:
            self._fail(f"array 'tree_hp' must have {self.n_theta + 1} columns; got {a['tree_hp'].shape}")
        hp = a["node_hp"].astype(np.int64)
        nxt = a["node_next"].astype(np.int64)
        K = hp.shape[0]
        if K < 1 or nxt.shape != (K,):
            self._fail("node_hp and node_next must be one shape with at least one node")
        if a["tree_depth"].shape != (1,) or a["tree_depth"][0] < 0:
            self._fail("tree_depth must be one non-negative depth")
        self._check_offsets("list_offsets", a["list_regions"].shape[0])
        n_lists = a["list_offsets"].shape[0] - 1
        if np.any(np.diff(a["list_offsets"]) < 1):
            self._fail("every list leaf must hold at least one region")
        if np.any(a["list_regions"] < 0) or np.any(a["list_regions"] >= n_payload):
            self._fail("list_regions references a region out of range")
        internal = hp >= 0
        idx = np.arange(K)
        if np.any(hp < contract.LIST_LEAF) or np.any(hp >= a["tree_hp"].shape[0]):
            self._fail("node_hp references a hyperplane out of range")
        if np.any(internal & ((nxt <= idx) | (nxt + 1 >= K))):
            self._fail("an internal node's children must follow it and exist")
        if np.any((hp == contract.LEAF) & ((nxt < 0) | (nxt >= n_payload))):
            self._fail("a leaf references a region out of range")
        if np.any((hp == contract.LIST_LEAF) & ((nxt < 0) | (nxt >= n_lists))):
            self._fail("a list leaf references a list out of range")
        depth = contract.leaf_depths(hp, nxt)
        if depth.max(initial=0) > a["tree_depth"][0]:
            self._fail(f"a path is longer than the recorded depth {int(a['tree_depth'][0])}")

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

    def walk_leaves(self, t: np.ndarray) -> np.ndarray:
        """The leaf node each normalised point reaches (P,) (the contract's walk, vectorised)."""
        a = self.arrays
        node = np.zeros(t.shape[0], dtype=np.int64)
        for _ in range(int(a["tree_depth"][0])):
            h = a["node_hp"][node]
            live = np.flatnonzero(h >= 0)
            if live.size == 0:
                break
            rows = a["tree_hp"][h[live]]
            right = dot_rows(rows[:, :-1], t[live]) > rows[:, -1]
            node[live] = a["node_next"][node[live]] + right
        return node


def dot_rows(rows: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Row-wise dot products ``sum_i rows[p, i] * t[p, i]`` summed left to right (the C runtime's order)."""
    s = rows[:, 0] * t[:, 0]
    for i in range(1, rows.shape[1]):
        s = s + rows[:, i] * t[:, i]
    return s


__all__ += ["dot_rows"]
