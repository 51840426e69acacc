"""uqh-empc: explicit switching MPC for the UPATcopter quadrotor.

The package is imported lazily: ``import uqh_empc`` loads nothing heavy, so that
:mod:`uqh_empc.runtime` stays importable with numpy alone.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "seed_config": "uqh_empc.config",
    "load_config": "uqh_empc.config",
    "config_from_dict": "uqh_empc.config",
    "Config": "uqh_empc.config",
    "ConfigError": "uqh_empc.config",
    "QuadrotorParams": "uqh_empc.params",
    "mix": "uqh_empc.mixer",
    "attitude_modes": "uqh_empc.pwa",
    "altitude_modes": "uqh_empc.pwa",
    "condense": "uqh_empc.mpc",
    "ParameterLayout": "uqh_empc.mpc",
    "OnlineMPC": "uqh_empc.online",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'uqh_empc' has no attribute {name!r}")
    return getattr(import_module(module), name)
