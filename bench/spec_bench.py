#!/usr/bin/env python3
"""What specialisation buys (issue 8): for each benchmark scene (bench/scenes.py), the
kernel build time and the render time of the scene-specialised kernel against the generic
all-features kernel (`--kernel specialised|generic`), cold and warm cache.

    .venv/bin/python bench/spec_bench.py [--json bench/results/spec.json] [--cold 2] [--warm 3]

cold  RT_NO_CACHE=1 (rt's binary cache off) and an empty POCL_CACHE_DIR (PoCL's own cache
      of compiled kernels: a new empty folder for every run), so the build compiles the
      OpenCL C from source; --cold runs, the median.
warm  RT_CACHE_DIR set and filled by one untimed run first: the build loads the cached
      binary; --warm runs, the median and the best (the least disturbed by other load).
Renders are the scene's benchmark settings with -j 4 (long enough to time).
The rt binary (build/rt, or RT_BIN) runs each time with --stats: "kernel build S s
(cold|cached)" and "render S s" are read from its output; the render time is the kernel
launches only. Runs alternate specialised / generic, so load from other processes hits both.
"""
import argparse
import json
import os
import pathlib
import re
import statistics
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import scenes as B  # noqa: E402

RENDER = re.compile(r"stats: render (\S+) s")
BUILD = re.compile(r"stats: kernel build (\S+) s \((\w+)\), program .*, defines: (.*)")
RAYS = re.compile(r"stats: rays cast ([\d.]+)")


def run_rt(scene, opts, env, dest):
    cmd = [str(B.rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(dest), "--stats", *opts]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: {p.stderr[-2000:]}")
    b = BUILD.search(p.stderr)
    return {"render": float(RENDER.search(p.stderr).group(1)), "build": float(b.group(1)), "cache": b.group(2),
            "defines": b.group(3).strip(), "rays": float(RAYS.search(p.stderr).group(1))}


def bench(ncold=2, nwarm=3, log=print):
    base = dict(os.environ)
    base.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    rows = []
    with tempfile.TemporaryDirectory(prefix="rt-spec-") as tmp:
        tmp = pathlib.Path(tmp)
        dest = tmp / "out.pfm"
        for name, scene, opts in B.available():
            res = {k: {"cold": [], "warm": [], "cold_render": [], "warm_render": []} for k in ("specialised", "generic")}
            info = {}
            opts = list(opts) + ["-j", "4"]
            for i in range(ncold):
                for kern in ("specialised", "generic"):
                    pc = tmp / f"pocl-{name}-{kern}-{i}"
                    pc.mkdir()
                    env = dict(base, RT_NO_CACHE="1", POCL_CACHE_DIR=str(pc))
                    r = run_rt(scene, list(opts) + ["--kernel", kern], env, dest)
                    assert r["cache"] == "cold", r
                    res[kern]["cold"].append(r["build"])
                    res[kern]["cold_render"].append(r["render"])
                    info[kern] = r["defines"]
            warm_env = dict(base, RT_CACHE_DIR=str(tmp / "rt-cache"), POCL_CACHE_DIR=str(tmp / "pocl-warm"))
            for kern in ("specialised", "generic"):
                run_rt(scene, list(opts) + ["--kernel", kern], warm_env, dest)  # fills the cache
            for i in range(nwarm):
                for kern in ("specialised", "generic"):
                    r = run_rt(scene, list(opts) + ["--kernel", kern], warm_env, dest)
                    assert r["cache"] == "cached", r
                    res[kern]["warm"].append(r["build"])
                    res[kern]["warm_render"].append(r["render"])
            row = {"scene": name, "path": str(scene), "options": " ".join(opts), "defines": info}
            for kern in ("specialised", "generic"):
                for k, v in res[kern].items():
                    row[f"{kern}_{k}"] = statistics.median(v)
                    row[f"{kern}_{k}_best"] = min(v)
                    row[f"{kern}_{k}_runs"] = v
            row["render_ratio"] = row["generic_warm_render_best"] / row["specialised_warm_render_best"]
            row["render_ratio_median"] = row["generic_warm_render"] / row["specialised_warm_render"]
            row["cold_total_ratio"] = ((row["generic_cold"] + row["generic_cold_render"]) /
                                       (row["specialised_cold"] + row["specialised_cold_render"]))
            row["cold_build_ratio"] = row["generic_cold"] / row["specialised_cold"]
            rows.append(row)
            log(f"spec: {name}: build cold {row['specialised_cold']:.2f} / {row['generic_cold']:.2f} s, "
                f"render warm {row['specialised_warm_render']:.3f} / {row['generic_warm_render']:.3f} s "
                f"(specialised / generic)")
    return rows


def markdown(rows):
    L = ["| scene | options | build cold, spec / gen (s) | first render cold, spec / gen (s) "
         "| build warm, spec / gen (s) | render warm best, spec / gen (s) | render warm median, spec / gen (s) "
         "| generic / specialised, warm render (best; median) | generic / specialised, cold build + first render |",
         "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['scene']} | `{r['options']}` | {r['specialised_cold']:.2f} / {r['generic_cold']:.2f} | "
                 f"{r['specialised_cold_render']:.3f} / {r['generic_cold_render']:.3f} | "
                 f"{r['specialised_warm']:.3f} / {r['generic_warm']:.3f} | "
                 f"{r['specialised_warm_render_best']:.3f} / {r['generic_warm_render_best']:.3f} | "
                 f"{r['specialised_warm_render']:.3f} / {r['generic_warm_render']:.3f} | "
                 f"**{r['render_ratio']:.2f}x**; {r['render_ratio_median']:.2f}x | {r['cold_total_ratio']:.2f}x |")
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cold", type=int, default=2)
    ap.add_argument("--warm", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    rows = bench(a.cold, a.warm, log=lambda m: print(m, file=sys.stderr))
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")
    print(markdown(rows))


if __name__ == "__main__":
    main()
