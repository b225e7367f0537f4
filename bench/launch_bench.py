"""Kernel launch durations (issue 9: "no single kernel runs for more than about
a second"): librt sizes each launch from the one before, aiming at 0.25 s
(host/api/session.c). This renders scenes of very uneven per-pixel cost in
the default launch order (runs of 512 pixels, strips of 128 x 4, spread over the image, tiles
split into sample passes) and in row-major order (what the interactive view
uses, and what every render used before), and reports the longest launch.

    .venv/bin/python bench/launch_bench.py [--json bench/results/launch.json] [--md bench/launch_report.md] [--quick]

Scenes: the showcase at -j 32 -h 8 -r 4 -k (the case that once ran a 15 s
launch), and "sky over soft shadows" (bench/launch_bench.py writes it): the top
half of the image is empty sky, the bottom half a floor under eight lights of
128 shadow rays each, one sample a pixel, so the first launches are cheap
sky and the next ones land on pixels about 1000x costlier. And the price of
the spread order: camera rays only through a soup of 100k triangles, where
row order keeps neighbouring work-groups on the same nodes (cache coherence).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

from rtcl import Session  # noqa: E402

SKY = """#version HMCCS155FALL2005
#background 0.3 0.5 0.8
#ambient 0.1 0.1 0.1
#camera 0 1 0  0 0 -1  0 1 0  30
#light_point -r 0.8 -- 0.3 0.3 0.3  -6 6 -6  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  -6 6 -14  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  -2 6 -6  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  -2 6 -14  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  2 6 -6  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  2 6 -14  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  6 6 -6  1 0 0
#light_point -r 0.8 -- 0.3 0.3 0.3  6 6 -14  1 0 0
#material -n m -- 0.2 0.2 0.2  0.35 0.35 0.35  0 0 0  0 0 0  1 0 1
#sphere -m m -- -1 0.2 -10 1
#sphere -m m -- 1.5 0.4 -8 0.6
#box -m m -- 0 -0.5 -31  100 1 60
"""


def cases(quick, work):
    sky = work / "sky.ray"
    sky.write_text(SKY)
    soup = work / "soup.ray"
    subprocess.run([sys.executable, str(ROOT / "bench" / "gen_scenes.py"), "soup", "100000", str(soup)], check=True)
    size = ["-z", "240", "180"] if quick else ["-z", "400", "300"]
    return [
        ("showcase -j 32 -h 8 -r 4 -k", [str(ROOT / "scenes" / "showcase.ray"), *size, "-j", "32", "-h", "8",
                                           "-r", "4", "-k"]),
        ("soup of 100k triangles, camera rays -j 1 -r 0", [str(soup), *(["-z", "320", "240"] if quick else
                                                                ["-z", "1280", "960"]), "-j", "1", "-r", "0"]),
        ("sky over soft shadows -j 1 -h 128", [str(sky), *(["-z", "160", "120"] if quick else ["-z", "320", "240"]),
                                               "-j", "1", "-h", "128"]),
    ]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", type=Path)
    ap.add_argument("--md", type=Path, help="write the report (markdown) here")
    ap.add_argument("--quick", action="store_true", help="smaller images")
    ap.add_argument("--repeats", type=int, default=1)
    a = ap.parse_args()
    rows = []
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        for name, args in cases(a.quick, Path(tmp)):
            with Session(*args) as s:
                s.render_native()  # warms the kernel cache
                for order in ("spread", "rows"):
                    runs = [s.render_native(row_order=(order == "rows"))[1] for _ in range(a.repeats)]
                    st = runs[len(runs) // 2]
                    row = {"scene": name, "order": order, "render_s": statistics.median(r.render_seconds for r in runs),
                           "launches": st.launches, "tiles": st.tiles,
                           "longest_launch_s": max(r.max_launch_seconds for r in runs),
                           "most_pixel_samples": st.max_launch_samples}
                    rows.append(row)
                    print(f"{name:48s} {order:6s} render {row['render_s']:7.2f} s  {st.launches:4d} launches "
                          f"{st.tiles:4d} tiles  longest launch {row['longest_launch_s']:6.3f} s", flush=True)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"target_s": 0.25, "rows": rows}, indent=1))
    if a.md:
        argv = " ".join(sys.argv[1:]).replace(str(ROOT) + "/", "")
        a.md.write_text(report(rows, argv, (load0, os.getloadavg()[0])))


def report(rows, argv, load):
    out = ["# Kernel launch durations (`bench/launch_bench.py`)", "",
           __doc__.split("\n\n", 1)[0].strip(), "",
           f"Command: `.venv/bin/python bench/launch_bench.py {argv}`; {os.cpu_count()} cores, PoCL, warm kernel cache, "
           f"load average {load[0]:.1f} at the start and {load[1]:.1f} at the end (a shared machine: times are noisy, "
           "the ratios between the two orders are what counts). "
           "spread = the default launch order (runs of 512 pixels, strips of 128 x 4, spread over the image, costly tiles in sample "
           "passes); rows = row-major order with the same launch sizing.", "",
           "| scene | order | render s | launches | tiles | longest launch s | most pixel-samples in a launch |",
           "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['scene']} | {r['order']} | {r['render_s']:.2f} | {r['launches']} | {r['tiles']} | "
                   f"{r['longest_launch_s']:.3f} | {r['most_pixel_samples']:.0f} |")
    out += ["", "The target is 0.25 s a launch; the issue's bound is about a second."]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
