#!/usr/bin/env bash
# Runs the whole test suite: builds if needed, then the C unit tests (ctest)
# and the Python suite (pytest: kernels on the OpenCL device, CLI end to end).
# Extra arguments go to pytest (e.g. ./run-tests.sh -k shading).
# In CI (CI=true) or with RT_FULL_TESTS=1 it then also runs the sanitizer suite
# (tests/sanitize.sh: ASan+UBSan build, ctest, every scene, pytest), the
# kernels under Oclgrind (tests/oclgrind.sh: memory errors, races, API misuse
# on both the packet and scalar paths) and the fuzzers (tests/fuzz/run.sh 60:
# saved inputs replayed, 60 s per target).
set -euo pipefail
cd "$(dirname "$0")"
[ -x .venv/bin/python ] || ./setup.sh --no-render
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j"$(nproc)" >/dev/null
export RT_CACHE_DIR="${RT_CACHE_DIR:-$PWD/build/kernel-cache}"
export POCL_WORK_GROUP_SPECIALIZATION=0
echo "== C unit tests"
ctest --test-dir build --output-on-failure
echo "== Python tests"
.venv/bin/python -m pytest -q "$@" tests
if [ "${CI:-}" = true ] || [ "${RT_FULL_TESTS:-0}" = 1 ]; then
  echo "== Sanitizers (tests/sanitize.sh)"
  tests/sanitize.sh "$@"
  echo "== Kernels under Oclgrind (tests/oclgrind.sh)"
  tests/oclgrind.sh
  echo "== Fuzzing (tests/fuzz/run.sh 60)"
  tests/fuzz/run.sh 60
fi
