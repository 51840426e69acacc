"""Fixtures of the table-format tests: a small synthetic but valid table set."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import uqh_empc
from tables_support import SEED, _FakeBuild, synthetic_arrays
from uqh_empc.build import BuildSettings, _manifest
from uqh_empc.runtime import tableformat as fmt


@pytest.fixture
def synthetic_set(tmp_path: Path):
    """Write a two-controller synthetic table set and return (path, {name: arrays})."""
    from uqh_empc.tables import npz_bytes, write_table_set

    rng = np.random.default_rng(SEED)
    config = uqh_empc.seed_config()
    builds = [_FakeBuild("attitude", 1, synthetic_arrays("attitude", rng)),
              _FakeBuild("altitude", 1, synthetic_arrays("altitude", rng))]  # fmt: skip
    manifest = _manifest(config, BuildSettings(), builds)
    files = [(fmt.data_file_name(b.loop, b.mode), npz_bytes(b.arrays)) for b in builds]
    path = write_table_set(tmp_path / "set", manifest, files, {"total_seconds": 0.0})
    return path, {f"{b.loop}-{b.mode}": b.arrays for b in builds}
