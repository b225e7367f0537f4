#!/usr/bin/env python3
"""Whole-process time of rt and POV-Ray 3.7 on the realistic-scene suite
(bench/suite_scenes.py) and on the 1M-triangle soup (bench/gen_scenes.py).

    PYTHONPATH=python .venv/bin/python bench/suite_bench.py [--runs 3] [--json F] [--only NAME ...]

Each scene is converted by rtcl.to_pov and rendered by both at the suite's size and
recursion depth with one centred camera ray per pixel (rt's default; POV-Ray without
anti-aliasing, -A) and hard shadows (rt's default -h; POV-Ray point lights), POV-Ray on
all threads (+WT), rt with its defaults (--accel auto, --kernel auto, --precision auto). Times are the wall
clock of the whole process (parse, build, render, write a PNG), warm caches: each
command runs once before the timed runs (rt's kernel binary is then in the cache,
RT_CACHE_DIR). --runs alternating runs (POV-Ray, rt, POV-Ray, rt, ...), medians; the CPU
seconds of each (user + system, every thread) beside the wall clock.
"""
import argparse
import json
import os
import pathlib
import resource
import statistics
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import gen_scenes  # noqa: E402
import suite_scenes  # noqa: E402


def rt_binary():
    return pathlib.Path(os.environ.get("RT_BIN", ROOT / "build" / "rt"))


CPU = []  # CPU seconds (user + system, all threads) of each timed() command, in order


def timed(cmd, cwd=None):
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, timeout=1800)
    dt = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.append(r1.ru_utime - r0.ru_utime + r1.ru_stime - r0.ru_stime)
    if p.returncode:
        raise RuntimeError(f"{' '.join(map(str, cmd))}: exit {p.returncode}: {p.stderr[-1500:]}")
    return dt


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--json", default=str(HERE / "results" / "suite.json"))
    ap.add_argument("--only", nargs="*")
    ap.add_argument("--soup", type=int, default=1000000, help="triangles of the soup scene (0: none)")
    a = ap.parse_args(argv)
    from rtcl.to_pov import convert

    threads = os.cpu_count() or 1
    pathlib.Path(os.path.expanduser("~/.povray/3.7")).mkdir(parents=True, exist_ok=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rt-suite-") as tmp:
        tmp = pathlib.Path(tmp)
        scenes = suite_scenes.write_all(tmp)
        cases = [(n, p, suite_scenes.SUITE[n]) for n, p in scenes.items()]
        if a.soup:
            soup = tmp / f"soup{a.soup}.ray"
            with open(soup, "w") as f:
                for line in gen_scenes.soup(a.soup, gen_scenes.random.Random(1)):
                    f.write(line)
            cases.append((f"soup{a.soup}", soup, ("-z", "640", "480", "-r", "0")))
        for name, scene, opts in cases:
            if a.only and name not in a.only:
                continue
            W, H = opts[1], opts[2]
            depth = int(opts[opts.index("-r") + 1])
            text, notes = convert(scene, *opts)
            pov = tmp / f"{name}.pov"
            pov.write_text(text)
            pov_cmd = ["povray", f"+I{pov}", f"+O{tmp / (name + '.pov.png')}", f"+W{W}", f"+H{H}", "-D", "-V",
                       "+FN8", f"+WT{threads}", "-A", "File_Gamma=1.0", "Display_Gamma=1.0"]
            rt_cmd = [str(rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(tmp / (name + ".png")), *opts]
            timed(pov_cmd, cwd=tmp)  # warm-up: file cache, rt's kernel binary
            timed(rt_cmd)
            pt, rtt, pc, rc = [], [], [], []
            for _ in range(a.runs):
                pt.append(timed(pov_cmd, cwd=tmp))
                pc.append(CPU[-1])
                rtt.append(timed(rt_cmd))
                rc.append(CPU[-1])
            row = {"scene": name, "options": " ".join(opts), "depth": depth, "pov_s": statistics.median(pt),
                   "rt_s": statistics.median(rtt), "pov_runs": pt, "rt_runs": rtt, "notes": notes,
                   "pov_cpu_s": statistics.median(pc), "rt_cpu_s": statistics.median(rc), "pov_cpu_runs": pc,
                   "rt_cpu_runs": rc, "bytes": scene.stat().st_size}
            row["ratio"] = row["pov_s"] / row["rt_s"]
            rows.append(row)
            print(f"suite: {name}: POV-Ray {row['pov_s']:.2f} s, rt {row['rt_s']:.2f} s, "
                  f"POV-Ray/rt {row['ratio']:.2f} (whole process, warm, medians of {a.runs}); CPU seconds "
                  f"POV-Ray {row['pov_cpu_s']:.2f}, rt {row['rt_cpu_s']:.2f}", flush=True)
    out = {"what": "whole-process wall time, warm caches, alternating runs, medians", "threads_pov": threads,
           "runs": a.runs, "rows": rows}
    pathlib.Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
