"""The four-lane sums in AVX registers (``-DUQH_EMPC_SUM_LANES=4 -mavx``) for every kind of
n_theta: the seed set has only n = 12 (whole steps of four) and n = 5 (the scalar lanes), so a
small built controller is resized to n = 8 .. 17 (columns dropped, or columns of random
coefficients added, a third of them zero so that products of -0 meet the lanes' tails; every
other law made to give -0 at the centre). The
data need not be a partition of the box: the AVX build must give exactly what the scalar-lane
build and the four-lane reference give, bit for bit, whatever the walk meets (pass 2 included).
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from crt_support import AVX_LANES_FLAGS, SEED, CLib, _declare, avx_runs, compile_library, reference_ordered, sample_box
from uqh_empc.runtime import ControllerTable, TableSet

WIDTHS = (8, 9, 10, 11, 13, 15, 16, 17)
"""n_theta of the resized controllers: whole steps of four, tails of 1 .. 3, and beyond the
written-out 16 (the runtime compiled with UQH_EMPC_MAX_THETA 20)."""
FLOAT_WIDTHS = (10, 13)
"""Also checked in float storage (the tails' two-float loads)."""
N_POINTS = 4000


class _AnyWidth(ControllerTable):
    """A controller table whose n_theta is not its loop's (the loops fix it: 12 and 5); the arrays
    are consistent among themselves by construction (``_resized``), so the loop's shape checks are
    left out."""

    def _check(self, a: dict[str, np.ndarray]) -> None:
        pass


def _resized(table: ControllerTable, n: int) -> ControllerTable:
    """``table`` with ``n`` parameters: its first n columns, or new columns of random coefficients
    (about a third exactly zero) after its own; the box of a new parameter is [-1, 1]."""
    a = dict(table.arrays)
    m = table.n_theta
    rng = np.random.default_rng([SEED, 41, n])

    def columns(rows: np.ndarray) -> np.ndarray:
        if n <= m:
            return np.hstack([rows[:, :n], rows[:, -1:]])
        extra = 0.2 * rng.standard_normal((rows.shape[0], n - m)) * (rng.uniform(size=(rows.shape[0], n - m)) > 1 / 3)
        return np.hstack([rows[:, :m], extra, rows[:, -1:]])

    for name in ("hyperplanes", "tree_hp", "laws"):
        a[name] = np.ascontiguousarray(columns(a[name]))
    # every other law: coefficients <= 0 and the constant -0, so at the centre (t = +0) every
    # product and every lane is -0 and du0 is -0, which a lane given an added +0 would turn to +0
    a["laws"][::2, :-1] = -np.abs(a["laws"][::2, :-1])
    a["laws"][::2, -1] = -0.0
    for name, value in (("center", 0.0), ("inv_scale", 1.0), ("theta_lo", -1.0), ("theta_hi", 1.0)):
        a[name] = np.concatenate([a[name][:n], np.full(max(0, n - m), value)])
    return _AnyWidth(table.loop, table.mode, a, table.box_tolerance, f"{table.file} (n = {n})", table.list_tolerance)


@pytest.fixture(scope="module")
def resized(table_set, cc, tmp_path_factory):
    """n -> (resized table, {build: CLib}) for the scalar-lane and AVX-lane builds."""
    from uqh_empc.export_c import export_c

    root = tmp_path_factory.mktemp("avx-lanes")
    if not avx_runs(cc):
        pytest.skip("the compiler cannot target AVX or this processor has none")
    base = min((table_set.controller(*k) for k in table_set.controllers if k[0] == "attitude"),
               key=lambda t: t.arrays["region_offsets"].size)  # fmt: skip
    out = {}
    for n in WIDTHS:
        table = _resized(base, n)
        one = TableSet(table_set.path, table_set.manifest, {(table.loop, table.mode): table})
        libs = {}
        for precision in ("double", "float") if n in FLOAT_WIDTHS else ("double",):
            export = root / f"export-{n}-{precision}"
            export_c(one, export, precision)
            storage = ["-DUQH_EMPC_STORAGE_FLOAT"] if precision == "float" else []
            for build, flags in (("scalar", ["-DUQH_EMPC_SUM_LANES=4"]), ("avx", [*AVX_LANES_FLAGS])):
                defines = [*flags, "-DUQH_EMPC_MAX_THETA=20", *storage]
                path = compile_library(cc, export, root / f"lib-{n}-{precision}-{build}.so", defines)
                lib = ctypes.CDLL(str(path))
                _declare(lib)
                libs[(precision, build)] = CLib(f"{n}-{precision}-{build}", lib, path)
        out[n] = (table, libs)
    return out


def _parameters(table: ControllerTable, n: int) -> np.ndarray:
    rng = np.random.default_rng([SEED, 42, n])
    theta = sample_box(table, rng, N_POINTS)
    zero = rng.uniform(size=theta.shape) < 0.3
    theta[: N_POINTS // 4] = np.where(zero[: N_POINTS // 4], table.arrays["center"], theta[: N_POINTS // 4])
    theta[-4] = table.arrays["center"]
    theta[-3:, 0] = (np.nan, np.inf, 5.0)  # non-finite, outside the box
    return theta


@pytest.mark.parametrize("n", WIDTHS)
def test_avx_lanes_for_every_width(resized, n):
    """For each n: the AVX build equals the scalar-lane build bit for bit (status, region, laws,
    du0 with the sign of its zeros) in double and float storage, and the four-lane reference."""
    table, libs = resized[n]
    theta = _parameters(table, n)
    for precision in ("double", "float"):
        if (precision, "avx") not in libs:
            continue
        results = [lib.evaluate(lib.controller(table.loop, table.mode), theta, table.n_u)
                   for lib in (libs[(precision, "scalar")], libs[(precision, "avx")])]  # fmt: skip
        (r_s, d_s, l_s, g_s), (r_a, d_a, l_a, g_a) = results
        name = f"n = {n}, {precision} storage"
        for want, got in ((r_s, r_a), (g_s, g_a), (l_s, l_a)):
            np.testing.assert_array_equal(got, want, err_msg=name)
        np.testing.assert_array_equal(d_a.view(np.uint64), d_s.view(np.uint64), err_msg=name)
        assert np.count_nonzero(r_a >= 0) >= N_POINTS - 3, name
        assert np.any(np.signbit(d_s[-4]) & (d_s[-4] == 0.0)), f"{name}: no -0 at the centre to keep"
    avx = libs[("double", "avx")]
    r_a, d_a, _, g_a = avx.evaluate(avx.controller(table.loop, table.mode), theta[:-3], table.n_u)
    r_ref, d_ref, _, g_ref, _ = reference_ordered(table, theta[:-3], lanes=4)
    np.testing.assert_array_equal(r_a, r_ref)
    np.testing.assert_array_equal(g_a, g_ref)
    np.testing.assert_array_equal(d_a, d_ref)
