"""The numpy-only runtime: status codes, the Kalman filters, the law-source protocol and the controller.

Imports numpy and the numpy-only foundation modules (params, mixer, switching, config,
loops) only: no scipy, cvxpy or osqp, so it can be embedded in a Python flight stack.
``Controller.online`` imports the online reference lazily, when called.
"""

from __future__ import annotations

from uqh_empc.runtime.controller import Command, Controller, Estimate, Measurement
from uqh_empc.runtime.estimator import (
    AltitudeFilter,
    AttitudeFilter,
    integrate_error,
    steady_state_kalman_gain,
    wrap_angle,
)
from uqh_empc.runtime.source import LawSource, ModeModel, SlackLawSource
from uqh_empc.runtime.status import Status, worst
from uqh_empc.runtime.tables import ControllerTable, Evaluation, TableError, TableSet, embedded_bytes, load_tables

__all__ = [
    "Status",
    "worst",
    "ModeModel",
    "LawSource",
    "SlackLawSource",
    "AttitudeFilter",
    "AltitudeFilter",
    "integrate_error",
    "steady_state_kalman_gain",
    "wrap_angle",
    "Measurement",
    "Estimate",
    "Command",
    "Controller",
    "TableError",
    "TableSet",
    "ControllerTable",
    "Evaluation",
    "load_tables",
    "embedded_bytes",
]
