"""A controller stored as the image of another: :class:`MappedTable`.

A mode whose mpQP is the image of its orbit representative's under a signed permutation
(:mod:`mpt.symmetry`: ``theta_mode = T theta_rep``, ``du0_mode = P du0_rep``) keeps only its
model arrays and that map. Its evaluation checks and normalises the parameter with its own
box, maps the point to the representative's coordinates (``t_rep = T^-1 t``: exact, the boxes
are images of each other), evaluates the representative's table there and maps the move back.
Numpy only.
"""

from __future__ import annotations

import numpy as np

from mpt import table_contract as contract
from uqh_empc.runtime.table_base import TableBase

__all__ = ["MappedTable"]


class MappedTable(TableBase):
    """The table of a mode evaluated through its representative's.

    Parameters
    ----------
    loop, mode, arrays, box_tolerance, file
        As :class:`~uqh_empc.runtime.table_base.TableBase` (``arrays``: the model arrays).
    representative : TableBase
        The stored table (either representation) of the mode's orbit representative.
    theta_perm, theta_sign : (n,) int ndarray
        ``T``: ``theta_mode[i] = theta_sign[i] * theta_rep[theta_perm[i]]``.
    u_perm, u_sign : (n_u,) int ndarray
        ``P`` on the first move.
    """

    def __init__(self, loop: str, mode: int, arrays: dict[str, np.ndarray], box_tolerance: float, file: str,
                 representative: TableBase, theta_perm: np.ndarray, theta_sign: np.ndarray, u_perm: np.ndarray,
                 u_sign: np.ndarray) -> None:  # fmt: skip
        super().__init__(loop, mode, arrays, box_tolerance, file)
        self._check_model()
        self.representative = representative
        self.representation = representative.representation
        self.theta_perm = np.asarray(theta_perm, dtype=np.int64)[None, :]
        self.theta_sign = np.asarray(theta_sign, dtype=np.int64)[None, :]
        self.u_perm = np.asarray(u_perm, dtype=np.int64)[None, :]
        self.u_sign = np.asarray(u_sign, dtype=np.int64)[None, :]
        image = lambda x: contract.apply_elements(x[None, :], [0], self.theta_perm, self.theta_sign)[0]  # noqa: E731
        rep = representative.arrays
        for name in ("center", "inv_scale"):  # the boxes are exact images (signs and a permutation)
            mapped = np.abs(image(rep[name])) if name == "inv_scale" else image(rep[name])
            if not np.array_equal(mapped, arrays[name]):
                self._fail(f"{name} is not the image of {representative.loop}-{representative.mode}'s under the recorded map")

    def stored_unit(self, t: np.ndarray) -> tuple[TableBase, np.ndarray]:
        """The representative's table and the points in its fundamental domain."""
        zero = np.zeros(np.atleast_2d(t).shape[0], dtype=np.int64)
        return self.representative.stored_unit(contract.invert_elements(np.atleast_2d(t), zero, self.theta_perm, self.theta_sign))

    def evaluate_unit(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First moves at normalised points: ``t_rep = T^-1 t`` evaluated by the representative, mapped by ``P``."""
        zero = np.zeros(t.shape[0], dtype=np.int64)
        t_rep = contract.invert_elements(t, zero, self.theta_perm, self.theta_sign)
        du0, status, law = self.representative.evaluate_unit(t_rep)
        good = status == 0
        out = np.full_like(du0, np.nan)
        if np.any(good):
            out[good] = contract.apply_elements(du0[good], zero[good], self.u_perm, self.u_sign)
        return out, status, law
