"""The table-set file format (schema 1): names, dtypes and shape rules, shared by writer and loader.

Numpy-only. See ``docs/table-format.md`` for the full description.
"""

from __future__ import annotations

SCHEMA = 3
MANIFEST = "manifest.json"
BUILD_LOG = "build-log.json"
ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)
"""Fixed timestamp of every zip entry (deterministic files)."""

BOX_TOLERANCE = 1e-9
"""Default slack of the runtime box check, in normalised units."""

LIST_TOLERANCE = 1e-9
"""Default slack of the list-leaf region checks, in normalised units."""

LEAF = -1
"""``node_hp`` of a leaf resolved to one region (``node_next`` is the region)."""
LIST_LEAF = -2
"""``node_hp`` of a list leaf (``node_next`` is the list)."""

LOOPS = ("attitude", "altitude")


def json_text(obj) -> str:
    """The canonical JSON of the manifest and the build log: sorted keys, 1-space indent, ASCII.

    The loader requires the manifest file to be exactly this text of what it parses to, so
    that no edit of the file (not even one JSON would read the same) goes unnoticed.
    """
    import json

    return json.dumps(obj, sort_keys=True, indent=1, ensure_ascii=True, allow_nan=False) + "\n"

# name -> (dtype, ndim); the order is the order of the entries in the data file.
ARRAYS: dict[str, tuple[str, int]] = {
    "center": ("<f8", 1),
    "inv_scale": ("<f8", 1),
    "theta_lo": ("<f8", 1),
    "theta_hi": ("<f8", 1),
    "laws": ("<f8", 2),
    "law_offsets": ("<i8", 1),
    "tree_hp": ("<f8", 2),
    "node_hp": ("<i4", 1),
    "node_next": ("<i4", 1),
    "tree_depth": ("<i4", 1),
    "list_offsets": ("<i8", 1),
    "list_regions": ("<i4", 1),
    "list_masks": ("<u4", 1),
    "hyperplanes": ("<f8", 2),
    "region_offsets": ("<i8", 1),
    "region_rows": ("<i4", 1),
    "region_law": ("<i4", 2),
    "A_d": ("<f8", 2),
    "B_d": ("<f8", 2),
    "B_dist": ("<f8", 2),
    "u_ss_map": ("<f8", 2),
    "u_min": ("<f8", 1),
    "u_max": ("<f8", 1),
}

FLOAT_ARRAYS = tuple(name for name, (dtype, _) in ARRAYS.items() if dtype == "<f8")


def data_file_name(loop: str, mode: int) -> str:
    """File name of one controller's data: ``attitude-3.npz``."""
    return f"{loop}-{mode}.npz"
