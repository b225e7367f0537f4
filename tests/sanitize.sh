#!/usr/bin/env bash
# Sanitizers (issue 9): builds librt, rt and the C tests with AddressSanitizer
# and UBSan (-DRT_SANITIZE=ON, Debug) in build-asan/, runs ctest there, renders
# every external scene with the ASan rt, then runs the Python suite against
# the ASan librt (RTCL_LIB) and rt (RT_BIN) with the ASan runtime preloaded
# into Python. Leak detection is on; tests/lsan.supp suppresses what PoCL,
# LLVM, Python, numpy and pyopencl keep until exit, nothing of ours. Any
# report fails the run (UBSan does not recover; a leak makes the process exit 23).
#
#   tests/sanitize.sh [pytest arguments]     e.g. tests/sanitize.sh -k cli
# Environment: SANITIZE_CC (gcc; clang-14 works too), RT_SANITIZE_SKIP_PYTEST=1.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
CC=${SANITIZE_CC:-gcc}
B=$ROOT/build-asan
t0=$(date +%s)
# -O1: Debug symbols and checks, at a speed the suites can bear under ASan
cmake -S . -B "$B" -DRT_SANITIZE=ON -DCMAKE_BUILD_TYPE=Debug -DCMAKE_C_COMPILER="$CC" \
  -DCMAKE_C_FLAGS_DEBUG="-g -O1" >/dev/null
cmake --build "$B" -j"$(nproc)" >"$B/build.log" 2>&1 || { tail -40 "$B/build.log" >&2; exit 1; }
echo "sanitize: built build-asan/ with $CC in $(( $(date +%s) - t0 )) s"

if [ "$CC" = gcc ]; then
  ASAN_RT=$(gcc -print-file-name=libasan.so)
else
  ASAN_RT=$("$CC" -print-file-name=libclang_rt.asan-x86_64.so)
fi
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=0:halt_on_error=1:detect_stack_use_after_return=0:strict_string_checks=1
export LSAN_OPTIONS=suppressions=$ROOT/tests/lsan.supp:print_suppressions=0
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export RT_CACHE_DIR=${RT_CACHE_DIR:-$ROOT/build/kernel-cache}
export POCL_WORK_GROUP_SPECIALIZATION=0

echo "== sanitize: C unit tests (ASan+UBSan)"
t1=$(date +%s)
ctest --test-dir "$B" --output-on-failure
echo "sanitize: ctest $(( $(date +%s) - t1 )) s"

echo "== sanitize: every external scene through the ASan rt"
t1=$(date +%s)
n=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
while IFS= read -r -d '' scene; do
  # as tests/test_external_scenes.py renders them: depth 2, bump maps on
  if ! "$B/rt" -I -Q -s "$scene" -d "$tmp/o.pfm" -z 24 18 -r 2 -b 2>"$tmp/err"; then
    cat "$tmp/err" >&2
    echo "sanitize: FAILED: $scene" >&2
    exit 1
  fi
  if grep -E "Sanitizer|runtime error" "$tmp/err" >&2; then
    echo "sanitize: report for $scene" >&2
    exit 1
  fi
  n=$((n + 1))
done < <(find "$ROOT/../shared/external-scenes" -name '*.ray' -print0; find "$ROOT/scenes" -maxdepth 1 -name '*.ray' -print0)
echo "sanitize: $n scenes rendered clean in $(( $(date +%s) - t1 )) s"

[ "${RT_SANITIZE_SKIP_PYTEST:-0}" = 1 ] && exit 0
echo "== sanitize: Python suite against build-asan/librt.so and build-asan/rt"
t1=$(date +%s)
# the preload is for Python only: its children (rt links ASan itself; tools) do not get it
LD_PRELOAD=$ASAN_RT RTCL_LIB=$B/librt.so RT_BIN=$B/rt .venv/bin/python -c '
import os, sys
os.environ.pop("LD_PRELOAD", None)
import pytest
sys.exit(pytest.main(sys.argv[1:]))' -q -p no:cacheprovider "$@" tests
echo "sanitize: pytest $(( $(date +%s) - t1 )) s"
