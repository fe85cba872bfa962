#!/usr/bin/env bash
# Installs what is missing, builds, and processes sample_sessions/ into a
# database with configs/sample.yaml.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
OUT=${OUT:-out/sample}
build/bin/closecap run configs/sample.yaml --output "$OUT" "$@"
echo "database written to $(cd "$OUT" && pwd)/database"
