#!/usr/bin/env python3
"""Summarise smac_bench.py JSON lines: per (file, problem) the median over seeds
of the best-so-far after 10 / 25 / all evaluations, its min/max, and the median
wall time per run.  Plain Python, no dependencies:
  python summarize.py results/smac_hpo_*.jsonl [--json]
"""
import argparse
import json
import statistics
from collections import defaultdict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("files", nargs="+")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    a = ap.parse_args()
    groups = defaultdict(list)
    for path in a.files:
        for line in open(path):
            if line.strip():
                r = json.loads(line)
                groups[(r.get("optimizer", "?") + "/" + r.get("rf", "?"), r["problem"])].append(r)
    out = []
    for (opt, prob), runs in groups.items():
        n = min(len(r["best_so_far"]) for r in runs)
        at = lambda i: statistics.median(r["best_so_far"][min(i, n) - 1] for r in runs)  # noqa: E731
        final = [r["best_so_far"][n - 1] for r in runs]
        out.append({"optimizer": opt, "problem": prob, "n_seeds": len(runs), "n_trials": n,
                    "known_min": runs[0]["known_min"], "median_best@10": at(10), "median_best@25": at(25),
                    "median_best@end": statistics.median(final), "min_best@end": min(final),
                    "max_best@end": max(final), "median_wall_s": statistics.median(r["wall_s"] for r in runs)})
    if a.json:
        print(json.dumps(out, indent=1))
        return
    print(f"{'optimizer':18s} {'problem':11s} {'seeds':>5s} {'known':>9s} {'med@10':>9s} {'med@25':>9s} "
          f"{'med@end':>9s} {'min@end':>9s} {'max@end':>9s} {'wall_s':>7s}")
    for o in out:
        print(f"{o['optimizer']:18s} {o['problem']:11s} {o['n_seeds']:5d} {o['known_min']:9.4f} "
              f"{o['median_best@10']:9.4f} {o['median_best@25']:9.4f} {o['median_best@end']:9.4f} "
              f"{o['min_best@end']:9.4f} {o['max_best@end']:9.4f} {o['median_wall_s']:7.1f}")


if __name__ == "__main__":
    main()
