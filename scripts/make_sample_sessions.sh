#!/usr/bin/env bash
# Regenerates the sample sessions (s01, s02, s03) from configs/scenes/ into OUTDIR
# (default sample_sessions/). Deterministic: the bytes equal the committed ones
# (checked by the e2e test synth_samples_test).
#   scripts/make_sample_sessions.sh [OUTDIR]
# The database config of these sessions (configs/sample.yaml, configs/layouts/) is written from the same
# scenes by scripts/make_sample_configs.py, from their nominal (operator) values only.
# CLOSECAP_SYNTH overrides the simulator binary (default build/bin/closecap-synth,
# built when missing).
set -euo pipefail
ROOT="$(cd "$(dirname "$0")/.." && pwd)"
OUT="${1:-$ROOT/sample_sessions}"
SYNTH="${CLOSECAP_SYNTH:-$ROOT/build/bin/closecap-synth}"
if [ ! -x "$SYNTH" ]; then
  BUILD_DIR="${BUILD_DIR:-$ROOT/build}"
  [ -f "$BUILD_DIR/build.ninja" ] || cmake -S "$ROOT" -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release
  cmake --build "$BUILD_DIR" --target closecap-synth
  SYNTH="$BUILD_DIR/bin/closecap-synth"
fi
mkdir -p "$OUT"
for s in s01 s02 s03; do
  "$SYNTH" "$ROOT/configs/scenes/$s.yaml" -o "$OUT/$s" --force
done
