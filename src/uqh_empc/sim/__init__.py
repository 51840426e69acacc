"""Closed-loop simulation: plant, wind, sensors, the paper's scenarios and their acceptance metrics.

Submodules: :mod:`~uqh_empc.sim.plant`, :mod:`~uqh_empc.sim.wind`, :mod:`~uqh_empc.sim.sensors`,
:mod:`~uqh_empc.sim.scenarios` (``simulate``), :mod:`~uqh_empc.sim.metrics`,
:mod:`~uqh_empc.sim.result`. Names are loaded lazily.
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_LAZY = {
    "Plant": "uqh_empc.sim.plant",
    "PlantSettings": "uqh_empc.sim.plant",
    "WindSettings": "uqh_empc.sim.wind",
    "AeroSettings": "uqh_empc.sim.wind",
    "DrydenTurbulence": "uqh_empc.sim.wind",
    "dryden_low_altitude": "uqh_empc.sim.wind",
    "wind_series": "uqh_empc.sim.wind",
    "aero_disturbance": "uqh_empc.sim.wind",
    "Sensors": "uqh_empc.sim.sensors",
    "SensorSettings": "uqh_empc.sim.sensors",
    "Scenario": "uqh_empc.sim.scenarios",
    "SCENARIOS": "uqh_empc.sim.scenarios",
    "SCENARIO_NAMES": "uqh_empc.sim.scenarios",
    "scenario": "uqh_empc.sim.scenarios",
    "simulate": "uqh_empc.sim.scenarios",
    "SimulationResult": "uqh_empc.sim.result",
    "write_csv": "uqh_empc.sim.result",
    "evaluate": "uqh_empc.sim.metrics",
    "Criterion": "uqh_empc.sim.metrics",
    "ScenarioMetrics": "uqh_empc.sim.metrics",
}

__all__ = list(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'uqh_empc.sim' has no attribute {name!r}")
    return getattr(import_module(module), name)
