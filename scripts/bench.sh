#!/usr/bin/env bash
# Builds and runs every Google Benchmark program under build/bench/.
# Results (JSON) go to build/bench/results/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh
# Baselines the benchmarks compare against (bench only, never the product): scripts/bench_baselines/packages.txt.
bench_missing=()
while read -r p; do
  [ -z "$p" ] || [ "${p#\#}" != "$p" ] && continue
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || bench_missing+=("$p")
done < scripts/bench_baselines/packages.txt
if [ ${#bench_missing[@]} -gt 0 ]; then
  echo "bench: installing ${bench_missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get -o DPkg::Lock::Timeout=900 update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get -o DPkg::Lock::Timeout=900 install -y -qq --no-install-recommends "${bench_missing[@]}"
fi
mkdir -p build/bench/results
# export_bench also times every take of the sample database when scripts/run.sh has made it.
if [ -d out/sample/database ]; then export CLOSECAP_EXPORT_BENCH_DB="$PWD/out/sample/database"; fi
for b in build/bench/*_bench; do
  [ -x "$b" ] || continue
  name=$(basename "$b")
  echo "== $name"
  "$b" --benchmark_out="build/bench/results/$name.json" --benchmark_out_format=json "$@"
done
