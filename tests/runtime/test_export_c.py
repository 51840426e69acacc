"""``uqh-empc export-c``: exact literals, the files it writes, byte sizes, and its user errors."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import numpy as np
import pytest

from crt_support import SEED
from uqh_empc.cli import main
from uqh_empc.export_c import DESCRIPTOR_ARRAYS as FIELDS
from uqh_empc.export_c import c_float, export_c, resolved_bytes, worst_case_tests
from uqh_empc.runtime import embedded_bytes


def test_literals_read_back_exactly():
    rng = np.random.default_rng(SEED)
    values = np.concatenate([
        rng.standard_normal(2000) * 10.0 ** rng.integers(-300, 300, 2000),
        [0.0, -0.0, 1.0, -1.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 0.1, 1 / 3],
    ])  # fmt: skip
    for v in values:
        text = c_float(v)
        assert re.fullmatch(r"-?0x[01]\.[0-9a-f]+p[+-]\d+", text), text
        back = float.fromhex(text)
        assert back == v and np.signbit(back) == np.signbit(v)
    for v in values[np.abs(values) < 1e38]:
        text = c_float(v, "float")
        assert text.endswith("f")
        assert float.fromhex(text[:-1]) == float(np.float32(v))  # rounded once to float32
    with pytest.raises(ValueError):
        c_float(float("nan"))
    with pytest.raises(ValueError):
        c_float(1e300, "float")


def test_export_files_and_contents(table_set, tmp_path):
    report = export_c(table_set, tmp_path / "c", "double")
    names = sorted(p.name for p in (tmp_path / "c").iterdir())
    expected = {"uqh_empc_tables.h", "uqh_empc_tables.c", "uqh_empc_golden.h"}
    if len(table_set.controllers) == table_set.config.attitude.n_modes + table_set.config.altitude.n_modes:
        expected |= {"uqh_empc_tick_data.h", "uqh_empc_tick_data.c"}  # a whole set: the controller tick's data
    for loop, mode in table_set.controllers:
        expected |= {f"uqh_empc_{loop}_{mode}.c", f"uqh_empc_{loop}_{mode}.h"}
    assert set(names) == expected
    tables_h = (tmp_path / "c" / "uqh_empc_tables.h").read_text()
    assert f'#define UQH_EMPC_TABLES_SHA256 "{table_set.sha256}"' in tables_h
    for c in report.controllers:
        table = table_set.controller(c.loop, c.mode)
        box = 2 * table.n_theta  # theta_lo, theta_hi for uqh_empc_clip
        resolved = resolved_bytes(table)  # the fast layout's list rows
        axes = 4 * table.arrays["tree_hp"].shape[0]  # tree_axis
        assert c.bytes_double == embedded_bytes(table, "double") + 8 * box + axes + resolved
        assert c.bytes_float == embedded_bytes(table, "float") + 4 * box + axes + resolved
        derived = dict(zip(("list_row_offsets", "list_rows"), table.entry_row_refs()), tree_axis=table.tree_axes())
        # the region rows some list entry tests, the masks over them: each entry tests the same rows
        derived.update(zip(("region_offsets", "region_rows", "list_masks"), table.embedded_rows()))
        ro, rr, masks = table.embedded_rows()
        tested = [[int(rr[ro[r] + i]) for i in range(ro[r + 1] - ro[r]) if i >= 32 or (int(masks[e]) >> i) & 1]
                  for e, r in enumerate(table.arrays["list_regions"].tolist())]  # fmt: skip
        offsets, refs = table.entry_row_refs()
        assert [x for row in tested for x in row] == refs.tolist() and [len(x) for x in tested] == np.diff(offsets).tolist()
        assert rr.size <= table.arrays["region_rows"].size
        body = (tmp_path / "c" / f"{c.symbol}.c").read_text()
        # every array of the descriptor reads back exactly (floats as the table's doubles)
        for name, kind in FIELDS:
            text = re.search(rf"{c.symbol}_{name}\[\d+\] = \{{(.*?)\}};", body, re.S).group(1)
            if kind == "float":
                values = np.array([float.fromhex(x) for x in re.findall(r"-?0x[0-9a-fp.+-]+", text)])
            else:
                values = np.array([int(x) for x in re.findall(r"-?\d+", text)])
            expected = (derived[name] if name in derived else table.arrays[name]).ravel()
            np.testing.assert_array_equal(values[: expected.size], expected, err_msg=f"{c.symbol} {name}")
            assert values.size == max(expected.size, 1)
        assert "%" not in body and "e+" not in body.split("*/", 1)[1]  # hex floats only
        assert c.worst_case_tests == worst_case_tests(table)
        entry = next(e for e in table_set.manifest["controllers"] if (e["loop"], e["mode"]) == (c.loop, c.mode))
        assert c.worst_case_tests == entry["counts"]["worst_case_tests"]
    # deterministic: a second export writes the same bytes
    again = export_c(table_set, tmp_path / "c2", "double")
    for path in again.files:
        assert path.read_bytes() == (tmp_path / "c" / path.name).read_bytes()


def test_float_export_rounds_once(table_set, tmp_path):
    report = export_c(table_set, tmp_path / "f", "float")
    c = report.controllers[0]
    table = table_set.controller(c.loop, c.mode)
    body = (tmp_path / "f" / f"{c.symbol}.c").read_text()
    tree = re.search(rf"{c.symbol}_tree_hp\[\d+\] = \{{(.*?)\}};", body, re.S).group(1)
    values = np.array([float.fromhex(x[:-1]) for x in re.findall(r"-?0x[0-9a-fp.+-]+f", tree)])
    if table.arrays["tree_hp"].size:
        np.testing.assert_array_equal(values, table.arrays["tree_hp"].ravel().astype(np.float32).astype(np.float64))
    assert "#if !UQH_EMPC_STORAGE_IS_FLOAT" in (tmp_path / "f" / f"{c.symbol}.h").read_text()


def test_a_failed_export_leaves_the_previous_one_untouched(table_set, tmp_path, capsys):
    """Issue 26: a file that cannot be written (a directory stands at uqh_empc_tables.h) makes the
    export fail before any file changes: the previous (double) export stays whole, no temporary
    files are left, and the CLI says why in one line."""
    out = tmp_path / "c"
    export_c(table_set, out, "double")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / "uqh_empc_tables.h").unlink()
    (out / "uqh_empc_tables.h").mkdir()
    before.pop("uqh_empc_tables.h")
    with pytest.raises(OSError):
        export_c(table_set, out, "float")
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before  # every file as the double export wrote it, nothing new
    assert main(["export-c", "--tables", str(table_set.path), "--out", str(out), "--precision", "float"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "uqh_empc_tables.h" in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before


def test_stale_controller_files_are_removed(table_set, tmp_path):
    out = tmp_path / "c"
    out.mkdir()
    (out / "uqh_empc_attitude_99.c").write_text("stale")
    (out / "notes.txt").write_text("mine")
    export_c(table_set, out)
    assert not (out / "uqh_empc_attitude_99.c").exists() and (out / "notes.txt").exists()


@pytest.mark.parametrize("layout", ["fast", "compact", None])
def test_cli_reports_bytes(table_set, tmp_path, capsys, layout):
    flags = [] if layout is None else ["--layout", layout]  # the default is fast
    out_dir = tmp_path / "o"
    assert main(["export-c", "--tables", str(table_set.path), "--out", str(out_dir), "--precision", "float", *flags]) == 0
    out = capsys.readouterr().out
    tables = [table_set.controller(*k) for k in table_set.controllers]
    resolved = 0 if layout == "compact" else sum(resolved_bytes(t) for t in tables)
    resolved += sum(4 * t.arrays["tree_hp"].shape[0] for t in tables)  # and the axis marks (tree_axis)
    total_d = sum(embedded_bytes(t, "double") + 16 * t.n_theta for t in tables) + resolved
    total_f = sum(embedded_bytes(t, "float") + 8 * t.n_theta for t in tables) + resolved
    assert f"{total_d} bytes in double storage, {total_f} bytes in float storage" in out
    assert f"float storage, {layout or 'fast'} layout" in out
    tables_h = (out_dir / "uqh_empc_tables.h").read_text()
    assert "UQH_EMPC_STORAGE_IS_FLOAT" in tables_h and f'#define UQH_EMPC_TABLES_LAYOUT "{layout or "fast"}"' in tables_h


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uqh_empc.cli", "export-c", *args], capture_output=True, text=True)


@pytest.mark.parametrize("case", ["missing tables", "not a table set", "bad precision", "bad layout", "no --out", "out is a file",
                                  "unwritable out"])  # fmt: skip
def test_cli_user_errors(table_set, tmp_path, case):
    good = str(table_set.path)
    args = {
        "missing tables": ["--tables", str(tmp_path / "nope"), "--out", str(tmp_path / "o")],
        "not a table set": ["--tables", str(tmp_path), "--out", str(tmp_path / "o")],
        "bad precision": ["--tables", good, "--out", str(tmp_path / "o"), "--precision", "half"],
        "bad layout": ["--tables", good, "--out", str(tmp_path / "o"), "--layout", "tiny"],
        "no --out": ["--tables", good],
        "out is a file": ["--tables", good, "--out", str(tmp_path / "file")],
        "unwritable out": ["--tables", good, "--out", str(tmp_path / "ro" / "sub")],
    }[case]
    (tmp_path / "file").write_text("x")
    (tmp_path / "ro").mkdir()
    os.chmod(tmp_path / "ro", 0o500)
    try:
        if case == "unwritable out" and os.access(tmp_path / "ro", os.W_OK):
            pytest.skip("running as a user who can write anywhere (root)")
        proc = _cli(*args)
    finally:
        os.chmod(tmp_path / "ro", 0o700)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout == ""
    if case == "bad precision":
        assert "half" in lines[0]
    if case in ("missing tables", "not a table set"):
        assert "error" in lines[0] and str(tmp_path) in lines[0]


def test_cli_unwritable_out_as_root(table_set, tmp_path):
    """Even as root a directory cannot be created below a regular file."""
    (tmp_path / "file").write_text("x")
    proc = _cli("--tables", str(table_set.path), "--out", str(tmp_path / "file" / "sub"))
    assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1 and "--out" in proc.stderr


def test_tree_axes_mark_exactly_the_unit_split_rows(table_set):
    """``tree_axis`` (the C walk's shortcut ``t_i <= c``) names a split's axis only when the row is
    exactly the unit vector e_i; any other row, however close, is summed in full."""
    from uqh_empc.runtime import ControllerTable

    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        d = table.arrays["tree_hp"][:, :-1]
        axes = table.tree_axes()
        unit = np.array([np.array_equal(row, np.eye(row.size)[int(np.argmax(row))]) for row in d])
        np.testing.assert_array_equal(axes >= 0, unit)
        assert np.all(d[np.flatnonzero(unit), axes[unit]] == 1.0)
    table = table_set.controller("attitude", 1)
    hp = np.array(table.arrays["tree_hp"], dtype=np.float64)
    assert hp.shape[0] >= 5
    n = table.n_theta
    e = np.eye(n)
    hp[:5, :n] = [2.0 * e[3], e[2] + 1e-300 * e[5], -e[1], e[4], np.zeros(n)]
    edited = ControllerTable(loop="attitude", mode=1, arrays={**table.arrays, "tree_hp": hp},
                             box_tolerance=table.box_tolerance, file=table.file, list_tolerance=table.list_tolerance)  # fmt: skip
    np.testing.assert_array_equal(edited.tree_axes()[:5], [-1, -1, -1, 4, -1])
