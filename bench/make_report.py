#!/usr/bin/env python3
"""Assembles bench/REPORT.md from what bench/run_all.sh left under bench/ (issue 8).

    .venv/bin/python bench/make_report.py             # the report, from bench/results/
    .venv/bin/python bench/make_report.py --machine [STEPS]  # run_all.sh: records the machine
"""
import datetime
import json
import os
import pathlib
import platform
import re
import subprocess
import sys

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
R = HERE / "results"
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE / "stability"))
sys.path.insert(0, str(ROOT / "python"))


def load(path):
    p = pathlib.Path(path)
    return json.loads(p.read_text()) if p.exists() else None


def text(path):
    p = pathlib.Path(path)
    return p.read_text() if p.exists() else ""


def sh(cmd):
    try:
        return subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=30).stdout.strip()
    except Exception:
        return ""


def machine():
    cpu = sh("grep -m1 'model name' /proc/cpuinfo | cut -d: -f2").strip()
    mem = sh("awk '/MemTotal/ {printf \"%.1f GiB\", $2/1048576}' /proc/meminfo")
    osr = sh(". /etc/os-release && echo $PRETTY_NAME")
    pocl = sh("dpkg-query -W -f='${Version}' pocl-opencl-icd")
    dev = sh("clinfo -l 2>/dev/null | tr -s ' ' | sed -n 2p").replace("`--", "").strip()
    pov = sh("povray --version 2>&1 | grep -m1 -o 'POV-Ray [0-9.a-z]*'")
    emb = sh("dpkg-query -W -f='${Version}' libembree-dev")
    gitrev = sh(f"git -C {ROOT} rev-parse --short HEAD")
    dirty = sh(f"git -C {ROOT} status --porcelain --untracked-files=no | wc -l")
    return [f"- CPU: {cpu}, {os.cpu_count()} cores (shared with other work: timings are medians of "
            "alternating runs, compare ratios measured side by side)",
            f"- memory {mem}; {osr}; {platform.python_implementation()} {platform.python_version()}",
            f"- OpenCL: PoCL {pocl} ({dev or 'CPU device'})",
            f"- POV-Ray: {pov or 'not installed'}; Embree: {emb or 'not installed'}",
            f"- rt: git {gitrev}{' + uncommitted changes' if dirty not in ('', '0') else ''}, "
            "build/ (CMake Release), kernel cache warm unless said"]


def tradeoff_section():
    L = ["## 1. Speed against accuracy (`python -m rtcl.tradeoff`)", "",
         "Each chart: every swept setting as a point, render time (median of the repeats, warm kernel "
         "cache) against RMSE of linear radiance from a converged reference, log-log; the Pareto front "
         "(no other setting is both faster and more accurate) is joined in red. The dotted line is the "
         "reference's own noise. How to read it: pick the error you can accept on the vertical axis, go "
         "right to the front: the front point there is the fastest setting that reaches it; points off "
         "the front waste time. The reference is double precision, stratified, the largest depth, shadow "
         "and blur rays of the sweep and a large jitter count; its noise sigma_ref is measured from two "
         "references with different seeds (rms(A - B)/2 for their mean), and the jitter count is raised "
         "4x until sigma_ref is at most 0.2 x the smallest error measured (then no error is overstated "
         "by more than 2%) or a reference render would exceed the budget (the ratio reached is given).",
         ""]
    for js in sorted((HERE / "tradeoff").glob("*.json")):
        info = json.loads(js.read_text())
        name = js.stem
        from rtcl.tradeoff import read_csv

        pts = read_csv(js.with_suffix(".csv"))
        ref = info["reference"]
        L += [f"### {pathlib.Path(info['scene']).name}", "",
              f"![{name}](tradeoff/{name}.png)", "",
              f"Base options `{' '.join(info['base'])}`; sweep "
              + ", ".join(f"{k} = {','.join(map(str, v))}" for k, v in info["sweep"].items())
              + (" (one at a time around the first values)" if info.get("axes") else " (all combinations)")
              + f"; {len(pts)} points. Reference `{ref['options']}`, seeds {ref['seeds']}: sigma_ref "
              f"{ref['sigma_ref']:.2g} = {ref['ratio_to_smallest_error']:.2f} x the smallest error.", ""]
        L += ["| settings | time s | RMSE | FLIP | max | NaN/Inf | specks | Pareto |", "|---|---:|---:|---:|---:|---:|---:|---|"]
        for p in sorted(pts, key=lambda p: p["time"]):
            L.append(f"| {p['label']} | {p['time']:.4f} | {p['rmse']:.2e} | {p['flip']:.4f} | {p['max']:.3f} | "
                     f"{p['nonfinite']}/{p['inf']} | {p['speckles']} | {'yes' if p['pareto'] else ''} |")
        L.append("")
        for k, q in info.get("answers", {}).items():
            p = q["point"]
            ask = (f"fastest with {q['metric']} <= {q['E']:g}" if k == "max_error"
                   else f"lowest {q['metric']} within {q['T']:g} s")
            L.append(f"- {ask}: " + (f"**{p['label']}** (`{p['options']}`), {float(p['time']):.4f} s, "
                                     f"{q['metric']} {float(p[q['metric']]):.3g}" if p else "none"))
        L += [f"- command: see bench/run_all.sh (`tradeoff_{name}`)", ""]
    return L


def spec_section():
    rows = load(R / "spec.json")
    L = ["## 2. What specialisation buys (`bench/spec_bench.py`)", "",
         "The kernel built for exactly the scene's features (`--kernel specialised`, the default when this was "
         "measured; the default is now `--kernel auto`, section 9) against "
         "the generic kernel with every feature on (`--kernel generic`), the rt binary with --stats. Cold: "
         "RT_NO_CACHE=1 and an empty POCL_CACHE_DIR (a new one each run), so the OpenCL C is compiled; "
         "median of 2. Warm: rt's binary cache filled by a first run; 5 runs. Render time is the "
         "kernel launches only; settings: the benchmark scenes' with -j 4.", ""]
    if not rows:
        return L + ["(not run)", ""]
    from spec_bench import markdown

    L += [markdown(rows)]
    rr = [r["render_ratio"] for r in rows]
    cb = [r["cold_build_ratio"] for r in rows]
    import statistics

    L += [f"Warm render time, generic / specialised (best of the runs, the least disturbed by other load): "
          f"median {statistics.median(rr):.2f}x over the scenes ({min(rr):.2f}x to {max(rr):.2f}x; above 1: "
          "the specialised kernel is faster). Cold, build plus the first render (PoCL finishes code "
          "generation at the first launch, so the first render of a cold build carries part of the compile): "
          f"generic / specialised {statistics.median([r['cold_total_ratio'] for r in rows]):.2f}x in the median; "
          f"clBuildProgram alone {statistics.median(cb):.2f}x. With a warm cache both builds take milliseconds "
          "(loading the cached binary), so specialisation costs nothing once a scene's kernel is cached, "
          "and a new feature set costs one cold build ("
          f"{min(r['specialised_cold'] + r['specialised_cold_render'] for r in rows):.1f} to "
          f"{max(r['specialised_cold'] + r['specialised_cold_render'] for r in rows):.1f} s here, build and "
          "first render).", ""]
    return L


def pov_section():
    d = load(R / "pov.json")
    L = ["## 3. rt and POV-Ray 3.7 side by side (`bench/pov_bench.py`)", ""]
    if not d:
        return L + ["(not run: bench/setup.sh installs povray)", ""]
    from pov_bench import markdown

    doc = (HERE / "pov_bench.py").read_text().split('"""')[1]
    L += ["The benchmark scenes converted by `python -m rtcl.to_pov` (from the scene as librt packs it; "
          "the mapping of lights, materials and camera, and what POV-Ray cannot match, are in "
          "python/rtcl/to_pov.py's docstring) and rendered at the same resolution, depth and samples. "
          + " ".join(doc.split("\n\n")[2].split()), "",
          " ".join(doc.split("\n\n")[3].split()), "",
          f"POV-Ray: {d['version']}, +WT{d['threads']} (all threads). rt: -j 10 -h 1 -k (colour shadows "
          "through transparent objects, as POV-Ray's filtered shadows).", "",
          markdown(d["rows"], d["threads"]),
          "![rt and POV-Ray](pov_compare.png)", ""]
    unmatched = lambda r: any("not converted" in n for n in r["notes"])  # noqa: E731
    rows = [r for r in d["rows"] if not unmatched(r)]
    best = lambda r: r.get("ratio_best", r["ratio"])  # noqa: E731  rt's faster structure
    slow = [r for r in rows if best(r) < 1]
    skip = [r["scene"] for r in d["rows"] if unmatched(r)]
    if skip:
        L.append(f"Not matched, so left out of the goal: {', '.join(skip)} (features POV-Ray was not given: "
                 "see the notes; POV-Ray renders less of that scene).")
        L.append("")
    if slow:
        L.append("**Goal (rt faster than POV-Ray on every scene at matched settings): missed** on "
                 + ", ".join(f"{r['scene']} (rt takes {1 / best(r):.2f}x POV-Ray's time)" for r in slow)
                 + f"; met on {len(rows) - len(slow)} of {len(rows)}"
                 + (f" ({', '.join(r['scene'] for r in rows if best(r) >= 1)})" if len(rows) > len(slow) else "")
                 + ". Differences within about 10% are inside this shared machine's timing noise.")
    else:
        L.append(f"**Goal (rt faster than POV-Ray on every scene): met** on all {len(rows)} matched scenes "
                 f"with rt's faster structure (POV-Ray / rt from {min(best(r) for r in rows):.2f} to "
                 f"{max(best(r) for r in rows):.2f}).")
    if rows and "ratio_bbox" in rows[0]:
        fast = [r for r in rows if r["ratio"] >= 1]
        L[-1] += (f" With the default octree rt is faster on {len(fast)} of {len(rows)}"
                  + (f" ({', '.join(r['scene'] for r in fast)})" if fast else "") + "; `--accel bbox` renders "
                  f"these scenes {min(r['rt_render_s'] / r['rt_bbox_render_s'] for r in rows):.2f}x to "
                  f"{max(r['rt_render_s'] / r['rt_bbox_render_s'] for r in rows):.2f}x as fast as the octree: "
                  "the octree keeps a scene of a few large primitives in one leaf (every ray tests all of "
                  "them) or copies them into many cells, where the hierarchy's fitted boxes let a ray skip "
                  "them; the octree stays the default, as extensions.md has it.")
    L += ["", flip_sentence(d["rows"]), ""]
    return L


def flip_sentence(rows):
    """Which scenes differ most from POV-Ray's image, from the FLIP values measured."""
    rows = sorted((r for r in rows if r.get("flip") is not None), key=lambda r: -r["flip"])
    if not rows:
        return "(no FLIP values measured)"
    import statistics

    med = statistics.median(r["flip"] for r in rows)
    top = [r for r in rows if r["flip"] > 2 * med][:3] or rows[:1]
    return (f"FLIP (rt's image against POV-Ray's) is {med:.3f} in the median over the {len(rows)} scenes; "
            "the largest: " + ", ".join(f"{r['scene']} ({r['flip']:.3f})" for r in top)
            + " (where the models differ: the details are listed in python/rtcl/to_pov.py and in each "
            "scene's notes above).")


def embree_section():
    d = load(R / "embree.json")
    L = ["## 4. Camera and shadow rays against Embree 3, and the full render (`bench/embree_bench.py`, "
         "`bench/embree_rays.c`)", ""]
    if not d:
        return L + ["(not run: bench/setup.sh installs libembree-dev)", ""]
    if "rt_1_bbox" not in d["rows"][0]:
        return L + ["(bench/results/embree.json is of an older bench/embree_bench.py: rerun it)", ""]
    from embree_bench import section

    return L + section(d)


def stability_section():
    L = ["## 5. Stability and precision (`bench/stability/stability.py`)", "",
         "The full tables are in [stability/REPORT.md](stability/REPORT.md): scene scales 1e-4 to 1e6, "
         "offsets to 1e5, watertight meshes and grazing rays, tori r/R 1e-3 to 1e3 along the axis and "
         "tangent to the tube, total internal reflection at -r 64, CSG with coincident faces, each with the naive method that "
         "fails there. Its decision on double precision:", ""]
    rep = text(HERE / "stability" / "REPORT.md")
    m = re.search(r"Decision, from sections 1-6:\n\n(.*?)\n\n(.*?)\n\n", rep, re.S)
    if m:
        L += [m.group(1), "", m.group(2), ""]
    res = load(HERE / "stability" / "results.json")
    if res:
        import cases as C

        bad = {k: sum(C.bad(r) for r in res[k] if r.get("precision") == "float") for k in ("scale",)}
        L += [f"Failing pixels of rt in float: scale sweep {bad['scale']}, watertight meshes "
              f"{sum(r['background_pixels'] for r in res['watertight'])}, tori "
              f"{sum(r['hole_float'] + r['extra_float'] for r in res['torus'])}, TIR NaN "
              f"{sum(r['nonfinite'] for r in res['tir'])}.", ""]
    return L


def gpu_section():
    L = ["## 10. On a GPU (`bench/gpu.sh`)", ""]
    d = load(R / "gpu.json")
    rows = [r for r in (d or {}).get("rows", []) if "camera" in r and "full_render_s" in r]
    if not d or "[GPU" not in d.get("device_line", "") or d.get("size", [0])[0] < 256 or not rows:
        ran = f" (the last gpu.json is from {d.get('device_line') or 'no device'})" if d else ""
        return L + ["No GPU figure exists yet: no GPU has run these kernels (none was available where this "
                    f"report was made){ran}. `bench/gpu.sh` sets up an NVIDIA GPU's OpenCL, runs the kernel "
                    "tests on it and measures the camera-ray rate and the full render of the benchmark "
                    "scenes into bench/results/gpu.json, which this section then shows.", ""]
    w = d["what"]
    L += [f"Device {d['device_line']}; {d['size'][0]} x {d['size'][1]}; {w['statistic']}. Kernel tests on the "
          f"device: {d['tests']['summary']} ({d['tests']['selection'].split()[0]} ...).", "",
          f"- camera rays: {w['camera.mrays']}", f"- primary render: {w['primary_render_s']}",
          f"- full render: {w['full_whole_process_s']}; render: {w['full_render_s']}", "",
          "| scene | camera rays Mrays/s | primary render s | full render s (render only) | full render s "
          "(whole process) |", "|---|---:|---:|---:|---:|"]
    for r in rows:
        L.append(f"| {r['scene']} | {r['camera']['mrays']:.1f} | {r['primary_render_s']:.4f} | "
                 f"{r['full_render_s']:.4f} | {r['full_whole_process_s']:.3f} |")
    return L + [""]


def others_section():
    L = ["## 6. The other benchmarks, rerun here", ""]
    acc = R / "accel" / "accel_report.md"
    if acc.exists():
        L += ["### Acceleration structures (`bench/accel_bench.py --no-sweep --sizes 1000 100000 --repeat 1`)", "",
              "A shortened run (the full sweep is bench/accel_report.md, ~15 min); its report: "
              "[results/accel/accel_report.md](results/accel/accel_report.md), chart:", "",
              "![accel](results/accel/accel_scaling.png)", ""]
        t = acc.read_text()
        m = re.search(r"(\|.*\|\n\|[-|: ]+\|\n(?:\|.*\|\n)+)", t)
        if m:
            L += [m.group(1)]
    smp = text(R / "sampler.txt")
    if smp:
        L += ["### Samplers (`bench/sampler_bench.py --quick`)", "", "```", smp.strip()[-4000:], "```", ""]
    launch = HERE / "launch_report.md"
    if launch.exists():
        L += ["### Kernel launch durations (`bench/launch_bench.py`)", "",
              "The longest launch of renders of very uneven per-pixel cost, in the default launch order and "
              "in row-major order (issue 9); the whole report: [launch_report.md](launch_report.md).", ""]
        m = re.search(r"(\|.*\|\n\|[-|: ]+\|\n(?:\|.*\|\n)+)", launch.read_text())
        if m:
            L += [m.group(1)]
    farm = text(R / "farm.txt")
    if farm:
        L += ["### Farm (`bench/farm_bench.py --runs 3`)", "", farm.strip()[-4000:], ""]
    return L


def included_section(number, title, name):
    """A report written beside this one (its own machine, runs and commands named in it),
    included whole under section `number`, its headings one level down."""
    t = text(HERE / name)
    if not t:
        return []
    body = t.split("\n", 1)[1] if t.startswith("# ") else t
    body = re.sub(r"^(#+) ", r"#\1 ", body, flags=re.M)
    return [f"## {number}. {title} ([{name}]({name}))", "", body.strip(), ""]


def speed_section():
    return included_section(7, "Large scenes: load, build, memory, whole process", "speed_report.md")


def choices_section():
    """Section 8: the per-scene choices (--accel auto, --precision auto, --target-error): their
    own reports, linked with the summary each opens with."""
    L = ["## 8. What the renderer chooses per scene", ""]
    for name, title in (("auto_report.md", "`--accel auto` and `--precision auto` (`bench/auto_bench.py`)"),
                        ("adaptive_report.md", "Adaptive sampling (`bench/adaptive_bench.py`)"),
                        ("pov_adaptive.md", "Adaptive sampling beside POV-Ray's +AM2 (`bench/pov_adaptive.py`)")):
        summary = [ln[len("Summary: "):] for ln in text(HERE / name).splitlines() if ln.startswith("Summary: ")]
        L += [f"### {title}", "", f"[{name}]({name})" + (": " + " ".join(summary) if summary else ""), ""]
    return L


def first_image_section():
    return included_section(9, "Time to the first image", "first_image_report.md")


def steps_section():
    L = ["## Commands and run times", "",
         "Everything above is regenerated by `bench/run_all.sh` (installs the bench packages with "
         "bench/setup.sh, builds, runs each step, then `bench/make_report.py`). Steps of the last run:", "",
         "| step | seconds | status | load average (1 min) at start, end | command |", "|---|---:|---|---|---|"]
    total = 0
    order = ["stability", "tradeoff_sampling", "tradeoff_showcase", "spec", "pov", "pov_adaptive", "embree", "accel", "sampler",
             "launch", "farm"]
    lines = [ln.split("\t") for ln in text(R / "steps.tsv").splitlines()]
    lines.sort(key=lambda p: order.index(p[0]) if p[0] in order else len(order))
    for parts in lines:
        if len(parts) >= 4:
            total += int(parts[1])
            load = parts[4].replace(" ", ", ") if len(parts) > 4 else "-"
            L.append(f"| {parts[0]} | {parts[1]} | {parts[2]} | {load} | `{parts[3]}` |")
    L += ["", f"Sum of the step times {total / 60:.1f} min (plus setup and build; steps rerun alone with "
          f"`bench/run_all.sh --only STEP` keep their own load figures). The machine has {os.cpu_count()} cores: a load average above "
          "that means other processes (other work on this machine) shared them during the step, so "
          "absolute times are inflated; the comparisons are ratios of alternating runs.", ""]
    return L


def main():
    if sys.argv[1:2] == ["--machine"]:  # run_all.sh: record the machine the steps now run on
        steps = sys.argv[2] if len(sys.argv) > 2 else ""
        head = (f"Steps {steps} rerun on {datetime.date.today().isoformat()} on:" if steps else
                f"Measured by `bench/run_all.sh` on {datetime.date.today().isoformat()} on:")
        with open(R / "machine.md", "w" if not steps else "a") as f:
            f.write(("\n" if steps else "") + head + "\n\n" + "\n".join(machine()) + "\n")
        return
    L = ["# rt benchmarks: speed, accuracy, stability, and rt beside POV-Ray and Embree", "",
         f"Assembled by `bench/make_report.py` on {datetime.date.today().isoformat()} from bench/results/. "
         "Sections 7-9 include reports that name their own machine and runs.", ""]
    L += [text(R / "machine.md").strip() or "\n".join(["Machine (not recorded by the run; this one):", ""] + machine()), ""]
    for sec in (tradeoff_section, spec_section, pov_section, embree_section, stability_section, others_section,
                speed_section, choices_section, first_image_section, gpu_section, steps_section):
        try:
            L += sec()
        except Exception as e:  # a missing or partial result must not lose the rest of the report
            L += [f"({sec.__name__}: {type(e).__name__}: {e})", ""]
    (HERE / "REPORT.md").write_text("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
