#!/usr/bin/env bash
# Regenerates bench/REPORT.md and everything in it (issue 8): about 30 minutes on 2 cores.
#   bench/run_all.sh            all benchmarks, then the report
#   bench/run_all.sh --report   the report only, from bench/results/ as they are
#   bench/run_all.sh --only stability,pov   those steps again (their rows of steps.tsv replaced), then the report
# Every step writes its figures under bench/ (results/*.json, charts *.png) and its output
# to bench/results/<step>.txt; bench/make_report.py assembles bench/REPORT.md from them.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=.venv/bin/python
export PYTHONPATH="$ROOT/python${PYTHONPATH:+:$PYTHONPATH}"
export RT_CACHE_DIR="${RT_CACHE_DIR:-$ROOT/build/kernel-cache}"
export POCL_WORK_GROUP_SPECIALIZATION=0
R=bench/results
mkdir -p "$R" bench/tradeoff

ONLY=
[ "${1:-}" = "--only" ] && ONLY=",${2:?--only wants a list of steps},"
if [ "${1:-}" != "--report" ]; then
  bash bench/setup.sh
  cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build build -j"$(nproc)" >/dev/null
  [ -z "$ONLY" ] && : > "$R/steps.tsv"
  $PY bench/make_report.py --machine "${ONLY:+${2}}"
  touch "$R/steps.tsv"
  step() {  # step NAME COMMAND...: runs it, output to results/NAME.txt; seconds, status, load to steps.tsv
    local name=$1; shift
    if [ -n "$ONLY" ]; then
      case "$ONLY" in *",$name,"*) ;; *) return 0 ;; esac
      grep -v "^$name	" "$R/steps.tsv" > "$R/steps.tmp" || true
      mv "$R/steps.tmp" "$R/steps.tsv"
    fi
    local load; load=$(cut -d' ' -f1 /proc/loadavg)
    local t0; t0=$(date +%s%N)
    echo "== $name: $*"
    if "$@" > "$R/$name.txt" 2>&1; then st=ok; else st="failed ($?)"; echo "   $name $st: see $R/$name.txt"; fi
    printf '%s\t%s\t%s\t%s\t%s %s\n' "$name" "$(( ($(date +%s%N) - t0) / 1000000000 ))" "$st" "$*" \
      "$load" "$(cut -d' ' -f1 /proc/loadavg)" >> "$R/steps.tsv"
  }
  step stability $PY bench/stability/stability.py
  step tradeoff_sampling $PY -m rtcl.tradeoff scenes/sampling.ray --base "-z 96 72 -r 2 -k" \
       --sweep j=1,4,16 --sweep h=1,4,16 --sweep f=1,4 --repeats 2 --ref-j 256 --ref-budget 120 \
       --out bench/tradeoff --max-error 0.02 --max-time 0.5
  step tradeoff_showcase $PY -m rtcl.tradeoff scenes/showcase.ray --base "-z 160 120 -h 4 -k" --axes \
       --sweep j=4,1,16 --sweep r=4,1,2 --sweep c=0,0.05,0.2 --sweep sampler=stratified,random \
       --sweep precision=float,double --sweep kernel=specialised,generic --sweep octree-leaf=4,1,16 \
       --sweep octree-depth=20,4 --repeats 3 --ref-budget 40 --out bench/tradeoff --max-error 0.01 --max-time 0.3
  step spec $PY bench/spec_bench.py --json "$R/spec.json" --cold 2 --warm 5
  step pov $PY bench/pov_bench.py --runs 5 --json "$R/pov.json" --png bench/pov_compare.png --keep "$R/pov"
  step pov_adaptive $PY bench/pov_adaptive.py --size 160 120 --repeats 2 --json "$R/pov_adaptive.json" --png bench/pov_adaptive.png
  step embree $PY bench/embree_bench.py --repeats 5 --json "$R/embree.json"
  # the other benchmarks, at sizes that fit the budget (their full runs keep their own reports)
  mkdir -p "$R/accel"
  step accel $PY bench/accel_bench.py --no-sweep --sizes 1000 100000 --repeat 1 --out "$R/accel" --work /tmp/rt-accel-bench
  step sampler $PY bench/sampler_bench.py --quick --json "$R/sampler.json"
  step launch $PY bench/launch_bench.py --repeats 3 --json "$R/launch.json" --md bench/launch_report.md
  if [ -f bench/farm_bench.py ]; then step farm $PY bench/farm_bench.py --runs 3 --json "$R/farm.json"; fi
fi
$PY bench/make_report.py
echo "wrote bench/REPORT.md"
