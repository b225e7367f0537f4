"""Maps on every primitive against float64 numpy references of the lookup
(tests/maps_ref.py, written from extensions.md 4 and 8.5): texture colour
(images and procedural patterns), cutout hole patterns (for camera,
shadow and reflected rays), transparency level and coloured shadows (-k),
image and procedural bump maps (-b).

Each scene is set up so that its radiance is a closed-form function of the
map at the hit (ambient-only scenes: E = CA * T; one directional light and
no ambient: E = CD * L * max(0, N'.L), ...). Pixels are compared where the
3x3 neighbourhood agrees on everything discrete in the reference (object,
face, hole or not, texel cell for bump maps), since a float32 hit can
legitimately flip there.

Tolerances: the rendered value comes from float32 hit points (relative
errors ~1e-6 of the scene size ~5) through uv (angles: ~1e-6) into
bilinear lookups whose slope is at most W ~ 8 colour units per unit of u:
~1e-4 at worst; procedural patterns carry the noise's float32 error (~1e-6,
see test_noise.py) through gradients of slope <= 5. So TOL = 2e-3 absolute,
an order of magnitude above those estimates and still 1/2 of an 8-bit
level. Bump maps: the perturbed normal has the same error sources; the
shading is N'.L: TOL as well.
"""
import math
import os

import numpy as np
import pytest

import maps_ref as mr
import reference as ref
import rtcl
from rtcl.renderer import render

TOL = 2e-3
RNG = np.random.default_rng(2024)


def _render(path, W, H, *opts, ctx, queue):
    with rtcl.Session(path, "-z", W, H, *opts) as s:
        assert not s.warnings, s.warnings
        img, stats = render(s, ctx, queue)
        defines = s.defines
    assert stats[:, 6].sum() == 0 and stats[:, 7].sum() == 0  # no stack overflow, no loop limit
    return img.reshape(-1, 3).astype(np.float64), defines


def _compare(img, want, ok, what, tol=TOL):
    """max |img - want| over the pixels `ok` < tol; RT_MAPS_STATS=1 (pytest -s) prints it."""
    err = np.abs(img - want).max(axis=1)
    worst = err[ok].max()
    if os.environ.get("RT_MAPS_STATS"):
        print(f"{what}: {ok.sum()} pixels compared, worst error {worst:.2e} (tolerance {tol:.0e})")
    assert worst < tol, (what, worst, int(np.argmax(np.where(ok, err, 0))))


def _M(*ops):
    m = np.eye(4)
    for op in ops:
        m = m @ {"translate": ref.translate, "rotate": ref.rotate, "scale": ref.scale}[op[0]](*op[1:])
    return m


def _group(ops, body):
    head = " ".join(f"#{op[0]} " + " ".join(map(repr, map(float, op[1:]))) for op in ops)
    return f"#group_begin -- {head}\n  {body}\n#group_end"


def _shape(kind, o, mat, flags):
    def n(*xs):
        return " ".join(repr(float(v)) for x in xs for v in np.ravel(x))

    if kind == "sphere":
        data = n(o["center"], o["radius"])
    elif kind == "box":
        data = n(o["center"], o["size"])
    elif kind == "torus":
        data = n(o["center"], o["R"], o["r"])
    elif kind == "cylinder":
        data = n(o["base"], o["radius"], o["length"])
    elif kind == "cone":
        data = n(o["base"], o["radius"], o["height"])
    elif kind == "triangle":
        uv = o.get("uv")
        data = "  ".join(n(v, *(uv[i] if uv else ())) for i, v in enumerate(o["v"]))
    if o.get("closed"):
        flags += " -c"
    return f"#{kind} -m {mat} {flags} -- {data}"


def _write_scene(path, head, objs, extra=""):
    """objs: list of (Obj, material, shape flags, group ops)."""
    lines = ["#version HMCCS155FALL2005", head]
    for ob, mat, flags, ops in objs:
        lines.append(_group(ops, _shape(ob.kind, ob.o, mat, flags)))
    lines.append(extra)
    lines.append("#rayfile_end")
    path.write_text("\n".join(lines) + "\n")


# the six primitives (and triangles with u v), each in a transforming group
def _prims(cut=False, uv=True):
    """[(kind, data, group ops)] laid out on a 5 x 2 grid around the origin (z = 0 plane). The first
    triangle has the default u v: written out when the shape's flags need u v in the file (-t, -u)."""
    col = [-4.4, -2.2, 0.0, 2.2, 4.4]
    return [
        ("sphere", {"center": (0.1, 0, 0), "radius": 0.9}, [("translate", col[0], 1.3, 0), ("rotate", 40, 1, 1, 0)]),
        ("box", {"center": (0, 0, 0), "size": (1.3, 1.0, 1.2)},
         [("translate", col[1], 1.3, 0), ("rotate", 35, 1, 2, 0.5)]),
        ("torus", {"center": (0, 0, 0), "R": 0.65, "r": 0.3}, [("translate", col[2], 1.3, 0), ("rotate", 55, 1, 0, 0)]),
        ("cylinder", {"base": (0, 0, -0.6), "radius": 0.55, "length": 1.2, "closed": True},
         [("translate", col[3], 1.3, 0), ("rotate", 50, 1, 0.3, 0)]),
        ("cone", {"base": (0, 0, -0.6), "radius": 0.7, "height": 1.3, "closed": True},
         [("translate", col[4], 1.3, 0), ("rotate", -60 if not cut else 120, 1, 0.2, 0)]),
        ("triangle", dict({"v": ((-0.8, -0.7, 0), (0.8, -0.7, 0), (0, 0.9, 0.3))},
                          **({"uv": ((0, 0), (1, 0), (0, 1))} if uv else {})),
         [("translate", col[0], -1.3, 0), ("rotate", 20, 0, 1, 0)]),
        ("triangle", {"v": ((-0.8, -0.8, 0), (0.9, -0.6, 0), (-0.2, 0.9, 0.2)),
                      "uv": ((0.1, 1.9), (2.2, 1.5), (-0.4, -0.3))}, [("translate", col[1], -1.3, 0)]),
    ]


CAMERA = "#camera 0 0 10  0 0 -1  0 1 0  16"
CAM = ((0, 0, 10), (0, 0, -1), (0, 1, 0), 16)


def _pixel_rays(W, H):
    return mr.camera_rays(*CAM, W, H)


# -- texture colour -------------------------------------------------------------------------------

GRAD = [(0, 0.1, 0.2, 0.9), (0.4, 0.9, 0.8, 0.1), (0.4, 0.2, 0.9, 0.3), (1.2, 1, 1, 1)]
PAT = dict(octaves=3, persistence=0.6, scale=1.7, offset=0.3, f=lambda x: np.abs(x) * 2 - 0.3)
PAT_FLAGS = "-p -po 3 -pp 0.6 -ps 1.7 -pa 0.3 -pf abs(x)*2-0.3 -pg g"
GRAD_TEXT = "#grad_begin -n g -- " + "  ".join(" ".join(map(str, k)) for k in GRAD) + " #grad_end"


def _pattern_color(po):
    return mr.gradient(GRAD, mr.pattern_value(po, **PAT))


def test_texture_colour_on_every_primitive(tmp_path, cl_context, cl_queue):
    """Ambient-only (E = CA * T * IA with CA = IA = 1): the image is the map colour at each hit.
    Image maps on the six primitives (triangles with and without u v) under rotations, and a
    procedural pattern on a non-uniformly scaled sphere and a rotated triangle (object space)."""
    tex = mr.write_ppm(tmp_path / "tex.ppm", RNG.uniform(0, 1, (4, 5, 3)))
    objs = []
    for kind, o, ops in _prims():
        objs.append((mr.Obj(kind, o, _M(*ops), "image"), "img", "-t", ops))
    ops = [("translate", 2.2, -1.3, 0), ("rotate", 30, 0, 0, 1), ("scale", 1.2, 0.8, 1)]
    objs.append((mr.Obj("sphere", {"center": (0, 0, 0), "radius": 0.8}, _M(*ops), "pattern"), "pat", "-t", ops))
    ops = [("translate", 4.4, -1.3, 0), ("rotate", 25, 1, 0, 0), ("rotate", 40, 0, 0, 1), ("scale", 1.3, 1.3, 1.3)]
    tri = {"v": ((-0.7, -0.6, 0.1), (0.8, -0.5, -0.2), (0.0, 0.8, 0.0)), "uv": ((0, 0), (0, 0), (0, 0))}
    objs.append((mr.Obj("triangle", tri, _M(*ops), "pattern"), "pat", "-t", ops))
    head = "\n".join([CAMERA, "#background 0 0 0", "#ambient 1 1 1", GRAD_TEXT,
                      "#material -n img -t tex.ppm -- 1 1 1  0 0 0  0 0 0  0 0 0  0 0 1",
                      f"#material -n pat {PAT_FLAGS} -- 1 1 1  0 0 0  0 0 0  0 0 0  0 0 1"])
    path = tmp_path / "tex.ray"
    _write_scene(path, head, objs)
    W, H = 80, 40
    img, defines = _render(path, W, H, ctx=cl_context, queue=cl_queue)
    assert "-DRT_TEXTURE" in defines and "-DRT_PATTERN" in defines and "RT_CUTOUT" not in defines

    O, D = _pixel_rays(W, H)
    idx, t, po, no, _ = mr.first_hits([ob for ob, *_ in objs], O, D)
    want = np.zeros((len(O), 3))
    face = np.zeros(len(O), np.int64)
    ok = idx >= 0
    for k, (ob, *_) in enumerate(objs):
        s = idx == k
        if not s.any():
            continue
        if ob.tag == "image":
            uv, f = mr.uv_of(ob.kind, ob.o, po[s], no[s])
            want[s] = mr.lookup(tex, uv)
            face[s] = f
            if ob.kind == "sphere":  # u is ill-conditioned at the poles
                m = po[s] - np.asarray(ob.o["center"])
                ok[np.nonzero(s)[0][np.abs(m[:, 2]) > 0.995 * np.linalg.norm(m, axis=1)]] = False
            if ob.kind == "cone":  # and near the apex
                ok[np.nonzero(s)[0][uv[:, 1] < 0.03]] = False
        else:
            want[s] = _pattern_color(po[s])
            v = mr.pattern_value(po[s], **PAT)
            ok[np.nonzero(s)[0][np.abs(v - 0.4) < 2e-3]] = False  # the hard step
    ok &= mr.interior(np.stack([idx, face], 1), H, W)
    for k in range(len(objs)):  # every object is seen and compared
        assert (ok & (idx == k)).sum() >= 15, k
    _compare(img, want, ok, "texture")
    assert np.all(img[idx < 0] == 0)
    # the map matters: colours vary over each object
    for k in range(len(objs)):
        assert want[ok & (idx == k)].std(axis=0).max() > 0.05, k


# -- cutout ---------------------------------------------------------------------------------------


def _cut_trace(objs, O, D, cut_of, max_hits=12):
    """Follows each ray past cut-out hits (cut_of(k, po, no) -> map intensity, None when the object has
    no cutout): the final object index (-1 none), the number of cut-out hits passed, and the smallest
    |I - 0.5| met on the way."""
    n = len(O)
    tmin = np.zeros(n)
    final = np.full(n, -1)
    margin = np.full(n, np.inf)
    ncut = np.zeros(n, np.int64)
    todo = np.arange(n)
    for _ in range(max_hits):
        if not len(todo):
            break
        idx, t, po, no, _ = mr.first_hits(objs, O[todo], D[todo], tmin[todo])
        cut = np.zeros(len(todo), bool)
        for k in range(len(objs)):
            s = idx == k
            if s.any():
                I = cut_of(k, po[s], no[s])
                if I is not None:
                    cut[s] = I < 0.5
                    margin[todo[s]] = np.minimum(margin[todo[s]], np.abs(I - 0.5))
        done = ~cut
        final[todo[done]] = idx[done]
        tmin[todo[cut]] = t[cut] * (1 + 1e-9) + 1e-9
        ncut[todo[cut]] += 1
        todo = todo[cut]
    assert not len(todo)
    return final, ncut, margin


def test_cutout_holes_on_every_primitive(tmp_path, cl_context, cl_queue):
    """Ambient-only: each primitive with a chequer-like cut image (a procedural cutout on one more
    sphere), in front of a wall. Through a hole the camera ray goes on: to the primitive's own far
    side (which may be cut too), the wall or the background."""
    cut = mr.write_ppm(tmp_path / "cut.ppm", np.repeat(RNG.integers(0, 2, (4, 6, 1)).astype(float), 3, axis=2))
    mr.write_ppm(tmp_path / "white.ppm", np.ones((1, 1, 3)))
    # the triangle with u v in the file needs -t (ray-format.md): a white texture changes nothing
    objs = [(mr.Obj(kind, o, _M(*ops), "image"), "cutuv" if "uv" in o else "cut", "-x -t" if "uv" in o else "-x", ops)
            for kind, o, ops in _prims(cut=True, uv=False)]
    ops = [("translate", 2.2, -1.3, 0), ("rotate", 30, 0, 0, 1), ("scale", 1.2, 0.8, 1)]
    objs.append((mr.Obj("sphere", {"center": (0, 0, 0), "radius": 0.8}, _M(*ops), "pattern"), "pcut", "-x", ops))
    wall = {"center": (0, 0, -3), "size": (30, 30, 0.5)}
    objs.append((mr.Obj("box", wall, np.eye(4), "wall"), "wall", "", []))
    colours = {"image": (0.9, 0.3, 0.2), "pattern": (0.2, 0.8, 0.3), "wall": (0.1, 0.2, 0.7)}
    head = "\n".join([CAMERA, "#background 0.5 0.5 0.5", "#ambient 1 1 1",
                      "#material -n cut -x cut.ppm -- 0.9 0.3 0.2  0 0 0  0 0 0  0 0 0  0 0 1",
                      "#material -n cutuv -x cut.ppm -t white.ppm -- 0.9 0.3 0.2  0 0 0  0 0 0  0 0 0  0 0 1",
                      "#material -n pcut -p -po 2 -ps 2.3 -- 0.2 0.8 0.3  0 0 0  0 0 0  0 0 0  0 0 1",
                      "#material -n wall -- 0.1 0.2 0.7  0 0 0  0 0 0  0 0 0  0 0 1"])
    path = tmp_path / "cut.ray"
    _write_scene(path, head, objs)
    W, H = 160, 80
    img, defines = _render(path, W, H, ctx=cl_context, queue=cl_queue)
    assert "-DRT_CUTOUT" in defines and "RT_ALPHA" not in defines

    def cut_of(k, po, no):
        ob = objs[k][0]
        if ob.tag == "image":
            return mr.intensity(mr.lookup(cut, mr.uv_of(ob.kind, ob.o, po, no)[0]))
        if ob.tag == "pattern":  # the grey ramp: intensity (v + 1) / 2
            return mr.intensity(mr.gradient(mr.GREY, mr.pattern_value(po, octaves=2, scale=2.3)))
        return None

    O, D = _pixel_rays(W, H)
    final, ncut, margin = _cut_trace([ob for ob, *_ in objs], O, D, cut_of)
    first, _, po, no, _ = mr.first_hits([ob for ob, *_ in objs], O, D)
    face = np.zeros(len(O), np.int64)
    for k, (ob, *_) in enumerate(objs[:-1]):
        s = first == k
        face[s] = mr.uv_of(ob.kind, ob.o, po[s], no[s])[1] if ob.tag == "image" else 0
    want = np.array([colours[objs[k][0].tag] if k >= 0 else (0.5, 0.5, 0.5) for k in final])
    ok = mr.interior(np.stack([first, face, final, ncut], 1), H, W) & (margin > 0.03)
    for k in range(len(objs) - 1):  # each object shows holes and solid parts
        s = ok & (first == k)
        assert (s & (ncut == 0)).sum() >= 5 and (s & (ncut > 0)).sum() >= 5, k
    # through some holes the far side of the same object is seen, through others the wall
    assert (ok & (final == len(objs) - 1) & (first < len(objs) - 1)).sum() >= 20
    _compare(img, want, ok, "cutout")


# -- shadows, transparency, reflections through maps ----------------------------------------------
#
# A floor (z = 0) under two horizontal panes at z = 2, lit by one directional light travelling
# (-1, 0, -1): the shadow of a pane point (x, y, 2) falls on (x - 2, y, 0). The pane at y > 0.05 is
# opaque with a cutout map; the pane at y < -0.05 is glass (ktrans 0.2) with texture and
# transparency maps. -k (colour shadows), -r 1 (one reflected / transmitted level). Views:
#   floor: straight down at |x|, |y| < 1: the shadows (through holes; coloured by the glass);
#   glass: straight down at the glass pane: ET through kt' = 1 - (1 - kt) I to the floor below;
#   mirror: the floor is a partial mirror (specular 0.5, kshine 1): seen from (-1, -1.5, 2), its
#           reflected rays go up through the cut pane's holes to the background.

LDIR = np.array([1.0, 0.0, 1.0]) / math.sqrt(2)  # unit vector toward the light
BG = np.array([0.2, 0.3, 0.9])
KT = 0.2
CUTPANE = {"v": ((1, 0.05, 2), (7, 0.05, 2), (1, 6.05, 2))}  # default u v: u = (x - 1) / 6, v = (y - 0.05) / 6
GLASS = {"v": ((1, -0.05, 2), (7, -0.05, 2), (1, -6.05, 2)), "uv": ((0, 0), (2, 0), (0, 2))}
VIEWS = {
    "floor": ((0, 0, 10), (0, 0, -1), (0, 1, 0), 6),
    "glass": ((2.0, -1.0, 10), (0, 0, -1), (0, 1, 0), 5),
    "mirror": ((-1, -1.5, 2), (2, 1.9, -2), (0, 0, 1), 14),
}


def _pane_cross(P, Dir, cutimg, col, alpha):
    """Where rays P + s Dir (s > 0) cross the plane z = 2: class 0 none (or through a hole), 1 the cut
    pane (solid), 2 the glass; the glass's texture colour T and transparency intensity Ia; a label
    for excluding neighbourhoods (class, hole) and the distance to the nearest decision boundary."""
    n = len(P)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (2.0 - P[:, 2]) / Dir[:, 2]
    Q = P + s[:, None] * Dir
    x, y = Q[:, 0] - 1, Q[:, 1]
    ahead = s > 1e-6
    cls = np.zeros(n, np.int64)
    T = np.zeros((n, 3))
    Ia = np.zeros(n)
    margin = np.full(n, np.inf)
    in_cut = ahead & (x >= 0) & (y >= 0.05) & (x + y - 0.05 <= 6)
    in_gl = ahead & (x >= 0) & (y <= -0.05) & (x - y - 0.05 <= 6)
    edge = np.minimum(np.abs(x), np.minimum(np.abs(np.abs(y) - 0.05), np.abs(x + np.abs(y) - 6.05) / math.sqrt(2)))
    margin = np.where(ahead, edge, np.inf)
    uv = np.stack([x / 6, (y - 0.05) / 6], 1)
    I = mr.intensity(mr.lookup(cutimg, uv))
    hole = in_cut & (I < 0.5)
    margin = np.where(in_cut, np.minimum(margin, np.abs(I - 0.5) * 6 / cutimg.shape[1]), margin)
    cls[in_cut & ~hole] = 1
    guv = np.stack([2 * x / 6, 2 * (-0.05 - y) / 6], 1)
    cls[in_gl] = 2
    T[in_gl] = mr.lookup(col, guv[in_gl])
    Ia[in_gl] = mr.intensity(mr.lookup(alpha, guv[in_gl]))
    return cls, T, Ia, np.stack([cls, hole], 1), margin, Q


def _floor_local(P, V, cutimg, col, alpha):
    """EA + ED + ES at floor points P seen from direction -V (unit, toward the viewer): CD 0.8, CS 0.5,
    shine 128, CH of the light through the panes (-k)."""
    cls, T, Ia, lab, margin, _ = _pane_cross(P, np.broadcast_to(LDIR, P.shape), cutimg, col, alpha)
    ch = np.where(cls[:, None] == 0, 1.0, 0.0)
    kt = 1 - (1 - KT) * Ia
    ch = np.where(cls[:, None] == 2, T * kt[:, None], ch)
    nl = LDIR[2]
    R = 2 * nl * np.array([0, 0, 1.0]) - LDIR
    rv = np.maximum(0, V @ R)
    return 0.8 * ch * nl + 0.5 * ch * rv[:, None] ** 128, lab, margin


def _floor_seen(P, D, cutimg, col, alpha):
    """Radiance of floor points P hit along D (-r 1: the floor's local shading plus 0.5 times its
    reflected ray, which ends at the background, or at a pane seen from below: the opaque cut pane has
    the light behind it (0), the glass gets the behind term CD T (1 - kt') kt' |N.L|)."""
    Ef, lab, margin = _floor_local(P, -D, cutimg, col, alpha)
    cls, T, Ia, lab2, margin2, _ = _pane_cross(P, D * np.array([1, 1, -1]), cutimg, col, alpha)
    kt = (1 - (1 - KT) * Ia)[:, None]
    refl = np.where(cls[:, None] == 0, BG, 0.0)
    refl = np.where(cls[:, None] == 2, T * (1 - kt) * kt * LDIR[2], refl)
    return Ef + 0.5 * refl, np.concatenate([lab, lab2], 1), np.minimum(margin, margin2), cls, lab2[:, 1] == 1


@pytest.fixture(scope="module")
def pane_scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("panes")
    rng = np.random.default_rng(7)
    cutimg = mr.write_ppm(d / "cut8.ppm", np.repeat(rng.integers(0, 2, (8, 8, 1)).astype(float), 3, axis=2))
    col = mr.write_ppm(d / "col.ppm", rng.uniform(0.2, 1, (4, 4, 3)))
    alpha = mr.write_ppm(d / "alpha.ppm", np.repeat(rng.uniform(0, 1, (4, 4, 1)), 3, axis=2))
    paths = {}
    for name, (eye, look, up, ha) in VIEWS.items():
        objs = [(mr.Obj("box", {"center": (0, 0, -0.1), "size": (30, 30, 0.2)}), "floor", "", []),
                (mr.Obj("triangle", CUTPANE), "cutpane", "-x", []),
                (mr.Obj("triangle", GLASS), "glass", "-t -a", [])]
        head = "\n".join([
            "#camera " + " ".join(map(str, (*eye, *look, *up, ha))), "#background " + " ".join(map(str, BG)),
            "#ambient 0 0 0", "#light_dir -- 1 1 1  -1 0 -1",
            "#material -n floor -- 0 0 0  0.8 0.8 0.8  0.5 0.5 0.5  0 0 0  1 0 1",
            "#material -n cutpane -x cut8.ppm -- 0 0 0  0.9 0.3 0.2  0 0 0  0 0 0  0 0 1",
            f"#material -n glass -t col.ppm -a alpha.ppm -- 0 0 0  1 1 1  0 0 0  0 0 0  0 {KT} 1"])
        paths[name] = d / f"{name}.ray"
        _write_scene(paths[name], head, objs)
    return paths, cutimg, col, alpha


def _view_rays(name, W, H):
    return mr.camera_rays(*VIEWS[name], W, H)


def test_shadows_through_cutout_holes_and_coloured_glass(pane_scene, cl_context, cl_queue):
    paths, cutimg, col, alpha = pane_scene
    W = H = 48
    img, defines = _render(paths["floor"], W, H, "-r", 1, "-k", ctx=cl_context, queue=cl_queue)
    for d in ("RT_CUTOUT", "RT_TEXTURE", "RT_ALPHA", "RT_COLOR_SHADOWS", "RT_HAS_TRANSMIT"):
        assert "-D" + d in defines
    O, D = _view_rays("floor", W, H)
    P = O + ((0 - O[:, 2]) / D[:, 2])[:, None] * D  # the floor's top face
    E, lab, margin, _, _ = _floor_seen(P, D, cutimg, col, alpha)
    ok = mr.interior(lab, H, W) & (margin > 0.02)
    cls = lab[:, 0]
    hole = lab[:, 1] == 1
    assert (ok & hole).sum() >= 50 and (ok & (cls == 1)).sum() >= 50 and (ok & (cls == 2)).sum() >= 200
    _compare(img, E, ok, "shadows")
    # the glass's shadow is coloured, not grey
    s = ok & (cls == 2)
    assert np.abs(E[s] - E[s].mean(axis=1, keepdims=True)).max() > 0.1


def test_transparency_map_level(pane_scene, cl_context, cl_queue):
    """Straight down at the glass: E = CD T (1 - kt') L.N + CD T kt' E_floor below, kt' = 1 - (1 - kt) I."""
    paths, cutimg, col, alpha = pane_scene
    W = H = 40
    img, _ = _render(paths["glass"], W, H, "-r", 1, "-k", ctx=cl_context, queue=cl_queue)
    O, D = _view_rays("glass", W, H)
    cls, T, Ia, lab, margin, Q = _pane_cross(O, D, cutimg, col, alpha)
    assert np.all(cls == 2)
    kt = (1 - (1 - KT) * Ia)[:, None]
    P = Q + (2.0 / -D[:, 2])[:, None] * D  # the transmitted ray goes straight on (refind 1) to the floor
    Ef, lab2, margin2 = _floor_local(P, -D, cutimg, col, alpha)  # at depth 1: no further rays
    E = T * (1 - kt) * LDIR[2] + T * kt * Ef
    ok = mr.interior(np.concatenate([lab, lab2], 1), H, W) & (margin > 0.02) & (margin2 > 0.02)
    assert ok.sum() > 200
    assert kt[ok].std() > 0.1  # the level varies over the pane
    _compare(img, E, ok, "transparency")


def test_reflected_rays_pass_through_holes(pane_scene, cl_context, cl_queue):
    paths, cutimg, col, alpha = pane_scene
    W = H = 48
    img, _ = _render(paths["mirror"], W, H, "-r", 1, "-k", ctx=cl_context, queue=cl_queue)
    O, D = _view_rays("mirror", W, H)
    s = -O[:, 2] / D[:, 2]
    P = O + s[:, None] * D
    assert np.all(s > 0)
    E, lab, margin, cls, hole = _floor_seen(P, D, cutimg, col, alpha)
    ok = mr.interior(lab, H, W) & (margin > 0.02)
    assert (ok & hole).sum() >= 50 and (ok & (cls == 1)).sum() >= 50
    _compare(img, E, ok, "reflections")


# -- bump maps ------------------------------------------------------------------------------------

BUMP_L = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])  # toward the light


def test_bump_maps(tmp_path, cl_context, cl_queue):
    """One directional light, diffuse only: E = CD L max(0, N'.L) with N' from 8.5's formulas (image:
    the four texels' differences along Rt and U'; procedural: the pattern's gradient at +-0.05), in
    object space under rotations and scales; bump maps apply only with -b."""
    bump = mr.write_ppm(tmp_path / "bump.ppm", np.repeat(RNG.uniform(0, 1, (3, 4, 1)), 3, axis=2))
    objs = [
        (mr.Obj("sphere", {"center": (0, 0, 0), "radius": 1.0}, _M(("translate", -3.3, 1.1, 0), ("rotate", 40, 1, 1, 0))),
         "img", "-u 0.8", [("translate", -3.3, 1.1, 0), ("rotate", 40, 1, 1, 0)]),
        (mr.Obj("box", {"center": (0, 0, 0), "size": (1.4, 1.2, 1.3)},
                _M(("translate", -1.1, 1.1, 0), ("rotate", 25, 1, 2, 0.5))),
         "img", "-u -1.5", [("translate", -1.1, 1.1, 0), ("rotate", 25, 1, 2, 0.5)]),
        (mr.Obj("box", {"center": (0, 0, 0), "size": (1.4, 1.2, 1.3)}, _M(("translate", 1.1, 1.1, 0))),
         "img", "-u 1.2", [("translate", 1.1, 1.1, 0)]),  # the +z face: U = +y (|N.z| > 0.999)
        (mr.Obj("cylinder", {"base": (0, 0, -0.6), "radius": 0.7, "length": 1.2, "closed": True},
                _M(("translate", 3.3, 1.1, 0), ("rotate", 40, 1, 0.3, 0))),
         "img", "-u 1", [("translate", 3.3, 1.1, 0), ("rotate", 40, 1, 0.3, 0)]),
        (mr.Obj("triangle", {"v": ((-0.9, -0.8, 0), (1.0, -0.7, 0.2), (-0.1, 0.9, 0)),
                             "uv": ((0.1, 1.2), (1.9, 0.8), (0.4, -0.3))},
                _M(("translate", -2.2, -1.3, 0), ("rotate", 30, 0, 1, 0), ("scale", 1.3, 1, 1))),
         "img", "-u 1.5", [("translate", -2.2, -1.3, 0), ("rotate", 30, 0, 1, 0), ("scale", 1.3, 1, 1)]),
        (mr.Obj("sphere", {"center": (0, 0, 0), "radius": 1.0},
                _M(("translate", 1.5, -1.3, 0), ("rotate", 20, 0, 0, 1), ("scale", 1.2, 0.9, 1))),
         "pat", "-u 3", [("translate", 1.5, -1.3, 0), ("rotate", 20, 0, 0, 1), ("scale", 1.2, 0.9, 1)]),
    ]
    head = "\n".join([CAMERA, "#background 0 0 0", "#ambient 0 0 0",
                      "#light_dir -- 1 1 1  " + " ".join(map(str, -BUMP_L)),
                      "#material -n img -u bump.ppm -- 0 0 0  0.9 0.8 0.7  0 0 0  0 0 0  0 0 1",
                      "#material -n pat -p -po 2 -ps 2 -- 0 0 0  0.9 0.8 0.7  0 0 0  0 0 0  0 0 1"])
    path = tmp_path / "bump.ray"
    _write_scene(path, head, objs)
    W, H = 160, 80
    img, defines = _render(path, W, H, "-b", ctx=cl_context, queue=cl_queue)
    assert "-DRT_BUMP" in defines and "-DRT_PATTERN" in defines

    O, D = _pixel_rays(W, H)
    idx, t, po, no, nw = mr.first_hits([ob for ob, *_ in objs], O, D)
    scales = [0.8, -1.5, 1.2, 1.0, 1.5, 3.0]
    flat = np.zeros((len(O), 3))
    bumped = np.zeros((len(O), 3))
    lab = np.zeros((len(O), 3), np.int64)
    ok = idx >= 0
    for k, (ob, mat, *_) in enumerate(objs):
        s = idx == k
        N = no[s] / np.linalg.norm(no[s], axis=1, keepdims=True)
        if mat == "img":
            uv, face = mr.uv_of(ob.kind, ob.o, po[s], no[s])
            nb, cell = mr.bump_image(N, bump, uv, scales[k])
            lab[s] = np.stack([face, cell[0], cell[1]], 1)
            if ob.kind == "sphere":
                ok[np.nonzero(s)[0][np.abs(N[:, 2]) > 0.99]] = False
        else:
            nb = mr.bump_pattern(N, po[s], lambda q: mr.gradient(mr.GREY, mr.pattern_value(q, octaves=2, scale=2)),
                                 scales[k])
        w = nb @ ob.W[:3, :3]  # object normal -> world: inverse transpose
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        facing = np.where((np.einsum("ij,ij->i", nw[s], D[s]) > 0)[:, None], -1.0, 1.0)
        bumped[s] = np.maximum(0, (facing * w) @ BUMP_L)[:, None] * (0.9, 0.8, 0.7)
        flat[s] = np.maximum(0, (facing * nw[s]) @ BUMP_L)[:, None] * (0.9, 0.8, 0.7)
        # away from the terminator, where a bumped normal may see the light while its surface is in its
        # own shadow
        ok[np.nonzero(s)[0][(facing * nw[s]) @ BUMP_L < 0.2]] = False
        ok[np.nonzero(s)[0][(facing * w) @ BUMP_L < 0.02]] = False
    ok &= mr.interior(np.concatenate([idx[:, None], lab], 1), H, W)
    for k in range(len(objs)):
        s = ok & (idx == k)
        assert s.sum() >= 20, k
        assert np.abs(bumped[s] - flat[s]).max() > 0.1, k  # the bump changes the shading
    _compare(img, bumped, ok, "bump")

    # without -b the maps do nothing (as the original), and no bump code is built
    img0, defines0 = _render(path, W, H, ctx=cl_context, queue=cl_queue)
    assert "RT_BUMP" not in defines0 and "RT_PATTERN" not in defines0
    ok0 = mr.interior(idx, H, W) & (np.abs(np.einsum("ij,j->i", nw, BUMP_L)) > 0.02)
    _compare(img0, flat, ok0, "no bump without -b")
