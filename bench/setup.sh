#!/usr/bin/env bash
# Bench-only packages (issue 8), beside what ./setup.sh installs for rt itself:
#   povray         POV-Ray 3.7, for bench/pov_bench.py (rt side by side with POV-Ray)
#   libembree-dev  Embree 3, for bench/embree_rays.c (the CPU's primary-ray ceiling)
# and the venv of ./setup.sh (matplotlib, flip-evaluator are pinned in requirements.txt).
# Idempotent: installs only what is missing. Run as root (or with sudo).
set -euo pipefail
cd "$(dirname "$0")/.."
./setup.sh --apt povray libembree-dev
[ -x .venv/bin/python ] || ./setup.sh --no-render
# the pinned packages, in case requirements.txt changed since .venv was made
cmp -s requirements.txt .venv/.requirements || ./setup.sh --no-render
# POV-Ray wants a user configuration folder; an empty one silences its warning
mkdir -p "${HOME:-/root}/.povray/3.7"
echo "bench/setup.sh: povray $(povray --version 2>&1 | grep -m1 -o 'POV-Ray [0-9.]*'), embree $(dpkg-query -W -f='${Version}' libembree-dev)"
