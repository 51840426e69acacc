"""Helpers of the table-format tests: a small synthetic but valid table set (see conftest.py)."""

from __future__ import annotations


import numpy as np

from uqh_empc.loops import loop_spec
from uqh_empc.runtime import tableformat as fmt

SEED = 7


class _FakeBuild:
    def __init__(self, loop: str, mode: int, arrays: dict) -> None:
        self.loop, self.mode, self.arrays = loop, mode, arrays
        self.counts = {"regions": 3, "laws": [3], "joint_laws": 3, "hyperplanes": 2, "tree_nodes": 3,
                       "tree_leaves": 2, "list_leaves": 1, "list_length_mean": 2.0, "list_length_max": 2,
                       "tree_hyperplanes": 1, "depth_max": 1, "depth_mean": 1.0, "worst_case_tests": 5}  # fmt: skip
        self.check = {}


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
    }
