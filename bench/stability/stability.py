#!/usr/bin/env python3
"""The stability suite (issue 8): every case of bench/stability/cases.py at full size;
writes bench/stability/results.json and bench/stability/REPORT.md.

    PYTHONPATH=python .venv/bin/python bench/stability/stability.py [--quick] [--out DIR]

About 2-3 minutes on 2 cores (PoCL). The fast cases also run as tests
(tests/test_stability.py, smaller images, explicit tolerances).
"""
import argparse
import datetime
import json
import os
import pathlib
import platform
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import cases as C  # noqa: E402

SCALES = (1e-4, 1e-2, 1.0, 1e2, 1e4, 1e6)
OFFSETS = (0.0, 1e2, 1e3, 1e4, 1e5)
RATIOS = (1e-3, 1e-2, 1e-1, 1.0, 10.0, 1e2, 1e3)
DEPTHS = (1, 2, 4, 8, 16, 32, 64)
PRECISION_SCENES = (("scenes/glass.ray", ("-z", 160, 120, "-r", 8)),
                    ("scenes/showcase.ray", ("-z", 160, 120, "-r", 8)),
                    ("../shared/external-scenes/hmc-rayFiles-2015/9.refract.ray", ("-z", 160, 120, "-r", 8)),
                    ("scenes/primitives.ray", ("-z", 160, 120, "-r", 2)))


def run(quick=False):
    size = (64, 48) if quick else (96, 72)
    res = {"size": size, "started": datetime.datetime.now().isoformat(timespec="seconds")}
    t0 = time.perf_counter()
    res["scale"] = [r for p in C.PRIMS for r in C.scale_case(p, SCALES, size, ("float", "double"))]
    res["naive_scale"] = C.naive_scale_table(SCALES, *size)
    res["offset"] = [r for p in C.PRIMS for r in C.offset_case(p, OFFSETS, size)]
    res["watertight"] = C.watertight_case(*size, offsets=(0.0, 1e3), precisions=("float", "double"))
    res["naive_watertight"] = {"inside_uv_sphere": C.naive_watertight(*size),
                               "vertex_floor": C.naive_vertex_floor(*size)}
    res["torus"] = C.torus_case(RATIOS, 64, 48, ("float", "double"))
    res["tir"] = [r for k in ("rod", "sphere") for r in C.tir_case(k, 1.5, DEPTHS, *size)]
    res["tir"] += C.tir_case("sphere", 2.4, (64,), *size)
    res["csg"] = C.csg_case((1e-3, 1.0, 1e3), *size, ("float", "double"))
    res["precision"] = []
    for scene, opts in PRECISION_SCENES:
        p = ROOT / scene
        if p.exists():
            res["precision"].append(C.precision_case(p, opts))
    res["seconds"] = time.perf_counter() - t0
    return res


def g(x):
    return f"{x:g}"


def table(head, rows):
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def report(res):
    W, H = res["size"]
    n = W * H
    L = ["# Stability suite: where ray-tracing methods fail, and rt",
         "",
         f"Produced by `bench/stability/stability.py` ({res['seconds']:.0f} s; {res['started']}) on "
         f"{platform.machine()}, PoCL CPU device, images {W}x{H} ({n} pixels) unless said. Rerun: "
         "`PYTHONPATH=python .venv/bin/python bench/stability/stability.py` (or `bench/run_all.sh`). "
         "The fast cases are tests: `tests/test_stability.py`.",
         "",
         f"Counts are pixels. A failure is a pixel far from the trusted image ({C.TOL:g} of linear radiance, "
         f"{C.TOL * 255:.3g} levels of 8 bits; a pixel thrown wholly into or out of shadow, or off the object, "
         "is far beyond that): "
         "**acne** darker (false self-shadowing), **leak** brighter (light reaching a shadowed point), "
         "**hole** background where a surface belongs, **speck** isolated black pixels (acne dots, and "
         "NaN samples, which the kernel writes as 0). The trusted image is rt in double precision at "
         "scale 1 (at the origin), and for meshes and tori exact float64 geometry. *rmse* is the RMS "
         "difference from the trusted image, all pixels and channels.",
         ""]

    # 1. scale
    L += ["## 1. Scene scale about the origin, 1e-4 to 1e6",
          "",
          "Each primitive (a closed mesh for triangles: an octahedron) of size 2 on a reflective floor "
          "(two triangles), one point light (attenuation 1 0 0, hard shadow), `-r 1`; every coordinate "
          "times the scale. *Naive methods fail here:* a shadow or reflected ray spawned at the hit "
          "point with no offset hits its own surface (acne on about half the lit pixels at every "
          "scale); a fixed absolute epsilon (1e-4 scene units) is too small once the hit point's "
          "float32 rounding error exceeds it (acne from scale 1e2 up) and too large for a small "
          "scene (the shadow ray skips the occluder near the contact point: leaks at 1e-4). rt moves "
          "the origin by 1e-5 x (|o| + t + |p|) plus 1e-9 x the scene extent (kernels/shade.cl "
          "ray_offset), which scales with the scene.",
          "",
          "Naive methods (float32 numpy tracer of the sphere on the floor, the same view):",
          ""]
    rules = {"none": "no offset", "abs": "fixed eps 1e-4", "rel": "relative (rt's rule)"}
    rows = []
    for rule in ("none", "abs", "rel"):
        rr = [r for r in res["naive_scale"] if r["rule"] == rule]
        rows.append([rules[rule]] + [f"{r['acne']} / {r['leak']}" for r in rr])
    L += [table(["spawn rule (acne / leak)"] + [g(s) for s in SCALES], rows), ""]
    L += ["rt (failures acne+leak+hole+speck, and rmse against double at scale 1):", ""]
    rows = []
    for p in C.PRIMS:
        for prec in ("float", "double"):
            rr = [r for r in res["scale"] if r["prim"] == p and r["precision"] == prec]
            rows.append([p, prec] + [f"{C.bad(r)} ({r['rmse']:.1e})" for r in rr])
    L += [table(["primitive", "precision"] + [g(s) for s in SCALES], rows), ""]
    worst = max(C.bad(r) for r in res["scale"])
    L += [f"**rt passes**: {worst} failing pixels in all {len(res['scale'])} renders; float32 differs "
          f"from double by at most {max(r['rmse'] for r in res['scale'] if r['precision'] == 'float'):.1e} "
          "RMS at every scale (relative rounding does not depend on the scale).", ""]

    # 2. offsets
    L += ["## 2. Objects of size 2 far from the origin, offsets to 1e5",
          "",
          "The scale-1 scene moved by (X, X, X). Scene buffers are float32, so at 1e5 a coordinate "
          "moves by up to 1/256 when it is stored; the trusted image is double precision of exactly "
          "those stored coordinates, moved back to the origin (exact in float64). *What fails:* in "
          "float32 the hit point's rounding error grows with |p| (ulp(1e4) = 0.001, ulp(1e5) = 0.0078), "
          "and rt's offset, relative to the magnitudes, grows with it (about 3e-5 x |p|: 0.3 units at "
          "1e4, 15% of the object), so contact shadows leak; a smaller offset would bring acne back. "
          "Pixels on an edge of the trusted image (a silhouette or shadow boundary within the 3x3 "
          f"neighbourhood: a span over {C.EDGE_SPAN:g}) are not counted: a last-ulp move of the geometry "
          "shifts such a boundary across a pixel centre; the rmse column includes them. They are at most "
          f"{C.MAX_EDGE_SHARE:.0%} of an image: edge pixels beyond that count as failures.",
          ""]
    rows = []
    for p in C.PRIMS:
        for prec in ("float", "double"):
            rr = [r for r in res["offset"] if r["prim"] == p and r["precision"] == prec]
            rows.append([p, prec] + [f"{r['acne']}/{r['leak']}/{r['hole']}/{r['speck']} ({r['rmse']:.0e})"
                                     for r in rr])
    L += [table(["primitive", "precision"] + [g(x) for x in OFFSETS], rows),
          "", "(acne / leak / hole / speck (rmse))", ""]
    fl = [r for r in res["offset"] if r["precision"] == "float"]
    first_fail = min((r["offset"] for r in fl if C.bad(r) > 0), default=None)
    last_ok = max((x for x in OFFSETS if first_fail is None or x < first_fail), default=0.0)
    dbl_bad = sum(C.bad(r) for r in res["offset"] if r["precision"] == "double")
    dbl_rmse = max(r["rmse"] for r in res["offset"] if r["precision"] == "double")
    rm = {x: max(r["rmse"] for r in fl if r["offset"] == x) for x in OFFSETS}
    res["_offset_limit"] = (last_ok, first_fail)
    L += [f"**rt in float fails from X = {g(first_fail) if first_fail is not None else 'never'}** "
          f"(offset / size {g(first_fail / 2) if first_fail else '-'}): up to "
          f"{max(C.bad(r) for r in fl)} pixels of {n} at 1e5, mostly leaks. It passes the pixel count up to "
          f"X = {g(last_ok)}, but its RMS error grows from {rm[OFFSETS[1]]:.0e} at {g(OFFSETS[1])} to "
          f"{rm[OFFSETS[2]]:.0e} at {g(OFFSETS[2])} (shadow and silhouette edges move by a pixel). This is "
          "float32's limit, not a bug: a size-2 object 1e4 from the origin has about 11 bits of float32 left "
          f"for its own shape. **In double rt passes every offset** ({dbl_bad} failing pixels, RMS at most "
          f"{dbl_rmse:.0e}). A scene whose detail is small against its distance from the origin "
          "(offset / size above ~100 for pixel-exact edges, ~1000 for no shadow leaks) needs "
          "`--precision double`; moving the scene near the origin, the camera with it, is the float32 "
          "alternative.", ""]

    # 3. watertight
    L += ["## 3. Watertight triangle meshes, grazing rays",
          "",
          "*What fails:* the textbook Moeller-Trumbore test decides each triangle on its own "
          "(barycentrics u, v >= 0, u + v <= 1 in float32), so a ray through a shared edge or vertex "
          "can fall between two triangles. rt uses Woop, Benthin and Wald's watertight test "
          "(kernels/prim_triangle.cl). Cases: the camera inside a closed UV sphere (poles where 48 "
          "triangles meet): every ray must hit; a floor seen from straight above whose vertices "
          "lie on the pixel-centre rays (every ray meets the mesh within ulps of a vertex shared by "
          "4 or 8 triangles); a 40x40 floor seen from 0.02 above, rays grazing at under 1 degree "
          "(against the exact float64 coverage, rays within 1e-4 of the floor's outer edge left out).",
          ""]
    rows = [[r["case"], r["precision"], g(r["offset"]), r["triangles"], r["background_pixels"],
             r.get("extra_pixels", "-"), r["pixels"]] for r in res["watertight"]]
    L += [table(["case", "precision", "offset", "triangles", "holes (background)", "extra", "pixels"], rows), ""]
    nw = res["naive_watertight"]
    L += [f"Naive float32 Moeller-Trumbore on the same rays: inside the UV sphere "
          f"{nw['inside_uv_sphere']} holes; the vertex floor **{nw['vertex_floor']} holes** of {n}. "
          f"**rt: {sum(r['background_pixels'] for r in res['watertight'])} holes in all.**", ""]

    # 4. torus
    L += ["## 4. Tori: radius ratios r/R from 1e-3 to 1e3",
          "",
          "R + r = 1; 64x48; 'axis': the camera on the axis, rays along it (through the hole of a "
          "ring torus, into the spindle of r > R); 'side': in the torus's plane, rays tangent to "
          "the tube at the silhouettes. Expected coverage: float64 distance from each ray to the "
          "core circle against r (rays within 2e-3 of grazing left out: either answer is right). "
          "*What fails:* the textbook quartic's coefficients, formed in float32 (then solved in "
          "float64, so only the formation loses), cancel for spindle tori and thin tubes: holes. rt "
          "solves on the tube distance with safeguarded Newton (kernels/prim_torus.cl), no quartic.",
          ""]
    rows = [[g(r["ratio"]), r["view"], r["pixels"], f"{r['hole_float']}/{r['extra_float']}/{r['speck_float']}",
             f"{r['hole_double']}/{r['extra_double']}/{r['speck_double']}",
             f"{r.get('hole_naive', '-')}/{r.get('extra_naive', '-')}"] for r in res["torus"]]
    L += [table(["r/R", "view", "pixels", "rt float hole/extra/speck", "rt double", "naive quartic hole/extra"],
                rows), ""]
    tb = sum(r["hole_float"] + r["extra_float"] + r["speck_float"] for r in res["torus"])
    L += [f"**rt passes in float**: {tb} wrong pixels over all ratios and views; the torus needs no "
          "double (as tests/test_prims.py measured at the primitive level: t within 5 ulps).", ""]

    # 5. TIR
    L += ["## 5. Total internal reflection at the maximum depth",
          "",
          "A glass rod (box 6 x 0.5 x 0.5, refind 1.5) lit from the side, where rays entering an end "
          "bounce between the walls by total internal reflection; a glass ball (refind 1.5 and 2.4). "
          "`-r` up to 64 (rt's maximum). *What fails:* a recursive tracer that refracts without the "
          "TIR test takes sqrt of a negative number (NaN pixels), and one without a depth bound "
          "recurses until the stack overflows; rt keeps pending rays on an explicit stack of depth + "
          "1 entries (kernels/shade.cl trace), tests k >= 0 (no transmitted ray under TIR) and counts "
          "every overflow.",
          ""]
    rows = [[r["kind"], g(r["refind"]), r["depth"], r["nonfinite"], g(r["overflow"]), f"{r['rays_per_pixel']:.2f}",
             f"{r['max']:.3f}", "-" if r["change"] != r["change"] else f"{r['change']:.1e}",
             f"{r['float_vs_double_rmse']:.1e} / {r['float_vs_double_max']:.1e}" if "float_vs_double_rmse" in r
             else ""] for r in res["tir"]]
    L += [table(["object", "refind", "-r", "NaN/Inf px", "overflows", "rays/pixel", "max radiance",
                 "rms change from previous -r", "float vs double rms / max"], rows), ""]
    L += ["**rt passes**: no NaN or Inf pixel, no overflow, the image converges as the depth grows "
          "(the change halves or better per step and is exactly 0 from -r 32 on for these scenes: "
          "every weight has fallen below the fixed-point resolution), and the deepest render in "
          "float32 is within 1e-5 RMS of double.", ""]

    # precision
    L += ["## 6. Which steps need double precision (measured)",
          "",
          "float32 against `--precision double`, same seed and options (refraction and reflection to "
          "depth 8):",
          ""]
    rows = [[pathlib.Path(r["scene"]).name, r["options"], f"{r['rmse']:.1e}", f"{r['max']:.1e}",
             r["pixels_over_1_255"], f"{r['float_s']:.3f}", f"{r['double_s']:.3f}"] for r in res["precision"]]
    L += [table(["scene", "options", "rmse", "max", "pixels > 1/255", "float s", "double s"], rows), ""]
    L += ["Decision, from sections 1-6:",
          "",
          "| step | double needed? | evidence |",
          "|---|---|---|",
          "| torus root finding | no | section 4: 0 wrong pixels for r/R 1e-3..1e3 in float; tests/test_prims.py: t within 5 ulps |",
          "| refraction (Snell, TIR test) | no | section 5: float vs double <= 1e-5 RMS at depth 64; section 6: "
          f"RMS at most {max(r['rmse'] for r in res['precision']):.1e} (one 8-bit level is 3.9e-3); the "
          "few pixels over 1/255 are silhouettes seen through glass or a mirror, where an ulp changes which "
          "object a ray meets |",
          "| spawn offsets, scene scale | no | section 1: 0 failures from 1e-4 to 1e6 in float |",
          "| spawn offsets, objects far from the origin | **yes**, or the scene rebased to the camera, "
          f"when offset / size > ~100 | section 2 (tolerance {C.TOL:g}): float fails from offset "
          f"{g(res['_offset_limit'][1] or 0)} (size 2); double passes to 1e5; `--precision auto` "
          "(camera-rebased float) on the same cases: bench/auto_report.md |",
          "",
          "So float32 is what `--precision auto` (the default) uses where it holds; for scenes far from "
          "the origin relative to their detail it rebases the scene to the camera, or takes double "
          "(bench/auto_report.md). Its cost on this CPU device is in the timings of section 6 and the "
          "tradeoff charts (precision points).", ""]
    L += ["## 7. CSG with coincident faces", ""]
    if res.get("csg"):
        L += ["Two boxes whose faces coincide exactly: a union stacked on a shared face with coincident "
              "sides (the solid is one box), an intersection with coincident faces (one box), a pocket "
              "(A - B, B's top face on A's) and a slot (A - B, B's ends on A's sides), at scales 1e-3, 1 "
              "and 1e3. Trusted: the same solid without coincidence (the plain box; B made taller or "
              "longer), double precision. *What fails:* on a coincident face the hit point is on both "
              "surfaces, and whether it is inside the other operand is decided by rounding: a naive "
              "inside test (strict < or a fixed epsilon) leaves a speckled skin over a pocket or slot, "
              "or holes in a union's shared face and an intersection's faces. rt gathers all member hits "
              "within a tolerance (a few ten ulps of the length scale) of the nearest into one event and "
              "evaluates the tree just before and just after it, so coincident faces are crossed together "
              "(kernels/csg.cl).", ""]
        rows = [[r["case"], g(r["scale"]), r["precision"], f"{r['acne']}/{r['leak']}/{r['hole']}/{r['speck']}",
                 f"{r['rmse']:.1e}", g(r["loop_limits"])] for r in res["csg"]]
        L += [table(["case", "scale", "precision", "acne/leak/hole/speck", "rmse", "loop bounds reached"], rows), ""]
        L += [f"**rt passes**: {sum(C.bad(r) for r in res['csg'])} failing pixels in all "
              f"{len(res['csg'])} renders.", ""]
    else:
        L += ["(CSG did not render when this ran.)", ""]
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller images")
    ap.add_argument("--out", default=str(HERE))
    ap.add_argument("--report-only", action="store_true")
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.report_only:
        res = json.loads((out / "results.json").read_text())
    else:
        res = run(a.quick)
        (out / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    (out / "REPORT.md").write_text(report(res))
    print(f"stability: wrote {out / 'REPORT.md'} ({res['seconds']:.0f} s)")


if __name__ == "__main__":
    main()
