#!/usr/bin/env python3
"""Table of mpcfolio's BO against SMAC3 from the raw files bench/bo_vs_smac.sh writes."""
import json
import statistics
import sys
from collections import defaultdict
from pathlib import Path


def runs(path):
    by_problem = defaultdict(list)
    for line in open(path):
        if line.strip():
            r = json.loads(line)
            by_problem[r["problem"]].append(r)
    return by_problem


def median_best(rs, k):
    return statistics.median(r["best_so_far"][k - 1] for r in rs)


def main():
    out = Path(sys.argv[1] if len(sys.argv) > 1 else "bench/results")
    ours = runs(out / "mpcfolio_bo.jsonl")
    smac = {rf: runs(out / f"smac_hpo_{rf}.jsonl") for rf in ("sklearn", "pyrfr")}
    print("| problem | known min | optimiser | median best @10 / @25 / @50 | ours ≤ it @50 | median wall per run |")
    print("|---|---|---|---|---|---|")
    for p in ["branin", "hartmann6", "mixed10", "autoselect"]:
        a = ours[p]
        fa = [median_best(a, k) for k in (10, 25, 50)]
        rows = [("mpcfolio", a, fa)] + [(f"SMAC3 ({rf} forest)", smac[rf][p], [median_best(smac[rf][p], k) for k in (10, 25, 50)]) for rf in smac]
        for name, rs, f in rows:
            verdict = "" if name == "mpcfolio" else ("yes" if fa[2] <= f[2] else "NO")
            wall = statistics.median(r["wall_s"] for r in rs)
            print(f"| {p} | {a[0]['known_min']:.5g} | {name} | {' / '.join(f'{v:.4g}' for v in f)} | {verdict} | {wall:.2f} s |")
    mine = [json.loads(l) for l in open(out / "mpcfolio_overhead.jsonl") if l.strip()][-1]
    print()
    print("| ask() + tell() with 100 observed trials, 28-hyperparameter AutoSelect space | median | mean |")
    print("|---|---|---|")
    print(f"| mpcfolio (surrogate refitted every ask) | {mine['median_s'] * 1e3:.1f} ms | {mine['mean_s'] * 1e3:.1f} ms |")
    for r in (json.loads(l) for l in open(out / "smac_overhead.jsonl") if l.strip()):
        print(f"| SMAC3 {r['smac_version']} HPO facade, {r['rf']} forest, retrain_after={r['retrain_after']} | "
              f"{r['median_ask_tell_s'] * 1e3:.1f} ms | {r['mean_ask_tell_s'] * 1e3:.1f} ms "
              f"(ratio of means: {r['mean_ask_tell_s'] / mine['mean_s']:.0f}×) |")


if __name__ == "__main__":
    main()
