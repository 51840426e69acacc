"""Fixtures shared by every test directory: a small symmetric table set.

``tests/symmetric.toml`` has the seed's 3 x 3 rate grid on a narrow rate box with short
horizons: its nine attitude modes form the seed's three orbits (stabilisers of 16, 2 and 2
elements), so its set stores three attitude tables (two with a fundamental domain) and maps six,
and builds in seconds. Built once per session (with and without symmetry) into a temporary
directory.
"""

from __future__ import annotations

from pathlib import Path

import pytest

SYMMETRIC_CONFIG = Path(__file__).with_name("symmetric.toml")


def _build(out: Path, symmetry: bool) -> Path:
    from uqh_empc.build import BuildSettings, build_table_set
    from uqh_empc.config import load_config

    config = load_config(SYMMETRIC_CONFIG)
    path, _ = build_table_set(config, out, BuildSettings(check_samples=500, symmetry=symmetry))
    return Path(path)


@pytest.fixture(scope="session")
def symmetric_set(tmp_path_factory) -> Path:
    """The symmetric set of ``tests/symmetric.toml`` (a directory)."""
    return _build(tmp_path_factory.mktemp("symmetric") / "set", True)


@pytest.fixture(scope="session")
def full_set(tmp_path_factory) -> Path:
    """The same configuration built with ``symmetry=False``: every mode on its whole box."""
    return _build(tmp_path_factory.mktemp("full") / "set", False)
