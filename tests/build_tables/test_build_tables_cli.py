"""``uqh-empc build-tables`` and ``uqh-empc info`` on a small configuration (one attitude mode, short horizons).

Determinism (byte-identical rebuilds, also through a Dask LocalCluster), refusal to mix builds,
a kill in the middle of a build, and one-line errors (exit 2) on bad input.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from interrupt_support import default_sigint
from uqh_empc.runtime import load_tables
from uqh_empc.runtime import tableformat as fmt

SMALL = Path(__file__).with_name("small.toml")
LONG = Path(__file__).with_name("long.toml")
CLI = [sys.executable, "-m", "uqh_empc.cli"]
FAST = ["--check-samples", "500"]


def run(*args, timeout=600):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout)


def files_of(path: Path) -> dict[str, bytes]:
    """Every deterministic file of a table set (the build log holds timings)."""
    return {p.name: p.read_bytes() for p in sorted(path.iterdir()) if p.name != fmt.BUILD_LOG}


def one_line_error(result, *needles):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


@pytest.fixture(scope="module")
def small_set(tmp_path_factory):
    out = tmp_path_factory.mktemp("small") / "set"
    result = run("build-tables", "--config", str(SMALL), "--out", str(out), "--jobs", "2", *FAST)
    assert result.returncode == 0, result.stderr
    return out, result


def test_build_prints_progress_and_the_summary_table(small_set):
    out, result = small_set
    lines = result.stderr.splitlines()
    # not a terminal: a first line at once (issue 26: progress within the first seconds), one summary
    # line per controller, then where the set went
    assert lines[0].startswith("uqh-empc build-tables: building 3 controllers into ") and "2 worker(s)" in lines[0]
    for name in ("attitude-1", "altitude-1", "altitude-2"):
        assert any(line.startswith(f"{name}: ") and "regions" in line for line in lines), result.stderr
    assert result.stdout.splitlines()[0].split()[:3] == ["controller", "group", "regions"]
    assert result.stdout.splitlines()[-1].startswith("total")
    ts = load_tables(out)
    assert ts.controllers == (("attitude", 1), ("altitude", 1), ("altitude", 2))
    for entry in ts.manifest["controllers"]:
        assert entry["check"]["holes"] == 0 and entry["check"]["max_error"] <= 1e-7


def test_rebuild_is_byte_identical(small_set, tmp_path):
    out, _ = small_set
    again = tmp_path / "again"
    result = run("build-tables", "--config", str(SMALL), "--out", str(again), "--jobs", "1", *FAST)
    assert result.returncode == 0, result.stderr
    assert files_of(again) == files_of(out)


def test_dask_local_cluster_gives_the_same_files(small_set, tmp_path, monkeypatch):
    """Dask workers started with the BLAS pin (as --executor's help tells) build the same files."""
    from uqh_empc.environment import pinned_blas_variables

    distributed = pytest.importorskip("distributed")
    out, _ = small_set
    for key, value in pinned_blas_variables().items():  # the workers (spawned) inherit it
        monkeypatch.setenv(key, value)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        address = cluster.scheduler_address.replace("tcp://", "")
        result = run("build-tables", "--config", str(SMALL), "--out", str(tmp_path / "dask"),
                     "--executor", f"dask://{address}", *FAST)  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert files_of(tmp_path / "dask") == files_of(out)


def _copy_set(out: Path, target: Path) -> Path:
    subprocess.run(["cp", "-r", str(out), str(target)], check=True)
    return target


def test_complete_rebuilds_missing_files_byte_for_byte(small_set, tmp_path):
    out, _ = small_set
    target = _copy_set(out, tmp_path / "partial")
    for name in ("attitude-1.npz", "altitude-2.npz"):
        (target / name).unlink()
    with pytest.raises(Exception, match="missing"):
        load_tables(target)
    result = run("build-tables", "--config", str(SMALL), "--out", str(target), "--complete", "--jobs", "2")
    assert result.returncode == 0, result.stderr
    assert "built 2 of 3 files" in result.stderr
    assert files_of(target) == files_of(out)
    again = run("build-tables", "--config", str(SMALL), "--out", str(target), "--complete")
    assert again.returncode == 0 and "built 0 of 3 files" in again.stderr, again.stderr


def test_complete_refuses_a_rebuild_that_differs_from_the_manifest(small_set, tmp_path):
    import json

    from uqh_empc.runtime.tables import manifest_checksum

    out, _ = small_set
    target = _copy_set(out, tmp_path / "stale")
    manifest = json.loads((target / fmt.MANIFEST).read_text())
    entry = next(c for c in manifest["controllers"] if c["file"] == "altitude-1.npz")
    entry["sha256"] = "0" * 64  # as if another version of the code had built the set
    manifest["checksum"] = manifest_checksum(manifest)
    (target / fmt.MANIFEST).write_text(fmt.json_text(manifest))
    (target / "altitude-1.npz").unlink()
    result = run("build-tables", "--config", str(SMALL), "--out", str(target), "--complete", "--jobs", "1")
    assert result.returncode == 1, result.stderr
    assert "altitude-1" in result.stderr and "sha256" in result.stderr and "Traceback" not in result.stderr
    # the built set records its environment; here it is the same, so the message says so
    assert "build environment -> here: the same platform and packages" in result.stderr, result.stderr
    assert not (target / "altitude-1.npz").exists()
    assert not [p for p in target.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_complete_needs_an_existing_set_and_excludes_force(small_set, tmp_path):
    out, _ = small_set
    one_line_error(run("build-tables", "--config", str(SMALL), "--out", str(tmp_path / "none"), "--complete"), "--complete")
    one_line_error(run("build-tables", "--config", str(SMALL), "--out", str(out), "--complete", "--force"), "--force")
    other = tmp_path / "other.toml"
    other.write_text(SMALL.read_text().replace("p = 3\nm = 1", "p = 4\nm = 1", 1))
    target = _copy_set(out, tmp_path / "cfg")
    (target / "altitude-1.npz").unlink()
    result = run("build-tables", "--config", str(other), "--out", str(target), "--complete")
    assert result.returncode == 1 and "another configuration" in result.stderr, result.stderr


def test_refuses_a_directory_with_other_content_unless_forced(small_set, tmp_path):
    target = tmp_path / "busy"
    target.mkdir()
    (target / "notes.txt").write_text("mine")
    one_line_error(run("build-tables", "--config", str(SMALL), "--out", str(target), *FAST), "--force")
    assert (target / "notes.txt").read_text() == "mine"


def _processes_mentioning(text: str) -> list[int]:
    """Live (not zombie) processes whose command line contains ``text`` (Linux /proc; none elsewhere)."""
    found = []
    if not Path("/proc/self/cmdline").exists():
        return found
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if text in cmdline and state != "Z":
            found.append(int(entry.name))
    return found


def _wait_for_lines(proc: subprocess.Popen, prefixes: tuple[str, ...], timeout: float) -> list[str]:
    """Read ``proc``'s stderr until a line starting with each prefix was seen (or it ends, or ``timeout``)."""
    seen: list[str] = []
    done = threading.Event()

    def read() -> None:
        for line in proc.stderr:
            seen.append(line.decode(errors="replace"))
            if all(any(s.startswith(p) for s in seen) for p in prefixes):
                break
        done.set()

    threading.Thread(target=read, daemon=True).start()
    done.wait(timeout)
    return seen


def test_a_killed_build_leaves_the_previous_set_intact(small_set, tmp_path):
    """SIGTERM while a build runs: the long attitude mode of ``long.toml`` is still building when the
    short altitude modes have reported (a sign on the output, not a fixed sleep)."""
    out, _ = small_set
    target = _copy_set(out, tmp_path / "kept")
    before = files_of(target)
    proc = subprocess.Popen([*CLI, "build-tables", "--config", str(LONG), "--out", str(target), "--force", "--jobs", "2",
                             "--check-samples", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    seen = _wait_for_lines(proc, ("altitude-1: ", "altitude-2: "), timeout=300.0)
    assert proc.poll() is None, f"the build ended before it could be killed: {''.join(seen)}"
    assert not any(line.startswith("attitude-1: ") for line in seen), seen
    os.kill(proc.pid, signal.SIGTERM)
    proc.wait(timeout=60)
    assert files_of(target) == before  # the old set, whole
    # its pool workers do not outlive it (they used to wait on their task pipe forever); Linux /proc
    deadline = time.monotonic() + 10.0
    while _processes_mentioning(str(target)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _processes_mentioning(str(target))
    load_tables(target)
    leftovers = [p.name for p in target.parent.iterdir() if p.name not in ("kept",)]
    for name in leftovers:  # a temporary sibling may stay, but it never loads
        with pytest.raises(Exception):
            load_tables(target.parent / name)


STOP_WITHIN_S = 5.0
"""Issue 26: an interrupted build exits within this many seconds of the signal."""


def _assert_stopped(proc, target: Path, before: dict, signalled: float, expected: int) -> str:
    """The process exited within STOP_WITHIN_S with ``expected`` (or 0 after a commit), the set is
    the old one whole (or the new one whole), no worker outlives it, no leftover loads."""
    proc.wait(timeout=60)
    elapsed = time.monotonic() - signalled
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    assert elapsed <= STOP_WITHIN_S, f"exited {elapsed:.1f} s after the signal"
    assert proc.returncode in (expected, 0), (proc.returncode, err)
    if proc.returncode == expected:
        last = err.strip().splitlines()[-1]
        assert ("interrupted" if expected == 130 else "terminated") in last and "kept as it was" in last, err
        assert "Traceback" not in err and files_of(target) == before  # the old set, whole
    else:  # committed before the signal: a success, never "interrupted"
        assert "interrupted" not in err and "terminated" not in err
    load_tables(target)
    deadline = time.monotonic() + 3.0
    while _processes_mentioning(str(target)) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _processes_mentioning(str(target)), "a build worker outlived the build"
    for leftover in (p for p in target.parent.iterdir() if p != target):  # a temporary sibling never loads
        with pytest.raises(Exception):
            load_tables(leftover)
    return err


@pytest.mark.parametrize("when", ["starting", "first controller done", "long controller running"])
def test_an_interrupt_stops_the_build_within_five_seconds(small_set, tmp_path, when):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it) at several points of a
    build with 2 workers: out within 5 s, exit 130, the old set whole, no worker left (decision F-1)."""
    out, _ = small_set
    target = _copy_set(out, tmp_path / "kept")
    before = files_of(target)
    proc = subprocess.Popen([*CLI, "build-tables", "--config", str(LONG), "--out", str(target), "--force", "--jobs", "2",
                             *FAST], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_sigint)  # fmt: skip
    if when == "starting":
        time.sleep(0.5)  # importing or planning: any moment before the workers report
        seen = []
    else:
        seen = _wait_for_lines(proc, ("altitude-1: ",) if when == "first controller done" else ("altitude-1: ", "altitude-2: "), 300.0)
    assert proc.poll() is None, f"the build ended before it could be interrupted: {''.join(seen)}"
    signalled = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    _assert_stopped(proc, target, before, signalled, 130)


def test_sigterm_stops_the_build_within_five_seconds(small_set, tmp_path):
    out, _ = small_set
    target = _copy_set(out, tmp_path / "kept")
    before = files_of(target)
    proc = subprocess.Popen([*CLI, "build-tables", "--config", str(LONG), "--out", str(target), "--force", "--jobs", "2",
                             *FAST], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    seen = _wait_for_lines(proc, ("altitude-1: ", "altitude-2: "), 300.0)
    assert proc.poll() is None, f"the build ended before it could be terminated: {''.join(seen)}"
    signalled = time.monotonic()
    proc.send_signal(signal.SIGTERM)  # to the main process only, as `kill PID` does
    _assert_stopped(proc, target, before, signalled, 143)


@pytest.mark.slow
def test_ctrl_c_during_the_seed_build_returns_at_once(tmp_path):
    """The reproduction of issue 26's hang: Ctrl-C 8 s into the seed build with 2 workers (it used to
    print 'interrupted' after 44-62 s, and hang for good in 1 run of 9)."""
    target = tmp_path / "new"
    for _ in range(3):
        proc = subprocess.Popen([*CLI, "build-tables", "--out", str(target), "--jobs", "2"], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True,
                            preexec_fn=default_sigint)  # fmt: skip
        time.sleep(8.0)
        assert proc.poll() is None
        signalled = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
        assert time.monotonic() - signalled <= STOP_WITHIN_S and proc.returncode == 130
        assert not target.exists() and not _processes_mentioning(str(target))


@pytest.mark.parametrize(
    ("content", "needles"),
    [
        ("[attitude]\nQQ = 1\n", ("bad.toml", "attitude.QQ", "unknown key")),
        ("[attitude]\np = 2\nm = 3\n", ("bad.toml", "attitude.m")),
        ("[attitude\n", ("bad.toml",)),
    ],
)
def test_bad_config_is_one_line_exit_2(tmp_path, content, needles):
    bad = tmp_path / "bad.toml"
    bad.write_text(content)
    one_line_error(run("build-tables", "--config", str(bad), "--out", str(tmp_path / "x")), *needles)


def test_bad_flags_are_one_line_exit_2(tmp_path):
    one_line_error(run("build-tables", "--config", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "x")), "missing.toml")
    one_line_error(run("build-tables", "--jobs", "0", "--out", str(tmp_path / "x")), "--jobs")
    one_line_error(run("build-tables", "--jobs", "100000", "--out", str(tmp_path / "x")), "--jobs", "at most 1024")
    one_line_error(run("build-tables", "--check-samples", "10" * 10, "--out", str(tmp_path / "x")), "--check-samples", "at most")
    big = tmp_path / "big.toml"
    big.write_text("[attitude]\np = 100000000000000000000\n")  # was accepted, then grew past 10 GB
    one_line_error(run("build-tables", "--config", str(big), "--out", str(tmp_path / "x")), "attitude.p", "<= 100")
    one_line_error(run("build-tables", "--executor", "spark://h:1", "--out", str(tmp_path / "x")), "--executor")


def test_info_prints_the_table_and_refuses_a_missing_set(small_set, tmp_path):
    out, _ = small_set
    result = run("info", "--tables", str(out))
    assert result.returncode == 0, result.stderr
    assert "attitude-1" in result.stdout and result.stdout.strip().splitlines()[-1].startswith("total")
    one_line_error(run("info", "--tables", str(tmp_path / "nowhere")), "nowhere")
    lines = result.stdout.splitlines()
    assert lines[1].startswith("built on ")  # the build environment of the log
    assert "mean" in lines[2]  # the sampled tests per query of each controller
    # --json: the fast layout's resolved list rows, as export-c adds them
    from uqh_empc.export_c import resolved_bytes
    from uqh_empc.runtime import load_tables

    data = json.loads(run("info", "--tables", str(out), "--json").stdout)
    assert data["build_environment"]["cpu"]
    tables = load_tables(out)
    for row in data["controllers"]:
        loop, mode = row["controller"].split("-")
        assert row["resolved_rows_bytes"] == resolved_bytes(tables.controller(loop, int(mode))) > 0


def test_info_stops_quietly_when_its_reader_leaves(small_set):
    """``uqh-empc info | head -1``: a closed pipe ends the command without an error message."""
    out, _ = small_set
    proc = subprocess.Popen([*CLI, "info", "--tables", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader leaves before the first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 1
    assert err == "", err


def test_the_build_log_records_the_environment_and_a_mismatch_names_it(small_set):
    from uqh_empc.environment import PINNED_BLAS_CORE, build_environment, environment_differences, pinned_blas_variables
    from uqh_empc.workers import worker_pool

    out, _ = small_set
    recorded = json.loads((out / fmt.BUILD_LOG).read_text())["environment"]
    with worker_pool(1) as pool:  # a build worker's environment: the pinned kernels
        here = pool.submit(build_environment).result()
    assert recorded == here and here["cpu"] and here["packages"]["numpy"]
    if pinned_blas_variables() and here["blas_kernels"]:
        assert set(here["blas_kernels"].values()) == {PINNED_BLAS_CORE}, here["blas_kernels"]
        assert f"({PINNED_BLAS_CORE} kernels)" in run("info", "--tables", str(out)).stdout.splitlines()[1]
    assert environment_differences(recorded, here) == "the same platform and packages"
    kernels = {**recorded, "blas_kernels": {"numpy": "Prescott"}}
    assert environment_differences(kernels, here).startswith("blas kernels numpy: Prescott -> ")
    other = {**recorded, "cpu": "another CPU", "packages": {**recorded["packages"], "scipy": "0.0"}}
    said = environment_differences(other, here)
    assert said == f"cpu: another CPU -> {here['cpu']}; package scipy: 0.0 -> {here['packages']['scipy']}"
    assert environment_differences(None, here) == "the set records no build environment"


def test_a_build_off_the_pinned_kernels_is_named(monkeypatch):
    from uqh_empc import environment

    monkeypatch.setattr(environment, "_pinned_core", lambda: "Haswell")
    note = environment.unpinned_note({"blas_kernels": {"numpy": "SkylakeX", "scipy": "Haswell"}})
    assert note.startswith("the build ran on OpenBLAS SkylakeX kernels, not the pinned Haswell")
    assert "OPENBLAS_CORETYPE=Haswell" in note
    assert environment.unpinned_note({"blas_kernels": {"numpy": "Haswell"}}) is None
    assert environment.unpinned_note({}) is None and environment.unpinned_note(None) is None
    monkeypatch.setattr(environment, "_pinned_core", lambda: None)
    assert environment.unpinned_note({"blas_kernels": {"numpy": "SkylakeX"}}) is None


def test_info_names_each_controllers_group_and_worst_cases(symmetric_set):
    data = json.loads(run("info", "--tables", str(symmetric_set), "--json").stdout)
    rows = {r["controller"]: r for r in data["controllers"]}
    assert rows["attitude-1"]["stabiliser"] == 16 and rows["attitude-6"]["stabiliser"] == 2
    assert rows["attitude-7"]["representative"] == "attitude-6" and rows["attitude-7"]["regions"] == 0
    tables = load_tables(symmetric_set)
    for name, row in rows.items():
        loop, mode = name.split("-")
        entry = tables.manifest_entry(loop, int(mode))
        if row["representative"] == name:
            assert set(row["worst_case_flops"]) == {"laws", "active-set"}
            assert row["worst_case_flops"] == entry["worst_case_flops"] and all(v > 0 for v in row["worst_case_flops"].values())
            assert row["active_set_bytes_float"] > 0 and row["embedded_bytes_float"] > 0
        else:
            assert row["worst_case_flops"] == {} and row["active_set_bytes_float"] == row["embedded_bytes_float"] > 0
    human = run("info", "--tables", str(symmetric_set)).stdout
    assert "= attitude-6" in human and "stab 16" in human


def test_symmetry_off_stores_every_mode_on_its_whole_box(tmp_path):
    out = tmp_path / "off"
    result = run("build-tables", "--config", str(SMALL), "--out", str(out), "--symmetry", "off", "--jobs", "1", *FAST)
    assert result.returncode == 0, result.stderr
    manifest = load_tables(out).manifest
    assert manifest["symmetry"]["enabled"] is False and manifest["build"]["symmetry"] is False
    for entry in manifest["controllers"]:
        assert entry["representative"] == entry["mode"] and entry["domain"] is None
    one_line_error(run("build-tables", "--config", str(SMALL), "--out", str(out), "--symmetry", "maybe"), "--symmetry")


def test_one_controller_is_built_and_reported_but_not_written(tmp_path):
    """Issue 26: `build-tables --controller NAME` builds only that controller and writes nothing."""
    out = tmp_path / "none"
    result = run("build-tables", "--config", str(SMALL), "--out", str(out), "--controller", "altitude-1", *FAST)
    assert result.returncode == 0, result.stderr
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith("altitude-1: ") and "regions" in lines[0]
    assert "nothing written" in lines[-1] and not out.exists()
    one_line_error(run("build-tables", "--config", str(SMALL), "--controller", "attitude-99"), "--controller", "attitude-99")
    one_line_error(run("build-tables", "--controller", "altitude-1", "--complete"), "--complete")


def test_a_build_that_would_not_fit_the_memory_is_refused(tmp_path):
    """Issue 26: a build stops with its estimate once its regions would not fit the memory free for it
    (here a budget of 300 kB, $UQH_EMPC_MEMORY_BUDGET), instead of growing until the machine swaps."""
    out = tmp_path / "set"
    env = {**os.environ, "UQH_EMPC_MEMORY_BUDGET": "300000"}
    result = subprocess.run([*CLI, "build-tables", "--config", str(SMALL), "--out", str(out), "--jobs", "1", *FAST],
                            capture_output=True, text=True, env=env, timeout=600)  # fmt: skip
    assert result.returncode == 1, result.stderr
    assert "would not fit the memory" in result.stderr and "UQH_EMPC_MEMORY_BUDGET" in result.stderr
    assert "Traceback" not in result.stderr and not out.exists()
    env["UQH_EMPC_MEMORY_BUDGET"] = "lots"
    bad = subprocess.run([*CLI, "build-tables", "--config", str(SMALL), "--out", str(out)], capture_output=True,
                         text=True, env=env, timeout=600)  # fmt: skip
    one_line_error(bad, "UQH_EMPC_MEMORY_BUDGET", "'lots'")
