"""Settings of the mpQP solver (one frozen dataclass, unknown keys raise)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from mpt.tolerances import Tolerances

STRATEGIES = ("facet", "combinatorial")


@dataclass(frozen=True)
class SolverSettings:
    """Settings of :func:`mpt.solve_mpqp`.

    Parameters
    ----------
    tolerances : Tolerances
        Every numerical threshold of the solve.
    strategy : {"facet", "combinatorial"}
        ``"facet"`` (default) moves from a region only across its facets (add or
        remove the constraint of the facet); ``"combinatorial"`` tries every
        add-one and remove-one neighbour of each optimal active set, as
        ParametricDAQP does. Both fall back to the combinatorial rule around
        degenerate (lower-dimensional, LICQ-violating) active sets and give the
        same partition; the facet rule needs far fewer candidates.
    max_regions : int or None
        Stop with ``SolveStatus.REGION_LIMIT`` after this many regions.
    time_limit : float or None
        Stop with ``SolveStatus.TIME_LIMIT`` after this many seconds.
    chunk_size : int
        Candidates evaluated per round (and per executor task); the partition
        does not depend on the executor, only on this number.
    task_size : int
        Candidates per executor task.
    max_lp_iterations : int
        Iteration limit of one LP in the native kernels.
    initial_attempts : int
        Points tried (box centre, then seeded random points) to find a first
        optimal active set with a full-dimensional region.
    seed : int
        Seed of those random points.
    coverage_repair : bool
        After the exploration, probe across every facet whose add/remove
        neighbour was not an optimal full-dimensional active set, and resume
        from any optimal active set found there (guards completeness under
        degeneracy).
    progress : callable or None
        Called as ``progress(n_regions, n_explored, n_pending, elapsed_s)`` after each round.
    """

    tolerances: Tolerances = field(default_factory=Tolerances)
    strategy: str = "facet"
    max_regions: int | None = None
    time_limit: float | None = None
    chunk_size: int = 512
    task_size: int = 128
    max_lp_iterations: int = 2000
    initial_attempts: int = 64
    seed: int = 0
    coverage_repair: bool = True
    progress: Callable[[int, int, int, float], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.tolerances, Tolerances):
            raise TypeError(f"tolerances must be a Tolerances; got {type(self.tolerances).__name__}")
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy must be one of {STRATEGIES}; got {self.strategy!r}")
        for name in ("chunk_size", "task_size", "max_lp_iterations", "initial_attempts"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer; got {value!r}")
        if self.max_regions is not None and (
            isinstance(self.max_regions, bool) or not isinstance(self.max_regions, int) or self.max_regions < 1
        ):
            raise ValueError(f"max_regions must be a positive integer or None; got {self.max_regions!r}")
        if self.time_limit is not None and (
            isinstance(self.time_limit, bool)
            or not isinstance(self.time_limit, (int, float))
            or not (0 < float(self.time_limit) < float("inf"))
        ):
            raise ValueError(f"time_limit must be a positive number of seconds or None; got {self.time_limit!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer; got {self.seed!r}")
        if not isinstance(self.coverage_repair, bool):
            raise ValueError(f"coverage_repair must be True or False; got {self.coverage_repair!r}")
        if self.progress is not None and not callable(self.progress):
            raise TypeError("progress must be callable or None")

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> SolverSettings:
        """Build settings from a mapping; unknown keys raise ``ValueError``."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown solver setting(s) {unknown}; known: {sorted(names)}")
        values = dict(values)
        if isinstance(values.get("tolerances"), dict):
            values["tolerances"] = Tolerances(**values["tolerances"])
        return cls(**values)

    def record(self) -> dict[str, Any]:
        """The settings that determine a partition, as a plain mapping (for manifests)."""
        return {
            "tolerances": self.tolerances.as_dict(),
            "strategy": self.strategy,
            "chunk_size": self.chunk_size,
            "max_lp_iterations": self.max_lp_iterations,
            "initial_attempts": self.initial_attempts,
            "seed": self.seed,
            "coverage_repair": self.coverage_repair,
        }
