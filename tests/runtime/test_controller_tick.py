"""The C controller tick (``runtime/uqh_empc_tick.c``) against the numpy controller (the reference).

Over whole closed-loop runs of S0-S5 and S5-stress on the committed seed set (both table
representations): ``Controller(..., backend="native")`` (the double build through ctypes) equals
``Controller.step`` within 1e-12 N on every command, with the same modes, statuses and laws; the
exported data (``uqh-empc export-c``) compiled with ``runtime/example/replay_tick.c`` give the
native backend's commands bit for bit (double) and stay within :data:`FLOAT_BOUND` of the numpy
controller in float (storage and compute). Also: non-finite measurements hold the last input as
in numpy, the header's loop dimensions are the package's, and bad data are refused.
"""

from __future__ import annotations

import ctypes
import math
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from crt_support import RUNTIME, SEED_TABLES, STRICT, run
from uqh_empc.export_c import export_c
from uqh_empc.loops import ALTITUDE, ATTITUDE
from uqh_empc.mixer import inputs_from_omega_sq
from uqh_empc.runtime import load_tables
from uqh_empc.runtime.controller import Controller, Measurement
from uqh_empc.runtime.native_tick import NativeTick, NativeTickUnavailable
from uqh_empc.runtime.status import Status
from uqh_empc.runtime.tick_layout import ATT_ND, ATT_NU, ATT_NX
from uqh_empc.sim.replay import read_commands, record, replay_python, replay_text

SCENARIOS = ("S0", "S1", "S2", "S3", "S4", "S5", "S5-stress")
REPRESENTATIONS = ("laws", "active-set")
DOUBLE_BOUND = 1e-12
"""N (or N m): the native double tick against numpy on every command (rounding of the filters'
matrix products in another order; the first moves are the same C code)."""
FLOAT_BOUND = 5e-3
"""Relative to each input's range (its largest minus smallest value the mixer realises): the float
build (float tables, float arithmetic in estimator and tick; the active-set KKT solves stay double)
against numpy, on every command. Measured on the seed set over S0-S5 and S5-stress (both
representations): 4.8e-5 of U1's range, 2.6e-5 and 1.7e-5 of U2's and U3's, 1.9e-3 of U4's (the
yaw torque: its range is small next to the yaw loop's gain on the float yaw estimate, up to
8.6e-4 N m in S1); the bound is 2.5 times the largest, for another compiler's float rounding."""
TICK = RUNTIME / "uqh_empc_tick.c"
REPLAY = RUNTIME / "example" / "replay_tick.c"


def _native_available() -> None:
    from uqh_empc.runtime import native

    if not native.available():
        pytest.skip(f"no native runtime: {native.unavailable_reason()}")


@pytest.fixture(scope="module", params=REPRESENTATIONS)
def seed_set(request):
    return load_tables(SEED_TABLES, request.param)


@pytest.fixture(scope="module")
def recordings(seed_set):
    """Each scenario in closed loop with the numpy controller on the seed set (seed 0)."""
    return {scn: record(scn, seed_set) for scn in SCENARIOS}


def _input_ranges(config) -> np.ndarray:
    """``max - min`` of each input over the mixer's corners (every motor at 0 or Omega_max^2)."""
    p = config.params
    corners = np.array([[a, b, c, d] for a in (0, 1) for b in (0, 1) for c in (0, 1) for d in (0, 1)]) * p.omega_max_sq
    reach = np.array([inputs_from_omega_sq(w, p) for w in corners])
    return reach.max(axis=0) - reach.min(axis=0)


def test_native_tick_equals_the_numpy_controller_over_whole_runs(seed_set, recordings):
    _native_available()
    for scn, rec in recordings.items():
        got = replay_python(rec, Controller(seed_set, altitude=rec.altitude, backend="native"))
        ref = replay_python(rec, Controller(seed_set, altitude=rec.altitude))
        assert np.array_equal(ref.U, rec.U), f"{scn}: the numpy controller is not deterministic"
        err = float(np.abs(got.U - ref.U).max())
        assert err <= DOUBLE_BOUND, f"{scn} ({seed_set.representation}): max |dU| {err:.3g}"
        for name in ("status", "mode_att", "mode_alt", "region_att", "region_alt"):
            assert np.array_equal(getattr(got, name), getattr(ref, name)), f"{scn}: {name} differs"


def test_native_tick_reports_what_the_numpy_controller_reports(seed_set, recordings):
    """Every field of the Command, the estimate and the counters, on S4 (clipping, both loops)."""
    _native_available()
    rec = recordings["S4"]
    a, b = Controller(seed_set, altitude=True), Controller(seed_set, altitude=True, backend="native")
    assert b.backend == "native" and a.backend == "numpy"
    for c in (a, b):
        c.set_reference(*rec.reference)
    for m in rec.measurements[:800]:
        ca, cb = a.step(m), b.step(m)
        for name in ("U", "U_cmd", "u_mpc_att", "theta_att", "theta_alt"):
            x, y = getattr(ca, name), getattr(cb, name)
            assert x.shape == y.shape and not y.flags.writeable
            assert np.allclose(x, y, rtol=0, atol=DOUBLE_BOUND, equal_nan=True), name
        for name in ("clipped_att", "clipped_alt", "saturated"):
            assert np.array_equal(getattr(ca, name), getattr(cb, name)), name
        for name in ("mode_att", "mode_alt", "status", "status_att", "status_alt", "region_att", "region_alt"):
            assert getattr(ca, name) == getattr(cb, name), name
        assert isinstance(cb.status, Status) and math.isnan(cb.eps_att)
        assert abs(ca.U1_ff - cb.U1_ff) <= DOUBLE_BOUND and abs(ca.du1_mpc - cb.du1_mpc) <= DOUBLE_BOUND
        for name in ("attitude", "d_attitude", "altitude"):
            assert np.allclose(getattr(ca.estimate, name), getattr(cb.estimate, name), rtol=1e-12, atol=1e-12)
    assert a.ticks == b.ticks == 800
    assert {k: int(v) for k, v in a.status_counts.items()} == b.status_counts
    assert a.clip_ticks == b.clip_ticks and a.clip_ticks["attitude"] + a.clip_ticks["altitude"] > 0
    for loop in ("attitude", "altitude"):
        assert np.array_equal(a.clip_counts[loop], b.clip_counts[loop])
    ea, eb = a.estimate, b.estimate
    assert np.allclose(ea.attitude, eb.attitude, rtol=1e-12, atol=1e-12) and abs(ea.iota - eb.iota) <= 1e-12
    b.reset()
    assert b.ticks == 0 and sum(b.status_counts.values()) == 0


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")  # the numpy reference on 1e308
def test_non_finite_measurements_hold_the_last_input(seed_set, recordings):
    _native_available()
    rec = recordings["S5"]
    bad = {5: "phi_dot", 300: "z_accel", 301: "psi", 700: "sonar"}
    ms = []
    for k, m in enumerate(rec.measurements[:900]):
        if k in bad:
            fields = {n: getattr(m, n) for n in ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z_accel")}
            fields["sonar"] = m.sonar
            fields[bad[k]] = math.nan if k != 301 else math.inf
            m = Measurement(**fields)
        ms.append(m)
    huge = Measurement(1e308, 1e308, 0.0, 1e308, 1e308, 0.0, 0.0, None)  # finite, overflows the estimate
    ms[400] = huge
    a, b = Controller(seed_set, altitude=True), Controller(seed_set, altitude=True, backend="native")
    for c in (a, b):
        c.set_reference(*rec.reference)
    held = 0
    for m in ms:
        ca, cb = a.step(m), b.step(m)
        assert ca.status == cb.status and ca.mode_att == cb.mode_att and ca.mode_alt == cb.mode_alt
        assert np.abs(ca.U - cb.U).max() <= DOUBLE_BOUND and np.all(np.isfinite(cb.U))
        assert (ca.estimate is None) == (cb.estimate is None)
        if cb.status == Status.NON_FINITE:
            held += 1
            assert np.isnan(cb.theta_att).all() and math.isnan(cb.U1_ff) and np.array_equal(cb.U, cb.U_cmd)
    assert held >= len(bad) + 1
    assert a.status_counts[Status.NON_FINITE] == b.status_counts[Status.NON_FINITE] == held


def test_simulate_runs_the_c_tick_in_closed_loop(seed_set):
    _native_available()
    from uqh_empc.sim.scenarios import simulate

    a, b = simulate("S5", "explicit", tables=seed_set), simulate("S5", "explicit-c", tables=seed_set)
    assert b.controller == "explicit-c"
    assert float(np.abs(a.log.U - b.log.U).max()) <= DOUBLE_BOUND
    assert float(np.abs(a.log.x - b.log.x).max()) <= DOUBLE_BOUND


def test_the_header_has_the_loop_dimensions():
    text = (RUNTIME / "uqh_empc_tick.h").read_text()
    macros = {m.group(1): int(m.group(2)) for m in re.finditer(r"^#define UQH_EMPC_(\w+) (\d+)\b", text, re.M)}
    assert macros["ATT_NX"] == ATT_NX == ATTITUDE.n_x and macros["ATT_ND"] == ATT_ND == ATTITUDE.n_d
    assert macros["ATT_NU"] == ATT_NU == ATTITUDE.n_u
    assert macros["ATT_NTHETA"] == ATTITUDE.n_theta and macros["ALT_NTHETA"] == ALTITUDE.n_theta


def test_the_tick_refuses_a_table_that_fails_its_check(seed_set):
    _native_available()
    tick = NativeTick(seed_set, {loop: tuple(seed_set.mode_model(loop, j) for j in range(1, seed_set.config.loop(loop).n_modes + 1))
                                 for loop in ("attitude", "altitude")}, True)  # fmt: skip
    desc = tick._keep[0]._desc  # attitude-1's descriptor, shared with the table set's evaluator
    saved = desc.n_nodes
    try:
        desc.n_nodes = -3
        state = type(tick.state)()
        assert tick._lib.uqh_empc_controller_init(ctypes.byref(state), ctypes.byref(tick._data), 1) != 0
    finally:
        desc.n_nodes = saved
    with pytest.raises(ValueError, match="backend"):
        Controller(seed_set, backend="c")


def test_native_backend_needs_a_table_set():
    _native_available()
    from uqh_empc.config import seed_config

    with pytest.raises(NativeTickUnavailable):
        Controller(Controller.online(seed_config()).source, backend="native")


def _replay_program(cc: str, out: Path, table_set, precision: str) -> Path:
    data = out / f"data-{precision}"
    export_c(table_set, data, precision)
    defines = ["-DUQH_EMPC_STORAGE_FLOAT", "-DUQH_EMPC_USE_FLOAT"] if precision == "float" else []
    exe = out / f"replay-{precision}"
    sources = [str(REPLAY), str(RUNTIME / "uqh_empc.c"), str(TICK), *map(str, sorted(data.glob("uqh_empc_*.c")))]
    run([cc, *STRICT, "-O2", *defines, f"-I{RUNTIME}", f"-I{data}", *sources, "-o", str(exe), "-lm"])
    return exe


def _replay(exe: Path, rec) -> object:
    args = [] if rec.altitude else ["--attitude-only"]
    out = subprocess.run([str(exe), *args], input=replay_text(rec), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return read_commands(out.stdout)


def test_exported_tick_replays_the_native_commands_bit_for_bit_and_float_within_its_bound(
    cc, seed_set, recordings, tmp_path
):
    _native_available()
    exe = _replay_program(cc, tmp_path, seed_set, "double")
    exe_float = _replay_program(cc, tmp_path, seed_set, "float")
    ranges = _input_ranges(seed_set.config)
    worst = np.zeros(4)
    for scn, rec in recordings.items():
        native = replay_python(rec, Controller(seed_set, altitude=rec.altitude, backend="native"))
        got = _replay(exe, rec)
        assert np.array_equal(got.U, native.U), f"{scn}: the exported double build differs from the native one"
        assert np.array_equal(got.region_att, native.region_att) and np.array_equal(got.status, native.status)
        flt = _replay(exe_float, rec)
        rel = np.abs(flt.U - rec.U).max(axis=0) / ranges
        worst = np.maximum(worst, rel)
        assert np.all(rel <= FLOAT_BOUND), f"{scn}: float build off by {rel} of the input ranges"
        assert np.mean(flt.mode_att == native.mode_att) >= 0.999
    print(f"float build ({seed_set.representation}): worst |dU| / range per input {np.array2string(worst, precision=2)}")


def test_the_tick_builds_as_cxx_and_without_warnings(cc, tmp_path):
    for defines in ([], ["-DUQH_EMPC_USE_FLOAT", "-DUQH_EMPC_STORAGE_FLOAT"]):
        run([cc, *STRICT, "-O2", *defines, f"-I{RUNTIME}", "-c", str(TICK), "-o", str(tmp_path / "tick.o")])
    cxx = shutil.which("g++") or shutil.which("c++")
    if cxx:
        run([cxx, "-x", "c++", "-std=c++11", "-Wall", "-Wextra", "-Werror", f"-I{RUNTIME}", "-c", str(TICK),
             "-o", str(tmp_path / "tick_cxx.o")])  # fmt: skip


def test_the_tick_cos_is_within_two_ulp_of_libm():
    """``uqh_empc_cos`` (IEEE operations only, so every platform gets the same bits) against math.cos."""
    _native_available()
    from uqh_empc.runtime import native

    fn = native._library().uqh_empc_cos
    fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_double]
    rng = np.random.default_rng(20240611)
    xs = np.concatenate([rng.uniform(-4.0, 4.0, 20000), rng.uniform(-1e4, 1e4, 5000), rng.uniform(-1e7, 1e7, 200),
                         [0.0, -0.0, math.pi, -math.pi / 2, 1e-300, 5e-324]])  # fmt: skip
    for x in xs:
        got, ref = fn(float(x)), math.cos(float(x))
        if abs(x) <= 1e5:
            assert abs(got - ref) <= 2 * math.ulp(max(abs(ref), 2.0**-30)), (x, got, ref)
        else:  # reduced by fmod with the double nearest 2 pi: 2.5e-16 per turn
            assert abs(got - ref) <= 2.5e-16 * abs(x) / (2 * math.pi) + 1e-15, (x, got, ref)
    assert math.isnan(fn(math.inf)) and math.isnan(fn(math.nan)) and fn(1e300) == fn(1e300)
