"""The table-set file format (schema 4): names, dtypes and shape rules, shared by writer and loader.

Numpy-only. See ``docs/table-format.md`` for the full description. The tree and the two
representations' arrays, their rules and tolerances are the explicit-table contract of
:mod:`mpt.table_contract`; this module adds the controller's model arrays and the files.
"""

from __future__ import annotations

from mpt.table_contract import (
    ACTIVE_SET_ARRAYS, BOX_TOLERANCE, LAWS_ARRAYS, LEAF, LIST_LEAF, LIST_TOLERANCE, REPRESENTATION_ARRAYS,
    REPRESENTATIONS, TREE_ARRAYS,
)  # fmt: skip

SCHEMA = 4
MANIFEST = "manifest.json"
BUILD_LOG = "build-log.json"
ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)
"""Fixed timestamp of every zip entry (deterministic files)."""

LOOPS = ("attitude", "altitude")


def json_text(obj) -> str:
    """The canonical JSON of the manifest and the build log: sorted keys, 1-space indent, ASCII.

    The loader requires the manifest file to be exactly this text of what it parses to, so
    that no edit of the file (not even one JSON would read the same) goes unnoticed.
    """
    import json

    return json.dumps(obj, sort_keys=True, indent=1, ensure_ascii=True, allow_nan=False) + "\n"

MODEL_ARRAYS: dict[str, tuple[str, int]] = {
    "center": ("<f8", 1),
    "inv_scale": ("<f8", 1),
    "theta_lo": ("<f8", 1),
    "theta_hi": ("<f8", 1),
    "A_d": ("<f8", 2),
    "B_d": ("<f8", 2),
    "B_dist": ("<f8", 2),
    "u_ss_map": ("<f8", 2),
    "u_min": ("<f8", 1),
    "u_max": ("<f8", 1),
}
"""Every controller's arrays: its box, its normalisation and its prediction model."""

STORED_ARRAYS: dict[str, tuple[str, int]] = {**TREE_ARRAYS, **LAWS_ARRAYS, **ACTIVE_SET_ARRAYS}
"""The arrays a stored controller (its orbit's representative) adds: the tree and both representations."""

# name -> (dtype, ndim); the order is the order of the entries in the data file.
ARRAYS: dict[str, tuple[str, int]] = {**MODEL_ARRAYS, **STORED_ARRAYS}

FLOAT_ARRAYS = tuple(name for name, (dtype, _) in ARRAYS.items() if dtype == "<f8")


def data_file_name(loop: str, mode: int) -> str:
    """File name of one controller's data: ``attitude-3.npz``."""
    return f"{loop}-{mode}.npz"
