#!/usr/bin/env bash
# Installs what is missing, builds, processes sample_sessions/ into a database
# with configs/sample.yaml, and publishes it into $OUT/release.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install_deps.sh
scripts/build.sh
OUT=${OUT:-out/sample}
build/bin/closecap run configs/sample.yaml --output "$OUT" "$@"
echo "database written to $(cd "$OUT" && pwd)/database"
# The public release of the database (docs/publish.md): downloads, catalogue, SHA256SUMS, a site that plays every
# take in a browser; its last line names the index.html to open.
build/bin/closecap publish configs/sample.yaml --output "$OUT" --to "$OUT/release"
