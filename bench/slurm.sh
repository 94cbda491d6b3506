#!/usr/bin/env bash
# The Slurm executor against local workers on this machine, in one run: a private single-node
# Slurm (scripts/slurm-local.sh), then
#   1. a 200-trial tuning of ARX and SINDy (units of milliseconds: batching must keep it under
#      2x local; ARX alone has only 10 configurations in its space),
#   2. a 100-trial MLP tuning (`--jobs 2`: within 15 % of local), on the same 100 MLP
#      configurations for both executors (a portfolio of 100 seeded random configurations,
#      so the design, not the completion order, fixes what runs),
# each with --executor local and --executor slurm, and the scheduling overhead per Slurm task
# (submission to the task's start) and per list handed to a lingering task (hand-off to the
# unit's start), from slurm/submissions.jsonl and the result files.
# Results: bench/results/slurm/summary.md. Usage: bash bench/slurm.sh [OUT] [MLP_ITERS]
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-bench/results/slurm}
MLP_ITERS=${2:-100}
if [ -z "${BIN:-}" ]; then
    BIN=target/release/mpcfolio
    cargo build --release --locked -q
fi
BIN=$(realpath "$BIN")
mkdir -p "$OUT"
WORK=$(mktemp -d /tmp/slb.XXXX)
CLUSTER=$(mktemp -d /tmp/sl.XXXX)
trap 'bash scripts/slurm-local.sh stop "$CLUSTER"; rm -rf "$WORK" "$CLUSTER"' EXIT
bash scripts/slurm-local.sh start "$CLUSTER"
export SLURM_CONF=$CLUSTER/slurm.conf

"$BIN" data generate --benchmark pendulum-swingup --trajs 20 --steps 100 --seed 5 -o "$WORK/pendulum.npz" >/dev/null
"$BIN" data generate --benchmark cartpole-swingup --trajs 20 --steps 100 --seed 6 -o "$WORK/cartpole.npz" >/dev/null

# 100 seeded random configurations of the MLP's space, as a portfolio.
python3 - "$WORK/mlp-configs.json" "$MLP_ITERS" <<'PY'
import json, random, sys
rng = random.Random(7)
configs = []
for _ in range(int(sys.argv[2])):
    layers = rng.randint(1, 4)
    c = {"model": "MLP", "MLP:n_hidden_layers": str(layers),
         "MLP:nonlintype": rng.choice(["relu", "tanh", "sigmoid", "selu"]),
         "MLP:lr": 10 ** rng.uniform(-5, 0), "MLP:batchnorm": rng.choice(["false", "true"])}
    for k in range(1, layers + 1):
        c[f"MLP:hidden_size_{k}"] = rng.randint(16, 256)
    configs.append(c)
json.dump(configs, open(sys.argv[1], "w"))
PY
"$BIN" portfolio import --configs "$WORK/mlp-configs.json" -o "$WORK/mlp-portfolio.json" >/dev/null

run() { # run NAME EXECUTOR MODELS ITERS DATA [PORTFOLIO]
    local start end
    start=$(date +%s.%N)
    "$BIN" tune model --data "$5" --models "$3" --iters "$4" --jobs 2 --portfolio "${6:-none}" \
        ${6:+--portfolio-size "$4"} --seed 0 --timeout 600 --executor "$2" --out "$WORK/$1" \
        2>"$WORK/$1.log" >/dev/null
    end=$(date +%s.%N)
    python3 -c "print(f'{$end - $start:.2f}')" > "$WORK/$1.wall"
}

# The tiny runs take seconds and this machine's speed drifts: three alternating pairs.
for k in 1 2 3; do
    run tiny-local-$k local arx,sindy 200 "$WORK/pendulum.npz"
    run tiny-slurm-$k slurm arx,sindy 200 "$WORK/pendulum.npz"
done
run mlp-local local mlp "$MLP_ITERS" "$WORK/cartpole.npz" "$WORK/mlp-portfolio.json"
run mlp-slurm slurm mlp "$MLP_ITERS" "$WORK/cartpole.npz" "$WORK/mlp-portfolio.json"

# Keep each run's trials and Slurm records (the work directory goes at exit).
for r in tiny-local-1 tiny-slurm-1 tiny-local-2 tiny-slurm-2 tiny-local-3 tiny-slurm-3 mlp-local mlp-slurm; do
    mkdir -p "$OUT/$r"
    cp "$WORK/$r/trials.jsonl" "$WORK/$r.wall" "$OUT/$r/"
    if [ -d "$WORK/$r/slurm" ]; then
        cp "$WORK/$r/slurm/submissions.jsonl" "$OUT/$r/"
        mkdir -p "$OUT/$r/results"
        cp "$WORK/$r/slurm/jobs/"*.result.json "$OUT/$r/results/"
    fi
done

python3 - "$WORK" "$OUT" "$MLP_ITERS" <<'PY' | tee "$OUT/summary.md"
import json, os, statistics, sys
work, out, mlp_iters = sys.argv[1], sys.argv[2], sys.argv[3]
wall = lambda name: float(open(f"{work}/{name}.wall").read())
def slurm_stats(run):
    """Per sbatch task: submission to the task's start; per list handed to a lingering task:
    hand-off to its first unit's start."""
    subs = [json.loads(l) for l in open(f"{work}/{run}/slurm/submissions.jsonl")]
    overheads, handoffs, per_task = [], [], []
    for s in subs:
        for keys in s["tasks"]:
            if not keys:
                continue
            r = json.load(open(f"{work}/{run}/slurm/jobs/{keys[0]}.result.json"))
            if s.get("inbox"):
                handoffs.append(r["unit_started_unix"] - s["submitted_unix"])
            else:
                overheads.append(r["task_started_unix"] - s["submitted_unix"])
            per_task.append(len(keys))
    return overheads, handoffs, per_task
rows = []
runs = [("tiny", 200, k) for k in (1, 2, 3)] + [("mlp", int(mlp_iters), None)]
for kind, iters, k in runs:
    suffix = f"-{k}" if k else ""
    local, slurm = wall(f"{kind}-local{suffix}"), wall(f"{kind}-slurm{suffix}")
    o, h, b = slurm_stats(f"{kind}-slurm{suffix}")
    trials = sum(1 for _ in open(f"{work}/{kind}-slurm{suffix}/trials.jsonl"))
    assert trials == iters, f"{kind}: {trials} trials"
    med_h = statistics.median(h) if h else float("nan")
    rows.append((kind, iters, local, slurm, slurm / local, statistics.median(o), max(o), len(o),
                 len(h), med_h, statistics.mean(b), trials))
print("| run | local wall | slurm wall | slurm / local | median overhead per sbatch task | max | sbatch tasks | inbox lists | median hand-off | units per list (mean) |")
print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for kind, iters, local, slurm, ratio, med, mx, tasks, lists, med_h, batch, trials in rows:
    name = "ARX + SINDy" if kind == "tiny" else "MLP (the same 100 configurations)"
    print(f"| {iters}-trial {name}, --jobs 2 | {local:.1f} s | {slurm:.1f} s | {ratio:.2f} | {med:.2f} s | {mx:.2f} s | {tasks} | {lists} | {med_h * 1000:.0f} ms | {batch:.1f} |")
json.dump([dict(zip(["kind", "iters", "local_s", "slurm_s", "ratio", "median_overhead_s",
                     "max_overhead_s", "sbatch_tasks", "inbox_lists", "median_handoff_s",
                     "mean_units_per_list", "trials"], r)) for r in rows],
          open(f"{out}/summary.json", "w"), indent=1)
PY
