#!/usr/bin/env python3
"""rt side by side with POV-Ray 3.7 (issue 8): the benchmark scenes (bench/scenes.py)
converted by rtcl.to_pov and rendered by both at the same resolution, recursion depth and
samples per pixel; POV-Ray with all threads.

    PYTHONPATH=python .venv/bin/python bench/pov_bench.py [--runs 5] [--json F] [--png F]

Samples: POV-Ray's anti-aliasing (+AM1 +A0.0 +R3 +J: method 1 with threshold 0, so every
pixel is supersampled with a jittered 3x3 grid) casts 9 rays per pixel plus the first pass
of one ray per pixel corner, (W+1)(H+1), about 10.1 camera rays per pixel in all, as its
statistics print; rt gets -j 10 (stratified), the nearest count. Shadows are hard (-h 1;
POV-Ray point lights) and coloured through transparent objects (rt -k; POV-Ray filters
shadow rays through filter pigments by default); depth -r N is POV-Ray's
max_trace_level N + 1.

Times: POV-Ray's "Trace Time" (its parse and bounding time are apart and small) and rt's
render seconds (librt in this process, kernel launches only, warm kernel cache), with the
default octree and with --accel bbox (rt's faster structure here: the octree puts a scene of a
few large primitives in one leaf, or copies them into many); --runs alternating runs (POV-Ray,
rt, rt --accel bbox, POV-Ray, ...), medians. Image difference: mean FLIP of
the two 8-bit images (both linear, no gamma: POV-Ray writes with File_Gamma=1).
"""
import argparse
import json
import os
import pathlib
import re
import shutil
import statistics
import subprocess
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import scenes as B  # noqa: E402
from rtcl import Session, to_8bit  # noqa: E402
from rtcl.to_pov import convert  # noqa: E402
from rtcl.tradeoff import flip_of  # noqa: E402

JITTER = 10
POV_AA = ("+AM1", "+A0.0", "+R3", "+J")
TRACE = re.compile(r"Trace Time:.*?\(([\d.]+) seconds\)")
SAMPLES = re.compile(r"Pixels:\s+(\d+)\s+Samples:\s+(\d+)")


def povray_version():
    try:
        p = subprocess.run(["povray", "--version"], capture_output=True, text=True)
        return next((ln for ln in (p.stdout + p.stderr).splitlines() if ln.startswith("POV-Ray")), "POV-Ray")
    except OSError:
        return None


def run_pov(pov, png, W, H, threads, aa=POV_AA):
    """POV-Ray's trace seconds and camera samples a pixel for one render of `pov` into `png`
    (8-bit, linear), with the anti-aliasing options `aa`."""
    cmd = ["povray", f"+I{pov}", f"+O{png}", f"+W{W}", f"+H{H}", "-D", "-V", "+FN8", f"+WT{threads}",
           "File_Gamma=1.0", "Display_Gamma=1.0", *aa]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=pov.parent, timeout=900)
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: {p.stderr[-2000:]}")
    out = p.stdout + p.stderr
    m = TRACE.search(out)
    s = SAMPLES.search(out)
    return float(m.group(1)), (int(s.group(1)) + int(s.group(2))) / (W * H) if s else float("nan")


def bench(runs=5, threads=None, log=print, keep=None):
    from PIL import Image

    threads = threads or os.cpu_count() or 1
    rows = []
    pairs = []
    with tempfile.TemporaryDirectory(prefix="rt-pov-") as tmp:
        tmp = pathlib.Path(tmp)
        for name, scene, opts in B.available():
            opts = list(opts) + ["-j", str(JITTER), "-h", "1", "-k"]
            W, H = int(opts[opts.index("-z") + 1]), int(opts[opts.index("-z") + 2])
            depth = int(opts[opts.index("-r") + 1])
            text, notes = convert(scene, *opts)
            pov = tmp / f"{name}.pov"
            pov.write_text(text)
            png = tmp / f"{name}.png"
            s = Session(str(scene), *opts)
            sb = Session(str(scene), *opts, "--accel", "bbox")
            try:
                img, st = s.render_native()  # warm-up: builds (or loads) the kernel
                sb.render_native()
                pt, rt_t, rtb_t = [], [], []
                spp = None
                for _ in range(runs):
                    t, spp = run_pov(pov, png, W, H, threads)
                    pt.append(t)
                    img, st = s.render_native()
                    rt_t.append(st.render_seconds)
                    _, stb = sb.render_native()
                    rtb_t.append(stb.render_seconds)
                rays = st.rays
                camera = st.camera_rays
            finally:
                s.close()
                sb.close()
            pov_img = np.asarray(Image.open(png).convert("RGB"), np.float32) / 255
            rt8 = to_8bit(img).astype(np.float32) / 255
            flip = flip_of(pov_img, rt8)  # flip_of quantises again: both are exact 8-bit already
            row = {"scene": name, "path": str(scene), "options": " ".join(opts), "width": W, "height": H,
                   "depth": depth, "pov_trace_s": statistics.median(pt), "rt_render_s": statistics.median(rt_t),
                   "pov_runs": pt, "rt_runs": rt_t, "pov_samples_per_pixel": spp, "rt_samples_per_pixel": JITTER,
                   "rt_rays": rays, "rt_camera_rays": camera, "flip": flip,
                   "mean_abs_8bit": float(np.mean(np.abs(pov_img - rt8))), "notes": notes}
            row["rt_bbox_render_s"] = statistics.median(rtb_t)
            row["rt_bbox_runs"] = rtb_t
            row["ratio"] = row["pov_trace_s"] / row["rt_render_s"]
            row["ratio_bbox"] = row["pov_trace_s"] / row["rt_bbox_render_s"]
            row["ratio_best"] = max(row["ratio"], row["ratio_bbox"])
            rows.append(row)
            pairs.append((name, (rt8 * 255).astype(np.uint8), (pov_img * 255).astype(np.uint8)))
            if keep:
                pathlib.Path(keep).mkdir(parents=True, exist_ok=True)
                shutil.copy(pov, pathlib.Path(keep) / pov.name)
            log(f"pov: {name}: POV-Ray {row['pov_trace_s']:.3f} s, rt {row['rt_render_s']:.3f} s "
                f"(--accel bbox {row['rt_bbox_render_s']:.3f} s), ratio {row['ratio']:.2f} / "
                f"{row['ratio_bbox']:.2f}, FLIP {flip:.3f}")
    return rows, pairs, threads


def montage(pairs, path, width=240):
    """rt | POV-Ray, one scene a row, scaled to `width` each."""
    from PIL import Image, ImageDraw

    tiles = []
    for name, a, b in pairs:
        ia, ib = Image.fromarray(a), Image.fromarray(b)
        h = round(ia.height * width / ia.width)
        tiles.append((name, ia.resize((width, h)), ib.resize((width, h))))
    H = sum(t[1].height + 14 for t in tiles)
    out = Image.new("RGB", (2 * width + 6, H + 14), (255, 255, 255))
    d = ImageDraw.Draw(out)
    d.text((4, 1), "rt", fill=(0, 0, 0))
    d.text((width + 10, 1), "POV-Ray 3.7", fill=(0, 0, 0))
    y = 14
    for name, ia, ib in tiles:
        d.text((4, y), name, fill=(0, 0, 0))
        out.paste(ia, (0, y + 12))
        out.paste(ib, (width + 6, y + 12))
        y += ia.height + 14
    out.save(path)


def markdown(rows, threads):
    L = [f"| scene | size, -r | spp rt / POV-Ray | POV-Ray trace (s, {threads} threads) | rt render (s), "
         "octree / --accel bbox | POV-Ray / rt, octree / bbox | FLIP | notes |",
         "|---|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        notes = "; ".join(n for n in r["notes"] if not n.startswith("rt: ")) or "-"
        bb = (f" / {r['rt_bbox_render_s']:.3f}", f" / **{r['ratio_bbox']:.2f}**") if "ratio_bbox" in r else ("", "")
        L.append(f"| {r['scene']} | {r['width']}x{r['height']}, {r['depth']} | {r['rt_samples_per_pixel']} / "
                 f"{r['pov_samples_per_pixel']:.2f} | {r['pov_trace_s']:.3f} | {r['rt_render_s']:.3f}{bb[0]} | "
                 f"{r['ratio']:.2f}{bb[1]} | {r['flip']:.3f} | {notes} |")
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--json")
    ap.add_argument("--png", help="write the rt | POV-Ray montage here")
    ap.add_argument("--keep", help="copy the converted .pov files here")
    a = ap.parse_args()
    if not povray_version():
        print("pov_bench: povray not installed (bench/setup.sh)", file=sys.stderr)
        return 1
    rows, pairs, threads = bench(a.runs, a.threads, log=lambda m: print(m, file=sys.stderr), keep=a.keep)
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps({"threads": threads, "version": povray_version(), "rows": rows},
                                                   indent=1) + "\n")
    if a.png:
        montage(pairs, a.png)
    print(markdown(rows, threads))
    return 0


if __name__ == "__main__":
    sys.exit(main())
