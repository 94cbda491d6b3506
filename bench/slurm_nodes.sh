#!/usr/bin/env bash
# A matrix stage on an 8-node Slurm on this machine (8 slurmd, each a node of 2 CPUs; Debian's
# Slurm has multiple-slurmd support): every cell placed, and the driver's own CPU use.
# The candidates are tuned locally first (16 small datasets); then the matrix (16 datasets ×
# the distinct candidates, at least 64 units) runs with --executor slurm --jobs 16.
# Results: bench/results/slurm/nodes-TRAJSxSTEPS.md. Usage: bash bench/slurm_nodes.sh [OUT]
# [TRAJS] [STEPS] (the datasets' size, 8 x 60 by default). MODELS (arx,sindy,koopman), ITERS (12)
# and PER (datasets per benchmark, 4) choose the candidates: MODELS=mlp makes cells of seconds.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-bench/results/slurm}
TRAJS=${2:-8}
STEPS=${3:-60}
MODELS=${MODELS:-arx,sindy,koopman}
ITERS=${ITERS:-12}
PER=${PER:-4}
TAG=${TRAJS}x${STEPS}
[ "$MODELS" = arx,sindy,koopman ] || TAG=$TAG-${MODELS//,/-}
if [ -z "${BIN:-}" ]; then
    BIN=target/release/mpcfolio
    cargo build --release --locked -q
fi
BIN=$(realpath "$BIN")
mkdir -p "$OUT"
WORK=$(mktemp -d /tmp/sln.XXXX)
CLUSTER=$(mktemp -d /tmp/sl.XXXX)
trap 'bash scripts/slurm-local.sh stop "$CLUSTER"; rm -rf "$WORK" "$CLUSTER"' EXIT
SLURM_LOCAL_PORT=${SLURM_LOCAL_PORT:-17500} bash scripts/slurm-local.sh start "$CLUSTER" 2 8
export SLURM_CONF=$CLUSTER/slurm.conf

sets=()
i=0
for b in pendulum-swingup cartpole-swingup double-integrator cartpole-swingup-v2; do
    for seed in $(seq 1 "$PER"); do
        f=$WORK/d$i.npz
        "$BIN" data generate --benchmark $b --trajs $TRAJS --steps $STEPS --seed $((seed * 7 + i)) -o "$f" >/dev/null
        sets+=("$f")
        i=$((i + 1))
    done
done
"$BIN" meta init --datasets "${sets[@]}" --iters "$ITERS" --models "$MODELS" --seed 2 \
    --out "$WORK/meta" >/dev/null
"$BIN" meta run "$WORK/meta" --jobs 2 >/dev/null 2>&1
rm -f "$WORK/meta/matrix.jsonl" "$WORK/meta/matrix.csv" "$WORK/meta"/portfolio-*.json
/usr/bin/time -f "%U %S %e" -o "$WORK/time" \
    "$BIN" meta run "$WORK/meta" --executor slurm --jobs 16 >/dev/null 2>"$WORK/driver.log"

python3 - "$WORK" <<'PY' | tee "$OUT/nodes-$TAG.md"
import collections, glob, json, sys
work = sys.argv[1]
user, system, wall = map(float, open(f"{work}/time").read().split())
cells = [json.loads(l) for l in open(f"{work}/meta/matrix.jsonl")]
results = [json.load(open(f)) for f in glob.glob(f"{work}/meta/slurm/jobs/*.result.json")]
nodes = collections.Counter(r.get("node") for r in results)
ok = sum(1 for c in cells if c["status"] == "success")
print(f"| cells | succeeded | result files | nodes used | driver CPU (user + sys) | wall | driver CPU / wall |")
print(f"|---:|---:|---:|---|---:|---:|---:|")
print(f"| {len(cells)} | {ok} | {len(results)} | {len(nodes)}: "
      + ", ".join(f"{n} {k}" for n, k in sorted(nodes.items(), key=lambda x: str(x[0])))
      + f" | {user + system:.2f} s | {wall:.1f} s | {100 * (user + system) / wall:.1f} % |")
PY
