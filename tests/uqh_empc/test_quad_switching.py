"""Mode selection (sections 2.2, 3): cells, boundaries, numbering, hysteresis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uqh_empc.switching import PAPER_NUMBERING, RateGrid, RateGridError, altitude_mode, attitude_mode

# section 2.2 table: j -> (phi_dot cell, theta_dot cell, linearisation point)
TABLE = {
    1: ("0", "0", (0.0, 0.0)),
    2: ("+", "0", (0.05, 0.0)),
    3: ("-", "0", (-0.05, 0.0)),
    4: ("0", "+", (0.0, 0.05)),
    5: ("0", "-", (0.0, -0.05)),
    6: ("+", "+", (0.05, 0.05)),
    7: ("-", "-", (-0.05, -0.05)),
    8: ("+", "-", (0.05, -0.05)),
    9: ("-", "+", (-0.05, 0.05)),
}
# representative rates of each cell, including both boundaries of the middle cell
CELL_VALUES = {"-": [-1.5, -0.05, -0.0100001], "0": [-0.01, -0.005, 0.0, 0.01], "+": [0.0100001, 0.05, 2.0]}


@pytest.fixture(scope="module")
def grid(seed):
    return seed.attitude.grid


def test_numbering_equals_section_2_2_table(grid):
    assert grid.n_modes == 9
    for j, (c_phi, c_theta, point) in TABLE.items():
        i_phi, i_theta = grid.cells_of_mode(j)
        assert (grid.cell_label(i_phi), grid.cell_label(i_theta)) == (c_phi, c_theta)
        assert grid.point_of_mode(j) == point
        assert grid.mode_of_cells(i_phi, i_theta) == j


@pytest.mark.parametrize("j", list(TABLE))
def test_every_cell_and_boundary(grid, j):
    c_phi, c_theta, _ = TABLE[j]
    for phi_dot in CELL_VALUES[c_phi]:
        for theta_dot in CELL_VALUES[c_theta]:
            assert attitude_mode(grid, phi_dot, theta_dot) == j, (phi_dot, theta_dot)


def test_boundaries_belong_to_the_middle_cell(grid):
    assert grid.cell_index(0.01) == grid.cell_index(-0.01) == 1
    assert grid.cell_index(math.nextafter(0.01, 1.0)) == 2
    assert grid.cell_index(math.nextafter(-0.01, -1.0)) == 0
    assert attitude_mode(grid, 0.01, -0.01) == 1


def test_attitude_hysteresis(grid):
    band = 0.002
    # leaving the middle cell: kept while within the band, left beyond it
    assert attitude_mode(grid, 0.011, 0.0, previous=1, hysteresis=band) == 1
    assert attitude_mode(grid, 0.012, 0.0, previous=1, hysteresis=band) == 1
    assert attitude_mode(grid, 0.0121, 0.0, previous=1, hysteresis=band) == 2
    # coming back from "+": kept until below 0.01 - band
    assert attitude_mode(grid, 0.009, 0.0, previous=2, hysteresis=band) == 2
    assert attitude_mode(grid, 0.0079, 0.0, previous=2, hysteresis=band) == 1
    # per axis: theta_dot leaves its cell while phi_dot keeps its cell
    assert attitude_mode(grid, 0.011, -0.05, previous=1, hysteresis=band) == 5
    # no band: the paper's rule
    assert attitude_mode(grid, 0.011, 0.0, previous=1) == 2


def test_attitude_rejects_non_finite(grid):
    with pytest.raises(ValueError, match="phi_dot"):
        attitude_mode(grid, float("nan"), 0.0)
    with pytest.raises(ValueError, match="theta_dot"):
        attitude_mode(grid, 0.0, float("inf"))
    with pytest.raises(ValueError, match="hysteresis"):
        attitude_mode(grid, 0.0, 0.0, hysteresis=-1.0)
    with pytest.raises(ValueError, match="mode"):
        attitude_mode(grid, 0.0, 0.0, previous=10)


def test_altitude_mode_and_boundaries():
    assert altitude_mode(0.0, 0.0) == 1
    assert altitude_mode(0.3, -0.3) == 1  # boundaries included in mode 1
    assert altitude_mode(math.nextafter(0.3, 1.0), 0.0) == 2
    assert altitude_mode(0.0, -0.31) == 2
    assert altitude_mode(0.5, 0.5) == 2


def test_altitude_hysteresis():
    assert altitude_mode(0.305, 0.0, previous=1, hysteresis=0.01) == 1
    assert altitude_mode(0.311, 0.0, previous=1, hysteresis=0.01) == 2
    assert altitude_mode(0.295, 0.0, previous=2, hysteresis=0.01) == 2
    assert altitude_mode(0.289, 0.0, previous=2, hysteresis=0.01) == 1
    assert altitude_mode(0.305, 0.0, previous=1) == 2


def test_altitude_rejects_non_finite():
    with pytest.raises(ValueError, match="phi"):
        altitude_mode(float("nan"), 0.0)
    with pytest.raises(ValueError, match="theta"):
        altitude_mode(0.0, float("-inf"))


def test_switching_random_rates_match_cell_definition(grid, rng):
    rates = rng.uniform(-0.03, 0.03, size=(2000, 2))
    for phi_dot, theta_dot in rates:
        cell = lambda v: "-" if v < -0.01 else ("+" if v > 0.01 else "0")  # noqa: E731
        j = attitude_mode(grid, phi_dot, theta_dot)
        assert TABLE[j][:2] == (cell(phi_dot), cell(theta_dot))


def test_other_grid_row_major_numbering():
    grid = RateGrid(edges=(-0.1, 0.0, 0.1), points=(-0.2, -0.05, 0.05, 0.2))
    assert grid.n_modes == 16
    assert grid.cells_of_mode(1) == (0, 0) and grid.cells_of_mode(2) == (1, 0) and grid.cells_of_mode(5) == (0, 1)
    # boundary rule: on the side of zero; an edge at 0 goes up
    assert grid.cell_index(-0.1) == 1 and grid.cell_index(0.1) == 2 and grid.cell_index(0.0) == 2
    assert attitude_mode(grid, 0.15, -0.15) == 1 + 3 + 4 * 0


def test_explicit_numbering_and_validation():
    grid = RateGrid(edges=(0.0,), points=(-0.1, 0.1), numbering=((1, 1), (0, 0), (1, 0), (0, 1)))
    assert grid.mode_of_cells(1, 1) == 1 and grid.mode_of_cells(0, 1) == 4
    assert RateGrid().numbering == PAPER_NUMBERING
    with pytest.raises(RateGridError, match="points") as info:
        RateGrid(edges=(), points=())
    assert info.value.field == "points"
    with pytest.raises(RateGridError, match="edges"):
        RateGrid(edges=(0.1, -0.1), points=(0.0, 0.0, 0.0))
    with pytest.raises(RateGridError, match="numbering"):
        RateGrid(edges=(0.0,), points=(-0.1, 0.1), numbering=((0, 0), (0, 0), (1, 0), (0, 1)))
    with pytest.raises(RateGridError, match="points"):
        RateGrid(edges=(0.0,), points=(0.1, 0.2))  # point outside its cell


def test_single_cell_grid():
    grid = RateGrid(edges=(), points=(0.0,))
    assert grid.n_modes == 1
    assert attitude_mode(grid, 1.0, -1.0) == 1
    assert np.isinf(grid.cell_interval(0)).all()
