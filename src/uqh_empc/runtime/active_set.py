"""The ``active-set`` representation's numpy evaluator: :class:`ActiveSetTable`.

The rule is :func:`mpt.table_contract.evaluate_active_set`: the tree walk to a leaf, then one
KKT solve per candidate active set, certified by the multipliers' and slacks' signs over the
list's rows; the first candidate without a violation gives the move, else the least violated
within the tolerance, and a point no candidate certifies gets the status
:attr:`~uqh_empc.runtime.status.Status.UNCERTIFIED` (never a move). Vectorised here:
each candidate's block of the Gram matrix is inverted once at load time, and a batch checks its
points' candidates rank by rank (only the points not yet certified), so the results equal the
C runtime's (an LDL' solve per candidate) to rounding. Numpy only.
"""

from __future__ import annotations

import numpy as np

from mpt import table_contract as contract
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.status import Status
from uqh_empc.runtime.table_base import Domain, TableBase, dot_rows

__all__ = ["ActiveSetTable"]


class ActiveSetTable(TableBase):
    """One stored controller's ``active-set`` table and its evaluator (see ``docs/table-format.md``).

    Parameters
    ----------
    loop, mode, arrays, box_tolerance, file
        As :class:`~uqh_empc.runtime.table_base.TableBase` (``arrays``: the model and every
        stored array).
    domain : Domain, optional
        The fundamental domain the table holds (default: the whole box).
    """

    representation = "active-set"

    def __init__(self, loop: str, mode: int, arrays: dict[str, np.ndarray], box_tolerance: float, file: str,
                 domain: Domain | None = None) -> None:  # fmt: skip
        super().__init__(loop, mode, arrays, box_tolerance, file)
        self._check(arrays)
        self.domain = domain or Domain.trivial(self.n_theta, self.n_u)
        a = arrays
        m = a["kkt_r"].shape[0]
        sizes = np.diff(a["set_offsets"]).astype(np.int64)
        k = int(sizes.max(initial=0))
        self._m = m
        self.tolerance = float(a["kkt_tolerance"][0])
        self._scale_ext = np.append(a["kkt_scale"], 1.0)  # per row (and the padding row m)
        pad = np.full((sizes.size, max(k, 1)), m, dtype=np.int64)  # row m: a zero row of the extended data
        inverse = np.zeros((sizes.size, max(k, 1), max(k, 1)))
        for s in range(sizes.size):
            rows = a["set_rows"][a["set_offsets"][s] : a["set_offsets"][s + 1]].astype(np.int64)
            pad[s, : rows.size] = rows
            if rows.size:
                inverse[s, : rows.size, : rows.size] = np.linalg.inv(a["kkt_m"][np.ix_(rows, rows)])
        self._pad = pad
        self._inverse = inverse
        self._m_ext = np.zeros((m + 1, m + 1))
        self._m_ext[:m, :m] = a["kkt_m"]
        self._k_ext = np.zeros((self.n_u, m + 1))
        self._k_ext[:, :m] = a["kkt_k"]
        bits = np.arange(m, dtype=np.uint64)
        self._list_rows = ((a["list_row_masks"][:, None] >> bits[None, :]) & np.uint64(1)).astype(bool)
        # each list's candidate sets: its regions' sets, in order
        rs = a["region_sets"].astype(np.int64)
        per_entry = rs[a["list_regions"] + 1] - rs[a["list_regions"]]
        starts = np.repeat(rs[a["list_regions"]], per_entry)
        local = np.arange(per_entry.sum()) - np.repeat(np.cumsum(per_entry) - per_entry, per_entry)
        self._list_sets = starts + local
        entry_offsets = a["list_offsets"].astype(np.int64)
        self._list_set_offsets = np.concatenate([[0], np.cumsum(per_entry)])[entry_offsets]

    def _check(self, a: dict[str, np.ndarray]) -> None:
        for name, (dtype, ndim) in {**fmt.MODEL_ARRAYS, **contract.TREE_ARRAYS, **contract.ACTIVE_SET_ARRAYS}.items():
            if name not in a:
                self._fail(f"array {name!r} is missing")
            if a[name].dtype != np.dtype(dtype) or a[name].ndim != ndim:
                self._fail(f"array {name!r} must be {np.dtype(dtype)} with {ndim} dimension(s); got {a[name].dtype} {a[name].shape}")
        for name in ("tree_hp", "kkt_r", "kkt_m", "kkt_k", "kkt_z", "kkt_scale", "kkt_tolerance", *fmt.MODEL_ARRAYS):
            if a[name].dtype.kind == "f" and not np.all(np.isfinite(a[name])):
                self._fail(f"array {name!r} has non-finite values")
        self._check_model()
        n, u = self.n_theta, self.n_u
        m = a["kkt_r"].shape[0]
        if not 1 <= m <= contract.MAX_ROWS:
            self._fail(f"kkt_r must have 1..{contract.MAX_ROWS} rows; got {m}")
        shapes = {"kkt_r": (m, n + 1), "kkt_m": (m, m), "kkt_k": (u, m), "kkt_z": (u, n + 1), "kkt_scale": (m,),
                  "kkt_tolerance": (1,)}  # fmt: skip
        for name, shape in shapes.items():
            if a[name].shape != shape:
                self._fail(f"array {name!r} must have shape {shape}; got {a[name].shape}")
        if not a["kkt_tolerance"][0] >= 0 or np.any(a["kkt_scale"] < 0):
            self._fail("kkt_tolerance and kkt_scale must be non-negative")
        if a["set_offsets"].shape[0] < 2:
            self._fail("set_offsets must describe at least one active set")
        self._check_offsets("set_offsets", a["set_rows"].shape[0])
        n_regions = a["region_sets"].shape[0] - 1
        if n_regions < 1:
            self._fail("region_sets must describe at least one region")
        self._check_offsets("region_sets", a["set_offsets"].shape[0] - 1)
        if np.any(np.diff(a["region_sets"]) < 1):
            self._fail("every region must have at least one active set")
        if np.any(np.diff(a["set_offsets"]) > contract.MAX_ACTIVE):
            self._fail(f"an active set has more than {contract.MAX_ACTIVE} rows")
        if np.any(a["set_rows"] >= m):
            self._fail("set_rows references a constraint row out of range")
        for s in range(a["set_offsets"].shape[0] - 1):
            rows = a["set_rows"][a["set_offsets"][s] : a["set_offsets"][s + 1]]
            if np.any(np.diff(rows.astype(np.int64)) <= 0):
                self._fail(f"active set {s} must list distinct rows in increasing order")
        self._check_tree(n_regions)
        if a["list_row_masks"].shape != (a["list_offsets"].shape[0] - 1,):
            self._fail("list_row_masks must hold one mask per list")
        if m < 64 and np.any(a["list_row_masks"] >> np.uint64(m)):
            self._fail("list_row_masks names a constraint row out of range")

    # -- evaluation --------------------------------------------------------------
    def _multipliers(self, sets: np.ndarray, r: np.ndarray) -> np.ndarray:
        """``lambda = -M_AA^-1 r_A`` of each point's set, padded with zeros (P, k)."""
        r_ext = np.concatenate([r, np.zeros((r.shape[0], 1))], axis=1)
        r_a = np.take_along_axis(r_ext, self._pad[sets], axis=1)
        return -np.einsum("pij,pj->pi", self._inverse[sets], r_a)

    def _violations(self, sets: np.ndarray, lists: np.ndarray, lam: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Each point's candidate violation ``w`` (the contract's), ``inf`` where a condition exceeds
        the tolerance, shape (P,)."""
        rows = self._pad[sets]  # (P, k)
        valid = rows < self._m
        dual = np.where((lam < 0) & valid, -lam / self._scale_ext[rows], 0.0)
        cols = self._m_ext[: self._m][:, rows].transpose(1, 0, 2)  # (P, m, k)
        slack = r + np.einsum("pik,pk->pi", cols, lam)
        own = np.zeros((rows.shape[0], self._m + 1), dtype=bool)
        np.put_along_axis(own, rows, True, axis=1)  # the set's rows (slack 0 by construction); padding: column m
        checked = self._list_rows[lists] & ~own[:, : self._m]
        primal = np.where((slack < 0) & checked, -slack / self._scale_ext[None, : self._m], 0.0)
        w = np.maximum(dual.max(axis=1, initial=0.0), primal.max(axis=1, initial=0.0))
        return np.where(w > self.tolerance, np.inf, w)

    def _moves(self, sets: np.ndarray, lam: np.ndarray, t: np.ndarray) -> np.ndarray:
        Z = self.arrays["kkt_z"]
        du0 = np.stack([dot_rows(np.broadcast_to(Z[j, :-1], t.shape), t) + Z[j, -1] for j in range(Z.shape[0])], axis=1)
        K = self._k_ext[:, self._pad[sets]]  # (n_u, P, k)
        return du0 - np.einsum("jpk,pk->pj", K, lam)

    def evaluate_unit(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First moves at normalised points of the box (the contract's rule, vectorised)."""
        a = self.arrays
        t_d, e = self.domain.into(t)
        P = t.shape[0]
        leaf = self.walk_leaves(t_d)
        R = a["kkt_r"]
        r = t_d @ R[:, :-1].T + R[:, -1]
        chosen = np.full(P, -1, dtype=np.int64)
        lam = np.zeros((P, self._pad.shape[1]))
        resolved = a["node_hp"][leaf] == contract.LEAF
        if np.any(resolved):
            sets = a["region_sets"][a["node_next"][leaf[resolved]]].astype(np.int64)
            chosen[resolved] = sets
            lam[resolved] = self._multipliers(sets, r[resolved])
        listed = np.flatnonzero(~resolved)
        if listed.size:
            lists = a["node_next"][leaf[listed]].astype(np.int64)
            lo = self._list_set_offsets[lists]
            n_cand = self._list_set_offsets[lists + 1] - lo
            live = np.arange(listed.size)
            best = np.full(listed.size, np.inf)  # the least violation so far (inf: none within the tolerance)
            best_set = np.full(listed.size, -1, dtype=np.int64)
            best_lam = np.zeros((listed.size, self._pad.shape[1]))
            rank = 0
            while live.size:
                live = live[n_cand[live] > rank]
                if not live.size:
                    break
                sets = self._list_sets[lo[live] + rank]
                points = listed[live]
                l = self._multipliers(sets, r[points])
                w = self._violations(sets, lists[live], l, r[points])
                w = np.where(np.all(np.isfinite(l), axis=1), w, np.inf)  # a failed factorisation: dropped
                ok = w == 0.0
                chosen[points[ok]] = sets[ok]
                lam[points[ok]] = l[ok]
                better = ~ok & (w < best[live])
                best[live[better]] = w[better]
                best_set[live[better]] = sets[better]
                best_lam[live[better]] = l[better]
                live = live[~ok]
                rank += 1
            fallback = (chosen[listed] < 0) & (best_set >= 0)  # no candidate exact: the least violated
            chosen[listed[fallback]] = best_set[fallback]
            lam[listed[fallback]] = best_lam[fallback]
        status = np.where(chosen >= 0, int(Status.OK), int(Status.UNCERTIFIED)).astype(np.int8)
        good = chosen >= 0
        du0 = np.full((P, self.n_u), np.nan)
        if np.any(good):
            du0[good] = self._moves(chosen[good], lam[good], t_d[good])
            du0[good] = self.domain.back(du0[good], e[good])
        law = np.where(good, chosen * self.domain.order + e, -1)
        return du0, status, law
