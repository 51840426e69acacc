"""Symmetric table sets and the active-set representation, in numpy and in C.

On the small symmetric set (tests/symmetric.toml: three stored attitude tables, two with a
fundamental domain, six mapped modes): the symmetric set equals the same configuration built
without symmetry; the active-set representation equals the laws one; the C runtime (through the
native path and through exported files replayed by the example program, in every precision)
equals numpy; a table whose certificate cannot pass returns UNCERTIFIED and no move, in numpy and
in C; and uqh_empc_check refuses broken symmetry and active-set fields.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from crt_support import RUNTIME, STRICT, SEED, run
from uqh_empc.export_c import export_c
from uqh_empc.runtime import Status, load_tables, native
from uqh_empc.runtime.active_set import ActiveSetTable

SAMPLES = 2000
EQUAL = 1e-12
"""Largest first-move difference (relative to the input range) of two exact evaluations of one QP."""
EQUAL_IMAGE = 1e-11
"""Largest first-move difference between a mode's tables and its representative's mapped: the two
QPs are images of each other to 1e-13 of their data (``Tolerances.image``: 1e-12), their solutions
to that times the QP's sensitivity (measured: 2.0e-12 on this set; benchmarks/BENCHMARKS.md)."""


def _samples(table, rng, count=SAMPLES):
    lo, hi = table.arrays["theta_lo"], table.arrays["theta_hi"]
    return rng.uniform(lo, hi, (count, lo.size))


@pytest.fixture(scope="module")
def sets(symmetric_set, full_set):
    return {
        "laws": load_tables(symmetric_set, "laws"),
        "active-set": load_tables(symmetric_set, "active-set"),
        "full": load_tables(full_set, "laws"),
    }


def test_the_symmetric_set_stores_three_attitude_tables(sets):
    ts = sets["laws"]
    stored = [k for k in ts.controllers if ts.manifest_entry(*k)["representative"] == k[1]]
    assert stored == [("attitude", 1), ("attitude", 2), ("attitude", 6), ("altitude", 1), ("altitude", 2)]
    domains = {k: ts.manifest_entry(*k)["domain"] for k in stored}
    assert len(domains[("attitude", 1)]["elements"]) == 16 and len(domains[("attitude", 6)]["elements"]) == 2
    assert domains[("altitude", 1)] is None
    for entry in sets["full"].manifest["controllers"]:
        assert entry["representative"] == entry["mode"] and entry["domain"] is None


@pytest.mark.parametrize("representation", ["laws", "active-set"])
def test_symmetric_tables_equal_the_full_build(sets, representation):
    rng = np.random.default_rng(SEED)
    ts, full = sets[representation], sets["full"]
    for loop, mode in ts.controllers:
        table = ts.controller(loop, mode)
        theta = _samples(table, rng)
        got, want = table.evaluate(theta), full.controller(loop, mode).evaluate(theta)
        assert np.all(got.status == 0) and np.all(want.status == 0)
        scale = table.arrays["u_max"] - table.arrays["u_min"]
        bound = EQUAL if ts.manifest_entry(loop, mode)["representative"] == mode else EQUAL_IMAGE
        assert np.max(np.abs(got.du0 - want.du0) / scale) <= bound, (loop, mode)


def test_a_mapped_mode_is_its_representative_mapped(sets):
    """theta_mode = T theta_rep and du0_mode = P du0_rep, exactly (signs and permutations)."""
    rng = np.random.default_rng(SEED + 1)
    ts = sets["laws"]
    for loop, mode in ts.controllers:
        table = ts.controller(loop, mode)
        if not hasattr(table, "representative"):
            continue
        rep = table.representative
        theta = _samples(table, rng, 200)
        theta_rep = np.empty_like(theta)
        theta_rep[:, table.theta_perm[0]] = theta * table.theta_sign[0]
        du_rep = rep.evaluate(theta_rep).du0
        assert np.array_equal(table.evaluate(theta).du0, du_rep[:, table.u_perm[0]] * table.u_sign[0])


def test_the_c_runtime_equals_numpy_in_both_representations(sets):
    if not native.available():
        pytest.skip(f"no native runtime: {native.unavailable_reason()}")
    rng = np.random.default_rng(SEED + 2)
    for representation in ("laws", "active-set"):
        ts = sets[representation]
        for loop, mode in ts.controllers:
            table = ts.controller(loop, mode)
            theta = _samples(table, rng, 500)
            theta[::40] *= 3.0  # some outside the box
            theta[7, 0] = np.nan
            want = table.evaluate(theta)
            du0, status, law = table._native_evaluator().batch(theta)
            assert np.array_equal(status, want.status) and np.array_equal(law, want.law), (representation, loop, mode)
            ok = status == 0
            tol = 0.0 if representation == "laws" else 1e-12 * (1 + np.abs(want.du0[ok]))
            assert np.all(np.abs(du0[ok] - want.du0[ok]) <= tol), (representation, loop, mode)


def _one_candidate(table: ActiveSetTable) -> ActiveSetTable:
    """The table with every list holding one region only (the first region of the first list):
    valid arrays, but most points of a list leaf have no candidate the certificate accepts."""
    arrays = dict(table.arrays)
    arrays["list_regions"] = np.full_like(arrays["list_regions"], arrays["list_regions"][0])
    arrays["list_row_masks"] = np.full_like(arrays["list_row_masks"], np.bitwise_or.reduce(arrays["list_row_masks"]))
    return ActiveSetTable(table.loop, table.mode, arrays, table.box_tolerance, "one-candidate", table.domain)


def test_an_uncertified_point_gets_a_status_never_a_move(sets):
    ts = sets["active-set"]
    table = ts.controller("attitude", 6)
    rng = np.random.default_rng(SEED + 3)
    broken = _one_candidate(table)
    theta = _samples(table, rng, 500)
    ev, right = broken.evaluate(theta), table.evaluate(theta)
    t = table.stored_unit(table.unit(theta))[1]
    in_list = table.arrays["node_hp"][table.walk_leaves(t)] == -2
    uncertified = ev.status == int(Status.UNCERTIFIED)
    assert uncertified.sum() > 100 and np.all(in_list[uncertified])
    assert np.all(np.isnan(ev.du0[uncertified])) and np.all(ev.law[uncertified] == -1)
    ok = ev.status == 0
    assert np.all(ev.status[~uncertified] == 0) and np.max(np.abs(ev.du0[ok] - right.du0[ok])) <= 1e-9  # certified: right
    if native.available():
        du0, status, law = native.NativeEvaluator(broken, native._library()).batch(theta)
        assert np.array_equal(status, ev.status) and np.all(np.isnan(du0[uncertified])) and np.all(law[uncertified] == -1)


@pytest.mark.parametrize("representation", ["laws", "active-set"])
@pytest.mark.parametrize("precision", ["double", "float-storage", "float"])
def test_exported_files_replay_their_golden_vectors(sets, cc, tmp_path, representation, precision):
    flags = {"double": [], "float-storage": ["-DUQH_EMPC_STORAGE_FLOAT"],
             "float": ["-DUQH_EMPC_STORAGE_FLOAT", "-DUQH_EMPC_USE_FLOAT"]}[precision]  # fmt: skip
    out = tmp_path / "c"
    export_c(sets[representation], out, "double" if precision == "double" else "float")
    assert f'#define UQH_EMPC_TABLES_REPRESENTATION "{representation}"' in (out / "uqh_empc_tables.h").read_text()
    exe = tmp_path / "replay"
    run([cc, *STRICT, "-O1", *flags, f"-I{RUNTIME}", f"-I{out}", str(RUNTIME / "example" / "main.c"),
         str(RUNTIME / "uqh_empc.c"), *sorted(map(str, out.glob("uqh_empc_*.c"))), "-o", str(exe)])  # fmt: skip
    result = run([str(exe)])
    assert ", 0 failures" in result.stdout, result.stdout


def test_the_descriptor_check_refuses_broken_symmetry_and_active_sets(sets, cc, tmp_path):
    """Clones of exported descriptors with one field broken: uqh_empc_check refuses each."""
    out = tmp_path / "c"
    export_c(sets["active-set"], out, "double")
    shim = tmp_path / "shim.c"
    shim.write_text(
        '#include <string.h>\n#include "uqh_empc_tables.h"\n'
        "static uqh_empc_controller clone;\nstatic uqh_empc_element elements[UQH_EMPC_MAX_ELEMENTS];\n"
        "static uint8_t rows[4096];\n"
        "int broken(int which) {\n"
        "    const uqh_empc_controller *c = uqh_empc_attitude[5]; /* stored, with a domain */\n"
        "    memcpy(&clone, c, sizeof clone);\n"
        "    switch (which) {\n"
        "    case 0: break; /* the unbroken clone */\n"
        "    case 1: memcpy(elements, c->elements, sizeof(uqh_empc_element) * (size_t)c->n_elements);\n"
        "            elements[1].perm[0] = elements[1].perm[1]; clone.elements = elements; break;\n"
        "    case 2: memcpy(elements, c->elements, sizeof(uqh_empc_element) * (size_t)c->n_elements);\n"
        "            elements[0].sign[0] = -1; clone.elements = elements; break;\n"
        "    case 3: clone.keys[0] = (int8_t)clone.n_theta; break;\n"
        "    case 4: memcpy(rows, c->set_rows, (size_t)c->len_set_rows); rows[0] = (uint8_t)c->n_rows;\n"
        "            clone.set_rows = rows; break;\n"
        "    case 5: clone.n_elements = UQH_EMPC_MAX_ELEMENTS + 1; break;\n"
        "    case 6: memcpy(&clone, uqh_empc_attitude[6], sizeof clone); /* mapped */\n"
        "            clone.representative = uqh_empc_attitude[7]; break; /* another mapped one */\n"
        "    case 7: memcpy(&clone, uqh_empc_attitude[6], sizeof clone); clone.image.u_perm[0] = 5; break;\n"
        "    case 8: memcpy(&clone, uqh_empc_attitude[6], sizeof clone); break; /* the unbroken mapped clone */\n"
        "    }\n"
        "    return uqh_empc_check(&clone);\n"
        "}\n"
    )  # fmt: skip
    lib_path = tmp_path / "lib.so"
    run([cc, *STRICT, "-O1", "-fPIC", "-shared", f"-I{RUNTIME}", f"-I{out}", str(shim), str(RUNTIME / "uqh_empc.c"),
         *sorted(map(str, out.glob("uqh_empc_*.c"))), "-o", str(lib_path)])  # fmt: skip
    lib = ctypes.CDLL(str(lib_path))
    assert lib.broken(0) == 0 and lib.broken(8) == 0
    for which in range(1, 8):
        assert lib.broken(which) == int(Status.BAD_TABLE), which


def _facet_probes(table, rng, regions: int = 150) -> np.ndarray:
    """Parameters 1e-6 and 1e-9 beyond, and 1e-6 inside, the hyperplanes of sampled regions of a
    stored laws table (the feet of the normals from uniform points of the regions), in its box."""
    a = table.arrays
    lo, hi = a["theta_lo"], a["theta_hi"]
    theta = rng.uniform(lo, hi, (regions, lo.size))
    t = table.stored_unit(table.unit(theta))[1]
    hp, ro, rr = a["hyperplanes"], a["region_offsets"], a["region_rows"]
    points = []
    for x, r in zip(t, table.locate_regions(theta)):
        for ref in rr[ro[r] : ro[r + 1]] if r >= 0 else ():
            h = np.sign(ref) * hp[abs(int(ref)) - 1]
            normal = h[:-1] / np.linalg.norm(h[:-1])
            foot = x - (h[:-1] @ x - h[-1]) / np.linalg.norm(h[:-1]) * normal
            points += [foot + d * normal for d in (1e-6, 1e-9, -1e-6)]
    return a["center"] + np.clip(np.array(points), -1.0, 1.0) / a["inv_scale"]


@pytest.mark.parametrize("representation", ["laws", "active-set"])
def test_the_tables_are_exact_next_to_facets(sets, representation):
    """Within a slack a wrong neighbour may pass too; the candidate without a violation, else the
    least violated, must win there (decision A-3: a first-passing rule within 1e-9 was 1.6e-5 of
    the input range off on the seed set). The oracle is DAQP with the project's tight tolerances."""
    from mpt.oracle import QPOracle
    from uqh_empc.mpc import condense

    rng = np.random.default_rng(SEED + 5)
    laws, ts = sets["laws"], sets[representation]
    for loop, mode in ts.controllers:
        if ts.manifest_entry(loop, mode)["representative"] != mode:
            continue
        theta = _facet_probes(laws.controller(loop, mode), rng)
        table = ts.controller(loop, mode)
        ev = table.evaluate(theta)
        assert np.all(ev.status == 0), (loop, mode)
        qp, layout = condense(ts.config, loop, mode)
        oracle = QPOracle(qp, "daqp")
        want = np.array([oracle.solve(x).z[: layout.n_u] for x in theta])
        scale = table.arrays["u_max"] - table.arrays["u_min"]
        assert np.max(np.abs(ev.du0 - want) / scale) <= 1e-10, (loop, mode)
        if native.available():  # the C rule is the same: the same regions or sets there (active sets:
            # their moves by an LDL' solve, numpy's by an inverse: equal to rounding times conditioning)
            du0, status, law = table._native_evaluator().batch(theta)
            assert np.array_equal(status, ev.status) and np.array_equal(law, ev.law), (loop, mode)
            assert np.max(np.abs(du0 - want) / scale) <= 1e-10, (loop, mode)
