"""The C runtime as code: its header mirrors ``Status``, it needs nothing but <stdint.h> and
<stddef.h> (and <immintrin.h> in the AVX lanes build), it builds as C99 (strict flags), under
AddressSanitizer + UBSan and as C++, a corrupted descriptor returns BAD_TABLE, and the example
program replays the golden vectors."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess

import numpy as np
import pytest

from mpt.tree import walk as tree_walk

from crt_support import AVX_LANES_FLAGS, FIELD, FIELDS, RUNTIME, SEED, SEED_TABLES, SHIM_DIR, STRICT, avx_runs, data_sources, run, sample_box
from uqh_empc.runtime import Status
from uqh_empc.runtime import tableformat as fmt

HEADER = RUNTIME / "uqh_empc.h"
SOURCE = RUNTIME / "uqh_empc.c"
EXAMPLE = RUNTIME / "example" / "main.c"
BAD = -int(Status.BAD_TABLE)


def test_status_macros_equal_status():
    text = HEADER.read_text()
    macros = {m.group(1): int(m.group(2)) for m in re.finditer(r"^#define UQH_EMPC_STATUS_(\w+) (-?\d+)\b", text, re.M)}
    assert macros == {s.name: int(s.value) for s in Status}
    assert f"#define UQH_EMPC_SCHEMA {fmt.SCHEMA}\n" in text
    assert f"#define UQH_EMPC_LEAF ({fmt.LEAF})" in text and f"#define UQH_EMPC_LIST_LEAF ({fmt.LIST_LEAF})" in text


def test_runtime_includes_only_stdint_and_stddef(cc, tmp_path):
    includes = set()
    for path in (HEADER, SOURCE):
        text = path.read_text()
        includes |= set(re.findall(r"^\s*#\s*include\s*([<\"][^>\"]+[>\"])", text, re.M))
        code = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for banned in ("malloc", "free(", "printf", "FILE", "math.h", "sqrt", "fabs", "isnan", "isfinite", "goto"):
            assert banned not in code, f"{path.name} uses {banned}"
    assert includes == {"<stddef.h>", "<stdint.h>", '"uqh_empc.h"', "<immintrin.h>"}
    # <immintrin.h> only in the four-lane build where the compiler targets AVX (its intrinsics are inline)
    guard = re.search(r"^#if (.*)\n#define UQH_EMPC_AVX_LANES 1\n#include <immintrin.h>\n#endif", SOURCE.read_text(), re.M)
    assert guard and "defined(UQH_EMPC_SUM_LANES) && defined(__AVX__)" in guard.group(1)
    assert "immintrin" not in HEADER.read_text().split("*/", 1)[1]
    # freestanding, no library: nothing undefined is left in the object
    obj = tmp_path / "uqh_empc.o"
    builds = [[], ["-DUQH_EMPC_USE_FLOAT", "-DUQH_EMPC_STORAGE_FLOAT"]]
    builds += [[*AVX_LANES_FLAGS]] if avx_runs(cc) else []
    for defines in builds:
        run([cc, *STRICT, "-O2", "-ffreestanding", *defines, "-c", str(SOURCE), "-o", str(obj)])
        nm = shutil.which("nm")
        if nm is not None:
            undefined = run([nm, "-u", str(obj)]).stdout.split()
            assert undefined == [], f"the runtime needs {undefined}"


def test_no_recursion_in_the_call_graph():
    """No function of uqh_empc.c calls itself or one that leads back to it (static call graph)."""
    code = re.sub(r"/\*.*?\*/", "", SOURCE.read_text(), flags=re.S)
    bodies = {}
    for m in re.finditer(r"^(?:static )?[\w ]+?\b(uqh_empc_\w+)\([^;{]*?\)\s*\{", code, re.M | re.S):
        start = m.end()
        depth, k = 1, start
        while depth:
            depth += {"{": 1, "}": -1}.get(code[k], 0)
            k += 1
        bodies[m.group(1)] = code[start:k]
    calls = {f: {g for g in bodies if re.search(rf"\b{g}\s*\(", body)} for f, body in bodies.items()}

    def reaches(f, target, seen):
        for g in calls[f]:
            if g == target or (g not in seen and reaches(g, target, seen | {g})):
                return True
        return False

    assert "uqh_empc_evaluate" in bodies and len(bodies) >= 8
    assert [f for f in bodies if reaches(f, f, {f})] == []


def test_descriptors_check_and_worst_case(table_set, clibs, exports):
    lib = clibs("double").lib
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        a = table.arrays
        desc = lib.shim_controller(0 if loop == "attitude" else 1, mode)
        entry = next(e for e in table_set.manifest["controllers"] if (e["loop"], e["mode"]) == (loop, mode))
        worst = entry["counts"]["worst_case_tests"]
        assert lib.uqh_empc_check(desc) == 0
        # the C bound: the depth plus twice the largest list's tested rows (passes 1 and 2)
        rows = table.entry_rows()
        list_rows = [rows[lo:hi].sum() for lo, hi in zip(a["list_offsets"][:-1], a["list_offsets"][1:])]
        bound = int(a["tree_depth"][0]) + 2 * int(max(list_rows, default=0))
        assert lib.uqh_empc_worst_case_tests(desc) == bound >= worst
        header = (exports["double"] / f"uqh_empc_{loop}_{mode}.h").read_text()
        assert f"#define UQH_EMPC_{loop.upper()}_{mode}_WORST_CASE_TESTS {worst}\n" in header
    assert lib.shim_sha256().decode() == table_set.sha256


def _clone_eval(lib, desc, theta, edit):
    """Evaluate an exact-size clone after ``edit(clone)``; returns (result, du0, laws, check)."""
    clone = lib.shim_clone_new(desc)
    try:
        edit(clone)
        d = lib.shim_clone_descriptor(clone)
        du0 = np.full(4, 7.0)
        laws = np.full(4, -9, dtype=np.int32)
        t = np.ascontiguousarray(theta, dtype=np.float64)
        r = lib.shim_eval(d, t.ctypes.data, t.size, du0.ctypes.data, laws.ctypes.data)
        assert r >= 0 or lib.shim_region(d, t.ctypes.data, t.size) == r
        return r, du0, laws, lib.uqh_empc_check(d)
    finally:
        lib.shim_clone_free(clone)


def _set(lib, field: str, value, index: int = 0):
    setter = lib.shim_clone_set_real if isinstance(value, float) else lib.shim_clone_set_int
    return lambda k: setter(k, FIELD[field], index, value)


def test_corrupted_descriptor_returns_bad_table(table_set, clibs):
    lib = clibs("double").lib
    rng = np.random.default_rng(SEED)
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        a = table.arrays
        desc = lib.shim_controller(0 if loop == "attitude" else 1, mode)
        theta = sample_box(table, rng, 1)[0]
        r, du0, _, check = _clone_eval(lib, desc, theta, lambda k: None)
        assert r >= 0 and check == 0
        n_lists, n_regions = a["list_offsets"].size - 1, a["region_offsets"].size - 1
        n_rows = lib.shim_get_int(desc, FIELD["LEN_REGION_ROWS"])  # the embedded rows (export-c keeps the tested)
        cases = {
            "huge n_theta": _set(lib, "N_THETA", 2**31 - 1),
            "n_u 0": _set(lib, "N_U", 0),
            "huge law offset": _set(lib, "LAW_OFFSET", 2**30, table.n_u),
            "negative depth": _set(lib, "TREE_DEPTH", -1),
            "NaN box tolerance": _set(lib, "BOX_TOL", float("nan")),
            "negative box tolerance": _set(lib, "BOX_TOL", -1.0),
            "infinite list tolerance": _set(lib, "LIST_TOL", float("inf")),
            "list offsets not from 0": _set(lib, "LIST_OFFSETS", 1),
            "list offsets not to the entries": _set(lib, "LIST_OFFSETS", int(a["list_regions"].size) + 1, n_lists),
            "region offsets not to the rows": _set(lib, "REGION_OFFSETS", n_rows - 1, n_regions),
            "root a leaf of no region": lambda k: (_set(lib, "NODE_HP", fmt.LEAF)(k), _set(lib, "NODE_NEXT", n_regions)(k)),
            "root a list leaf of no list": lambda k: (_set(lib, "NODE_HP", fmt.LIST_LEAF)(k), _set(lib, "NODE_NEXT", n_lists)(k)),
        }  # fmt: skip
        # every dimension and length one off (a larger depth is harmless), every array NULL but the box
        for name in FIELDS[: FIELD["LAW_OFFSET"]]:
            if name != "TREE_DEPTH":
                value = int(lib.shim_get_int(desc, FIELD[name]))
                cases[f"{name} + 1"] = _set(lib, name, value + 1)
                cases[f"{name} - 1"] = _set(lib, name, value - 1)
        for name in FIELDS[FIELD["NODE_HP"] : FIELD["BOX_TOL"]] + FIELDS[FIELD["CENTER"] :]:
            # (no resolved rows: the compact layout; no axis marks: every split by its full sum)
            if name not in ("THETA_LO", "THETA_HI", "LIST_ROW_OFFSETS", "TREE_AXIS"):
                cases[f"NULL {name}"] = (lambda f: lambda k: lib.shim_clone_set_null(k, f))(FIELD[name])
        if a["node_hp"][0] >= 0:
            cases.update({
                "depth 0": _set(lib, "TREE_DEPTH", 0),
                "child before its parent": _set(lib, "NODE_NEXT", 0),
                "child index past the tree": _set(lib, "NODE_NEXT", 2**31 - 1),
                "right child past the tree": _set(lib, "NODE_NEXT", int(a["node_hp"].size) - 1),
                "negative child index": _set(lib, "NODE_NEXT", -3),
                "split index out of range": _set(lib, "NODE_HP", int(a["tree_hp"].shape[0])),
                "invalid node code": _set(lib, "NODE_HP", -3),
            })  # fmt: skip
            first = int(a["node_next"][0])  # the checks at the second level (either child taken)
            if int(a["tree_depth"][0]) >= 2 and np.all(a["node_hp"][first : first + 2] >= 0):
                both = lambda name, value: lambda k: (_set(lib, name, value, first)(k), _set(lib, name, value, first + 1)(k))  # noqa: E731
                cases.update({
                    "a child's child before it": both("NODE_NEXT", first),
                    "a child's child past the tree": both("NODE_NEXT", int(a["node_hp"].size) - 1),
                    "a child's split out of range": both("NODE_HP", int(a["tree_hp"].shape[0])),
                    "a child's invalid node code": both("NODE_HP", -3),
                })  # fmt: skip
        for name, edit in cases.items():
            r, du0, laws, check = _clone_eval(lib, desc, theta, edit)
            assert r == BAD, f"{loop}-{mode} {name}: returned {r}"
            assert np.all(du0 == 7.0) and np.all(laws == -9), f"{loop}-{mode} {name}: output written"
            assert check == int(Status.BAD_TABLE), f"{loop}-{mode} {name}: uqh_empc_check accepts it"
        # an entry out of range is caught by the check, and by the evaluation that reaches it
        _, refs = table.entry_row_refs()
        n_hp = int(a["hyperplanes"].shape[0])
        assert refs.size and lib.shim_get_int(desc, FIELD["LEN_LIST_ROWS"]) == refs.size  # the fast layout
        entries = {
            "list entry": _set(lib, "LIST_REGIONS", n_regions, int(a["list_regions"].size) - 1),
            "region row 0": _set(lib, "REGION_ROWS", 0, n_rows - 1),
            "region row past the hyperplanes": _set(lib, "REGION_ROWS", -int(a["hyperplanes"].shape[0]) - 1),
            "region law": _set(lib, "REGION_LAW", int(np.diff(a["law_offsets"])[-1]), int(a["region_law"].size) - 1),
            # the resolved rows (fast layout): a row not its region's, a reference past the hyperplanes, offsets
            # going back
            "resolved row of another hyperplane": _set(lib, "LIST_ROWS", int(refs[-1]) % n_hp + 1 if n_hp > 1 else -1,
                                                       int(refs.size) - 1),
            "resolved row past the hyperplanes": _set(lib, "LIST_ROWS", n_hp + 1, 0),
            "resolved offsets going back": _set(lib, "LIST_ROW_OFFSETS", int(refs.size) + 1, 1),
            "leaf": _set(lib, "NODE_NEXT", 10**6, int(np.flatnonzero(a["node_hp"] < 0)[-1])),
        }
        for name, edit in entries.items():
            r, du0, laws, check = _clone_eval(lib, desc, theta, edit)
            assert r == BAD or r >= 0, f"{loop}-{mode} {name}: returned {r}"
            assert check == int(Status.BAD_TABLE), f"{loop}-{mode} {name}: uqh_empc_check accepts it"
    # NULL arguments
    desc = lib.shim_controller(*(0 if table_set.controllers[0][0] == "attitude" else 1, table_set.controllers[0][1]))
    theta = np.zeros(16)
    du0 = np.zeros(4)
    law = ctypes.c_int64(-7)
    assert lib.uqh_empc_evaluate(None, theta.ctypes.data, du0.ctypes.data, None, ctypes.byref(law)) == BAD
    assert lib.uqh_empc_evaluate(desc, None, du0.ctypes.data, None, ctypes.byref(law)) == BAD
    assert lib.uqh_empc_evaluate(desc, theta.ctypes.data, None, None, ctypes.byref(law)) == BAD
    assert law.value == -7  # written only on success
    assert lib.uqh_empc_region(None, theta.ctypes.data) == BAD and lib.uqh_empc_region(desc, None) == BAD
    assert lib.uqh_empc_check(None) == int(Status.BAD_TABLE)
    assert lib.uqh_empc_worst_case_tests(None) == -1


def test_list_masks_skip_only_rows_that_hold_on_the_cell(table_set, clibs):
    """Without masks (NULL: every row tested) the C runtime finds the same region at random
    parameters; with every mask 0 (no row tested) each list takes its first region, which the
    masks must not do: they leave out only rows that hold on the whole cell."""
    lib = clibs("double").lib
    rng = np.random.default_rng(SEED + 5)
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        desc = lib.shim_controller(0 if loop == "attitude" else 1, mode)
        theta = sample_box(table, rng, 2000)
        t = [np.ascontiguousarray(th) for th in theta]
        with_masks = [lib.shim_region(desc, x.ctypes.data, x.size) for x in t]
        clone = lib.shim_clone_new(desc)
        zeros = np.zeros(max(table.arrays["list_masks"].size, 1), dtype=np.uint32)
        try:
            # the compact layout (no resolved rows: the masks select the rows) finds the same regions
            lib.shim_clone_set_null(clone, FIELD["LIST_ROW_OFFSETS"])
            d = lib.shim_clone_descriptor(clone)
            assert lib.uqh_empc_check(d) == 0
            assert [lib.shim_region(d, x.ctypes.data, x.size) for x in t] == with_masks, f"{loop}-{mode} compact"
            lib.shim_clone_set_masks(clone, None)
            d = lib.shim_clone_descriptor(clone)
            assert lib.uqh_empc_check(d) == 0
            assert [lib.shim_region(d, x.ctypes.data, x.size) for x in t] == with_masks, f"{loop}-{mode}"
            lib.shim_clone_set_masks(clone, zeros.ctypes.data)
            first = [lib.shim_region(d, x.ctypes.data, x.size) for x in t]
        finally:
            lib.shim_clone_free(clone)
        a = table.arrays
        leaf = tree_walk(a["tree_hp"], a["node_hp"], a["node_next"], int(a["tree_depth"][0]), table.unit(theta))
        in_list = a["node_hp"][leaf] == fmt.LIST_LEAF
        if in_list.any() and np.diff(a["list_offsets"]).max() > 1:
            assert np.any(np.array(first)[in_list] != np.array(with_masks)[in_list]), f"{loop}-{mode}: masks unused"


def _example_cmd(cc, export_dir, out, extra=()):
    return [cc, *extra, f"-I{RUNTIME}", f"-I{export_dir}", str(EXAMPLE), str(SOURCE), *data_sources(export_dir), "-o", str(out)]


@pytest.mark.parametrize(
    "storage, defines",
    [("double", []), ("double", ["-DUQH_EMPC_USE_FLOAT"]), ("float", ["-DUQH_EMPC_STORAGE_FLOAT"]),
     ("float", ["-DUQH_EMPC_STORAGE_FLOAT", "-DUQH_EMPC_USE_FLOAT"])],  # fmt: skip
)
def test_example_replays_golden_vectors(cc, exports, tmp_path, storage, defines):
    exe = tmp_path / "replay"
    run(_example_cmd(cc, exports[storage], exe, [*defines, "-O2"]))  # a plain cc
    out = run([str(exe)]).stdout
    assert ", 0 failures," in out, out
    checks = int(re.search(r"(\d+) checks", out).group(1))
    assert checks > 100


def test_example_builds_strict(cc, exports, tmp_path):
    exe = tmp_path / "replay-strict"
    run(_example_cmd(cc, exports["double"], exe, [*STRICT, "-O2"]))
    assert ", 0 failures," in run([str(exe)]).stdout


def test_compact_layout_replays_golden_vectors(cc, table_set, tmp_path):
    """``export-c --layout compact`` (no resolved list rows: NULL) builds strict and replays the
    golden vectors; its data is smaller by exactly the resolved rows."""
    from uqh_empc.export_c import export_c, resolved_bytes

    compact = export_c(table_set, tmp_path / "compact", "double", layout="compact")
    fast = export_c(table_set, tmp_path / "fast", "double")
    assert (compact.layout, fast.layout) == ("compact", "fast")
    for c, f in zip(compact.controllers, fast.controllers):
        table = table_set.controller(c.loop, c.mode)
        assert f.bytes_double - c.bytes_double == f.bytes_float - c.bytes_float == resolved_bytes(table) > 0
        assert "_list_rows[" not in (compact.out / f"{c.symbol}.c").read_text()
    exe = tmp_path / "replay-compact"
    run(_example_cmd(cc, compact.out, exe, [*STRICT, "-O2"]))
    assert ", 0 failures," in run([str(exe)]).stdout


def test_wrong_storage_setting_stops_the_build(cc, exports, tmp_path):
    for storage, defines, message in (("double", ["-DUQH_EMPC_STORAGE_FLOAT"], "compile without -DUQH_EMPC_STORAGE_FLOAT"),
                                      ("float", [], "compile with -DUQH_EMPC_STORAGE_FLOAT")):  # fmt: skip
        src = data_sources(exports[storage])[0]
        proc = subprocess.run(
            [cc, *STRICT, *defines, f"-I{RUNTIME}", f"-I{exports[storage]}", "-c", src, "-o", str(tmp_path / "x.o")],
            capture_output=True, text=True,
        )  # fmt: skip
        assert proc.returncode != 0 and message in proc.stderr


def test_sum_lanes_setting(cc, tmp_path):
    """``UQH_EMPC_SUM_LANES=4`` builds strict as C99 and as C++, also with AVX (its results:
    test_c_evaluate's test_four_lane_sums); another lane count stops the build."""
    run([cc, *STRICT, "-DUQH_EMPC_SUM_LANES=4", f"-I{RUNTIME}", "-c", str(SOURCE), "-o", str(tmp_path / "lanes.o")])
    cxx = shutil.which("c++")
    if cxx is not None:
        run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-pedantic", "-DUQH_EMPC_SUM_LANES=4",
             f"-I{RUNTIME}", "-c", str(SOURCE), "-o", str(tmp_path / "lanes-cpp.o")])  # fmt: skip
    if avx_runs(cc):  # the lanes in AVX registers: strict C99 and C++ too
        run([cc, *STRICT, *AVX_LANES_FLAGS, f"-I{RUNTIME}", "-c", str(SOURCE), "-o", str(tmp_path / "lanes-avx.o")])
        if cxx is not None:
            run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-pedantic", *AVX_LANES_FLAGS,
                 f"-I{RUNTIME}", "-c", str(SOURCE), "-o", str(tmp_path / "lanes-avx-cpp.o")])  # fmt: skip
    proc = subprocess.run([cc, *STRICT, "-DUQH_EMPC_SUM_LANES=2", f"-I{RUNTIME}", "-c", str(SOURCE), "-o",
                           str(tmp_path / "x.o")], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode != 0 and "only 4 lanes are implemented" in proc.stderr


def _sanitizer_available(cc, tmp_path) -> bool:
    probe = tmp_path / "probe.c"
    probe.write_text("int main(void) { return 0; }\n")
    proc = subprocess.run([cc, "-fsanitize=address,undefined", str(probe), "-o", str(tmp_path / "probe")],
                                        capture_output=True)  # fmt: skip
    return proc.returncode == 0 and subprocess.run([str(tmp_path / "probe")]).returncode == 0


@pytest.mark.parametrize("build", [[], [*AVX_LANES_FLAGS]], ids=["default", "lanes-avx"])
def test_sanitizers_corrupted_descriptors_and_golden_vectors(cc, exports, tmp_path, build):
    """AddressSanitizer + UBSan: random parameters, exact-size clones and corrupted descriptors
    (tests/runtime/c/fuzz_main.c), and the golden vectors; in the default build and in the
    four-lane build with AVX (its loads read no element beyond a row or theta)."""
    if not _sanitizer_available(cc, tmp_path):
        pytest.skip("the compiler cannot build with -fsanitize=address,undefined here")
    if build and not avx_runs(cc):
        pytest.skip("the compiler cannot target AVX or this processor has none")
    flags = [*STRICT, *build, "-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
             "-fno-omit-frame-pointer"]  # fmt: skip
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1",
           "PATH": "/usr/bin:/bin"}  # fmt: skip
    export = exports["double"]
    objects = []
    for src in [str(SOURCE), *data_sources(export)]:  # compile the shared part once
        obj = tmp_path / (src.rsplit("/", 1)[-1] + ".o")
        run([cc, *flags, f"-I{RUNTIME}", f"-I{export}", "-c", src, "-o", str(obj)])
        objects.append(str(obj))
    fuzz = tmp_path / "fuzz"
    run([cc, *flags, f"-I{RUNTIME}", f"-I{export}", f"-I{SHIM_DIR}", str(SHIM_DIR / "fuzz_main.c"),
         str(SHIM_DIR / "test_shim.c"), *objects, "-o", str(fuzz)])  # fmt: skip
    out = run([str(fuzz)], env=env).stdout
    assert out.strip().endswith("0 failures"), out
    replay = tmp_path / "replay"
    run([cc, *flags, f"-I{RUNTIME}", f"-I{export}", str(EXAMPLE), *objects, "-o", str(replay)])
    assert ", 0 failures," in run([str(replay)], env=env).stdout


def test_builds_and_runs_as_cpp(exports, tmp_path):
    cxx = shutil.which("c++")
    if cxx is None:
        pytest.skip("no C++ compiler (c++) on PATH")
    exe = tmp_path / "replay-cpp"
    export = exports["double"]
    run([cxx, "-x", "c++", "-std=c++17", "-Wall", "-Wextra", "-Werror", "-pedantic", "-ffp-contract=off", "-O1",
         f"-I{RUNTIME}", f"-I{export}", str(EXAMPLE), str(SOURCE), *data_sources(export), "-o", str(exe)])  # fmt: skip
    assert ", 0 failures," in run([str(exe)]).stdout


def test_readme_example_compiles(cc, tmp_path):
    """The 20-line embedding example of runtime/README.md (the controller tick) compiles, links with
    the whole seed set's export and flies a tick at hover."""
    from uqh_empc.export_c import export_c
    from uqh_empc.runtime import load_tables

    code = re.findall(r"```c\n(.*?)```", (RUNTIME / "README.md").read_text(), re.S)[0]
    assert len(code.strip().splitlines()) <= 30
    src = tmp_path / "readme.c"
    src.write_text(code + "\nint main(void) { uqh_empc_measurement m = {0}; uqh_empc_real u[4];\n"
                   "    m.sonar = 1.0; m.has_sonar = 1;\n"
                   "    if (start() != UQH_EMPC_STATUS_OK) return 2;\n"
                   "    return tick(&m, u) == UQH_EMPC_STATUS_OK && u[0] > 0.0 && u[0] - u[0] == 0.0 ? 0 : 1; }\n")  # fmt: skip
    export = tmp_path / "export"
    export_c(load_tables(SEED_TABLES, "active-set"), export, "double")
    exe = tmp_path / "readme"
    run([cc, *STRICT, f"-I{RUNTIME}", f"-I{export}", str(src), str(SOURCE), str(RUNTIME / "uqh_empc_tick.c"),
         *map(str, sorted(export.glob("uqh_empc_*.c"))), "-o", str(exe), "-lm"])  # fmt: skip
    assert subprocess.run([str(exe)]).returncode == 0
