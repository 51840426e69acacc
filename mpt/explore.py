"""Exploration of the optimal active sets of an mpQP: :func:`solve_mpqp`.

The walk starts from the active set optimal at a point of the box and moves
to neighbouring active sets that add or remove one constraint. With the
default ``"facet"`` strategy a full-dimensional region is left only across its
facets (the constraint that defines a facet is added if its slack defines it,
removed if its multiplier does); around degenerate active sets -- non-empty
but lower-dimensional regions, LICQ failures, identically-zero multipliers --
every add/remove neighbour is tried (the ``"combinatorial"`` strategy does that
everywhere, as ParametricDAQP does). After the walk, a coverage repair probes
beyond every facet whose neighbour was not found optimal and resumes from
what the online QP finds there.

Explored active sets live in a hash map of bitmasks. Candidates are evaluated
in rounds of ``settings.chunk_size``; an ``executor`` spreads a round over
workers in tasks of ``settings.task_size``, and the rounds do not depend on the
executor, so the partition (regions and their order) is identical whatever it is.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from concurrent.futures import Executor

import numpy as np

from mpt.lp import facet_centre
from mpt.dual import CandidateBatch, DualForm, Evaluator, build_dual, evaluate_task
from mpt.normalization import Normalization
from mpt.oracle import QPOracle
from mpt.partition import Partition, SolveStats
from mpt.problem import MPQP
from mpt.settings import SolverSettings
from mpt.status import CandidateStatus, SolveStatus
from mpt.store import GrowableArray, RegionStore

_PENDING = -1


def solve_mpqp(problem: MPQP, settings: SolverSettings | None = None, executor: Executor | None = None) -> Partition:
    """Solve an mpQP explicitly: the critical regions and affine laws over its parameter box.

    Parameters
    ----------
    problem : MPQP
    settings : SolverSettings, optional
        Tolerances, strategy, limits (defaults: ``SolverSettings()``).
    executor : concurrent.futures.Executor, optional
        Spreads each round of candidates over its workers; the result does not
        depend on it.

    Returns
    -------
    Partition
        With ``status`` SOLVED, or TIME_LIMIT / REGION_LIMIT (partial), or
        INFEASIBLE (no region; the QP has no full-dimensional feasible
        parameter set in the box).

    Raises
    ------
    TypeError
        If ``problem`` is not an :class:`MPQP` or ``settings`` not a :class:`SolverSettings`.
    ValueError
        If every parameter is fixed (``theta_lo == theta_hi``).
    """
    if not isinstance(problem, MPQP):
        raise TypeError(f"problem must be an mpt.MPQP; got {type(problem).__name__}")
    if settings is None:
        settings = SolverSettings()
    if not isinstance(settings, SolverSettings):
        raise TypeError(f"settings must be an mpt.SolverSettings; got {type(settings).__name__}")
    if executor is not None and not isinstance(executor, Executor) and not hasattr(executor, "submit"):
        raise TypeError(f"executor must be a concurrent.futures.Executor; got {type(executor).__name__}")
    normalization = Normalization.from_box(problem.theta_lo, problem.theta_hi)
    if normalization.n_free == 0:
        raise ValueError("theta_lo equals theta_hi for every parameter: there is no parameter space to partition")
    return _Exploration(problem, normalization, settings, executor).run()


class _Exploration:
    def __init__(self, problem: MPQP, normalization: Normalization, settings: SolverSettings, executor) -> None:
        self.problem = problem
        self.norm = normalization
        self.settings = settings
        self.tol = settings.tolerances
        self.executor = executor
        self.dual: DualForm = build_dual(problem, normalization, self.tol)
        self.evaluator = Evaluator(self.dual, self.tol, settings.max_lp_iterations)
        self.m = self.dual.m
        self.n = self.dual.n
        self.n_z = self.dual.n_z
        self.seen: dict[int, int] = {}
        self.queue: deque[int] = deque()
        self.status_counts: Counter = Counter()
        self.lp_stats = np.zeros(4, dtype=np.int64)
        self.rounds = 0
        self.repair_probes = 0
        self.repair_regions = 0
        self.unresolved = 0
        self.small_facets = 0
        self.boundary_facets = 0
        self.store = RegionStore(self.n, self.n_z)
        self.facet_keys = GrowableArray((), np.int64, 16384)  # hyperplane keys of the stored rows, filled by the repair
        self._oracle: QPOracle | None = None
        self._farkas: tuple[int, np.ndarray, np.ndarray] | None = None  # region, its dependency coefficients

    # -- driver ---------------------------------------------------------------
    def run(self) -> Partition:
        t0 = time.perf_counter()
        self.deadline = None if self.settings.time_limit is None else t0 + float(self.settings.time_limit)
        self.t0 = t0
        status = SolveStatus.SOLVED
        if not self._seed():
            status = SolveStatus.INFEASIBLE
        repaired_upto = 0
        while status == SolveStatus.SOLVED:
            status = self._drain()
            if status != SolveStatus.SOLVED or not self.settings.coverage_repair:
                break
            before = len(self.store)
            if not self._repair(repaired_upto):
                status = SolveStatus.TIME_LIMIT  # the repair did not finish: coverage is not established
                break
            repaired_upto = before
            if not self.queue:
                break
        if status == SolveStatus.SOLVED and not len(self.store):
            status = SolveStatus.INFEASIBLE
        return self._partition(status, time.perf_counter() - t0)

    def _limit_status(self) -> SolveStatus | None:
        if self.settings.max_regions is not None and len(self.store) >= self.settings.max_regions:
            return SolveStatus.REGION_LIMIT
        if self.deadline is not None and time.perf_counter() > self.deadline:
            return SolveStatus.TIME_LIMIT
        return None

    def _drain(self) -> SolveStatus:
        chunk = self.settings.chunk_size
        while self.queue:
            limit = self._limit_status()
            if limit is not None:
                return limit
            batch = [self.queue.popleft() for _ in range(min(chunk, len(self.queue)))]
            results = self._evaluate([_indices(mask) for mask in batch])
            self.rounds += 1
            for i, mask in enumerate(batch):
                self._handle(mask, results, i)
            if self.settings.progress is not None:
                self.settings.progress(len(self.store), len(self.seen), len(self.queue), time.perf_counter() - self.t0)
        return SolveStatus.SOLVED

    # -- evaluation -------------------------------------------------------------
    def _evaluate(self, sets: list[tuple[int, ...]]) -> CandidateBatch:
        size = self.settings.task_size
        if self.executor is None or len(sets) <= size:
            batch = self.evaluator.evaluate(sets)
        else:
            chunks = [sets[i : i + size] for i in range(0, len(sets), size)]
            futures = [
                self.executor.submit(evaluate_task, self.dual, self.tol, self.settings.max_lp_iterations, c)
                for c in chunks
            ]
            batch = _concatenate([f.result() for f in futures])
        self.lp_stats += batch.stats
        return batch

    def _handle(self, mask: int, res: CandidateBatch, i: int) -> None:
        status = int(res.status[i])
        self.seen[mask] = status
        self.status_counts[CandidateStatus(status).name] += 1
        if status == CandidateStatus.FULL:
            self._store(mask, res, i)
            if self.settings.strategy == "facet":
                for rid in res.row_ids[i]:
                    if rid < self.m:
                        self._push(mask ^ (1 << int(rid)))
                for rid in res.aux[i]:
                    self._push(mask ^ (1 << rid))
            else:
                self._push_neighbours(mask, supersets=True)
        elif status == CandidateStatus.LP_FAIL or (status == CandidateStatus.LOWER and self.settings.strategy != "facet"):
            # the facet walk leaves lower-dimensional sets alone: the facets they sit on are
            # crossed by their own rows or probed by the coverage repair
            self._push_neighbours(mask, supersets=True)
        elif status == CandidateStatus.LICQ:
            # remove one row of the dependency found (any other removal keeps it)
            dependency = res.aux[i] or _indices(mask)
            for rid in dependency:
                self._push(mask & ~(1 << rid))
        elif status == CandidateStatus.WEAK:
            for rid in res.aux[i]:
                self._push(mask ^ (1 << rid))

    def _push(self, mask: int) -> None:
        if mask not in self.seen:
            self.seen[mask] = _PENDING
            self.queue.append(mask)

    def _push_neighbours(self, mask: int, supersets: bool) -> None:
        bits = _indices(mask)
        for i in bits:
            self._push(mask & ~(1 << i))
        if supersets and len(bits) < self.n_z:
            incompatible = self.dual.incompatible
            for j in range(self.m):
                if not (mask >> j) & 1 and not (incompatible[j] & mask):
                    self._push(mask | (1 << j))

    def _store(self, mask: int, res: CandidateBatch, i: int) -> None:
        self.store.append(
            mask, _indices(mask), res.centres[i], float(res.radii[i]), res.rows[i], res.row_ids[i],
            res.lambdas[i], res.lambda_centres[i], res.laws[i],
        )  # fmt: skip

    # -- start and repair -------------------------------------------------------
    def oracle(self) -> QPOracle:
        if self._oracle is None:
            self._oracle = QPOracle(self.problem, "daqp")
        return self._oracle

    def _seed(self) -> bool:
        """Queue the active set optimal at a box point whose region is full-dimensional."""
        rng = np.random.default_rng(self.settings.seed)
        points = [np.zeros(self.n)]
        feasible = _feasible_point(self.problem, self.norm)
        if feasible is None:
            return False
        points.append(feasible)
        points += list(rng.uniform(-1.0, 1.0, size=(self.settings.initial_attempts, self.n)))
        fallback: list[int] = []
        for p in points:
            active = self._active_set_at(p)
            if active is None:
                continue
            mask = _mask(active)
            if mask in self.seen or mask in fallback:
                continue
            res = self.evaluator.evaluate([active])
            status = int(res.status[0])
            if status == CandidateStatus.FULL:
                self._push(mask)
                return True
            if status != CandidateStatus.EMPTY:
                fallback.append(mask)
        for mask in fallback:  # only degenerate starts found: explore from them
            self._push(mask)
        return bool(fallback)

    def _active_set_at(self, unit_point: np.ndarray) -> tuple[int, ...] | None:
        theta = self.norm.from_unit(unit_point)
        sol = self.oracle().solve(theta)
        if not sol.solved:
            return None
        return sol.active_set(self.tol.active)

    def _repair(self, start: int) -> bool:
        """Probe beyond facets (of regions ``start:``) whose add/remove neighbour is not a stored region.

        Returns False if the time limit passed before every facet was examined (checked every
        :data:`REPAIR_CHECK_EVERY` regions), True otherwise.

        A facet is covered when an exchange neighbour lies across the same
        hyperplane (looked up by hashed hyperplane keys), when a Farkas
        certificate shows the QP infeasible beyond it (:meth:`_infeasible_beyond`),
        or when a point just beyond it lies in a stored region.
        Otherwise the online QP at that point gives the optimal active set,
        which is queued; if it is already known but does not hold the point
        (degenerate points, where the online solver's active set need not be
        the canonical one), the linearly independent subsets of the rows tight
        there are evaluated and those whose region holds the point are queued.
        """
        store = self.store
        index = {mask: r for r, mask in enumerate(store.masks)}
        self._key_new_regions()
        across = _HyperplaneIndex(self.facet_keys.view, store.row_offsets.view)
        pending: list[np.ndarray] = []
        for r in range(start, len(store)):
            if (r - start) % REPAIR_CHECK_EVERY == REPAIR_CHECK_EVERY - 1 and self.deadline is not None:
                if time.perf_counter() > self.deadline:
                    return False
            mask = store.masks[r]
            ids = store.row_ids(r)
            row_lo, row_hi = store.span(r)
            lo, hi = across.spans(-self.facet_keys.view[row_lo:row_hi])  # per facet: the regions facing it
            for j, rid in enumerate(ids):
                if rid >= self.m:
                    continue
                neighbour = mask ^ (1 << int(rid))
                if self.seen.get(neighbour) == CandidateStatus.FULL:
                    continue
                family = {index[f] for f in (neighbour, *(neighbour & ~(1 << i) for i in _indices(neighbour) if i != rid))
                          if f in index}  # fmt: skip
                span = int(lo[j]), int(hi[j])
                if across.owns_any(*span, family):
                    continue  # a neighbour lies across the same hyperplane
                if self._infeasible_beyond(r, int(rid)):
                    self.boundary_facets += 1
                    continue
                self.repair_probes += 1
                point = self._probe_point(r, j)
                if point is None:
                    self.small_facets += 1  # no room on the facet to probe from
                    continue
                if np.any(np.abs(point) > 1.0):
                    continue  # the facet lies on the box boundary: nothing beyond it to cover
                # the regions across that hyperplane, unless it bounds very many (a probe then costs a QP)
                nearby = (*family, *across.owners(*span)) if span[1] - span[0] <= OPPOSITE_CHECK_MAX else family
                if any(store.contains(f, point, self.tol.facet) for f in nearby):
                    continue
                pending.append(point)
        unlocated = []
        for point in pending:
            active = self._active_set_at(point)
            if active is None:
                continue  # infeasible beyond: the facet bounds the feasible set
            new = _mask(active)
            if new not in self.seen:
                self.repair_regions += 1
                self._push(new)
            elif not (new in index and store.contains(index[new], point, self.tol.facet)):
                unlocated.append(point)
        if not unlocated:
            return True
        points = np.array(unlocated)
        for point in points[self._locate_stored(points) < 0]:
            if not self._resolve_degenerate(point):
                self.unresolved += 1
        return True

    def _key_new_regions(self, chunk: int = 65536) -> None:
        """Extend :attr:`facet_keys` to every stored row (vectorised over chunks of rows)."""
        A, b = self.store.A.view, self.store.b.view
        for lo in range(len(self.facet_keys), len(b), chunk):
            self.facet_keys.extend(_hyperplane_keys(A[lo : lo + chunk], b[lo : lo + chunk]))

    def _locate_stored(self, points: np.ndarray) -> np.ndarray:
        """First stored region holding each point (within the facet tolerance), -1 if none."""
        from mpt import native

        store, tol = self.store, self.tol.facet
        return native.locate(store.row_offsets.view, store.A.view, store.b.view, points, tol, tol)[0]

    def _resolve_degenerate(self, point: np.ndarray, max_subsets: int = 4096) -> bool:
        """Queue the linearly independent subsets of the rows tight at ``point`` whose region holds it."""
        from itertools import combinations

        theta = self.norm.from_unit(point)
        sol = self.oracle().solve(theta)
        if not sol.solved:
            return False
        rhs = self.problem.w + self.problem.S @ theta
        slack = rhs - self.problem.G @ sol.z
        tight = [int(i) for i in np.flatnonzero(np.abs(slack) <= 1e3 * self.tol.active * (1.0 + np.abs(rhs)))]
        subsets = []
        for k in range(min(len(tight), self.n_z) + 1):
            subsets.extend(combinations(tight, k))
            if len(subsets) > max_subsets:
                return False
        subsets = [s for s in subsets if _mask(s) not in self.seen or self.seen[_mask(s)] == _PENDING]
        if not subsets:
            return False
        res = self.evaluator.evaluate(subsets)
        found = False
        for i, subset in enumerate(subsets):
            if res.status[i] == CandidateStatus.FULL:
                rows = res.rows[i]
                if np.all(rows[:, :-1] @ point <= rows[:, -1] + self.tol.facet):
                    self._push(_mask(subset))
                    self.repair_regions += 1
                    found = True
        return found

    def _infeasible_beyond(self, r: int, i: int) -> bool:
        """Whether the QP is infeasible beyond the slack-row facet ``i`` of region ``r`` (Farkas).

        If ``g_i = sum_j alpha_j g_j`` over the active rows with every ``alpha_j <= 0``, then
        ``g_i z >= sum_j alpha_j (w_j + S_j theta)`` for every feasible ``z``, so ``g_i z <= w_i + S_i
        theta`` needs ``r(theta) = w_i + S_i theta - sum_j alpha_j (w_j + S_j theta) >= 0``; ``r`` is
        the slack of row ``i`` along the region's law, which is negative beyond the facet: no ``z``
        is feasible there (the multipliers ``y_i = 1``, ``y_j = -alpha_j`` certify it).
        """
        active = self.store.active_set(r)
        if not active or i in active:
            return False
        if self._farkas is None or self._farkas[0] != r:  # every row at once for region r (facets come by region)
            G = self.dual.G
            GA = G[list(active)]
            alpha, *_ = np.linalg.lstsq(GA.T, G.T, rcond=None)  # (|A|, m)
            residual = np.linalg.norm(GA.T @ alpha - G.T, axis=0)
            self._farkas = (r, alpha, residual <= FARKAS_RESIDUAL * np.linalg.norm(G, axis=1))
        _, alpha, spanned = self._farkas
        if not spanned[i]:
            return False  # g_i is not in the span of the active rows
        a = alpha[:, i]
        return bool(np.all(a <= FARKAS_RESIDUAL * max(1.0, float(np.max(np.abs(a))))))

    def _probe_point(self, r: int, j: int) -> np.ndarray | None:
        """A point just beyond facet ``j`` of region ``r`` (:func:`_beyond_facet`)."""
        A, b = self.store.halfspaces(r)
        return _beyond_facet(np.column_stack([A, b]), j, self.store.centre(r), self.tol.facet)

    # -- result ---------------------------------------------------------------
    def _partition(self, status: SolveStatus, elapsed: float) -> Partition:
        stats = SolveStats(
            solve_time=elapsed,
            candidates=sum(self.status_counts.values()),
            by_status=dict(sorted(self.status_counts.items())),
            lps=int(self.lp_stats[0]),
            lp_iterations=int(self.lp_stats[1]),
            lp_failures=int(self.lp_stats[2]),
            repair_probes=self.repair_probes,
            repair_regions=self.repair_regions,
            unresolved_facets=self.unresolved,
            small_facets=self.small_facets,
            boundary_facets=self.boundary_facets,
            rounds=self.rounds,
        )
        self.seen.clear()  # the explored-set map is not part of the result: free it before the arrays settle
        return Partition(
            problem=self.problem,
            normalization=self.norm,
            status=status,
            tolerances=self.tol,
            **self.store.finish(),
            stats=stats,
        )


def _indices(mask: int) -> tuple[int, ...]:
    out = []
    while mask:
        low = mask & -mask
        out.append(low.bit_length() - 1)
        mask ^= low
    return tuple(out)


def _mask(indices) -> int:
    mask = 0
    for i in indices:
        mask |= 1 << int(i)
    return mask


def _concatenate(batches: list[CandidateBatch]) -> CandidateBatch:
    return CandidateBatch(
        status=np.concatenate([b.status for b in batches]),
        centres=np.concatenate([b.centres for b in batches]),
        radii=np.concatenate([b.radii for b in batches]),
        rows=[r for b in batches for r in b.rows],
        row_ids=[r for b in batches for r in b.row_ids],
        lambdas=[r for b in batches for r in b.lambdas],
        lambda_centres=[r for b in batches for r in b.lambda_centres],
        laws=[r for b in batches for r in b.laws],
        aux=[r for b in batches for r in b.aux],
        stats=np.sum([b.stats for b in batches], axis=0),
    )


FARKAS_RESIDUAL = 1e-12
"""Relative residual of the dependency ``g_i = G_A' alpha`` (and sign slack of ``alpha``) of a Farkas certificate."""

REPAIR_CHECK_EVERY = 1024
"""Regions the coverage repair examines between two looks at the time limit."""

OPPOSITE_CHECK_MAX = 64
"""The coverage repair tests a probe point against the regions across its facet's hyperplane only
when there are at most this many (on cdc-050 one hyperplane bounds 8,496 regions)."""

HYPERPLANE_GRID = 2.0**-20
"""Grid of the hyperplane keys: rows ``[a, b]`` (unit ``a``) rounded to it before hashing."""

_KEY_MULTIPLIERS = np.random.default_rng(20261212).integers(1, 2**62, size=64, dtype=np.int64) | 1


def _hyperplane_keys(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """64-bit keys of half-space rows ``A x <= b`` (``(q, n)``, ``(q,)``): equal for rows equal on :data:`HYPERPLANE_GRID`.

    Odd in the row (``key(-row) == -key(row)``, as rounding is symmetric), so the regions on the
    other side of a facet are looked up under the negated key. Rows that differ by rounding noise
    can straddle a grid line and get different keys: a key match is a hint, never a proof (the
    repair checks containment; a miss only costs an online solve).
    """
    n = A.shape[1]
    grid_a = np.rint(A / HYPERPLANE_GRID).astype(np.int64)
    grid_b = np.rint(b / HYPERPLANE_GRID).astype(np.int64)
    with np.errstate(over="ignore"):
        return grid_a @ _KEY_MULTIPLIERS[:n] + grid_b * _KEY_MULTIPLIERS[n]  # wraps around: a hash


class _HyperplaneIndex:
    """The stored regions by the hyperplane keys of their rows (sorted keys, searched).

    ``keys`` holds one key per stored row, region ``r``'s rows at ``row_offsets[r]:row_offsets[r + 1]``.
    """

    def __init__(self, keys: np.ndarray, row_offsets: np.ndarray) -> None:
        owner = np.repeat(np.arange(len(row_offsets) - 1, dtype=np.int64), np.diff(row_offsets))
        order = np.argsort(keys, kind="stable")
        self.keys, self.owner = keys[order], owner[order]

    def spans(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each key, the range ``[lo, hi)`` of :attr:`owner` holding the regions with a row of that key."""
        return np.searchsorted(self.keys, keys, side="left"), np.searchsorted(self.keys, keys, side="right")

    def owners(self, lo: int, hi: int) -> list[int]:
        return self.owner[lo:hi].tolist()

    def owns_any(self, lo: int, hi: int, regions) -> bool:
        """Whether one of ``regions`` owns a row in ``[lo, hi)`` (a binary search each: a run of equal
        keys lists its owners in increasing order, as the sort is stable and rows are stored by region)."""
        if hi <= lo or not regions:
            return False
        run = self.owner[lo:hi]
        wanted = np.fromiter(regions, dtype=np.int64)
        at = np.minimum(np.searchsorted(run, wanted), run.size - 1)
        return bool(np.any(run[at] == wanted))


def _feasible_point(problem: MPQP, norm: Normalization) -> np.ndarray | None:
    """A unit-box point where the QP is strictly feasible if possible (max common slack LP), else None."""
    from scipy.optimize import linprog

    m, n_z, n = problem.n_constraints, problem.n_z, norm.n_free
    if m == 0:
        return np.zeros(n)
    free = norm.free
    S_n = problem.S[:, free] * norm.scale[free]
    w_n = problem.w + problem.S @ norm.center
    # variables [z, theta_unit, t]: G z - S_n theta + t <= w_n, maximise t (t <= 1)
    A_ub = np.hstack([problem.G, -S_n, np.ones((m, 1))])
    c = np.zeros(n_z + n + 1)
    c[-1] = -1.0
    bounds = [(None, None)] * n_z + [(-1.0, 1.0)] * n + [(None, 1.0)]
    res = linprog(c, A_ub=A_ub, b_ub=w_n, bounds=bounds, method="highs")
    if res.status != 0 or -res.fun < -1e-9:
        return None
    return np.clip(res.x[n_z : n_z + n], -1.0, 1.0)


def _beyond_facet(rows: np.ndarray, j: int, centre: np.ndarray, tol: float) -> np.ndarray | None:
    """A point just outside facet ``j`` of ``{rows[:, :-1] x <= rows[:, -1]}`` and inside every other row.

    First the foot of the normal from the Chebyshev centre; if that misses the
    facet, the facet's own Chebyshev centre (one LP). The point is moved out
    along the normal by a small fraction of the facet's inscribed radius; it
    may leave the unit box (then the facet bounds the box, nothing is beyond).
    Returns None when the facet is too small to probe from.
    """
    A, b = rows[:, :-1], rows[:, -1]
    others = np.delete(np.arange(A.shape[0]), j)
    foot = centre + (b[j] - A[j] @ centre) * A[j]
    slack = np.r_[b[others] - A[others] @ foot, 1.0 - np.abs(foot)]
    radius = float(slack.min())
    if radius < 1e-3:  # the foot is near the facet's boundary: take the facet's Chebyshev centre
        found = facet_centre(rows, j)
        if found is not None and found[1] > radius:
            foot, radius = found
    step = min(0.25 * radius, 1e-6)
    if step <= 10 * tol:
        return None
    return foot + step * A[j]
