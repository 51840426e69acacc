"""Readers for mpQPs stored in other tools' formats."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mpt.problem import MPQP


def read_pop_mat(path: str | Path, variable: str = "problem") -> list[MPQP]:
    r"""Read a MATLAB struct array of mpQPs in POP's format (as in the CDC 2024 benchmark set).

    Each element holds ``Q, c, Ht, A, b, F, Tmin, Tmax`` for

    .. math::

        \min_x \tfrac12 x'Qx + (c + H_t\theta)'x \quad \text{s.t.} \quad Ax \le b + F\theta,
        \quad T_{min} \le \theta \le T_{max};

    other fields (e.g. ``CRA``/``CRb``) are ignored. 0-d entries (a dimension of
    1) are reshaped.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If ``variable`` is missing or an element lacks a field.
    """
    from scipy.io import loadmat

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    data = loadmat(path, squeeze_me=True, struct_as_record=False)
    if variable not in data:
        raise ValueError(f"{path} has no variable {variable!r}; it has {sorted(k for k in data if not k.startswith('__'))}")
    items = np.atleast_1d(data[variable])
    problems = []
    for i, item in enumerate(items):
        try:
            Q, c, Ht, A, b, F = (np.atleast_1d(np.asarray(getattr(item, k), dtype=float)) for k in ("Q", "c", "Ht", "A", "b", "F"))
            lo, hi = (np.atleast_1d(np.asarray(getattr(item, k), dtype=float)) for k in ("Tmin", "Tmax"))
        except AttributeError as exc:
            raise ValueError(f"{path}: {variable}[{i}] lacks a field: {exc}") from exc
        n, m, nth = c.shape[0], b.shape[0], lo.shape[0]
        problems.append(
            MPQP(
                H=Q.reshape(n, n), f=c, F=Ht.reshape(n, nth), G=A.reshape(m, n), w=b, S=F.reshape(m, nth),
                theta_lo=lo, theta_hi=hi,
            )  # fmt: skip
        )
    return problems
