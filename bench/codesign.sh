#!/usr/bin/env bash
# Co-design in true-dynamics mode (issue figures in BENCHMARKS.md, "Co-design"): one robot,
# one seed, DESIGNS designs × INNER inner trials, the finalists re-tuned at 3× INNER; a run
# that was stopped resumes. Then bench/codesign_summary.py tabulates every run in OUT.
# Usage: bash bench/codesign.sh ROBOT SEED [DESIGNS] [INNER] [PLAN_SUBSTEPS] [EXTRA ARGS...]
# PLAN_SUBSTEPS `-` leaves the planner at the robot's own step (data-driven mode plans with a
# learned model: OUT=bench/results/codesign/data-driven bash bench/codesign.sh cartpole-urdf 0
# 8 10 - --inner data-driven).
set -euo pipefail
cd "$(dirname "$0")/.."
ROBOT=$1
SEED=$2
DESIGNS=${3:-40}
INNER=${4:-10}
PLAN=${5:-2}
shift $(( $# < 5 ? $# : 5 ))
OUT=${OUT:-bench/results/codesign}
if [ -z "${BIN:-}" ]; then
    BIN=target/release/mpcfolio
    cargo build --release --locked -q
fi
mkdir -p "$OUT"
RUN=$OUT/$ROBOT-s$SEED${TAG:+-$TAG}
resume=()
[ -f "$RUN/run.json" ] && resume=(--resume)
plan=()
[ "$PLAN" = "-" ] || plan=(--plan-substeps "$PLAN")
start=$(date +%s.%N)
"$BIN" codesign --design "examples/codesign/$ROBOT.toml" --out "$RUN" --designs "$DESIGNS" \
    --inner-iters "$INNER" "${plan[@]}" --seed "$SEED" --jobs 2 "${resume[@]}" "$@" \
    2>"$RUN.log" | tee "$RUN.out"
end=$(date +%s.%N)
python3 -c "print(f'{$end - $start:.1f}')" >> "$RUN.wall"
