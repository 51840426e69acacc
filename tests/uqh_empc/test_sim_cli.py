"""``uqh-empc simulate``: JSON output on a clean stdout, CSV and plot files, one-line errors (exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from uqh_empc import cli, runtime

PYTHON_CLI = [sys.executable, "-m", "uqh_empc.cli"]


def test_json_output_is_the_only_stdout(tmp_path):
    csv_path, png_path = tmp_path / "run.csv", tmp_path / "fig.png"
    result = subprocess.run(
        [*PYTHON_CLI, "simulate", "--scenario", "S5", "--controller", "online", "--seed", "1", "--json",
         "--csv", str(csv_path), "--plot", str(png_path)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    payload = json.loads(result.stdout)  # OSQP's C-level prints must not reach stdout
    assert payload["scenario"] == "S5" and payload["seed"] == 1 and payload["controller"] == "online"
    assert payload["passed"] is True
    assert all(isinstance(c["passed"], bool) for c in payload["criteria"])
    assert {"S5.ts_5cm", "S5.modes", "S5.eps"} <= {c["id"] for c in payload["criteria"]}
    assert csv_path.read_text().startswith("t,phi,theta,psi,phi_dot,theta_dot,psi_dot,z,z_ref,U1,U2,U3,U4,")
    assert png_path.stat().st_size > 0


def test_human_output(capfd):
    assert cli.main(["simulate", "--scenario", "S1", "--controller", "online"]) == cli.EXIT_OK
    out = capfd.readouterr().out
    assert out.startswith("S1 seed 0 (online): PASS")
    assert "Polishing" not in out


def one_line_error(capsys, argv, match):
    with pytest.raises(SystemExit) if argv[:1] == ["--bogus"] else _no_exit():
        code = cli.main(argv)
        assert code == cli.EXIT_USAGE
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert match in lines[0]
    assert "Traceback" not in err


class _no_exit:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["simulate", "--scenario", "S9", "--controller", "online"], "unknown scenario 'S9'"),
        (["simulate", "--scenario", "S1", "--seed", "-3", "--controller", "online"],
         "--seed must be a non-negative integer"),
        (["simulate", "--scenario", "S1", "--seed", "one", "--controller", "online"], "got 'one'"),
        (["simulate", "--controller", "online"], "--scenario is required"),
        (["simulate", "--scenario", "S1", "--controller", "magic"], "--controller must be 'explicit', 'explicit-c' or 'online'"),
        (["simulate", "--all", "--scenario", "S1"], "cannot be combined with --all"),
        (["simulate", "--all", "--csv", "x.csv"], "need a single run"),
    ],
)
def test_bad_inputs(capsys, argv, match):
    one_line_error(capsys, argv, match)


def test_explicit_without_a_table_loader(capsys, monkeypatch):
    monkeypatch.delattr(runtime, "load_tables", raising=False)
    one_line_error(capsys, ["simulate", "--scenario", "S1"], "explicit tables are not available yet")


def test_missing_table_set(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(runtime, "load_tables", lambda path: pytest.fail("must not be called"), raising=False)
    missing = tmp_path / "nope"
    argv = ["simulate", "--scenario", "S1", "--tables", str(missing)]
    one_line_error(capsys, argv, f"table set not found: {missing}")


def test_unloadable_table_set(capsys, monkeypatch, tmp_path):
    def load(path):
        raise ValueError(f"{path}/manifest.json: checksum mismatch")

    monkeypatch.setattr(runtime, "load_tables", load, raising=False)
    one_line_error(capsys, ["simulate", "--scenario", "S1", "--tables", str(tmp_path)], "checksum mismatch")


def test_unknown_option_is_one_line(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["simulate", "--bogus"])
    assert exc.value.code == cli.EXIT_USAGE
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unrecognized arguments: --bogus" in err[0]


@pytest.fixture
def one_short_scenario(monkeypatch):
    from uqh_empc.commands import simulate
    from uqh_empc.sim import scenarios

    monkeypatch.setattr(scenarios, "SCENARIO_NAMES", ("S5-lit",))
    monkeypatch.setattr(simulate, "ALL_SEEDS", (0,))


def test_all_table(capsys, one_short_scenario):
    assert cli.main(["simulate", "--all", "--controller", "online"]) == cli.EXIT_OK
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["scenario", "seed", "result"]
    assert out[1].split()[:3] == ["S5-lit", "0", "pass"]
    assert out[-1] == "1/1 runs passed (online controller)"


def test_all_json(capsys, one_short_scenario):
    assert cli.main(["simulate", "--all", "--controller", "online", "--json"]) == cli.EXIT_OK
    payload = json.loads(capsys.readouterr().out)
    assert payload["passed"] is True and [r["scenario"] for r in payload["runs"]] == ["S5-lit"]


def test_an_incomplete_table_set_says_how_to_complete_it(capsys, tmp_path):
    from pathlib import Path

    seed = Path(__file__).resolve().parents[2] / "tables" / "seed"
    if not (seed / "manifest.json").exists():
        pytest.skip("tables/seed/manifest.json is not in this checkout")
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "manifest.json").write_bytes((seed / "manifest.json").read_bytes())
    argv = ["simulate", "--scenario", "S1", "--tables", str(partial)]
    one_line_error(capsys, argv, "11 data files are not built yet: run uqh-empc build-tables --complete")


def test_ctrl_c_stops_simulate_within_five_seconds():
    """Issue 26: an interrupted simulate exits within 5 s with 130 and one line."""
    from interrupt_support import interrupt_after

    # 30 closed loops of the online controller (it prints nothing before the end): minutes of work by its
    # size on any machine, so 3 s in it is at work
    status, elapsed, err = interrupt_after(["simulate", "--all", "--controller", "online"], seconds=3.0)
    assert elapsed <= 5.0 and status == 130
    assert err.strip().splitlines()[-1] == "uqh-empc simulate: interrupted" and "Traceback" not in err
