#!/usr/bin/env python3
"""RAY scenes of N primitives for the acceleration benchmark (issue 3).

    bench/gen_scenes.py spheres 10000 out.ray [--seed S]
    bench/gen_scenes.py soup 1000000 out.ray
    bench/gen_scenes.py stadium 100000 out.ray

Generators (every scene has a camera and one point light, so a render with
shadows casts one shadow ray per visible point):

  spheres  N spheres scattered uniformly in the cube [-1, 1]^3 at constant
           density: radius 0.5 * N^(-1/3), so the volume they fill (about 6.5%)
           and the picture's look do not depend on N.
  soup     N triangles, uniformly scattered in the same cube, each a random
           triangle of edge about 1.2 * N^(-1/3) (constant density again).
  stadium  "teapot in a stadium": a few large objects (a ground plane of two
           triangles 2000 units wide, four stand boxes around it and a big
           sphere) and N - 7 tiny spheres and triangles in a cluster of size
           1 near the centre, which the camera looks at from close by; the
           large objects fill the background.

Only the standard library is used; 1M primitives write in a few seconds.
"""
import argparse
import math
import random

HEADER = """#version HMCCS155FALL2005
#camera {eye} {dir} 0 0 1 {angle}
#background 0.08 0.09 0.12
#ambient 0.2 0.2 0.2
#light_point -- 1 1 1  {light}  1 0 0
#material -n red -- 0.3 0.05 0.05  0.8 0.15 0.1  0.3 0.3 0.3  0 0 0  0.4 0 1
#material -n grey -- 0.2 0.2 0.2  0.6 0.6 0.6  0.1 0.1 0.1  0 0 0  0.2 0 1
#material -n blue -- 0.05 0.05 0.3  0.1 0.2 0.8  0.3 0.3 0.3  0 0 0  0.5 0 1
"""


def _v(*xs):
    return " ".join(f"{x:.6g}" for x in xs)


def header(eye, look_at, angle, light):
    d = [look_at[i] - eye[i] for i in range(3)]
    return HEADER.format(eye=_v(*eye), dir=_v(*d), angle=_v(angle), light=_v(*light))


def spheres(n, rng):
    r = 0.5 * n ** (-1.0 / 3.0)
    yield header((2.6, -3.4, 2.0), (0, 0, 0), 28, (3, -2, 4))
    mats = ("red", "grey", "blue")
    for i in range(n):
        x, y, z = (rng.uniform(-1, 1) for _ in range(3))
        yield f"#sphere -m {mats[i % 3]} -- {_v(x, y, z, r)}\n"


def _triangle(rng, c, size, mat):
    pts = []
    for _ in range(3):
        pts += [c[k] + rng.uniform(-0.5, 0.5) * size for k in range(3)]
    return f"#triangle -m {mat} -- {_v(*pts)}\n"


def soup(n, rng):
    size = 1.2 * n ** (-1.0 / 3.0)
    yield header((2.6, -3.4, 2.0), (0, 0, 0), 28, (3, -2, 4))
    mats = ("red", "grey", "blue")
    for i in range(n):
        c = [rng.uniform(-1, 1) for _ in range(3)]
        yield _triangle(rng, c, size, mats[i % 3])


def stadium(n, rng):
    # the cluster: a unit cube around (0, 0, 0.5), seen from 3 units away
    yield header((1.6, -2.4, 1.4), (0, 0, 0.4), 30, (40, -60, 80))
    W = 1000.0
    yield f"#triangle -m grey -- {_v(-W, -W, 0, W, -W, 0, W, W, 0)}\n"
    yield f"#triangle -m grey -- {_v(-W, -W, 0, W, W, 0, -W, W, 0)}\n"
    for cx, cy, sx, sy in ((0, 300, 600, 40), (0, -300, 600, 40), (300, 0, 40, 600), (-300, 0, 40, 600)):
        yield f"#box -m blue -- {_v(cx, cy, 20, sx, sy, 40)}\n"
    yield f"#sphere -m red -- {_v(-120, 200, 60, 60)}\n"
    m = max(0, n - 7)
    r = 0.3 * max(m, 1) ** (-1.0 / 3.0)
    for i in range(m):
        c = (rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), rng.uniform(0.0, 1.0))
        if i % 2:
            yield f"#sphere -m red -- {_v(c[0], c[1], c[2], r)}\n"
        else:
            yield _triangle(rng, c, 2.5 * r, "grey")


GENERATORS = {"spheres": spheres, "soup": soup, "stadium": stadium}


def write(kind, n, path, seed=1):
    rng = random.Random(seed * 1000003 + n)
    with open(path, "w") as f:
        buf = []
        for line in GENERATORS[kind](n, rng):
            buf.append(line)
            if len(buf) >= 65536:
                f.write("".join(buf))
                buf.clear()
        f.write("".join(buf))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("kind", choices=sorted(GENERATORS))
    ap.add_argument("n", type=int)
    ap.add_argument("out")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    if not 1 <= a.n <= 10_000_000:
        ap.error("n must be in 1 .. 10,000,000")
    write(a.kind, a.n, a.out, a.seed)


if __name__ == "__main__":
    main()
