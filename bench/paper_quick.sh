#!/usr/bin/env bash
# The paper's experiment, quick preset: `experiment paper --preset quick` with 2 workers, its wall
# time, and what BENCHMARKS.md shows (tables, the report, one curve figure as PNG) copied into
# bench/results/paper-quick/. Resumable: rerun to continue a killed run (its time is then the
# sum of the runs, recorded per run in wall.txt).
# Usage: bash bench/paper_quick.sh [EXP_DIR]   (default /work/paper-quick, outside the tree)
# BIN=path runs that binary instead of building target/release/mpcfolio.
set -euo pipefail
cd "$(dirname "$0")/.."
EXP=${1:-/work/paper-quick}
OUT=bench/results/paper-quick
if [ -z "${BIN:-}" ]; then
    BIN=target/release/mpcfolio
    cargo build --release --locked -q
fi
mkdir -p "$OUT"
start=$(date +%s.%N)
$BIN experiment paper --preset quick --out "$EXP" --jobs 2 | tee "$OUT/run.log"
end=$(date +%s.%N)
python3 -c "print(f'{$end - $start:.1f} s')" >> "$OUT/wall.txt"
cp "$EXP/spec.toml" "$EXP/results.json" "$EXP/table.md" "$EXP/report.html" "$OUT/"
(cd "$EXP" && find cells -name cell.json -o -name control.json) | while read -r f; do
    mkdir -p "$OUT/$(dirname "$f")"
    cp "$EXP/$f" "$OUT/$f"
done
# The curves alone, as a PNG (headless Chromium screenshots a page of just those figures).
python3 - "$OUT/report.html" "$OUT/curves.html" <<'PY'
import re, sys
html = open(sys.argv[1]).read()
style = re.search(r"<style>.*?</style>", html, re.S).group(0)
section = re.search(r"<h2>Tuning curves</h2>(.*?)</section>", html, re.S).group(1)
open(sys.argv[2], "w").write(f"<!DOCTYPE html><html><head><meta charset='utf-8'>{style}</head><body style='background:#fff;margin:8px'>{section}</body></html>")
PY
chromium --headless=new --no-sandbox --disable-gpu --hide-scrollbars --window-size=1160,800 \
    --screenshot="$OUT/curves.png" "file://$(realpath "$OUT/curves.html")" 2>/dev/null
rm "$OUT/curves.html"
cat "$OUT/wall.txt"
