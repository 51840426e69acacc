"""Hardening (issue 7): bad arguments, fuzzed table files, non-finite and huge inputs, a killed build worker.

This docstring is the map of the whole deliverable: what this module tests, and where the rest is tested.

1. Every CLI command on bad arguments: exit status 2, exactly one line on stderr, no traceback.
   Here: ``test_cli_bad_argument`` over :data:`CLI_CASES` (build-tables: a --config that is a directory,
   empty, only comments, not UTF-8, a table file, a value of the wrong type; an --out that is a file or
   below a file; --jobs / --check-samples negative, fractional or words; dask:// without a port;
   --complete on a file or a directory without a manifest; a flag without its value. info, export-c,
   verify, simulate: a --tables that is a text file, a table file, an empty directory, a directory
   without a manifest, a manifest without its data files. verify: fractional --samples, a word as
   --seed, a malformed --controller. simulate: a table set of another configuration, a fractional
   --seed, --all with --seed, a --csv / --plot that is a directory or below a file, an unknown plot
   format. An unknown command.) Checked by hand only: ``--executor dask://HOST:PORT`` with nobody
   listening (one line, exit 2, after the 10 s connection timeout: too slow for the suite).
   Covered elsewhere:
   - build-tables: unknown key, p < m and TOML syntax in --config; a missing --config file; --jobs 0;
     an unknown --executor; --complete without a set and with --force; an --out holding other content:
     tests/build_tables/test_build_tables_cli.py (test_bad_config_is_one_line_exit_2,
     test_bad_flags_are_one_line_exit_2, test_complete_needs_an_existing_set_and_excludes_force,
     test_refuses_a_directory_with_other_content_unless_forced).
   - info: a missing --tables: tests/build_tables/test_build_tables_cli.py::test_info_prints_the_table_and_refuses_a_missing_set.
   - export-c: a missing --tables, a directory that is not a set, a bad --precision, no --out, an --out
     that is a file, unwritable or below a file: tests/runtime/test_export_c.py (test_cli_user_errors,
     test_cli_unwritable_out_as_root).
   - verify: a missing --tables, a file, a directory that is not a set; --samples 0, -5, abc; an
     unknown --oracle / --referee; --seed -1; an absent --controller:
     tests/verify/test_verify_cli.py::test_bad_input_is_one_line_exit_2.
   - simulate: an unknown --scenario, --seed -3 / one, no --scenario, an unknown --controller, --all
     with --scenario / --csv, a missing or unloadable --tables, an unknown option, a manifest of the
     seed set without its data files: tests/uqh_empc/test_sim_cli.py (test_bad_inputs,
     test_missing_table_set, test_unloadable_table_set, test_unknown_option_is_one_line,
     test_an_incomplete_table_set_says_how_to_complete_it).
   The Python API (a ValueError / TypeError naming the argument; KeyError naming an absent controller):
   - Here: ``test_table_set_bad_arguments`` (an unknown loop or mode, a mode that is no integer (True included), theta
     of another loop's length, not numbers, ragged, 3-d, a batch of the wrong width; through
     ``first_move``, ``evaluate`` and ``evaluate_batch``), ``test_measurement_of_the_wrong_length``.
   - Covered elsewhere: theta of the wrong length: tests/tables/test_tables_format.py::
     test_theta_of_the_wrong_length_is_a_clear_error, tests/runtime/test_native.py::test_single_call_semantics;
     ``OnlineMPC.first_move`` with theta of the wrong length or shape, non-finite or not numbers:
     tests/uqh_empc/test_quad_online.py (test_bad_theta, test_bad_theta_type); ``Controller.step``
     with a tuple, a Measurement field that is no number, a non-finite reference:
     tests/runtime/test_controller_step.py::test_protocol_and_type_checks.

2. The table loader under fuzzed files: it refuses (``TableError``), never raises anything else, never
   returns a table that differs from what was written.
   Here: ``test_fuzzed_truncation_or_extension_is_refused`` (hypothesis: any file, any length),
   ``test_fuzzed_manifest_schema_change`` (hypothesis: a key of the manifest, of a controller entry,
   of its counts or of the runtime settings deleted or replaced by any JSON value, with a valid
   checksum: refused, or loaded exactly as written and usable by ``info``),
   ``test_fuzzed_data_file_with_a_valid_sha256`` (hypothesis: byte flips and cuts of a data file whose
   sha256 and size the manifest records), ``test_manifest_schema_changes``,
   ``test_manifest_with_a_non_finite_constant_is_refused`` and ``test_data_file_schema_changes`` (the
   cases the fuzzing found, and the format rules), ``test_a_fortran_ordered_archive_loads_as_written``
   (the control case: the same arrays in another layout load as written).
   Covered elsewhere: tests/tables/test_tables_integrity.py (hypothesis byte flips of a data file and
   of the manifest: test_fuzzed_byte_flip_is_refused; a truncated and a missing data file; a schema
   bump; an edited manifest; not JSON; a wrong dtype; out-of-range indices, a cycle, non-finite values:
   test_inconsistent_arrays_are_refused).

3. The runtime under NaN, +-inf and huge values: a status, never a non-finite command, on the native
   (C) and the numpy evaluator.
   Here: ``test_first_move_under_non_finite_and_huge_parameters`` (every component of every controller,
   one parameter and a batch), ``test_controller_under_non_finite_and_huge_measurements`` (every field,
   a real table set), ``test_an_overflowing_estimate_is_a_status``.
   Covered elsewhere: tests/runtime/test_native.py::test_native_equals_numpy_in_process (NaN, -inf and
   outside the box, native = numpy); tests/runtime/test_c_evaluate.py::test_double_at_box_faces_and_non_finite
   (the C evaluator through its shim); tests/tables/test_tables_format.py (batch statuses);
   tests/runtime/test_controller_step.py (test_non_finite_measurement_holds_the_input,
   test_non_finite_first_measurement, test_refused_law_holds_the_loop_input,
   test_non_finite_first_move_is_a_bad_table: the controller on a numpy law source).

4. The build under a killed worker: no partial set.
   Here: ``test_a_killed_worker_leaves_no_partial_set`` (SIGKILL of a pool worker: exit 1, one line, no
   set and no temporary directory; a previous set stays whole).
   Covered elsewhere: tests/build_tables/test_build_tables_cli.py::test_a_killed_build_leaves_the_previous_set_intact
   (SIGTERM of the main process); tests/tables/test_tables_integrity.py
   (test_replacing_a_set_is_atomic_and_an_interrupted_write_keeps_the_old_one,
   test_a_replacement_cut_between_its_renames_is_recovered).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from uqh_empc import cli, load_config
from uqh_empc.runtime import Controller, Measurement, Status, TableError, load_tables
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.tables import manifest_checksum

SMALL = Path(__file__).resolve().parents[1] / "build_tables" / "small.toml"
"""The small configuration of the build tests: attitude-1, altitude-1, altitude-2, built in about a second."""

CLI = [sys.executable, "-m", "uqh_empc.cli"]
MAX = float(np.finfo(np.float64).max)
BAD_VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300, MAX, -MAX)
"""Non-finite and huge inputs of the runtime tests."""

FUZZ = settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
OVERFLOW_WARNINGS = (
    "ignore:overflow encountered:RuntimeWarning",
    "ignore:invalid value encountered:RuntimeWarning",
)
"""Huge inputs overflow in the normalisation and the Kalman filters (numpy warns; the runtime reports a status)."""


@pytest.fixture(scope="module")
def small_set(tmp_path_factory) -> Path:
    """The small configuration's table set (no equivalence check: the runtime is what is tested here)."""
    from uqh_empc.build import BuildSettings, build_table_set

    path, _ = build_table_set(load_config(SMALL), tmp_path_factory.mktemp("hardening") / "small",
                              BuildSettings(check_samples=0))  # fmt: skip
    return path


def _arrays(path: Path) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    for file in sorted(path.glob("*.npz")):
        with np.load(file, allow_pickle=False) as data:
            out[file.stem] = {k: np.array(data[k]) for k in data.files}
    return out


@pytest.fixture(scope="module")
def small_arrays(small_set) -> dict[str, dict[str, np.ndarray]]:
    return _arrays(small_set)


# ---------------------------------------------------------------------------------------------
# 1. the CLI on bad arguments


@pytest.fixture
def junk(tmp_path, small_set) -> Path:
    """A directory of wrong inputs: text, TOML and table files, directories that are not table sets."""
    (tmp_path / "text.txt").write_text("not a table set\n")
    (tmp_path / "empty.toml").write_bytes(b"")
    (tmp_path / "comments.toml").write_text("# nothing is set here\n\n")
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00\x01")
    (tmp_path / "badtype.toml").write_text('[attitude]\np = "three"\n')
    (tmp_path / "cfgdir").mkdir()
    (tmp_path / "emptydir").mkdir()
    (tmp_path / "notaset").mkdir()
    (tmp_path / "notaset" / "readme.txt").write_text("hello\n")
    shutil.copyfile(small_set / "attitude-1.npz", tmp_path / "table.npz")
    (tmp_path / "manifest-only").mkdir()
    shutil.copyfile(small_set / fmt.MANIFEST, tmp_path / "manifest-only" / fmt.MANIFEST)
    return tmp_path


S = str(SMALL)
ONLINE_S5 = ["simulate", "--scenario", "S5-lit", "--controller", "online"]

# (id, argv with {j} = the junk directory and {set} = the small table set, words of the one error line)
# build-tables cases that would pass the config check point --out at a directory with other content
# ({j}/notaset), so that a regression fails in a second instead of building a table set.
CLI_CASES = [
    ("build-config-is-a-directory", ["build-tables", "--config", "{j}/cfgdir", "--out", "{j}/notaset"], ["cfgdir", "cannot read"]),
    ("build-config-empty", ["build-tables", "--config", "{j}/empty.toml", "--out", "{j}/notaset"], ["--config", "empty.toml", "sets no keys"]),
    ("build-config-only-comments", ["build-tables", "--config", "{j}/comments.toml", "--out", "{j}/notaset"], ["--config", "comments.toml", "sets no keys"]),
    ("build-config-not-utf8", ["build-tables", "--config", "{j}/binary.toml", "--out", "{j}/notaset"], ["binary.toml", "not UTF-8"]),
    ("build-config-is-a-table-file", ["build-tables", "--config", "{j}/table.npz", "--out", "{j}/notaset"], ["table.npz", "not UTF-8"]),
    ("build-config-wrong-type", ["build-tables", "--config", "{j}/badtype.toml", "--out", "{j}/notaset"], ["badtype.toml", "attitude.p", "integer"]),
    ("build-out-is-a-file", ["build-tables", "--config", S, "--out", "{j}/text.txt"], ["text.txt", "not a directory"]),
    ("build-out-below-a-file", ["build-tables", "--config", S, "--out", "{j}/text.txt/set", "--check-samples", "0", "--jobs", "1"],
     ["--out", "text.txt", "not a directory"]),
    ("build-jobs-negative", ["build-tables", "--config", S, "--out", "{j}/notaset", "--jobs", "-2"], ["--jobs", "'-2'"]),
    ("build-jobs-fraction", ["build-tables", "--config", S, "--out", "{j}/notaset", "--jobs", "1.5"], ["--jobs", "'1.5'"]),
    ("build-jobs-word", ["build-tables", "--config", S, "--out", "{j}/notaset", "--jobs", "two"], ["--jobs", "'two'"]),
    ("build-check-samples-negative", ["build-tables", "--config", S, "--out", "{j}/notaset", "--check-samples", "-1"], ["--check-samples", "'-1'"]),
    ("build-check-samples-word", ["build-tables", "--config", S, "--out", "{j}/notaset", "--check-samples", "abc"], ["--check-samples", "'abc'"]),
    ("build-dask-without-port", ["build-tables", "--config", S, "--out", "{j}/new", "--check-samples", "0", "--executor", "dask://nohost"],
     ["--executor", "dask://nohost"]),
    ("build-complete-on-a-file", ["build-tables", "--config", S, "--out", "{j}/text.txt", "--complete"], ["--complete", "text.txt"]),
    ("build-complete-not-a-set", ["build-tables", "--config", S, "--out", "{j}/notaset", "--complete"], ["--complete", "manifest.json", "missing"]),
    ("build-flag-without-value", ["build-tables", "--jobs"], ["--jobs", "expected one argument"]),
    ("info-tables-is-a-text-file", ["info", "--tables", "{j}/text.txt"], ["text.txt", "not a table set directory"]),
    ("info-tables-is-a-table-file", ["info", "--tables", "{j}/table.npz"], ["table.npz", "not a table set directory"]),
    ("info-tables-empty-directory", ["info", "--tables", "{j}/emptydir"], ["manifest.json", "missing"]),
    ("info-tables-without-manifest", ["info", "--tables", "{j}/notaset"], ["manifest.json", "missing"]),
    ("info-tables-without-data-files", ["info", "--tables", "{j}/manifest-only"], ["attitude-1.npz", "missing"]),
    ("info-unknown-option", ["info", "--bogus"], ["--bogus"]),
    ("export-tables-is-a-text-file", ["export-c", "--tables", "{j}/text.txt", "--out", "{j}/c"], ["text.txt", "not a table set directory"]),
    ("export-tables-is-a-table-file", ["export-c", "--tables", "{j}/table.npz", "--out", "{j}/c"], ["table.npz", "not a table set directory"]),
    ("export-tables-without-data-files", ["export-c", "--tables", "{j}/manifest-only", "--out", "{j}/c"], ["attitude-1.npz", "missing"]),
    ("verify-tables-is-a-table-file", ["verify", "--tables", "{j}/table.npz"], ["--tables", "table.npz", "not a table set directory"]),
    ("verify-tables-empty-directory", ["verify", "--tables", "{j}/emptydir"], ["--tables", "manifest.json", "missing"]),
    ("verify-tables-without-data-files", ["verify", "--tables", "{j}/manifest-only"], ["--tables", "attitude-1.npz", "missing"]),
    ("verify-samples-fraction", ["verify", "--tables", "{set}", "--samples", "1.5"], ["--samples", "'1.5'"]),
    ("verify-seed-word", ["verify", "--tables", "{set}", "--seed", "x"], ["--seed", "'x'"]),
    ("verify-controller-malformed", ["verify", "--tables", "{set}", "--controller", "yaw"], ["--controller", "'yaw'", "attitude-1"]),
    ("simulate-tables-is-a-text-file", ["simulate", "--scenario", "S1", "--tables", "{j}/text.txt"], ["text.txt", "not a directory"]),
    ("simulate-tables-is-a-table-file", ["simulate", "--scenario", "S1", "--tables", "{j}/table.npz"], ["table.npz", "not a directory"]),
    ("simulate-tables-empty-directory", ["simulate", "--scenario", "S1", "--tables", "{j}/emptydir"], ["emptydir", "manifest.json", "missing"]),
    ("simulate-tables-without-manifest", ["simulate", "--scenario", "S1", "--tables", "{j}/notaset"], ["notaset", "manifest.json", "missing"]),
    ("simulate-tables-of-another-config", ["simulate", "--scenario", "S1", "--tables", "{set}"], ["S1", "another configuration"]),
    ("simulate-seed-fraction", [*ONLINE_S5, "--seed", "1.5"], ["--seed", "'1.5'"]),
    ("simulate-all-with-seed", ["simulate", "--all", "--seed", "3"], ["--seed", "--all"]),
    ("simulate-csv-below-a-file", [*ONLINE_S5, "--csv", "{j}/text.txt/run.csv"], ["--csv", "text.txt", "not a directory"]),
    ("simulate-csv-is-a-directory", [*ONLINE_S5, "--csv", "{j}/emptydir"], ["--csv", "emptydir", "is a directory"]),
    ("simulate-plot-is-a-directory", [*ONLINE_S5, "--plot", "{j}/emptydir"], ["--plot", "emptydir", "is a directory"]),
    ("simulate-plot-below-a-file", [*ONLINE_S5, "--plot", "{j}/text.txt/fig.png"], ["--plot", "text.txt", "not a directory"]),
    ("simulate-plot-unknown-format", [*ONLINE_S5, "--plot", "{j}/fig.xyz"], ["--plot", "fig.xyz", "'xyz' is not supported"]),
    ("unknown-command", ["frobnicate"], ["frobnicate", "invalid choice"]),
]  # fmt: skip


@pytest.mark.parametrize(("argv", "needles"), [pytest.param(a, n, id=i) for i, a, n in CLI_CASES])
def test_cli_bad_argument(junk, small_set, capsys, argv, needles):
    argv = [a.format(j=junk, set=small_set) for a in argv]
    try:
        code = cli.main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    out, err = capsys.readouterr()
    assert code == cli.EXIT_USAGE, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("uqh-empc"), lines[0]
    for needle in needles:
        assert needle in lines[0], lines[0]
    assert out == ""
    assert not (junk / "emptydir.png").exists()  # matplotlib appends .png to a path without a suffix


# ---------------------------------------------------------------------------------------------
# 1. the Python API on bad arguments

THETA12 = np.zeros(12)


@pytest.mark.parametrize("method", ["first_move", "evaluate", "evaluate_batch"])
@pytest.mark.parametrize(
    ("loop", "mode", "theta", "error", "match"),
    [
        pytest.param("yaw", 1, THETA12, KeyError, r"no controller yaw-1 in .* \(it has attitude-1, altitude-1, altitude-2\)", id="unknown-loop"),
        pytest.param("attitude", 2, THETA12, KeyError, "no controller attitude-2", id="absent-mode"),
        pytest.param("attitude", 1.5, THETA12, TypeError, r"mode must be an integer; got 1\.5", id="fractional-mode"),
        pytest.param("attitude", "1", THETA12, TypeError, "mode must be an integer; got '1'", id="mode-as-text"),
        pytest.param("attitude", None, THETA12, TypeError, "mode must be an integer; got None", id="mode-none"),
        pytest.param("attitude", True, THETA12, TypeError, "mode must be an integer; got True", id="mode-bool"),
        pytest.param("altitude", 1, THETA12, ValueError, r"theta must have shape \(5,\)", id="attitude-theta-to-altitude"),
        pytest.param("attitude", 1, np.zeros(5), ValueError, r"theta must have shape \(12,\)", id="altitude-theta-to-attitude"),
        pytest.param("attitude", 1, "abc", TypeError, "theta must be an array of real numbers; got str", id="theta-text"),
        pytest.param("attitude", 1, [[0.0] * 12, [0.0] * 11], TypeError, "theta must be an array of real numbers", id="theta-ragged"),
        pytest.param("attitude", 1, [object()] * 12, TypeError, "theta must be an array of real numbers", id="theta-objects"),
        pytest.param("attitude", 1, np.zeros((2, 11)), ValueError, r"theta must have shape \(12,\)", id="batch-wrong-width"),
        pytest.param("attitude", 1, np.zeros((2, 2, 12)), ValueError, r"theta must have shape \(12,\)", id="theta-3d"),
    ],
)  # fmt: skip
def test_table_set_bad_arguments(small_set, method, loop, mode, theta, error, match):
    table_set = load_tables(small_set)
    with pytest.raises(error, match=match):
        getattr(table_set, method)(loop, mode, theta)


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "match"),
    [
        pytest.param((0.0,) * 6, {}, TypeError, "z_accel", id="six-values"),
        pytest.param((0.0,) * 9, {}, TypeError, "positional argument", id="nine-values"),
        pytest.param((np.zeros(3),) + (0.0,) * 6, {}, TypeError, "Measurement.phi must be a real number; got ndarray", id="vector-field"),
        pytest.param((0.0,) * 7, {"sonar": [1.0, 2.0]}, TypeError, "Measurement.sonar must be a real number; got list", id="vector-sonar"),
    ],
)  # fmt: skip
def test_measurement_of_the_wrong_length(small_set, args, kwargs, error, match):
    with pytest.raises(error, match=match):
        Measurement(*args, **kwargs)
    controller = Controller(load_tables(small_set))
    with pytest.raises(TypeError, match="measurement must be a Measurement; got ndarray"):
        controller.step(np.zeros(8))


# ---------------------------------------------------------------------------------------------
# 2. the table loader under fuzzed files


def _copy(source: Path) -> tuple[tempfile.TemporaryDirectory, Path]:
    holder = tempfile.TemporaryDirectory(prefix="uqh-hardening-")
    target = Path(holder.name) / "set"
    shutil.copytree(source, target)
    return holder, target


def _record(path: Path, name: str, blob: bytes, manifest: dict) -> None:
    """Write data file ``name`` and record its size and sha256 (and the checksum) in ``manifest``."""
    (path / name).write_bytes(blob)
    for entry in manifest["controllers"]:
        if entry["file"] == name:
            entry["bytes"], entry["sha256"] = len(blob), hashlib.sha256(blob).hexdigest()
    manifest["checksum"] = manifest_checksum(manifest)
    (path / fmt.MANIFEST).write_text(fmt.json_text(manifest))


def _loads_as_written(path: Path, manifest: dict, arrays: dict[str, dict[str, np.ndarray]]):
    """Load ``path``: either a TableError, or exactly ``manifest`` and ``arrays`` (and ``info`` can show it)."""
    from uqh_empc.commands.info import rows

    try:
        table_set = load_tables(path)
    except TableError:
        return None
    assert table_set.manifest == manifest
    assert {f"{loop}-{mode}" for loop, mode in table_set.controllers} <= set(arrays)
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        expected = arrays[f"{loop}-{mode}"]
        assert set(table.arrays) == set(expected)
        for name, value in expected.items():
            assert table.arrays[name].dtype == value.dtype and np.array_equal(table.arrays[name], value), name
    assert len(rows(table_set)) == len(table_set.controllers)
    return table_set


@FUZZ
@given(which=st.sampled_from([fmt.MANIFEST, "attitude-1.npz", "altitude-1.npz", "altitude-2.npz"]),
       cut=st.floats(min_value=0.0, max_value=1.0, exclude_max=True), extra=st.binary(max_size=64))  # fmt: skip
def test_fuzzed_truncation_or_extension_is_refused(small_set, which, cut, extra):
    holder, path = _copy(small_set)
    with holder:
        blob = (path / which).read_bytes()
        changed = blob[: int(cut * len(blob))] + extra
        if changed == blob:
            return
        (path / which).write_bytes(changed)
        with pytest.raises(TableError) as info:
            load_tables(path)
        assert which in str(info.value)


_JSON = st.recursive(
    st.none() | st.booleans() | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)  # fmt: skip


@FUZZ
@given(data=st.data())
def test_fuzzed_manifest_schema_change(small_set, small_arrays, data):
    """A manifest changed in its structure, with a valid checksum: refused, or loaded exactly as written."""
    holder, path = _copy(small_set)
    with holder:
        manifest = json.loads((path / fmt.MANIFEST).read_text())
        i = data.draw(st.integers(0, len(manifest["controllers"]) - 1), label="controller")
        where = data.draw(st.sampled_from(["top", "controller", "counts", "runtime", "config", "drop"]), label="where")
        node = {"top": manifest, "controller": manifest["controllers"][i], "counts": manifest["controllers"][i]["counts"],
                "runtime": manifest["runtime"], "config": manifest["config"]["attitude"]}.get(where)  # fmt: skip
        if node is None:
            del manifest["controllers"][i]
        else:
            keys = sorted(k for k in node if k != "checksum") + ["new_key"]
            key = data.draw(st.sampled_from(keys), label="key")
            if key in node and data.draw(st.booleans(), label="delete"):
                del node[key]
            else:
                node[key] = data.draw(_JSON, label="value")
        manifest["checksum"] = manifest_checksum(manifest)
        (path / fmt.MANIFEST).write_text(fmt.json_text(manifest))
        _loads_as_written(path, manifest, small_arrays)


@FUZZ
@given(which=st.sampled_from(["attitude-1.npz", "altitude-1.npz"]), flips=st.lists(st.tuples(st.integers(min_value=0),
       st.integers(0, 7)), min_size=1, max_size=4), cut=st.none() | st.floats(0.0, 1.0, exclude_max=True))  # fmt: skip
def test_fuzzed_data_file_with_a_valid_sha256(small_set, which, flips, cut):
    """A changed data file whose size and sha256 the manifest records: refused, or loaded and usable."""
    holder, path = _copy(small_set)
    with holder:
        blob = bytearray((path / which).read_bytes())
        for offset, bit in flips:
            blob[offset % len(blob)] ^= 1 << bit
        blob = bytes(blob) if cut is None else bytes(blob[: int(cut * len(blob))])
        _record(path, which, blob, json.loads((path / fmt.MANIFEST).read_text()))
        try:
            table_set = load_tables(path)
        except TableError as exc:
            assert which in str(exc)
            return
        loop, mode = which[:-4].split("-")
        table = table_set.controller(loop, int(mode))
        theta = np.random.default_rng(0).uniform(table.arrays["theta_lo"], table.arrays["theta_hi"], (64, table.n_theta))
        ev = table.evaluate(theta)
        assert set(np.unique(ev.status)) <= {int(s) for s in Status}
        du0, status, _ = table_set.evaluate(loop, int(mode), theta[0])
        assert isinstance(status, Status)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        pytest.param(lambda m: m["controllers"][0].update(bytes="31212"), "controllers\\[0\\] needs an integer bytes", id="bytes-text"),
        pytest.param(lambda m: m["controllers"][0].update(bytes=None), "controllers\\[0\\] needs an integer bytes", id="bytes-null"),
        pytest.param(lambda m: m["controllers"][0].update(bytes=[1]), "controllers\\[0\\] needs an integer bytes", id="bytes-list"),
        pytest.param(lambda m: m["controllers"][0].update(sha256=5), "a string sha256", id="sha256-number"),
        pytest.param(lambda m: m["controllers"][0].update(mode=True), "invalid loop, mode or file name", id="mode-bool"),
        pytest.param(lambda m: m["controllers"][1].pop("counts"), "controllers\\[1\\].counts must hold", id="counts-missing"),
        pytest.param(lambda m: m["controllers"][1]["counts"].update(regions="77"), "controllers\\[1\\].counts", id="counts-text"),
        pytest.param(lambda m: m["controllers"][0]["counts"].update(laws=3), "controllers\\[0\\].counts", id="laws-not-a-list"),
        pytest.param(lambda m: m.update(controllers={}), "controllers must be a non-empty list", id="controllers-object"),
        pytest.param(lambda m: m["controllers"].append(copy.deepcopy(m["controllers"][0])), "listed twice", id="duplicate"),
    ],
)  # fmt: skip
def test_manifest_schema_changes(small_set, tmp_path, capsys, edit, match):
    """Manifests of another structure, with a valid checksum. Found by the fuzzing: ``bytes`` of the
    wrong type raised ValueError/TypeError from ``int()``; bad ``counts`` passed the loader and crashed
    ``uqh-empc info`` with a KeyError/TypeError. The other cases were refused already (kept as rules)."""
    path = shutil.copytree(small_set, tmp_path / "set")
    manifest = json.loads((path / fmt.MANIFEST).read_text())
    edit(manifest)
    manifest["checksum"] = manifest_checksum(manifest)
    (path / fmt.MANIFEST).write_text(fmt.json_text(manifest))
    with pytest.raises(TableError, match=match):
        load_tables(path)
    assert cli.main(["info", "--tables", str(path)]) == cli.EXIT_USAGE
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and f"{path / fmt.MANIFEST}: controller" in lines[0], lines


@pytest.mark.parametrize("schema", [2.0, True, "2"])
def test_manifest_schema_must_be_the_integer(small_set, tmp_path, capsys, schema):
    """A schema of 2.0 (or True, or "2") is not schema 2: JSON keeps the distinction, so the loader does."""
    path = shutil.copytree(small_set, tmp_path / "set")
    manifest = json.loads((path / fmt.MANIFEST).read_text())
    manifest["schema"] = schema
    manifest["checksum"] = manifest_checksum(manifest)
    (path / fmt.MANIFEST).write_text(fmt.json_text(manifest))
    with pytest.raises(TableError, match=f"schema {schema!r} is not the supported schema {fmt.SCHEMA}"):
        load_tables(path)
    assert cli.main(["info", "--tables", str(path)]) == cli.EXIT_USAGE
    assert "is not the supported schema" in capsys.readouterr().err


@pytest.mark.parametrize("constant", ["NaN", "Infinity", "-Infinity"])
@pytest.mark.parametrize("where", ["config", "runtime"])
def test_manifest_with_a_non_finite_constant_is_refused(small_set, tmp_path, constant, where):
    """JSON parsers accept NaN and Infinity; the canonical form cannot hold them (this raised ValueError)."""
    path = shutil.copytree(small_set, tmp_path / "set")
    text = (path / fmt.MANIFEST).read_text()
    key = {"config": '"rho_eps": ', "runtime": '"box_tolerance": '}[where]
    start = text.index(key) + len(key)
    end = min(text.index(",", start), text.index("\n", start))
    (path / fmt.MANIFEST).write_text(text[:start] + constant + text[end:])
    with pytest.raises(TableError, match=re.escape(f"not valid JSON ({constant} is not a JSON number)")):
        load_tables(path)


def _zip(entries, compression=zipfile.ZIP_STORED) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression) as archive:
        for name, data in entries:
            archive.writestr(name, data)
    return buffer.getvalue()


def _npy(array: np.ndarray, **kwargs) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, array, **kwargs)
    return buffer.getvalue()


def _members(arrays: dict[str, np.ndarray]) -> list[tuple[str, bytes]]:
    return [(f"{name}.npy", _npy(value)) for name, value in arrays.items()]


def _huge_shape(arrays):
    """The ``laws`` entry's header claims 10**13 rows (a MemoryError in numpy, before the fix)."""
    out = []
    for name, data in _members(arrays):
        if name == "laws.npy":
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": (10**13, 6)})
            data = header.getvalue() + arrays["laws"].tobytes()
        out.append((name, data))
    return _zip(out)


def _central_directory_patch(offset: int, value: bytes):
    """An archive whose first central-directory record has ``value`` at byte ``offset``."""

    def make(arrays):
        blob = bytearray(_zip(_members(arrays)))
        at = blob.index(b"PK\x01\x02") + offset
        blob[at : at + len(value)] = value
        return bytes(blob)

    return make


@pytest.mark.parametrize(
    ("make", "match"),
    [
        pytest.param(lambda a: _zip(_members(a) + [("extra.npy", _npy(np.zeros(3)))]), r"entries \['extra'\] are not arrays", id="extra-entry"),
        pytest.param(lambda a: _zip([("dir/", b"")] + _members(a)), r"entries \['dir/'\]", id="directory-entry"),
        pytest.param(lambda a: _zip(_members(a) + [("laws.npy", _npy(a["laws"]))]), "stored twice", id="duplicate-entry",
                     marks=pytest.mark.filterwarnings("ignore:Duplicate name:UserWarning")),
        pytest.param(lambda a: _zip(_members(a), zipfile.ZIP_DEFLATED), "compressed entries", id="compressed"),
        pytest.param(lambda a: _npy(a["laws"]), r"not an array archive \(\.npz\)", id="plain-npy"),
        pytest.param(_huge_shape, "not a readable array archive", id="huge-header-shape"),
        pytest.param(_central_directory_patch(8, b"\x01\x00"), "not a readable array archive", id="encrypted-flag"),
        pytest.param(_central_directory_patch(6, b"\x54\x00"), "not a readable array archive", id="zip-version-8.4"),
        pytest.param(lambda a: _zip([(n, _npy(np.array([None] * 3), allow_pickle=True) if n == "center.npy" else d)
                                     for n, d in _members(a)]), "not a readable array archive", id="pickled-objects"),
        pytest.param(lambda a: b"", "not a readable array archive", id="empty-file"),
    ],
)  # fmt: skip
def test_data_file_schema_changes(small_set, small_arrays, tmp_path, make, match):
    """Data files of another structure whose size and sha256 the manifest records. Before the fix the
    extra, directory, duplicate and compressed entries loaded; the plain .npy, the huge header, the
    encryption flag and the zip version raised TypeError, MemoryError, RuntimeError and
    NotImplementedError. Pickled objects and an empty file were refused already (kept as rules)."""
    path = shutil.copytree(small_set, tmp_path / "set")
    blob = make(small_arrays["altitude-1"])
    _record(path, "altitude-1.npz", blob, json.loads((path / fmt.MANIFEST).read_text()))
    with pytest.raises(TableError, match=match) as info:
        load_tables(path)
    assert "altitude-1.npz" in str(info.value)


def test_a_fortran_ordered_archive_loads_as_written(small_set, small_arrays, tmp_path):
    """The control case of the schema changes: another memory order of the same arrays is the same table."""
    path = shutil.copytree(small_set, tmp_path / "set")
    arrays = small_arrays["altitude-1"]
    blob = _zip([(f"{k}.npy", _npy(np.asfortranarray(v))) for k, v in arrays.items()])
    manifest = json.loads((path / fmt.MANIFEST).read_text())
    _record(path, "altitude-1.npz", blob, manifest)
    assert _loads_as_written(path, manifest, small_arrays) is not None


# ---------------------------------------------------------------------------------------------
# 3. the runtime under NaN, +-inf and huge values


@pytest.fixture(params=["native", "numpy"])
def table_set(request, small_set, monkeypatch):
    """The small set, evaluated one parameter at a time by the C runtime or by numpy."""
    from uqh_empc.runtime import native

    if request.param == "native":
        if not native.available():
            pytest.skip(f"native path unavailable: {native.unavailable_reason()}")
    else:
        monkeypatch.setattr(native, "evaluator", lambda table: None)
    return request.param, load_tables(small_set)


def _check_path(kind: str, tables) -> None:
    """The evaluator of every controller that evaluated a parameter is the one the test is about."""
    from uqh_empc.runtime import native

    used = [t.__dict__["_native"] for t in map(lambda c: tables.controller(*c), tables.controllers) if "_native" in t.__dict__]
    assert used, "no parameter went through TableSet.evaluate"
    for evaluator in used:
        assert isinstance(evaluator, native.NativeEvaluator) if kind == "native" else evaluator is None


@pytest.mark.filterwarnings(*OVERFLOW_WARNINGS)
@pytest.mark.parametrize("value", BAD_VALUES, ids=repr)
def test_first_move_under_non_finite_and_huge_parameters(table_set, value):
    kind, table_set = table_set
    expected = Status.NON_FINITE if not math.isfinite(value) else Status.OUTSIDE_BOX
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        center = (table.arrays["theta_lo"] + table.arrays["theta_hi"]) / 2
        du0, status, law = table_set.evaluate(loop, mode, center)
        assert status == Status.OK and np.all(np.isfinite(du0)) and law >= 0  # the control case
        batch = np.tile(center, (table.n_theta, 1))
        for i in range(table.n_theta):
            theta = center.copy()
            theta[i] = value
            batch[i, i] = value
            du0, status, law = table_set.evaluate(loop, mode, theta)
            assert status is expected and law == -1 and du0.shape == (table.n_u,) and np.all(np.isnan(du0)), (loop, mode, i)
            assert np.all(np.isnan(table_set.first_move(loop, mode, theta)))
        ev = table_set.evaluate_batch(loop, mode, batch)
        assert ev.status.tolist() == [int(expected)] * table.n_theta and np.all(ev.law == -1) and np.all(np.isnan(ev.du0))
    _check_path(kind, table_set)


def _level(**values) -> Measurement:
    fields = dict(phi=0.0, theta=0.0, psi=0.0, phi_dot=0.0, theta_dot=0.0, psi_dot=0.0, z_accel=0.0, sonar=1.0)
    fields.update(values)
    return Measurement(**fields)


FIELDS = ("phi", "theta", "psi", "phi_dot", "theta_dot", "psi_dot", "z_accel", "sonar")


@pytest.mark.filterwarnings(*OVERFLOW_WARNINGS)
@pytest.mark.parametrize("altitude", [True, False], ids=["both-loops", "attitude-only"])
@pytest.mark.parametrize("value", BAD_VALUES, ids=repr)
def test_controller_under_non_finite_and_huge_measurements(table_set, value, altitude):
    """Every field at the value, from the first tick and after three good ones: a finite command each tick."""
    kind, table_set = table_set
    for field in FIELDS:
        for start in (0, 3):
            controller = Controller(table_set, altitude=altitude)
            ticks = [_level()] * start + [_level(**{field: value})] * 4 + [_level()] * 4
            for k, m in enumerate(ticks):
                command = controller.step(m)
                assert isinstance(command.status, Status)
                assert command.U.shape == (4,) and np.all(np.isfinite(command.U)), (field, start, k, command.U)
                if start <= k < start + 4 and not math.isfinite(value):
                    assert command.status is Status.NON_FINITE, (field, start, k)
    _check_path(kind, table_set)


@pytest.mark.filterwarnings(*OVERFLOW_WARNINGS)
@pytest.mark.parametrize("field", ["phi_dot", "theta_dot", "psi_dot"])
def test_an_overflowing_estimate_is_a_status(table_set, field):
    """The largest finite rate overflows the attitude filter (this raised ValueError in the mode
    selection or ``math.cos`` before the fix): NON_FINITE, the input held, and a restart."""
    kind, table_set = table_set
    controller = Controller(table_set)
    held = None
    for _ in range(3):
        held = controller.step(_level()).U
    command = controller.step(_level(**{field: MAX}))
    assert command.status is Status.NON_FINITE and np.array_equal(command.U, held)
    statuses = [controller.step(_level()).status for _ in range(4)]
    assert Status.NON_FINITE not in statuses[1:] and statuses[-1].usable, statuses
    assert np.all(np.isfinite(controller.estimate.attitude)) and np.all(np.isfinite(controller.estimate.altitude))
    _check_path(kind, table_set)


# ---------------------------------------------------------------------------------------------
# 4. the build under a killed worker


def _children(pid: int) -> list[int]:
    """The pool workers among a process's children (not multiprocessing's resource tracker, which a
    spawning pool starts too)."""
    try:
        children = [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []

    def tracker(child: int) -> bool:
        try:
            return b"resource_tracker" in Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            return True  # gone already
    return [c for c in children if not tracker(c)]


@pytest.mark.skipif(not Path(f"/proc/{os.getpid()}/task/{os.getpid()}/children").exists(), reason="needs Linux /proc")
@pytest.mark.parametrize("previous", [False, True], ids=["fresh", "replacing"])
def test_a_killed_worker_leaves_no_partial_set(small_set, tmp_path, previous):
    out = tmp_path / "set"
    before = None
    if previous:
        shutil.copytree(small_set, out)
        before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = subprocess.Popen([*CLI, "build-tables", "--config", str(SMALL), "--out", str(out), "--jobs", "2",
                             "--check-samples", "60000"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while len(_children(proc.pid)) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        workers = _children(proc.pid)
        assert len(workers) == 2, "the two pool workers did not start"
        time.sleep(0.5)
        assert proc.poll() is None, "the build ended before a worker could be killed"
        os.kill(workers[0], signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == cli.EXIT_FAILED, stderr
    lines = stderr.strip().splitlines()  # the start line, then the one line of the failure
    assert len(lines) == 2 and lines[0].startswith("uqh-empc build-tables: building "), stderr
    assert lines[1] == "uqh-empc build-tables: a build worker died; no table set was written", stderr
    assert stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == (["set"] if previous else [])  # no temporary sibling
    if previous:
        assert {p.name: p.read_bytes() for p in out.iterdir()} == before
        load_tables(out)


def test_an_os_error_is_one_line_naming_the_file(monkeypatch, capsys):
    import errno

    from uqh_empc.commands import info

    def full_disk(args):
        raise OSError(errno.ENOSPC, "No space left on device", "tables/seed/attitude-6.npz")

    monkeypatch.setattr(info, "run", full_disk)
    assert cli.main(["info"]) == cli.EXIT_FAILED
    err = capsys.readouterr().err
    assert err.strip() == "uqh-empc info: error: No space left on device (tables/seed/attitude-6.npz)"
