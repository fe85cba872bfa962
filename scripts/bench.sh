#!/usr/bin/env bash
# Builds and runs every Google Benchmark program under build/bench/.
# Results (JSON) go to build/bench/results/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
mkdir -p build/bench/results
# export_bench also times every take of the sample database when scripts/run.sh has made it.
if [ -d out/sample/database ]; then export CLOSECAP_EXPORT_BENCH_DB="$PWD/out/sample/database"; fi
for b in build/bench/*_bench; do
  [ -x "$b" ] || continue
  name=$(basename "$b")
  echo "== $name"
  "$b" --benchmark_out="build/bench/results/$name.json" --benchmark_out_format=json "$@"
done
