"""Each method against the best classical method of every cell of a tbde-eval results.csv.

The best classical method of a cell is the one with the lowest mean exploration time there; the
ratio of mean times over the paired episodes (same map, run, team and range) comes with a paired
bootstrap 95 % interval. Prints one JSON object per (cell, method).

    python bench/best_classical.py runs/table2/paper/results.csv --methods tbde_net dme_drl
"""

from __future__ import annotations

import argparse
import csv
import json
from collections import defaultdict

import numpy as np

from tbde.methods.registry import CLASSICAL_METHODS


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("results")
    p.add_argument("--methods", nargs="+", required=True)
    p.add_argument("--key", default="time_s")
    p.add_argument("--boot", type=int, default=2000)
    args = p.parse_args()
    cells: dict = defaultdict(lambda: defaultdict(dict))
    with open(args.results) as f:
        for r in csv.DictReader(f):
            if r["completed"] in ("True", "true", "1"):
                cell = (int(r["team_size"]), float(r["comm_range_m"]))
                cells[cell][r["method"]][(r["map_id"], r["run"])] = float(r[args.key])
    rng = np.random.default_rng(0)
    for cell in sorted(cells):
        by = cells[cell]
        classical = [m for m in by if m in CLASSICAL_METHODS and m != "random_frontier"]
        best = min(classical, key=lambda m: np.mean(list(by[m].values())))
        for m in args.methods:
            if m not in by:
                continue
            pairs = sorted(set(by[m]) & set(by[best]))
            a = np.array([by[m][k] for k in pairs])
            b = np.array([by[best][k] for k in pairs])
            idx = rng.integers(len(pairs), size=(args.boot, len(pairs)))
            boot = a[idx].sum(1) / b[idx].sum(1)
            print(json.dumps({"team": cell[0], "comm_m": cell[1], "method": m, "best_classical": best,
                              "pairs": len(pairs), "ratio_of_means": round(float(a.sum() / b.sum()), 4),
                              "ci95": [round(float(np.percentile(boot, 2.5)), 4),
                                       round(float(np.percentile(boot, 97.5)), 4)]}))


if __name__ == "__main__":
    main()
