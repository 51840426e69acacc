"""The tolerances and the results of :mod:`uqh_empc.verify`: frozen dataclasses, JSON-ready."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["VerifyTolerances", "TOLERANCES", "Failure", "Coverage", "ControllerReport", "VerifyReport",
           "CLOSED_LOOP_SCENARIOS", "CLOSED_LOOP_SEED", "MAX_LISTED"]  # fmt: skip

CLOSED_LOOP_SCENARIOS = ("S1", "S2", "S3", "S4", "S5")
"""The scenarios of the closed-loop check (defined for the seed configuration)."""
CLOSED_LOOP_SEED = 0

MAX_LISTED = 1000
"""At most this many failures are listed per controller and check (all are counted)."""


@dataclass(frozen=True)
class VerifyTolerances:
    """The tolerances of every check, in one place (recorded in each report).

    Attributes
    ----------
    error : float
        Largest ``|du0_table - du0_QP|`` accepted, relative to the mode's input range
        ``u_max - u_min`` (per output).
    kkt : float
        Largest scaled KKT residual (:func:`mpt.check.kkt_residual`) at a region's centre.
    facet : float
        Point-location slack (normalised distance): a point is in a region when it violates
        none of its half-spaces by more than this; two regions overlap where a point is inside
        both by more than this.
    gap : float
        Coverage resolution (normalised): a facet piece counts as covered by a region when no
        row of that region is violated on it by more than this, and uncovered pieces with a
        smaller in-plane Chebyshev radius are slivers, not reported. Gaps between regions
        thinner than this are below the solver's resolution (its regions are at least
        ``min_radius = 1e-8`` thick).
    sliver : float
        Facet pieces left by a neighbour with a smaller in-plane radius (normalised) are tested
        at one point (covered when a region across holds it), not cut further: near
        lower-dimensional clusters of thin regions the exact set difference would split them
        into ever more pieces of about this size.
    near_facet : float
        Distance (normalised) of the near-facet samples from the facet.
    active : float
        Scaled slack below which a row may carry a multiplier in the KKT check.
    min_radius : float
        Regions with a smaller Chebyshev radius are thin (counted, not checked for KKT).
    max_facet_pieces : int
        Pieces examined per facet before the coverage of that facet is declared undecided
        (a failure).
    oracle_failures : int
        Oracle solves without a solution accepted per controller (a sample without a verdict).
    referee_share : float
        The referee is consulted where the oracle's error (or KKT residual) exceeds this share
        of its tolerance; the smaller of the two then counts.
    """

    error: float = 1e-7
    kkt: float = 1e-7
    facet: float = 1e-8
    gap: float = 1e-7
    sliver: float = 1e-6
    near_facet: float = 1e-6
    active: float = 1e-7
    min_radius: float = 1e-8
    max_facet_pieces: int = 2048
    oracle_failures: int = 0
    referee_share: float = 0.1

    def __post_init__(self) -> None:
        for name in ("error", "kkt", "facet", "gap", "sliver", "near_facet", "active", "min_radius"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value < 1.0:
                raise ValueError(f"VerifyTolerances.{name} must be a float in [0, 1); got {value!r}")
        share = self.referee_share
        if isinstance(share, bool) or not isinstance(share, (int, float)) or not 0.0 <= share <= 1.0:
            raise ValueError(f"VerifyTolerances.referee_share must be a float in [0, 1]; got {share!r}")
        for name in ("max_facet_pieces", "oracle_failures"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"VerifyTolerances.{name} must be a non-negative integer; got {value!r}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


TOLERANCES = VerifyTolerances()
"""The default tolerances."""


# ------------------------------------------------------------------------------------------
# results


@dataclass(frozen=True)
class Failure:
    """One failed check.

    Attributes
    ----------
    check : str
        ``equivalence``, ``evaluator``, ``hole``, ``overlap``, ``facet``, ``kkt``,
        ``closed-loop``, ``oracle`` or ``box``.
    controller : str
        ``"attitude-3"``.
    region : int or None
        Region index of the table (None where no region holds the point).
    theta : tuple of float or None
        The parameter (original units).
    value : float or None
        The error, residual or distance that failed.
    detail : str
    """

    check: str
    controller: str
    region: int | None
    theta: tuple[float, ...] | None
    value: float | None
    detail: str = ""

    def as_dict(self) -> dict[str, Any]:
        return {"check": self.check, "controller": self.controller, "region": self.region,
                "theta": None if self.theta is None else list(self.theta), "value": _num(self.value),
                "detail": self.detail}  # fmt: skip


@dataclass(frozen=True, eq=False)
class Coverage:
    """Outcome of :func:`check_coverage` for one controller.

    Attributes
    ----------
    facets : int
        Stored facets checked (box faces excluded).
    pieces : int
        Facet pieces examined (``facets`` when every facet is covered by one neighbour).
    slivers : int
        Pieces smaller than :attr:`VerifyTolerances.sliver`, tested at one point only.
    failures : tuple of Failure
        Holes next to facets (``check="facet"``) and undecided facets.
    n_failures : int
        All failing facets (``failures`` lists at most :data:`MAX_LISTED`).
    centres : (F, n) ndarray
        The centre of each checked facet (normalised units), for the near-facet samples.
    normals : (F, n) ndarray
        Outward unit normals of those facets.
    regions : (F,) ndarray of int
        The region of each facet.
    """

    facets: int
    pieces: int
    slivers: int
    failures: tuple[Failure, ...]
    n_failures: int
    centres: np.ndarray
    normals: np.ndarray
    regions: np.ndarray


@dataclass(frozen=True)
class ControllerReport:
    """Verification of one controller (see the module docstring for the checks).

    Attributes
    ----------
    controller : str
    regions : int
    samples, samples_near_facet : int
        Parameters sampled in all, and of them next to facets.
    max_error, p99_error : float
        Max and 99th percentile of the sample errors (relative to the input range).
    worst_theta : tuple of float or None
    worst_region : int or None
        The parameter of ``max_error`` and the region the runtime found for it.
    oracle_max_error : float or None
        The largest error against the oracle alone (before the referee's verdicts).
    disputed : int
        Samples (and closed-loop points) where the oracle failed or disagreed with the table
        and the referee agreed with the table: charged to the oracle, not a failure.
    holes, overlaps : int
        Sampled parameters in no region / inside two regions beyond the facet tolerance.
    evaluator_failures : int
        Samples in the box for which the runtime evaluator returned no first move.
    facets, facet_pieces, facet_failures, facet_slivers : int
        The coverage check (:func:`check_coverage`).
    kkt_regions : int
        Regions whose KKT residual was evaluated (thin regions are not).
    thin_regions : int
    max_kkt : float
    worst_kkt_region : int or None
    closed_loop_points : int or None
        Parameters of the closed-loop runs in this controller's mode (None: skipped).
    closed_loop_max_error : float or None
    closed_loop_worst_theta : tuple of float or None
    oracle_failures : int
    box_matches : bool
        The table's box equals the condensed problem's.
    failures : tuple of Failure
    n_failures : int
        All failures (``failures`` lists at most :data:`MAX_LISTED` per check).
    seconds : dict
        Wall time per check.
    passed : bool
    """

    controller: str
    regions: int
    samples: int
    samples_near_facet: int
    max_error: float
    p99_error: float
    worst_theta: tuple[float, ...] | None
    worst_region: int | None
    oracle_max_error: float | None
    disputed: int
    holes: int
    overlaps: int
    evaluator_failures: int
    facets: int
    facet_pieces: int
    facet_failures: int
    facet_slivers: int
    kkt_regions: int
    thin_regions: int
    max_kkt: float
    worst_kkt_region: int | None
    closed_loop_points: int | None
    closed_loop_max_error: float | None
    closed_loop_worst_theta: tuple[float, ...] | None
    oracle_failures: int
    box_matches: bool
    failures: tuple[Failure, ...]
    n_failures: int
    seconds: dict[str, float] = field(default_factory=dict)
    passed: bool = False

    def as_dict(self) -> dict[str, Any]:
        out = {}
        for key, value in asdict(self).items():
            if key == "failures":
                out[key] = [f.as_dict() for f in self.failures]
            elif isinstance(value, tuple):
                out[key] = list(value)
            elif isinstance(value, float):
                out[key] = _num(value)
            elif isinstance(value, dict):
                out[key] = {k: _num(v) for k, v in value.items()}
            else:
                out[key] = value
        return out


@dataclass(frozen=True)
class VerifyReport:
    """Verification of a table set: one :class:`ControllerReport` per controller.

    Attributes
    ----------
    path : str
    sha256 : str
    oracle : str
    referee : str or None
        The solver consulted where the oracle fails or disagrees (None: none).
    seed : int
    samples : int
        Requested samples per controller.
    tolerances : VerifyTolerances
    controllers : tuple of ControllerReport
    closed_loop : bool
        Whether the closed-loop check ran.
    closed_loop_note : str or None
        Why it did not (or None).
    wall_seconds : float
    passed : bool
    representation : str
        The representation the first moves were evaluated with (``laws`` or ``active-set``).
    """

    path: str
    sha256: str
    oracle: str
    referee: str | None
    seed: int
    samples: int
    tolerances: VerifyTolerances
    controllers: tuple[ControllerReport, ...]
    closed_loop: bool
    closed_loop_note: str | None
    wall_seconds: float
    passed: bool
    representation: str = "laws"

    @property
    def failures(self) -> tuple[Failure, ...]:
        return tuple(f for c in self.controllers for f in c.failures)

    def as_dict(self) -> dict[str, Any]:
        return {
            "tables": self.path,
            "sha256": self.sha256,
            "representation": self.representation,
            "oracle": self.oracle,
            "referee": self.referee,
            "seed": self.seed,
            "samples": self.samples,
            "tolerances": self.tolerances.as_dict(),
            "closed_loop": {"ran": self.closed_loop, "note": self.closed_loop_note,
                            "scenarios": list(CLOSED_LOOP_SCENARIOS), "seed": CLOSED_LOOP_SEED},  # fmt: skip
            "controllers": [c.as_dict() for c in self.controllers],
            "failures": [f.as_dict() for f in self.failures],
            "n_failures": sum(c.n_failures for c in self.controllers),
            "wall_seconds": self.wall_seconds,
            "passed": self.passed,
        }


def _num(value):
    """A JSON-safe number: non-finite floats become None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _theta_tuple(theta: np.ndarray | None) -> tuple[float, ...] | None:
    return None if theta is None else tuple(float(x) for x in theta)
