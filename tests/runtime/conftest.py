"""Fixtures of the C-runtime tests: a table set, its C export, and the runtime compiled with it.

The default run uses a small set (altitude-1 and attitude-1 of the seed configuration), built
once into the per-user cache of :mod:`uqh_empc.table_cache` (keyed by the configuration and the
builder's sources) and reused while it loads, or into a temporary directory when the cache is not
writable, so these tests never fail for lack of tables (with or without pytest's cache
provider). The seed-set job (``python -m pytest -m seedset``) runs them again on ``tables/seed``.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import pytest

from crt_support import PRECISIONS, CLib, _build_mini, _compiler, _declare, _loads, avx_runs, compile_library


def _mini_tables(fallback: Path):
    import uqh_empc
    from uqh_empc.table_cache import build_key, cache_root

    path = cache_root() / "tables" / f"runtime-mini-{build_key(uqh_empc.seed_config())}"
    tables = _loads(path)
    if tables is None:
        try:
            _build_mini(path)
        except OSError:  # the cache is not writable
            path = fallback / "mini"
            _build_mini(path)
        tables = _loads(path)
    return tables


@pytest.fixture(scope="session", params=["mini", pytest.param("seed", marks=pytest.mark.seedset)])
def table_set(request, tmp_path_factory):
    """Every test runs on the cached small set (altitude-1, attitude-1), and in the seed-set job
    (``-m seedset``) again on the whole seed set (``tables/seed``, completed on first use)."""
    if request.param == "seed":
        from uqh_empc.runtime import load_tables
        from uqh_empc.table_cache import seed_tables

        return load_tables(seed_tables())
    tables = _mini_tables(tmp_path_factory.mktemp("runtime-tables"))
    assert tables is not None, "could not build a small table set"
    return tables


@pytest.fixture(scope="session")
def cc() -> str:
    """The system C compiler (the C tests are skipped without one)."""
    compiler = _compiler()
    if compiler is None:
        pytest.skip("no C compiler (cc) on PATH")
    return compiler


@pytest.fixture(scope="session")
def exports(table_set, tmp_path_factory):
    """``precision -> directory`` of the table set exported with ``uqh-empc export-c``."""
    from uqh_empc.export_c import export_c

    out = {}
    for precision in ("double", "float"):
        path = tmp_path_factory.mktemp(f"export-{precision}")
        export_c(table_set, path, precision)
        out[precision] = path
    return out


@pytest.fixture(scope="session")
def clibs(cc, exports, tmp_path_factory):
    """``name -> CLib`` for the precision combinations of :data:`PRECISIONS`, compiled on demand."""
    cache: dict[str, CLib] = {}
    root = tmp_path_factory.mktemp("clib")

    def get(name: str) -> CLib:
        if name not in cache:
            defines, storage = PRECISIONS[name]
            if name.endswith("-avx") and not avx_runs(cc):
                pytest.skip(f"{name}: the compiler cannot target AVX or this processor has none")
            path = compile_library(cc, exports[storage], root / f"lib-{name}.so", defines)
            lib = ctypes.CDLL(str(path))
            _declare(lib)
            cache[name] = CLib(name, lib, path)
        return cache[name]

    return get




SEED_SET_MODULES = ("test_c_evaluate.py",)
"""Modules whose tests also run on the whole seed set (the C runtime against numpy on >= 1e5
parameters per controller, in double and float, and on the closed-loop parameters); the others
(builds with sanitizers and as C++, the native cache, the export's text) are about the code, not
the data, and run on the small set only."""


def pytest_collection_modifyitems(config, items):
    keep, drop = [], []
    for item in items:
        callspec = getattr(item, "callspec", None)
        on_seed = callspec is not None and callspec.params.get("table_set") == "seed"
        (drop if on_seed and item.path.name not in SEED_SET_MODULES else keep).append(item)
    if drop:
        config.hook.pytest_deselected(items=drop)
        items[:] = keep
