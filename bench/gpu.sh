#!/usr/bin/env bash
# rt on a GPU, in one run of under 8 minutes: on a machine with an NVIDIA GPU
# (the driver installed, this repository checked out, nothing else assumed),
#   1. finds or sets up its OpenCL ICD: the driver's libnvidia-opencl.so.1 and
#      the ocl-icd loader (/etc/OpenCL/vendors/nvidia.icd written if missing);
#   2. builds rt (./setup.sh --no-render first when .venv or a compiler is
#      missing: Debian packages and the pinned Python packages);
#   3. runs the pytest suite's kernel tests on that device (RT_CL_DEVICE);
#   4. measures, for each scene of bench/suite_scenes.py, the camera-ray
#      rate (rays of rtcl.renderer.cast, camera rays only, over the median time of the
#      launches and their read-back: render only) and the full render with the
#      rt binary (warm kernel cache): whole process (wall time of rt, parse,
#      build and write included) and render only (the kernel launches, as
#      rt --stats reports them); medians of the runs;
#   5. writes bench/results/gpu.json (what each figure is, the device, the
#      tests' outcome, the runs).
# A device whose type includes GPU renders one pixel a work-item (no
# camera-ray packets): the cast uses RT_PACKET=1 there, as rt does.
#
#   bench/gpu.sh                     the first GPU rt lists
#   bench/gpu.sh --device 0:0        another device (PoCL: a check of the script)
#   bench/gpu.sh --tiny              16 x 12 images, one run, two scenes, one
#                                    test (a check on Oclgrind: OCL_ICD_VENDORS=DIR
#                                    holding oclgrind.icd; Oclgrind 21.10 cannot
#                                    create the showcase's rt_cast, "undefined
#                                    external function llvm.assume", so that
#                                    camera-ray figure is an error there, the
#                                    rest is measured)
# Options: --size W H (default 1280 960), --runs N (3), --out FILE,
# --tests "PYTEST ARGS" (default: the kernel test files), --no-tests.
# Exit status: 0 when every step ran and the tests passed; 1 otherwise
# (gpu.json is written in either case, with what was measured).
set -uo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
T0=$(date +%s)
BUDGET=${GPU_BUDGET_S:-450}  # seconds for the whole run: steps are cut short past it
DEVICE=${RT_CL_DEVICE:-}
W=1280 H=960 RUNS=3 TINY=0 NOTESTS=0
OUT=$ROOT/bench/results/gpu.json
TESTS="tests/test_prims.py tests/test_shading.py tests/test_csg.py tests/test_maps.py tests/test_packets.py
tests/test_sampling.py tests/test_accel.py tests/test_noise.py tests/test_roundtrip.py"
while [ $# -gt 0 ]; do
  case $1 in
    --device) DEVICE=$2; shift 2 ;;
    --size) W=$2 H=$3; shift 3 ;;
    --runs) RUNS=$2; shift 2 ;;
    --tiny) TINY=1 W=16 H=12 RUNS=1 TESTS="tests/test_packets.py -k ties_go_to_the_smaller_id"; shift ;;
    --out) OUT=$2; shift 2 ;;
    --tests) TESTS=$2; shift 2 ;;
    --no-tests) NOTESTS=1; shift ;;
    -h|--help) sed -n '2,/^set -uo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "gpu.sh: unknown option $1 (--help)" >&2; exit 2 ;;
  esac
done
log() { echo "gpu.sh [$(( $(date +%s) - T0 )) s]: $*" >&2; }
left() { echo $(( BUDGET - ($(date +%s) - T0) )); }
SUDO=; [ "$(id -u)" -ne 0 ] && SUDO=sudo
STATUS=0
ICD_NOTE=""

# ---- 1. the OpenCL ICD of the NVIDIA driver
if [ -e /dev/nvidiactl ] || command -v nvidia-smi >/dev/null 2>&1; then
  command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader >&2
  lib=$(ldconfig -p 2>/dev/null | awk '/libnvidia-opencl\.so/ {print $NF; exit}')
  if [ -z "$lib" ]; then  # not in the linker's cache: the usual driver folders
    lib=$(find /usr/lib /usr/lib64 /usr/local/nvidia /usr/local/lib /opt -name 'libnvidia-opencl.so*' \
      -type f 2>/dev/null | sort | head -1)
  fi
  if [ -z "$lib" ]; then
    ICD_NOTE="no libnvidia-opencl.so* found: the driver's OpenCL part is not installed (in a container: the NVIDIA runtime's 'compute' capability mounts it)"
    log "$ICD_NOTE"
  elif ! grep -qs nvidia-opencl /etc/OpenCL/vendors/*.icd; then
    log "writing /etc/OpenCL/vendors/nvidia.icd -> $lib"
    $SUDO mkdir -p /etc/OpenCL/vendors && echo "$lib" | $SUDO tee /etc/OpenCL/vendors/nvidia.icd >/dev/null
    ICD_NOTE="wrote /etc/OpenCL/vendors/nvidia.icd ($lib)"
  else
    ICD_NOTE="found $(grep -ls nvidia-opencl /etc/OpenCL/vendors/*.icd | head -1) ($lib)"
  fi
fi
# the ocl-icd loader (libOpenCL.so.1), headers and clinfo: build/ needs them
if ! ldconfig -p 2>/dev/null | grep -q 'libOpenCL\.so\.1 '; then
  log "installing the ocl-icd loader"
  ./setup.sh --apt ocl-icd-libopencl1 ocl-icd-opencl-dev opencl-headers clinfo >&2 || STATUS=1
fi

# ---- 2. build
if [ ! -x .venv/bin/python ] || ! command -v cmake >/dev/null || ! command -v cc >/dev/null; then
  log "setting up (./setup.sh --no-render)"
  ./setup.sh --no-render >&2 || { log "setup failed"; exit 1; }
fi
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release >/dev/null && cmake --build build -j"$(nproc)" >/dev/null ||
  { log "build failed"; exit 1; }
RT=$ROOT/build/rt
export RT_CACHE_DIR=${RT_CACHE_DIR:-$ROOT/build/kernel-cache} POCL_WORK_GROUP_SPECIALIZATION=0
DEVICES=$("$RT" --list-devices 2>&1) || { echo "$DEVICES" >&2; log "no OpenCL device"; DEVICES=""; }
echo "$DEVICES" >&2
if [ -z "$DEVICE" ]; then  # the first GPU rt lists
  DEVICE=$(echo "$DEVICES" | sed -n 's/^ *device \([0-9]*:[0-9]*\): .*\[GPU.*/\1/p' | head -1)
  [ -n "$DEVICE" ] || { log "no GPU among the OpenCL devices (--device P:D picks another)"; STATUS=1; }
fi
DEVLINE=$(echo "$DEVICES" | grep -m1 "device $DEVICE:" | sed 's/^ *//')
log "${DEVLINE:-no device}"

# ---- 3. the kernel tests on the device
TESTS_RC=-1 TESTS_SUMMARY="not run"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
if [ $NOTESTS = 0 ] && [ -n "$DEVICE" ]; then
  tl=$(( $(left) - 150 ))  # leave the benchmarks at least 150 s
  [ $tl -gt 240 ] && tl=240
  if [ $tl -lt 30 ]; then
    TESTS_SUMMARY="skipped: out of time"
  else
    log "pytest on $DEVICE (at most $tl s): $TESTS"
    # shellcheck disable=SC2086  # TESTS is words
    RT_CL_DEVICE=$DEVICE timeout -k 10 $tl .venv/bin/python -m pytest -q -p no:cacheprovider $TESTS \
      >"$tmp/pytest.txt" 2>&1
    TESTS_RC=$?
    tail -15 "$tmp/pytest.txt" >&2
    TESTS_SUMMARY=$(grep -E '(passed|failed|error)' "$tmp/pytest.txt" | tail -1)
    [ $TESTS_RC = 124 ] && TESTS_SUMMARY="timed out after $tl s: $TESTS_SUMMARY"
    [ $TESTS_RC = 0 ] || STATUS=1
  fi
fi

# ---- 4, 5. the benchmarks and gpu.json
mkdir -p "$(dirname "$OUT")"
cat >"$tmp/bench.py" <<'EOF'
import json, os, re, statistics, subprocess, sys, tempfile, time
sys.path.insert(0, os.path.join(os.environ["ROOT"], "bench"))
sys.path.insert(0, os.path.join(os.environ["ROOT"], "python"))
import suite_scenes

env = os.environ
W, H, runs, tiny = int(env["W"]), int(env["H"]), int(env["RUNS"]), env["TINY"] == "1"
deadline = time.time() + float(env["LEFT"])
rt, device = env["RT"], env["DEVICE"]
tmp = tempfile.mkdtemp()
# the realistic-scene suite (bench/suite_scenes.py: five scenes of 300 to
# 100k primitives with shadows and reflection or refraction), its depths, at
# this size; --tiny: the two smallest
suite_scenes.write_all(tmp)
todo = [(n, os.path.join(tmp, f"{n}.ray"), list(opts[3:])) for n, opts in suite_scenes.SUITE.items()]
if tiny:
    todo = [t for t in todo if t[0] in ("showcase", "spheres2k")]
RENDER = re.compile(r"stats: render ([\d.]+) s")


def rt_run(path, opts):
    cmd = [rt, "-I", "-Q", "-s", path, "-d", os.path.join(tmp, "o.pfm"), "-z", str(W), str(H), "--device", device,
           "--stats", *opts]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    wall = time.perf_counter() - t0
    if p.returncode:
        raise RuntimeError(f"rt exited with {p.returncode}: {p.stderr[-500:]}")
    return wall, float(RENDER.search(p.stderr).group(1))


def cast_rate(path):
    """Camera rays only (rtcl.renderer.cast) on the device, in a child process:
    RT_PACKET=1 on a GPU, as rt's own rule has it."""
    code = f"""
import json, sys, time, statistics
sys.path.insert(0, {os.path.join(env['ROOT'], 'python')!r})
import pyopencl as cl
from rtcl import Session
from rtcl.renderer import cast, scene_buffers
pi, di = map(int, {device!r}.split(':'))
d = cl.get_platforms()[pi].get_devices()[di]
ctx = cl.Context([d]); q = cl.CommandQueue(ctx)
with Session({path!r}, '-z', '{W}', '{H}', '-j', '1', '-r', '0') as s:
    bufs = scene_buffers(s, ctx)
    cast(s, ctx, q, bufs)
    secs = []
    for _ in range({runs}):
        t0 = time.perf_counter(); cast(s, ctx, q, bufs); secs.append(time.perf_counter() - t0)
print(json.dumps({{"runs": secs, "rays": {W * H}, "gpu": bool(d.type & cl.device_type.GPU)}}))
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                       env=dict(env, RT_PACKET=env.get("CAST_PACKET", "")))
    if p.returncode:
        raise RuntimeError(p.stderr[-500:])
    r = json.loads(p.stdout.strip().splitlines()[-1])
    r["seconds"] = statistics.median(r["runs"])
    r["mrays"] = r["rays"] / r["seconds"] / 1e6
    return r


rows = []
for name, path, opts in todo:
    if time.time() > deadline:
        rows.append({"scene": name, "skipped": "out of time"})
        continue
    row = {"scene": name, "options": ["-z", str(W), str(H), *opts]}
    try:
        try:
            row["camera"] = cast_rate(path)
        except Exception as e:  # the rt binary's figures still count
            row["error"] = f"camera rays: {e}"
        rt_run(path, ["-j", "1", "-r", "0"])  # warm the kernel cache
        prim = [rt_run(path, ["-j", "1", "-r", "0"]) for _ in range(runs)]
        row["primary_render_s"] = statistics.median(r for _, r in prim)
        rt_run(path, opts)
        full = [rt_run(path, opts) for _ in range(runs)]
        row["full_whole_process_s"] = statistics.median(w for w, _ in full)
        row["full_render_s"] = statistics.median(r for _, r in full)
        row["full_runs"] = full
    except Exception as e:  # one scene's failure must not lose the others
        row["error"] = row.get("error", "") + f" rt: {e}"
    print(json.dumps(row), file=sys.stderr)
    rows.append(row)
out = {
    "what": {
        "camera.mrays": "camera rays only (rtcl.renderer.cast, one ray a pixel), million rays a second over the "
                        "median of the launches with their read-back: render only, warm",
        "primary_render_s": "rt -j 1 -r 0 (camera rays and their shading), kernel launches only (--stats render)",
        "full_whole_process_s": "rt with the scene's benchmark options, whole process (wall time: parse, "
                                "acceleration build, cached kernel load, render, write), warm kernel cache",
        "full_render_s": "the same renders, kernel launches only (--stats render)",
        "statistic": f"medians of {runs} runs after a warm-up run",
    },
    "device": device, "device_line": env["DEVLINE"], "icd": env["ICD_NOTE"],
    "size": [W, H], "tests": {"selection": env["TESTS"], "summary": env["TESTS_SUMMARY"],
                              "rc": int(env["TESTS_RC"])},
    "rows": rows,
}
print(json.dumps(out))
EOF
log "benchmarks ($(left) s left)"
LEFT=$(( $(left) - 20 )) ROOT=$ROOT RT=$RT DEVICE=$DEVICE W=$W H=$H RUNS=$RUNS TINY=$TINY DEVLINE=$DEVLINE \
  ICD_NOTE=$ICD_NOTE TESTS=$TESTS TESTS_SUMMARY=$TESTS_SUMMARY TESTS_RC=$TESTS_RC \
  CAST_PACKET=$(echo "$DEVLINE" | grep -q '\[GPU' && echo 1) \
  .venv/bin/python "$tmp/bench.py" >"$tmp/out.json" || STATUS=1
if [ -s "$tmp/out.json" ]; then
  python3 -c "import json, sys; d = json.load(open(sys.argv[1])); d['seconds'] = int(sys.argv[3]); \
json.dump(d, open(sys.argv[2], 'w'), indent=1)" "$tmp/out.json" "$OUT" $(( $(date +%s) - T0 ))
  grep -q '"error"\|"skipped"' "$OUT" && STATUS=1
  log "wrote $OUT"
fi
log "done in $(( $(date +%s) - T0 )) s, status $STATUS"
exit $STATUS
