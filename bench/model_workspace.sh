#!/usr/bin/env bash
# Control steps per second before and after the caller-owned model workspace: builds BASE (the
# commit before the change) in a git worktree and the working tree here, then runs the same
# control-rate bench (plugins/optimizers/benches/control_rate.rs) for both, alternating, ROUNDS
# times, and prints each row's best rate side by side with the ratio. BASE builds in its own
# target directory (target/bench-base): cargo hashes workspace crates by their path relative to
# the workspace, so two trees in one target directory would overwrite each other's artifacts.
# Usage: bash bench/model_workspace.sh [BASE] [ROUNDS] [THREADS]
set -euo pipefail
cd "$(dirname "$0")/.."
BASE=${1:-eb2ba5f}
ROUNDS=${2:-2}
THREADS=${3:-1}
OUT=bench/results/model-workspace
TREE=$(mktemp -d /tmp/mpcfolio-base.XXXX)
BINS=$(mktemp -d /tmp/mpcfolio-bench.XXXX)
trap 'git worktree remove --force "$TREE" >/dev/null 2>&1 || true; rm -rf "$BINS"' EXIT
git worktree add --detach "$TREE" "$BASE" >/dev/null
mkdir -p "$OUT"
build() { # TREE TARGET_DIR: prints the bench binary's path
    (cd "$1" && CARGO_TARGET_DIR="$2" cargo bench -p mpcfolio-optimizers --bench control_rate --no-run --message-format=json 2>>"$BINS/build.log") |
        python3 -c 'import json,sys
for l in sys.stdin:
    m = json.loads(l)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "control_rate" and m.get("executable"):
        print(m["executable"])' | tail -1
}
before=$(build "$TREE" "$PWD/target/bench-base") || { cat "$BINS/build.log"; exit 1; }
after=$(build "$PWD" "$PWD/target") || { cat "$BINS/build.log"; exit 1; }
cp "$before" "$BINS/before"
cp "$after" "$BINS/after"
for r in $(seq "$ROUNDS"); do
    "$BINS/before" --threads "$THREADS" | tee "$OUT/before-$r.txt"
    "$BINS/after" --threads "$THREADS" | tee "$OUT/after-$r.txt"
done
python3 - "$OUT" "$ROUNDS" "$BASE" <<'PY'
import re, sys
out, rounds, base = sys.argv[1], int(sys.argv[2]), sys.argv[3]
def rates(which):
    best = {}
    for r in range(1, rounds + 1):
        for line in open(f"{out}/{which}-{r}.txt"):
            m = re.match(r"(.+?)\s+(\d+) steps/s", line)
            if m:
                best[m[1].strip()] = max(best.get(m[1].strip(), 0), int(m[2]))
    return best
b, a = rates("before"), rates("after")
lines = [f"| row | {base} steps/s | this tree steps/s | ratio |", "|---|---:|---:|---:|"]
for k in b:
    if k in a:
        lines.append(f"| {k} | {b[k]:,} | {a[k]:,} | {a[k] / b[k]:.2f}× |")
open(f"{out}/table.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
