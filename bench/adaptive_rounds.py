#!/usr/bin/env python3
"""Adaptive sampling with two rt builds side by side (e.g. this checkout against an earlier
commit's rules): rays cast, a cost the machine's load does not change, and the RMSE against a
converged render, at --target-error 0.04, 0.02, 0.01 (cap -j 256), beside uniform -j 4, 8, 16.

    # a second build, of another commit:
    git worktree add /tmp/other COMMIT
    cmake -S /tmp/other -B /tmp/other/build -DCMAKE_BUILD_TYPE=Release && cmake --build /tmp/other/build --target rt
    PYTHONPATH=python .venv/bin/python bench/adaptive_rounds.py --other /tmp/other/build/rt [--size 160 120]

Every render: -h 1 -k and the scene's bench/scenes.py depth; the reference -j 256 with
another seed, by this checkout's build/rt. bench/adaptive_report.md interpolates, per scene,
the rays each build needs to reach uniform -j 16's RMSE between its two nearest targets.
"""
import argparse
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
import scenes as B  # noqa: E402
from rtutil import read_pfm  # noqa: E402

EXTRA = [("maps", HERE.parent / "scenes" / "maps.ray", ("-r", "3"))]


def render(rt, scene, opts, out):
    r = subprocess.run([str(rt), "-I", "-Q", "-s", str(scene), "-d", str(out), "--stats", *opts],
                       capture_output=True, text=True, check=True)
    rays = next(int(ln.split()[3]) for ln in r.stderr.splitlines() if "rays cast" in ln)
    return np.clip(read_pfm(out), 0, 1), rays


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--other", required=True, help="the second build's rt binary")
    ap.add_argument("--size", type=int, nargs=2, default=(160, 120))
    a = ap.parse_args(argv)
    rt = B.rt_binary()
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "o.pfm"
        for name, scene, opts in B.available() + EXTRA:
            depth = list(opts[opts.index("-r"):opts.index("-r") + 2])
            base = ["-z", str(a.size[0]), str(a.size[1]), *depth, "-h", "1", "-k"]
            ref, _ = render(rt, scene, base + ["-j", "256", "--seed", "99"], out)
            for tag, binary in (("this", rt), ("other", a.other)):
                for e in ("0.04", "0.02", "0.01"):
                    img, rays = render(binary, scene, base + ["-j", "256", "--target-error", e], out)
                    print(f"{name:24s} {tag:5s} E {e:5s}: rays {rays / 1e6:6.2f}M rmse "
                          f"{np.sqrt(np.mean((img - ref) ** 2)):.5f}", flush=True)
            for j in ("4", "8", "16"):
                img, rays = render(rt, scene, base + ["-j", j], out)
                print(f"{name:24s} uniform -j {j:2s}: rays {rays / 1e6:6.2f}M rmse {np.sqrt(np.mean((img - ref) ** 2)):.5f}",
                      flush=True)


if __name__ == "__main__":
    main()
