"""``uqh-empc verify`` on the small configuration's table set (built once by the CLI).

A fresh set passes with two oracles; a copy with one law perturbed by 1e-3 fails and the
report names the controller, the regions and the worst parameter; a copy with a region
removed fails the facet-coverage check; bad input is one line on stderr with exit status 2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from uqh_empc.runtime import load_tables
from uqh_empc.verify import chebyshev_centres
from verify_support import arrays_of, empty_region, neighbours, one_line_error, rewrite_set, run

SAMPLES = 600
CONTROLLERS = ("attitude-1", "altitude-1", "altitude-2")
LAW_PERTURBATION = 1e-3


def _json(result) -> dict:
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1, result.stdout
    return json.loads(lines[0])


@pytest.mark.parametrize(("oracle", "samples"), [("osqp", 200), ("daqp", SAMPLES)])
def test_a_fresh_set_passes(small_set, oracle, samples):
    result = run("verify", "--tables", small_set, "--samples", samples, "--oracle", oracle, "--json")
    assert result.returncode == 0, result.stderr
    report = _json(result)
    tol = report["tolerances"]
    assert report["passed"] is True and report["oracle"] == oracle and report["n_failures"] == 0
    assert report["referee"] == ("daqp" if oracle == "osqp" else "osqp")
    assert report["wall_seconds"] > 0 and report["failures"] == []
    # the small configuration is not the seed's: the closed-loop check says why it did not run
    assert report["closed_loop"]["ran"] is False and "seed configuration" in report["closed_loop"]["note"]
    assert [c["controller"] for c in report["controllers"]] == list(CONTROLLERS)
    for c in report["controllers"]:
        assert c["passed"] is True and c["samples"] == samples and c["samples_near_facet"] > 0
        assert 0.0 <= c["p99_error"] <= c["max_error"] <= tol["error"]
        assert c["holes"] == 0 and c["overlaps"] == 0 and c["evaluator_failures"] == 0
        assert c["facets"] > 0 and c["facet_failures"] == 0 and c["facet_pieces"] >= c["facets"]
        assert c["kkt_regions"] == c["regions"] and c["max_kkt"] <= tol["kkt"]
        assert c["oracle_failures"] == 0 and c["closed_loop_points"] is None
        assert len(c["worst_theta"]) == (12 if c["controller"].startswith("attitude") else 5)


def test_the_human_table_and_the_summary_lines(small_set):
    result = run("verify", "--tables", small_set, "--samples", 200, "--oracle", "daqp", "--no-closed-loop")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("controller"))
    assert lines[header].split()[:4] == ["controller", "samples", "max", "err"]
    rows = [line.split() for line in lines[header + 1 : header + 1 + len(CONTROLLERS)]]
    assert [r[0] for r in rows] == list(CONTROLLERS) and all(r[-1] == "yes" for r in rows)
    assert any(line.startswith("tolerances: |du0 err| <= 1e-07") for line in lines)
    assert "closed loop: skipped (not requested)" in result.stdout
    assert lines[-1].startswith("verify: PASS")
    # not a terminal: one summary line per controller on stderr
    for name in CONTROLLERS:
        assert sum(line.startswith(f"{name}: ") for line in result.stderr.splitlines()) == 1, result.stderr


def test_a_perturbed_law_fails_and_is_located(small_set, tmp_path):
    arrays = arrays_of(small_set, "attitude-1.npz")
    table = load_tables(small_set).controller("attitude", 1)
    _, radii = chebyshev_centres(table)
    region = int(np.argmax(radii))
    law = int(arrays["region_law"][region, 0])
    users = set(np.flatnonzero(arrays["region_law"][:, 0] == law).tolist())
    bad = {k: v.copy() for k, v in arrays.items()}
    bad["laws"][arrays["law_offsets"][0] + law, -1] += LAW_PERTURBATION  # U2's law: du0 off by 1e-3
    copy = rewrite_set(small_set, tmp_path / "perturbed", {"attitude-1.npz": bad})
    result = run("verify", "--tables", copy, "--samples", SAMPLES, "--oracle", "daqp", "--json")
    assert result.returncode == 1, result.stderr
    report = _json(result)
    assert report["passed"] is False
    by_name = {c["controller"]: c for c in report["controllers"]}
    assert by_name["altitude-1"]["passed"] and by_name["altitude-2"]["passed"]
    att = by_name["attitude-1"]
    scale = float(arrays["u_max"][0] - arrays["u_min"][0])
    assert att["passed"] is False
    assert att["max_error"] == pytest.approx(LAW_PERTURBATION / scale, rel=1e-3)
    assert att["worst_region"] in users
    # the worst parameter lies in a region of the perturbed law
    holder = table.locate_regions(np.array(att["worst_theta"]), tol=1e-8)[0]
    assert int(arrays["region_law"][holder, 0]) == law
    failures = [f for f in report["failures"] if f["check"] == "equivalence"]
    assert failures and all(f["controller"] == "attitude-1" and f["region"] in users for f in failures)
    assert all(len(f["theta"]) == 12 and f["value"] > report["tolerances"]["error"] for f in failures)
    assert region in {f["region"] for f in failures}
    # the KKT check at the centres sees the wrong law too, in the regions that use it
    assert {f["region"] for f in report["failures"] if f["check"] == "kkt"} <= users
    # the human table names them as well
    human = run("verify", "--tables", copy, "--samples", 100, "--oracle", "daqp", "--controller", "attitude-1")
    assert human.returncode == 1
    named = [line.split()[2].rstrip(":") for line in human.stdout.splitlines() if ": equivalence " in line]
    assert named and {int(r) for r in named} <= users, human.stdout
    assert human.stdout.strip().splitlines()[-1].startswith("verify: FAIL")


def test_a_removed_region_fails_the_facet_coverage(small_set, tmp_path):
    arrays = arrays_of(small_set, "altitude-1.npz")
    table = load_tables(small_set).controller("altitude", 1)
    _, radii = chebyshev_centres(table)
    region = int(np.argmax(radii))
    copy = rewrite_set(small_set, tmp_path / "holed", {"altitude-1.npz": empty_region(arrays, region)})
    # few samples: the coverage check does not depend on them
    result = run("verify", "--tables", copy, "--samples", 5, "--oracle", "daqp", "--json", "--controller", "altitude-1")
    assert result.returncode == 1, result.stderr
    report = _json(result)
    (alt,) = report["controllers"]
    assert alt["facet_failures"] > 0 and not alt["passed"]
    facet = [f for f in report["failures"] if f["check"] == "facet"]
    assert len(facet) == alt["facet_failures"]
    around = neighbours(arrays, region)
    assert {f["region"] for f in facet} <= around
    for f in facet:  # the point beyond the uncovered facet is where the removed region was
        t = table.unit(np.array(f["theta"]))
        assert table.violation(region, t) <= 1e-6


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("--tables", "{tmp}/nowhere"), ("--tables", "nowhere")),
        (("--tables", "{tmp}/afile"), ("--tables", "afile", "not a table set directory")),
        (("--tables", "{tmp}/notaset"), ("--tables", "manifest.json")),
        (("--samples", "0"), ("--samples", "'0'")),
        (("--samples", "-5"), ("--samples", "'-5'")),
        (("--samples", "abc"), ("--samples", "'abc'")),
        (("--samples", "100000000000000000000"), ("--samples", "at most 100000000")),
        (("--oracle", "gurobi"), ("--oracle", "gurobi")),
        (("--seed", "-1"), ("--seed",)),
        (("--referee", "cplex"), ("--referee", "cplex")),
        (("--controller", "attitude-7"), ("--controller", "attitude-7")),
    ],
)
def test_bad_input_is_one_line_exit_2(small_set, tmp_path, args, needles):
    (tmp_path / "afile").write_text("not a directory")
    (tmp_path / "notaset").mkdir()
    (tmp_path / "notaset" / "readme.txt").write_text("hello")
    args = [a.format(tmp=tmp_path) for a in args]
    if "--tables" not in args:
        args += ["--tables", str(small_set)]
    one_line_error(run("verify", *args), *needles)


def test_quick_mode_and_progress_with_the_time_left(small_set):
    """Issue 26: `verify --quick` says what it gives up, and each controller's line tells how far it is."""
    result = run("verify", "--tables", small_set, "--quick")
    assert result.returncode == 0, result.stderr
    lines = result.stderr.splitlines()
    assert lines[0].startswith("uqh-empc verify: quick: 1000 samples per controller") and "no closed-loop" in lines[0]
    done = [line for line in lines if ": 1000 samples, " in line]
    assert len(done) == len(load_tables(small_set).controllers)
    assert "[1/" in done[0] and "s elapsed, about" in done[0] and "left]" not in done[-1]
    assert "closed loop: skipped" in result.stdout
    # an explicit --samples or --oracle wins over --quick's
    again = run("verify", "--tables", small_set, "--quick", "--samples", 7, "--controller", "altitude-1", "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["controllers"][0]["samples"] == 7


def test_ctrl_c_stops_verify_within_five_seconds(small_set):
    """Issue 26: an interrupted verify exits within 5 s with 130 and one line."""
    from interrupt_support import interrupt_after

    # 20,000 OSQP samples per controller: after the first controller's line the next two are at work
    status, elapsed, err = interrupt_after(["verify", "--tables", str(small_set), "--samples", "20000", "--oracle", "osqp"],
                                           line=": 20000 samples, ")  # fmt: skip
    assert elapsed <= 5.0 and status == 130
    assert err.strip().splitlines()[-1] == "uqh-empc verify: interrupted" and "Traceback" not in err
