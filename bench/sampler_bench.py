#!/usr/bin/env python3
"""Sampler benchmark (issue 4): error against samples for --sampler random
and --sampler stratified, at equal cost, to choose the default.

    .venv/bin/python bench/sampler_bench.py                # ~4 min on 2 CPU cores (PoCL)
    .venv/bin/python bench/sampler_bench.py --quick        # fewer seeds and N, ~1 min
    .venv/bin/python bench/sampler_bench.py --json bench/sampler_results.json

Cases (each scene written to a temporary directory; rtcl renders through
pyopencl on the first OpenCL device, or RT_CL_DEVICE):
  jitter   an emissive half-plane with a slanted edge, 48x48, -j N; the
           reference is the exact covered fraction of every pixel
  soft     a floor under a point light of radius 0.6 with a sphere and a
           raised slab as occluders, 64x48, -h N (-j 1: pixel centres);
           reference -h 4096 stratified
  dof      three spheres and a chequered floor, #focal_blur 8 0.3, 64x48,
           -f N (-j 1); reference -f 4096 stratified
  scene    scenes/sampling.ray (soft shadows, DOF, glass, -r 2 -k), 96x72,
           -f N -h 4; reference -f 1024 -h 4 stratified
For each case, sampler and N, the error is the RMS over all pixels and
channels of (image - reference), pooled over --seeds seeds (--seed 1..S; the
references use seed 1000). Both samplers cast exactly the same rays for the
same N, so equal N is equal cost; the benchmark also times the largest-N
render per sampler (best of 3) to show it. The slope is the least-squares fit of log(RMS) on log(N).
"""
import argparse
import json
import math
import os
import pathlib
import platform
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "python"))
os.environ.setdefault("POCL_WORK_GROUP_SPECIALIZATION", "0")

import pyopencl as cl  # noqa: E402

import rtcl  # noqa: E402
from rtcl.renderer import render  # noqa: E402

HEADER = "#version HMCCS155FALL2002\n"


def f3(v):
    return " ".join(repr(float(x)) for x in v)


def edge_case(tmp):
    """Slanted edge through a 48x48 image; returns (path, exact coverage)."""
    W = H = 48
    half, zc = 20.0, 5.0
    D = 0.5 * H / math.tan(math.radians(half))
    p0, p1 = np.array([3.3, 45.1]), np.array([44.2, 2.7])
    t = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([t[1], -t[0]])

    def world(p):
        return ((p[0] - W / 2) * zc / D, (H / 2 - p[1]) * zc / D, 0.0)

    body = (f"#camera 0 0 {zc}  0 0 -1  0 1 0  {half}\n#background 0 0 0\n#ambient 0 0 0\n"
            "#material -n e -- 0 0 0  0 0 0  0 0 0  1 1 1  0 0 1\n"
            f"#triangle -m e -- {f3(world(p0 - 1000 * t))}  {f3(world(p0 + 1000 * t))}  {f3(world(p0 + 1000 * n))}\n")
    path = tmp / "edge.ray"
    path.write_text(HEADER + body + "#rayfile_end\n")
    cov = np.zeros((H, W))
    for py in range(H):
        for px in range(W):
            poly = [(px, py), (px + 1, py), (px + 1, py + 1), (px, py + 1)]
            f = [float(np.dot(n, np.subtract(q, p0))) for q in poly]
            out = []
            for i in range(4):
                q, r, fq, fr = poly[i], poly[(i + 1) % 4], f[i], f[(i + 1) % 4]
                if fq >= 0:
                    out.append(q)
                if (fq >= 0) != (fr >= 0):
                    s = fq / (fq - fr)
                    out.append((q[0] + s * (r[0] - q[0]), q[1] + s * (r[1] - q[1])))
            a = sum(out[i][0] * out[(i + 1) % len(out)][1] - out[(i + 1) % len(out)][0] * out[i][1]
                    for i in range(len(out)))
            cov[py, px] = abs(a) / 2
    return path, np.repeat(cov[..., None], 3, -1), (W, H)


def soft_case(tmp):
    body = ("#camera 0 -7 4  0 7 -4  0 0 1  22\n#background 0 0 0\n#ambient 0 0 0\n"
            "#light_point -r 0.6 -- 1 1 1  -2 1 5  1 0 0\n"
            "#material -n w -- 0 0 0  0.8 0.8 0.8  0 0 0  0 0 0  0 0 1\n"
            "#triangle -m w -- -10 -10 0  10 -10 0  10 10 0\n#triangle -m w -- -10 -10 0  10 10 0  -10 10 0\n"
            "#sphere -m w -- 0.6 -0.5 0.9  0.6\n#box -m w -- -0.8 1.2 1.6  1.2 1.2 0.1\n")
    path = tmp / "soft.ray"
    path.write_text(HEADER + body + "#rayfile_end\n")
    return path, (64, 48)


def dof_case(tmp):
    tiles = []
    for i in range(-5, 5):
        for j in range(-4, 14):
            m = "a" if (i + j) % 2 == 0 else "b"
            tiles.append(f"#triangle -m {m} -- {i} {j} 0  {i + 1} {j} 0  {i + 1} {j + 1} 0\n"
                         f"#triangle -m {m} -- {i} {j} 0  {i + 1} {j + 1} 0  {i} {j + 1} 0\n")
    body = ("#camera 0 -6 1.5  0 1 -0.15  0 0 1  22\n#focal_blur 8 0.3\n#background 0.1 0.1 0.2\n#ambient 0.3 0.3 0.3\n"
            "#light_dir -- 0.7 0.7 0.7  0.3 0.5 -1\n"
            "#material -n a -- 0.9 0.9 0.9  0.6 0.6 0.6  0 0 0  0 0 0  0 0 1\n"
            "#material -n b -- 0.1 0.1 0.1  0.1 0.1 0.1  0 0 0  0 0 0  0 0 1\n"
            "#material -n r -- 0.8 0.2 0.1  0.8 0.2 0.1  0 0 0  0 0 0  0 0 1\n"
            "#sphere -m r -- -0.8 -2.5 0.4  0.4\n#sphere -m r -- 0.3 1.9 0.6  0.6\n#sphere -m r -- 1.5 8 1  1\n"
            + "".join(tiles))
    path = tmp / "dof.ray"
    path.write_text(HEADER + body + "#rayfile_end\n")
    return path, (64, 48)


class Bench:
    def __init__(self):
        self.ctx = cl.create_some_context(interactive=False)
        self.queue = cl.CommandQueue(self.ctx)
        self.device = self.ctx.devices[0].name

    def render(self, path, size, *opts):
        with rtcl.Session(path, "-z", size[0], size[1], *opts) as s:
            assert not s.warnings, s.warnings
            img, _ = render(s, self.ctx, self.queue)
        return img.astype(np.float64)

    def timed(self, path, size, *opts, repeat=3):
        self.render(path, size, *opts)  # build
        best = math.inf
        for _ in range(repeat):
            t = time.perf_counter()
            self.render(path, size, *opts)
            best = min(best, time.perf_counter() - t)
        return best


def run_case(b, name, path, size, flag, Ns, seeds, ref, extra=()):
    rows = {}
    for sampler in ("random", "stratified"):
        errs = []
        for N in Ns:
            mse = [np.mean((b.render(path, size, *extra, flag, N, "--sampler", sampler, "--seed", s) - ref) ** 2)
                   for s in seeds]
            errs.append(math.sqrt(float(np.mean(mse))))
        slope = float(np.polyfit(np.log(Ns), np.log(errs), 1)[0])
        rows[sampler] = {"rms": errs, "slope": slope}
    mid = Ns[-1]
    times = {smp: b.timed(path, size, *extra, flag, mid, "--sampler", smp) for smp in ("random", "stratified")}
    print(f"\n## {name} ({flag} N, {size[0]}x{size[1]})\n")
    print("| N | random RMS | stratified RMS | random / stratified | random N for the same error |")
    print("|---:|---:|---:|---:|---:|")
    for i, N in enumerate(Ns):
        r, s = rows["random"]["rms"][i], rows["stratified"]["rms"][i]
        print(f"| {N} | {r:.5f} | {s:.5f} | {r / s:.2f} | {N * (r / s) ** 2:.0f} |")
    print(f"\nslope of log RMS on log N: random {rows['random']['slope']:.3f}, "
          f"stratified {rows['stratified']['slope']:.3f}")
    print(f"render time at N = {mid} (best of 3): random {times['random'] * 1e3:.1f} ms, "
          f"stratified {times['stratified'] * 1e3:.1f} ms")
    return {"flag": flag, "size": size, "N": Ns, "seeds": len(seeds), "extra": list(extra), **rows,
            "time_s": times, "time_N": mid}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 seeds, fewer N")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()
    seeds = range(1, (2 if args.quick else args.seeds) + 1)
    Ns = [4, 16, 64] if args.quick else [4, 8, 16, 32, 64, 128, 256]
    b = Bench()
    print(f"device: {b.device}; host: {platform.machine()}, {os.cpu_count()} CPUs; seeds {len(seeds)}")
    res = {"device": b.device, "cases": {}}
    with tempfile.TemporaryDirectory() as d:
        tmp = pathlib.Path(d)
        path, cov, size = edge_case(tmp)
        ref_err = math.sqrt(float(np.mean((b.render(path, size, "-j", 4096, "--seed", 1000) - cov) ** 2)))
        print(f"jitter reference: exact coverage (a 4096-sample stratified render is {ref_err:.1e} RMS from it)")
        res["cases"]["jitter"] = run_case(b, "jitter: slanted edge", path, size, "-j", Ns, seeds, cov)

        path, size = soft_case(tmp)
        ref = b.render(path, size, "-h", 4096, "--sampler", "stratified", "--seed", 1000)
        res["cases"]["soft"] = run_case(b, "soft shadows: penumbrae of a sphere and a slab", path, size, "-h", Ns,
                                        seeds, ref)

        path, size = dof_case(tmp)
        ref = b.render(path, size, "-f", 4096, "--sampler", "stratified", "--seed", 1000)
        res["cases"]["dof"] = run_case(b, "depth of field: spheres and chequer", path, size, "-f", Ns, seeds, ref)

        path, size = ROOT / "scenes" / "sampling.ray", (96, 72)
        extra = ("-r", 2, "-k", "-h", 4)
        sNs = [4, 16, 64]
        ref = b.render(path, size, *extra, "-f", 1024, "--sampler", "stratified", "--seed", 1000)
        res["cases"]["scene"] = run_case(b, "scenes/sampling.ray (-f N -h 4 -r 2 -k)", path, size, "-f", sNs,
                                         seeds[:3], ref, extra)
    if args.json:
        pathlib.Path(args.json).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
