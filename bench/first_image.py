#!/usr/bin/env python3
"""Time to the first image, whole process (issue 15): `rt -I -s SCENE -d OUT ...` from start to
exit, against POV-Ray 3.7's whole process (parse + trace) on the same scene at matched settings.

    PYTHONPATH=python .venv/bin/python bench/first_image.py [--runs 2] [--seed 15] [--size 160 120]
        [--installed DIR] [--json F] [--png F]

rt, three ways, each the default `--kernel auto`:
  cold          empty caches (rt's binary cache and PoCL's): the generic program is compiled;
                once, on one scene (it is the same program for every scene).
  fresh-install the caches as `rt --warm-cache` (./setup.sh, cmake --install) leaves them
                (made into empty folders at the start, or --installed DIR: DIR/rt and
                DIR/pocl made so), copied afresh for each run, so no earlier scene's programs help.
  warm          the same command again, in the caches the fresh-install run left.
POV-Ray: the scene converted by rtcl.to_pov, `povray` with all threads, wall time of the process.
Runs alternate POV-Ray, rt fresh-install, rt warm, so load from other processes hits all; medians.

Scenes: the 6 matched benchmark scenes and the showcase (bench/scenes.py) at the settings of
bench/pov_bench.py (-j 10 -h 1 -k, their -r) at --size (default 160x120: first images of a
shared 2-core machine), and 10 external scenes drawn at random (seeded) with option sets drawn
at random: size (--size, or 3/4 or 1/2 of it), -r, -j 1 or 10 (POV-Ray: no anti-aliasing, or its 3x3 jittered
grid), -k or not; hard shadows (-h 1) as POV-Ray's point lights.

What specialising buys: for the 7 benchmark scenes, the specialised program's build from source
(empty caches) and the warm render time (kernel launches; CPU seconds of the process too, less
disturbed by other load) of the generic and the specialised program, alternating; the chart
plots build seconds against render seconds saved per render, with the renders it takes to repay
the build.
"""
import argparse
import json
import os
import pathlib
import random
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "python"))

import scenes as B  # noqa: E402
from rtcl.to_pov import convert  # noqa: E402

PROGRAM = re.compile(r"stats: kernel build (\S+) s \((\w+)\), program (.*), defines:")
RENDER = re.compile(r"stats: render (\S+) s \(cpu (\S+) s\)")
MATCHED = ("-j", "10", "-h", "1", "-k")
POV_AA = ("+AM1", "+A0.0", "+R3", "+J")


def rt(scene, opts, env, dest):
    """Whole-process seconds and the --stats of one rt run."""
    cmd = [str(B.rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(dest), "--stats", *opts]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900, stdin=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: {p.stderr[-2000:]}")
    m, r = PROGRAM.search(p.stderr), RENDER.search(p.stderr)
    return {"wall": wall, "build": float(m.group(1)), "cache": m.group(2), "program": m.group(3),
            "render": float(r.group(1)), "cpu": float(r.group(2))}


def pov(path, png, W, H, aa):
    cmd = ["povray", f"+I{path}", f"+O{png}", f"+W{W}", f"+H{H}", "-D", "-V", "+FN8", f"+WT{os.cpu_count()}",
           "File_Gamma=1.0", "Display_Gamma=1.0", *(POV_AA if aa else ("-A",))]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=path.parent, timeout=900)
    wall = time.perf_counter() - t
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: {p.stderr[-2000:]}")
    return wall


def env_with(base, cache):
    return dict(base, RT_CACHE_DIR=str(cache / "rt"), POCL_CACHE_DIR=str(cache / "pocl"))


def external_draws(size, seed, exclude):
    rng = random.Random(seed)
    pool = sorted(p for p in B.EXTERNAL.rglob("*.ray") if p not in exclude)
    rng.shuffle(pool)
    for path in pool:
        f = rng.choice([0.5, 0.75, 1])
        W, H = int(size[0] * f), int(size[1] * f)
        opts = ["-z", str(W), str(H), "-r", str(rng.choice([1, 2, 3, 5])), "-j", str(rng.choice([1, 10])), "-h", "1"]
        if rng.random() < 0.5:
            opts.append("-k")
        yield path.stem, path, opts


def sized(opts, size):
    o = list(opts)
    i = o.index("-z")
    o[i + 1:i + 3] = [str(size[0]), str(size[1])]
    return o


def first_images(runs, seed, size, template, base, tmp, log):
    """The table: per scene, rt fresh-install and warm against POV-Ray, whole process."""
    bench = [(n, p, sized(o, size) + list(MATCHED)) for n, p, o in B.available()]
    todo = bench + list(external_draws(size, seed, {p for _, p, _ in bench}))
    rows, externals = [], 0
    for name, scene, opts in todo:
        is_ext = (name, scene) not in [(n, p) for n, p, _ in bench]
        if is_ext and externals >= 10:
            break
        W, H = int(opts[opts.index("-z") + 1]), int(opts[opts.index("-z") + 2])
        try:
            text, notes = convert(scene, *opts)
        except Exception as e:  # a scene rtcl cannot load or convert: the next draw
            log(f"first: {name}: skipped ({e})")
            continue
        path = tmp / f"{name}.pov"
        path.write_text(text)
        aa = opts[opts.index("-j") + 1] != "1"
        dest = tmp / "out.png"
        fresh, warm, pt, progs = [], [], [], set()
        for _ in range(runs):
            pt.append(pov(path, tmp / "pov.png", W, H, aa))
            cache = tmp / "run"
            shutil.rmtree(cache, ignore_errors=True)
            shutil.copytree(template, cache)
            r = rt(scene, opts, env_with(base, cache), dest)
            fresh.append(r["wall"])
            progs.add(r["program"].split(" (")[0])
            warm.append(rt(scene, opts, env_with(base, cache), dest)["wall"])
        row = {"scene": name, "path": str(scene), "options": " ".join(opts), "external": is_ext,
               "rt_fresh_s": statistics.median(fresh), "rt_warm_s": statistics.median(warm),
               "pov_s": statistics.median(pt), "rt_fresh_runs": fresh, "rt_warm_runs": warm, "pov_runs": pt,
               "program": sorted(progs), "pov_notes": [n for n in notes if not n.startswith("rt: ")]}
        row["ratio"] = row["pov_s"] / row["rt_fresh_s"]
        rows.append(row)
        externals += is_ext
        log(f"first: {name}: rt fresh {row['rt_fresh_s']:.2f} s, warm {row['rt_warm_s']:.2f} s, "
            f"POV-Ray {row['pov_s']:.2f} s, POV-Ray / rt {row['ratio']:.2f} ({', '.join(progs)})")
    return rows


def specialising(runs, size, base, tmp, log, installed=None):
    """Per benchmark scene: the specialised build from source and the warm render of both programs
    (the warm caches start from `installed`, the generic program's, if given)."""
    rows = []
    if installed:
        shutil.copytree(installed, tmp / "warm-both")
    for name, scene, opts in B.available():
        opts = sized(opts, size) + list(MATCHED)
        cold = tmp / f"spec-{name}"
        r = rt(scene, opts + ["--kernel", "specialised"], env_with(base, cold), tmp / "o.png")
        assert r["cache"] == "cold", r
        build = r["build"]
        warm_env = env_with(base, tmp / "warm-both")
        for k in ("generic", "specialised"):
            rt(scene, opts + ["--kernel", k], warm_env, tmp / "o.png")
        res = {k: [] for k in ("generic", "specialised")}
        for _ in range(runs):
            for k in res:
                res[k].append(rt(scene, opts + ["--kernel", k], warm_env, tmp / "o.png"))
        row = {"scene": name, "options": " ".join(opts), "build_s": build}
        for k, v in res.items():
            row[f"{k}_render_s"] = statistics.median(x["render"] for x in v)
            row[f"{k}_cpu_s"] = statistics.median(x["cpu"] for x in v)
        row["gain_cpu"] = row["generic_cpu_s"] / row["specialised_cpu_s"]
        row["gain_render"] = row["generic_render_s"] / row["specialised_render_s"]
        row["saved_s"] = row["generic_render_s"] - row["specialised_render_s"]
        rows.append(row)
        log(f"spec: {name}: build {build:.2f} s, render generic {row['generic_render_s']:.3f} s / specialised "
            f"{row['specialised_render_s']:.3f} s, cpu gain {row['gain_cpu']:.3f}x")
    return rows


def chart(spec, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for r in spec:
        saved = r["generic_render_s"] * (1 - 1 / r["gain_cpu"])  # CPU-time gain, at this render's length
        ax.scatter(r["build_s"], max(saved, 1e-4), color="C0")
        ax.annotate(r["scene"], (r["build_s"], max(saved, 1e-4)), fontsize=7, xytext=(3, 3),
                    textcoords="offset points")
    lo, hi = 1e-4, max(r["build_s"] for r in spec) * 2
    ax.plot([lo, hi], [lo, hi], "k--", lw=0.8, label="saved = build: pays in one render")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("specialised build from source (s)")
    ax.set_ylabel("render time saved per render (s)")
    ax.set_title("Where specialising pays (above the line)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def markdown(rows, cold, spec):
    L = [] if not rows else [
        "| scene | options | rt first (fresh install) (s) | rt warm (s) | POV-Ray (s) | POV-Ray / rt first | program |",
        "|---|---|---:|---:|---:|---:|---|"]
    for r in rows:
        L.append(f"| {r['scene']}{' (ext.)' if r['external'] else ''} | `{r['options']}` | {r['rt_fresh_s']:.2f} | "
                 f"{r['rt_warm_s']:.2f} | {r['pov_s']:.2f} | **{r['ratio']:.2f}** | {', '.join(r['program'])} |")
    if cold:
        L.append("")
        L.append(f"Cold (empty caches: the generic program compiled), {cold['scene']}: {cold['wall']:.1f} s whole "
                 f"process (build {cold['build']:.1f} s).")
    if spec:
        L += ["", "| scene | specialised build, cold (s) | warm render generic / specialised (s) | CPU gain | "
              "renders to repay the build |", "|---|---:|---:|---:|---:|"]
        for r in spec:
            saved = r["generic_render_s"] * (1 - 1 / r["gain_cpu"])
            L.append(f"| {r['scene']} | {r['build_s']:.2f} | {r['generic_render_s']:.3f} / "
                     f"{r['specialised_render_s']:.3f} | {r['gain_cpu']:.3f}x | "
                     f"{r['build_s'] / saved:.0f} |" if saved > 0 else
                     f"| {r['scene']} | {r['build_s']:.2f} | {r['generic_render_s']:.3f} / "
                     f"{r['specialised_render_s']:.3f} | {r['gain_cpu']:.3f}x | never |")
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--installed", help="caches made by rt --warm-cache (DIR/rt, DIR/pocl) to start from")
    ap.add_argument("--seed", type=int, default=15)
    ap.add_argument("--no-spec", action="store_true", help="skip what specialising buys")
    ap.add_argument("--spec-only", action="store_true", help="only what specialising buys")
    ap.add_argument("--json")
    ap.add_argument("--png")
    a = ap.parse_args()
    if not shutil.which("povray"):
        print("first_image: povray not installed (bench/setup.sh)", file=sys.stderr)
        return 1
    log = lambda m: print(m, file=sys.stderr, flush=True)  # noqa: E731
    base = {k: v for k, v in os.environ.items() if not k.startswith(("RT_", "POCL_"))}
    with tempfile.TemporaryDirectory(prefix="rt-first-") as tmp:
        tmp = pathlib.Path(tmp)
        rows, cold = [], None
        spec = [] if a.no_spec else None
        template = tmp / "installed"
        if a.spec_only:
            spec = specialising(a.runs, a.size, base, tmp, log, a.installed)
        elif a.installed:
            shutil.copytree(a.installed, template)
        if not a.spec_only:
            t = time.perf_counter()
            p = subprocess.run([str(B.rt_binary()), "--warm-cache"], env=env_with(base, template),
                               capture_output=True, text=True, timeout=1800)
            if p.returncode:
                raise RuntimeError(p.stderr)
            log(f"first: rt --warm-cache {time.perf_counter() - t:.1f} s: {p.stderr.strip()}")
            name, scene, opts = B.available()[2]
            cold = dict(rt(scene, sized(opts, a.size) + list(MATCHED), env_with(base, tmp / "cold"), tmp / "c.png"),
                        scene=name)
            log(f"first: cold {name}: {cold['wall']:.1f} s")
            rows = first_images(a.runs, a.seed, a.size, template, base, tmp, log)
            if spec is None:
                spec = specialising(a.runs, a.size, base, tmp, log, template)
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps({"rows": rows, "cold": cold, "spec": spec}, indent=1) + "\n")
    if a.png and spec:
        chart(spec, a.png)
    print(markdown(rows, cold, spec))
    return 0


if __name__ == "__main__":
    sys.exit(main())
