#!/usr/bin/env bash
# Kernels under Oclgrind (Debian's oclgrind, an OpenCL 1.2 device simulator):
# renders a fixed set of small scenes and feature options (maps and bump maps,
# CSG, soft and coloured shadows, fisheye, depth of field, reflection and
# refraction, double precision, adaptive rounds (their lists of the grains
# still sampling), every acceleration: none, bbox, octree) with
# the build/rt binary on Oclgrind's device, with its data-race and API checks
# and kernels built without optimisation (-cl-opt-disable: every load and
# store stays in the code Oclgrind interprets). Each case runs on both paths:
# the packet path (RT_TEST_DEVICE_TYPE=cpu: Oclgrind reports every device
# type at once, GPU included, and rt gives a GPU the scalar path) and the
# scalar path (rt's default on Oclgrind). Fails on any line Oclgrind logs
# (out-of-bounds or misaligned access, data race, barrier divergence, API
# misuse), on a non-zero exit, and when the two paths' images differ by a bit
# (they must not: tests/test_packets.py holds PoCL to the same).
# A canary first checks that this Oclgrind reports an out-of-bounds write and
# a race in a small kernel, so that a silent Oclgrind cannot pass the run.
#
# What Oclgrind cannot check here: uninitialised values (its --uninitialized
# plugin crashes on these kernels, so it is off); anything of the host (that is
# tests/sanitize.sh's part); timing-dependent bugs of a real device's
# scheduling (Oclgrind runs work-items one at a time, in order, so its race
# detector sees conflicting accesses but not a real GPU's memory model); and
# only the images' sizes used here (16 x 12 and 8 x 6: one launch each, not
# the tiling of big images). Kernel builds are not cached (RT_NO_CACHE=1):
# every case compiles through Oclgrind.
#
#   tests/oclgrind.sh            all cases, $(nproc) at a time
# Environment: OCLGRIND_JOBS (parallel cases), RT_BIN (default build/rt).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
RT=${RT_BIN:-$ROOT/build/rt}
command -v oclgrind >/dev/null || { echo "oclgrind: not installed (apt-get install oclgrind; setup.sh)" >&2; exit 1; }
[ -x "$RT" ] || { echo "oclgrind: no $RT (build first)" >&2; exit 1; }
PY=$ROOT/.venv/bin/python
JOBS=${OCLGRIND_JOBS:-$(nproc)}
OG=(oclgrind --data-races --check-api --build-options -cl-opt-disable)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t0=$(date +%s)

# the canary: an out-of-bounds write and a read-write race must be logged
cat >"$tmp/canary.py" <<'EOF'
import pyopencl as cl
ctx = cl.Context([cl.get_platforms()[0].get_devices()[0]])
q = cl.CommandQueue(ctx)
p = cl.Program(ctx, """
__kernel void oob(__global int *a) { int i = get_global_id(0); a[i + 1] = i; }
__kernel void race(__global int *a) { a[0] += get_global_id(0); }""").build()
b = cl.Buffer(ctx, cl.mem_flags.READ_WRITE, 16 * 4)
p.oob(q, (16,), (16,), b)
p.race(q, (16,), (16,), b)
q.finish()
EOF
"${OG[@]}" --max-errors 4 --log "$tmp/canary.log" "$PY" "$tmp/canary.py" >"$tmp/canary.out" 2>&1 || true
grep -q "Invalid write of size 4" "$tmp/canary.log" && grep -q "data race" "$tmp/canary.log" || {
  cat "$tmp/canary.out" "$tmp/canary.log" >&2
  echo "oclgrind: FAILED: the canary's out-of-bounds write or race was not reported" >&2
  exit 1
}

# name|size|scene|options: small scenes, every kernel feature rt specialises
# on; the costliest (CSG loops, many samples a pixel) at 8 x 6
CASES=(
  "primitives|16 12|scenes/primitives.ray|-r 2"
  "primitives-none|8 6|scenes/primitives.ray|-r 2 --accel none"
  "primitives-bbox|16 12|scenes/primitives.ray|-r 2 --accel bbox"
  "csg|8 6|scenes/csg.ray|-r 1"
  "csg-bbox|8 6|scenes/csg.ray|--accel bbox"
  "maps-bump|16 12|scenes/maps.ray|-r 1 -b"
  "glass|16 12|scenes/glass.ray|-r 3 -k"
  "lights-soft|8 6|scenes/lights.ray|-h 2 -j 2 --light-radius 0.3"
  "lights-adaptive|16 12|scenes/lights.ray|-h 2 -j 16 --light-radius 0.3 --target-error 0.02"
  "sampling-dof|8 6|scenes/sampling.ray|-f 2 --sampler random"
  "showcase-fisheye|16 12|scenes/showcase.ray|-r 1 -e 150"
  "showcase-double|8 6|scenes/showcase.ray|-r 1 --precision double"
  "showcase-generic|16 12|scenes/showcase.ray|--kernel generic -b --accel bbox"
)
for c in "${CASES[@]}"; do
  for path in packet scalar; do echo "$path|$c"; done
done >"$tmp/jobs"

# one case on one path: the render and Oclgrind's log, "ok" or why not
run_case() {
  IFS='|' read -r path name size scene opts <<<"$1"
  local out=$tmp/$name.$path env=()
  [ "$path" = packet ] && env=(RT_TEST_DEVICE_TYPE=cpu)
  local s=$(date +%s) rc=0
  # shellcheck disable=SC2086  # size and opts are words
  env "${env[@]}" RT_NO_CACHE=1 "${OG[@]}" --log "$out.log" \
    "$RT" -I -Q -s "$scene" -d "$out.pfm" -z $size $opts >"$out.out" 2>&1 || rc=$?
  # the log holds the kernels' reports; API errors may also reach stderr
  if [ $rc != 0 ]; then echo "FAIL $path $name: rt exited with $rc"
  elif grep -q '[^[:space:]]' "$out.log" || grep -q -i -E 'oclgrind|invalid (read|write)|data race' "$out.out"; then
    echo "FAIL $path $name: Oclgrind reported errors"
  else echo "ok   $path $name ($(( $(date +%s) - s )) s)"
  fi
}
export -f run_case
export tmp RT
export OG_STR="${OG[*]}"
# xargs runs bash -c: the array travels as a string of plain words
tr '\n' '\0' <"$tmp/jobs" |
  xargs -0 -P "$JOBS" -I{} bash -c 'OG=($OG_STR); run_case "$1"' _ {} | tee "$tmp/results"

fail=0
while read -r st path name _; do
  [ "$st" = FAIL ] || continue
  fail=1
  name=${name%:}
  echo "---- $path $name: rt's output and Oclgrind's log (first 60 lines)" >&2
  cat "$tmp/$name.$path.out" >&2
  head -60 "$tmp/$name.$path.log" >&2
done <"$tmp/results"
[ $fail = 0 ] || { echo "oclgrind: FAILED" >&2; exit 1; }
n=$(grep -c '^ok' "$tmp/results")
[ "$n" = "$(wc -l <"$tmp/jobs")" ] || { echo "oclgrind: FAILED: $n of $(wc -l <"$tmp/jobs") cases ran" >&2; exit 1; }

# the packet path changes nothing but speed: the same image, bit for bit
for c in "${CASES[@]}"; do
  name=${c%%|*}
  cmp -s "$tmp/$name.packet.pfm" "$tmp/$name.scalar.pfm" ||
    { echo "oclgrind: FAILED: $name: the packet and scalar paths' images differ" >&2; exit 1; }
done
echo "oclgrind: ${#CASES[@]} cases on both paths clean, images identical, in $(( $(date +%s) - t0 )) s"
