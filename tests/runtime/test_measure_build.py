"""The measurement build of the C runtime (``-DUQH_EMPC_MEASURE``) behind the instruction bound of
``benchmarks/small_tables.py`` (decision W-1).

With ``uqh_empc_exhaustive`` cleared it returns exactly what the production build returns; set, every
evaluation is exhaustive, and (under callgrind, where valgrind is installed) no normal evaluation
ending in a leaf executes more instructions than the exhaustive one at a point of that leaf. On the
small symmetric set (tests/symmetric.toml), both representations.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmark_modules import benchmark_module

from uqh_empc.export_c import export_c
from uqh_empc.runtime import load_tables

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"
MEASURE = ("-DUQH_EMPC_MEASURE",)
SEED = 20261224


def _module(name: str):
    return benchmark_module(name)


@pytest.fixture(scope="module")
def bench():
    if shutil.which("cc") is None:
        pytest.skip("no C compiler cc")
    return _module("explicit_instructions"), _module("small_tables")


CONTROLLERS = [("attitude", 6), ("altitude", 1)]  # a fundamental domain of 2 elements; none


@pytest.mark.parametrize("representation", ["laws", "active-set"])
@pytest.mark.parametrize("loop, mode", CONTROLLERS)
def test_the_measurement_build_evaluates_as_the_production_build(bench, symmetric_set, tmp_path, representation, loop, mode):
    counts, _ = bench
    ts = load_tables(symmetric_set, representation)
    table = ts.controller(loop, mode)
    lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
    theta = np.random.default_rng(SEED).uniform(lo, hi, (400, lo.size))
    theta[::50] *= 4.0  # some outside the box
    export_c(ts, tmp_path, "double")
    production = counts.explicit_counts(tmp_path, loop, mode, theta, count=False)
    measured = counts.explicit_counts(tmp_path, loop, mode, theta, extra_flags=MEASURE, count=False)
    for key in ("du0", "status", "law"):
        assert np.array_equal(production[key], measured[key], equal_nan=True), key
    assert np.any(production["status"] != 0) and np.any(production["status"] == 0)
    exhaustive = counts.explicit_counts(tmp_path, loop, mode, theta, extra_flags=MEASURE, count=False, exhaustive=True)
    assert np.array_equal(exhaustive["status"] < 0, production["status"] < 0)  # the same checks refuse the same points


@pytest.mark.parametrize("representation", ["laws", "active-set"])
def test_no_evaluation_exceeds_its_leafs_exhaustive_count(bench, symmetric_set, tmp_path, representation):
    if shutil.which("valgrind") is None:
        pytest.skip("valgrind (callgrind) is not installed")
    counts, small = bench
    ts = load_tables(symmetric_set, representation)
    export_c(ts, tmp_path, "double")
    for loop, mode in CONTROLLERS:
        table = ts.controller(loop, mode)
        lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
        theta = np.random.default_rng(SEED + mode).uniform(lo, hi, (300, lo.size))
        sampled = counts.explicit_counts(tmp_path, loop, mode, theta, extra_flags=MEASURE)["instructions"]
        points = small.leaf_points(table, np.random.default_rng(SEED), samples=20_000)
        leaves = sorted(points)
        at = np.array([points[k] for k in leaves])
        worst = counts.explicit_counts(tmp_path, loop, mode, table.arrays["center"] + at / table.arrays["inv_scale"],
                                       extra_flags=MEASURE, exhaustive=True)["instructions"]  # fmt: skip
        bound = dict(zip(leaves, worst.tolist()))
        reached = table.walk_leaves(table.stored_unit(table.unit(theta))[1])
        assert all(int(k) in bound for k in reached), (loop, mode)  # every sampled leaf has its point
        assert all(ins <= bound[int(k)] for ins, k in zip(sampled, reached)), (loop, mode)
        assert max(sampled) < max(worst)
