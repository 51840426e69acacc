"""The library of ``uqh-empc verify`` (:mod:`uqh_empc.verify`) on in-memory tables: coverage, centres, arguments."""

from __future__ import annotations

import numpy as np
import pytest

from uqh_empc.runtime import load_tables
from uqh_empc.runtime.tables import ControllerTable
from uqh_empc.verify import (
    TOLERANCES,
    VerifyTolerances,
    check_coverage,
    chebyshev_centres,
    verify_controller,
    verify_tables,
)
from verify_support import empty_region, neighbours, shift_facet

GAP = 1e-4
"""Width (normalised) of the gap opened in the coverage tests: far above the coverage resolution."""


def _altered(table: ControllerTable, arrays: dict) -> ControllerTable:
    """The table with other arrays (the same fundamental domain)."""
    return ControllerTable(table.loop, table.mode, arrays, table.box_tolerance, "altered", table.list_tolerance,
                           table.domain)  # fmt: skip


@pytest.fixture(scope="module")
def tables(small_set):
    return load_tables(small_set)


@pytest.mark.parametrize(("loop", "mode"), [("attitude", 1), ("altitude", 1)])
def test_the_built_regions_cover_the_box(tables, loop, mode):
    cover = check_coverage(tables.controller(loop, mode))
    assert cover.n_failures == 0 and cover.failures == ()
    assert cover.facets > 0 and cover.pieces >= cover.centres.shape[0] > 0
    assert np.allclose(np.linalg.norm(cover.normals, axis=1), 1.0)


@pytest.mark.parametrize(("loop", "mode"), [("attitude", 1), ("altitude", 2)])
def test_a_removed_region_is_a_hole_next_to_its_neighbours(tables, loop, mode):
    table = tables.controller(loop, mode)
    _, radii = chebyshev_centres(table)
    region = int(np.argmax(radii))
    holed = _altered(table, empty_region(table.arrays, region))
    cover = check_coverage(holed, controller=f"{loop}-{mode}")
    assert cover.n_failures > 0
    assert {f.region for f in cover.failures} <= neighbours(table.arrays, region)
    assert all(f.check == "facet" and f.controller == f"{loop}-{mode}" for f in cover.failures)


def test_a_thin_gap_that_sampling_misses_is_found(tables):
    """One facet of a region moved inwards by 1e-4: a slab no uniform sample is likely to hit."""
    table = tables.controller("altitude", 1)
    a = table.arrays
    centres, radii = chebyshev_centres(table)
    region = int(np.argmax(radii))
    lo, hi = a["region_offsets"][region], a["region_offsets"][region + 1]
    box = [q for q in range(hi - lo) if np.count_nonzero(a["hyperplanes"][abs(a["region_rows"][lo + q]) - 1, :-1]) == 1]
    q = next(q for q in range(hi - lo) if q not in box)
    ref = int(a["region_rows"][lo + q])
    across = {int(r) for r in np.flatnonzero([(-ref) in a["region_rows"][a["region_offsets"][s] : a["region_offsets"][s + 1]]
                                             for s in range(a["region_offsets"].shape[0] - 1)])}  # fmt: skip
    gapped = _altered(table, shift_facet(a, region, q, GAP))
    cover = check_coverage(gapped)
    assert cover.n_failures > 0
    assert {f.region for f in cover.failures} & across, (cover.failures, across)
    # uniform sampling alone does not see it (the slab is 1e-4 of the box's width)
    rng = np.random.default_rng(3)
    theta = rng.uniform(a["theta_lo"], a["theta_hi"], size=(2000, table.n_theta))
    assert np.all(gapped.locate_regions(theta, tol=TOLERANCES.facet) >= 0)


def test_chebyshev_centres_are_inside_their_regions(tables):
    table = tables.controller("attitude", 1)
    centres, radii = chebyshev_centres(table)
    assert np.all(radii > TOLERANCES.min_radius)
    for r in range(0, radii.size, 7):
        assert table.violation(r, centres[r]) <= -radii[r] + 1e-9


def test_verify_controller_reports_a_wrong_law(tables):
    table = tables.controller("altitude", 2)
    arrays = {k: v.copy() for k, v in table.arrays.items()}
    arrays["laws"][:, -1] += 1e-3  # every law of the one output off by 1e-3

    class OneTable:  # the TableSet interface verify_controller uses, around the altered table
        config = tables.config
        path, sha256 = tables.path, tables.sha256
        altered = _altered(table, arrays)

        def controller(self, loop, mode):
            return self.altered

        def evaluate_batch(self, loop, mode, theta):
            return self.altered.evaluate(theta)

    report = verify_controller(OneTable(), "altitude", 2, oracle="daqp", samples=300, referee="none")
    assert not report.passed and report.max_error > TOLERANCES.error
    assert report.failures and {f.check for f in report.failures} >= {"equivalence"}
    assert report.worst_region is not None and report.worst_theta is not None


def test_arguments_are_checked(tables):
    with pytest.raises(ValueError, match="samples"):
        verify_tables(tables, samples=0)
    with pytest.raises(ValueError, match="oracle"):
        verify_tables(tables, samples=10, oracle="cplex")
    with pytest.raises(ValueError, match="seed"):
        verify_tables(tables, samples=10, seed=-1)
    with pytest.raises(ValueError, match="referee"):
        verify_tables(tables, samples=10, referee="cplex")
    with pytest.raises(KeyError, match="attitude-5"):
        verify_tables(tables, samples=10, controllers=[("attitude", 5)])
    with pytest.raises(ValueError, match="VerifyTolerances.error"):
        VerifyTolerances(error=-1.0)


def test_the_same_seed_gives_the_same_report(tables):
    a = verify_tables(tables, samples=50, oracle="daqp", controllers=[("altitude", 1)], closed_loop=False)
    b = verify_tables(tables, samples=50, oracle="daqp", controllers=[("altitude", 1)], closed_loop=False)
    c = verify_tables(tables, samples=50, oracle="daqp", controllers=[("altitude", 1)], closed_loop=False, seed=1)
    assert a.controllers[0].worst_theta == b.controllers[0].worst_theta
    assert a.controllers[0].worst_theta != c.controllers[0].worst_theta


def test_closed_loop_parameters_are_the_controller_s():
    """Collected from a run (here on the online law source, which has the table set's interface)."""
    import uqh_empc
    from uqh_empc.online_source import OnlineLawSource
    from uqh_empc.sim.scenarios import Scenario, simulate
    from uqh_empc.verify import closed_loop_parameters

    short = Scenario("short", "both loops, a roll", 2.0, True, phi0=0.3, z0=0.9)
    found = closed_loop_parameters(OnlineLawSource(uqh_empc.seed_config()), scenarios=(short,))
    log = simulate(short, "explicit", seed=0, tables=OnlineLawSource(uqh_empc.seed_config())).log  # the same run
    expected = {("attitude", int(j)) for j in np.unique(log.mode_att)} | {("altitude", int(j)) for j in np.unique(log.mode_alt)}
    assert set(found) == expected and ("altitude", 1) in found
    for (loop, j), theta in found.items():
        modes, logged = (log.mode_att, log.theta_att) if loop == "attitude" else (log.mode_alt, log.theta_alt)
        np.testing.assert_array_equal(theta, logged[modes == j])
    assert sum(v.shape[0] for (loop, _), v in found.items() if loop == "attitude") == log.t.shape[0]
