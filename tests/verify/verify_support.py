"""Helpers of the ``uqh-empc verify`` tests: running the CLI and writing altered copies of a table set."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from uqh_empc.runtime import tableformat as fmt

SMALL = Path(__file__).resolve().parents[1] / "build_tables" / "small.toml"
"""The small configuration of the build tests (the whole set builds in about 2 s)."""

CLI = [sys.executable, "-m", "uqh_empc.cli"]


def run(*args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([*CLI, *map(str, args)], capture_output=True, text=True, timeout=timeout)


def one_line_error(result, *needles) -> None:
    assert result.returncode == 2, (result.returncode, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def arrays_of(path: Path, name: str) -> dict[str, np.ndarray]:
    with np.load(path / name, allow_pickle=False) as data:
        return {k: np.array(data[k]) for k in data.files}


def rewrite_set(source: Path, target: Path, changed: dict[str, dict[str, np.ndarray]]) -> Path:
    """A copy of the table set ``source`` with the arrays of some controllers replaced.

    Written by the project's writer (:func:`uqh_empc.tables.write_table_set`), which records
    the new files' sizes and sha256 and the manifest checksum, with the counts the new arrays
    determine, so the copy loads.
    """
    from uqh_empc.runtime.tables import data_counts
    from uqh_empc.tables import npz_bytes, write_table_set

    manifest = json.loads((source / fmt.MANIFEST).read_text(encoding="utf-8"))
    files = []
    for entry in manifest["controllers"]:
        name = entry["file"]
        if name in changed:  # the counts the new arrays determine (the loader checks them)
            entry["counts"].update({k: v for k, v in data_counts(changed[name]).items() if k in entry["counts"]})
        blob = npz_bytes(changed[name]) if name in changed else (source / name).read_bytes()
        files.append((name, blob))
    return write_table_set(target, manifest, files, None)


def empty_region(arrays: dict[str, np.ndarray], r: int) -> dict[str, np.ndarray]:
    """The arrays with region ``r`` made empty (its first row replaced by ``t_0 <= -2``): a hole."""
    out = {k: v.copy() for k, v in arrays.items()}
    n1 = out["hyperplanes"].shape[1]
    row = np.zeros((1, n1))
    row[0, 0], row[0, -1] = 1.0, -2.0
    out["hyperplanes"] = np.vstack([out["hyperplanes"], row])
    out["region_rows"][out["region_offsets"][r]] = out["hyperplanes"].shape[0]
    return out


def shift_facet(arrays: dict[str, np.ndarray], r: int, q: int, delta: float) -> dict[str, np.ndarray]:
    """The arrays with row ``q`` of region ``r`` moved inwards by ``delta`` (normalised): a thin gap."""
    out = {k: v.copy() for k, v in arrays.items()}
    k = out["region_offsets"][r] + q
    ref = int(out["region_rows"][k])
    row = out["hyperplanes"][abs(ref) - 1].copy()
    row[-1] -= delta if ref > 0 else -delta
    out["hyperplanes"] = np.vstack([out["hyperplanes"], row[None, :]])
    out["region_rows"][k] = out["hyperplanes"].shape[0] * (1 if ref > 0 else -1)
    return out


def neighbours(arrays: dict[str, np.ndarray], r: int) -> set[int]:
    """Regions storing one of region ``r``'s hyperplanes with the opposite sign."""
    refs, off = arrays["region_rows"], arrays["region_offsets"]
    mine = set(int(x) for x in refs[off[r] : off[r + 1]])
    owner = np.repeat(np.arange(off.shape[0] - 1), np.diff(off))
    return {int(owner[i]) for i, ref in enumerate(refs) if -int(ref) in mine and owner[i] != r}
