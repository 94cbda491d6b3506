#!/usr/bin/env bash
# mpcfolio's BO and SMAC3's HPO facade side by side in one run: the same four problems,
# spaces, seeds (0-9) and budget (50 evaluations), then the ask() overhead with 100 observed
# trials in the 28-hyperparameter AutoSelect-shaped space. Writes raw results to
# bench/results/ and prints the table recorded in BENCHMARKS.md.
#   bash bench/bo_vs_smac.sh            (needs scripts/setup-peers.sh once)
set -euo pipefail
cd "$(dirname "$0")/.."
PY="${PEERS_VENV:-/opt/mpcfolio-peers/venv}/bin/python"
[ -x "$PY" ] || { echo "SMAC3 is not installed: run scripts/setup-peers.sh first" >&2; exit 1; }
OUT=bench/results
mkdir -p "$OUT"
SEEDS="${SEEDS:-0-9}"
cargo bench --bench bo --locked -- quality --seeds "$SEEDS" --n-trials 50 --out "$OUT/mpcfolio_bo.jsonl"
for rf in sklearn pyrfr; do
    rm -f "$OUT/smac_hpo_$rf.jsonl"
    "$PY" bench/peers/smac_bench.py --problem all --seeds "$SEEDS" --n-trials 50 --rf "$rf" --out "$OUT/smac_hpo_$rf.jsonl"
done
cargo bench --bench bo --locked -- overhead --observed 100 --asks 20 --out "$OUT/mpcfolio_overhead.jsonl"
rm -f "$OUT/smac_overhead.jsonl"
for rf in sklearn pyrfr; do
    "$PY" bench/peers/smac_overhead.py --rf "$rf" --out "$OUT/smac_overhead.jsonl"
    "$PY" bench/peers/smac_overhead.py --rf "$rf" --retrain-after 1 --out "$OUT/smac_overhead.jsonl"
done
python3 bench/compare_bo.py "$OUT"
