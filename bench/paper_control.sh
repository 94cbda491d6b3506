#!/usr/bin/env bash
# The paper's control experiment (reference §6) over seeds: for each seed, tune a cart-pole
# model over AutoSelect (ITERS trials, 3-fold CV) on 100 × 200 swing-up data, then score the
# paper's fixed iLQR (horizon 25, frequency 1, max_iter 20) and cost planning with that model,
# on the true dynamics (0–10, lower is better). Resumable: a finished seed is kept, an
# interrupted one resumes. Usage: bash bench/paper_control.sh [OUT_DIR] [SEEDS] [ITERS]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-bench/results/paper-control}
SEEDS=${2:-"0 1 2 3 4"}
ITERS=${3:-20}
BIN=target/release/mpcfolio
cargo build --release --locked -q
mkdir -p "$OUT"
DATA="$OUT/cartpole-100x200-seed100.npz"
[ -f "$DATA" ] || $BIN data generate --benchmark cartpole-swingup --trajs 100 --steps 200 \
    --seed 100 -o "$DATA"
TABLE="$OUT/scores.md"
echo "| seed | tuned model | CV one-step RMSE | paper iLQR score (true dynamics) | termination |" > "$TABLE"
echo "|---|---|---|---|---|" >> "$TABLE"
for s in $SEEDS; do
    RUN="$OUT/model-seed$s"
    if [ ! -f "$RUN/model.json" ]; then
        resume=""
        [ -f "$RUN/run.json" ] && resume="--resume"
        $BIN tune model --data "$DATA" --iters "$ITERS" --jobs 2 --timeout 300 --seed "$s" \
            --out "$RUN" $resume
    fi
    EVAL="$OUT/eval-seed$s.json"
    [ -f "$EVAL" ] || $BIN control eval --controller examples/controllers/cartpole-paper-ilqr.json \
        --model "$RUN" --json -o "$OUT/eval-seed$s.npz" > "$EVAL"
    python3 - "$RUN" "$EVAL" "$s" >> "$TABLE" <<'PY'
import json, sys
run, ev, seed = sys.argv[1:]
inc = json.load(open(f"{run}/incumbent.json"))
e = json.load(open(ev))["episodes"][0]
model = inc.get("class", "?")
print(f"| {seed} | {model} | {inc['score']:.4f} | {e['score']:.2f} | {e['termination']['kind']} |")
PY
done
cat "$TABLE"
