#!/usr/bin/env python3
"""rt's camera-ray and shadow-ray rates against Embree 3, and rt's full render against its
camera-ray rate.

    PYTHONPATH=python .venv/bin/python bench/embree_bench.py [--json F] [--size 1280 960] [--repeats 5]

Scenes: bench/gen_scenes.py spheres (10k, 100k) and soup (100k triangles), and
scenes/primitives-free benchmark scenes made only of untransformed spheres and triangles
(snowman). For camera rays and the render their lights are removed; for shadow rays they
get one point light instead: the scene's first point light, or (snowman has a directional
light only) one at the centre of the primitives' bounds + their diagonal x (0.5 up +
0.3 right - 0.3 view direction).

rt's camera-ray rate is the work Embree's figure measures: each pixel's camera ray
generated, traced to its nearest hit (primitive and distance written back), no shading:
rtcl.renderer.cast, the kernel rt_cast of kernels/render.cl, which traces camera rays
exactly as rt_render does (the same traversal and primitive tests, 16-ray packets
included). rt's shadow-ray rate: from each camera hit, the shadow ray toward the point
light that rt's shading traces (none where the light adds nothing: behind an opaque
surface), any-hit, traced as rt_render traces it (a block's rays, those of a 4 x 4 pixel
tile, as a packet with any-hit traversal, one by one when fewer than 6 of its pixels have
one): rtcl.renderer.ShadowCast, the kernel rt_shadow, on rays made once before from the
camera hits and kept on the device (kernel rt_shadow_rays), as Embree's are. Both timed in a child
process (the kernel built and the scene uploaded first), the whole launch over the image
and the read-back, median of --repeats, wall seconds and the process's CPU seconds; all
cores (PoCL's default) and one core (taskset -c 0 and POCL_MAX_PTHREAD_COUNT=1; Debian's
PoCL ignores POCL_CPU_MAX_CU_NUM), with the default octree and with --accel bbox, and on
all cores with one ray a work-item (RT_PACKET=1).

Embree: bench/embree_rays.c, compiled here (cc -O3 -fopenmp ... -lembree3), the same spheres
(RTC_GEOMETRY_TYPE_SPHERE_POINT) and triangles as librt packs them (Session.buffer("prims")),
the same camera rays and the very shadow rays rt traces (written out by rt_shadow: origin,
direction, tfar), one thread and all threads, rtcIntersect1/4/8/16 and rtcOccluded1/4/8/16
(packets on 2x2, 4x2 and 4x4 pixel tiles), median of --repeats. "Embree's best" is its
fastest of the four for each kind of ray, thread count and scene. The hit counts (camera
rays) and blocked counts (shadow rays) of the two are compared.

The full render: the rt binary at -j 1 -r 0 (camera rays, ambient shading, the fixed-point
sums read back and added up by the host while the next launch runs, the image made;
"render S s" of --stats, warm kernel cache), all cores and one core, against rt's
camera-ray rate (rt_cast) on the same cores.

The all-core figures that the goals compare (rt octree, rt bbox, Embree, the render) are taken
in 3 alternating rounds, each round a median of --repeats; the tables give the median round
of each (the machine's load drifts over minutes, so each ratio is of figures taken side by
side).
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

GEN = [("spheres", 10_000), ("soup", 100_000), ("spheres", 100_000)]
RENDER = re.compile(r"stats: render (\S+) s \(cpu (\S+) s\)")
CAMERA = re.compile(r"stats: rays cast ([\d.]+) \(camera ([\d.]+)")
MODE = re.compile(r"mode (\S+) best (\S+) median (\S+) cpu (\S+) mrays (\S+) hits (\d+)")
NATIVE = re.compile(r"native packets: ([^\n]*)")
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


def shadow_light(session):
    """The point light of the shadow-ray measurement: the scene's first point light, else one
    placed from the primitives' bounds (module docstring)."""
    P = read(session)
    for L in P["lights"]:
        if int(L["type"]) == 1:
            return [float(x) for x in L["pos"][:3]]
    pts = []
    for p in P["prims"]:
        if int(p["type"]) == 0:
            c, r = np.asarray(p["d"][:3], float), abs(float(p["d"][3]))
            pts += [c - r, c + r]
        elif int(p["type"]) == 1:
            pts += list(np.asarray(p["d"][:9], float).reshape(3, 3))
    pts = np.asarray(pts)
    lo, hi = pts.min(0), pts.max(0)
    diag = float(np.linalg.norm(hi - lo))
    F = P["frame"]
    v = 0.5 * np.asarray(F["up"][:3], float) + 0.3 * np.asarray(F["right"][:3], float) - 0.3 * np.asarray(F["dir"][:3], float)
    return list((lo + hi) / 2 + diag * v)


def dump(session, path, shadow_rays=None):
    """The scene's untransformed spheres and triangles, the camera and the shadow rays
    ((H, W, 8) float32, ShadowCast.rays: the 8th value 1 where there is a ray), for
    embree_rays."""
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
        if shadow_rays is None:
            f.write(struct.pack("<i", 0))
        else:
            f.write(struct.pack("<i", shadow_rays.shape[0] * shadow_rays.shape[1]))
            f.write(np.ascontiguousarray(shadow_rays, "<f4").tobytes())
    return len(sph), len(tri), skipped


def run_rt(scene, size, env_extra, repeats, prefix=(), extra=()):
    env = dict(os.environ, **env_extra)
    cmd = [*prefix, str(B.rt_binary()), "-I", "-Q", "-s", str(scene), "-d", os.devnull + ".pfm", "-z", *map(str, size),
           "-j", "1", "-r", "0", "--stats", *extra]
    secs, cpus, cam = [], [], None
    with tempfile.TemporaryDirectory() as t:
        cmd[cmd.index("-d") + 1] = str(pathlib.Path(t) / "o.pfm")
        subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)  # warm the cache
        for _ in range(repeats):
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            m = RENDER.search(p.stderr)
            secs.append(float(m.group(1)))
            cpus.append(float(m.group(2)))
            cam = float(CAMERA.search(p.stderr).group(2))
    med = statistics.median(secs)
    return {"seconds": med, "runs": secs, "cpu": statistics.median(cpus), "camera_rays": cam, "mrays": cam / med / 1e6}


def cast_worker(scene, shadow_scene, size, repeats, opts):
    """In the child: rtcl.renderer.cast (camera rays) and ShadowCast.run (shadow rays) over the
    image, alternately, repeats times each: wall and CPU seconds, hits and blocked rays."""
    import pyopencl as cl
    from rtcl.renderer import ShadowCast, cast, scene_buffers

    ctx = cl.create_some_context(interactive=False)
    queue = cl.CommandQueue(ctx)
    common = ("-z", *map(str, size), "-j", "1", "-r", "0", *opts)
    with Session(str(scene), *common) as s, Session(str(shadow_scene), *common) as s2:
        bufs = scene_buffers(s, ctx)
        prim, _ = cast(s, ctx, queue, bufs)  # builds the kernel, warms the caches
        sc = ShadowCast(s2, ctx, queue, light=0)
        occ = sc.run()
        out = {"rays": s.width * s.height, "hits": int(np.count_nonzero(prim >= 0)),
               "shadow_rays": int(np.count_nonzero(occ >= 0)), "blocked": int(np.count_nonzero(occ == 1))}
        runs = {"camera": ([], []), "shadow": ([], [])}
        for _ in range(repeats):
            for k, f in (("camera", lambda: cast(s, ctx, queue, bufs)), ("shadow", sc.run)):
                t0, c0 = time.perf_counter(), time.process_time()
                f()
                runs[k][0].append(time.perf_counter() - t0)
                runs[k][1].append(time.process_time() - c0)
        for k, (w, c) in runs.items():
            out[k] = {"runs": w, "seconds": statistics.median(w), "cpu": statistics.median(c)}
        return out


def run_cast(scene, shadow_scene, size, env_extra, repeats, prefix=(), extra=()):
    env = dict(os.environ, **env_extra)
    cmd = [*prefix, sys.executable, __file__, "--cast-worker", str(scene), str(shadow_scene), *map(str, size), str(repeats),
           *extra]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    r = json.loads(p.stdout.strip().splitlines()[-1])
    r["camera"]["mrays"] = r["rays"] / r["camera"]["seconds"] / 1e6
    r["shadow"]["mrays"] = r["shadow_rays"] / r["shadow"]["seconds"] / 1e6
    return r


def run_embree(exe, dumpfile, threads, repeats):
    pre = ["taskset", "-c", "0"] if threads == 1 else []
    p = subprocess.run([*pre, str(exe), str(dumpfile), str(threads), str(repeats)], capture_output=True, text=True,
                       check=True)
    out = {"build": float(BUILD.search(p.stdout).group(1)), "native": NATIVE.search(p.stdout).group(1)}
    for m in MODE.finditer(p.stdout):
        out[m.group(1)] = {"best": float(m.group(2)), "median": float(m.group(3)), "cpu": float(m.group(4)),
                           "mrays": float(m.group(5)), "hits": int(m.group(6))}
    return out


ROUNDS = 3
CAMERA_MODES = ("single", "packet4", "packet8", "packet16")
SHADOW_MODES = ("occluded1", "occluded4", "occluded8", "occluded16")


def embree_best(e, kind):
    """Embree's fastest mode for camera or shadow rays: (mode, Mrays/s)."""
    modes = CAMERA_MODES if kind == "camera" else SHADOW_MODES
    return max(((m, e[m]["mrays"]) for m in modes), key=lambda x: x[1])


def median_round(results, key):
    """The round whose key is the median of the rounds' (all rounds kept in "rounds")."""
    order = sorted(results, key=key)
    out = dict(order[len(order) // 2])
    out["rounds"] = [key(r) for r in results]
    return out


def bench(size=(1280, 960), repeats=5, log=print, on_row=None):
    import pyopencl as cl
    from rtcl.renderer import ShadowCast

    nthreads = os.cpu_count() or 1
    one = {"POCL_MAX_PTHREAD_COUNT": "1"}, ("taskset", "-c", "0")
    ctx = cl.create_some_context(interactive=False)
    queue = cl.CommandQueue(ctx)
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
        cases.sort(key=lambda c: c[0] == "spheres 100k")  # the slowest to load last: partial runs keep the rest
        for name, path in cases:
            text = pathlib.Path(path).read_text(errors="replace")
            src = tmp / (pathlib.Path(path).stem + "-nolights.ray")
            src.write_text(strip_lights(text))
            with Session(str(path), "-z", *map(str, size)) as s0:
                light = shadow_light(s0)
            lit = tmp / (pathlib.Path(path).stem + "-onelight.ray")
            lit.write_text(strip_lights(text).replace("#rayfile_end", "") + "\n#light_point -- 1 1 1 "
                           + " ".join(f"{x:.9g}" for x in light) + " 1 0 0\n")
            with Session(str(lit), "-z", *map(str, size), "-j", "1", "-r", "0") as s:
                ns, nt, skipped = dump(s, tmp / "scene.bin", ShadowCast(s, ctx, queue, light=0).rays())
            row = {"scene": name, "spheres": ns, "triangles": nt, "skipped": skipped, "size": list(size),
                   "light": light}
            rounds = {"rt_all": [], "rt_all_bbox": [], "embree_all": [], "render_all": []}
            for _ in range(ROUNDS):
                rounds["rt_all"].append(run_cast(src, lit, size, {}, repeats))
                rounds["rt_all_bbox"].append(run_cast(src, lit, size, {}, repeats, extra=("--accel", "bbox")))
                rounds["embree_all"].append(run_embree(exe, tmp / "scene.bin", nthreads, repeats))
                rounds["render_all"].append(run_rt(src, size, {}, repeats))
            for k in ("rt_all", "rt_all_bbox"):
                row[k] = median_round(rounds[k], lambda r: r["camera"]["mrays"])
                row[k + "_shadow_round"] = median_round(rounds[k], lambda r: r["shadow"]["mrays"])["shadow"]
            row["embree_all"] = median_round(rounds["embree_all"], lambda e: embree_best(e, "camera")[1])
            row["embree_all_shadow_round"] = median_round(rounds["embree_all"], lambda e: embree_best(e, "shadow")[1])
            row["render_all"] = median_round(rounds["render_all"], lambda r: r["mrays"])
            # one core, side by side: rt octree and bbox, the render, Embree
            row["rt_1"] = run_cast(src, lit, size, one[0], repeats, one[1])
            row["rt_1_bbox"] = run_cast(src, lit, size, one[0], repeats, one[1], extra=("--accel", "bbox"))
            row["render_1"] = run_rt(src, size, one[0], repeats, one[1])
            row["embree_1"] = run_embree(exe, tmp / "scene.bin", 1, repeats)
            row["rt_all_scalar"] = run_cast(src, lit, size, {"RT_PACKET": "1"}, repeats)
            rows.append(row)
            if on_row:
                on_row(rows, nthreads)  # partial results survive an interrupted run
            r = ratios(row)
            log(f"embree: {name}: camera Embree best / rt best {r['camera_1']:.2f}x (1 core) {r['camera_all']:.2f}x "
                f"({nthreads}); shadow {r['shadow_1']:.2f}x / {r['shadow_all']:.2f}x; render / camera rays "
                f"{r['render_1']:.2f} / {r['render_all']:.2f}; hits rt {row['rt_all']['hits']} embree "
                f"{row['embree_all']['single']['hits']}, blocked rt {row['rt_all']['blocked']} embree "
                f"{row['embree_all']['occluded1']['hits']}")
    return rows, nthreads


def rt_best(row, cores, kind):
    """rt's faster structure (octree or bbox) for a kind of ray: Mrays/s."""
    if cores == "all":
        a = row["rt_all"][kind] if kind == "camera" else row["rt_all_shadow_round"]
        b = row["rt_all_bbox"][kind] if kind == "camera" else row["rt_all_bbox_shadow_round"]
    else:
        a, b = row["rt_1"][kind], row["rt_1_bbox"][kind]
    return max(a["mrays"], b["mrays"])


def ratios(row):
    """Embree's best / rt's best, camera and shadow rays, 1 core and all; render / camera rays."""
    ea = row["embree_all"], row["embree_all_shadow_round"]
    return {"camera_1": embree_best(row["embree_1"], "camera")[1] / rt_best(row, "1", "camera"),
            "camera_all": embree_best(ea[0], "camera")[1] / rt_best(row, "all", "camera"),
            "shadow_1": embree_best(row["embree_1"], "shadow")[1] / rt_best(row, "1", "shadow"),
            "shadow_all": embree_best(ea[1], "shadow")[1] / rt_best(row, "all", "shadow"),
            "render_1": row["render_1"]["mrays"] / row["rt_1"]["camera"]["mrays"],
            "render_all": row["render_all"]["mrays"] / row["rt_all"]["camera"]["mrays"]}


def markdown(rows, nthreads):
    n = nthreads

    def mr(x):
        return f"{x['mrays']:.2f}"

    def em(e1, ea, m):
        return f"{e1[m]['mrays']:.2f} / {ea[m]['mrays']:.2f}"

    L = ["Camera rays, Mrays/s (wall; 1 core / " f"{n}):", "",
         f"| scene | spheres / triangles | rt octree | rt bbox | rt one ray a work-item, {n} | Embree rtcIntersect1 | "
         "rtcIntersect4 | rtcIntersect8 | rtcIntersect16 | **Embree best / rt's best**, 1 core / " f"{n} | hits rt / Embree |",
         "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        q = ratios(r)
        e1, ea = r["embree_1"], r["embree_all"]
        L.append(f"| {r['scene']} | {r['spheres']} / {r['triangles']} | {mr(r['rt_1']['camera'])} / "
                 f"{mr(r['rt_all']['camera'])} | {mr(r['rt_1_bbox']['camera'])} / {mr(r['rt_all_bbox']['camera'])} | "
                 f"{mr(r['rt_all_scalar']['camera'])} | " + " | ".join(em(e1, ea, m) for m in CAMERA_MODES) +
                 f" | **{q['camera_1']:.2f}x / {q['camera_all']:.2f}x** | {r['rt_all']['hits']} / {ea['single']['hits']} |")
    L += ["", "Shadow rays toward one point light from the camera hits, Mrays/s (wall; 1 core / " f"{n}):", "",
          f"| scene | shadow rays (blocked, rt / Embree) | rt octree | rt bbox | rt one ray a work-item, {n} | "
          "Embree rtcOccluded1 | rtcOccluded4 | rtcOccluded8 | rtcOccluded16 | **Embree best / rt's best**, 1 core / "
          f"{n} |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        q = ratios(r)
        e1, ea = r["embree_1"], r["embree_all_shadow_round"]
        L.append(f"| {r['scene']} | {r['rt_all']['shadow_rays']} ({r['rt_all']['blocked']} / {ea['occluded1']['hits']}) | "
                 f"{mr(r['rt_1']['shadow'])} / {mr(r['rt_all_shadow_round'])} | {mr(r['rt_1_bbox']['shadow'])} / "
                 f"{mr(r['rt_all_bbox_shadow_round'])} | {mr(r['rt_all_scalar']['shadow'])} | "
                 + " | ".join(em(e1, ea, m) for m in SHADOW_MODES) + f" | **{q['shadow_1']:.2f}x / {q['shadow_all']:.2f}x** |")
    L += ["", "The full render (rt binary, ambient only, -j 1 -r 0) against the camera-ray rate (rt_cast, octree):", "",
          f"| scene | render Mrays/s, 1 core / {n} | render CPU s, 1 core / {n} | camera rays Mrays/s, 1 core / {n} | "
          f"camera rays CPU s, 1 core / {n} | **render / camera-ray rate**, 1 core / {n} |",
          "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        q = ratios(r)
        L.append(f"| {r['scene']} | {mr(r['render_1'])} / {mr(r['render_all'])} | {r['render_1']['cpu']:.3f} / "
                 f"{r['render_all']['cpu']:.3f} | {mr(r['rt_1']['camera'])} / {mr(r['rt_all']['camera'])} | "
                 f"{r['rt_1']['camera']['cpu']:.3f} / {r['rt_all']['camera']['cpu']:.3f} | "
                 f"**{q['render_1']:.2f} / {q['render_all']:.2f}** |")
    return "\n".join(L) + "\n"


def section(d):
    """REPORT.md section 4 (bench/make_report.py) from embree.json."""
    rows, n = d["rows"], d["threads"]
    doc = __doc__.split("\n\n")[2:]
    L = [" ".join(par.split()) + "\n" for par in doc]
    L += [markdown(rows, n)]
    spread = max(max(r[k]["rounds"]) / min(r[k]["rounds"]) for r in rows for k in ("rt_all", "rt_all_bbox"))
    L += [f"How noisy the wall figures are: rt's {n}-thread camera-ray rate varied up to {spread:.2f}x between the 3 "
          "rounds of a scene (the machine is shared; the rounds are in embree.json). The CPU seconds in the last "
          "table are steadier.", ""]
    q = [ratios(r) for r in rows]

    def span(k):
        v = sorted(x[k] for x in q)
        return f"{v[0]:.2f}x to {v[-1]:.2f}x"

    def goal(ok):
        return "met" if ok else "missed"

    cam = all(x["camera_all"] <= 1.5 for x in q)
    sh = all(x["shadow_all"] <= 1.5 for x in q)
    L += [f"**Goal (Embree's best / rt's best at most 1.5x on every scene, on {n} threads): camera rays "
          f"{goal(cam)}, shadow rays {goal(sh)}.** Camera rays: {span('camera_all')} on {n} threads, "
          f"{span('camera_1')} on 1 core; shadow rays: {span('shadow_all')} on {n} threads, {span('shadow_1')} on 1 core. "
          + hits_sentence(rows), ""]
    miss = [f"{r['scene']} ({x['camera_all']:.2f}x camera, {x['shadow_all']:.2f}x shadow)" for r, x in zip(rows, q)
            if x["camera_all"] > 1.5 or x["shadow_all"] > 1.5]
    if miss:
        L += ["Over 1.5x on: " + ", ".join(miss) + ".", ""]
    native = rows[0]["embree_all"].get("native", "")
    L += [f"Embree's packets here: {native} (rtcGetDeviceProperty RTC_DEVICE_PROPERTY_NATIVE_RAY4/8/16_SUPPORTED; "
          "where a width is not native, Embree 3 splits the packet into its native width through its ray-stream "
          "filter, so rtcIntersect16 and rtcOccluded16 run as two 8-wide packets on a CPU without AVX-512).", ""]
    rend = all(x["render_all"] >= 0.8 for x in q)
    L += [f"**Goal (the full render at least 0.8x the camera-ray rate): {goal(rend)}**: {span('render_all')} on {n} "
          f"threads, {span('render_1')} on 1 core (wall seconds; the CPU seconds are in the table).", ""]
    L += ["How the packet rate got here, and what was tried and measured no better, is a dated, "
          "hand-written record in [packet_notes.md](packet_notes.md) (its figures are from the machine "
          "and the day it names, not from this run).", ""]
    return L


def hits_sentence(rows):
    """How far rt's and Embree's hit and blocked counts are apart, from the data."""
    hd = max(abs(r["rt_all"]["hits"] - r["embree_all"]["single"]["hits"]) for r in rows)
    bd = max(abs(r["rt_all"]["blocked"] - r["embree_all"]["occluded1"]["hits"]) for r in rows)
    frac = max(abs(r["rt_all"]["blocked"] - r["embree_all"]["occluded1"]["hits"]) / max(1, r["rt_all"]["shadow_rays"])
               for r in rows)
    return (f"The camera-ray hit counts differ by at most {hd} a scene and the blocked shadow-ray counts by at most "
            f"{bd} ({100 * frac:.3f}% of the shadow rays; rays grazing a silhouette or through a shared edge, "
            "decided by float rounding either way).")


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--cast-worker":
        scene, shadow_scene, w, h, repeats, *opts = sys.argv[2:]
        print(json.dumps(cast_worker(scene, shadow_scene, (int(w), int(h)), int(repeats), opts)))
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("--size", type=int, nargs=2, default=(1280, 960))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    def save(rows, n):
        if a.json:
            pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(a.json).write_text(json.dumps({"threads": n, "rows": rows}, indent=1) + "\n")

    rows, n = bench(tuple(a.size), a.repeats, log=lambda m: print(m, file=sys.stderr), on_row=save)
    save(rows, n)
    print(markdown(rows, n))


if __name__ == "__main__":
    main()
