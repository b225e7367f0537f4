#!/usr/bin/env python3
"""The realistic-scene suite: five scenes of at least 300 primitives, each
with shadows and reflection or refraction, written to a folder.

    bench/suite_scenes.py OUTDIR        writes OUTDIR/<name>.ray for each scene

  showcase    scenes/showcase.ray as it is (maps, CSG, glass), copied
  spheres2k   2000 reflective spheres on a mirror-ish floor, two point lights
  mesh100k    a closed mesh of 100,352 triangles (a sphere displaced by a
              product of sines, latitude-longitude grid with fans at the
              poles), a mirror behind it, two point lights
  spheres100k 100,000 spheres scattered in a cube (gen_scenes.py spheres:
              specular materials, a point light), on a floor
  csg400      400 CSG objects on a floor: dice (box intersection sphere minus
              a sphere) and glass lenses (intersection of two spheres)

SUITE gives each scene's render options (size, depth). Only the standard
library is used; the scenes are the same every run (fixed seeds).
"""
import math
import pathlib
import random
import shutil
import sys

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

import gen_scenes  # noqa: E402

# name -> rt options (the POV-Ray conversion takes the same)
SUITE = {
    "showcase": ("-z", "640", "480", "-r", "4"),
    "spheres2k": ("-z", "640", "480", "-r", "2"),
    "mesh100k": ("-z", "640", "480", "-r", "2"),
    "spheres100k": ("-z", "640", "480", "-r", "2"),
    "csg400": ("-z", "640", "480", "-r", "4"),
}


def _v(*xs):
    return " ".join(f"{x:.6g}" for x in xs)


def spheres2k(f):
    f.write("#version HMCCS155FALL2005\n"
            "#camera 0 -30 14   0 30 -14   0 0 1   26\n"
            "#background 0.1 0.12 0.16\n#ambient 0.15 0.15 0.15\n"
            "#light_point -- 0.8 0.8 0.75   -15 -20 30   1 0 0\n"
            "#light_point -- 0.4 0.4 0.5   20 -5 18   1 0 0\n"
            "#material -n floor -- 0.2 0.2 0.2  0.5 0.5 0.5  0.3 0.3 0.3  0 0 0  0.3 0 1\n")
    rng = random.Random(2000)
    for k in range(6):
        c = [rng.uniform(0.2, 0.9) for _ in range(3)]
        f.write(f"#material -n m{k} -- {_v(*(0.2 * x for x in c))}  {_v(*c)}  0.6 0.6 0.6  0 0 0  0.8 0 1\n")
    f.write("#triangle -m floor -- -40 -40 0   40 -40 0   40 40 0\n"
            "#triangle -m floor -- -40 -40 0   40 40 0   -40 40 0\n")
    n = 0
    for i in range(50):
        for j in range(40):
            x, y = -24.5 + i, -19.5 + j
            r = 0.3 + 0.15 * rng.random()
            f.write(f"#sphere -m m{n % 6} -- {_v(x, y, r, r)}\n")
            n += 1
    assert n == 2000


def mesh100k(f, nlat=225, nlon=224):
    f.write("#version HMCCS155FALL2005\n"
            "#camera 3.2 -4.2 1.6   -3.2 4.2 -1.6   0 0 1   24\n"
            "#background 0.08 0.09 0.12\n#ambient 0.15 0.15 0.15\n"
            "#light_point -- 0.8 0.75 0.7   4 -3 5   1 0 0\n"
            "#light_point -- 0.35 0.4 0.5   -4 -4 2   1 0 0\n"
            "#material -n clay -- 0.25 0.15 0.1  0.8 0.5 0.35  0.2 0.2 0.2  0 0 0  0.3 0 1\n"
            "#material -n mirror -- 0 0 0  0.05 0.05 0.05  0.9 0.9 0.9  0 0 0  1 0 1\n"
            "#material -n floor -- 0.2 0.2 0.2  0.55 0.55 0.55  0 0 0  0 0 0  0 0 1\n")
    # floor and a mirror behind the mesh
    f.write("#triangle -m floor -- -10 -10 -1.3   10 -10 -1.3   10 10 -1.3\n"
            "#triangle -m floor -- -10 -10 -1.3   10 10 -1.3   -10 10 -1.3\n"
            "#triangle -m mirror -- -3 2.2 -1.3   3 2.2 -1.3   3 2.2 2.5\n"
            "#triangle -m mirror -- -3 2.2 -1.3   3 2.2 2.5   -3 2.2 2.5\n")

    def point(i, j):  # i: 0 (north pole) .. nlat (south pole)
        th = math.pi * i / nlat
        ph = 2 * math.pi * (j % nlon) / nlon
        r = 1 + 0.08 * math.sin(6 * th) * math.sin(5 * ph) + 0.03 * math.sin(17 * th + 3 * ph)
        return (r * math.sin(th) * math.cos(ph), r * math.sin(th) * math.sin(ph), r * math.cos(th))

    tri = 0
    for i in range(nlat):
        for j in range(nlon):
            a, b = point(i, j), point(i, j + 1)
            c, d = point(i + 1, j), point(i + 1, j + 1)
            if i > 0:  # not the north fan
                f.write(f"#triangle -m clay -- {_v(*a)}  {_v(*c)}  {_v(*b)}\n")
                tri += 1
            if i < nlat - 1:
                f.write(f"#triangle -m clay -- {_v(*b)}  {_v(*c)}  {_v(*d)}\n")
                tri += 1
    assert tri == 2 * nlon * (nlat - 1), tri


def spheres100k(f):
    for line in gen_scenes.spheres(100000, random.Random(1)):
        f.write(line)
    f.write("#light_point -- 0.4 0.4 0.45  -3 -2 2  1 0 0\n"
            "#material -n ground -- 0.2 0.2 0.2  0.5 0.5 0.5  0.2 0.2 0.2  0 0 0  0.2 0 1\n"
            "#triangle -m ground -- -6 -6 -1.05   6 -6 -1.05   6 6 -1.05\n"
            "#triangle -m ground -- -6 -6 -1.05   6 6 -1.05   -6 6 -1.05\n")


def csg400(f):
    f.write("#version HMCCS155FALL2005\n"
            "#camera 0 -26 16   0 26 -16   0 0 1   28\n"
            "#background 0.15 0.18 0.24\n#ambient 0.2 0.2 0.2\n"
            "#light_point -- 0.8 0.8 0.75   -12 -18 25   1 0 0\n"
            "#light_point -- 0.3 0.3 0.35   15 -10 12   1 0 0\n"
            "#material -n ivory -- 0.3 0.29 0.27  0.85 0.82 0.75  0.35 0.35 0.35  0 0 0  0.6 0 1\n"
            "#material -n red -- 0.25 0.03 0.02  0.8 0.12 0.08  0.3 0.3 0.3  0 0 0  0.5 0 1\n"
            "#material -n glass -- 0 0 0  0.9 0.95 1  0.12 0.12 0.12  0 0 0  0.9 0.88 1.5\n"
            "#material -n floor -- 0.2 0.2 0.2  0.6 0.6 0.58  0.2 0.2 0.2  0 0 0  0.2 0 1\n"
            "#triangle -m floor -- -30 -30 0   30 -30 0   30 30 0\n"
            "#triangle -m floor -- -30 -30 0   30 30 0   -30 30 0\n")
    for i in range(20):
        for j in range(20):
            x, y = -19 + 2 * i, -19 + 2 * j
            if (i + j) % 2 == 0:  # a die: (box n sphere) - sphere
                f.write("#csg_begin -o difference --\n  #csg_begin -o intersection --\n"
                        f"    #box -m ivory -- {_v(x, y, 0.6)}  1.2 1.2 1.2\n"
                        f"    #sphere -m ivory -- {_v(x, y, 0.6, 0.82)}\n  #csg_end\n"
                        f"  #sphere -m red -- {_v(x + 0.3, y - 0.3, 1.15, 0.35)}\n#csg_end\n")
            else:  # a lens: two spheres' intersection, refractive
                f.write("#csg_begin -o intersection --\n"
                        f"  #sphere -m glass -- {_v(x, y, 0.2, 0.8)}\n"
                        f"  #sphere -m glass -- {_v(x, y, 1.2, 0.8)}\n#csg_end\n")


def write_all(out):
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "scenes" / "showcase.ray", out / "showcase.ray")
    if (ROOT / "scenes" / "textures").is_dir():
        shutil.copytree(ROOT / "scenes" / "textures", out / "textures", dirs_exist_ok=True)
    if (ROOT / "scenes" / "parts").is_dir():
        shutil.copytree(ROOT / "scenes" / "parts", out / "parts", dirs_exist_ok=True)
    for name, fn in (("spheres2k", spheres2k), ("mesh100k", mesh100k), ("spheres100k", spheres100k),
                     ("csg400", csg400)):
        with open(out / f"{name}.ray", "w") as f:
            fn(f)
    return {name: out / f"{name}.ray" for name in SUITE}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        sys.exit(2)
    for name, path in write_all(sys.argv[1]).items():
        print(path)
