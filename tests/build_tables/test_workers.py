"""Build workers run the pinned BLAS kernels, whatever kernels the starting process runs (T-4)."""

from __future__ import annotations

import os

import pytest

from uqh_empc import environment
from uqh_empc.workers import _PinnedPool, worker_pool

VARIABLE = "OPENBLAS_CORETYPE"


def _needs_pin():
    if not environment.pinned_blas_variables():
        pytest.skip("no BLAS pin on this processor (not x86-64 with AVX2 and FMA)")
    if not environment.blas_kernels():
        pytest.skip("numpy and scipy use no OpenBLAS here: nothing to pin")


def test_pool_workers_run_the_pinned_kernels():
    _needs_pin()
    before = os.environ.get(VARIABLE)
    with worker_pool(2) as pool:
        kernels = [pool.submit(environment.blas_kernels).result() for _ in range(4)]
    for k in kernels:
        assert set(k.values()) == {environment.PINNED_BLAS_CORE}, k
    assert os.environ.get(VARIABLE) == before  # the pin does not stay in this process's environment


def test_a_spawned_pool_sets_the_variables_for_its_lifetime_only(monkeypatch):
    """The spawning pool (used where this process runs other kernels) pins even when asked for
    another kernel set than the default pin, and restores a variable the caller had set."""
    _needs_pin()
    monkeypatch.setenv(VARIABLE, "Sandybridge")
    pool = _PinnedPool(1, {VARIABLE: "Haswell"})
    try:
        assert os.environ[VARIABLE] == "Haswell"
        assert set(pool.submit(environment.blas_kernels).result().values()) == {"Haswell"}
        assert pool.submit(environment.runs_pinned_blas).result() is True
    finally:
        pool.shutdown()
    assert os.environ[VARIABLE] == "Sandybridge"


def test_this_process_is_judged_by_its_loaded_kernels(monkeypatch):
    monkeypatch.setattr(environment, "_pinned_core", lambda: "Haswell")
    monkeypatch.setattr(environment, "blas_kernels", lambda: {"numpy": "SkylakeX", "scipy": "Haswell"})
    assert environment.runs_pinned_blas() is False
    monkeypatch.setattr(environment, "blas_kernels", lambda: {"numpy": "Haswell", "scipy": "Haswell"})
    assert environment.runs_pinned_blas() is True
    monkeypatch.setattr(environment, "blas_kernels", dict)  # another BLAS than OpenBLAS: nothing to pin
    assert environment.runs_pinned_blas() is True
    monkeypatch.setattr(environment, "_pinned_core", lambda: None)  # another processor: no pin
    monkeypatch.setattr(environment, "blas_kernels", lambda: {"numpy": "NEOVERSEN1"})
    assert environment.runs_pinned_blas() is True


def test_only_numpy_and_scipy_blas_libraries_are_recorded(monkeypatch):
    """Another package's bundled OpenBLAS (scs ships one; it is loaded once cvxpy was imported) is not
    a build's kernel set: whether it is loaded depends on the process's history, not on the build."""
    site = "/venv/lib/python3.11/site-packages"
    loaded = [f"{site}/numpy.libs/libscipy_openblas64_-1.so", f"{site}/scipy.libs/libscipy_openblas-2.so",
              f"{site}/scs.libs/libopenblas-r0-3.so"]  # fmt: skip
    monkeypatch.setattr(environment, "_loaded_openblas", lambda: loaded)
    monkeypatch.setattr(environment, "_corename", lambda path: "SkylakeX" if "scs" in path else "Haswell")
    assert environment.blas_kernels() == {"numpy": "Haswell", "scipy": "Haswell"}
    monkeypatch.setattr(environment, "_pinned_core", lambda: "Haswell")
    assert environment.runs_pinned_blas() is True
