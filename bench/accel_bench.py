#!/usr/bin/env python3
"""Acceleration-structure benchmark (issue 3): writes bench/accel_report.md,
bench/accel_results.json and bench/accel_scaling.png.

    .venv/bin/python bench/accel_bench.py            # sweep + full run (~15 min on 2 cores)
    .venv/bin/python bench/accel_bench.py --no-sweep --sizes 10 100 1000

For each generator of bench/gen_scenes.py (spheres, soup, stadium) and each N,
the rt binary renders the scene at 640x480 with its point light's shadows,
once per acceleration kind (none only up to --none-max, 10k by default), with
--stats; the numbers come from its output:
  parse    seconds to load, link and pack the scene (before the build)
  build    seconds of the acceleration build; bytes of nodes + leaf
           references, and the process's peak RSS (whole render)
  render   kernel seconds (tiles, not the kernel build; best of --repeat runs
           when a render takes under 10 s: the machine is shared, so the
           minimum is the least disturbed), Mrays/s
  visits / tests   node visits and primitive tests per ray (mean, max)
A first, smaller sweep over --octree-depth and --octree-leaf at N = 100k
chooses the defaults (the fastest by geometric mean render time over the three
generators, ties broken by memory).

matplotlib is needed for the chart only (pip install matplotlib into .venv;
it is not a requirement of the project).
"""
import argparse
import datetime
import json
import math
import os
import pathlib
import platform
import re
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))
import gen_scenes  # noqa: E402

RT = ROOT / "build" / "rt"
GENS = ("spheres", "soup", "stadium")
KINDS = ("none", "bbox", "octree")
SIZES = (10, 100, 1000, 10_000, 100_000, 1_000_000)

PATTERNS = {
    "rays": r"stats: rays cast (\S+) \(camera (\S+), shadow (\S+), secondary (\S+)\)",
    "render": r"stats: render (\S+) s \(cpu (\S+) s\), (\S+) Mrays/s, (\d+) launches",
    "per_ray": r"stats: node visits per ray (\S+) mean, (\d+) max; primitive tests per ray (\S+) mean, (\d+) max",
    "overflow": r"stats: traversal stack overflows (\S+), loop bounds reached (\S+)",
    "accel": r"stats: accel (\w+): (\d+) nodes, depth (\d+), stack (\d+), (\d+) leaf refs, (\S+) bytes, "
             r"build (\S+) s \(parse (\S+) s\)",
}


def parse_stats(text):
    m = {k: re.search(p, text) for k, p in PATTERNS.items()}
    missing = [k for k, v in m.items() if not v]
    if missing:
        raise ValueError(f"no {missing} in rt output:\n{text[-2000:]}")
    g = {k: v.groups() for k, v in m.items()}
    return {
        "rays": float(g["rays"][0]), "camera_rays": float(g["rays"][1]), "shadow_rays": float(g["rays"][2]),
        "render_s": float(g["render"][0]), "render_cpu_s": float(g["render"][1]), "mrays_s": float(g["render"][2]),
        "visits_mean": float(g["per_ray"][0]), "visits_max": int(g["per_ray"][1]),
        "tests_mean": float(g["per_ray"][2]), "tests_max": int(g["per_ray"][3]),
        "overflows": float(g["overflow"][0]),
        "nodes": int(g["accel"][1]), "depth": int(g["accel"][2]), "stack": int(g["accel"][3]),
        "refs": int(g["accel"][4]), "bytes": float(g["accel"][5]), "build_s": float(g["accel"][6]),
        "parse_s": float(g["accel"][7]),
    }


def run_rt(args, timeout):
    """Runs rt; returns (exit code or None on timeout, stderr text, peak RSS bytes, wall seconds)."""
    env = dict(os.environ)
    env.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")
    errpath = pathlib.Path(f"/tmp/accel_bench_{os.getpid()}.err")
    t0 = time.perf_counter()
    with open(errpath, "w") as err:
        p = subprocess.Popen([str(RT), *map(str, args)], stdout=subprocess.DEVNULL, stderr=err,
                             stdin=subprocess.DEVNULL, env=env)
        rc, rss = None, 0
        while True:
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                rc, rss = os.waitstatus_to_exitcode(status), ru.ru_maxrss * 1024
                p.returncode = rc
                break
            if time.perf_counter() - t0 > timeout:
                p.kill()
                os.wait4(p.pid, 0)
                p.returncode = -9
                break
            time.sleep(0.02)
    wall = time.perf_counter() - t0
    text = errpath.read_text()
    errpath.unlink()
    return rc, text, rss, wall


def scene_path(work, gen, n):
    p = work / f"{gen}-{n}.ray"
    if not p.exists():
        t0 = time.perf_counter()
        gen_scenes.write(gen, n, p)
        print(f"  generated {p.name} in {time.perf_counter() - t0:.1f} s", flush=True)
    return p


def measure(scene, kind, extra, timeout, repeat, size=(640, 480)):
    args = ["-I", "-Q", "-s", scene, "-d", "/tmp/accel_bench_out.png", "-z", *size, "--stats", "--accel", kind, *extra]
    best, rss_min = None, None
    for i in range(repeat):
        rc, text, rss, wall = run_rt(args, timeout)
        if rc is None or rc != 0:
            return {"error": "timeout" if rc is None or rc == -9 else f"exit {rc}: {text[-500:]}", "wall_s": wall}
        r = parse_stats(text)
        r.update(wall_s=wall)
        rss_min = rss if rss_min is None else min(rss_min, rss)
        if best is None or r["render_cpu_s"] < best["render_cpu_s"]:
            best = r
        if r["render_cpu_s"] > 10:
            break
    best["peak_rss"] = rss_min  # the smallest: a run whose kernel came from the cache (a cold build adds LLVM's)
    return best


def geomean(xs):
    return math.exp(sum(math.log(x) for x in xs) / len(xs))


def sweep(work, depths, leaves, n, timeout, repeat):
    rows = []
    for d in depths:
        for leaf in leaves:
            row = {"depth": d, "leaf": leaf, "by_gen": {}}
            for gen in GENS:
                r = measure(scene_path(work, gen, n), "octree", ["--octree-depth", d, "--octree-leaf", leaf],
                            timeout, repeat)
                row["by_gen"][gen] = r
            ok = all("error" not in r for r in row["by_gen"].values())
            row["render_gm"] = geomean([r["render_cpu_s"] for r in row["by_gen"].values()]) if ok else float("inf")
            row["tests_gm"] = geomean([r["tests_mean"] for r in row["by_gen"].values()]) if ok else float("inf")
            row["bytes_gm"] = geomean([r["bytes"] for r in row["by_gen"].values()]) if ok else float("inf")
            rows.append(row)
            print(f"  sweep depth {d:2d} leaf {leaf:2d}: render cpu gm {row['render_gm']:.3f} s, "
                  f"tests gm {row['tests_gm']:.2f}, bytes gm {row['bytes_gm'] / 1e6:.1f} MB", flush=True)
    return rows, rule_choice(rows)


def rule_choice(rows):
    """The sweep's rule: the fastest; within 5% of the fastest, the smallest."""
    fastest = min(r["render_gm"] for r in rows)
    near = [r for r in rows if r["render_gm"] <= 1.05 * fastest]
    return min(near, key=lambda r: (r["bytes_gm"], r["render_gm"]))


def fmt_t(x):
    return "—" if x is None else (f"{x:.3f}" if x < 10 else f"{x:.1f}")


def fmt_b(x):
    for unit, s in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if x >= s:
            return f"{x / s:.1f} {unit}"
    return f"{x:.0f} B"


def chart(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    styles = {"none": ":", "bbox": "--", "octree": "-"}
    colors = {"spheres": "tab:blue", "soup": "tab:orange", "stadium": "tab:green"}
    for gen in GENS:
        for kind in KINDS:
            pts = [(r["n"], r) for r in results if r["gen"] == gen and r["kind"] == kind and "error" not in r]
            if not pts:
                continue
            ns = [n for n, _ in pts]
            axes[0].plot(ns, [r["render_cpu_s"] for _, r in pts], styles[kind], color=colors[gen], marker="o",
                         ms=3, label=f"{gen} {kind}")
            axes[1].plot(ns, [r["tests_mean"] for _, r in pts], styles[kind], color=colors[gen], marker="o",
                         ms=3, label=f"{gen} {kind}")
    for ax, title in ((axes[0], "render CPU time, 640x480 with shadows (s)"),
                      (axes[1], "primitive tests per ray (mean)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("primitives N")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=7, ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def report(data, path):
    res = data["results"]
    L = []
    L.append("# Acceleration structures: benchmark (issue 3)\n")
    L.append(f"Generated by `bench/accel_bench.py` on {data['date']}: {data['machine']}. "
             f"OpenCL on the CPU through PoCL. Scenes from `bench/gen_scenes.py` (spheres: uniform at constant "
             f"density, radius 0.5 N^-1/3; soup: random triangles of edge ~1.2 N^-1/3; stadium: a 2000-wide "
             f"ground, stands and a big sphere around a unit cluster of N-7 tiny spheres and triangles, the camera "
             f"on the cluster). Every render: 640x480, one camera ray per pixel, one point light with hard "
             f"shadows (one any-hit shadow ray per lit hit), `-r 0`. Render time is that of the kernel launches (not "
             f"the kernel build), as CPU seconds of the rt process over all threads (PoCL's workers) and as wall "
             f"seconds, from the run with the least CPU time of {data['repeat']} (renders under 10 s). The "
             f"2 cores were shared with other work during the run, so wall times are inflated and noisy (up to "
             f"3x); CPU time is the figure compared, and the per-ray counts are exact.\n")
    L.append(f"Octree parameters in the main table: the defaults `--octree-depth {data['defaults'][0]} "
             f"--octree-leaf {data['defaults'][1]}`.\n")
    if data.get("sweep"):
        L.append(f"## Choosing the defaults (octree, N = {data['sweep_n']:,})\n")
        L.append("Render CPU seconds, primitive tests per ray and megabytes (nodes + references) for each "
                 "generator, and their geometric means. The rule: the fastest by geometric mean, or within 5% "
                 "of it the one with the least memory.\n")
        L.append("| depth | leaf | " + " | ".join(f"{g} cpu s / tests / MB" for g in GENS)
                 + " | gm cpu s | gm tests | gm MB |")
        L.append("|---|---|" + "---|" * (len(GENS) + 3))
        rule = rule_choice(data["sweep"])
        for r in data["sweep"]:
            cells = []
            for g in GENS:
                x = r["by_gen"][g]
                cells.append("error" if "error" in x else
                             f"{x['render_cpu_s']:.3f} / {x['tests_mean']:.2f} / {x['bytes'] / 1e6:.1f}")
            mark = (" **(main table)**" if (r["depth"], r["leaf"]) == tuple(data["defaults"]) else "") + \
                (" (the rule's pick)" if r is rule and (r["depth"], r["leaf"]) != tuple(data["defaults"]) else "")
            L.append(f"| {r['depth']} | {r['leaf']}{mark} | " + " | ".join(cells)
                     + f" | {r['render_gm']:.3f} | {r['tests_gm']:.2f} | {r['bytes_gm'] / 1e6:.1f} |")
        L.append("")
    L.append("## Results\n")
    L.append("parse = load + link + pack; build = acceleration build; bytes = nodes (48 B each) + leaf "
             "references (48 B each: the primitive id and, for a plain sphere or triangle, a copy of its geometry); B/prim = bytes / N; RSS = peak resident set of the whole rt process "
             "(scene model, packed arrays, OpenCL buffers and PoCL included; the smallest over the repeats, so a "
             "run with a cached kernel: a cold kernel build adds about 150 MB of the compiler's).\n")
    for gen in GENS:
        L.append(f"### {gen}\n")
        L.append("| N | kind | parse s | build s | nodes | depth | refs/prim | bytes | B/prim | peak RSS | render cpu s "
                 "| render wall s | visits/ray mean (max) | tests/ray mean (max) |")
        L.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in res:
            if r["gen"] != gen:
                continue
            if "error" in r:
                L.append(f"| {r['n']:,} | {r['kind']} | {r['error'][:40]} |" + " |" * 11)
                continue
            L.append(f"| {r['n']:,} | {r['kind']} | {r['parse_s']:.3f} | {r['build_s']:.3f} | {r['nodes']:,} | "
                     f"{r['depth']} | {r['refs'] / r['n']:.2f} | {fmt_b(r['bytes'])} | {r['bytes'] / r['n']:.0f} | "
                     f"{fmt_b(r['peak_rss'])} | {fmt_t(r['render_cpu_s'])} | {fmt_t(r['render_s'])} | "
                     f"{r['visits_mean']:.1f} ({r['visits_max']}) | {r['tests_mean']:.2f} ({r['tests_max']}) |")
        L.append("")
    L.append("![render time and tests per ray against N](accel_scaling.png)\n")
    L.append(data.get("analysis", ""))
    path.write_text("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    ap.add_argument("--gens", nargs="+", default=list(GENS))
    ap.add_argument("--none-max", type=int, default=10_000, help="largest N rendered with --accel none")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--timeout", type=float, default=240)
    ap.add_argument("--no-sweep", action="store_true")
    ap.add_argument("--sweep-n", type=int, default=100_000)
    ap.add_argument("--depths", type=int, nargs="+", default=[8, 12, 16, 20])
    ap.add_argument("--leaves", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--defaults", type=int, nargs=2, metavar=("DEPTH", "LEAF"),
                    help="octree parameters of the main run (default: the sweep's choice, else rt's defaults)")
    ap.add_argument("--work", default="/tmp/accel_bench", help="where the generated scenes go")
    ap.add_argument("--out", default=str(ROOT / "bench"))
    ap.add_argument("--report-only", action="store_true",
                    help="rewrite the report and chart from accel_results.json (and accel_analysis.md)")
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    if a.report_only:
        data = json.loads((out / "accel_results.json").read_text())
        prev = out / "accel_analysis.md"
        data["analysis"] = prev.read_text() if prev.exists() else ""
        chart(data["results"], out / "accel_scaling.png")
        report(data, out / "accel_report.md")
        return
    work = pathlib.Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    data = {"date": datetime.date.today().isoformat(),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}",
            "repeat": a.repeat}
    if not a.no_sweep:
        print("sweep", flush=True)
        rows, choice = sweep(work, a.depths, a.leaves, a.sweep_n, a.timeout, a.repeat)
        data["sweep"], data["sweep_n"] = rows, a.sweep_n
        defaults = (choice["depth"], choice["leaf"])
        print(f"  chosen: depth {defaults[0]} leaf {defaults[1]}", flush=True)
    else:
        defaults = None
    if a.defaults:
        defaults = tuple(a.defaults)
    extra = []
    if defaults:
        extra = ["--octree-depth", defaults[0], "--octree-leaf", defaults[1]]
    else:
        usage = subprocess.run([str(RT), "--help"], capture_output=True, text=True).stdout
        defaults = (int(re.search(r"--octree-depth N[^(]*\(default (\d+)\)", usage)[1]),
                    int(re.search(r"--octree-leaf N[^(]*\(default (\d+)\)", usage)[1]))
    data["defaults"] = list(defaults)
    results = []
    for gen in a.gens:
        dead = set()
        for n in a.sizes:
            scene = scene_path(work, gen, n)
            for kind in KINDS:
                if (kind == "none" and n > a.none_max) or kind in dead:
                    continue
                r = measure(scene, kind, extra if kind == "octree" else [], a.timeout, a.repeat)
                r.update(gen=gen, n=n, kind=kind)
                results.append(r)
                if "error" in r:
                    dead.add(kind)
                    print(f"  {gen} {n} {kind}: {r['error'][:80]}", flush=True)
                else:
                    print(f"  {gen} {n:>8} {kind:6}: parse {r['parse_s']:.2f} s build {r['build_s']:.3f} s "
                          f"{fmt_b(r['bytes'])} rss {fmt_b(r['peak_rss'])} render {r['render_s']:.3f} s "
                          f"cpu {r['render_cpu_s']:.3f} s "
                          f"visits {r['visits_mean']:.1f} tests {r['tests_mean']:.2f} overflows {r['overflows']:.0f}",
                          flush=True)
            if a.sizes and n >= 1_000_000:
                for f in work.glob(f"{gen}-{n}.ray"):
                    f.unlink()  # 100 MB each; regenerated on demand
    data["results"] = results
    data["wall_s"] = time.perf_counter() - t_start
    prev = out / "accel_analysis.md"
    data["analysis"] = prev.read_text() if prev.exists() else ""
    (out / "accel_results.json").write_text(json.dumps(data, indent=1))
    try:
        chart(results, out / "accel_scaling.png")
    except ImportError:
        print("matplotlib not installed: no chart", flush=True)
    report(data, out / "accel_report.md")
    print(f"done in {data['wall_s'] / 60:.1f} min", flush=True)


if __name__ == "__main__":
    main()
