"""Adaptive sampling (--target-error) against uniform stratified sampling (-j 16, -j 64):
the time each needs to reach an RMSE against a converged reference, and how close the
estimated error (RMS over pixels of the error image) comes to the measured RMSE. Renders
through librt in this process (rtcl.Session.render_native_ex): times are render seconds
(kernel launches, warm kernel cache) and the process's CPU seconds during them, medians of
--repeats, every configuration of a scene rendered once in each repeat, alternating. Writes bench/results/adaptive.json
and prints the table of bench/adaptive_report.md.

    PYTHONPATH=python .venv/bin/python bench/adaptive_bench.py [--size 96 72] [--repeats 3]
"""
import argparse
import json
import pathlib
import statistics
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))
from rtcl.session import Session  # noqa: E402

EXT = ROOT.parent / "shared" / "external-scenes"
# (name, scene, options shared by every render: soft shadows or depth of field)
SCENES = [
    ("showcase", ROOT / "scenes" / "showcase.ray", ["-r", "2", "-h", "8"]),
    ("sampling", ROOT / "scenes" / "sampling.ray", ["-r", "2", "-h", "4"]),
    ("03.test_shadow", EXT / "hmc-Tests2-2016" / "03.test_shadow.ray", ["-h", "8", "--light-radius", "0.5"]),
    ("10.pointLight", EXT / "hmc-rayFiles-2015" / "10.pointLight.ray", ["-h", "8", "--light-radius", "0.5"]),
    ("12.spot", EXT / "hmc-rayFiles-2015" / "12.spot.ray", ["-h", "8", "--light-radius", "0.5"]),
]
TARGETS = (0.08, 0.04, 0.02, 0.01, 0.005, 0.0025)


def render_all(scene, configs, repeats):
    """Renders each of configs {key: options} `repeats` times, the configurations
    alternating within every repeat (so load from other work falls on all alike), each on
    its own session (scene and program loaded once). Returns {key: ((img, err, spp, stats),
    median render seconds, median render CPU seconds)}."""
    sessions = {k: Session(scene, *o) for k, o in configs.items()}
    times = {k: [] for k in configs}
    cpu = {k: [] for k in configs}
    out = {}
    try:
        for _ in range(repeats):
            for k, s in sessions.items():
                img, err, spp, st = s.render_native_ex()
                times[k].append(st.render_seconds)
                cpu[k].append(st.render_cpu_seconds)
                out[k] = (img, err, spp, st)
    finally:
        for s in sessions.values():
            s.close()
    return {k: (out[k], statistics.median(times[k]), statistics.median(cpu[k])) for k in configs}


def rmse(a, b):
    return float(np.sqrt(np.mean((np.clip(a, 0, 1) - np.clip(b, 0, 1)) ** 2)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, nargs=2, default=(96, 72))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ref-j", type=int, default=1024)
    ap.add_argument("--scenes", nargs="*")
    ap.add_argument("--out", default=str(ROOT / "bench" / "results" / "adaptive.json"))
    a = ap.parse_args(argv)
    size = ["-z", str(a.size[0]), str(a.size[1])]
    rows = []
    for name, scene, base in SCENES:
        if a.scenes and name not in a.scenes:
            continue
        ref = render_all(scene, {"ref": size + base + ["-j", str(a.ref_j), "--seed", "99"]}, 1)["ref"][0][0]
        row = {"scene": name, "options": base, "uniform": {}, "adaptive": {}}
        configs = {("u", j): size + base + ["-j", str(j), "--error-image", "x.pfm"] for j in (16, 64)}
        configs.update({("a", cap, e): size + base + ["-j", str(cap), "--target-error", str(e)]
                        for cap in (64, 256) for e in TARGETS})
        res = render_all(scene, configs, a.repeats)
        for key, ((img, err, spp, st), t, c) in res.items():
            if key[0] == "u":
                row["uniform"][key[1]] = {"time": t, "cpu": c, "rmse": rmse(img, ref),
                                          "est": float(np.sqrt(np.mean(err ** 2)))}
            else:
                row["adaptive"][f"{key[1]}/{key[2]}"] = {"cap": key[1], "target": key[2], "time": t, "cpu": c,
                                                         "rmse": rmse(img, ref),
                                                         "est": float(np.sqrt(np.mean(np.minimum(err, 1) ** 2))),
                                                         "spp": float(spp.mean())}
        for j in (16, 64):
            u = row["uniform"][j]
            ok = [p for p in row["adaptive"].values() if p["rmse"] <= u["rmse"]]
            best = min(ok, key=lambda p: p["time"]) if ok else None
            row[f"vs_j{j}"] = {"adaptive": best, "time_ratio": best["time"] / u["time"] if best else None,
                               "cpu_ratio": best["cpu"] / u["cpu"] if best else None}
        rows.append(row)
        for j in (16, 64):
            u, v = row["uniform"][j], row[f"vs_j{j}"]
            b = v["adaptive"]
            print(f"{name:16s} -j {j:3d}: uniform {u['time']:.3f} s rmse {u['rmse']:.5f} (est {u['est']:.5f}); "
                  + (f"adaptive cap {b['cap']} E {b['target']}: {b['time']:.3f} s rmse {b['rmse']:.5f} "
                     f"est {b['est']:.5f} spp {b['spp']:.1f} -> {v['time_ratio']:.2f}x (cpu {v['cpu_ratio']:.2f}x)" if b else "adaptive: none reaches it"),
                  flush=True)
    pathlib.Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    pathlib.Path(a.out).write_text(json.dumps({"size": a.size, "repeats": a.repeats, "ref_j": a.ref_j,
                                               "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
