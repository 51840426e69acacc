"""Writing table sets (the loader lives in :mod:`uqh_empc.runtime.tables`, numpy only).

Deterministic by construction: zip entries in a fixed order with a fixed timestamp and no
compression, JSON with sorted keys and ``repr`` floats, no dates anywhere in the set
(timings go to ``build-log.json``, outside the checksummed manifest). Writes are atomic:
the set is assembled in a temporary sibling directory and renamed into place.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import tempfile
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from uqh_empc.runtime import tableformat as fmt
from uqh_empc.runtime.tables import TableError, manifest_checksum

__all__ = ["npz_bytes", "write_table_set", "OutputDirectoryError", "recover_interrupted"]


class OutputDirectoryError(ValueError):
    """The output directory holds something that a build must not overwrite."""


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """A deterministic ``.npz`` (zip of ``.npy``) of ``arrays`` in :data:`tableformat.ARRAYS` order.

    ``arrays`` holds a controller's model arrays (:data:`tableformat.MODEL_ARRAYS`) and, for a
    stored controller, every array of :data:`tableformat.STORED_ARRAYS` as well.
    """
    names = [name for name in fmt.ARRAYS if name in arrays]
    unknown = sorted(set(arrays) - set(fmt.ARRAYS))
    missing = [name for name in fmt.MODEL_ARRAYS if name not in arrays]
    partial = [name for name in fmt.STORED_ARRAYS if name not in arrays] if set(names) - set(fmt.MODEL_ARRAYS) else []
    if unknown or missing or partial:
        raise ValueError(f"a data file holds the model arrays, and a stored one every table array; "
                         f"unknown {unknown}, missing {missing + partial}")  # fmt: skip
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_STORED) as archive:
        for name in names:
            dtype, ndim = fmt.ARRAYS[name]
            array = np.ascontiguousarray(arrays[name], dtype=np.dtype(dtype))
            if array.ndim != ndim:
                raise ValueError(f"array {name!r} must have {ndim} dimension(s); got shape {array.shape}")
            npy = io.BytesIO()
            np.lib.format.write_array(npy, array, allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=fmt.ZIP_DATE_TIME)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            archive.writestr(info, npy.getvalue())
    return buffer.getvalue()


def _json_bytes(obj: Any) -> bytes:
    return fmt.json_text(obj).encode("ascii")


def read_build_log(path) -> dict[str, Any]:
    """The ``build-log.json`` of the table set at ``path`` (timings, solver counts, build environment).

    Returns
    -------
    dict
        The log, or ``{}`` when the set has none or it is unreadable (the log is informational).
    """
    try:
        log = json.loads((Path(path) / fmt.BUILD_LOG).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return log if isinstance(log, dict) else {}


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _write_file(path: Path, data: bytes) -> None:
    with open(path, "wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())


def _backups(out: Path) -> list[Path]:
    return sorted(out.parent.glob(f".{out.name}.old-*"))


def recover_interrupted(out: Path) -> None:
    """Undo an interrupted replacement: if ``out`` is gone but its moved-aside copy exists, restore it.

    Also removes temporary directories left by killed builds.
    """
    out = Path(out)
    if not out.parent.exists():
        return
    backups = _backups(out)
    if not out.exists() and backups:
        os.replace(backups[-1], out)
        backups = backups[:-1]
    for stale in backups + sorted(out.parent.glob(f".{out.name}.tmp-*")):
        shutil.rmtree(stale, ignore_errors=True)


def check_output_directory(out: Path, config_dict: dict[str, Any], force: bool) -> None:
    """Refuse to overwrite ``out`` unless it is absent, empty, a set of the same configuration, or ``force``.

    Raises
    ------
    OutputDirectoryError
    """
    out = Path(out)
    if not out.exists() or force:
        return
    if not out.is_dir():
        raise OutputDirectoryError(f"{out} exists and is not a directory (use --force to replace it)")
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    try:
        manifest = json.loads((out / fmt.MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise OutputDirectoryError(
            f"{out} exists and holds other content ({', '.join(entries[:5])}...): use --force to replace it"
        ) from None
    if not isinstance(manifest, dict) or manifest.get("config") != config_dict:
        raise OutputDirectoryError(
            f"{out} holds a table set of another configuration: use --force to replace it, or choose --out"
        )
    known = {fmt.MANIFEST, fmt.BUILD_LOG, *(c.get("file") for c in manifest.get("controllers", []))}
    foreign = [e for e in entries if e not in known]
    if foreign:
        raise OutputDirectoryError(f"{out} holds files that are not part of its table set ({', '.join(foreign[:5])}): use --force")


def write_table_set(
    out: str | Path,
    manifest: dict[str, Any],
    data_files: Iterable[tuple[str, bytes]],
    build_log: dict[str, Any] | None = None,
) -> Path:
    """Atomically write a table set: the data files, the manifest (checksum added) and the build log.

    The set is assembled in a temporary sibling directory; an existing ``out`` is moved aside,
    the new set renamed into place and the old one deleted, so an interruption leaves the old
    set or the new one (:func:`recover_interrupted` undoes a replacement cut between its two
    renames).

    Returns
    -------
    Path
        ``out``.
    """
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    recover_interrupted(out)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        entries = []
        for name, blob in data_files:
            _write_file(tmp / name, blob)
            entries.append((name, len(blob), hashlib.sha256(blob).hexdigest()))
        manifest = dict(manifest)
        by_file = {name: (size, sha) for name, size, sha in entries}
        for controller in manifest["controllers"]:
            size, sha = by_file[controller["file"]]
            controller["bytes"] = size
            controller["sha256"] = sha
        manifest["checksum"] = manifest_checksum(manifest)
        if build_log is not None:
            _write_file(tmp / fmt.BUILD_LOG, _json_bytes(build_log))
        _write_file(tmp / fmt.MANIFEST, _json_bytes(manifest))  # last: a set without it never loads
        _fsync_dir(tmp)
        backup = None
        if out.exists():
            backup = out.parent / f".{out.name}.old-{os.getpid()}"
            os.replace(out, backup)
        os.replace(tmp, out)
        _fsync_dir(out.parent)
        if backup is not None:
            shutil.rmtree(backup, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        recover_interrupted(out)
        raise
    return out


__all__ += ["check_output_directory", "TableError"]
