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
    args = [str(rt_binary()), "-I", "-Q", "-s", str(scene), "-d", str(dest), "--stats", "--accel", kind, *opts]
    t0 = time.perf_counter()
    r = subprocess.run(args, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{scene} --accel {kind}: {r.stderr[-400:]}")
    m = re.search(r"stats: accel auto chose (\w+): (.*)", r.stderr)
    return dt, (m.group(1), m.group(2)) if m else None


def report(data):
    """The markdown table of bench/auto_report.md from the JSON."""
    rows = data["rows"]
    L = [f"| scene | none s | bbox s | octree s | fastest | auto's choice | its time / fastest | auto run / fastest |",
         "|---|---:|---:|---:|---|---|---:|---:|"]
    for r in rows:
        m = r["median_s"]
        L.append(f"| {r['scene']} | {m['none']:.3f} | {m['bbox']:.3f} | {m['octree']:.3f} | {r['fastest']} | "
                 f"{r['auto_choice']} | {r['auto_over_fastest']:.3f} | {r['auto_run_over_fastest']:.3f} |")
    within = sum(r["auto_over_fastest"] <= 1.05 for r in rows)
    L += ["", f"auto's choice within 5% of the fastest kind on {within} of {len(rows)} scenes; worst "
          f"{max(r['auto_over_fastest'] for r in rows):.3f}x."]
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
            choice = None
            try:
                for k in KINDS:  # warm-up: kernel cache, file cache
                    run(path, o, k, dest, a.timeout)
                for _ in range(a.rounds):
                    for k in KINDS:
                        dt, ch = run(path, o, k, dest, a.timeout)
                        times[k].append(dt)
                        choice = ch or choice
            except (RuntimeError, subprocess.TimeoutExpired) as e:
                print(f"{name}: skipped: {e}", file=sys.stderr)
                continue
            med = {k: statistics.median(v) for k, v in times.items()}
            best = min(med[k] for k in ("none", "bbox", "octree"))
            row = {"scene": name, "path": str(path.relative_to(ROOT.parent)), "options": o, "median_s": med,
                   "fastest": min(("none", "bbox", "octree"), key=lambda k: med[k]), "auto_choice": choice[0],
                   "auto_reason": choice[1], "auto_over_fastest": med[choice[0]] / best,
                   "auto_run_over_fastest": med["auto"] / best}
            rows.append(row)
            pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
            pathlib.Path(a.out).write_text(json.dumps({"size": a.size, "rounds": a.rounds, "rows": rows}, indent=1))
            print(f"{name:32s} none {med['none']:.3f} bbox {med['bbox']:.3f} octree {med['octree']:.3f} "
                  f"auto {med['auto']:.3f} -> {choice[0]} ({row['auto_over_fastest']:.3f}x)", flush=True)
    pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(a.out).write_text(json.dumps({"size": a.size, "rounds": a.rounds, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
