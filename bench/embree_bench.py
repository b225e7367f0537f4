#!/usr/bin/env python3
"""rt's primary-ray rate against Embree 3 (issue 8): the ceiling a CPU can reach.

    PYTHONPATH=python .venv/bin/python bench/embree_bench.py [--json F] [--size 1280 960] [--repeats 5]

Scenes: bench/gen_scenes.py spheres (10k, 100k) and soup (100k triangles), and
scenes/primitives-free benchmark scenes made only of untransformed spheres and triangles
(snowman). Their lights are removed.

rt's primary-ray rate is the work Embree's figure measures: each pixel's camera ray
generated, traced to its nearest hit (primitive and distance written back), no shading:
rtcl.renderer.cast, the kernel rt_cast of kernels/render.cl, which traces camera rays
exactly as rt_render does (the same traversal and primitive tests, camera-ray packets
included). Timed in a child process (the kernel built and the scene uploaded first), the
whole cast of the image (launches and read-back), median of --repeats; all cores (PoCL's
default: the figures of the goal, rt's octree and --accel bbox and Embree taken in 3
alternating rounds, the median round of each) and one core (taskset -c 0 and
POCL_MAX_PTHREAD_COUNT=1; Debian's PoCL 3.1 ignores POCL_CPU_MAX_CU_NUM); by default (octree, 16-ray packets) and on all cores also with one ray
a work-item (RT_PACKET=1) and with --accel bbox. Beside it, the rt binary's full render of
the same scene at -j 1 -r 0 (camera rays, ambient shading, the image summed and written;
"render S s" of --stats, warm kernel cache), all cores.

Embree: bench/embree_rays.c, compiled here (cc -O3 -fopenmp ... -lembree3), the same spheres
(RTC_GEOMETRY_TYPE_SPHERE_POINT) and triangles as librt packs them (Session.buffer("prims"))
and the same camera rays, one thread and all threads, rtcIntersect1 and rtcIntersect8 (4x2
pixel packets), median of --repeats. The hit counts are compared (rt: pixels rt_cast finds a
hit for).
"""
import argparse
import json
import os
import pathlib
import re
import statistics
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import scenes as B  # noqa: E402
from rtcl import Session  # noqa: E402
from rtcl.to_pov import read  # noqa: E402

GEN = [("spheres", 10_000), ("spheres", 100_000), ("soup", 100_000)]
RENDER = re.compile(r"stats: render (\S+) s")
CAMERA = re.compile(r"stats: rays cast ([\d.]+) \(camera ([\d.]+)")
MODE = re.compile(r"mode (\S+) best (\S+) median (\S+) mrays (\S+) hits (\d+)")
BUILD = re.compile(r"build (\S+)")


def compile_embree(out):
    src = HERE / "embree_rays.c"
    if out.exists() and out.stat().st_mtime > src.stat().st_mtime:
        return out
    cmd = ["cc", "-O3", "-fopenmp", str(src), "-lembree3", "-lm", "-o", str(out)]
    subprocess.run(cmd, check=True)
    return out


def strip_lights(text):
    """The scene without its lights: comments dropped, then each #light_* directive with its
    data (up to the next #directive)."""
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    text = re.sub(r"//[^\n]*", " ", text)
    return re.sub(r"#light_\w+[^#]*", "", text)


def dump(session, path):
    """The scene's untransformed spheres and triangles and the camera, for embree_rays."""
    P = read(session)
    F = P["frame"]
    sph, tri, skipped = [], [], 0
    for p in P["prims"]:
        if int(p["csg"]) >= 0:
            skipped += 1
        elif int(p["type"]) == 0 and int(p["xform"]) < 0:
            sph.append(p["d"][:4])
        elif int(p["type"]) == 1:
            tri.append(p["d"][:9])
        else:
            skipped += 1
    with open(path, "wb") as f:
        f.write(struct.pack("<ii", int(F["width"]), int(F["height"])))
        for v in (F["eye"][:3], F["dir"][:3] * F["dist"], F["right"][:3], F["up"][:3]):
            f.write(np.asarray(v, "<f4").tobytes())
        f.write(struct.pack("<i", len(sph)) + np.asarray(sph, "<f4").reshape(-1).tobytes())
        f.write(struct.pack("<i", len(tri)) + np.asarray(tri, "<f4").reshape(-1).tobytes())
    return len(sph), len(tri), skipped


def run_rt(scene, size, env_extra, repeats, prefix=(), extra=()):
    env = dict(os.environ, **env_extra)
    cmd = [*prefix, str(B.rt_binary()), "-I", "-Q", "-s", str(scene), "-d", os.devnull + ".pfm", "-z", *map(str, size),
           "-j", "1", "-r", "0", "--stats", *extra]
    secs, cam = [], None
    with tempfile.TemporaryDirectory() as t:
        cmd[cmd.index("-d") + 1] = str(pathlib.Path(t) / "o.pfm")
        subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)  # warm the cache
        for _ in range(repeats):
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            secs.append(float(RENDER.search(p.stderr).group(1)))
            cam = float(CAMERA.search(p.stderr).group(2))
    med = statistics.median(secs)
    return {"seconds": med, "runs": secs, "camera_rays": cam, "mrays": cam / med / 1e6}


def cast_worker(scene, size, repeats, opts):
    """In the child: the median seconds of rtcl.renderer.cast over the image, and its hits."""
    import pyopencl as cl
    from rtcl.renderer import cast, scene_buffers

    ctx = cl.create_some_context(interactive=False)
    queue = cl.CommandQueue(ctx)
    with Session(str(scene), "-z", *map(str, size), "-j", "1", "-r", "0", *opts) as s:
        bufs = scene_buffers(s, ctx)
        prim, _ = cast(s, ctx, queue, bufs)  # builds the kernel, warms the caches
        secs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            cast(s, ctx, queue, bufs)
            secs.append(time.perf_counter() - t0)
        return {"runs": secs, "hits": int(np.count_nonzero(prim >= 0)), "rays": s.width * s.height}


def run_cast(scene, size, env_extra, repeats, prefix=(), extra=()):
    env = dict(os.environ, **env_extra)
    cmd = [*prefix, sys.executable, __file__, "--cast-worker", str(scene), *map(str, size), str(repeats), *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    r["seconds"] = statistics.median(r["runs"])
    r["mrays"] = r["rays"] / r["seconds"] / 1e6
    return r


def run_embree(exe, dumpfile, threads, repeats):
    pre = ["taskset", "-c", "0"] if threads == 1 else []
    p = subprocess.run([*pre, str(exe), str(dumpfile), str(threads), str(repeats)], capture_output=True, text=True,
                       check=True)
    out = {"build": float(BUILD.search(p.stdout).group(1))}
    for m in MODE.finditer(p.stdout):
        out[m.group(1)] = {"best": float(m.group(2)), "median": float(m.group(3)), "mrays": float(m.group(4)),
                           "hits": int(m.group(5))}
    return out


ROUNDS = 3


def median_round(results, key):
    """The round whose key is the median of the rounds' (all rounds kept in "rounds")."""
    order = sorted(results, key=key)
    out = dict(order[len(order) // 2])
    out["rounds"] = [key(r) for r in results]
    return out


def bench(size=(1280, 960), repeats=5, log=print):
    nthreads = os.cpu_count() or 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="rt-embree-") as tmp:
        tmp = pathlib.Path(tmp)
        exe = compile_embree(ROOT / "build" / "embree_rays")
        cases = []
        for gen, n in GEN:
            p = tmp / f"{gen}{n}.ray"
            subprocess.run([sys.executable, str(HERE / "gen_scenes.py"), gen, str(n), str(p)], check=True)
            cases.append((f"{gen} {n // 1000}k", p))
        for name, path, _ in B.available():
            if name == "snowman":
                cases.append((name, path))
        for name, path in cases:
            src = tmp / (pathlib.Path(path).stem + "-nolights.ray")
            src.write_text(strip_lights(pathlib.Path(path).read_text(errors="replace")))
            with Session(str(src), "-z", *map(str, size), "-j", "1", "-r", "0") as s:
                ns, nt, skipped = dump(s, tmp / "scene.bin")
            row = {"scene": name, "spheres": ns, "triangles": nt, "skipped": skipped, "size": list(size)}
            # the all-core figures the goal compares, in ROUNDS alternating rounds (rt octree, rt
            # bbox, Embree), each round a median of `repeats`: the machine's load drifts over
            # minutes, so each ratio is of figures taken side by side; the medians over rounds
            rounds = {"rt_all": [], "rt_all_bbox": [], "embree_all": []}
            for _ in range(ROUNDS):
                rounds["rt_all"].append(run_cast(src, size, {}, repeats))
                rounds["rt_all_bbox"].append(run_cast(src, size, {}, repeats, extra=("--accel", "bbox")))
                rounds["embree_all"].append(run_embree(exe, tmp / "scene.bin", nthreads, repeats))
            for k in ("rt_all", "rt_all_bbox"):
                row[k] = median_round(rounds[k], lambda r: r["mrays"])
            row["embree_all"] = median_round(rounds["embree_all"],
                                             lambda e: max(e["single"]["mrays"], e["packet8"]["mrays"]))
            row["rt_1"] = run_cast(src, size, {"POCL_MAX_PTHREAD_COUNT": "1"}, repeats, ("taskset", "-c", "0"))
            row["rt_all_scalar"] = run_cast(src, size, {"RT_PACKET": "1"}, repeats)
            row["render_all"] = run_rt(src, size, {}, repeats)
            row["rt_hits"] = row["rt_all"]["hits"]
            row["embree_1"] = run_embree(exe, tmp / "scene.bin", 1, repeats)
            for k in ("all", "1"):
                e = row[f"embree_{k}"]
                row[f"ratio_{k}"] = max(e["single"]["mrays"], e["packet8"]["mrays"]) / row[f"rt_{k}"]["mrays"]
            # rt's best on all cores: the default octree or the bounding-box hierarchy
            rt_best = max(row["rt_all"]["mrays"], row["rt_all_bbox"]["mrays"])
            row["ratio_all_best"] = row["ratio_all"] * row["rt_all"]["mrays"] / rt_best
            rows.append(row)
            log(f"embree: {name}: rt {row['rt_all']['mrays']:.2f} Mrays/s ({nthreads} cores), "
                f"{row['rt_1']['mrays']:.2f} (1); embree {row['embree_all']['packet8']['mrays']:.2f} / "
                f"{row['embree_1']['packet8']['mrays']:.2f} (packet8), hits rt {row['rt_hits']} embree "
                f"{row['embree_all']['single']['hits']}")
    return rows, nthreads


def markdown(rows, nthreads):
    L = [f"| scene | spheres / triangles | rt Mrays/s, 1 core / {nthreads} | rt, {nthreads}: one ray a work-item "
         f"/ --accel bbox | rt render, {nthreads} | Embree single-ray, 1 / {nthreads} | Embree 8-ray packets, "
         f"1 / {nthreads} | Embree best / rt, 1 core | Embree best / rt, {nthreads} | Embree best / rt's best "
         f"(octree or bbox), {nthreads} | hits rt / Embree |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]

    def mr(r, k):
        return f"{r[k]['mrays']:.2f}" if k in r else "-"

    for r in rows:
        e1, ea = r["embree_1"], r["embree_all"]
        L.append(f"| {r['scene']} | {r['spheres']} / {r['triangles']} | {r['rt_1']['mrays']:.2f} / "
                 f"{r['rt_all']['mrays']:.2f} | {mr(r, 'rt_all_scalar')} / {mr(r, 'rt_all_bbox')} | "
                 f"{mr(r, 'render_all')} | "
                 f"{e1['single']['mrays']:.2f} / {ea['single']['mrays']:.2f} | "
                 f"{e1['packet8']['mrays']:.2f} / {ea['packet8']['mrays']:.2f} | {r['ratio_1']:.2f}x | "
                 f"{r['ratio_all']:.2f}x | **{r.get('ratio_all_best', r['ratio_all']):.2f}x** | "
                 f"{r['rt_hits']} / {ea['single']['hits']} |")
    return "\n".join(L) + "\n"


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--cast-worker":
        scene, w, h, repeats, *opts = sys.argv[2:]
        print(json.dumps(cast_worker(scene, (int(w), int(h)), int(repeats), opts)))
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, nargs=2, default=(1280, 960))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    rows, n = bench(tuple(a.size), a.repeats, log=lambda m: print(m, file=sys.stderr))
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps({"threads": n, "rows": rows}, indent=1) + "\n")
    print(markdown(rows, n))


if __name__ == "__main__":
    main()
