"""Every test directory is collected: none is named like a directory pytest skips.

pytest does not recurse into directories matching ``norecursedirs`` (by default ``build``,
``dist``, ``venv``, dot-directories, ...): a test package named ``tests/build`` was silently left
out of every run until it was renamed ``tests/build_tables``.
"""

from __future__ import annotations

import fnmatch
from pathlib import Path

TESTS = Path(__file__).resolve().parents[1]


def test_no_test_directory_matches_norecursedirs(pytestconfig):
    patterns = pytestconfig.getini("norecursedirs")
    assert patterns, "pytest reports no norecursedirs patterns"
    test_dirs = sorted({p.parent for p in TESTS.rglob("test_*.py")})
    assert len(test_dirs) >= 8  # tests/<area> for each part of the project
    skipped = [
        str(d.relative_to(TESTS)) for d in test_dirs
        if any(fnmatch.fnmatch(part, pat) for part in d.relative_to(TESTS).parts for pat in patterns)
    ]  # fmt: skip
    assert not skipped, f"pytest would not collect these test directories (norecursedirs {patterns}): {skipped}"

