#!/usr/bin/env python3
"""Warm renders of the default program against the specialised one (issue 15's warm goal):
for each benchmark scene (bench/scenes.py, their -r, -j 10 -h 1 -k, 480x360), the render
time of `--kernel auto` on the caches as `rt --warm-cache` leaves them (a fresh copy for
every run, so no scene finds a specialised program of its own: auto renders with the
smallest bucket that holds the scene, else the generic program) against `--kernel
specialised` on a cache that holds the scene's specialised program (filled by one untimed
run). Optionally (--generic) `--kernel generic` too.

    .venv/bin/python bench/warm_bench.py [--rounds 5] [--installed DIR] [--json PATH] [scene ...]

Runs alternate the programs, scene by scene, so load from other processes hits each alike;
the figures are the median and the best (least disturbed) of the rounds: render seconds
(the kernel launches, `--stats`' "render S s") and the process's CPU seconds during them
("cpu S s"). Every round checks that the images are identical, bit for bit.
--installed DIR: a cache folder made by `RT_CACHE_DIR=DIR rt --warm-cache` to start from
(else one is made, minutes).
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

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import scenes as B  # noqa: E402

RENDER = re.compile(r"stats: render (\S+) s \(cpu (\S+) s\)")
PROGRAM = re.compile(r"stats: kernel build \S+ s \((\w+)\), program (.*?) \(")


def run(scene, opts, mode, cache, dest):
    env = dict(os.environ, RT_CACHE_DIR=str(cache))
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    cmd = [str(B.rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(dest), "--stats", *opts, "--kernel", mode]
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1200)
    if p.returncode:
        raise RuntimeError(f"{' '.join(cmd)}: {p.stderr[-2000:]}")
    r, g = RENDER.search(p.stderr), PROGRAM.search(p.stderr)
    return {"render": float(r.group(1)), "cpu": float(r.group(2)), "cache": g.group(1), "program": g.group(2)}


def bench(rounds, installed, only, with_generic, log=print):
    rows = []
    modes = ["auto", "specialised"] + (["generic"] if with_generic else [])
    with tempfile.TemporaryDirectory(prefix="rt-warm-") as tmp:
        tmp = pathlib.Path(tmp)
        if installed is None:
            installed = tmp / "installed"
            env = dict(os.environ, RT_CACHE_DIR=str(installed))
            env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
            subprocess.run([str(B.rt_binary()), "--warm-cache"], env=env, check=True, timeout=3600)
        spec_cache = tmp / "spec"
        shutil.copytree(installed, spec_cache)
        for name, scene, opts in B.available():
            if only and name not in only:
                continue
            opts = list(opts) + ["-j", "10", "-h", "1", "-k"]
            run(scene, opts, "specialised", spec_cache, tmp / "w.pfm")  # builds it: not timed
            res = {m: [] for m in modes}
            for _ in range(rounds):
                images = {}
                for m in modes:
                    cache = spec_cache
                    if m == "auto":
                        cache = tmp / "fresh"
                        shutil.rmtree(cache, ignore_errors=True)
                        shutil.copytree(installed, cache)
                    dest = tmp / f"{m}.pfm"
                    r = run(scene, opts, m, cache, dest)
                    assert r["cache"] == "cached", (name, m, r)
                    res[m].append(r)
                    images[m] = dest.read_bytes()
                assert len(set(images.values())) == 1, f"{name}: the images differ"
            row = {"scene": name, "options": " ".join(opts), "auto_program": res["auto"][0]["program"]}
            for m in modes:
                for k in ("render", "cpu"):
                    v = [r[k] for r in res[m]]
                    row[f"{m}_{k}"] = statistics.median(v)
                    row[f"{m}_{k}_best"] = min(v)
                    row[f"{m}_{k}_runs"] = v
            for k in ("render", "cpu"):
                row[f"ratio_{k}"] = row[f"auto_{k}"] / row["specialised_" + k]
                row[f"ratio_{k}_best"] = row[f"auto_{k}_best"] / row[f"specialised_{k}_best"]
            rows.append(row)
            log(f"warm: {name}: auto ({row['auto_program']}) {row['auto_render']:.3f} s / specialised "
                f"{row['specialised_render']:.3f} s render, cpu {row['ratio_cpu']:.3f}x, best "
                f"{row['ratio_render_best']:.3f}x")
    return rows


def markdown(rows):
    gen = "generic_render" in rows[0]
    L = ["| scene | auto's program | render auto / specialised, median (s) | ratio | best | "
         "CPU auto / specialised, median (s) | ratio | best |" + (" generic / specialised, render median |" if gen else ""),
         "|---|---|---:|---:|---:|---:|---:|---:|" + ("---:|" if gen else "")]
    for r in rows:
        L.append(f"| {r['scene']} | {r['auto_program']} | {r['auto_render']:.3f} / {r['specialised_render']:.3f} | "
                 f"**{r['ratio_render']:.3f}x** | {r['ratio_render_best']:.3f}x | {r['auto_cpu']:.3f} / "
                 f"{r['specialised_cpu']:.3f} | **{r['ratio_cpu']:.3f}x** | {r['ratio_cpu_best']:.3f}x |" +
                 (f" {r['generic_render'] / r['specialised_render']:.3f}x |" if gen else ""))
    return "\n".join(L) + "\n"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--installed", type=pathlib.Path)
    ap.add_argument("--generic", action="store_true", help="--kernel generic as a third column")
    ap.add_argument("--json")
    ap.add_argument("scenes", nargs="*")
    a = ap.parse_args()
    rows = bench(a.rounds, a.installed, a.scenes, a.generic, log=lambda m: print(m, file=sys.stderr, flush=True))
    if a.json:
        pathlib.Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")
    print(markdown(rows))


if __name__ == "__main__":
    main()
