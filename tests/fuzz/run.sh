#!/usr/bin/env bash
# Fuzzing (issue 9): builds the libFuzzer targets with clang-14
# (-fsanitize=fuzzer,address,undefined), replays every saved input of
# tests/fuzz/regressions/<target>/ (the saved corpus and every crash ever
# found), then fuzzes each target for SECONDS (default 60; 0 = build and
# replay only). Both targets fuzz at the same time, one core each.
#
#   tests/fuzz/run.sh [SECONDS]
#
# Targets: ray (fuzz_ray.c: RAY parser, linker, includes, macros, CSG, -pf
# expressions, then packing and the acceleration structure) and image
# (fuzz_image.c: BMP, PPM, PNG readers). Seeds are copied at run time into
# tests/fuzz/corpus/<target>/ (git-ignored) from scenes/, tests/data/errors/
# and ../shared/external-scenes/; libFuzzer adds what it finds there.
# A crash leaves build-fuzz/artifacts/<target>/crash-*; the script fails and
# says how to keep it as a regression.
# Environment: FUZZ_CC (clang-14), FUZZ_TARGETS ("ray image"), FUZZ_OUT (build-fuzz).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
secs=${1:-60}
CC=${FUZZ_CC:-clang-14}
OUT=${FUZZ_OUT:-$ROOT/build-fuzz}
TARGETS=${FUZZ_TARGETS:-ray image}
EXTERNAL=$ROOT/../shared/external-scenes
FUZZ=$ROOT/tests/fuzz

command -v "$CC" >/dev/null || { echo "fuzz: $CC not found (Debian: apt install clang-14)" >&2; exit 1; }

# ---- build (every library source the targets reach; no OpenCL: host/cl/config.c calls none) ----
t0=$(date +%s)
mkdir -p "$OUT/obj"
CFLAGS=(-std=c11 -g -O1 -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined
        -fno-sanitize-recover=undefined -Wall -Wno-unused-parameter
        -Ihost -Ikernels -DCL_TARGET_OPENCL_VERSION=120 $(pkg-config --cflags libpng))
LIBS=($(pkg-config --libs libpng) -lm)
srcs=(host/util/*.c host/scene/*.c host/image/*.c host/pack/*.c host/accel/*.c host/cl/config.c host/api/options.c host/api/features.c)
printf '%s\n' "${srcs[@]}" | xargs -P "$(nproc)" -I{} sh -c \
  'o="$1/obj/$(echo "$2" | tr / _).o"; src=$2; shift 2; exec "$0" "$@" -c "$src" -o "$o"' "$CC" "$OUT" {} "${CFLAGS[@]}" 2>&1 |
  sed 's/^/fuzz build: /' >&2
objs=()
for s in "${srcs[@]}"; do objs+=("$OUT/obj/$(echo "$s" | tr / _).o"); done
for t in $TARGETS; do
  "$CC" "${CFLAGS[@]}" -fsanitize=fuzzer -DRT_FUZZ_FIXTURES="\"$FUZZ/fixtures\"" "$FUZZ/fuzz_$t.c" \
    "${objs[@]}" "${LIBS[@]}" -o "$OUT/fuzz_$t"
done
echo "fuzz: built ${TARGETS// /, } in $(( $(date +%s) - t0 )) s"

# ---- options of each target ----
opts() {
  case $1 in
    ray) echo "-max_len=16384 -dict=$FUZZ/ray.dict" ;;
    image) echo "-max_len=65536 -dict=$FUZZ/image.dict" ;;
  esac
}
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
COMMON=(-timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=2048)

# ---- replay: every saved input must run clean ----
for t in $TARGETS; do
  reg=$FUZZ/regressions/$t
  mkdir -p "$reg"
  files=("$reg"/*)
  [ -e "${files[0]}" ] || continue
  t1=$(date +%s)
  if ! "$OUT/fuzz_$t" "${COMMON[@]}" $(opts "$t") "${files[@]}" >"$OUT/replay_$t.log" 2>&1; then
    tail -40 "$OUT/replay_$t.log" >&2
    echo "fuzz: FAILED replaying tests/fuzz/regressions/$t (log: $OUT/replay_$t.log)" >&2
    exit 1
  fi
  echo "fuzz: replayed ${#files[@]} saved $t inputs in $(( $(date +%s) - t1 )) s: clean"
done
[ "$secs" -gt 0 ] || exit 0

# ---- seeds ----
seed() { # target, files...
  local dir=$FUZZ/corpus/$1
  shift
  mkdir -p "$dir"
  for f in "$@"; do
    [ -f "$f" ] && cp -f "$f" "$dir/seed-$(echo "${f#$ROOT/}" | tr '/ ' '__')"
  done
  return 0
}
shopt -s nullglob globstar
seed ray "$ROOT"/scenes/**/*.ray "$ROOT"/tests/data/errors/*.ray "$EXTERNAL"/**/*.ray
seed image "$EXTERNAL"/**/*.bmp "$EXTERNAL"/**/*.png "$EXTERNAL"/**/*.ppm
shopt -u nullglob globstar

# ---- fuzz, the targets side by side ----
pids=()
for t in $TARGETS; do
  mkdir -p "$OUT/artifacts/$t"
  # new inputs go to the first folder (corpus/); the regressions are read only
  "$OUT/fuzz_$t" "${COMMON[@]}" $(opts "$t") -max_total_time="$secs" -print_final_stats=1 \
    -artifact_prefix="$OUT/artifacts/$t/" "$FUZZ/corpus/$t" "$FUZZ/regressions/$t" >"$OUT/fuzz_$t.log" 2>&1 &
  pids+=($!)
done
fail=0
i=0
for t in $TARGETS; do
  if wait "${pids[$i]}"; then
    line=$(grep -E '^#[0-9]+.*(DONE|pulse|NEW|REDUCE)' "$OUT/fuzz_$t.log" | tail -1 || true)
    echo "fuzz: $t ${secs} s clean: $(grep -E 'stat::number_of_executed_units' "$OUT/fuzz_$t.log" | awk '{print $2}') execs; ${line}"
  else
    fail=1
    tail -60 "$OUT/fuzz_$t.log" >&2
    echo "fuzz: $t FOUND A PROBLEM: see $OUT/fuzz_$t.log and $OUT/artifacts/$t/;" \
      "fix it, then keep the input: cp $OUT/artifacts/$t/<crash-file> tests/fuzz/regressions/$t/" >&2
  fi
  i=$((i + 1))
done
exit $fail
