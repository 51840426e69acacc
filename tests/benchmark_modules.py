"""The benchmark scripts of ``benchmarks/`` as modules, for the tests that run their functions."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def benchmark_module(name: str):
    """``benchmarks/NAME.py`` imported (once), the folder on ``sys.path`` (the scripts import each
    other); the calling test is skipped where the checkout has no such script."""
    path = BENCHMARKS / f"{name}.py"
    if not path.exists():
        pytest.skip(f"{path} is not in this checkout")
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
