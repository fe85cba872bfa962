#!/usr/bin/env bash
# Installs closecap's build and test dependencies from Debian packages, and the
# npm packages of tools/clients/ (the Khronos glTF validator; three.js, which
# `closecap publish` bundles into a release's viewer; playwright-core for the
# site test).
# Idempotent: only packages that are missing are installed.
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake ninja-build pkg-config ccache git
  libeigen3-dev libtbb-dev libyaml-cpp-dev nlohmann-json3-dev libspdlog-dev libcli11-dev libssl-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  libopencv-dev libopencv-contrib-dev
  libpcl-dev libcgal-dev libceres-dev
  libtinygltf-dev libstb-dev
  libpng-dev
  # export test clients: Blender 3.4 (glTF, FBX and BVH importers; its glTF importer needs
  # numpy, which Debian's blender package does not pull in), assimp (library and CLI)
  blender python3-numpy assimp-utils libassimp-dev
  # scripts/make_sample_configs.py and its leak test (tests/configs/) read the scenes with PyYAML
  python3 python3-yaml
  # publish site test: Playwright (npm playwright-core, tools/clients/) drives Debian's Chromium headless
  chromium
  # publish previews (tools/clients/render_previews.js): encodes the rendered frames (H.264), ffprobe for the tests
  ffmpeg
)

# Packages wanted only when their command is missing: a node from another
# source (e.g. nodesource's nodejs, which provides and conflicts with Debian's
# npm) must not be replaced by Debian's.
declare -A COMMAND_PACKAGES=( [node]=nodejs [npm]=npm )

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
for cmd in node npm; do
  if ! command -v "$cmd" >/dev/null 2>&1; then
    missing+=("${COMMAND_PACKAGES[$cmd]}")
  fi
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps: all $(( ${#PACKAGES[@]} + ${#COMMAND_PACKAGES[@]} )) packages present"
else
  echo "install_deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  # Wait for another apt/dpkg run (up to 15 min) instead of failing on its lock.
  APT=(apt-get -o DPkg::Lock::Timeout=900)
  $SUDO "${APT[@]}" update -qq
  $SUDO "${APT[@]}" install -y -qq --no-install-recommends "${missing[@]}"
fi

# npm test clients: installed from the committed lock, only when node_modules is
# missing or older than the lock. Nothing is fetched at run time.
CLIENTS=tools/clients
if [ ! -d "$CLIENTS/node_modules" ] || [ "$CLIENTS/package-lock.json" -nt "$CLIENTS/node_modules" ]; then
  echo "install_deps: npm ci in $CLIENTS"
  (cd "$CLIENTS" && npm ci --no-audit --no-fund --loglevel=error)
  touch "$CLIENTS/node_modules"
else
  echo "install_deps: $CLIENTS/node_modules up to date"
fi
