"""--accel auto against none, bbox and octree (and --precision auto against float):
whole-process time of the rt binary (parse, build, kernel from the warm cache, render,
write) on the benchmark scenes (bench/scenes.py) and the 30 external scenes, short
renders, the kinds run side by side in alternating rounds, medians. Writes
bench/results/auto.json and the table of bench/auto_report.md.

    .venv/bin/python bench/auto_bench.py [--rounds 3] [--size 160 120]
"""
import argparse
import json
import pathlib
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from scenes import EXTERNAL, ROOT, SCENES, rt_binary  # noqa: E402

KINDS = ("none", "bbox", "octree", "auto")


def scene_list():
    out = [(n, p, [o for o in opts if o not in ()]) for n, p, opts in SCENES if p.exists()]
    seen = {p.resolve() for _, p, _ in out}
    for p in sorted(EXTERNAL.rglob("*.ray")):
        if p.resolve() not in seen:
            out.append((p.stem, p, ["-r", "2"]))
    return out


def strip_size(opts):
    out, i = [], 0
    while i < len(opts):
        if opts[i] == "-z":
            i += 3
            continue
        out.append(opts[i])
        i += 1
    return out


def run(scene, opts, kind, dest, timeout):
    """(wall seconds, CPU seconds of the process and its threads, auto's (choice, reason))."""
    args = [str(rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(dest), "--stats", "--accel", kind, *opts]
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    dt = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise RuntimeError(f"{scene} --accel {kind}: {r.stderr[-400:]}")
    m = re.search(r"stats: accel auto chose (\w+): (.*)", r.stderr)
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    return dt, cpu, (m.group(1), m.group(2)) if m else None


def report(data):
    """The markdown table of bench/auto_report.md from the JSON."""
    rows = data["rows"]
    L = ["| scene | none s | bbox s | octree s | fastest | auto's choice | its time / fastest | auto run / fastest "
         "| CPU s none / bbox / octree | fastest in CPU | its CPU / fastest | auto run's CPU / fastest |",
         "|---|---:|---:|---:|---|---|---:|---:|---|---|---:|---:|"]
    for r in rows:
        m, c = r["median_s"], r.get("cpu_median_s")
        L.append(f"| {r['scene']} | {m['none']:.3f} | {m['bbox']:.3f} | {m['octree']:.3f} | {r['fastest']} | "
                 f"{r['auto_choice']} | {r['auto_over_fastest']:.3f} | {r['auto_run_over_fastest']:.3f} | "
                 + (f"{c['none']:.3f} / {c['bbox']:.3f} / {c['octree']:.3f} | {r['cpu_fastest']} | "
                    f"{r['cpu_auto_over_fastest']:.3f} | {r['cpu_auto_run_over_fastest']:.3f} |" if c else "- | - | - | - |"))
    within = sum(r["auto_over_fastest"] <= 1.05 for r in rows)
    L += ["", f"auto's choice within 5% of the fastest kind on {within} of {len(rows)} scenes in wall time; worst "
          f"{max(r['auto_over_fastest'] for r in rows):.3f}x."]
    crow = [r for r in rows if "cpu_auto_over_fastest" in r]
    if crow:
        cw = sum(r["cpu_auto_over_fastest"] <= 1.05 for r in crow)
        L += [f"In CPU time: within 5% on {cw} of {len(crow)}; worst {max(r['cpu_auto_over_fastest'] for r in crow):.3f}x."]
    return "\n".join(L)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    ap.add_argument("--timeout", type=float, default=120)
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "auto.json"))
    ap.add_argument("--report", action="store_true", help="print the table of --out and exit")
    a = ap.parse_args(argv)
    if a.report:
        print(report(json.loads(pathlib.Path(a.out).read_text())))
        return
    size = ["-z", str(a.size[0]), str(a.size[1])]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        dest = pathlib.Path(tmp) / "out.png"
        for name, path, opts in scene_list():
            o = size + strip_size(opts)
            times = {k: [] for k in KINDS}
            cpus = {k: [] for k in KINDS}
            choice = None
            try:
                for k in KINDS:  # warm-up: kernel cache, file cache
                    run(path, o, k, dest, a.timeout)
                for _ in range(a.rounds):
                    for k in KINDS:
                        dt, cpu, ch = run(path, o, k, dest, a.timeout)
                        times[k].append(dt)
                        cpus[k].append(cpu)
                        choice = ch or choice
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                print(f"{name}: skipped: {e}", file=sys.stderr)
                continue
            med = {k: statistics.median(v) for k, v in times.items()}
            cmed = {k: statistics.median(v) for k, v in cpus.items()}
            best = min(med[k] for k in ("none", "bbox", "octree"))
            cbest = min(cmed[k] for k in ("none", "bbox", "octree"))
            row = {"scene": name, "path": str(path.relative_to(ROOT.parent)), "options": o, "median_s": med,
                   "fastest": min(("none", "bbox", "octree"), key=lambda k: med[k]), "auto_choice": choice[0],
                   "auto_reason": choice[1], "auto_over_fastest": med[choice[0]] / best,
                   "auto_run_over_fastest": med["auto"] / best, "cpu_median_s": cmed,
                   "cpu_fastest": min(("none", "bbox", "octree"), key=lambda k: cmed[k]),
                   "cpu_auto_over_fastest": cmed[choice[0]] / cbest, "cpu_auto_run_over_fastest": cmed["auto"] / cbest,
                   "runs_s": times, "cpu_runs_s": cpus}
            rows.append(row)
            pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(a.out).write_text(json.dumps({"size": a.size, "rounds": a.rounds, "rows": rows}, indent=1))
            print(f"{name:32s} none {med['none']:.3f} bbox {med['bbox']:.3f} octree {med['octree']:.3f} "
                  f"auto {med['auto']:.3f} -> {choice[0]} ({row['auto_over_fastest']:.3f}x; CPU "
                  f"{row['cpu_auto_over_fastest']:.3f}x)", flush=True)
    pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(a.out).write_text(json.dumps({"size": a.size, "rounds": a.rounds, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
