"""Why the longest candidate list of a controller cannot be split (decision W-1), measured.

For the longest list leaf of each stored controller of a table set (laws arrays):

- **meet**: how many of the list's regions meet the leaf's cell (the cell = the box and the
  splits on the leaf's path; one Chebyshev LP per region): the list is exact, not an artefact of
  the tree's slab over-approximation, when nearly all do;
- **common point**: the smallest, over the cell, of the largest row violation among all the
  regions (one LP): 0 when every region's closure holds one common point (a fan around a vertex,
  which any cell containing that point must list whole), positive when there is none;
- **radius**: quantiles of the regions' Chebyshev radii in the cell (normalised units);
- **best split**: for the coordinate axes and the principal directions of the regions' centres,
  each region's exact extent inside the cell along the direction (two LPs per region), and the
  split at 17 quantiles of the centres that leaves the smaller larger child: its fraction of the
  list (the tree's rule takes a split only at <= 0.8; T-5).

Usage::

    python benchmarks/long_list_anatomy.py [--tables tables/seed] [--controller attitude-6] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

from uqh_empc.runtime import load_tables

ROOT = Path(__file__).resolve().parents[1]


def leaf_cells(a: dict) -> dict[int, np.ndarray]:
    """List ``g`` -> the rows ``[d, c]`` (``d' t <= c``) of its leaf's path."""
    n = a["tree_hp"].shape[1] - 1
    paths: dict[int, list] = {0: []}
    cells = {}
    stack = [0]
    while stack:
        k = stack.pop()
        h = int(a["node_hp"][k])
        if h >= 0:
            row, left = a["tree_hp"][h], int(a["node_next"][k])
            paths[left], paths[left + 1] = paths[k] + [row], paths[k] + [-row]
            stack += [left, left + 1]
        elif h == -2:
            cells[int(a["node_next"][k])] = np.array(paths[k]).reshape(-1, n + 1)
    return cells


def region_rows(a: dict, r: int) -> np.ndarray:
    """Rows ``[a, b]`` (``a' t <= b``) of region ``r``."""
    q = a["region_rows"][a["region_offsets"][r] : a["region_offsets"][r + 1]]
    return np.sign(q)[:, None] * a["hyperplanes"][np.abs(q) - 1]


def _lp(c, A, b, n):
    return linprog(c, A_ub=A, b_ub=b, bounds=[(-1, 1)] * n + [(None, 1)] * (len(c) - n), method="highs")


def chebyshev(rows: np.ndarray) -> tuple[float, np.ndarray | None]:
    """Largest ball in ``rows`` within the box (rows normalised): radius (-inf if empty), centre."""
    n = rows.shape[1] - 1
    norms = np.linalg.norm(rows[:, :n], axis=1)
    res = _lp(np.r_[np.zeros(n), -1.0], np.hstack([rows[:, :n], norms[:, None]]), rows[:, n], n)
    return (-res.fun, res.x[:n]) if res.status == 0 else (-np.inf, None)


def anatomy(table, directions: int = 4) -> dict:
    """The measures of the module docstring for the longest list of ``table``."""
    a = table.arrays
    n = table.n_theta
    lengths = np.diff(a["list_offsets"])
    g = int(np.argmax(lengths))
    cell = leaf_cells(a)[g]
    listed = a["list_regions"][a["list_offsets"][g] : a["list_offsets"][g + 1]]
    meets = [(r, *chebyshev(np.vstack([region_rows(a, r), cell]))) for r in listed]
    inside = [(r, rad, x) for r, rad, x in meets if rad > 0]
    stacked = np.vstack([region_rows(a, r) for r in listed])
    res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.hstack([stacked[:, :n], -np.ones((len(stacked), 1))]),
                  b_ub=stacked[:, n], bounds=[(-1, 1)] * n + [(None, None)], method="highs")  # fmt: skip
    radii = np.array([rad for _, rad, _ in inside])
    centres = np.array([x for _, _, x in inside])
    _, _, vt = np.linalg.svd(centres - centres.mean(axis=0))
    splits = []
    for d in [*np.eye(n), *vt[:directions]]:
        lo, hi = [], []
        for r, _, _ in inside:
            rows = np.vstack([region_rows(a, r), cell])
            lo.append(linprog(d, A_ub=rows[:, :n], b_ub=rows[:, n], bounds=[(-1, 1)] * n, method="highs").fun)
            hi.append(-linprog(-d, A_ub=rows[:, :n], b_ub=rows[:, n], bounds=[(-1, 1)] * n, method="highs").fun)
        lo, hi = np.array(lo), np.array(hi)
        larger = min(max(int(np.sum(lo < c)), int(np.sum(hi > c))) for c in np.quantile(centres @ d, np.linspace(0.1, 0.9, 17)))
        splits.append({"direction": d.round(4).tolist(), "larger_child": larger,
                       "extent_median": float(np.median(hi - lo)), "cell_extent": float(hi.max() - lo.min())})  # fmt: skip
    best = min(splits, key=lambda s: s["larger_child"])
    return {
        "list": g, "length": int(listed.size), "depth": int(cell.shape[0]), "meet_cell": len(inside),
        "common_point_violation": float(res.fun), "radius_quantiles": np.quantile(radii, [0, 0.1, 0.5, 0.9, 1]).tolist(),
        "best_split_larger_child": best["larger_child"], "best_split_fraction": best["larger_child"] / len(inside),
        "splits": splits,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tables", type=Path, default=ROOT / "tables" / "seed")
    ap.add_argument("--controller", nargs="*", default=None, help="e.g. attitude-6 (default: every stored controller)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    tables = load_tables(args.tables, "laws")
    names = args.controller or [f"{loop}-{mode}" for loop, mode in tables.controllers
                                if tables.manifest_entry(loop, mode)["representative"] == mode]  # fmt: skip
    out = {}
    for name in names:
        loop, mode = name.rsplit("-", 1)
        t0 = time.perf_counter()
        r = out[name] = anatomy(tables.controller(loop, int(mode)))
        q = r["radius_quantiles"]
        print(f"{name:11s} longest list {r['length']:5d} (depth {r['depth']:2d}): {r['meet_cell']} meet its cell; "
              f"common point: max violation {r['common_point_violation']:.3g}; Chebyshev radius median {q[2]:.2g} "
              f"(10 % {q[1]:.2g}); best split leaves {r['best_split_larger_child']} "
              f"({r['best_split_fraction']:.2f}) ({time.perf_counter() - t0:.0f} s)", flush=True)  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
