"""Stored laws come from the primal KKT system and are exact to rounding on nearly singular Hessians.

The oracle is the exact rational solution of the KKT system of each stored active set (the float
data converted to fractions without rounding), so the test sees the law's own error, not an online
solver's.
"""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import mpt
from mpt import dual as dual_module
from mpt.dual import build_dual, primal_laws


def _exact_solve(K: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Gauss-Jordan elimination in rational arithmetic (K square and nonsingular)."""
    n = K.shape[0]
    a = [[Fraction(float(v)) for v in row] + [Fraction(float(v)) for v in r] for row, r in zip(K, rhs)]
    for c in range(n):
        p = next(i for i in range(c, n) if a[i][c] != 0)
        a[c], a[p] = a[p], a[c]
        piv = a[c][c]
        a[c] = [v / piv for v in a[c]]
        for i in range(n):
            if i != c and a[i][c] != 0:
                f = a[i][c]
                a[i] = [v - f * w for v, w in zip(a[i], a[c])]
    return np.array([[float(v) for v in row[n:]] for row in a])


def _exact_laws(dual, active):
    nz, k = dual.n_z, len(active)
    GA = dual.G[list(active)]
    K = np.zeros((nz + k, nz + k))
    K[:nz, :nz], K[:nz, nz:], K[nz:, :nz] = dual.H, GA.T, GA
    sol = _exact_solve(K, np.vstack([-dual.C, dual.E[list(active)]]))
    return sol[:nz], sol[nz:]


def _law_errors(partition, dual):
    """Largest error of the stored optimiser and multiplier laws, relative to the law's size."""
    worst = 0.0
    for r in range(len(partition)):
        active = partition.active_set(r)
        Z, Lam = _exact_laws(dual, active)
        lo, hi = partition.active_offsets[r], partition.active_offsets[r + 1]
        for stored, exact in ((partition.laws_unit[r], Z), (partition.lambdas_unit[lo:hi], Lam)):
            if exact.size:
                worst = max(worst, float(np.max(np.abs(stored - exact)) / max(1.0, np.max(np.abs(exact)))))
    return worst


@pytest.fixture(scope="module")
def nearly_singular(make_random_mpqp):
    return make_random_mpqp(np.random.default_rng(7), 3, 8, 2, min_eig=1e-7)


def test_stored_laws_are_exact_on_a_nearly_singular_hessian(nearly_singular, monkeypatch):
    problem = nearly_singular
    partition = mpt.solve_mpqp(problem)
    assert partition.status == mpt.SolveStatus.SOLVED and len(partition) > 5
    dual = build_dual(problem, partition.normalization, problem.tolerances)
    # min eigenvalue 1e-7: the refined laws are the exact ones rounded (measured 8.2e-15; plain double
    # LU: 1.0e-11; the kernel's dual-form laws: 6.8e-9)
    assert _law_errors(partition, dual) <= 1e-13
    # the dual-form recovery alone (the kernel's laws) loses digits here: the test can fail
    monkeypatch.setattr(dual_module, "PRIMAL_LAWS", False)
    kernel = mpt.solve_mpqp(problem)
    assert len(kernel) == len(partition)
    assert _law_errors(kernel, dual) > 1e-9
    # and plain LU (no refinement) is not enough either
    plain = max(
        float(np.max(np.abs(primal_laws(dual, partition.active_set(r), steps=0)[0] - _exact_laws(dual, partition.active_set(r))[0])))
        / max(1.0, float(np.max(np.abs(partition.laws_unit[r]))))
        for r in range(len(partition))
    )
    assert plain > 1e-13


def test_primal_laws_match_the_kernel_on_a_well_conditioned_problem(make_random_mpqp, monkeypatch):
    problem = make_random_mpqp(np.random.default_rng(3), 4, 12, 3)
    refined = mpt.solve_mpqp(problem)
    monkeypatch.setattr(dual_module, "PRIMAL_LAWS", False)
    kernel = mpt.solve_mpqp(problem)
    assert len(refined) == len(kernel) > 5
    assert np.array_equal(refined.A_unit, kernel.A_unit)  # the half-spaces are the kernel's
    scale = max(1.0, float(np.max(np.abs(kernel.laws_unit))))
    assert np.max(np.abs(refined.laws_unit - kernel.laws_unit)) <= 1e-12 * scale
    assert np.max(np.abs(refined.lambdas_unit - kernel.lambdas_unit)) <= 1e-11 * scale


def test_primal_laws_returns_none_on_a_singular_kkt_matrix(make_random_mpqp):
    problem = make_random_mpqp(np.random.default_rng(5), 2, 4, 1)
    dual = build_dual(problem, mpt.Normalization.from_box(problem.theta_lo, problem.theta_hi), problem.tolerances)
    # the same row twice: G_A has rank 1, the KKT matrix is singular
    object.__setattr__(dual, "G", np.vstack([dual.G[:1], dual.G[:1], dual.G[2:]]))
    assert primal_laws(dual, (0, 1)) is None


def test_primal_laws_reproduce_the_stored_laws(nearly_singular):
    partition = mpt.solve_mpqp(nearly_singular)
    dual = build_dual(nearly_singular, partition.normalization, nearly_singular.tolerances)
    for r in range(len(partition)):
        Z, Lam = primal_laws(dual, partition.active_set(r))
        lo, hi = partition.active_offsets[r], partition.active_offsets[r + 1]
        assert np.array_equal(Z, partition.laws_unit[r]) and np.array_equal(Lam, partition.lambdas_unit[lo:hi])


def test_refinement_steps_mirror_the_kernel_constant():
    header = (Path(dual_module.__file__).parent / "_native" / "mpt_kernels.h").read_text()
    match = re.search(r"#define MPT_PRIMAL_REFINE_STEPS (\d+)", header)
    assert match and int(match.group(1)) == dual_module.REFINEMENT_STEPS


@pytest.mark.parametrize("steps", [-1, 9, 1.5, True])
def test_primal_laws_rejects_bad_steps(nearly_singular, steps):
    dual = build_dual(nearly_singular, mpt.Normalization.from_box(nearly_singular.theta_lo, nearly_singular.theta_hi), nearly_singular.tolerances)
    with pytest.raises(ValueError, match="steps"):
        primal_laws(dual, (0,), steps=steps)
