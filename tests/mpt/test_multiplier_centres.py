"""Multipliers at the Chebyshev centres are solved there, so the KKT residual at a centre stays at rounding level.

In a thin region the multiplier law can be steep (CDC problem 50: coefficients ~1e7 in the unit box
for multipliers ~1 across a region of radius ~1e-7). The law's exactly rounded coefficients then
lose ``eps |L| |theta|`` when evaluated at the centre, and the stationarity residual multiplies that
by ``|G|``. The solver solves the multipliers at the centre as one more right-hand side of the
refined KKT solve, and :meth:`CriticalRegion.multipliers` evaluates the law about the centre.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
from mpt.check import kkt_residual, kkt_residuals


@pytest.fixture(scope="module")
def steep(cdc_problems):
    problem = cdc_problems[50]
    partition = mpt.solve_mpqp(problem, mpt.SolverSettings(max_regions=12_000))
    assert len(partition) >= 12_000
    return problem, partition


def test_kkt_at_centres_is_at_rounding_level_where_the_multiplier_law_is_steep(steep):
    problem, partition = steep
    residuals, worst = kkt_residuals(problem, partition)
    # measured 2.4e-12 (region 11,320, radius 2.6e-8; the plain form below: 1.9e-9 there)
    assert residuals.max() <= 1e-10, (worst, residuals.max())
    # the law evaluated at the centre in the plain form L theta + l: the test can fail
    plain = 0.0
    for r in np.argsort(residuals)[::-1][:2000]:
        reg = partition.region(int(r))
        theta = reg.centre
        plain = max(plain, kkt_residual(problem, theta, reg.evaluate(theta), reg.active_set, reg.L @ theta + reg.l))
    assert plain > 1e-9


def test_centred_multipliers_are_the_same_affine_law(steep):
    problem, partition = steep
    rng = np.random.default_rng(0)
    for r in rng.choice(len(partition), size=50, replace=False):
        reg = partition.region(int(r))
        lo, hi = partition.active_offsets[r], partition.active_offsets[r + 1]
        lam = partition.lambdas_unit[lo:hi]
        theta = reg.centre + 1e-3 * rng.standard_normal(problem.n_theta)
        unit = partition.normalization.to_unit(theta)
        scale = 1.0 + np.abs(lam[:, :-1]).sum(axis=1) + np.abs(lam[:, -1])
        np.testing.assert_array_less(np.abs(reg.multipliers(theta) - (lam[:, :-1] @ unit + lam[:, -1])), 1e-13 * scale)


def test_partition_defaults_lambda_centres_to_the_laws_at_the_centres(steep):
    import dataclasses

    _, partition = steep
    rebuilt = dataclasses.replace(partition, lambda_centres=None)
    owner = np.repeat(np.arange(len(partition)), np.diff(partition.active_offsets))
    lam = partition.lambdas_unit
    expected = np.einsum("ij,ij->i", lam[:, :-1], partition.centres_unit[owner]) + lam[:, -1]
    assert np.array_equal(rebuilt.lambda_centres, expected)
    with pytest.raises(ValueError, match="lambda_centres"):
        dataclasses.replace(partition, lambda_centres=np.zeros(3))


def test_vectorised_kkt_residuals_match_the_per_region_residual(steep):
    problem, partition = steep
    residuals, _ = kkt_residuals(problem, partition, chunk=1000)  # several chunks
    rng = np.random.default_rng(1)
    for r in [*rng.choice(len(partition), size=300, replace=False), int(np.argmax(residuals))]:
        reg = partition.region(int(r))
        theta = reg.centre
        single = kkt_residual(problem, theta, reg.evaluate(theta), reg.active_set, reg.multipliers(theta))
        assert abs(single - residuals[r]) <= 1e-11, (r, single, residuals[r])


def test_kkt_residuals_see_a_wrong_multiplier(steep):
    import dataclasses

    problem, partition = steep
    wrong = partition.lambda_centres.copy()
    r = len(partition) // 2
    k = int(partition.active_offsets[r])
    assert partition.active_offsets[r + 1] > k  # region r has an active row
    wrong[k] += 1e-3
    residuals, worst = kkt_residuals(problem, dataclasses.replace(partition, lambda_centres=wrong))
    assert worst == r and residuals[r] > 1e-6
