"""Stability cases (issue 8): where ray-tracing methods fail, and how rt does there.

Used by bench/stability/stability.py (the full tables, bench/stability/REPORT.md) and by
tests/test_stability.py (the fast cases, smaller images). Every case writes a RAY scene
to a temporary folder, renders it with librt (rtcl.Session.render_native: the rt binary's
own OpenCL path) and counts failures against a trusted image:

  acne    pixels darker than the trusted image by > TOL (false self-shadowing)
  leak    pixels brighter by > TOL (light reaching a shadowed point)
  hole    pixels showing the background where the trusted image shows a surface
  speck   isolated black pixels (rtcl.tradeoff.speckles): acne dots, and NaN samples,
          which the kernel writes as 0 (kernels/render.cl fix_from_real)

TOL = 0.01 of linear radiance (2.55 levels of 8 bits): a failure of the offset rule or of
the intersection shows as a pixel that is completely in or out of shadow (or of the
object), far beyond that; correct renders at another scale or offset differ by at most
3.3e-4 off the edges (measured on tests/test_stability.py's cases: the sphere 1e2 from the
origin in float; the others 1e-7 to 2e-5), so TOL is 30x that. Pixels on an edge of the
trusted image (its 3x3 neighbourhood spans more than EDGE_SPAN = 0.1: a silhouette or a
shadow boundary, which a last-ulp change moves across the pixel centre) are not compared;
they are at most MAX_EDGE_SHARE = 25% of an image (measured at most 23.3%, the sphere at
48 x 36; 14% at 96 x 72), and edge pixels beyond that count as failures (bad()), so that a
case cannot pass by excluding its image.

A naive method is shown failing next to rt where that costs little: a float32 numpy
tracer of the same sphere-on-floor scene with no ray offset or a fixed absolute one, a
float32 Moeller-Trumbore triangle test on the meshes, and the torus quartic's
coefficients evaluated in float32.
"""
import math
import os
import pathlib
import sys
import tempfile

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python"))

from rtcl import Session, to_8bit  # noqa: E402
from rtcl.tradeoff import speckles  # noqa: E402

TOL = 0.01
EDGE_SPAN = 0.1
MAX_EDGE_SHARE = 0.25
HEADER = "#version HMCCS155FALL2005\n"
BG = (0.0, 0.25, 0.5)  # a background no lit surface of these scenes has


def f(*xs):
    return " ".join(repr(float(x)) for x in xs)


_tmp = None


def tmpdir():
    global _tmp
    if _tmp is None:
        _tmp = tempfile.TemporaryDirectory(prefix="rt-stability-")
    return pathlib.Path(_tmp.name)


def render(text, *options, name="case"):
    """Renders RAY text; returns (image, stats)."""
    p = tmpdir() / f"{name}.ray"
    p.write_text(text)
    with Session(str(p), *[str(o) for o in options]) as s:
        img, st = s.render_native()
    return img, st


def edges(img, tol=EDGE_SPAN):
    """Pixels on an edge of `img`: their 3x3 neighbourhood spans more than tol in a channel (a
    silhouette or shadow boundary through the pixel; a last-ulp change of the geometry moves
    such a boundary across the pixel centre, which is not a failure)."""
    h, w, _ = img.shape
    p = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge")
    nb = np.stack([p[1 + dy:1 + dy + h, 1 + dx:1 + dx + w] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    return ((nb.max(0) - nb.min(0)) > tol).any(-1)


def compare(test, trusted, bg=BG):
    """Failure counts of `test` against `trusted` (both (H, W, 3) linear radiance), on the
    pixels off the trusted image's edges (edges())."""
    t = np.nan_to_num(test.astype(np.float64))
    r = trusted.astype(np.float64)
    d = t - r
    is_bg = lambda im: np.all(np.abs(im - np.array(bg)) < 1e-3, axis=-1)  # noqa: E731
    off = ~edges(r)
    hole = is_bg(t) & ~is_bg(r) & off
    acne = (d.max(axis=-1) < -TOL) & ~hole & off
    leak = (d.max(axis=-1) > TOL) & ~hole & off
    n = t.shape[0] * t.shape[1]
    return {"acne": int(acne.sum()), "leak": int(leak.sum()), "hole": int(hole.sum()),
            "speck": speckles(to_8bit(test), trusted), "nonfinite": int((~np.isfinite(test)).any(axis=-1).sum()),
            "pixels": n, "edge_pixels": int((~off).sum()), "rmse": float(np.sqrt(np.mean(d * d))),
            "max_diff": float(np.abs(d)[off & ~hole].max(initial=0))}


def bad(c):
    """Failing pixels, and the edge pixels beyond MAX_EDGE_SHARE of the image."""
    excess = max(0, c["edge_pixels"] - int(MAX_EDGE_SHARE * c["pixels"]))
    return c["acne"] + c["leak"] + c["hole"] + c["speck"] + c["nonfinite"] + excess


# ---------------------------------------------------------------------------
# 1. scene scale about the origin, 2. offsets from the origin

PRIMS = ("sphere", "box", "cylinder", "cone", "torus", "mesh")


def octahedron(c, r):
    cx, cy, cz = c
    v = [(cx + r, cy, cz), (cx - r, cy, cz), (cx, cy + r, cz), (cx, cy - r, cz), (cx, cy, cz + r), (cx, cy, cz - r)]
    faces = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    return [(v[a], v[b], v[c_]) for a, b, c_ in faces]


def placer(s, offset, back):
    """Point maker of the scale scene: (x, y, z) -> s (x, y, z) + offset, rounded to float32 (what
    the scene buffers hold); with `back`, that float32 point less the offset (exact in float64),
    so the trusted render at the origin has exactly the geometry of the offset one."""
    def X(x, y, z):
        q = [float(np.float32(offset + s * v)) for v in (x, y, z)]
        return tuple(v - offset for v in q) if back else tuple(q)
    return X


def object_text(prim, s, X):
    """The object of the scale scene (size ~2 at s = 1, resting on the floor z = 0)."""
    if prim == "sphere":
        return f"#sphere -m obj -- {f(*X(0, 0, 1), s * 1)}\n"
    if prim == "box":
        return f"#box -m obj -- {f(*X(0, 0, 0.75), 1.5 * s, 1.5 * s, 1.5 * s)}\n"
    if prim == "cylinder":
        return f"#cylinder -c -m obj -- {f(*X(0, 0, 0), 0.8 * s, 1.6 * s)}\n"
    if prim == "cone":
        return f"#cone -c -m obj -- {f(*X(0, 0, 0), 1.0 * s, 1.8 * s)}\n"
    if prim == "torus":
        return f"#torus -m obj -- {f(*X(0, 0, 0.35), 0.8 * s, 0.35 * s)}\n"
    if prim == "mesh":
        return "".join(f"#triangle -m obj -- {f(*a, *b, *c)}\n" for a, b, c in octahedron(X(0, 0, 1), s))
    raise ValueError(prim)


def scale_scene(prim, s=1.0, offset=0.0, back=False):
    """An object on a reflective floor (hard shadow of one point light, attenuation 1 0 0),
    every coordinate times s and shifted by (offset, offset, offset) (placer)."""
    X = placer(s, offset, back)
    L = 4.0
    return (HEADER +
            f"#camera {f(*X(0, -6, 3.2))}  0 6 -2.6  0 0 1  24\n"
            f"#background {f(*BG)}\n#ambient 0.15 0.15 0.15\n"
            f"#light_point -- 0.9 0.9 0.9  {f(*X(-2.5, -2, 5))}  1 0 0\n"
            "#material -n floor -- 0.3 0.3 0.3  0.7 0.7 0.7  0.25 0.25 0.25  0 0 0  0.3 0 1\n"
            "#material -n obj -- 0.3 0.15 0.1  0.8 0.4 0.25  0.4 0.4 0.4  0 0 0  0.6 0 1\n"
            f"#triangle -m floor -- {f(*X(-L, -L, 0), *X(L, -L, 0), *X(L, L, 0))}\n"
            f"#triangle -m floor -- {f(*X(-L, -L, 0), *X(L, L, 0), *X(-L, L, 0))}\n"
            + object_text(prim, s, X) + "#rayfile_end\n")


def scale_case(prim, scales, size=(96, 72), precisions=("float",), depth=1):
    """Failure counts per (precision, scale) against the double render at scale 1."""
    opts = ("-z", *size, "-r", depth)
    trusted, _ = render(scale_scene(prim, 1.0), *opts, "--precision", "double", name=f"{prim}-ref")
    rows = []
    for prec in precisions:
        for s in scales:
            img, st = render(scale_scene(prim, s), *opts, "--precision", prec, name=f"{prim}-{s:g}-{prec}")
            c = compare(img, trusted)
            c.update(prim=prim, scale=s, precision=prec)
            rows.append(c)
    return rows


def offset_case(prim, offsets, size=(96, 72), precisions=("float", "double"), depth=1):
    """Failure counts of a size-2 object at (X, X, X), against the double render at the origin
    of the same float32 geometry (placer: scene buffers are float, so at 1e5 a coordinate
    moves by up to 1/256; that is the scene, not an error of the render)."""
    opts = ("-z", *size, "-r", depth)
    rows = []
    for X in offsets:
        trusted, _ = render(scale_scene(prim, 1.0, X, back=True), *opts, "--precision", "double",
                            name=f"{prim}-oref{X:g}")
        for prec in precisions:
            img, st = render(scale_scene(prim, 1.0, X), *opts, "--precision", prec, name=f"{prim}-o{X:g}-{prec}")
            c = compare(img, trusted)
            c.update(prim=prim, offset=X, precision=prec)
            rows.append(c)
    return rows


# -- the naive methods on the sphere-on-floor scene, float32 numpy

def _camera_rays(eye, fwd, up, half_deg, W, H, dtype):
    fwd = np.asarray(fwd, np.float64)
    fwd = fwd / np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    up2 = np.cross(right, fwd)
    D = 0.5 * H / math.tan(math.radians(half_deg))
    i, j = np.meshgrid(np.arange(W) + 0.5 - W / 2, H / 2 - np.arange(H) - 0.5)
    d = D * fwd + i[..., None] * right + j[..., None] * up2
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    o = np.broadcast_to(np.asarray(eye, np.float64), d.shape)
    return o.astype(dtype), d.astype(dtype)


def _sphere_t(o, d, c, r, tmin):
    """Textbook quadratic (b^2 - 4ac form) in the arrays' dtype; nearest root > tmin or inf."""
    oc = o - c
    b = 2 * np.sum(oc * d, axis=-1)
    cc = np.sum(oc * oc, axis=-1) - r * r
    disc = b * b - 4 * cc
    sq = np.sqrt(np.maximum(disc, 0))
    t0, t1 = (-b - sq) / 2, (-b + sq) / 2
    t = np.where(t0 > tmin, t0, np.where(t1 > tmin, t1, np.inf))
    return np.where(disc >= 0, t, np.inf).astype(o.dtype)


def _plane_t(o, d, tmin, L, s):
    t = -o[..., 2] / d[..., 2]
    p = o + t[..., None] * d
    ok = (t > tmin) & (np.abs(p[..., 0]) <= L * s) & (np.abs(p[..., 1]) <= L * s)
    return np.where(ok, t, np.inf).astype(o.dtype)


def naive_sphere_floor(s, rule, W=96, H=72, dtype=np.float32):
    """Lit/shadowed mask of the floor and sphere (primary hit + one shadow ray) with a naive
    spawn rule: 'none' (shadow ray from the hit point, tmin 0), 'abs' (tmin = 1e-4 scene
    units: a fixed absolute epsilon), 'rel' (offset 1e-5 x the magnitudes, as rt).
    Returns (hit-kind array, lit array) with kind 0 = background, 1 = floor, 2 = sphere."""
    dt = dtype
    o, d = _camera_rays((0, -6 * s, 3.2 * s), (0, 6, -2.6), (0, 0, 1), 24, W, H, dt)
    c = np.array((0, 0, s), dt)
    r = dt(s)
    ts = _sphere_t(o, d, c, r, dt(0))
    tp = _plane_t(o, d, dt(0), 4.0, s)
    t = np.minimum(ts, tp)
    kind = np.where(np.isinf(t), 0, np.where(ts < tp, 2, 1))
    tt = np.where(np.isinf(t), 0, t).astype(dt)
    p = (o + tt[..., None] * d).astype(dt)
    n = np.where((kind == 2)[..., None], (p - c) / r, np.array((0, 0, 1), dt)).astype(dt)
    lp = np.array((-2.5 * s, -2 * s, 5 * s), dt)
    tol = dt(0)
    if rule == "abs":
        tol = dt(1e-4)
    elif rule == "rel":
        m = np.abs(o).max(axis=-1) + tt + np.abs(p).max(axis=-1)
        p = (p + (dt(1e-5) * m)[..., None] * n).astype(dt)
    Ld = lp - p
    dist = np.linalg.norm(Ld, axis=-1).astype(dt)
    Ld = (Ld / dist[..., None]).astype(dt)
    occ = np.minimum(_sphere_t(p, Ld, c, r, tol), _plane_t(p, Ld, tol, 4.0, s)) < dist
    facing = np.sum(n * Ld, axis=-1) > 0
    return kind, (~occ) & facing & (kind > 0)


def naive_scale_table(scales, W=96, H=72):
    """Pixels whose lit/shadowed state differs from the float64 relative-offset render at scale 1."""
    kind0, lit0 = naive_sphere_floor(1.0, "rel", W, H, np.float64)
    rows = []
    for rule in ("none", "abs", "rel"):
        for s in scales:
            kind, lit = naive_sphere_floor(s, rule, W, H)
            same = kind == kind0
            rows.append({"rule": rule, "scale": s, "acne": int((lit0 & ~lit & same).sum()),
                         "leak": int((~lit0 & lit & same).sum()), "hole": int(((kind == 0) & (kind0 > 0)).sum())})
    return rows


# ---------------------------------------------------------------------------
# 3. watertight triangle meshes

def uv_sphere(c, r, nu, nv):
    """Closed UV sphere: nu segments around, nv rings; poles shared by nu triangles each."""
    verts = [(c[0], c[1], c[2] + r)]
    for i in range(1, nv):
        th = math.pi * i / nv
        for k in range(nu):
            ph = 2 * math.pi * k / nu
            verts.append((c[0] + r * math.sin(th) * math.cos(ph), c[1] + r * math.sin(th) * math.sin(ph),
                          c[2] + r * math.cos(th)))
    verts.append((c[0], c[1], c[2] - r))
    verts = [tuple(float(np.float32(x)) for x in v) for v in verts]  # exactly what the float buffer holds
    idx = lambda i, k: 1 + (i - 1) * nu + (k % nu)  # noqa: E731
    tris = []
    for k in range(nu):
        tris.append((0, idx(1, k), idx(1, k + 1)))
        for i in range(1, nv - 1):
            a, b, c2, d2 = idx(i, k), idx(i + 1, k), idx(i + 1, k + 1), idx(i, k + 1)
            tris += [(a, b, c2), (a, c2, d2)]
        tris.append((len(verts) - 1, idx(nv - 1, k + 1), idx(nv - 1, k)))
    return verts, tris


def mesh_text(verts, tris, mat="obj"):
    return "".join(f"#triangle -m {mat} -- {f(*verts[a], *verts[b], *verts[c])}\n" for a, b, c in tris)


def inside_mesh_scene(nu=48, nv=24, offset=0.0, r=3.0, eye=(0.31, -0.17, 0.23)):
    """The camera inside a closed UV sphere, wide field of view: every ray must hit it."""
    c = (offset, offset, offset)
    verts, tris = uv_sphere(c, r, nu, nv)
    e = tuple(offset + x for x in eye)
    return (HEADER + f"#camera {f(*e)}  0.3 1 0.45  0 0 1  60\n#background {f(*BG)}\n#ambient 1 1 1\n"
            "#material -n obj -- 0.6 0.6 0.6  0 0 0  0 0 0  0 0 0  0 0 1\n" + mesh_text(verts, tris)
            + "#rayfile_end\n"), verts, tris, e


def grazing_floor_scene(n=40, L=20.0, h=0.02):
    """A floor of n x n squares (2 triangles each, diagonals alternating: vertices where 4
    and 8 triangles meet), the camera h above it looking at the horizon."""
    lines = []
    g = np.linspace(-L, L, n + 1)
    for i in range(n):
        for k in range(n):
            a, b, c, d = (g[i], g[k], 0), (g[i + 1], g[k], 0), (g[i + 1], g[k + 1], 0), (g[i], g[k + 1], 0)
            if (i + k) % 2:
                lines += [f"#triangle -m obj -- {f(*a, *b, *c)}\n", f"#triangle -m obj -- {f(*a, *c, *d)}\n"]
            else:
                lines += [f"#triangle -m obj -- {f(*a, *b, *d)}\n", f"#triangle -m obj -- {f(*b, *c, *d)}\n"]
    eye = (0.013, -L + 0.5, h)
    text = (HEADER + f"#camera {f(*eye)}  0.05 1 -0.004  0 0 1  8\n#background {f(*BG)}\n#ambient 1 1 1\n"
            "#material -n obj -- 0.6 0.6 0.6  0 0 0  0 0 0  0 0 0  0 0 1\n" + "".join(lines) + "#rayfile_end\n")
    return text, eye, L


def vertex_floor_scene(W, H, h=1.0, half=30.0):
    """The camera h above a floor looking straight down; the floor's vertices lie on the
    pixel-centre rays (grid spacing h / D), so every camera ray meets the mesh within a few
    ulps of a vertex where 4 or 8 triangles meet, on an edge shared by two."""
    D = 0.5 * H / math.tan(math.radians(half))
    g = h / D
    xs = [(i + 0.5 - W / 2) * g for i in range(-2, W + 2)]
    ys = [(H / 2 - j - 0.5) * g for j in range(-2, H + 2)]
    q = lambda v: float(np.float32(v))  # noqa: E731
    lines = []
    for i in range(len(xs) - 1):
        for k in range(len(ys) - 1):
            a, b = (q(xs[i]), q(ys[k]), 0.0), (q(xs[i + 1]), q(ys[k]), 0.0)
            c, d = (q(xs[i + 1]), q(ys[k + 1]), 0.0), (q(xs[i]), q(ys[k + 1]), 0.0)
            if (i + k) % 2:
                lines += [(a, b, c), (a, c, d)]
            else:
                lines += [(a, b, d), (b, c, d)]
    text = (HEADER + f"#camera 0 0 {f(h)}  0 0 -1  0 1 0  {f(half)}\n#background {f(*BG)}\n#ambient 1 1 1\n"
            "#material -n obj -- 0.6 0.6 0.6  0 0 0  0 0 0  0 0 0  0 0 1\n"
            + "".join(f"#triangle -m obj -- {f(*a, *b, *c)}\n" for a, b, c in lines) + "#rayfile_end\n")
    return text, lines


def naive_vertex_floor(W, H, h=1.0, half=30.0):
    """Background pixels of vertex_floor_scene with float32 Moeller-Trumbore (each ray
    tested against every triangle: only the 8 around its vertex can be hit)."""
    text, tris = vertex_floor_scene(W, H, h, half)
    o, d = _camera_rays((0, 0, h), (0, 0, -1), (0, 1, 0), half, W, H, np.float32)
    T = np.array(tris, np.float32)  # (n, 3, 3)
    hit = np.zeros((H, W), bool)
    D = 0.5 * H / math.tan(math.radians(half))
    g = h / D
    cx = (T[:, :, 0].mean(1) / g + W / 2 - 0.5)
    cy = (H / 2 - 0.5 - T[:, :, 1].mean(1) / g)
    for j in range(H):
        for i in range(W):
            near = np.nonzero((np.abs(cx - i) < 1.5) & (np.abs(cy - j) < 1.5))[0]
            oo = np.broadcast_to(o[j, i], (len(near), 3))
            dd = np.broadcast_to(d[j, i], (len(near), 3))
            hit[j, i] = _moller_trumbore_tri(oo, dd, T[near]).any()
    return int((~hit).sum())


def _moller_trumbore_tri(o, d, T):
    with np.errstate(all="ignore"):
        return _moller_trumbore(o, d, T[:, 0], T[:, 1], T[:, 2])


def _rays_for(text_eye, fwd, up, half, W, H):
    return _camera_rays(text_eye, fwd, up, half, W, H, np.float64)


def expected_floor_hits(eye, L, W, H, fwd=(0.05, 1, -0.004), half=8, margin=1e-4):
    """float64: which pixel-centre rays hit the square |x|, |y| <= L of z = 0; and a mask of
    rays not within `margin` (relative) of its edges (the silhouette, where either is right)."""
    o, d = _rays_for(eye, fwd, (0, 0, 1), half, W, H)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[..., 2] / d[..., 2]
    p = o + t[..., None] * d
    ext = np.maximum(np.abs(p[..., 0]), np.abs(p[..., 1]))
    hit = (t > 0) & (ext <= L)
    clear = (t < 0) | (np.abs(ext - L) > margin * L)
    return hit, clear


def watertight_case(W=96, H=72, offsets=(0.0,), precisions=("float",)):
    rows = []
    for prec in precisions:
        for X in offsets:
            text, verts, tris, eye = inside_mesh_scene(offset=X)
            img, st = render(text, "-z", W, H, "--precision", prec, name=f"inside-{X:g}-{prec}")
            bgpix = int(np.all(np.abs(img - np.array(BG)) < 1e-3, axis=-1).sum())
            rows.append({"case": "camera inside a closed UV sphere (48 x 24 segments)", "offset": X,
                         "precision": prec, "background_pixels": bgpix, "pixels": W * H,
                         "triangles": len(tris)})
        text, _ = vertex_floor_scene(W, H)
        img, st = render(text, "-z", W, H, "--precision", prec, name=f"vfloor-{prec}")
        rows.append({"case": "looking down at a floor whose vertices lie on the pixel-centre rays", "offset": 0.0,
                     "precision": prec, "pixels": W * H, "triangles": 2 * (W + 3) * (H + 3),
                     "background_pixels": int(np.all(np.abs(img - np.array(BG)) < 1e-3, axis=-1).sum())})
        text, eye, L = grazing_floor_scene()
        img, st = render(text, "-z", W, H, "--precision", prec, name=f"grazing-{prec}")
        hit, clear = expected_floor_hits(eye, L, W, H)
        isbg = np.all(np.abs(img - np.array(BG)) < 1e-3, axis=-1)
        rows.append({"case": "grazing floor, 40x40 squares, eye 0.02 above", "offset": 0.0, "precision": prec,
                     "background_pixels": int((isbg & hit & clear).sum()),
                     "extra_pixels": int((~isbg & ~hit & clear).sum()), "pixels": int(clear.sum()),
                     "triangles": 3200})
    return rows


def _moller_trumbore(o, d, v0, v1, v2, dtype=np.float32):
    """Textbook Moeller-Trumbore, edges tested with u >= 0, v >= 0, u + v <= 1 in float32."""
    o = o.astype(dtype)
    d = d.astype(dtype)
    e1 = (v1 - v0).astype(dtype)
    e2 = (v2 - v0).astype(dtype)
    pv = np.cross(d, e2)
    det = np.sum(e1 * pv, axis=-1)
    inv = (dtype(1) / det).astype(dtype)
    tv = o - v0.astype(dtype)
    u = np.sum(tv * pv, axis=-1) * inv
    qv = np.cross(tv, e1)
    v = np.sum(d * qv, axis=-1) * inv
    t = np.sum(e2 * qv, axis=-1) * inv
    return (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)


def naive_watertight(W=96, H=72, offset=0.0):
    """Background pixels of the inside-the-mesh view with float32 Moeller-Trumbore."""
    text, verts, tris, eye = inside_mesh_scene(offset=offset)
    o, d = _camera_rays(eye, (0.3, 1, 0.45), (0, 0, 1), 60, W, H, np.float32)
    V = np.array(verts, np.float32)
    hit = np.zeros((H, W), bool)
    with np.errstate(all="ignore"):
        for a, b, c in tris:
            hit |= _moller_trumbore(o, d, V[a], V[b], V[c])
    return int((~hit).sum())


# ---------------------------------------------------------------------------
# 4. tori: radius ratios, rays along the axis and tangent to the tube

def torus_scene(R, r, view):
    """A torus of R + r = 1 about +z; 'axis': the camera on the axis looking down it;
    'side': in the torus's plane, looking at it edge-on (rays tangent to the tube at the
    silhouette, and grazing both walls of the hole)."""
    if view == "axis":
        cam = "0 0 4   0 0 -1   0 1 0   20"
    else:
        cam = "0 -4 0.0   0 1 0   0 0 1   20"
    return (HEADER + f"#camera {cam}\n#background {f(*BG)}\n#ambient 1 1 1\n"
            "#material -n obj -- 0.6 0.6 0.6  0 0 0  0 0 0  0 0 0  0 0 1\n"
            f"#torus -m obj -- 0 0 0  {f(R, r)}\n#rayfile_end\n")


def torus_expected(R, r, view, W, H, margin=2e-3):
    """float64 hit/miss of each pixel-centre ray: the distance from the ray to the core circle
    (minimised over the circle's angle on a fine grid, then refined) is below r. Rays within
    `margin` x (R + r) of grazing are left out (either answer is right)."""
    if view == "axis":
        o, d = _camera_rays((0, 0, 4), (0, 0, -1), (0, 1, 0), 20, W, H, np.float64)
    else:
        o, d = _camera_rays((0, -4, 0), (0, 1, 0), (0, 0, 1), 20, W, H, np.float64)
    o = o.reshape(-1, 3)
    d = d.reshape(-1, 3)

    def dist(phi):
        q = np.stack([R * np.cos(phi), R * np.sin(phi), np.zeros_like(phi)], -1)  # (N, K, 3)
        w = q - o[:, None, :]
        t = np.sum(w * d[:, None, :], -1)
        perp = w - t[..., None] * d[:, None, :]
        return np.linalg.norm(perp, axis=-1)

    phi = np.linspace(0, 2 * np.pi, 721)[None, :].repeat(len(o), 0)
    dd = dist(phi)
    k = np.argmin(dd, axis=1)
    best = phi[np.arange(len(o)), k]
    step = 2 * np.pi / 720
    for _ in range(30):  # golden-section-like refinement around the grid minimum
        cand = best[:, None] + np.linspace(-step, step, 9)[None, :]
        dc = dist(cand)
        best = cand[np.arange(len(o)), np.argmin(dc, axis=1)]
        step /= 4
    dmin = dist(best[:, None])[:, 0]
    if R == 0:
        dmin = np.linalg.norm(np.cross(o, d), axis=-1)
    hit = dmin < r
    clear = np.abs(dmin - r) > margin * (R + r)
    return hit.reshape(H, W), clear.reshape(H, W)


def naive_torus_quartic(R, r, view, W, H, dtype=np.float32):
    """Hit/miss with the textbook quartic: coefficients formed in float32 (the loss),
    roots by numpy (float64 companion matrix). The origin is 4 (R + r) from the centre."""
    if view == "axis":
        o, d = _camera_rays((0, 0, 4), (0, 0, -1), (0, 1, 0), 20, W, H, dtype)
    else:
        o, d = _camera_rays((0, -4, 0), (0, 1, 0), (0, 0, 1), 20, W, H, dtype)
    o = o.reshape(-1, 3)
    d = d.reshape(-1, 3)
    R2, r2 = dtype(R * R), dtype(r * r)
    od = np.sum(o * d, -1)
    oo = np.sum(o * o, -1)
    k = oo - R2 - r2
    c4 = np.ones_like(od)
    c3 = 4 * od
    c2 = 2 * k + 4 * od * od + 4 * R2 * d[:, 2] * d[:, 2]
    c1 = 4 * k * od + 8 * R2 * o[:, 2] * d[:, 2]
    c0 = k * k - 4 * R2 * (r2 - o[:, 2] * o[:, 2])
    hit = np.zeros(len(o), bool)
    for i in range(len(o)):
        rt = np.roots([c4[i], c3[i], c2[i], c1[i], c0[i]])
        re = rt[np.abs(rt.imag) <= 1e-6 * np.maximum(1, np.abs(rt.real))].real
        hit[i] = np.any(re > 0)
    return hit.reshape(H, W)


def torus_case(ratios, W=64, H=48, precisions=("float",), naive=True):
    """r/R ratios with R + r = 1. Per view: holes (expected hit, background) and extra hits."""
    rows = []
    for q in ratios:
        R = 1.0 / (1.0 + q)
        r = 1.0 - R
        for view in ("axis", "side"):
            hit, clear = torus_expected(R, r, view, W, H)
            row = {"ratio": q, "R": R, "r": r, "view": view, "pixels": int(clear.sum())}
            for prec in precisions:
                img, st = render(torus_scene(R, r, view), "-z", W, H, "--precision", prec,
                                 name=f"torus-{q:g}-{view}-{prec}")
                isbg = np.all(np.abs(img - np.array(BG)) < 1e-3, axis=-1)
                row[f"hole_{prec}"] = int((isbg & hit & clear).sum())
                row[f"extra_{prec}"] = int((~isbg & ~hit & clear).sum())
                row[f"speck_{prec}"] = speckles(to_8bit(img), np.repeat(np.where(hit, 0.6, 0.0)[..., None], 3, -1))
            if naive:
                nh = naive_torus_quartic(R, r, view, W, H)
                row["hole_naive"] = int((~nh & hit & clear).sum())
                row["extra_naive"] = int((nh & ~hit & clear).sum())
            rows.append(row)
    return rows


# ---------------------------------------------------------------------------
# 5. total internal reflection at the maximum depth

def tir_scene(kind="rod", refind=1.5):
    """'rod': a long glass box lit from one end, seen from the side: rays entering its end
    bounce off the walls by total internal reflection until the depth runs out.
    'sphere': a glass ball (refind) in front of a chequered wall."""
    mats = ("#material -n glass -- 0 0 0  0.9 0.95 1  0.2 0.2 0.2  0 0 0  0.9 0.9 " + f"{refind}\n"
            "#material -n a -- 0.4 0.4 0.4  0.8 0.8 0.8  0 0 0  0 0 0  0 0 1\n"
            "#material -n b -- 0.05 0.05 0.3  0.1 0.1 0.6  0 0 0  0 0 0  0 0 1\n")
    lights = "#light_point -- 1 1 1  -3 -4 6  1 0 0\n#light_dir -- 0.4 0.4 0.4  0.3 0.5 -1\n"
    if kind == "rod":
        geo = ("#group_begin -- #rotate 20 0 0 1  #box -m glass -- 0 0 0.6  6 0.5 0.5 #group_end\n"
               "#triangle -m a -- -8 -8 0   8 -8 0   8 8 0\n#triangle -m b -- -8 -8 0   8 8 0   -8 8 0\n")
        cam = "0 -6 3   0 6 -2.2   0 0 1   30"
    else:
        geo = (f"#sphere -m glass -- 0 0 1  1\n#triangle -m a -- -6 3 -2   6 3 -2   6 3 6\n"
               "#triangle -m b -- -6 3 -2   6 3 6   -6 3 6\n"
               "#triangle -m a -- -6 -6 0   6 -6 0   6 6 0\n#triangle -m b -- -6 -6 0   6 6 0   -6 6 0\n")
        cam = "0 -6 1.5   0 6 -0.3   0 0 1   22"
    return HEADER + f"#camera {cam}\n#background {f(*BG)}\n#ambient 0.2 0.2 0.2\n" + lights + mats + geo + \
        "#rayfile_end\n"


def tir_case(kind="rod", refind=1.5, depths=(1, 2, 4, 8, 16, 32, 64), W=96, H=72):
    """Per depth: non-finite and speckle pixels, traversal/ray-stack overflow counts, rays per
    pixel, and the change from the previous depth; plus float against double at the deepest."""
    text = tir_scene(kind, refind)
    rows, prev = [], None
    imgs = {}
    for r in depths:
        img, st = render(text, "-z", W, H, "-r", r, name=f"tir-{kind}-{r}")
        imgs[r] = img
        row = {"kind": kind, "refind": refind, "depth": r, "nonfinite": int((~np.isfinite(img)).any(-1).sum()),
               "overflow": float(st.stack_overflows), "loop_limits": float(st.loop_limits),
               "rays_per_pixel": st.rays / (W * H), "max": float(np.nanmax(img)),
               "change": float(np.sqrt(np.mean((img - prev) ** 2))) if prev is not None else float("nan")}
        prev = img
        rows.append(row)
    top = depths[-1]
    dbl, _ = render(text, "-z", W, H, "-r", top, "--precision", "double", name=f"tir-{kind}-{top}-d")
    rows[-1]["float_vs_double_rmse"] = float(np.sqrt(np.mean((imgs[top] - dbl) ** 2)))
    rows[-1]["float_vs_double_max"] = float(np.max(np.abs(imgs[top] - dbl)))
    rows[-1]["speck"] = speckles(to_8bit(imgs[top]), dbl)
    return rows


# ---------------------------------------------------------------------------
# precision of refraction on the benchmark scenes

def precision_case(scene, options):
    """RMSE and max |float - double| of one scene (same seed and options)."""
    with Session(str(scene), *options) as s:
        a, sa = s.render_native()
    with Session(str(scene), *options, "--precision", "double") as s:
        b, sb = s.render_native()
    d = a.astype(np.float64) - b
    return {"scene": str(scene), "options": " ".join(map(str, options)), "rmse": float(np.sqrt(np.mean(d * d))),
            "max": float(np.max(np.abs(d))), "pixels_over_1_255": int((np.abs(d) > 1 / 255).any(-1).sum()),
            "float_s": sa.render_seconds, "double_s": sb.render_seconds}


# ---------------------------------------------------------------------------
# 6. CSG with coincident faces

def _box(c, s, m):
    return f"#box -m {m} -- {f(*c, *s)}\n"


def csg_scenes(scale=1.0):
    """(name, CSG scene, trusted scene) with faces of the two operands exactly coincident; the
    trusted scene is the same solid without coincidence (a plain box, or B made taller)."""
    S = lambda *xs: tuple(scale * x for x in xs)  # noqa: E731
    head = (HEADER + f"#camera {f(*S(2.2, -5.0, 4.2))}  -2.2 5 -3.4  0 0 1  24\n#background {f(*BG)}\n"
            "#ambient 0.2 0.2 0.2\n#light_point -- 1 1 1  " + f(*S(-3, -4, 6)) + "  1 0 0\n"
            "#material -n a -- 0.3 0.1 0.1  0.8 0.2 0.2  0.3 0.3 0.3  0 0 0  0.5 0 1\n"
            "#material -n b -- 0.1 0.1 0.3  0.2 0.2 0.8  0.3 0.3 0.3  0 0 0  0.5 0 1\n"
            f"#triangle -m a -- {f(*S(-4, -4, 0), *S(4, -4, 0), *S(4, 4, 0))}\n"
            f"#triangle -m a -- {f(*S(-4, -4, 0), *S(4, 4, 0), *S(-4, 4, 0))}\n")
    csg = lambda op, A, B: f"#csg_begin -o {op} --\n{A}{B}#csg_end\n"  # noqa: E731
    out = []
    # union of two boxes stacked with a shared face (z = 1) and coincident sides: one box 2 x 2 x 2
    out.append(("union, shared and coincident faces",
                head + csg("union", _box(S(0, 0, 0.5), S(2, 2, 1), "a"), _box(S(0, 0, 1.5), S(2, 2, 1), "a")),
                head + _box(S(0, 0, 1), S(2, 2, 2), "a")))
    # intersection with coincident x and z faces: the lower half box
    out.append(("intersection, coincident faces",
                head + csg("intersection", _box(S(0, 0, 1), S(2, 2, 2), "a"), _box(S(0, 0, 0.5), S(2, 4, 1), "a")),
                head + _box(S(0, 0, 0.5), S(2, 2, 1), "a")))
    # a pocket: A - B with B's top face on A's top face; trusted: B made taller
    out.append(("difference, coincident top face (a pocket)",
                head + csg("difference", _box(S(0, 0, 1), S(2, 2, 2), "a"), _box(S(0, 0, 1.5), S(1, 1, 1), "b")),
                head + csg("difference", _box(S(0, 0, 1), S(2, 2, 2), "a"), _box(S(0, 0, 2), S(1, 1, 2), "b"))))
    # a slot through the whole box: B's side faces on A's (x = +-1)
    out.append(("difference, coincident side faces (a slot)",
                head + csg("difference", _box(S(0, 0, 1), S(2, 2, 2), "a"), _box(S(0, 0, 1.5), S(2, 0.6, 1), "b")),
                head + csg("difference", _box(S(0, 0, 1), S(2, 2, 2), "a"), _box(S(0, 0, 1.75), S(3, 0.6, 1.5), "b"))))
    return out


def csg_case(scales=(1.0,), W=96, H=72, precisions=("float",)):
    rows = []
    for s in scales:
        for name, text, trusted_text in csg_scenes(s):
            trusted, _ = render(trusted_text, "-z", W, H, "--precision", "double", name="csg-trusted")
            for prec in precisions:
                img, st = render(text, "-z", W, H, "--precision", prec, name="csg")
                c = compare(img, trusted)
                c.update(case=name, scale=s, precision=prec, loop_limits=float(st.loop_limits))
                rows.append(c)
    return rows
