"""Reduced tables against the unreduced partition, and the search tree against the sequential search.

10^5 seeded samples per controller (those within the facet tolerance of a facet aside): the first move of the table
(reduced laws, region tree, list leaves) equals the partition's first move within the recorded
deduplication tolerance and never worse than 1e-9 relative to the input range. The default run
covers altitude 1 and attitude 1 of the seed configuration; every controller in a slow test.
"""

from __future__ import annotations

import numpy as np
import pytest

import mpt
import uqh_empc
from uqh_empc.build import build_controller, controllers_of
from uqh_empc.mpc import condense
from uqh_empc.runtime.tables import ControllerTable
from uqh_empc.runtime import tableformat as fmt

N_SAMPLES = 100_000
RELATIVE = 1e-9


def _agreement(loop: str, mode: int) -> None:
    config = uqh_empc.seed_config()
    qp, layout = condense(config, loop, mode)
    partition = mpt.solve_mpqp(qp)
    build = build_controller(config, loop, mode, uqh_empc.build.BuildSettings(check_samples=0))
    table = ControllerTable(loop, mode, build.arrays, fmt.BOX_TOLERANCE, f"{loop}-{mode}")
    rng = np.random.default_rng(7 + mode)
    theta = rng.uniform(qp.theta_lo, qp.theta_hi, size=(N_SAMPLES, qp.n_theta))
    # compare where the partition's answer is unambiguous: inside a region by more than the facet
    # tolerance (within it, either neighbour's law extended by <= 1e-8 is an admissible answer)
    first, deep = partition.locate_all(theta, inner_tol=partition.tolerances.facet)
    inside = deep >= 1
    z = partition.evaluate_in(first, theta)[:, : layout.n_u]
    ev = table.evaluate(theta)
    assert np.all(ev.status[inside] == 0)
    scale = build.arrays["u_max"] - build.arrays["u_min"]
    err = np.abs(ev.du0[inside] - z[inside]) / scale
    assert err.max() <= RELATIVE, f"{loop}-{mode}: table vs partition {err.max():.3g} of the input range"
    # the tree against the sequential search over the table's own regions, by law
    t = table.unit(theta[:20_000])
    seq = table.locate_regions(theta[:20_000], tol=1e-9)
    tree = table.walk(t)
    ok = seq >= 0
    laws_seq, laws_tree = table.laws_at(seq[ok], t[ok]), table.laws_at(tree[ok], t[ok])
    assert np.max(np.abs(laws_seq - laws_tree) / scale) <= RELATIVE


@pytest.mark.parametrize(("loop", "mode"), [("altitude", 1), ("attitude", 1)])
def test_table_agrees_with_the_partition(loop, mode):
    _agreement(loop, mode)


@pytest.mark.slow
@pytest.mark.parametrize(("loop", "mode"), [c for c in controllers_of(uqh_empc.seed_config()) if c != ("attitude", 1)])
def test_table_agrees_with_the_partition_every_controller(loop, mode):
    _agreement(loop, mode)
