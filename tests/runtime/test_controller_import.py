"""``uqh_empc.runtime`` imports and runs with numpy alone (no scipy, cvxpy, osqp).

Of the toolbox it imports only the table contract (:mod:`mpt.table_contract`, numpy-only: the
rules every evaluator follows), through the package's lazy ``__init__``."""

from __future__ import annotations

import subprocess
import sys
import textwrap

BLOCKED = ("scipy", "cvxpy", "osqp", "clarabel", "daqp", "mpt")
ALLOWED = ("mpt", "mpt.table_contract")
"""The toolbox modules the runtime may import: the package (its lazy ``__init__``) and the table contract."""

SCRIPT = textwrap.dedent(
    f"""
    import importlib.abc
    import sys

    BLOCKED = {BLOCKED!r}
    ALLOWED = {ALLOWED!r}

    class Blocker(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED and name not in ALLOWED:
                raise ImportError(f"{{name}} is blocked in this test")
            return None

    sys.meta_path.insert(0, Blocker())

    import numpy as np
    import uqh_empc.runtime as rt
    from uqh_empc.config import config_from_dict
    from uqh_empc.pwa import mode  # numpy-only with the Euler discretisation

    config = config_from_dict({{"discretization": "euler"}})

    class Source:
        def __init__(self):
            self.config = config

        def mode_model(self, loop, j):
            m = mode(config, loop, j)
            n_u = m.B_d.shape[1]
            return rt.ModeModel(loop, j, m.A_d, m.B_d, m.B_dist, np.zeros((n_u, n_u)),
                                m.theta_lo, m.theta_hi, m.u_min, m.u_max)

        def evaluate(self, loop, j, theta):
            return np.zeros(3 if loop == "attitude" else 1), rt.Status.OK, 0

    controller = rt.Controller(Source())
    command = controller.step(rt.Measurement(0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    assert command.status is rt.Status.OK and np.all(np.isfinite(command.U))
    command = controller.step(rt.Measurement(float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert command.status is rt.Status.NON_FINITE and np.all(np.isfinite(command.U))
    loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED and m not in ALLOWED)
    assert not loaded, loaded
    print("ok")
    """
)


def test_runtime_is_numpy_only():
    result = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_runtime_modules_do_not_import_heavy_packages():
    # the source files of the runtime package name no heavy import (the lazy online import aside)
    import pathlib

    import uqh_empc.runtime as rt

    allowed = ("from mpt import table_contract", "from mpt.table_contract import")
    for path in pathlib.Path(rt.__file__).parent.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        for line in allowed:
            text = text.replace(line, "")
        for name in BLOCKED:
            assert f"import {name}" not in text and f"from {name}" not in text, (path.name, name)
