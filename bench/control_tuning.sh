#!/usr/bin/env bash
# Issue 16's must-reach runs: `tune control` with its defaults (the shipped control portfolio as
# warm start) against the reference's protocol (`--warm-start none`), per benchmark and seed.
# Each run's wall time, incumbent (surrogate and true-dynamics score) and Spearman's ρ go to
# OUT/summary.md (bench/control_summary.py). Resumable: a finished run is kept, an interrupted
# one resumes.
# Usage: bash bench/control_tuning.sh BENCHMARK "SEEDS" ITERS "default none" [OUT] [extra flags]
set -euo pipefail
cd "$(dirname "$0")/.."
BENCH=$1
SEEDS=$2
ITERS=$3
STARTS=$4
OUT=${5:-bench/results/control-tuning}
shift 5 || shift $#
BIN=target/release/mpcfolio
mkdir -p "$OUT"
case "$BENCH" in
    cartpole-swingup) TRAJS=100 STEPS=200 ;;
    *) TRAJS=40 STEPS=200 ;;
esac
DATA="$OUT/$BENCH-${TRAJS}x$STEPS-seed100.npz"
[ -f "$DATA" ] || $BIN data generate --benchmark "$BENCH" --trajs $TRAJS --steps $STEPS \
    --seed 100 -o "$DATA"
for start in $STARTS; do
    for s in $SEEDS; do
        RUN="$OUT/$BENCH-$start-seed$s"
        [ -f "$RUN/incumbent.json" ] && continue
        resume=""
        [ -f "$RUN/run.json" ] && resume="--resume"
        /usr/bin/time -f "%e" -o "$RUN.time" $BIN tune control --benchmark "$BENCH" \
            --data "$DATA" --iters "$ITERS" --warm-start "$start" --seed "$s" --out "$RUN" \
            $resume "$@" 2> "$RUN.log" || { tail -5 "$RUN.log"; exit 1; }
    done
done
python3 bench/control_summary.py "$OUT" > "$OUT/summary.md"
cat "$OUT/summary.md"
