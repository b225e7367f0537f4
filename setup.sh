#!/usr/bin/env bash
# Sets up everything rt needs on Debian 12, builds it and renders the showcase.
#   ./setup.sh            install (apt + .venv), build, render scenes/showcase.ray
#   ./setup.sh --no-render  install and build only
#   ./setup.sh --apt PKG...  install just these Debian packages, if missing (bench/setup.sh)
# Idempotent: packages already present are not reinstalled, the venv is reused.
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$PWD

apt_ensure() { # PKG...: installs those not installed yet
  local missing=() p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -gt 0 ] || return 0
  echo "setup: installing ${missing[*]}"
  local SUDO=; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}
if [ "${1:-}" = "--apt" ]; then
  shift
  apt_ensure "$@"
  exit 0
fi
render=1
[ "${1:-}" = "--no-render" ] && render=0

APT_PACKAGES=(
  build-essential cmake pkg-config
  ocl-icd-opencl-dev opencl-headers pocl-opencl-icd clinfo clang-14 oclgrind
  libpng-dev
  libglfw3-dev libgl-dev xvfb xauth xdotool x11-apps imagemagick
  python3 python3-venv python3-dev
)

apt_ensure "${APT_PACKAGES[@]}"

# Python venv from Debian's python3, with pinned packages
if [ ! -x .venv/bin/python ] || ! cmp -s requirements.txt .venv/.requirements; then
  echo "setup: python venv (.venv)"
  [ -x .venv/bin/python ] || /usr/bin/python3 -m venv .venv
  .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt
  cp requirements.txt .venv/.requirements
fi

echo "setup: building (build/)"
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" >/dev/null
# the generic kernel programs into the cache, so no render waits for a compiler
echo "setup: building the generic and bucket kernel programs (rt --warm-cache; once)"
./build/rt --warm-cache

if [ $render = 1 ]; then
  mkdir -p out
  ./build/rt -I -s scenes/showcase.ray -d out/showcase.png -z 640 480 -r 4 -j 4 -h 4 -k
  echo "setup: rendered $ROOT/out/showcase.png"
fi
