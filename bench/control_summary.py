"""Summarises bench/control_tuning.sh runs: one row per run directory, and per benchmark and
warm start the pooled Spearman's ρ (SciPy) of surrogate against true-dynamics scores. Each run's
ρ is also read from its report.md and checked against SciPy's."""
import glob
import json
import os
import re
import sys

from scipy.stats import spearmanr

out = sys.argv[1]
rows, pooled = [], {}
for run in sorted(glob.glob(os.path.join(out, "*-seed*"))):
    if not os.path.isdir(run) or not os.path.exists(os.path.join(run, "incumbent.json")):
        continue
    name = os.path.basename(run)
    bench, start, seed = re.match(r"(.+)-(default|none|[^-]+)-seed(\d+)$", name).groups()
    trials = [json.loads(l) for l in open(os.path.join(run, "trials.jsonl"))]
    inc = json.load(open(os.path.join(run, "incumbent.json")))
    pairs = [(t["score"], t["true_score"]) for t in trials
             if t.get("score") is not None and t.get("true_score") is not None]
    s, tr = zip(*pairs) if pairs else ((), ())
    rho = spearmanr(s, tr).statistic if len(set(s)) > 1 and len(set(tr)) > 1 else float("nan")
    report = open(os.path.join(run, "report.md")).read()
    m = re.search(r"scores over \d+ trials: (-?[0-9.]+)", report)
    if m and abs(float(m.group(1)) - rho) > 5e-4:
        sys.exit(f"{name}: report.md gives ρ {m.group(1)}, SciPy {rho:.4f}")
    wall = open(run + ".time").read().split()[-1] if os.path.exists(run + ".time") else "?"
    best_true = min((t for t in tr), default=float("nan"))
    swung = sum(1 for t in tr if t < 10)
    rows.append(f"| {bench} | {start} | {seed} | {len(trials)} | {inc['score']:.2f} | "
                f"{inc.get('true_score') or float('nan'):.2f} | {best_true:.2f} | {swung} | "
                f"{rho:.3f} | {float(wall) / 60 if wall != '?' else float('nan'):.1f} |")
    pooled.setdefault((bench, start), []).extend(pairs)

print("| benchmark | warm start | seed | trials | incumbent (surrogate) | incumbent (true) | "
      "best true of any trial | trials < 10 (true) | Spearman ρ | wall (min) |")
print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
print("\n".join(rows))
print()
for (bench, start), pairs in sorted(pooled.items()):
    s, tr = zip(*pairs)
    rho = spearmanr(s, tr).statistic if len(set(s)) > 1 and len(set(tr)) > 1 else float("nan")
    print(f"- {bench}, warm start {start}: pooled Spearman ρ {rho:.3f} over {len(pairs)} trials")
