#!/usr/bin/env bash
# Does the warm start pay? On meta-test datasets of `data paper` (none of them in the default
# portfolio's meta-training list), tune ITERS trials per seed with `--portfolio default` and with
# `--portfolio none` (the Sobol design), and report the median over seeds of the best-so-far CV
# RMSE at iterations 10 and ITERS, and the curves (bench/results/warm-start/curves.md).
# Resumable: a finished run is kept, an interrupted one resumes.
# Usage: bash bench/warm_start.sh [OUT_DIR] [DATASETS] [SEEDS] [ITERS]
# BIN=path runs that binary instead of building target/release/mpcfolio (a copy keeps a long
# run on one build while the tree changes).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-bench/results/warm-start}
DATASETS=${2:-"HopperBigThigh PendulumSwingup Walker2dSmall"}
SEEDS=${3:-"0 1 2"}
ITERS=${4:-20}
if [ -z "${BIN:-}" ]; then
    BIN=target/release/mpcfolio
    cargo build --release --locked -q
fi
mkdir -p "$OUT"
PAPER=data/paper
[ -f "$PAPER/manifest.json" ] || $BIN data paper --out "$PAPER"
for d in $DATASETS; do
    for s in $SEEDS; do
        for p in default none; do
            RUN="$OUT/$d-$p-seed$s"
            [ -f "$RUN/incumbent.json" ] && continue
            resume=""
            [ -f "$RUN/run.json" ] && resume="--resume"
            $BIN tune model --data "$PAPER/$d.npz" --iters "$ITERS" --portfolio "$p" --jobs 2 \
                --timeout 600 --seed "$s" --out "$RUN" $resume
        done
    done
done
python3 - "$OUT" "$ITERS" $DATASETS <<'PY' | tee "$OUT/curves.md"
import json, statistics, sys
out, iters, datasets = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
seeds = sorted({p.rsplit("seed", 1)[1] for p in __import__("os").listdir(out) if "seed" in p})
def curve(run):
    trials = [json.loads(l) for l in open(f"{run}/trials.jsonl")]
    trials.sort(key=lambda t: t["id"])
    best, c = float("inf"), []
    for t in trials[:iters]:
        if t.get("score") is not None:
            best = min(best, t["score"])
        c.append(best)
    return c
print("| dataset | iteration | median best, default portfolio | median best, none | default better |")
print("|---|---|---|---|---|")
for d in datasets:
    curves = {p: [curve(f"{out}/{d}-{p}-seed{s}") for s in seeds] for p in ("default", "none")}
    for k in sorted({10, iters}):
        med = {p: statistics.median(c[k - 1] for c in curves[p]) for p in curves}
        print(f"| {d} | {k} | {med['default']:.6g} | {med['none']:.6g} | {'yes' if med['default'] < med['none'] else 'no'} |")
print()
print("Median best-so-far by iteration (default / none):")
for d in datasets:
    curves = {p: [curve(f"{out}/{d}-{p}-seed{s}") for s in seeds] for p in ("default", "none")}
    row = lambda p: " ".join(f"{statistics.median(c[i] for c in curves[p]):.4g}" for i in range(iters))
    print(f"- {d}: default {row('default')}")
    print(f"  {' ' * len(d)}  none    {row('none')}")
PY
