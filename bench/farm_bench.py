#!/usr/bin/env python3
"""rtcl.farm scaling and per-task overhead on this machine (issue 10).

    PYTHONPATH=python .venv/bin/python bench/farm_bench.py [--runs 5] [--json out.json]

1. A fixed render (scenes/showcase.ray, 320x240, -r 2 -j 8 -h 4: 8 samples per
   pixel) in one process (renderer.render, kernel already built), then on a
   LocalCluster of 1 and of 2 worker processes (8 tasks: 8 tiles x 1 pass),
   and of 2 workers whose PoCL device is limited to one core each
   (POCL_MAX_PTHREAD_COUNT=1; Debian's PoCL 3.1 ignores POCL_CPU_MAX_CU_NUM):
   otherwise each worker's PoCL starts a thread per core, and two workers on
   two cores compete. Each cluster is started once
   (its start time is reported), warmed up (kernel build and scene upload on
   every worker), then timed in interleaved rounds (one run of every
   configuration per round, so load from other processes hits all alike);
   medians of --runs rounds.
2. Overhead per task: a tiny render (64x48, 1 sample: ~3 ms of kernel time)
   cut into 1 .. 128 tasks on 1 and 2 workers; the slope of a least-squares
   line through (tasks, seconds) is the cost of one more task.

Every farm image is checked bit-identical to the local render.
"""
import argparse
import contextlib
import json
import os
import pathlib
import statistics
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import numpy as np  # noqa: E402

SCENE = ROOT / "scenes" / "showcase.ray"
FIXED = ("-z", "320", "240", "-r", "2", "-j", "8", "-h", "4")
TINY = ("-z", "64", "48")
TASK_COUNTS = (1, 8, 32, 128)


def same_bits(a, b):
    return np.array_equal(a.view(np.uint32), b.view(np.uint32))


CONFIGS = (("1 worker", 1, None), ("2 workers", 2, None),
           ("2 workers, 1 core each", 2, {"POCL_MAX_PTHREAD_COUNT": "1"}))


def timed(fn):
    t = time.perf_counter()
    r = fn()
    return time.perf_counter() - t, r


def run_all(runs):
    """Every configuration is timed once per round, rounds interleaved, so that a change in
    the machine's load (other processes) hits all of them alike; medians over rounds."""
    import pyopencl as cl
    from distributed import Client, LocalCluster

    import rtcl
    from rtcl import farm
    from rtcl.renderer import render

    res = {"runs": runs, "cpus": os.cpu_count(), "load_before": os.getloadavg()}
    ctx = cl.create_some_context(interactive=False)
    q = cl.CommandQueue(ctx)
    sessions = {k: rtcl.Session(SCENE, *o) for k, o in (("fixed", FIXED), ("tiny", TINY))}
    refs = {k: render(s, ctx, q)[0] for k, s in sessions.items()}  # kernel builds
    npix = {"fixed": 320 * 240, "tiny": 64 * 48}
    stack = contextlib.ExitStack()
    clients = {}
    with stack:
        for name, n, env in CONFIGS:
            kw = {"env": env} if env else {}
            t, cluster = timed(lambda: stack.enter_context(LocalCluster(
                n_workers=n, processes=True, threads_per_worker=1, dashboard_address=":0", silence_logs=40, **kw)))
            c = stack.enter_context(Client(cluster))
            c.wait_for_workers(n)
            t2, (img, info) = timed(lambda: farm.render(SCENE, *FIXED, client=c, tile_pixels=npix["fixed"] // 8,
                                                        passes=1, return_info=True))
            assert same_bits(img, refs["fixed"])
            res[name] = {"cluster_start_s": t, "first_render_s": t2, "first_render_build_s": info["build_seconds"],
                         "fixed_runs": [], "tiny_runs": {n: [] for n in TASK_COUNTS}}
            for ntasks in TASK_COUNTS:  # warm: every worker has the tiny scene's session and kernel
                farm.render(SCENE, *TINY, client=c, tile_pixels=-(-npix["tiny"] // ntasks), passes=1)
            clients[name] = c
        res["local"] = {"fixed_runs": [], "tiny_runs": []}
        for _ in range(runs):
            res["local"]["fixed_runs"].append(timed(lambda: render(sessions["fixed"], ctx, q))[0])
            res["local"]["tiny_runs"].append(timed(lambda: render(sessions["tiny"], ctx, q))[0])
            for name, c in clients.items():
                t, (img, info) = timed(lambda: farm.render(SCENE, *FIXED, client=c, tile_pixels=npix["fixed"] // 8,
                                                           passes=1, return_info=True))
                assert same_bits(img, refs["fixed"]) and info["tasks"] == 8
                res[name]["fixed_runs"].append(t)
                for ntasks in TASK_COUNTS:
                    t, (img, info) = timed(lambda: farm.render(SCENE, *TINY, client=c, passes=1, return_info=True,
                                                               tile_pixels=-(-npix["tiny"] // ntasks)))
                    assert same_bits(img, refs["tiny"]) and info["tasks"] == ntasks
                    res[name]["tiny_runs"][ntasks].append(t)
    for s in sessions.values():
        s.close()
    med = statistics.median
    res["local"]["fixed_s"] = med(res["local"]["fixed_runs"])
    res["local"]["tiny_s"] = med(res["local"]["tiny_runs"])
    for name, _, _ in CONFIGS:
        r = res[name]
        r["fixed_s"] = med(r["fixed_runs"])
        r["tiny_s"] = {n: med(v) for n, v in r["tiny_runs"].items()}
        slope, intercept = np.polyfit(np.array(TASK_COUNTS, float), [r["tiny_s"][n] for n in TASK_COUNTS], 1)
        r["per_task_overhead_s"], r["fixed_cost_s"] = float(slope), float(intercept)
    res["load_after"] = os.getloadavg()
    return res


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()
    res = run_all(a.runs)
    print(f"fixed render: showcase.ray {' '.join(FIXED)} (8 tasks); medians of {a.runs}; "
          f"load average {res['load_before'][0]:.1f} before, {res['load_after'][0]:.1f} after\n")
    print("| run | cluster start s | first render s | render s | speed-up vs 1 worker |")
    print("|---|---|---|---|---|")
    print(f"| one process (renderer.render) | - | - | {res['local']['fixed_s']:.3f} | - |")
    one = res["1 worker"]["fixed_s"]
    for name in ("1 worker", "2 workers", "2 workers, 1 core each"):
        r = res[name]
        print(f"| {name} | {r['cluster_start_s']:.2f} | {r['first_render_s']:.2f} | {r['fixed_s']:.3f} | "
              f"{one / r['fixed_s']:.2f} |")
    print(f"\ntiny render {' '.join(TINY)}: one process {res['local']['tiny_s'] * 1e3:.1f} ms\n")
    print("| run | " + " | ".join(f"{n} tasks s" for n in TASK_COUNTS) + " | overhead per task ms | fixed cost ms |")
    print("|---|" + "---|" * len(TASK_COUNTS) + "---|---|")
    for name in ("1 worker", "2 workers", "2 workers, 1 core each"):
        r = res[name]
        print(f"| {name} | " + " | ".join(f"{r['tiny_s'][n]:.3f}" for n in TASK_COUNTS)
              + f" | {r['per_task_overhead_s'] * 1e3:.2f} | {r['fixed_cost_s'] * 1e3:.1f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(res, f, indent=1, default=str)


if __name__ == "__main__":
    main()
