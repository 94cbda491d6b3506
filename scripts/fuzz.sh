#!/usr/bin/env bash
# Fuzz every parser harness for FUZZ_SECONDS each (default 600): coverage-guided with cargo-fuzz
# (libFuzzer) when a nightly toolchain and cargo-fuzz are here, else the stable mutation loop
# (`cargo bench -p mpcfolio-fuzz --bench fuzz`). New interesting inputs go to
# target/fuzz-corpus/, never into the committed seeds; a crash input lands in
# fuzz/libfuzzer/artifacts/ (or fuzz/crashes/) and the script exits 1.
#   scripts/fuzz.sh [HARNESS…]      FUZZ_SECONDS=60 scripts/fuzz.sh urdf
#   FUZZ_DRIVER=stable scripts/fuzz.sh   (force the stable loop)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${FUZZ_SECONDS:-600}
harnesses=("$@")
if [ ${#harnesses[@]} -eq 0 ]; then
  harnesses=(npz csv configspace_json space_json portfolio controller urdf mjcf_rewrite)
fi
driver=${FUZZ_DRIVER:-}
if [ -z "$driver" ]; then
  if rustup run nightly rustc --version >/dev/null 2>&1 && cargo fuzz --version >/dev/null 2>&1; then
    driver=libfuzzer
  else
    driver=stable
  fi
fi
echo "driver: $driver, ${seconds} s per harness"
if [ "$driver" = stable ]; then
  MPCFOLIO_FUZZ_SECONDS=$seconds cargo bench -p mpcfolio-fuzz --bench fuzz -- "${harnesses[@]}"
  exit
fi
status=0
for h in "${harnesses[@]}"; do
  work=target/fuzz-corpus/$h
  mkdir -p "$work"
  log=target/fuzz-corpus/$h.log
  if cargo +nightly fuzz run --fuzz-dir fuzz/libfuzzer "$h" "$work" "fuzz/corpus/$h" -- \
      -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=10 -print_final_stats=1 \
      >"$log" 2>&1; then
    result=clean
  else
    result=FAILED
    status=1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
  cov=$(grep -o 'cov: [0-9]*' "$log" | tail -1 | grep -o '[0-9]*' || echo "?")
  printf '%-18s %s  %ss  %s executions  coverage %s  (log %s)\n' "$h" "$result" "$seconds" "$runs" "$cov" "$log"
done
exit $status
