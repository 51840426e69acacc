"""The replay firmware of ``benchmarks/embedded`` on QEMU's MPS2 boards (``benchmarks/embedded_target.py``).

The first 50 ticks of scenario S5 (attitude modes 1 and 3, altitude mode 2: a mapped edge mode
and the tilted altitude mode) recorded from the Python closed loop on the seed's active-set
tables, replayed through the explicit first move and through DAQP on the Cortex-M7 (double) and
the Cortex-M4F (float) images: the target's results must be the host build's bytes, the host
build must agree bit for bit with the host harnesses of ``benchmarks/``, and the reports must be
sane. Needs ``arm-none-eabi-gcc`` (with newlib) and ``qemu-system-arm``; skipped without them.
About 30 s with the builds (cached in ``~/.cache/uqh-empc/embedded`` afterwards), a few seconds
after.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
BENCHMARKS = ROOT / "benchmarks"
TICKS = 50
SCENARIO = "S5"
CODE_MEMORY = 4 * 1024 * 1024  # the boards' ZBT SSRAM1 (benchmarks/embedded/mps2.ld)


def _module(name: str):
    path = BENCHMARKS / f"{name}.py"
    if not path.exists():
        pytest.skip(f"{path} is not in this checkout")
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))  # the scripts import each other
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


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
    return et.record_replay(SCENARIO, seed=0, ticks=TICKS)


@pytest.fixture(scope="module")
def report(et, replay, cache_dir, tmp_path_factory):
    work = tmp_path_factory.mktemp("embedded-work")
    return et.benchmark(replay, ("m7", "m4"), cache_dir, work_dir=work, log=lambda text: None)


def test_the_replay_holds_clipped_parameters_of_both_loops(et, replay):
    from uqh_empc.runtime import Controller, load_tables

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


def test_the_host_build_equals_the_host_harnesses_and_the_python_loop(report):
    checks = report["crosscheck"]
    assert set(checks) == {"explicit-double", "explicit-float", "daqp-double"}
    for name, check in checks.items():
        if "skipped" in check:  # the harnesses need valgrind's headers
            continue
        assert check["harness_mismatches"] == 0, name
    double = checks["explicit-double"]
    if "skipped" not in double:
        assert double["law_equal_python"] == double["law_total"] == 2 * TICKS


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


def test_the_counts_do_not_depend_on_the_icount_shift(et, report, replay, cache_dir, tmp_path):
    """2^8 and 2^10 ns per instruction: the same whole instruction counts (the timer resolves them)."""
    et.write_replay(tmp_path / "replay.bin", replay)
    build = et.build_image("m7", "explicit", cache_dir)
    counts = [et.summarize(et.run_target(build, tmp_path / "replay.bin", tmp_path, shift), shift)["_instructions"]
              for shift in (8, 10)]  # fmt: skip
    assert np.array_equal(counts[0], counts[1])


def test_the_report_formats(et, report):
    text = et.format_report(report)
    assert "host == target bit for bit: explicit True, DAQP True" in text
    assert "m7: Cortex-M7" in text and "m4: Cortex-M4F" in text
