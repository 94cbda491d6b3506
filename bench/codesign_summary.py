"""Tabulates the co-design runs in a directory (bench/codesign.sh): per run, the best design's
re-tuned score against the default design's (same re-tuning budget), the improvement, the
designs per hour, and, for runs with --cold-baseline, the warm start's reach: the fraction of
the inner budget at which the warm inner curve first comes within 10 % of the cold run's final
score (median over designs). Usage: python3 bench/codesign_summary.py [DIR]"""
import glob
import json
import os
import statistics
import sys

root = sys.argv[1] if len(sys.argv) > 1 else "bench/results/codesign"


def lines(path):
    if not os.path.exists(path):
        return []
    return [json.loads(l) for l in open(path) if l.strip()]


def reach(warm, cold):
    if not cold or cold[-1] is None:
        return None
    within = cold[-1] + 0.1 * abs(cold[-1])
    for k, b in enumerate(warm):
        if b is not None and b <= within:
            return (k + 1) / len(warm)
    return 1.0


rows = []
print("| run | designs | feasible | default re-tuned | best design | its re-tuned | improvement | designs/h (design time) | designs/h (wall) | warm reach (median) |")
print("|---|---:|---:|---:|---|---:|---:|---:|---:|---:|")
for run in sorted(glob.glob(os.path.join(root, "*/run.json"))):
    d = os.path.dirname(run)
    spec = json.load(open(run))["spec"]
    designs = lines(os.path.join(d, "designs.jsonl"))
    finalists = {f["id"]: f for f in lines(os.path.join(d, "finalists.jsonl"))}
    best = json.load(open(os.path.join(d, "best.json"))) if os.path.exists(os.path.join(d, "best.json")) else None
    default = next((x for x in designs if x["id"] == 0), None)
    feasible = sum(1 for x in designs if x["status"] == "success")
    design_time = sum(x["wall_s"] for x in designs)
    wall_file = d + ".wall"
    wall = sum(float(w) for w in open(wall_file)) if os.path.exists(wall_file) else None
    # The default body's finalist: design 0 is the default body, and in joint mode other
    # trials share it (the finalist is the best of them).
    default_ids = {x["id"] for x in designs if default and x["config"] == default["config"]}
    d_re = next((f["final_score"] for i, f in finalists.items() if i in default_ids), None)
    b_re = best["final_score"] if best else None
    improvement = (d_re - b_re) / d_re * 100 if (d_re and b_re is not None) else None
    # Left out: designs with no neighbour to start from (the first; cold either way), and
    # designs whose cold run found nothing better than the worst score (a never-succeeding
    # cold run is "reached" by any curve at once).
    colds = [x for x in designs if x.get("cold_curve") and x["cold_curve"][0] is not None]
    worst = max((x["cold_curve"][0] for x in colds), default=None)
    reaches = [reach(x["inner_curve"], x["cold_curve"]) for x in colds
               if x.get("warm_started_from") and x["cold_curve"][-1] < worst]
    reaches = [r for r in reaches if r is not None]
    fmt = lambda v, f="{:.3f}": "-" if v is None else f.format(v)
    print(
        f"| {os.path.basename(d)} | {len(designs)} | {feasible} | {fmt(d_re)} | "
        f"{best['design'] if best else '-'} | {fmt(b_re)} | {fmt(improvement, '{:+.1f} %')} | "
        f"{fmt(len(designs) / design_time * 3600 if design_time else None, '{:.0f}')} | "
        f"{fmt(len(designs) / wall * 3600 if wall else None, '{:.0f}')} | "
        f"{fmt(statistics.median(reaches) if reaches else None, '{:.2f}')}"
        f"{f' (over {len(reaches)})' if reaches else ''} |"
    )
