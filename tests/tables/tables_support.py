"""Helpers of the table-format tests: a small synthetic but valid table set (see conftest.py)."""

from __future__ import annotations


import numpy as np

from mpt import table_contract as contract
from uqh_empc.loops import loop_spec
from uqh_empc.runtime import tableformat as fmt

SEED = 7


class _FakeBuild:
    """A stored controller's build (as :class:`uqh_empc.build.ControllerBuild`) of synthetic arrays."""

    stored = True
    element = None
    domain = None

    def __init__(self, loop: str, mode: int, arrays: dict) -> None:
        self.loop, self.mode, self.arrays = loop, mode, arrays
        self.representative = mode
        n_u = arrays["law_offsets"].shape[0] - 1
        self.counts = {"regions": 3, "laws": [3] * n_u, "joint_laws": 3, "hyperplanes": 2, "tree_nodes": 3,
                       "tree_leaves": 2, "list_leaves": 1, "list_length_mean": 2.0, "list_length_max": 2,
                       "tree_hyperplanes": 1, "depth_max": 1, "depth_mean": 1.0, "worst_case_tests": 5}  # fmt: skip
        self.bounds = {rep: _bound(arrays, rep) for rep in contract.REPRESENTATIONS}
        self.check = {}


def _bound(arrays: dict, representation: str) -> int:
    """The static bound of valid arrays; 0 for the deliberately inconsistent ones of the integrity tests."""
    try:
        return contract.worst_case_flops(arrays, representation)
    except (IndexError, ValueError, KeyError):
        return 0


def synthetic_arrays(loop: str, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Three regions with random affine laws: ``t_0 <= 0`` (a leaf), and ``t_0 >= 0`` split by
    ``t_1`` into two regions that share one list leaf."""
    spec = loop_spec(loop)
    n, u = spec.n_theta, spec.n_u
    lo, hi = -rng.uniform(0.5, 2.0, n), rng.uniform(0.5, 2.0, n)
    laws = rng.standard_normal((3 * u, n + 1))
    hp = np.zeros((2, n + 1))
    hp[0, 0] = hp[1, 1] = 1.0
    return {
        "center": (lo + hi) / 2,
        "inv_scale": 2.0 / (hi - lo),
        "theta_lo": lo,
        "theta_hi": hi,
        "laws": laws,
        "law_offsets": np.arange(0, 3 * u + 1, 3, dtype=np.int64),
        "tree_hp": hp[:1],
        "node_hp": np.array([0, fmt.LEAF, fmt.LIST_LEAF], dtype=np.int32),
        "node_next": np.array([1, 0, 0], dtype=np.int32),
        "tree_depth": np.ones(1, dtype=np.int32),
        "list_offsets": np.array([0, 2], dtype=np.int64),
        "list_regions": np.array([1, 2], dtype=np.int32),
        "list_masks": np.array([2**32 - 1, 2**32 - 1], dtype=np.uint32),
        "hyperplanes": hp,
        "region_offsets": np.array([0, 1, 3, 5], dtype=np.int64),
        "region_rows": np.array([1, -1, 2, -1, -2], dtype=np.int32),
        "region_law": np.tile(np.array([[0], [1], [2]], dtype=np.int32), (1, u)),
        "A_d": np.eye(spec.n_x),
        "B_d": rng.standard_normal((spec.n_x, u)),
        "B_dist": rng.standard_normal((spec.n_x, spec.n_d)),
        "u_ss_map": rng.standard_normal((u, spec.n_d)),
        "u_min": -np.ones(u),
        "u_max": np.ones(u),
        **synthetic_active_sets(n, u, rng),
    }


def synthetic_active_sets(n: int, u: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """The active-set arrays of the three regions of :func:`synthetic_arrays` over three constraint
    rows: region 0 unconstrained, region 1 with row 0 active, region 2 with row 1."""
    m = 3
    B = rng.standard_normal((m, m + 1))
    M = B @ B.T
    d = np.sqrt(np.diag(M))
    return {
        "region_sets": np.arange(4, dtype=np.int64),
        "set_offsets": np.array([0, 0, 1, 2], dtype=np.int64),
        "set_rows": np.array([0, 1], dtype=np.uint8),
        "list_row_masks": np.array([3], dtype=np.uint64),
        "kkt_r": rng.standard_normal((m, n + 1)),
        "kkt_m": M / d[:, None] / d[None, :],
        "kkt_k": rng.standard_normal((u, m)),
        "kkt_z": rng.standard_normal((u, n + 1)),
        "kkt_scale": np.ones(m),
        "kkt_tolerance": np.array([contract.KKT_TOLERANCE]),
    }
