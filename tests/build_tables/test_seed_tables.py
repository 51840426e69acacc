"""The committed ``tables/seed``: rebuilding a controller gives exactly the bytes its manifest records.

Builds run on the pinned BLAS kernels (``uqh_empc.environment``), so on every x86-64 machine with
them the bytes must match whatever the processor; where the kernels or the architecture differ from
those the set's ``build-log.json`` records, the bytes may differ in their last bits (decision T-4)
and a mismatch skips, naming the differences. In the default run: the altitude controllers and
attitude mode 1 (whose data files are committed); all 11 controllers in a slow-marked test (about
half an hour on 2 cores).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest

import uqh_empc
from uqh_empc.build import build_controller, build_controllers
from uqh_empc.runtime import load_tables
from uqh_empc.runtime import tableformat as fmt
from uqh_empc.tables import npz_bytes

SEED_DIR = Path(__file__).resolve().parents[2] / "tables" / "seed"
COMMITTED = [("altitude", 1), ("altitude", 2), ("attitude", 1)]


@pytest.fixture(scope="module")
def manifest():
    path = SEED_DIR / fmt.MANIFEST
    if not path.exists():
        pytest.skip("tables/seed/manifest.json is not in this checkout")
    return json.loads(path.read_text())


def _entry(manifest, loop, mode):
    return next(c for c in manifest["controllers"] if c["loop"] == loop and c["mode"] == mode)


def _rebuild_matches(manifest, loop, mode):
    config = uqh_empc.seed_config()
    assert manifest["config"] == config.to_dict(), "tables/seed was built from another configuration"
    assert manifest["package_version"] == uqh_empc.__version__
    (build,) = build_controllers(config, [(loop, mode)])
    blob = npz_bytes(build.arrays)
    entry = _entry(manifest, loop, mode)
    if len(blob) != entry["bytes"] or hashlib.sha256(blob).hexdigest() != entry["sha256"]:
        other_platform, said = _platform_differences(build.environment)
        if other_platform:  # the bytes hold per platform (docs/decisions.md T-4): nothing to compare here
            pytest.skip(f"{loop}-{mode}: tables/seed was built on another platform ({said})")
        pytest.fail(f"{loop}-{mode}: the rebuild differs from the manifest (build environment -> here: {said})")
    assert build.counts == entry["counts"]
    return blob


def _platform_differences(here: dict) -> tuple[bool, str]:
    """Whether the environment a rebuild ran in (``here``) has another architecture or other BLAS
    kernels than the set's recorded build environment, and every difference as text
    (uqh_empc.environment). The processor's model alone is no other platform: the kernels are pinned."""
    from uqh_empc.environment import environment_differences
    from uqh_empc.tables import read_build_log

    recorded = read_build_log(SEED_DIR).get("environment")
    other = isinstance(recorded, dict) and any(recorded.get(k) != here[k] for k in ("machine", "blas_kernels"))
    return other, environment_differences(recorded, here)


@pytest.mark.parametrize(("loop", "mode"), COMMITTED)
def test_committed_controller_rebuilds_byte_identical(manifest, loop, mode):
    blob = _rebuild_matches(manifest, loop, mode)
    assert (SEED_DIR / fmt.data_file_name(loop, mode)).read_bytes() == blob


@pytest.mark.slow
@pytest.mark.parametrize("mode", range(2, 10))
def test_large_attitude_controller_rebuilds_byte_identical(manifest, mode):
    _rebuild_matches(manifest, "attitude", mode)


def test_the_committed_manifest_is_a_valid_table_set_header(manifest):
    assert manifest["schema"] == fmt.SCHEMA
    assert [(c["loop"], c["mode"]) for c in manifest["controllers"]] == [("attitude", j) for j in range(1, 10)] + [
        ("altitude", 1), ("altitude", 2)]  # fmt: skip
    for loop, mode in COMMITTED:
        assert (SEED_DIR / fmt.data_file_name(loop, mode)).exists()
    if all((SEED_DIR / c["file"]).exists() for c in manifest["controllers"]):
        load_tables(SEED_DIR)  # the whole set, when it has been built here


def test_a_set_that_cannot_be_completed_warns_and_falls_back(synthetic_manifest_set, monkeypatch):
    """seed_tables' fallback to the cache is not silent: the warning carries the reason (here a data
    file rebuilt from the seed configuration that differs from a synthetic manifest's sha256)."""
    from uqh_empc import table_cache

    monkeypatch.setattr(table_cache, "REPO_TABLES", synthetic_manifest_set)
    with pytest.warns(RuntimeWarning, match=r"tables/seed cannot be completed here \(altitude-1: the rebuilt file differs"):
        assert table_cache._complete_repo_tables(uqh_empc.seed_config()) is False
    assert not (synthetic_manifest_set / "altitude-1.npz").exists()  # nothing written that the manifest does not record


@pytest.fixture
def synthetic_manifest_set(tmp_path):
    """A table set of the seed configuration and build settings whose altitude-1 file is missing and
    whose manifest records other bytes for it (a synthetic altitude-1)."""
    from uqh_empc.build import BuildSettings, _manifest
    from uqh_empc.tables import write_table_set

    class Fake:
        stored, representative, element = True, 1, None

        def __init__(self, arrays):
            self.loop, self.mode, self.arrays = "altitude", 1, arrays
            self.counts, self.check, self.domain, self.bounds = build.counts, None, None, build.bounds

    build = build_controller(uqh_empc.seed_config(), "altitude", 1, BuildSettings(check_samples=0))
    arrays = dict(build.arrays)
    arrays["laws"] = arrays["laws"] * (1 + 2**-40)  # other last bits: another sha256
    manifest = _manifest(uqh_empc.seed_config(), BuildSettings(), [Fake(arrays)])
    path = write_table_set(tmp_path / "set", manifest, [(fmt.data_file_name("altitude", 1), npz_bytes(arrays))], None)
    (path / fmt.data_file_name("altitude", 1)).unlink()
    return path
