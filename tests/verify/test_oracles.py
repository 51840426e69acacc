"""The iterative oracles of mpt.oracle give KKT-verified optimisers or no verdict, never a wrong one.

Raw Clarabel answers on the seed attitude QPs are up to 5e-3 from the optimiser even when it
reports "Solved"; the oracle refines every answer on its active set and accepts it only if the KKT
conditions hold. DAQP (exact active set) is the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from mpt.oracle import QPOracle
from uqh_empc.config import seed_config
from uqh_empc.mpc import condense


@pytest.mark.parametrize("loop, mode", [("attitude", 2), ("altitude", 1)])
@pytest.mark.parametrize("method", ["clarabel", "osqp"])
def test_iterative_oracles_agree_with_daqp_or_abstain(loop, mode, method):
    problem, _ = condense(seed_config(), loop, mode)
    rng = np.random.default_rng(0)
    theta = problem.theta_lo + (problem.theta_hi - problem.theta_lo) * rng.random((200, problem.n_theta))
    exact, oracle = QPOracle(problem, "daqp"), QPOracle(problem, method)
    answered = 0
    for t in theta:
        ref, sol = exact.solve(t), oracle.solve(t)
        assert ref.solved
        if not sol.solved:
            assert np.all(np.isnan(sol.z))
            continue
        answered += 1
        # measured 5.1e-13 (attitude-2) and 3.2e-12 (altitude-1), the raw Clarabel answers 5e-3
        assert np.max(np.abs(sol.z - ref.z)) <= 1e-9 * (1.0 + np.max(np.abs(ref.z)))
    assert answered >= 190  # measured 198-200 of 200
