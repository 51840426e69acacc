"""The table-set format: exact round trip, determinism, evaluation rules."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uqh_empc.runtime import Status, load_tables
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.tables import npz_bytes


def test_npz_is_deterministic_and_exact(synthetic_set):
    path, arrays = synthetic_set
    a = arrays["attitude-1"]
    assert npz_bytes(a) == npz_bytes({k: v.copy() for k, v in a.items()})
    with np.load(path / "attitude-1.npz", allow_pickle=False) as data:
        assert list(data.files) == list(fmt.ARRAYS)
        for name in fmt.ARRAYS:
            assert np.array_equal(data[name], a[name]) and data[name].dtype == np.dtype(fmt.ARRAYS[name][0])


def test_manifest_is_sorted_json_with_checksum(synthetic_set):
    path, _ = synthetic_set
    text = (path / fmt.MANIFEST).read_text()
    manifest = json.loads(text)
    assert text == json.dumps(manifest, sort_keys=True, indent=1, ensure_ascii=True) + "\n"
    ts = load_tables(path)
    assert ts.sha256 == manifest["checksum"] and len(ts.sha256) == 64
    assert [c["file"] for c in manifest["controllers"]] == ["attitude-1.npz", "altitude-1.npz"]


def test_evaluation_follows_the_tree_and_the_laws(synthetic_set):
    path, arrays = synthetic_set
    ts = load_tables(path)
    a = arrays["altitude-1"]
    rng = np.random.default_rng(1)
    theta = rng.uniform(a["theta_lo"], a["theta_hi"], size=(1000, 5))
    t = (theta - a["center"]) * a["inv_scale"]
    law = np.where(t[:, 0] <= 0, 0, np.where(t[:, 1] <= 0, 1, 2))  # the leaf, then the list
    expected = np.einsum("pj,pj->p", a["laws"][law, :-1], t) + a["laws"][law, -1]
    ev = ts.evaluate_batch("altitude", 1, theta)
    assert np.all(ev.status == Status.OK)
    np.testing.assert_allclose(ev.du0[:, 0], expected, rtol=1e-13, atol=1e-13)
    assert np.array_equal(ev.law, law)
    # one parameter through the law-source protocol
    du0, status, idx = ts.evaluate("altitude", 1, theta[0])
    assert status == Status.OK and idx == law[0]
    np.testing.assert_allclose(du0[0], expected[0], rtol=1e-13)
    # the sequential reference agrees away from the facets
    away = (np.abs(t[:, 0]) > 1e-6) & (np.abs(t[:, 1]) > 1e-6)
    assert np.array_equal(ts.controller("altitude", 1).locate_regions(theta[away]), law[away])


def test_status_codes_outside_box_and_non_finite(synthetic_set):
    path, arrays = synthetic_set
    ts = load_tables(path)
    a = arrays["attitude-1"]
    inside = (a["theta_lo"] + a["theta_hi"]) / 2
    outside = inside.copy()
    outside[3] = a["theta_hi"][3] + 1.0
    bad = inside.copy()
    bad[0] = np.nan
    ev = ts.evaluate_batch("attitude", 1, np.vstack([inside, outside, bad, np.full(12, np.inf)]))
    assert ev.status.tolist() == [Status.OK, Status.OUTSIDE_BOX, Status.NON_FINITE, Status.NON_FINITE]
    assert np.all(np.isfinite(ev.du0[0])) and np.all(np.isnan(ev.du0[1:]))
    assert ev.law.tolist()[1:] == [-1, -1, -1]
    # the box edge itself is inside (within the box tolerance)
    assert ts.evaluate_batch("attitude", 1, a["theta_hi"][None, :]).status[0] == Status.OK


def test_theta_of_the_wrong_length_is_a_clear_error(synthetic_set):
    path, _ = synthetic_set
    ts = load_tables(path)
    with pytest.raises(ValueError, match=r"theta must have shape \(12,\)"):
        ts.first_move("attitude", 1, np.zeros(11))
    with pytest.raises(KeyError, match="no controller attitude-5"):
        ts.first_move("attitude", 5, np.zeros(12))


@pytest.mark.parametrize("native", [True, False])
def test_complex_string_boolean_and_object_input_is_refused(synthetic_set, native, monkeypatch):
    """Issue 26: non-real theta is a TypeError naming theta on every path (never a silently
    truncated imaginary part or a parsed string), with the native runtime and without it."""
    from uqh_empc.runtime import native as native_module

    if not native:
        monkeypatch.setenv(native_module.ENV_SWITCH, "0")
        native_module._reset()
    try:
        ts = load_tables(synthetic_set[0])
        zero = np.zeros(12)
        bad = [zero + 0j, zero + 1j, zero.astype(str), ["0.0"] * 12, np.array([0.0] * 11 + [None], dtype=object),
               np.zeros(12, dtype=bool), np.zeros((3, 12), dtype=complex)]  # fmt: skip
        for theta in bad:
            for call in (lambda: ts.first_move("attitude", 1, theta), lambda: ts.evaluate("attitude", 1, theta),
                         lambda: ts.controller("attitude", 1).evaluate(theta)):  # fmt: skip
                with pytest.raises(TypeError, match="theta must be an array of real numbers"):
                    call()
        # integers, float32 and lists of floats are real numbers
        for theta in (np.zeros(12, dtype=np.int64), np.zeros(12, dtype=np.float32), [0.0] * 12):
            assert np.array_equal(ts.first_move("attitude", 1, theta), ts.first_move("attitude", 1, zero))
    finally:
        native_module._reset()


def test_mode_model_and_config_come_back(synthetic_set):
    path, arrays = synthetic_set
    ts = load_tables(path)
    model = ts.mode_model("altitude", 1)
    assert np.array_equal(model.B_d, arrays["altitude-1"]["B_d"])
    import uqh_empc

    assert ts.config == uqh_empc.seed_config()
