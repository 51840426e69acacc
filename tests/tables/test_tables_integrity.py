"""A tampered, truncated or inconsistent table set is refused with a message naming file and check."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import uqh_empc
from uqh_empc.build import BuildSettings, _manifest
from uqh_empc.runtime import TableError, load_tables
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.tables import manifest_checksum
from uqh_empc.tables import npz_bytes, write_table_set

from tables_support import SEED, _FakeBuild, synthetic_arrays


def _rewrite_manifest(path, edit):
    manifest = json.loads((path / fmt.MANIFEST).read_text())
    edit(manifest)
    (path / fmt.MANIFEST).write_text(fmt.json_text(manifest))


def test_missing_directory_and_manifest(tmp_path):
    with pytest.raises(TableError, match="not a table set directory"):
        load_tables(tmp_path / "nowhere")
    with pytest.raises(TableError, match="manifest.json: missing"):
        load_tables(tmp_path)


def test_not_json_and_wrong_schema(synthetic_set):
    path, _ = synthetic_set
    (path / fmt.MANIFEST).write_text("{not json")
    with pytest.raises(TableError, match="manifest.json: not valid JSON"):
        load_tables(path)


def test_schema_change_is_refused(synthetic_set):
    path, _ = synthetic_set

    def bump(m):
        m["schema"] = fmt.SCHEMA + 1
        m["checksum"] = manifest_checksum(m)

    _rewrite_manifest(path, bump)
    with pytest.raises(TableError, match=f"schema {fmt.SCHEMA + 1} is not the supported schema {fmt.SCHEMA}"):
        load_tables(path)


def test_edited_manifest_fails_its_checksum(synthetic_set):
    path, _ = synthetic_set
    _rewrite_manifest(path, lambda m: m["config"]["attitude"].update({"p": 6}))
    with pytest.raises(TableError, match="checksum mismatch"):
        load_tables(path)


def test_truncated_and_missing_data_file(synthetic_set):
    path, _ = synthetic_set
    data = (path / "altitude-1.npz").read_bytes()
    (path / "altitude-1.npz").write_bytes(data[:-100])
    with pytest.raises(TableError, match=r"altitude-1.npz: size .* does not match"):
        load_tables(path)
    (path / "altitude-1.npz").unlink()
    with pytest.raises(TableError, match="altitude-1.npz: missing"):
        load_tables(path)


@pytest.mark.parametrize("key", ["regions", "tree_nodes", "depth_max", "list_length_max", "hyperplanes",
                                 "list_leaves", "tree_leaves", "tree_hyperplanes", "active_sets", "active_rows_max"])
def test_a_rechecksummed_count_that_the_data_contradicts_is_refused(tmp_path, key):
    """Issue 26: a count edited in the manifest (re-checksummed, data unchanged) is checked on load
    (a copy of the committed seed set, whose manifest records every count)."""
    path = tmp_path / "seed"
    shutil.copytree(Path(__file__).resolve().parents[2] / "tables" / "seed", path)
    load_tables(path)  # the copy as committed loads

    def edit(m):
        m["controllers"][0]["counts"][key] += 3
        m["checksum"] = manifest_checksum(m)

    _rewrite_manifest(path, edit)
    with pytest.raises(TableError, match=rf"counts\.{key} = .* is not the data's"):
        load_tables(path)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(offset=st.integers(min_value=0), bit=st.integers(min_value=0, max_value=7), which=st.sampled_from(["data", "manifest"]))
def test_fuzzed_byte_flip_is_refused(synthetic_set, offset, bit, which):
    path, _ = synthetic_set
    target = path / ("attitude-1.npz" if which == "data" else fmt.MANIFEST)
    original = target.read_bytes()
    blob = bytearray(original)
    blob[offset % len(blob)] ^= 1 << bit
    target.write_bytes(bytes(blob))
    try:
        with pytest.raises(TableError):
            load_tables(path)
    finally:
        target.write_bytes(original)
    load_tables(path)  # restored: loads again


def _write(tmp_path, mutate):
    rng = np.random.default_rng(SEED)
    arrays = synthetic_arrays("altitude", rng)
    mutate(arrays)
    build = _FakeBuild("altitude", 1, arrays)
    manifest = _manifest(uqh_empc.seed_config(), BuildSettings(), [build])
    return write_table_set(tmp_path / "bad", manifest, [("altitude-1.npz", npz_bytes(arrays))])


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda a: a.__setitem__("node_next", np.array([0, 0, 1], dtype=np.int32)), "children must follow it"),
        (lambda a: a.__setitem__("node_next", np.array([1, 5, 0], dtype=np.int32)), "leaf references a region out of range"),
        (lambda a: a.__setitem__("node_next", np.array([1, 0, 3], dtype=np.int32)), "list leaf references a list"),
        (lambda a: a.__setitem__("node_hp", np.array([3, -1, -2], dtype=np.int32)), "hyperplane out of range"),
        (lambda a: a.__setitem__("node_hp", np.array([0, -3, -2], dtype=np.int32)), "hyperplane out of range"),
        (lambda a: a.__setitem__("tree_depth", np.zeros(1, dtype=np.int32)), "longer than the recorded depth"),
        (lambda a: a.__setitem__("region_rows", np.array([1, -1, 2, -1, 7], dtype=np.int32)), "region_rows references"),
        (lambda a: a.__setitem__("region_law", np.array([[0], [9], [1]], dtype=np.int32)), "region_law references"),
        (lambda a: a.__setitem__("list_regions", np.array([1, 3], dtype=np.int32)), "list_regions references"),
        (lambda a: a.__setitem__("list_offsets", np.array([0, 0, 2], dtype=np.int64)), "at least one region"),
        (lambda a: a.__setitem__("laws", np.full((3, 6), np.nan)), "non-finite"),
        (lambda a: a.__setitem__("center", np.zeros(4)), "must have shape"),
        (lambda a: a.__setitem__("law_offsets", np.array([0, 1], dtype=np.int64)), "offsets from 0 to 3"),
        (lambda a: a.__setitem__("inv_scale", -np.ones(5)), "inv_scale must be positive"),
    ],
)
def test_inconsistent_arrays_are_refused(tmp_path, mutate, message):
    path = _write(tmp_path, mutate)
    with pytest.raises(TableError, match=message) as info:
        load_tables(path)
    assert "altitude-1.npz" in str(info.value)


def test_wrong_dtype_is_refused(tmp_path, synthetic_set):
    path, arrays = synthetic_set
    a = dict(arrays["altitude-1"])
    blob = bytearray(npz_bytes(a))
    # rewrite the manifest so that the sha256 matches a file whose node_hp is int64
    import io, zipfile  # noqa: E401

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name in fmt.ARRAYS:
            arr = a[name].astype(np.int64) if name == "node_hp" else a[name]
            npy = io.BytesIO()
            np.lib.format.write_array(npy, arr)
            z.writestr(f"{name}.npy", npy.getvalue())
    blob = buf.getvalue()
    (path / "altitude-1.npz").write_bytes(blob)
    import hashlib

    def fix(m):
        for c in m["controllers"]:
            if c["file"] == "altitude-1.npz":
                c["bytes"], c["sha256"] = len(blob), hashlib.sha256(blob).hexdigest()
        m["checksum"] = manifest_checksum(m)

    _rewrite_manifest(path, fix)
    with pytest.raises(TableError, match="array 'node_hp' must be int32"):
        load_tables(path)


def test_replacing_a_set_is_atomic_and_an_interrupted_write_keeps_the_old_one(synthetic_set, monkeypatch):
    path, arrays = synthetic_set
    before = {p.name: p.read_bytes() for p in path.iterdir()}
    import uqh_empc.tables as tables

    real = tables._write_file
    calls = {"n": 0}

    def crash(file, data):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt  # Ctrl-C in the middle of writing the new set
        real(file, data)

    monkeypatch.setattr(tables, "_write_file", crash)
    build = _FakeBuild("altitude", 1, arrays["altitude-1"])
    manifest = _manifest(uqh_empc.seed_config(), BuildSettings(), [build])
    with pytest.raises(KeyboardInterrupt):
        write_table_set(path, manifest, [("altitude-1.npz", npz_bytes(arrays["altitude-1"]))], {"x": 1})
    assert {p.name: p.read_bytes() for p in path.iterdir()} == before
    assert not list(path.parent.glob(".set.tmp-*")) and not list(path.parent.glob(".set.old-*"))
    load_tables(path)


def test_a_replacement_cut_between_its_renames_is_recovered(synthetic_set):
    from uqh_empc.tables import recover_interrupted

    path, _ = synthetic_set
    backup = path.parent / ".set.old-123"
    path.rename(backup)  # the state after the first rename
    (path.parent / ".set.tmp-xyz").mkdir()  # a killed build's leftovers
    recover_interrupted(path)
    assert path.exists() and not backup.exists() and not (path.parent / ".set.tmp-xyz").exists()
    load_tables(path)


def test_output_directory_rules(tmp_path, synthetic_set):
    from uqh_empc.tables import OutputDirectoryError, check_output_directory

    config = uqh_empc.seed_config().to_dict()
    check_output_directory(tmp_path / "new", config, force=False)  # absent: fine
    (tmp_path / "empty").mkdir()
    check_output_directory(tmp_path / "empty", config, force=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(OutputDirectoryError, match="holds other content.*--force"):
        check_output_directory(other, config, force=False)
    check_output_directory(other, config, force=True)
    path, _ = synthetic_set
    check_output_directory(path, config, force=False)  # same configuration: a rebuild
    changed = dict(config, terminal_cost="none")
    with pytest.raises(OutputDirectoryError, match="another configuration"):
        check_output_directory(path, changed, force=False)
    (path / "stray.bin").write_bytes(b"x")
    with pytest.raises(OutputDirectoryError, match="stray.bin"):
        check_output_directory(path, config, force=False)
    shutil.rmtree(other)
