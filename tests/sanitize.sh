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

# for Python: the ASan runtime first, and libstdc++ with it so that ASan's
# __cxa_throw interceptor finds the real one (pyopencl throws C++ exceptions)
if [ "$CC" = gcc ]; then
  ASAN_RT="$(gcc -print-file-name=libasan.so) $(gcc -print-file-name=libstdc++.so)"
else
  ASAN_RT="$("$CC" -print-file-name=libclang_rt.asan-x86_64.so) $(gcc -print-file-name=libstdc++.so)"
fi
# Reports go to files (pytest captures stderr; a process that dies there says
# nothing): every phase ends by checking that build-asan/reports/ is empty.
REPORTS=$B/reports
rm -rf "$REPORTS"
mkdir -p "$REPORTS"
# use_sigaltstack=0: LLVM (PoCL's compiler) replaces a thread's alternate
# signal stack with its own when it builds a program; ASan then fails to unmap
# the stack it thinks it owns when that thread exits ("unable to unmap", a
# CHECK failure with no finding), as rt's background program builds do.
export ASAN_OPTIONS=detect_leaks=1:halt_on_error=1:strict_string_checks=1:use_sigaltstack=0:log_path=$REPORTS/asan
export LSAN_OPTIONS=suppressions=$ROOT/tests/lsan.supp:print_suppressions=0
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1:log_path=$REPORTS/ubsan
check_reports() { # phase
  if [ -n "$(ls -A "$REPORTS")" ]; then
    for f in "$REPORTS"/*; do echo "---- $f"; head -80 "$f"; done >&2
    echo "sanitize: FAILED: sanitizer reports in $1 (build-asan/reports/)" >&2
    exit 1
  fi
}
# True when the reports are only LeakSanitizer's own fatal error, no finding.
lsan_broke() {
  [ -n "$(ls -A "$REPORTS")" ] || return 1
  ! grep -q -E "ERROR: |runtime error|detected memory leaks" "$REPORTS"/* &&
    grep -q "LeakSanitizer has encountered a fatal error" "$REPORTS"/*
}
export RT_CACHE_DIR=${RT_CACHE_DIR:-$ROOT/build/kernel-cache}
export POCL_WORK_GROUP_SPECIALIZATION=0

echo "== sanitize: C unit tests (ASan+UBSan)"
t1=$(date +%s)
# no retry: the C tests assert no times, so a failure under the sanitizers is a failure
ctest --test-dir "$B" --output-on-failure || { check_reports ctest; exit 1; }
check_reports ctest
echo "sanitize: ctest $(( $(date +%s) - t1 )) s"

echo "== sanitize: every external scene through the ASan rt"
t1=$(date +%s)
n=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# as tests/test_external_scenes.py renders them: depth 2, bump maps on; sets rc
render_scene() {
  rc=0
  "$B/rt" -I -Q -s "$1" -d "$tmp/o.pfm" -z 24 18 -r 2 -b 2>"$tmp/err" || rc=$?
}
while IFS= read -r -d '' scene; do
  render_scene "$scene"
  if [ "$rc" != 0 ] && lsan_broke; then
    # LeakSanitizer's own failure at exit (its tracer could not stop the
    # process's threads: google/sanitizers#723), a report of no finding:
    # shown, and the scene run once more, which must pass
    for f in "$REPORTS"/*; do echo "---- $f"; cat "$f"; done >&2
    echo "sanitize: LeakSanitizer failed on its own at exit on $scene; once more" >&2
    rm -f "$REPORTS"/*
    render_scene "$scene"
  fi
  if [ "$rc" != 0 ]; then
    # a sanitizer writes to its log file, not stderr: show both
    cat "$tmp/err" >&2
    echo "sanitize: rt exited with $rc on $scene" >&2
    check_reports "$scene"
    echo "sanitize: FAILED: $scene" >&2
    exit 1
  fi
  check_reports "$scene"
  n=$((n + 1))
done < <(find "$ROOT/../shared/external-scenes" -name '*.ray' -print0; find "$ROOT/scenes" -maxdepth 1 -name '*.ray' -print0)
echo "sanitize: $n scenes rendered clean in $(( $(date +%s) - t1 )) s"

[ "${RT_SANITIZE_SKIP_PYTEST:-0}" = 1 ] && exit 0
echo "== sanitize: Python suite against build-asan/librt.so and build-asan/rt"
t1=$(date +%s)
# The preload is for Python processes only: pytest's other children (rt links
# ASan itself; Xvfb, shells) do not get it, while Python children (dask
# workers, `python -m rtcl.farm`) start through sys.executable = this wrapper.
PY=$B/python-asan
printf '#!/bin/sh\nLD_PRELOAD="%s" exec "%s" "$@"\n' "$ASAN_RT" "$ROOT/.venv/bin/python" >"$PY"
chmod +x "$PY"
# rt for the tests: under X (the interactive tests' xvfb-run) Mesa's software
# driver is preloaded, so that its dlclose at exit does not unmap the globals
# that still point at its allocations (LSan would report those as leaks).
RTW=$B/rt-asan
DRI=/usr/lib/x86_64-linux-gnu/dri/swrast_dri.so
{
  echo '#!/bin/sh'
  echo "if [ -n \"\$DISPLAY\" ] && [ -f $DRI ]; then"
  echo "  LD_PRELOAD=\"$(gcc -print-file-name=libasan.so) $DRI\" exec $B/rt \"\$@\""
  echo 'fi'
  echo "exec $B/rt \"\$@\""
} >"$RTW"
chmod +x "$RTW"
RTCL_LIB=$B/librt.so RT_BIN=$RTW "$PY" -c '
import os, sys
sys.executable = sys.argv.pop(1)
os.environ.pop("LD_PRELOAD", None)
import pytest
sys.exit(pytest.main(sys.argv[1:]))' "$PY" -q -p no:cacheprovider "$@" tests || { check_reports pytest; exit 1; }
check_reports pytest
echo "sanitize: pytest $(( $(date +%s) - t1 )) s"
