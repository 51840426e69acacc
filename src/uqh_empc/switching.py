"""Mode selection of the switching MPC (sections 2.2 and 3): which PWA model is active.

numpy-only: reused by the runtime every control tick.

Attitude: each of the filtered rates ``(phi_dot, theta_dot)`` falls in one cell of a
:class:`RateGrid`; the pair of cells is the mode ``j``. The paper's grid has the edges
``(-0.01, 0.01)`` and three cells per axis, ``"-"`` (``v < -0.01``), ``"0"``
(``-0.01 <= v <= 0.01``) and ``"+"`` (``v > 0.01``), numbered as the table of section 2.2.

Boundary rule (any grid): a value exactly on an edge belongs to the cell on the side of
zero (so ``v = +-0.01`` is in the middle cell); a value exactly on an edge at 0 belongs to
the cell above it.

Numbering rule: a grid may list its numbering explicitly, as the ``(i_phi, i_theta)``
cell-index pairs of modes ``j = 1, 2, ...`` (cells indexed from 0 at the most negative).
Without an explicit list, a 3-cell-per-axis grid uses the paper's table
(:data:`PAPER_NUMBERING`), and any other grid is numbered row-major with the
``phi_dot`` cell fastest: ``j = 1 + i_phi + n_cells * i_theta``.

Altitude: ``j = 1`` iff ``|phi| <= tilt_limit`` and ``|theta| <= tilt_limit``, else ``j = 2``.

Hysteresis (both loops, default 0 = the paper's rule): the previous mode is kept while
the value stays within ``hysteresis`` of the previous cell (the previous cell widened by
the band on each side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from uqh_empc import limits

__all__ = [
    "PAPER_EDGES",
    "PAPER_POINTS",
    "PAPER_NUMBERING",
    "RateGridError",
    "RateGrid",
    "attitude_mode",
    "altitude_mode",
]

PAPER_EDGES = (-0.01, 0.01)
"""Cell edges of the paper's rate grid (rad/s)."""

PAPER_POINTS = (-0.05, 0.0, 0.05)
"""Linearisation point (cell midpoint) of each cell of the paper's grid (rad/s, D-8)."""

PAPER_NUMBERING = ((1, 1), (2, 1), (0, 1), (1, 2), (1, 0), (2, 2), (0, 0), (2, 0), (0, 2))
"""``(i_phi, i_theta)`` of modes j = 1..9 (section 2.2 table; cell 0 = "-", 1 = "0", 2 = "+")."""


class RateGridError(ValueError):
    """An invalid :class:`RateGrid`; ``field`` names the offending field."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"RateGrid.{field_name} {message}")
        self.field = field_name
        self.problem = message

    def __reduce__(self):
        return (type(self), (self.field, self.problem))


def _finite_scalar(name: str, value) -> float:
    if isinstance(value, bool):
        raise TypeError(f"{name} must be a real number; got bool")
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real number; got {type(value).__name__}") from exc
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return value


def _band(hysteresis) -> float:
    band = _finite_scalar("hysteresis", hysteresis)
    if band < 0.0:
        raise ValueError(f"hysteresis must be >= 0; got {band!r}")
    return band


@dataclass(frozen=True)
class RateGrid:
    """The rate cells that schedule the attitude modes (same cells on both rate axes).

    Parameters
    ----------
    edges : tuple of float
        Strictly increasing inner cell edges (rad/s); ``len(edges) + 1`` cells per axis,
        the outer cells extend to infinity (D-9). May be empty (one cell).
    points : tuple of float
        Linearisation rate of each cell (rad/s), inside its cell.
    numbering : tuple of (int, int), optional
        ``(i_phi, i_theta)`` of modes ``j = 1..n_modes``; default as in the module docstring.

    Raises
    ------
    RateGridError
        If a field is invalid; the message and ``.field`` name it.
    """

    edges: tuple[float, ...] = PAPER_EDGES
    points: tuple[float, ...] = PAPER_POINTS
    numbering: tuple[tuple[int, int], ...] | None = None
    _index: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        edges = tuple(self._floats("edges", self.edges))
        points = tuple(self._floats("points", self.points))
        if not points:
            raise RateGridError("points", "must list at least one cell (the grid is empty)")
        if any(b <= a for a, b in zip(edges, edges[1:])):
            raise RateGridError("edges", f"must be strictly increasing; got {list(edges)}")
        if len(edges) + 1 > limits.MAX_RATE_CELLS:
            raise RateGridError("edges", f"gives {len(edges) + 1} rate cells per axis; at most {limits.MAX_RATE_CELLS} "
                                "(uqh_empc.limits: the C runtime's UQH_EMPC_MAX_RATE_CELLS)")  # fmt: skip
        if len(points) != len(edges) + 1:
            raise RateGridError(
                "points", f"must have len(edges) + 1 = {len(edges) + 1} entries (one per cell); got {len(points)}"
            )
        bounds = (-math.inf, *edges, math.inf)
        for k, point in enumerate(points):
            if not bounds[k] <= point <= bounds[k + 1]:
                raise RateGridError(
                    "points", f"entry {k} = {point!r} must lie in its cell [{bounds[k]!r}, {bounds[k + 1]!r}]"
                )
        n = len(points)
        if self.numbering is None:
            numbering = PAPER_NUMBERING if n == 3 else tuple((i, k) for k in range(n) for i in range(n))
        else:
            numbering = self._pairs(self.numbering, n)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "numbering", numbering)
        object.__setattr__(self, "_index", {pair: j + 1 for j, pair in enumerate(numbering)})

    @staticmethod
    def _floats(name: str, values) -> list[float]:
        try:
            items = list(values)
        except TypeError as exc:
            raise RateGridError(name, f"must be a list of numbers; got {type(values).__name__}") from exc
        out = []
        for k, value in enumerate(items):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RateGridError(name, f"entry {k} must be a number; got {type(value).__name__}")
            if not math.isfinite(value):
                raise RateGridError(name, f"entry {k} must be finite; got {value!r}")
            out.append(float(value))
        return out

    @staticmethod
    def _pairs(values, n: int) -> tuple[tuple[int, int], ...]:
        pairs = []
        for k, pair in enumerate(values):
            if (
                not isinstance(pair, (tuple, list))
                or len(pair) != 2
                or any(isinstance(i, bool) or not isinstance(i, int) for i in pair)
            ):
                raise RateGridError("numbering", f"entry {k} must be a pair of integer cell indices; got {pair!r}")
            if not all(0 <= i < n for i in pair):
                raise RateGridError("numbering", f"entry {k} = {list(pair)} has a cell index outside 0..{n - 1}")
            pairs.append((int(pair[0]), int(pair[1])))
        if len(set(pairs)) != len(pairs) or len(pairs) != n * n:
            raise RateGridError(
                "numbering", f"must list each of the {n * n} cell pairs exactly once; got {len(pairs)} entries"
            )
        return tuple(pairs)

    @property
    def n_cells(self) -> int:
        """Cells per rate axis."""
        return len(self.points)

    @property
    def n_modes(self) -> int:
        """Number of attitude modes, ``n_cells ** 2``."""
        return self.n_cells**2

    def cell_interval(self, k: int) -> tuple[float, float]:
        """Closed interval ``(lo, hi)`` of cell ``k`` (``-inf``/``inf`` for the outer cells)."""
        bounds = (-math.inf, *self.edges, math.inf)
        return bounds[k], bounds[k + 1]

    def cell_label(self, k: int) -> str:
        """``"-"``, ``"0"``, ``"+"`` for the paper's 3-cell grid, ``"c<k>"`` otherwise."""
        if self.n_cells == 3:
            return "-0+"[k]
        return f"c{k}"

    def cell_index(self, v: float, previous: int | None = None, hysteresis: float = 0.0) -> int:
        """Cell index (0-based, from the most negative) of the rate ``v``.

        Parameters
        ----------
        v : float
            Rate (rad/s), finite.
        previous : int, optional
            The previous cell; kept while ``v`` is within ``hysteresis`` of it.
        hysteresis : float
            Band width (rad/s), >= 0.
        """
        v = _finite_scalar("v", v)
        k = sum(1 for e in self.edges if v > e or (v == e and e <= 0.0))
        if previous is None or previous == k:
            return k
        if not (isinstance(previous, int) and 0 <= previous < self.n_cells):
            raise ValueError(f"previous must be a cell index in 0..{self.n_cells - 1}; got {previous!r}")
        band = _band(hysteresis)
        lo, hi = self.cell_interval(previous)
        if band > 0.0 and lo - band <= v <= hi + band:
            return previous
        return k

    def mode_of_cells(self, i_phi: int, i_theta: int) -> int:
        """Mode number ``j`` (1-based) of the cell pair."""
        try:
            return self._index[(i_phi, i_theta)]
        except KeyError:
            raise ValueError(f"(i_phi, i_theta) = ({i_phi!r}, {i_theta!r}) is not a cell pair of this grid") from None

    def cells_of_mode(self, j: int) -> tuple[int, int]:
        """``(i_phi, i_theta)`` of mode ``j`` (1-based)."""
        if isinstance(j, bool) or not isinstance(j, int) or not 1 <= j <= self.n_modes:
            raise ValueError(f"mode must be an integer in 1..{self.n_modes}; got {j!r}")
        return self.numbering[j - 1]

    def point_of_mode(self, j: int) -> tuple[float, float]:
        """Linearisation rates ``(phi_dot0, theta_dot0)`` of mode ``j``."""
        i_phi, i_theta = self.cells_of_mode(j)
        return self.points[i_phi], self.points[i_theta]


def attitude_mode(
    grid: RateGrid, phi_dot: float, theta_dot: float, previous: int | None = None, hysteresis: float = 0.0
) -> int:
    """Attitude mode ``j`` selected by the (filtered) rates.

    Parameters
    ----------
    grid : RateGrid
    phi_dot, theta_dot : float
        Roll and pitch rates (rad/s), finite.
    previous : int, optional
        The mode of the previous tick (for hysteresis).
    hysteresis : float
        Band (rad/s) around the previous mode's cells, per axis; 0 = the paper's rule.

    Returns
    -------
    int
        ``j`` in ``1..grid.n_modes``.

    Raises
    ------
    ValueError
        On a non-finite rate (naming ``phi_dot`` / ``theta_dot``), a bad ``previous`` or
        a negative ``hysteresis``.
    """
    phi_dot = _finite_scalar("phi_dot", phi_dot)
    theta_dot = _finite_scalar("theta_dot", theta_dot)
    band = _band(hysteresis)
    if previous is None:
        prev_phi = prev_theta = None
    else:
        prev_phi, prev_theta = grid.cells_of_mode(previous)
    i_phi = grid.cell_index(phi_dot, prev_phi, band)
    i_theta = grid.cell_index(theta_dot, prev_theta, band)
    return grid.mode_of_cells(i_phi, i_theta)


def altitude_mode(
    phi: float, theta: float, tilt_limit: float = 0.3, previous: int | None = None, hysteresis: float = 0.0
) -> int:
    """Altitude mode: 1 iff ``|phi| <= tilt_limit`` and ``|theta| <= tilt_limit``, else 2.

    Parameters
    ----------
    phi, theta : float
        Estimated roll and pitch (rad), finite.
    tilt_limit : float
        Region edge (rad), > 0.
    previous : {1, 2}, optional
        The mode of the previous tick (for hysteresis).
    hysteresis : float
        Band (rad): from mode 1 the limit is ``tilt_limit + hysteresis``, from mode 2
        it is ``tilt_limit - hysteresis``.

    Returns
    -------
    int
        1 or 2.
    """
    phi = _finite_scalar("phi", phi)
    theta = _finite_scalar("theta", theta)
    limit = _finite_scalar("tilt_limit", tilt_limit)
    if limit <= 0.0:
        raise ValueError(f"tilt_limit must be > 0; got {limit!r}")
    band = _band(hysteresis)
    if previous is not None and previous not in (1, 2):
        raise ValueError(f"previous must be 1 or 2; got {previous!r}")
    tilt = max(abs(phi), abs(theta))
    if previous == 1:
        return 1 if tilt <= limit + band else 2
    if previous == 2 and band > 0.0:
        return 1 if tilt < limit - band else 2
    return 1 if tilt <= limit else 2
