"""The C runtime (compiled with the strict flags, loaded with ctypes) against the numpy evaluator.

Double compute and storage: bit for bit equal to the contract's operation order (a scalar
Python loop and its elementwise-numpy vectorisation) in the region, the law index and du0 on
every parameter. The numpy evaluator (``ControllerTable``) sums with ``einsum`` and ``@``, in
another order, so against it: the same region and law index except within rounding of a
decision (none seen), du0 within 1e-14 of the law scale (most bit for bit). Float compute
and/or storage: du0 within 1e-5 of the law scale, the law the same except within 1e-5 of a
decision. The four-lane build (``UQH_EMPC_SUM_LANES=4``): bit for bit equal to the references
summing in that order, and within rounding of the left-to-right results.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from crt_support import FIELD, SEED, law_scale, radix, reference_ordered, reference_scalar, sample_box
from uqh_empc.runtime import ControllerTable, Status

N_RANDOM = 100_000
"""Random parameters per controller (the issue: >= 1e5), shared by the double and float tests."""
N_SCALAR = 300
"""Parameters per controller checked against the pure-Python scalar loop."""
N_LANES = 20_000
"""Of the random parameters, those the four-lane build is checked on against its vectorised reference."""
DOUBLE_RTOL = 1e-14
"""|du0 - numpy| / law scale in double (einsum's order: a few ulps)."""
ROUNDING = 1e-12
"""A decision margin (normalised units) within which the numpy evaluator's order may decide otherwise."""
FLOAT_RTOL = 1e-5
FLOAT_MARGIN = 1e-5
"""A law may differ in float within this decision margin (normalised units)."""
SHRINK = 0.02
"""Negative list tolerance of the pass-2 test: regions shrunk by this much leave gaps at every facet."""


def _controllers(table_set):
    """The stored controllers (a mapped one's C descriptor evaluates its representative's tables:
    tests/runtime/test_symmetric_tables.py)."""
    tables = [table_set.controller(loop, mode) for loop, mode in table_set.controllers]
    return [t for t in tables if not hasattr(t, "representative")]


def _rng(table, salt: int = 0) -> np.random.Generator:
    return np.random.default_rng([SEED, salt, 0 if table.loop == "attitude" else 1, table.mode])


def _faces(table, rng: np.random.Generator, count: int) -> np.ndarray:
    """Parameters with some components on, just inside and just outside the box faces."""
    a = table.arrays
    lo, hi = a["theta_lo"], a["theta_hi"]
    theta = sample_box(table, rng, count)
    half = (hi - lo) / 2
    tol = table.box_tolerance
    offsets = np.array([0.0, 0.25 * tol, 0.5 * tol, 2 * tol, 1e-6, 1e-3, -1e-12, -1e-6])
    for p in range(count):
        k = rng.integers(1, 3)
        for i in rng.choice(lo.size, size=k, replace=False):
            off = offsets[rng.integers(offsets.size)]
            side = rng.integers(2)
            theta[p, i] = (hi[i] + off * half[i]) if side else (lo[i] - off * half[i])
    theta[: lo.size] = np.where(np.eye(lo.size, dtype=bool), hi, theta[: lo.size])  # exactly on each upper face
    return theta


def _non_finite(table, rng: np.random.Generator) -> np.ndarray:
    theta = sample_box(table, rng, 3 * table.n_theta)
    for p in range(theta.shape[0]):
        theta[p, p % table.n_theta] = (np.nan, np.inf, -np.inf)[p // table.n_theta]
    return theta


def _expected_status(ev) -> np.ndarray:
    """The numpy evaluator's outcome as the C return convention (law index or -status)."""
    return np.where(ev.status == 0, ev.law, -ev.status.astype(np.int64))


def _numpy(table, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The numpy evaluator on in-box parameters: (region, law index, du0), as ``evaluate`` computes them."""
    t, e = table.domain.into(table.unit(theta))
    region = table.walk(t)
    law = table.arrays["region_law"][region].astype(np.int64) @ radix(table)
    if table.domain.order > 1:
        law = law * table.domain.order + e
    return region, law, table.domain.back(table.laws_at(region, t), e)


@pytest.fixture(scope="session")
def random_cases(table_set):
    """Per controller: N_RANDOM uniform parameters, the numpy evaluator's and the ordered reference's results."""
    cases = {}
    for table in _controllers(table_set):
        theta = sample_box(table, _rng(table, 2), N_RANDOM)
        cases[(table.loop, table.mode)] = (theta, _numpy(table, theta), reference_ordered(table, theta))
    return cases


def test_double_equals_scalar_reference_bit_for_bit(table_set, clibs):
    lib = clibs("double")
    for table in _controllers(table_set):
        rng = _rng(table, 1)
        theta = np.vstack([sample_box(table, rng, N_SCALAR), _faces(table, rng, 40), _non_finite(table, rng)])
        desc = lib.controller(table.loop, table.mode)
        result, du0, laws, region = lib.evaluate(desc, theta, table.n_u)
        for p in range(theta.shape[0]):
            r, d, l, g = reference_scalar(table, theta[p])
            assert result[p] == r, f"{table.loop}-{table.mode} at {theta[p]!r}"
            assert region[p] == (g if r >= 0 else r), f"{table.loop}-{table.mode} at {theta[p]!r}"
            if r >= 0:
                assert du0[p].tolist() == d and laws[p].tolist() == l, f"{table.loop}-{table.mode} at {theta[p]!r}"


def test_double_against_numpy_on_random_parameters(table_set, clibs, random_cases):
    lib = clibs("double")
    report = []
    for table in _controllers(table_set):
        theta, (np_region, np_law, np_du0), (r_ref, d_ref, _, g_ref, margin) = random_cases[(table.loop, table.mode)]
        result, du0, _, region = lib.evaluate(lib.controller(table.loop, table.mode), theta, table.n_u)
        # bit for bit with the contract's order (vectorised reference) on every parameter
        np.testing.assert_array_equal(result, r_ref)
        np.testing.assert_array_equal(region, g_ref)
        np.testing.assert_array_equal(du0, d_ref)
        # the numpy evaluator: the same region and law except within rounding of a decision
        assert np.all(result >= 0)
        differ = (region != np_region) | (result != np_law)
        assert np.all(margin[differ] <= ROUNDING), f"{table.loop}-{table.mode}: region differs away from a decision"
        err = np.abs(du0 - np_du0)[~differ] / law_scale(table)
        assert np.max(err, initial=0.0) <= DOUBLE_RTOL, f"{table.loop}-{table.mode}: du0 differs"
        exact = float(np.mean(np.all(du0 == np_du0, axis=1)))
        report.append((f"{table.loop}-{table.mode}", int(differ.sum()), float(np.max(err, initial=0.0)), exact))
        # the numpy evaluator's evaluate() is walk + laws_at (what _numpy compares against)
        ev = table.evaluate(theta[:2000])
        np.testing.assert_array_equal(ev.law, np_law[:2000])
        np.testing.assert_array_equal(ev.du0, np_du0[:2000])
    print("region mismatches / max du0 error (of the law scale) / fraction bit-identical to numpy:", report)


@pytest.mark.parametrize("name", ["double-lanes", "double-lanes-avx"])
def test_four_lane_sums(table_set, clibs, random_cases, name):
    """A build with ``UQH_EMPC_SUM_LANES=4`` (scalar lanes, or the lanes in AVX registers): bit for
    bit the contract's point location with the four-lane sums (scalar and vectorised references);
    against the contract's left-to-right sums the same region and law except within rounding of a
    decision, du0 within DOUBLE_RTOL."""
    lib = clibs(name)
    report = []
    for table in _controllers(table_set):
        name = f"{table.loop}-{table.mode}"
        desc = lib.controller(table.loop, table.mode)
        rng = _rng(table, 5)
        theta = np.vstack([sample_box(table, rng, N_SCALAR // 3), _faces(table, rng, 40), _non_finite(table, rng)])
        result, du0, laws, region = lib.evaluate(desc, theta, table.n_u)
        for p in range(theta.shape[0]):
            r, d, l, g = reference_scalar(table, theta[p], lanes=4)
            assert result[p] == r and region[p] == (g if r >= 0 else r), f"{name} at {theta[p]!r}"
            if r >= 0:
                assert du0[p].tolist() == d and laws[p].tolist() == l, f"{name} at {theta[p]!r}"
        theta, _, (r_ref, d_ref, _, g_ref, margin) = random_cases[(table.loop, table.mode)]
        theta, r_ref, d_ref, g_ref, margin = theta[:N_LANES], r_ref[:N_LANES], d_ref[:N_LANES], g_ref[:N_LANES], margin[:N_LANES]
        result, du0, _, region = lib.evaluate(desc, theta, table.n_u)
        r4, d4, _, g4, margin4 = reference_ordered(table, theta, lanes=4)
        np.testing.assert_array_equal(result, r4)
        np.testing.assert_array_equal(region, g4)
        np.testing.assert_array_equal(du0, d4)
        differ = (region != g_ref) | (result != r_ref)
        assert np.all(np.minimum(margin, margin4)[differ] <= ROUNDING), f"{name}: region differs away from a decision"
        err = np.abs(du0 - d_ref)[~differ] / law_scale(table)
        assert np.max(err, initial=0.0) <= DOUBLE_RTOL, f"{name}: du0 differs from the left-to-right sums"
        report.append((name, int(differ.sum()), float(np.max(err, initial=0.0)), float(np.mean(np.all(du0 == d_ref, axis=1)))))
    print("four lanes against left to right: region mismatches / max du0 error / fraction bit-identical:", report)


def _near_axis_splits(table, rng: np.random.Generator, count: int) -> np.ndarray:
    """Parameters whose walk meets an axis split with the parameter on its threshold (or an ulp or
    two beside it): uniform samples, each moved onto the threshold of a random axis split of its
    path (the splits before it may then decide otherwise; most do not)."""
    a = table.arrays
    d = table.domain  # the walk is in the fundamental domain: t_D = g_e t, and theta follows from t_D
    axes, rows = table.tree_axes(), a["tree_hp"]
    theta = sample_box(table, rng, count)
    for p in range(count):
        t_d, e = d.into(table.unit(theta[p : p + 1]))
        t, k, on_path = t_d[0], 0, []
        while a["node_hp"][k] >= 0:
            h = int(a["node_hp"][k])
            on_path += [h] if axes[h] >= 0 else []
            k = int(a["node_next"][k]) + int(rows[h, :-1] @ t > rows[h, -1])
        if on_path:
            h = on_path[rng.integers(len(on_path))]
            i = int(axes[h])
            j, sign = int(d.theta_perm[e[0], i]), float(d.theta_sign[e[0], i])  # (g t)_i = sign * t_j
            x = a["center"][j] + sign * rows[h, -1] / a["inv_scale"][j]
            theta[p, j] = np.clip(x + rng.integers(-2, 3) * np.spacing(x), a["theta_lo"][j], a["theta_hi"][j])
    return theta


@pytest.mark.parametrize("name", ["double", "double-lanes"])
def test_axis_marks_change_no_result(table_set, clibs, random_cases, name):
    """The walk decides a split marked as an axis by ``t_i <= c``: on every parameter, the same
    status, region, law and du0 bit for bit as the same descriptor without the marks (every split
    by its full sum), also on parameters at the thresholds of the axis splits."""
    lib = clibs(name)
    marked = 0
    for table in _controllers(table_set):
        axes = table.tree_axes()
        marked += int(np.count_nonzero(axes >= 0))
        if not np.any(axes >= 0):
            continue
        theta = np.vstack([random_cases[(table.loop, table.mode)][0][:N_LANES], _near_axis_splits(table, _rng(table, 9), 4000)])
        desc = lib.controller(table.loop, table.mode)
        clone = lib.lib.shim_clone_new(desc)
        try:
            assert lib.lib.shim_clone_set_null(clone, FIELD["TREE_AXIS"]) == 1
            plain = lib.evaluate(lib.lib.shim_clone_descriptor(clone), theta, table.n_u)
        finally:
            lib.lib.shim_clone_free(clone)
        fast = lib.evaluate(desc, theta, table.n_u)
        for got, want in zip(fast, plain):
            np.testing.assert_array_equal(got, want, err_msg=f"{table.loop}-{table.mode}")
        assert np.all(fast[0] >= 0)
    assert marked > 0, "no axis split in the table set: the marks are not exercised"


def _zero_components(table, rng: np.random.Generator, count: int) -> np.ndarray:
    """Parameters with components exactly at the box centre (t_i = 0: products +-0, lanes that sum
    to -0), the centre itself first."""
    theta = sample_box(table, rng, count)
    centre = table.arrays["center"]
    zero = rng.uniform(size=theta.shape) < 0.5
    zero[0] = True
    return np.where(zero, centre, theta)


@pytest.mark.parametrize("lanes", ["double-lanes", "float-storage-lanes"])
def test_avx_lanes_equal_the_scalar_lanes(table_set, clibs, random_cases, lanes):
    """The four-lane sums in AVX registers (``-mavx``) are the scalar four-lane sums: the same
    status, region, laws and du0 bit for bit (also the sign of a zero), in double and in float
    storage, on uniform parameters, parameters at the box faces and at axis-split thresholds,
    components at the centre (zero products) and non-finite inputs."""
    scalar, avx = clibs(lanes), clibs(f"{lanes}-avx")
    for table in _controllers(table_set):
        rng = _rng(table, 11)
        theta = np.vstack([random_cases[(table.loop, table.mode)][0][:N_LANES], _faces(table, rng, 500),
                           _near_axis_splits(table, rng, 1000), _zero_components(table, rng, 2000),
                           _non_finite(table, rng)])  # fmt: skip
        want = scalar.evaluate(scalar.controller(table.loop, table.mode), theta, table.n_u)
        got = avx.evaluate(avx.controller(table.loop, table.mode), theta, table.n_u)
        name = f"{table.loop}-{table.mode} ({lanes})"
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w, err_msg=name)
        np.testing.assert_array_equal(got[1].view(np.uint64), want[1].view(np.uint64), err_msg=f"{name}: du0 bits")
        assert np.count_nonzero(want[0] >= 0) > N_LANES, name


def test_pass_two_takes_the_least_violated_region(table_set, clibs):
    """A negative list tolerance shrinks every region, so points near facets are in no region of
    their list: the C runtime takes the least violated one (first of ties), as the numpy evaluator does."""
    lib = clibs("double").lib
    for table in _controllers(table_set):
        shrunk = ControllerTable(table.loop, table.mode, table.arrays, table.box_tolerance, table.file, -SHRINK,
                                 table.domain)  # fmt: skip
        theta = sample_box(table, _rng(table, 6), 3000)
        clone = lib.shim_clone_new(lib.shim_controller(0 if table.loop == "attitude" else 1, table.mode))
        try:
            assert lib.shim_clone_set_real(clone, FIELD["LIST_TOL"], 0, -SHRINK) == 1
            desc = lib.shim_clone_descriptor(clone)
            result = np.array([lib.shim_region(desc, th.ctypes.data, th.size) for th in theta])
            r_ref, d_ref, _, g_ref, margin = reference_ordered(shrunk, theta)
            np.testing.assert_array_equal(result, g_ref)
            np_region, _, _ = _numpy(shrunk, theta)
        finally:
            lib.shim_clone_free(clone)
        pass_two = margin == 0
        assert 0.05 * theta.shape[0] < np.count_nonzero(pass_two) < theta.shape[0], f"{table.loop}-{table.mode}"
        t = shrunk.domain.into(shrunk.unit(theta))[0]
        for p in np.flatnonzero(np_region != result):  # only at a near tie of the least violations
            assert abs(shrunk.violation(int(np_region[p]), t[p]) - shrunk.violation(int(result[p]), t[p])) <= ROUNDING


def test_double_at_box_faces_and_non_finite(table_set, clibs):
    lib = clibs("double")
    for table in _controllers(table_set):
        rng = _rng(table, 3)
        theta = np.vstack([_faces(table, rng, 4000), _non_finite(table, rng)])
        desc = lib.controller(table.loop, table.mode)
        result, du0, _, region = lib.evaluate(desc, theta, table.n_u)
        ev = table.evaluate(theta)
        expected = _expected_status(ev)
        r_ref, _, _, g_ref, margin = reference_ordered(table, theta)
        np.testing.assert_array_equal(result, r_ref)
        ok = result >= 0
        np.testing.assert_array_equal(region[ok], g_ref[ok])
        np.testing.assert_array_equal(region[~ok], result[~ok])  # uqh_empc_region: the same status
        # statuses agree exactly; laws except within rounding of a decision
        np.testing.assert_array_equal(result < 0, expected < 0)
        np.testing.assert_array_equal(result[~ok], expected[~ok])
        assert np.all(margin[ok & (result != expected)] <= ROUNDING)
        assert np.all(np.isnan(du0[~ok]))  # the C output was left untouched (NaN prefill)
        assert set(np.unique(result[~ok]).tolist()) <= {-2, -3}
        assert np.count_nonzero(result == -3) == 3 * table.n_theta
        assert np.count_nonzero(ok) > 0 and np.count_nonzero(result == -2) > 0


@pytest.mark.parametrize("name", ["float-compute", "float-storage", "float"])
def test_float_against_numpy(table_set, clibs, random_cases, name):
    lib = clibs(name)
    report = []
    for table in _controllers(table_set):
        theta, (_, np_law, np_du0), (_, _, _, _, margin) = random_cases[(table.loop, table.mode)]
        desc = lib.controller(table.loop, table.mode)
        result, du0, _, _ = lib.evaluate(desc, theta, table.n_u)
        assert np.all(result >= 0)
        mismatch = np.flatnonzero(result != np_law)
        assert np.all(margin[mismatch] <= FLOAT_MARGIN), f"{name} {table.loop}-{table.mode}: law differs away from a decision"
        err = np.abs(du0 - np_du0) / law_scale(table)
        assert np.max(err) <= FLOAT_RTOL, f"{name} {table.loop}-{table.mode}: du0 error {np.max(err):.3g}"
        report.append((f"{table.loop}-{table.mode}", int(mismatch.size), float(np.max(err))))
        # box faces: the box check never refuses a parameter within the table's tolerance
        rng = _rng(table, 4)
        faces = _faces(table, rng, 2000)
        t = table.unit(faces)
        r_faces = lib.evaluate(desc, faces, table.n_u)[0]
        within = np.all(np.abs(t) <= 1.0 + table.box_tolerance, axis=1)
        beyond = np.any(np.abs(t) >= 1.0 + 1e-5, axis=1)
        assert np.all(r_faces[within] >= 0) and np.all(r_faces[beyond] == -2)
        assert np.all(lib.evaluate(desc, _non_finite(table, rng), table.n_u)[0] == -3)
    print(f"{name}: law mismatches near decisions / max du0 error (of the law scale):", report)


def test_closed_loop_parameters(table_set, clibs):
    """Every parameter a closed-loop run visits (clipped to the box, as the controller does)."""
    from uqh_empc.sim import simulate

    lib = clibs("double")
    complete = all(
        (loop, j) in table_set.controllers
        for loop in ("attitude", "altitude")
        for j in range(1, table_set.config.loop(loop).n_modes + 1)
    )
    if complete:
        log = simulate("S5", "explicit", tables=table_set, seed=0).log
    else:  # a small set: the parameters of the online controller's run in the modes the set has
        log = simulate("S2", "online", seed=0).log
    visited = {"attitude": (log.theta_att, log.mode_att), "altitude": (log.theta_alt, log.mode_alt)}
    checked = 0
    for loop, (theta_all, modes) in visited.items():
        for j in np.unique(modes):
            if (loop, int(j)) not in table_set.controllers:
                continue
            table = table_set.controller(loop, int(j))
            theta = theta_all[modes == j]
            theta = theta[np.all(np.isfinite(theta), axis=1)]
            theta = np.clip(theta, table.arrays["theta_lo"], table.arrays["theta_hi"])
            result, du0, _, region = lib.evaluate(lib.controller(loop, int(j)), theta, table.n_u)
            r_ref, d_ref, _, g_ref, _ = reference_ordered(table, theta)
            np.testing.assert_array_equal(result, r_ref)
            np.testing.assert_array_equal(region, g_ref)
            np.testing.assert_array_equal(du0, d_ref)
            ev = table.evaluate(theta)
            assert np.all(ev.status == 0)
            same = result == ev.law
            assert np.max(np.abs(du0 - ev.du0)[same] / law_scale(table), initial=0.0) <= DOUBLE_RTOL
            checked += theta.shape[0]
    assert checked > 100


def test_mode_selection_matches_python(table_set, clibs):
    from uqh_empc.switching import altitude_mode, attitude_mode

    cfg = table_set.config
    grid = cfg.attitude.grid
    rng = np.random.default_rng(SEED)
    values = list(rng.uniform(-0.05, 0.05, 200)) + [e + d for e in grid.edges for d in (0.0, -1e-9, 1e-9)] + [0.0, -0.0]
    for name in ("double", "float"):
        lib = clibs(name).lib
        for v1 in values:
            v2 = values[int(rng.integers(len(values)))]
            if name == "float" and any(abs(abs(v) - abs(e)) < 1e-6 and v != e for v in (v1, v2) for e in grid.edges):
                continue  # within float rounding of an edge
            assert lib.shim_attitude_mode(v1, v2, 0) == attitude_mode(grid, v1, v2)
            for prev in range(1, grid.n_modes + 1):
                assert lib.shim_attitude_mode(v1, v2, prev) == attitude_mode(grid, v1, v2, prev, cfg.attitude.hysteresis)
        tilt = cfg.altitude.tilt_limit
        for phi in list(rng.uniform(-0.6, 0.6, 100)) + [tilt, -tilt, 0.0]:
            th = float(rng.uniform(-0.6, 0.6))
            for prev in (0, 1, 2):
                assert lib.shim_altitude_mode(phi, th, prev) == altitude_mode(phi, th, tilt, prev or None, cfg.altitude.hysteresis)
        assert lib.shim_attitude_mode(float("nan"), 0.0, 0) == -3
        assert lib.shim_altitude_mode(0.0, float("inf"), 0) == -3
        assert lib.shim_attitude_mode(0.0, 0.0, grid.n_modes + 1) == -4
        assert lib.shim_altitude_mode(0.0, 0.0, 3) == -4


@pytest.mark.parametrize("name", ["double", "float"])
def test_clip_matches_the_controller_clipping(table_set, clibs, name):
    """uqh_empc_clip does what Controller._first_move does: np.clip to theta_lo..theta_hi."""
    lib = clibs(name)
    for table in _controllers(table_set):
        rng = _rng(table, 5)
        lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
        theta = lo + (hi - lo) * rng.uniform(-0.5, 1.5, size=(500, lo.size))
        desc = lib.controller(table.loop, table.mode)
        if name == "float":
            lo, hi = lo.astype(np.float32).astype(float), hi.astype(np.float32).astype(float)
            theta = theta.astype(np.float32).astype(float)
        for th in theta:
            out = np.full(table.n_theta, 7.0)
            mask = ctypes.c_uint32(0)
            r = lib.lib.shim_clip(desc, th.ctypes.data, th.size, out.ctypes.data, ctypes.byref(mask))
            clipped = (th < lo) | (th > hi)
            assert r == clipped.sum()
            assert mask.value == sum(1 << i for i in np.flatnonzero(clipped))
            np.testing.assert_array_equal(out, np.clip(th, lo, hi))
            # the clipped parameter is never refused by the box check
            assert lib.evaluate(desc, out[None, :], table.n_u)[0][0] >= 0
        bad = theta[0].copy()
        bad[1] = np.nan
        out = np.full(table.n_theta, 7.0)
        assert lib.lib.shim_clip(desc, bad.ctypes.data, bad.size, out.ctypes.data, None) == -3 and np.all(out == 7.0)
        clone = lib.lib.shim_clone_new(desc)
        lib.lib.shim_clone_set_null(clone, FIELD["THETA_LO"])  # no box
        assert lib.lib.shim_clip(lib.lib.shim_clone_descriptor(clone), theta[0].ctypes.data, theta.shape[1],
                                 out.ctypes.data, None) == -4  # fmt: skip
        lib.lib.shim_clone_free(clone)


class _Switching(ctypes.Structure):
    """ctypes mirror of uqh_empc_switching in a double build (UQH_EMPC_MAX_RATE_CELLS = 8)."""

    _fields_ = [("n_cells", ctypes.c_int32), ("edges", ctypes.c_double * 7), ("mode_of_cells", ctypes.c_int16 * 64),
                ("cells_of_mode", ctypes.c_int16 * 128), ("attitude_hysteresis", ctypes.c_double),
                ("tilt_limit", ctypes.c_double), ("altitude_hysteresis", ctypes.c_double)]  # fmt: skip


@pytest.mark.parametrize("edges, numbering", [((-0.02, 0.0, 0.03), None), ((-0.01, 0.01), None), ((), None),
                                              ((-0.01, 0.01), ((0, 0), (1, 0), (2, 0), (0, 1), (1, 1), (2, 1), (0, 2), (1, 2), (2, 2)))])  # fmt: skip
def test_mode_selection_with_hysteresis_and_other_grids(clibs, edges, numbering):
    from uqh_empc.switching import RateGrid, altitude_mode, attitude_mode

    points = tuple(np.convolve((-1.0, *edges, 1.0), (0.5, 0.5), "valid")) if edges else (0.0,)
    grid = RateGrid(edges, points, numbering)
    lib = clibs("double").lib
    assert lib.shim_switching_size() == ctypes.sizeof(_Switching)
    n = grid.n_cells
    s = _Switching(n_cells=n, attitude_hysteresis=0.004, tilt_limit=0.3, altitude_hysteresis=0.05)
    for k, e in enumerate(grid.edges):
        s.edges[k] = e
    for j, (i_phi, i_theta) in enumerate(grid.numbering, start=1):
        s.mode_of_cells[i_phi + n * i_theta] = j
        s.cells_of_mode[2 * (j - 1)], s.cells_of_mode[2 * (j - 1) + 1] = i_phi, i_theta
    ptr = ctypes.addressof(s)
    rng = np.random.default_rng(SEED)
    values = list(rng.uniform(-0.06, 0.06, 60)) + [e + d for e in grid.edges for d in (0.0, -0.004, 0.004, -0.0041, 0.0041)]
    for v1 in values:
        for v2 in values[::7]:
            for prev in [0, *range(1, grid.n_modes + 1)]:
                expected = attitude_mode(grid, v1, v2, prev or None, 0.004)
                assert lib.shim_attitude_mode_with(ptr, v1, v2, prev) == expected, (v1, v2, prev)
    for phi in list(rng.uniform(-0.5, 0.5, 50)) + [0.3, 0.25, 0.35, 0.2500001, 0.3499999, -0.35]:
        th = float(rng.uniform(-0.2, 0.2))
        for prev in (0, 1, 2):
            assert lib.shim_altitude_mode_with(ptr, phi, th, prev) == altitude_mode(phi, th, 0.3, prev or None, 0.05)
    s.n_cells = 0
    assert lib.shim_attitude_mode_with(ptr, 0.0, 0.0, 0) == -4
    s.n_cells, s.tilt_limit = n, -1.0
    assert lib.shim_altitude_mode_with(ptr, 0.0, 0.0, 0) == -4
