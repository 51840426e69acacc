"""Shared fixtures of the quadrotor-application tests."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

import uqh_empc
from uqh_empc.config import Config, config_from_dict

SEED = 20240611
"""Base seed of every random sample in these tests."""


@pytest.fixture(scope="session")
def seed() -> Config:
    """The seed (paper) configuration."""
    return uqh_empc.seed_config()


@pytest.fixture(scope="session")
def params(seed):
    """Table 2 parameters."""
    return seed.params


@pytest.fixture(scope="session")
def no_terminal() -> Config:
    """The seed configuration with ``terminal_cost = "none"`` (the paper literally)."""
    return config_from_dict({"terminal_cost": "none"})


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator (same stream in every test)."""
    return np.random.default_rng(SEED)


@pytest.fixture
def write_toml(tmp_path: Path):
    """Write a TOML text (dedented) to a file and return its path."""

    def write(text: str, name: str = "config.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path

    return write

