"""The seed table set on demand: the committed ``tables/seed`` if it is current, else a cached build.

Tests and tools that need the seed tables call :func:`seed_tables`; it never fails for lack of
tables. The cache (``$UQH_EMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/uqh-empc``, else
``~/.cache/uqh-empc``) is keyed by the configuration, the package version and the sources of the
solver and builder, so a code change that could change the tables rebuilds them. Concurrent
callers wait on a file lock and share one build.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

from uqh_empc.config import Config, seed_config

__all__ = ["cache_root", "build_key", "seed_tables", "tables_for"]

REPO_TABLES = Path(__file__).resolve().parents[2] / "tables" / "seed"
"""``tables/seed`` of a source checkout (absent in an installed wheel)."""


def cache_root() -> Path:
    explicit = os.environ.get("UQH_EMPC_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "uqh-empc"


def _source_digest() -> str:
    import mpt

    h = hashlib.sha256()
    roots = [Path(mpt.__file__).resolve().parent, Path(__file__).resolve().parent]
    for root in roots:
        for path in sorted(root.rglob("*")):
            if path.suffix in (".py", ".c", ".h") and "__pycache__" not in path.parts:
                h.update(str(path.relative_to(root)).encode())
                h.update(path.read_bytes())
    return h.hexdigest()


def build_key(config: Config) -> str:
    """Cache key of the tables of ``config`` built by this version of the code."""
    from uqh_empc import __version__

    h = hashlib.sha256()
    h.update(json.dumps(config.to_dict(), sort_keys=True).encode())
    h.update(__version__.encode())
    h.update(_source_digest().encode())
    return h.hexdigest()[:20]


def _loads(path: Path, config: Config) -> bool:
    from uqh_empc.runtime.tables import TableError, load_tables

    try:
        ts = load_tables(path)
    except (TableError, OSError):
        return False
    from uqh_empc import __version__

    return ts.config == config and ts.manifest.get("package_version") == __version__ and len(ts.controllers) > 0


def tables_for(config: Config, jobs: int | None = None) -> Path:
    """A loadable table set of ``config``: built into the cache on first use."""
    import fcntl
    from uqh_empc.workers import worker_pool

    from uqh_empc.build import BuildSettings, build_table_set

    target = cache_root() / "tables" / build_key(config)
    if _loads(target, config):
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.parent / f"{target.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if _loads(target, config):
            return target
        jobs = jobs or min(2, os.cpu_count() or 1)
        settings = BuildSettings(check_samples=2000)
        if jobs > 1:
            with worker_pool(jobs) as pool:
                build_table_set(config, target, settings, executor=pool)
        else:
            build_table_set(config, target, settings)
    return target


def _complete_repo_tables(config: Config) -> bool:
    """Build the data files missing from the committed ``tables/seed`` (checked against its manifest)."""
    import fcntl
    from uqh_empc.workers import worker_pool

    from uqh_empc.build import BuildError, complete_table_set, missing_controllers
    from uqh_empc.runtime.tables import TableError

    try:
        if not missing_controllers(REPO_TABLES):
            return _loads(REPO_TABLES, config)
    except TableError:
        return False
    with open(REPO_TABLES.parent / ".seed.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            todo = missing_controllers(REPO_TABLES)
            if todo:
                jobs = min(2, os.cpu_count() or 1, len(todo))
                if jobs > 1:
                    with worker_pool(jobs) as pool:
                        complete_table_set(config, REPO_TABLES, executor=pool)
                else:
                    complete_table_set(config, REPO_TABLES)
        except (BuildError, TableError, OSError) as exc:
            import warnings

            # the committed manifest is not this code's (or this platform's) build: use the cache
            warnings.warn(f"tables/seed cannot be completed here ({exc}); the seed set is built into "
                          f"{cache_root()} instead", RuntimeWarning, stacklevel=3)  # fmt: skip
            return False
    return _loads(REPO_TABLES, config)


def seed_tables() -> Path:
    """The seed table set: ``tables/seed``, completed on first use, else (another code version) a cached build.

    ``tables/seed`` commits the manifest and the small data files; the missing ones are built in
    place and must reproduce the manifest's sha256 byte for byte. When they do not (the code
    changed since the committed set was built) the whole set is built into the cache instead.
    """
    config = seed_config()
    if (REPO_TABLES / "manifest.json").exists() and _complete_repo_tables(config):
        return REPO_TABLES
    return tables_for(config)
