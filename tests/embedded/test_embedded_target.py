"""The replay firmware of ``benchmarks/embedded`` on QEMU's MPS2 boards (``benchmarks/embedded_target.py``).

The first 50 ticks of scenario S5 (attitude modes 1 and 3, altitude mode 2: a mapped edge mode
and the tilted altitude mode) recorded from the numpy closed loop on the seed's active-set
tables, replayed through the whole controller tick (and the tick with its first moves
replayed), through the explicit first move and through DAQP on the Cortex-M7 (double compute,
float and double storage) and the Cortex-M4F (float) images: the target's results must be the
host build's bytes, the host builds must agree bit for bit with ``runtime/example/replay_tick.c``
and the host harnesses of ``benchmarks/``, the double tick with the numpy controller within
1e-12, and the reports must be sane. Needs ``arm-none-eabi-gcc`` (with newlib) and
``qemu-system-arm``; skipped without them. About 30 s with the builds (cached in
``~/.cache/uqh-empc/embedded`` afterwards), a few seconds after.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmark_modules import benchmark_module

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
TICKS = 50
SCENARIO = "S5"
CODE_MEMORY = 4 * 1024 * 1024  # the boards' ZBT SSRAM1 (benchmarks/embedded/mps2.ld)


def _module(name: str):
    return benchmark_module(name)


@pytest.fixture(scope="module")
def et():
    module = _module("embedded_target")
    missing = module.toolchain_missing()
    if missing:
        pytest.skip(f"{', '.join(missing)} not on PATH (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi "
                    "qemu-system-arm)")  # fmt: skip
    if shutil.which("gcc") is None:
        pytest.skip("no host C compiler gcc (the host build of the replay)")
    from uqh_empc.build import missing_controllers

    if not (ROOT / "tables" / "seed" / "manifest.json").exists() or missing_controllers(ROOT / "tables" / "seed"):
        pytest.skip("tables/seed is not complete in this checkout (python -m pytest -m seedset completes it)")
    return module


@pytest.fixture(scope="module")
def cache_dir(et, tmp_path_factory) -> Path:
    path = et.default_cache_dir()
    try:
        path.mkdir(parents=True, exist_ok=True)
        if not os.access(path, os.W_OK):
            raise OSError
    except OSError:
        path = tmp_path_factory.mktemp("embedded-cache")
    return path


@pytest.fixture(scope="module")
def replay(et):
    return et.record_tick_replay(SCENARIO, seed=0, ticks=TICKS)


@pytest.fixture(scope="module")
def report(et, replay, cache_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("embedded-work")
    return et.benchmark(replay, ("m7", "m4"), cache_dir, work_dir=work, log=lambda text: None)


def test_the_replay_holds_clipped_parameters_of_both_loops(et, replay):
    from uqh_empc.runtime import Controller, load_tables

    assert len(replay) == TICKS and replay.recording.altitude
    replay = replay.first_move
    assert len(replay) == TICKS
    assert np.all(replay.mode_att > 0) and np.all(replay.mode_alt > 0)
    assert set(replay.mode_att.tolist()) == {1, 3} and set(replay.mode_alt.tolist()) == {2}
    boxes = Controller(load_tables(ROOT / "tables" / "seed", "active-set"))
    for k in range(TICKS):
        model = boxes.mode_model("attitude", int(replay.mode_att[k]))
        assert np.all(replay.theta_att[k] >= model.theta_lo) and np.all(replay.theta_att[k] <= model.theta_hi)


def test_target_results_equal_the_host_build_bit_for_bit(report):
    for name, entry in report["targets"].items():
        assert entry["bit_equal"] == {"explicit": True, "daqp": True}, name


def test_the_tick_on_both_cores_equals_its_host_build_bit_for_bit(et, report):
    for name, entry in report["targets"].items():
        variants = {f"active-set-{p}" for p in et.TARGETS[name].tick_precisions}
        assert set(entry["ticks"]) == variants, name
        for key, v in entry["ticks"].items():
            assert v["bit_equal"] == {"tick": True, "tick_rest": True}, (name, key)
            assert v["rest_equals_tick"], (name, key)  # the replayed first moves: the same commands


FIRST_MOVE_CHECKS = {"explicit-active-set-double", "explicit-active-set-float", "daqp"}
TICK_CHECKS = {f"{b}-active-set-{p}" for b in ("tick", "tick_rest") for p in ("double", "float-storage", "float")}


def test_the_host_build_equals_the_host_harnesses_and_the_python_loop(report):
    checks = report["crosscheck"]
    assert set(checks) == FIRST_MOVE_CHECKS | TICK_CHECKS
    for name in FIRST_MOVE_CHECKS:
        check = checks[name]
        if "skipped" in check:  # the harnesses need valgrind's headers
            continue
        assert check["harness_mismatches"] == 0, name
    double = checks["explicit-active-set-double"]
    if "skipped" not in double:
        assert double["law_equal_python"] == double["law_total"] == 2 * TICKS


def test_the_host_tick_equals_replay_tick_c_and_the_numpy_controller(et, report):
    for name in TICK_CHECKS:
        check = report["crosscheck"][name]
        assert check["replay_tick_c"] == {"ticks": TICKS, "mismatches": 0}, name
        py = check["python"]
        assert py["ticks"] == TICKS and set(py["equal"].values()) == {TICKS}, name  # modes, laws, statuses
        if name.endswith("-double"):
            assert py["max_abs_dU"] <= et.NUMPY_TOL, name
        else:
            assert 0 < py["max_dU_over_range"] <= et.FLOAT_RANGE_TOL, name
    assert et.failures(report) == []


def test_every_evaluation_succeeds(report):
    for name, entry in report["targets"].items():
        ex, dq = entry["runs"]["explicit"], entry["runs"]["daqp"]
        assert ex["statuses"] == {"0": 2 * TICKS}, name
        assert dq["exitflags"] == {"1": 2 * TICKS}, name
        assert ex["jobs"] == dq["jobs"] == 2 * TICKS and entry["runs"]["null"]["jobs"] == 0


def test_the_instruction_counts_are_sane(report):
    m7, m4 = report["targets"]["m7"]["runs"], report["targets"]["m4"]["runs"]
    for runs in (m7, m4):
        for backend in ("explicit", "daqp"):
            r = runs[backend]
            assert 0 < r["bracket_overhead"] < 50
            for loop in ("attitude", "altitude"):
                s = r["instructions"][loop]
                assert s["n"] == TICKS and 0 < s["min"] <= s["median"] <= s["max"] < 10_000_000
    # the M4F runs every double operation in software (DAQP; the explicit active-set KKT part)
    for backend in ("explicit", "daqp"):
        for loop in ("attitude", "altitude"):
            assert m4[backend]["instructions"][loop]["median"] > 2 * m7[backend]["instructions"][loop]["median"]
    ratios = report["targets"]["m7"]["ratios"]
    assert all(v is not None and v > 0 for v in ratios.values())


def test_the_memory_reports_are_sane(report):
    for name, entry in report["targets"].items():
        sizes, runs = entry["sizes"], entry["runs"]
        for backend in ("null", "explicit", "daqp"):
            s, r = sizes[backend], runs[backend]
            assert 0 < s["flash"] < CODE_MEMORY and s["flash"] == s["text"] + s["rodata"] + s["data"]
            assert 0 < s["ram"] and s["ram"] == s["data"] + s["bss"]
            assert 0 < r["stack_high_water"] < r["stack_size"] == s["stack_reserved"]
        assert sizes["explicit"]["rodata"] > 300_000  # the tables
        assert sizes["daqp"]["net_flash"] > 0 and sizes["explicit"]["net_flash"] > sizes["daqp"]["net_flash"]
        assert runs["explicit"]["heap_used"] == 0 < runs["daqp"]["heap_used"]  # DAQP's workspaces
        for backend in ("explicit", "daqp"):
            r = runs[backend]
            assert runs["null"]["bracket_stack"] < r["stack_per_call_max"] < r["stack_high_water"]
        assert all(v == 0 for v in entry["warnings"].values()), name


def test_the_tick_reports_are_sane(report):
    m7, m4 = report["targets"]["m7"], report["targets"]["m4"]
    for entry in (m7, m4):
        assert entry["daqp_per_tick"]["n"] == TICKS
        for key, v in entry["ticks"].items():
            pt, runs, sizes = v["per_tick"], v["runs"], v["sizes"]
            for what in ("tick", "rest", "first_moves", "daqp", "online"):
                s = pt[what]
                assert s["n"] == TICKS and 0 < s["min"] <= s["median"] <= s["max"] < 10_000_000, (key, what)
            assert pt["online"]["max"] <= pt["daqp"]["max"] + pt["rest"]["max"]
            # the attitude filter's start-up recursion (decision O-3) runs through all of the first 50 ticks
            assert v["startup_ticks"] == TICKS and v["per_tick_after_startup"]["tick"]["n"] == 0
            assert runs["tick"]["statuses"] == runs["tick_rest"]["statuses"] == {"0": TICKS}
            assert runs["tick"]["jobs"] == runs["tick_rest"]["jobs"] == TICKS
            assert runs["tick"]["heap_used"] == runs["tick_rest"]["heap_used"] == 0
            for backend in ("tick", "tick_rest"):
                r = runs[backend]
                assert entry["runs"]["null"]["bracket_stack"] < r["stack_per_call_max"] < r["stack_high_water"]
                assert 0 < r["bracket_overhead"] < 50
            assert v["fits_code_memory"] and v["fits_flash_2mb"] and sizes["tick"]["flash"] < CODE_MEMORY
            comps = v["components"]
            assert comps["tables"]["flash"] > 300_000 and comps["tick"]["flash"] > 0 and comps["tick data"]["flash"] > 0
            assert sum(c["flash"] for c in comps.values()) == sizes["tick"]["flash"]
            assert 0 <= comps["other"]["flash"] < 1024  # alignment: the link map accounts for the rest
            assert 0 < v["rest_of_tick_flash"] < sizes["tick"]["net_flash"] - comps["tables"]["flash"]
            assert v["online"]["net_flash"] == entry["sizes"]["daqp"]["net_flash"] + v["rest_of_tick_flash"]
            assert all(r > 0 for k, r in v["ratios"].items() if not k.endswith("_after_startup"))
            assert all(n == 0 for n in v["warnings"].values()), key
    # the M4F computes in float, and in software the double cos and active-set KKT part
    assert m4["ticks"]["active-set-float"]["per_tick"]["tick"]["median"] > (
        2 * m7["ticks"]["active-set-float-storage"]["per_tick"]["tick"]["median"])


def test_the_counts_do_not_depend_on_the_icount_shift(et, report, replay, cache_dir, tmp_path):
    """2^8 and 2^10 ns per instruction: the same whole instruction counts (the timer resolves them)."""
    et.write_tick_replay(tmp_path / "replay.txt", replay.recording)
    build = et.build_image("m7", "tick", cache_dir)
    counts = [et.summarize(et.run_target(build, tmp_path / "replay.txt", tmp_path, shift), shift)["_instructions"]
              for shift in (8, 10)]  # fmt: skip
    assert len(counts[0]) == TICKS and np.array_equal(counts[0], counts[1])


def test_the_report_formats(et, report):
    text = et.format_report(report)
    assert "host == target bit for bit: explicit True, DAQP True" in text
    assert "m7: Cortex-M7" in text and "m4: Cortex-M4F" in text
    assert text.count("host == target bit for bit: tick True, rest True; rest == tick: True") == 3
