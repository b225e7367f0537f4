#!/usr/bin/env python3
"""Adaptive sampling beside POV-Ray's adaptive anti-aliasing: two fronts of error against
time on the matched benchmark scenes (bench/scenes.py, converted by rtcl.to_pov).

    PYTHONPATH=python .venv/bin/python bench/pov_adaptive.py [--size 160 120] [--repeats 3]

Each renderer is measured against its own converged image (their models differ in details
rtcl.to_pov lists, so neither is the other's reference): rt -j 256 (another seed), POV-Ray
+AM1 +A0.0 +R9 +J (a jittered 9 x 9 grid in every pixel). Error: RMSE of the 8-bit images
(both written linear; 8-bit quantisation adds the same 1/255/sqrt(12) = 0.0011 to both).
Time: POV-Ray's "Trace Time" on all threads (+WT), rt's render seconds (librt in this process,
kernel launches, warm kernel cache); medians of --repeats, every configuration of a scene
once in each repeat, alternating. rt's points: --target-error 0.16 .. 0.0025 (cap -j 256)
and uniform -j 1, 4, 16; POV-Ray's: +AM2 +R3 +J with thresholds +A0.3 .. +A0.01 (its
adaptive method 2), and uniform supersampling +AM1 +A0.0 +R1..3 +J. Hard shadows (-h 1, POV-Ray
point lights), coloured shadows (-k), depth -r as in bench/scenes.py. Writes
bench/results/pov_adaptive.json and bench/pov_adaptive.png, prints the table.

"rt's front below POV-Ray's at every time": for each POV-Ray point, some rt point is at
most as slow and at most as far from its reference.
"""
import argparse
import json
import os
import pathlib
import statistics
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import scenes as B  # noqa: E402
from pov_bench import povray_version, run_pov  # noqa: E402
from rtcl import Session, to_8bit  # noqa: E402
from rtcl.to_pov import convert  # noqa: E402

RT_TARGETS = (0.16, 0.08, 0.04, 0.02, 0.01, 0.005, 0.0025)
RT_UNIFORM = (1, 4, 16)
POV_THRESHOLDS = (0.3, 0.1, 0.03, 0.01)
POV_REF = ("+AM1", "+A0.0", "+R9", "+J")


def rmse8(a, b):
    return float(np.sqrt(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)) / 255)


def read_png(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def dominated(rt_points, pov_points):
    """For each POV-Ray point (time, rmse), whether an rt point is at most as slow and as far."""
    return [any(t <= pt and e <= pe for t, e in rt_points) for pt, pe in pov_points]


def scene_row(name, scene, opts, size, repeats, threads, tmp):
    opts = [o for o in opts] + ["-h", "1", "-k"]
    i = opts.index("-z")
    opts[i + 1:i + 3] = [str(size[0]), str(size[1])]
    W, H = size
    text, _ = convert(scene, *opts)
    pov = tmp / f"{name}.pov"
    pov.write_text(text)
    with Session(str(scene), *opts, "-j", "256", "--seed", "99") as s:
        ref_rt = to_8bit(s.render_native()[0])
    run_pov(pov, tmp / "ref.png", W, H, threads, POV_REF)
    ref_pov = read_png(tmp / "ref.png")
    rt_cfg = {f"E {e}": ["-j", "256", "--target-error", str(e)] for e in RT_TARGETS}
    rt_cfg.update({f"-j {j}": ["-j", str(j)] for j in RT_UNIFORM})
    pov_cfg = {f"+AM2 +A{t}": ("+AM2", f"+A{t}", "+R3", "+J") for t in POV_THRESHOLDS}
    pov_cfg.update({f"+AM1 +A0.0 +R{r}": ("+AM1", "+A0.0", f"+R{r}", "+J") for r in (1, 2, 3)})
    sessions = {k: Session(str(scene), *opts, *o) for k, o in rt_cfg.items()}
    times = {k: [] for k in list(rt_cfg) + list(pov_cfg)}
    err, spp = {}, {}
    try:
        for k, s in sessions.items():
            s.render_native()  # warm: program and first launch
        for _ in range(repeats):
            for k, s in sessions.items():
                img, st = s.render_native()
                times[k].append(st.render_seconds)
                err[k] = rmse8(to_8bit(img), ref_rt)
                spp[k] = st.camera_rays / (W * H)
            for k, aa in pov_cfg.items():
                t, n = run_pov(pov, tmp / "p.png", W, H, threads, aa)
                times[k].append(t)
                err[k] = rmse8(read_png(tmp / "p.png"), ref_pov)
                spp[k] = n
    finally:
        for s in sessions.values():
            s.close()
    pts = {k: {"time": statistics.median(times[k]), "runs": times[k], "rmse": err[k], "spp": spp[k],
               "renderer": "rt" if k in rt_cfg else "povray"} for k in times}
    rt_pts = [(p["time"], p["rmse"]) for p in pts.values() if p["renderer"] == "rt"]
    pov_keys = [k for k in pts if pts[k]["renderer"] == "povray"]
    dom = dominated(rt_pts, [(pts[k]["time"], pts[k]["rmse"]) for k in pov_keys])
    for k, d in zip(pov_keys, dom):
        pts[k]["rt_below"] = d
    return {"scene": name, "options": " ".join(opts), "points": pts, "rt_front_below": all(dom)}


def chart(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(rows)
    cols = min(3, n)
    fig, axes = plt.subplots((n + cols - 1) // cols, cols, figsize=(4.2 * cols, 3.4 * ((n + cols - 1) // cols)),
                             squeeze=False)
    for ax, row in zip(axes.flat, rows):
        for who, mark, colour in (("rt", "o", "C0"), ("povray", "s", "C1")):
            p = sorted((v["time"], v["rmse"]) for v in row["points"].values() if v["renderer"] == who)
            front, best = [], float("inf")  # the Pareto front: each point faster than any of lower error
            for t, e in p:
                if e < best:
                    front.append((t, e))
                    best = e
            ax.plot([a for a, _ in p], [b for _, b in p], mark, color=colour, alpha=0.5, markersize=4)
            ax.plot([a for a, _ in front], [b for _, b in front], mark + "-", color=colour,
                    label="rt" if who == "rt" else "POV-Ray 3.7")
        ax.set_xscale("log"), ax.set_yscale("log")
        ax.set_title(row["scene"], fontsize=9)
        ax.set_xlabel("render seconds"), ax.set_ylabel("RMSE vs own reference")
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def markdown(rows):
    L = ["| scene | renderer | setting | spp | time s | RMSE | rt at most as slow and as far |",
         "|---|---|---|---:|---:|---:|---|"]
    for row in rows:
        for k, p in sorted(row["points"].items(), key=lambda kv: (kv[1]["renderer"], kv[1]["time"])):
            L.append(f"| {row['scene']} | {'rt' if p['renderer'] == 'rt' else 'POV-Ray'} | `{k}` | {p['spp']:.1f} | "
                     f"{p['time']:.3f} | {p['rmse']:.5f} | "
                     + ("" if p["renderer"] == "rt" else ("yes" if p["rt_below"] else "**no**")) + " |")
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--scenes", nargs="*")
    ap.add_argument("--json", default=str(HERE / "results" / "pov_adaptive.json"))
    ap.add_argument("--png", default=str(HERE / "pov_adaptive.png"))
    ap.add_argument("--report", action="store_true", help="the chart and table from --json, no renders")
    a = ap.parse_args(argv)
    if a.report:
        rows = json.loads(pathlib.Path(a.json).read_text())["rows"]
        chart(rows, a.png)
        print(markdown(rows))
        return 0
    if not povray_version():
        print("pov_adaptive: povray not installed (bench/setup.sh)", file=sys.stderr)
        return 1
    threads = os.cpu_count() or 1
    rows = []
    with tempfile.TemporaryDirectory(prefix="rt-pov-adaptive-") as tmp:
        for name, scene, opts in B.available():
            if a.scenes and name not in a.scenes:
                continue
            row = scene_row(name, scene, opts, a.size, a.repeats, threads, pathlib.Path(tmp))
            rows.append(row)
            print(f"{name}: rt's front below POV-Ray's at every POV-Ray point: {row['rt_front_below']}", flush=True)
    pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(a.json).write_text(json.dumps({"size": a.size, "repeats": a.repeats, "threads": threads,
                                                "povray": povray_version(), "rows": rows}, indent=1))
    chart(rows, a.png)
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
