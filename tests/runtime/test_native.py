"""The native fast path of single evaluations (``uqh_empc.runtime.native``): compiled on first
use into a per-user cache, the same results as the numpy path, and a numpy fallback when there
is no compiler or ``UQH_EMPC_NATIVE=0``."""

from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

from crt_support import ROOT, SEED, law_scale, python_env, reference_ordered, sample_box
from uqh_empc.runtime import Status, native

pytestmark = pytest.mark.usefixtures("cc")


def _probe(table_path, env: dict[str, str]) -> dict:
    """Run one evaluation per controller in a fresh interpreter; report the path taken."""
    script = textwrap.dedent(
        f"""
        import json, numpy as np
        from uqh_empc.runtime import load_tables, native
        ts = load_tables({str(table_path)!r})
        out = {{}}
        for loop, mode in ts.controllers:
            t = ts.controller(loop, mode)
            theta = (t.arrays["theta_lo"] + 0.3 * (t.arrays["theta_hi"] - t.arrays["theta_lo"]))
            du0, status, law = ts.evaluate(loop, mode, theta)
            out[f"{{loop}}-{{mode}}"] = [du0.tolist(), int(status), law, ts.first_move(loop, mode, theta).tolist()]
        print(json.dumps({{"available": native.available(), "reason": native.unavailable_reason(),
                          "library": str(native.library_path()), "results": out}}))
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=python_env(**env), timeout=300)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _numpy_results(table_set) -> dict:
    out = {}
    for loop, mode in table_set.controllers:
        t = table_set.controller(loop, mode)
        theta = t.arrays["theta_lo"] + 0.3 * (t.arrays["theta_hi"] - t.arrays["theta_lo"])
        ev = t.evaluate(theta)
        out[f"{loop}-{mode}"] = (ev.du0[0], int(ev.status[0]), int(ev.law[0]))
    return out


def _assert_same(results: dict, expected: dict, table_set) -> None:
    for name, (du0, status, law, first) in results.items():
        e_du0, e_status, e_law = expected[name]
        table = table_set.controller(name.split("-")[0], int(name.split("-")[1]))
        assert status == e_status and law == e_law, name
        np.testing.assert_allclose(du0, e_du0, rtol=0, atol=1e-12 * law_scale(table).max())
        assert du0 == first


def test_compiled_once_into_the_cache(table_set, tmp_path):
    cache = tmp_path / "cache"
    first = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(cache)})
    assert first["available"] and first["reason"] is None
    library = cache / first["library"].rsplit("/", 1)[-1]
    assert library.is_file() and first["library"].startswith(str(cache))
    assert [p.name for p in cache.iterdir()] == [library.name]  # no temporary left behind
    stamp = library.stat().st_mtime_ns
    second = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(cache)})
    assert second["library"] == first["library"] and library.stat().st_mtime_ns == stamp  # reused
    _assert_same(first["results"], _numpy_results(table_set), table_set)


def test_xdg_cache_default(table_set, tmp_path):
    env = {"UQH_EMPC_CACHE_DIR": "", "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    result = _probe(table_set.path, env)
    assert result["available"] and result["library"].startswith(str(tmp_path / "xdg" / "uqh-empc"))


@pytest.mark.parametrize(
    "env, reason",
    [({"UQH_EMPC_NATIVE": "0"}, "disabled by UQH_EMPC_NATIVE"),
     ({"CC": "/nonexistent/cc"}, "no C compiler"),
     ({"CC": "false"}, "failed")],  # fmt: skip
)
def test_numpy_fallback(table_set, tmp_path, env, reason):
    result = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(tmp_path / "cache"), **env})
    assert not result["available"] and reason in result["reason"]
    _assert_same(result["results"], _numpy_results(table_set), table_set)


def test_native_equals_numpy_in_process(table_set):
    """The native path equals the contract's order bit for bit, and the numpy path to rounding."""
    if not native.available():
        pytest.skip(f"native path unavailable: {native.unavailable_reason()}")
    rng = np.random.default_rng(SEED)
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        theta = sample_box(table, rng, 3000)
        theta[:20, 0] = table.arrays["theta_hi"][0] * 3.0  # outside the box
        theta[20:25, 1] = np.nan
        theta[25:30, -1] = -np.inf
        ev = table.evaluate(theta)
        r_ref, d_ref, _, _, margin = reference_ordered(table, theta)
        scale = law_scale(table)
        for p in range(theta.shape[0]):
            du0, status, law = table_set.evaluate(loop, mode, theta[p])
            assert isinstance(status, Status) and status == ev.status[p]
            if status != Status.OK:
                assert law == -1 and np.all(np.isnan(du0)) and r_ref[p] == -int(status)
                continue
            assert law == r_ref[p] and du0.tolist() == d_ref[p].tolist()
            assert law == ev.law[p] or margin[p] <= 1e-12
            if law == ev.law[p]:
                assert np.all(np.abs(du0 - ev.du0[p]) <= 1e-14 * scale)
        assert isinstance(table.__dict__["_native"], native.NativeEvaluator)


def test_batch_goes_through_the_c_runtime_bit_for_bit(table_set, monkeypatch):
    """A batch is one C call with the contract's results; without the native path, the numpy walk."""
    if not native.available():
        pytest.skip(f"native path unavailable: {native.unavailable_reason()}")
    rng = np.random.default_rng(SEED + 1)
    for loop, mode in table_set.controllers:
        table = table_set.controller(loop, mode)
        theta = sample_box(table, rng, 3000)
        theta[:20, 0] = table.arrays["theta_hi"][0] * 3.0  # outside the box
        theta[20:25, 1] = np.nan
        theta[25:30, -1] = np.inf
        ev = table_set.evaluate_batch(loop, mode, theta[:, ::-1][:, ::-1])  # any strides
        r_ref, d_ref, _, _, _ = reference_ordered(table, theta)
        ok = r_ref >= 0
        assert np.array_equal(ev.status[~ok], -r_ref[~ok]) and np.all(ev.status[ok] == Status.OK)
        assert np.array_equal(ev.law[ok], r_ref[ok]) and np.all(ev.law[~ok] == -1)
        assert np.array_equal(ev.du0[ok], d_ref[ok]) and np.all(np.isnan(ev.du0[~ok]))
        assert np.array_equal(table_set.first_move(loop, mode, theta), ev.du0, equal_nan=True)
        # the numpy walk as the fallback: the same statuses and laws (to rounding at boundaries)
        numpy_ev = table.evaluate(theta)
        monkeypatch.setitem(table.__dict__, "_native", None)
        fallback = table_set.evaluate_batch(loop, mode, theta)
        monkeypatch.undo()
        assert np.array_equal(fallback.status, numpy_ev.status) and np.array_equal(fallback.law, numpy_ev.law)
        assert np.array_equal(fallback.status, ev.status)
        assert np.mean(fallback.law[ok] == ev.law[ok]) > 0.999
    with pytest.raises(ValueError, match="theta must have shape"):
        table_set.evaluate_batch(loop, mode, np.zeros((2, table.n_theta + 1)))


def test_single_call_semantics(table_set):
    loop, mode = table_set.controllers[-1]
    table = table_set.controller(loop, mode)
    theta = (table.arrays["theta_lo"] + table.arrays["theta_hi"]) / 2
    a = table_set.first_move(loop, mode, theta)
    a_copy = a.copy()
    a[:] = 99.0  # the result is the caller's own array
    np.testing.assert_array_equal(table_set.first_move(loop, mode, theta), a_copy)
    np.testing.assert_array_equal(table_set.first_move(loop, mode, list(theta)), a_copy)
    np.testing.assert_array_equal(table_set.first_move(loop, mode, theta[::-1][::-1]), a_copy)  # any strides
    batch = table_set.first_move(loop, mode, np.vstack([theta, theta]))
    assert batch.shape == (2, table.n_u)
    with pytest.raises(ValueError, match="theta must have shape"):
        table_set.first_move(loop, mode, theta[:-1])
    with pytest.raises(ValueError, match="theta must have shape"):
        table_set.evaluate(loop, mode, np.zeros((2, table.n_theta)))


def test_threads_share_the_native_evaluator(table_set):
    loop, mode = table_set.controllers[0]
    table = table_set.controller(loop, mode)
    rng = np.random.default_rng(SEED)
    theta = sample_box(table, rng, 400)
    expected = [table_set.first_move(loop, mode, th) for th in theta]
    errors = []

    def work(offset):
        for k in range(2000):
            i = (k * 7 + offset) % theta.shape[0]
            if not np.array_equal(table_set.first_move(loop, mode, theta[i]), expected[i]):
                errors.append(i)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []


def test_sources_found_in_the_editable_install():
    src = native.source_dir()
    assert src is not None and (src / "uqh_empc.c").read_bytes() == (ROOT / "runtime" / "uqh_empc.c").read_bytes()


def test_wheel_carries_the_sources(tmp_path):
    """A wheel holds runtime/uqh_empc.c and .h in uqh_empc/runtime/_c, and the native path uses them."""
    pytest.importorskip("hatchling")
    wheel_dir, target = tmp_path / "wheel", tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", str(ROOT),
                    "-w", str(wheel_dir)], check=True, capture_output=True, timeout=600)  # fmt: skip
    wheel = next(wheel_dir.glob("*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, timeout=600)  # fmt: skip
    script = "from uqh_empc.runtime import native; print(native.source_dir()); print(native.available())"
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=python_env(PYTHONPATH=str(target), UQH_EMPC_CACHE_DIR=str(tmp_path / "cache")))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    where, ok = proc.stdout.split()
    assert where.startswith(str(target)) and where.endswith("_c") and ok == "True"


def test_damaged_cache_entry_is_rebuilt(table_set, tmp_path):
    cache = tmp_path / "cache"
    first = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(cache)})
    library = cache / first["library"].rsplit("/", 1)[-1]
    library.write_bytes(b"not a shared library")
    second = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(cache)})
    assert second["available"] and library.stat().st_size > 1000
    _assert_same(second["results"], _numpy_results(table_set), table_set)


def test_unwritable_cache_falls_back(table_set, tmp_path):
    (tmp_path / "file").write_text("x")
    result = _probe(table_set.path, {"UQH_EMPC_CACHE_DIR": str(tmp_path / "file" / "cache")})
    assert not result["available"]
    _assert_same(result["results"], _numpy_results(table_set), table_set)


def test_a_layout_other_than_the_mirrors_is_refused(monkeypatch):
    """The compiled library reports its descriptor and frame layouts; a ctypes mirror that differs
    (here a frame with one more output) is refused instead of trusted."""

    class Wider(ctypes.Structure):
        _fields_ = [("c", ctypes.c_void_p), ("du0", ctypes.c_double * (native.MAX_OUTPUTS + 1)), ("law", ctypes.c_int64)]

    native._load()  # the mirrors as shipped match
    monkeypatch.setattr(native, "_Frame", Wider)
    with pytest.raises(OSError, match="does not match the ctypes mirrors"):
        native._load()
