"""An independent float64 reference ray tracer for small scenes (shading tests).

Written from the specs, not from the kernels:
  /work/shared/spec/ray-format.md  sections 5, 6 (camera, lights, materials,
      primitive conventions, FALL2002 16-number row-major matrices, FALL2005
      #translate/#rotate/#scale applied in the order written), 9 (camera rays)
  /work/shared/spec/extensions.md  8.1 (shading formula), 8.2 (hard shadows),
      8.3 (recursion, weights, contribution limit, refraction, TIR), 8.6
      (8-bit conversion).

A scene is a plain dict; `write_ray(scene)` emits the same scene as RAY text,
so the renderer under test and this reference read one source of truth:

    scene = {
        "version": "FALL2005",            # or "FALL2002" (groups use "matrix")
        "camera": {"eye": (0, 0, 5), "dir": (0, 0, -1), "up": (0, 1, 0), "half_angle": 20},
        "background": (0, 0, 0), "ambient": (0, 0, 0),
        "lights": [{"type": "dir", "color": c, "dir": d},
                   {"type": "point", "color": c, "pos": p, "atten": (c, l, q)},
                   {"type": "spot", "color": c, "pos": p, "dir": d, "atten": (c, l, q),
                    "cutoff": deg, "dropoff": x}],
        "materials": {"name": {"ambient": .., "diffuse": .., "specular": .., "emissive": ..,
                               "kshine": .., "ktrans": .., "refind": ..}},
        "objects": [{"type": "sphere", "material": "name", "center": c, "radius": r},
                    {"type": "triangle", "material": m, "v": (v0, v1, v2)},
                    {"type": "box", "material": m, "center": c, "size": s},
                    {"type": "cylinder", "material": m, "base": b, "radius": r, "length": l, "closed": bool},
                    {"type": "cone", "material": m, "base": b, "radius": r, "height": h, "closed": bool},
                    {"type": "torus", "material": m, "center": c, "R": R, "r": r},
                    {"type": "group", "transform": [("translate", x, y, z), ("rotate", deg, ax, ay, az),
                                                    ("scale", sx, sy, sz)], "children": [...]},
                    {"type": "group", "matrix": [16 numbers, row by row], "children": [...]}],
    }

Normals: every primitive's object-space normal (outward for the closed ones,
(v1-v0)x(v2-v0) of the file's vertices for triangles) goes to world space by
the inverse transpose of the object-to-world matrix (extensions.md 8.1).

`render(scene, W, H, depth, contribution, color_shadows=False)` (the last is
rt's -k, 8.2) returns a `RefImage`: the float64
radiance E (H, W, 3), row 0 at the top, and per pixel a 64-bit signature of
every discrete decision taken in that pixel's ray tree (which primitive each
ray hit, for each light front/behind, shadowed or not, inside the spot cone
or not, total internal reflection, which child rays were cast). Where a
pixel's 3x3 neighbourhood shares one signature, the image is smooth there
and a float32 renderer must agree closely; elsewhere a hit or a shadow test
may legitimately flip.

`mutations` switch on deliberate bugs (used by the tests to prove that a
comparison can fail): "no_attenuation", "spot_exponent_unscaled",
"pow00_zero", "shadow_past_light", "no_behind_term", "tir_grazing", "no_shadows",
"color_shadow_once".
"""
import math

import numpy as np

_MIX = np.uint64(0x100000001B3)  # FNV-1a prime


def _v3(x):
    return np.asarray(x, dtype=np.float64).reshape(3)


def _unit(v):
    v = _v3(v)
    return v / np.linalg.norm(v)


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _normalize_rows(v):
    return v / np.linalg.norm(v, axis=1, keepdims=True)


# --------------------------------------------------------------------------
# transforms (ray-format.md 6.1): column vectors, M p; translation in column 4


def translate(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def scale(x, y, z):
    return np.diag([x, y, z, 1.0])


def rotate(deg, ax, ay, az):
    """Right-handed (counter-clockwise) rotation about the normalised axis (Rodrigues)."""
    k = _unit((ax, ay, az))
    a = math.radians(deg)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + math.sin(a) * K + (1 - math.cos(a)) * (K @ K)
    return m


def group_matrix(group):
    if "matrix" in group:
        m = np.array(group["matrix"], dtype=np.float64).reshape(4, 4)  # row by row
        m[3] = (0, 0, 0, 1)  # the bottom row is read but ignored (affine)
        return m
    m = np.eye(4)
    for op in group.get("transform", ()):  # M = T1 T2 ... Tn: the last applies first
        name, args = op[0], op[1:]
        m = m @ {"translate": translate, "rotate": rotate, "scale": scale}[name](*args)
    return m


# --------------------------------------------------------------------------
# RAY writer


def _num(x):
    x = float(x)
    if x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(x)


def _nums(*xs):
    out = []
    for x in xs:
        if np.ndim(x):
            out.extend(_num(v) for v in np.ravel(x))
        else:
            out.append(_num(x))
    return " ".join(out)


def write_ray(scene):
    version = scene.get("version", "FALL2005")
    lines = [f"#version HMCCS155{version}"]
    c = scene["camera"]
    lines.append(f"#camera {_nums(c['eye'], c['dir'], c['up'], c['half_angle'])}")
    lines.append(f"#background {_nums(scene.get('background', (0, 0, 0)))}")
    lines.append(f"#ambient {_nums(scene.get('ambient', (0, 0, 0)))}")
    for L in scene.get("lights", ()):
        if L["type"] == "dir":
            lines.append(f"#light_dir -- {_nums(L['color'], L['dir'])}")
        elif L["type"] == "point":
            lines.append(f"#light_point -- {_nums(L['color'], L['pos'], L.get('atten', (1, 0, 0)))}")
        elif L["type"] == "spot":
            lines.append(
                f"#light_spot -- {_nums(L['color'], L['pos'], L['dir'], L.get('atten', (1, 0, 0)))} "
                f"{_nums(L['cutoff'], L['dropoff'])}"
            )
        else:
            raise ValueError(L["type"])
    for name, m in scene["materials"].items():
        lines.append(
            f"#material -n {name} -- {_nums(m.get('ambient', (0, 0, 0)), m.get('diffuse', (0, 0, 0)))} "
            f"{_nums(m.get('specular', (0, 0, 0)), m.get('emissive', (0, 0, 0)))} "
            f"{_nums(m.get('kshine', 0), m.get('ktrans', 0), m.get('refind', 1))}"
        )

    def shape(o, ind):
        t, mat = o["type"], o.get("material")
        pad = "  " * ind
        if t == "group":
            if "matrix" in o:
                if version != "FALL2002":
                    raise ValueError("a 16-number group matrix needs version FALL2002")
                head = _nums(o["matrix"])
            else:
                if version != "FALL2005" and o.get("transform"):
                    raise ValueError("#translate/#rotate/#scale need version FALL2005")
                head = " ".join(f"#{op[0]} {_nums(*op[1:])}" for op in o.get("transform", ()))
            lines.append(f"{pad}#group_begin -- {head}")
            for ch in o["children"]:
                shape(ch, ind + 1)
            lines.append(f"{pad}#group_end")
        elif t == "sphere":
            lines.append(f"{pad}#sphere -m {mat} -- {_nums(o['center'], o['radius'])}")
        elif t == "triangle":
            lines.append(f"{pad}#triangle -m {mat} -- {_nums(*o['v'])}")
        elif t == "box":
            lines.append(f"{pad}#box -m {mat} -- {_nums(o['center'], o['size'])}")
        elif t == "cylinder":
            cl = " -c" if o.get("closed") else ""
            lines.append(f"{pad}#cylinder -m {mat}{cl} -- {_nums(o['base'], o['radius'], o['length'])}")
        elif t == "cone":
            cl = " -c" if o.get("closed") else ""
            lines.append(f"{pad}#cone -m {mat}{cl} -- {_nums(o['base'], o['radius'], o['height'])}")
        elif t == "torus":
            lines.append(f"{pad}#torus -m {mat} -- {_nums(o['center'], o['R'], o['r'])}")
        else:
            raise ValueError(t)

    for o in scene["objects"]:
        shape(o, 0)
    lines.append("#rayfile_end")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------
# primitives, in object space. hit(O, D, tmin, tmax) -> (t, n): t = inf where
# there is no hit in (tmin, tmax); n the (unnormalised) outward object normal.


def _first_root(cands, tmin, tmax):
    """cands: list of (t, n) arrays; the smallest t in (tmin, tmax) per ray."""
    N = len(cands[0][0])
    best = np.full(N, np.inf)
    bn = np.zeros((N, 3))
    for t, n in cands:
        ok = (t > tmin) & (t < tmax) & (t < best)
        best[ok] = t[ok]
        bn[ok] = n[ok]
    return best, bn


def _quadratic(a, b, c):
    """Roots of a t^2 + b t + c (a > 0 assumed where real); nan where none."""
    disc = b * b - 4 * a * c
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.sqrt(np.where(disc >= 0, disc, np.nan))
        q = -0.5 * (b + np.copysign(s, b))
        r0, r1 = q / a, c / q
        lin = a == 0  # degenerate: linear b t + c = 0
        r0 = np.where(lin, -c / b, r0)
        r1 = np.where(lin, np.nan, r1)
    return np.fmin(r0, r1), np.fmax(r0, r1)


class Sphere:
    def __init__(self, o):
        self.c, self.r = _v3(o["center"]), abs(float(o["radius"]))

    def hit(self, O, D, tmin, tmax):
        f = O - self.c
        t0, t1 = _quadratic(_dot(D, D), 2 * _dot(f, D), _dot(f, f) - self.r**2)
        P0, P1 = (O + t0[:, None] * D) - self.c, (O + t1[:, None] * D) - self.c
        return _first_root([(t0, P0), (t1, P1)], tmin, tmax)


class Triangle:
    def __init__(self, o):
        self.v0, self.v1, self.v2 = (_v3(v) for v in o["v"])
        self.n = np.cross(self.v1 - self.v0, self.v2 - self.v0)

    def hit(self, O, D, tmin, tmax):
        e1, e2 = self.v1 - self.v0, self.v2 - self.v0
        pv = np.cross(D, e2)
        det = pv @ e1
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = 1.0 / det
            s = O - self.v0
            u = _dot(s, pv) * inv
            qv = np.cross(s, e1)
            v = _dot(D, qv) * inv
            t = (qv @ e2) * inv
            ok = (det != 0) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > tmin) & (t < tmax)
        return np.where(ok, t, np.inf), np.broadcast_to(self.n, O.shape).copy()


class Box:
    def __init__(self, o):
        c, s = _v3(o["center"]), np.abs(_v3(o["size"]))
        self.lo, self.hi = c - s / 2, c + s / 2

    def hit(self, O, D, tmin, tmax):
        with np.errstate(invalid="ignore", divide="ignore"):
            ta, tb = (self.lo - O) / D, (self.hi - O) / D
        tn, tf = np.fmin(ta, tb), np.fmax(ta, tb)
        an, af = np.argmax(tn, axis=1), np.argmin(tf, axis=1)
        idx = np.arange(len(O))
        tnear, tfar = tn[idx, an], tf[idx, af]
        valid = tnear <= tfar
        nn = np.zeros_like(O)
        nn[idx, an] = -np.sign(D[idx, an])  # entering face: against the ray
        nf = np.zeros_like(O)
        nf[idx, af] = np.sign(D[idx, af])  # leaving face: along the ray
        inf = np.full(len(O), np.inf)
        return _first_root([(np.where(valid, tnear, inf), nn), (np.where(valid, tfar, inf), nf)], tmin, tmax)


class Cylinder:
    """x^2 + y^2 = r^2 about the axis through b, bz <= z <= bz + length; caps with -c."""

    def __init__(self, o):
        self.b, self.r, self.L = _v3(o["base"]), float(o["radius"]), float(o["length"])
        self.closed = bool(o.get("closed"))

    def hit(self, O, D, tmin, tmax):
        X = O - self.b
        a = D[:, 0] ** 2 + D[:, 1] ** 2
        b = 2 * (X[:, 0] * D[:, 0] + X[:, 1] * D[:, 1])
        c = X[:, 0] ** 2 + X[:, 1] ** 2 - self.r**2
        with np.errstate(invalid="ignore", divide="ignore"):
            t0, t1 = _quadratic(a, b, c)
        cands = []
        for t in (t0, t1):
            P = X + t[:, None] * D
            ok = (P[:, 2] >= 0) & (P[:, 2] <= self.L)
            n = P.copy()
            n[:, 2] = 0
            cands.append((np.where(ok, t, np.inf), n))
        if self.closed:
            for z, s in ((0.0, -1.0), (self.L, 1.0)):
                with np.errstate(invalid="ignore", divide="ignore"):
                    t = (z - X[:, 2]) / D[:, 2]
                P = X + t[:, None] * D
                ok = P[:, 0] ** 2 + P[:, 1] ** 2 <= self.r**2
                n = np.zeros_like(O)
                n[:, 2] = s
                cands.append((np.where(ok, t, np.inf), n))
        return _first_root(cands, tmin, tmax)


class Cone:
    """x^2 + y^2 = (r/h)^2 (z - bz - h)^2 with 0 <= z - bz <= h (apex at b + h z); base disk with -c."""

    def __init__(self, o):
        self.b, self.r, self.h = _v3(o["base"]), float(o["radius"]), float(o["height"])
        self.closed = bool(o.get("closed"))

    def hit(self, O, D, tmin, tmax):
        k2 = (self.r / self.h) ** 2
        X = O - (self.b + np.array([0, 0, self.h]))  # relative to the apex
        a = D[:, 0] ** 2 + D[:, 1] ** 2 - k2 * D[:, 2] ** 2
        b = 2 * (X[:, 0] * D[:, 0] + X[:, 1] * D[:, 1] - k2 * X[:, 2] * D[:, 2])
        c = X[:, 0] ** 2 + X[:, 1] ** 2 - k2 * X[:, 2] ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            t0, t1 = _quadratic(a, b, c)
        cands = []
        for t in (t0, t1):
            P = X + t[:, None] * D
            ok = (P[:, 2] >= -self.h) & (P[:, 2] <= 0)
            n = P.copy()
            n[:, 2] = -k2 * P[:, 2]  # gradient of x^2 + y^2 - k^2 z^2: outward
            cands.append((np.where(ok, t, np.inf), n))
        if self.closed:
            with np.errstate(invalid="ignore", divide="ignore"):
                t = (-self.h - X[:, 2]) / D[:, 2]
            P = X + t[:, None] * D
            ok = P[:, 0] ** 2 + P[:, 1] ** 2 <= self.r**2
            n = np.zeros_like(O)
            n[:, 2] = -1
            cands.append((np.where(ok, t, np.inf), n))
        return _first_root(cands, tmin, tmax)


class Torus:
    """(|p-c|^2 + R^2 - r^2)^2 = 4 R^2 ((x-cx)^2 + (y-cy)^2): the quartic by np.roots, Newton-polished."""

    def __init__(self, o):
        self.c, self.R, self.r = _v3(o["center"]), float(o["R"]), float(o["r"])

    def _F(self, P):
        s = _dot(P, P) + self.R**2 - self.r**2
        return s * s - 4 * self.R**2 * (P[:, 0] ** 2 + P[:, 1] ** 2)

    def hit(self, O, D, tmin, tmax):
        N = len(O)
        t = np.full(N, np.inf)
        n = np.zeros((N, 3))
        X = O - self.c
        R2, r2 = self.R**2, self.r**2
        # bounding sphere |p| <= R + r
        bs = _quadratic(_dot(D, D), 2 * _dot(X, D), _dot(X, X) - (self.R + self.r) ** 2)
        cand = np.nonzero(np.isfinite(bs[1]) & (bs[1] > tmin))[0]
        for i in cand:
            x, d = X[i], D[i]
            a = d @ d
            b = 2 * (x @ d)
            c = x @ x + R2 - r2
            coef = [
                a * a,
                2 * a * b,
                b * b + 2 * a * c - 4 * R2 * (d[0] ** 2 + d[1] ** 2),
                2 * b * c - 8 * R2 * (x[0] * d[0] + x[1] * d[1]),
                c * c - 4 * R2 * (x[0] ** 2 + x[1] ** 2),
            ]
            roots = np.roots(coef)
            best = np.inf
            for z in roots:
                if abs(z.imag) > 1e-5 * (1 + abs(z.real)):
                    continue
                s = z.real
                for _ in range(4):  # Newton polish in float64
                    f = np.polyval(coef, s)
                    df = np.polyval(np.polyder(coef), s)
                    if df == 0:
                        break
                    s -= f / df
                P = x + s * d
                if abs(self._F(P[None])[0]) > 1e-7 * (self.R + self.r) ** 4:
                    continue
                if tmin < s < min(tmax[i], best):
                    best = s
            if np.isfinite(best):
                P = x + best * d
                t[i] = best
                n[i] = 4 * (P @ P + R2 - r2) * P - 8 * R2 * np.array([P[0], P[1], 0.0])
        return t, n


_PRIMS = {"sphere": Sphere, "triangle": Triangle, "box": Box, "cylinder": Cylinder, "cone": Cone, "torus": Torus}


# --------------------------------------------------------------------------
# the tracer


class RefImage:
    def __init__(self, E, sig, hit, shadowed, tir, spot_in, spot_out, maxdepth, behind):
        self.E = E  # (H, W, 3) float64 radiance
        self.sig = sig  # (H, W) uint64 signature of the pixel's ray tree
        self.hit = hit  # (H, W) int: index of the primitive the camera ray hits, -1 none
        self.shadowed = shadowed  # (H, W) bool: some light blocked at the camera ray's hit
        self.tir = tir  # (H, W) bool: total internal reflection somewhere in the tree
        self.spot_in = spot_in  # (H, W) bool: camera hit inside some spot light's cone
        self.spot_out = spot_out  # (H, W) bool: camera hit outside some spot light's cone
        self.maxdepth = maxdepth  # (H, W) int: deepest ray level that hit something
        self.behind = behind  # (H, W) bool: some visible light behind the surface at the camera hit

    def interior(self):
        """Pixels whose 3x3 neighbourhood (clipped to the image) has one signature."""
        s = self.sig
        H, W = s.shape
        p = np.pad(s, 1, mode="edge")
        ok = np.ones((H, W), bool)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                ok &= p[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] == s
        return ok


class Reference:
    def __init__(self, scene, mutations=()):
        self.scene = scene
        self.mut = set(mutations)
        unknown = self.mut - {"no_attenuation", "spot_exponent_unscaled", "pow00_zero", "shadow_past_light",
                              "no_behind_term", "tir_grazing", "no_shadows", "color_shadow_once"}
        if unknown:
            raise ValueError(unknown)
        self.prims = []  # (primitive, world-to-object 4x4, material index)
        self.mat_names = list(scene["materials"])
        mats = [scene["materials"][k] for k in self.mat_names]

        def m3(m, key):
            return np.array([_v3(x.get(key, (0, 0, 0))) for x in m])

        self.CA, self.CD, self.CS, self.CE = (m3(mats, k) for k in ("ambient", "diffuse", "specular", "emissive"))
        # kshine clamped to [0,1] then x128; ktrans clamped to [0,1]; refind < 1 -> 1 (8.1)
        self.shine = np.array([128.0 * min(max(float(x.get("kshine", 0)), 0.0), 1.0) for x in mats])
        self.kt = np.array([min(max(float(x.get("ktrans", 0)), 0.0), 1.0) for x in mats])
        self.refind = np.array([max(float(x.get("refind", 1)), 1.0) for x in mats])

        def walk(objs, M):
            for o in objs:
                if o["type"] == "group":
                    walk(o["children"], M @ group_matrix(o))
                else:
                    self.prims.append((_PRIMS[o["type"]](o), np.linalg.inv(M), self.mat_names.index(o["material"])))

        walk(scene["objects"], np.eye(4))
        self.pmat = np.array([m for _, _, m in self.prims], dtype=np.int64)
        self.lights = []
        for L in scene.get("lights", ()):
            d = dict(L)
            d["color"] = _v3(L["color"])
            if L["type"] in ("point", "spot"):
                c, l, q = (max(float(x), 0.0) for x in L.get("atten", (1, 0, 0)))  # sanitised (8.1)
                if c == 0 and l == 0 and q == 0:
                    c = 1.0
                d["atten"] = (c, l, q)
                d["pos"] = _v3(L["pos"])
            if L["type"] in ("dir", "spot"):
                d["dir"] = _unit(L["dir"])
            if L["type"] == "spot":
                d["cos_cutoff"] = math.cos(math.radians(float(L["cutoff"])))
                drop = min(max(float(L["dropoff"]), 0.0), 1.0)
                d["exponent"] = drop if "spot_exponent_unscaled" in self.mut else 128.0 * drop
            self.lights.append(d)
        self.bg = _v3(scene.get("background", (0, 0, 0)))
        self.IA = _v3(scene.get("ambient", (0, 0, 0)))
        self.eps = 1e-9  # float64: the spawn offset can be tiny

    # ray-scene queries --------------------------------------------------
    def intersect(self, O, D, tmin, tmax):
        N = len(O)
        best = np.broadcast_to(np.asarray(tmax, np.float64), (N,)).copy()
        prim = np.full(N, -1)
        nrm = np.zeros((N, 3))
        for k, (p, Wo, _) in enumerate(self.prims):
            A, tr = Wo[:3, :3], Wo[:3, 3]
            t, n = p.hit(O @ A.T + tr, D @ A.T, tmin, best)
            upd = t < best
            best[upd] = t[upd]
            prim[upd] = k
            nrm[upd] = n[upd] @ A  # inverse transpose: (A^T n)^T = n^T A
        hit = prim >= 0
        nrm[hit] = _normalize_rows(nrm[hit])
        return hit, best, prim, nrm

    def occluded(self, O, D, tmax):
        hit, _, _, _ = self.intersect(O, D, 0.0, tmax)
        return hit

    def color_shadow(self, O, D, tmax):
        """-k (8.2): CH = product of CD * kt over every surface crossed before tmax.
        Returns (CH (n, 3), number of surfaces crossed)."""
        n = len(O)
        ch = np.ones((n, 3))
        count = np.zeros(n, np.int64)
        tmin = np.zeros(n)
        act = np.arange(n)
        for _ in range(256):
            if not len(act):
                break
            # one ray at a time where tmin differs: the query takes a scalar tmin, so shift origins
            Os = O[act] + tmin[act, None] * D[act]
            hit, t, prim, _ = self.intersect(Os, D[act], 0.0, tmax[act] - tmin[act])
            mi = self.pmat[prim[hit]]
            h = act[hit]
            ch[h] *= self.CD[mi] * self.kt[mi][:, None]
            count[h] += 1
            tmin[h] += t[hit] + 1e-9 * (1 + t[hit])
            act = h[ch[h].max(axis=1) > 0]
            if "color_shadow_once" in self.mut:
                break
        return ch, count

    # the tracer ----------------------------------------------------------
    def render(self, W, H, depth=0, contribution=0.0, color_shadows=False):
        self.color_shadows = bool(color_shadows)
        cam = self.scene["camera"]
        eye, fdir = _v3(cam["eye"]), _unit(cam["dir"])
        right = _unit(np.cross(fdir, _v3(cam["up"])))
        up = _unit(np.cross(right, fdir))
        Dd = (H / 2) / math.tan(math.radians(float(cam["half_angle"])))
        jj, ii = np.mgrid[0:H, 0:W]
        ii, jj = ii.ravel().astype(np.float64), jj.ravel().astype(np.float64)
        D = Dd * fdir + (H / 2 - jj - 0.5)[:, None] * up + (ii + 0.5 - W / 2)[:, None] * right
        D = _normalize_rows(D)
        O = np.broadcast_to(eye, D.shape).copy()
        n = W * H
        self.E = np.zeros((n, 3))
        self.sig = np.full(n, np.uint64(0xCBF29CE484222325))
        self.hit0 = np.full(n, -1)
        self.shadowed0 = np.zeros(n, bool)
        self.tir = np.zeros(n, bool)
        self.spot_in0 = np.zeros(n, bool)
        self.spot_out0 = np.zeros(n, bool)
        self.behind0 = np.zeros(n, bool)
        self.maxdepth = np.full(n, -1)
        self.depth, self.limit = int(depth), float(contribution)
        self._trace(O, D, np.ones((n, 3)), 0, np.arange(n))
        r = lambda a: a.reshape(H, W)  # noqa: E731
        return RefImage(self.E.reshape(H, W, 3), r(self.sig), r(self.hit0), r(self.shadowed0), r(self.tir),
                        r(self.spot_in0), r(self.spot_out0), r(self.maxdepth), r(self.behind0))

    def _mix(self, pix, vals):
        s = self.sig[pix] ^ np.asarray(vals).astype(np.uint64)
        self.sig[pix] = s * _MIX

    def _trace(self, O, D, w, level, pix):
        hit, t, prim, Ng = self.intersect(O, D, 0.0, np.inf)
        self._mix(pix, prim + 1)
        miss = ~hit
        self.E[pix[miss]] += w[miss] * self.bg
        if not hit.any():
            return
        O, D, w, pix, t, prim, Ng = O[hit], D[hit], w[hit], pix[hit], t[hit], prim[hit], Ng[hit]
        self.maxdepth[pix] = np.maximum(self.maxdepth[pix], level)
        if level == 0:
            self.hit0[pix] = prim
        P = O + t[:, None] * D
        flip = _dot(Ng, D) > 0
        N = np.where(flip[:, None], -Ng, Ng)
        mi = self.pmat[prim]
        CA, CD, CS, CE = self.CA[mi], self.CD[mi], self.CS[mi], self.CE[mi]
        kt, shine, refind = self.kt[mi], self.shine[mi], self.refind[mi]
        scale = 1.0 + np.abs(P).max(axis=1) + t
        off = self.eps * scale
        V = -D
        front = np.zeros_like(P)
        back = np.zeros_like(P)
        spec = np.zeros_like(P)
        for L in self.lights:
            I = np.broadcast_to(L["color"], P.shape).copy()
            code = np.zeros(len(P), np.int64)
            if L["type"] == "dir":
                Ld = np.broadcast_to(-L["dir"], P.shape).copy()
            else:
                dl = L["pos"] - P
                dist = np.linalg.norm(dl, axis=1)
                Ld = dl / dist[:, None]
                c, l, q = L["atten"]
                if "no_attenuation" not in self.mut:
                    I /= (c + l * dist + q * dist * dist)[:, None]
                if L["type"] == "spot":
                    ca = Ld @ -L["dir"]
                    inside = ca >= L["cos_cutoff"]
                    e = L["exponent"]
                    sp = np.where(inside, np.power(np.maximum(ca, 0.0), e), 0.0)  # 0^0 = 1
                    I *= sp[:, None]
                    code |= np.where(inside, 8, 16)
                    if level == 0:
                        self.spot_in0[pix] |= inside
                        self.spot_out0[pix] |= ~inside
            ndl = _dot(N, Ld)
            fr, bh = ndl > 0, ndl < 0
            # shadow ray: from the point offset along N toward the light's side (8.2)
            So = P + np.where(fr, off, -off)[:, None] * N
            if L["type"] == "dir" or "shadow_past_light" in self.mut:
                tmax = np.full(len(P), np.inf)
                Sd = Ld
            else:
                dq = L["pos"] - So
                tmax = np.linalg.norm(dq, axis=1) * (1 - 1e-12)
                Sd = dq / np.linalg.norm(dq, axis=1)[:, None]
            need = (fr | bh) & (I.max(axis=1) > 0)
            vis = np.zeros(len(P), bool)
            if "no_shadows" in self.mut:
                need &= False
                vis[:] = True
            if need.any():
                vis[need] = ~self.occluded(So[need], Sd[need], tmax[need])
            CH = vis.astype(np.float64)[:, None]
            if self.color_shadows:
                CH = np.zeros((len(P), 3))
                cnt = np.zeros(len(P), np.int64)
                if need.any():
                    CH[need], cnt[need] = self.color_shadow(So[need], Sd[need], tmax[need])
                code |= cnt << 5
            code |= fr * 1 + bh * 2 + vis * 4
            self._mix(pix, code)
            if level == 0:
                self.shadowed0[pix] |= need & ~vis
                self.behind0[pix] |= bh & vis & (I.max(axis=1) > 0)
            Ii = CH * I
            front += np.where(fr[:, None], Ii * ndl[:, None], 0)
            back += np.where(bh[:, None], Ii * (-ndl)[:, None], 0)
            Rr = 2 * ndl[:, None] * N - Ld
            rv = np.maximum(_dot(Rr, V), 0.0)
            sterm = np.power(rv, shine)  # numpy: 0.0 ** 0.0 == 1.0, as OpenGL
            if "pow00_zero" in self.mut:
                sterm = np.where(rv == 0, 0.0, sterm)
            spec += np.where(fr[:, None], Ii * sterm[:, None], 0)
        if "no_behind_term" in self.mut:
            back[:] = 0
        local = CA * self.IA + CE + CD * (1 - kt)[:, None] * (front + kt[:, None] * back) + CS * spec
        self.E[pix] += w * local

        if level >= self.depth:
            return
        # reflection (8.3): weight w*CS, cast if its largest component > 0 and >= -c
        wr = w * CS
        mr = wr.max(axis=1)
        cr = (mr > 0) & (mr >= self.limit)
        # transmission: weight w*CD*kt; entering when d.Ng < 0; TIR -> no ray
        wt = w * CD * kt[:, None]
        mt = wt.max(axis=1)
        ct = (mt > 0) & (mt >= self.limit)
        eta = np.where(_dot(D, Ng) < 0, 1.0 / refind, refind)
        c1 = -_dot(D, N)
        k = 1 - eta * eta * (1 - c1 * c1)
        tir = ct & (k < 0)
        self.tir[pix] |= tir
        self._mix(pix, cr * 1 + ct * 2 + tir * 4)
        if "tir_grazing" in self.mut:
            k = np.maximum(k, 0)
        else:
            ct &= k >= 0
        if cr.any():
            Dr = D - 2 * _dot(D, N)[:, None] * N
            self._trace(P[cr] + off[cr, None] * N[cr], Dr[cr], wr[cr], level + 1, pix[cr])
        if ct.any():
            Dt = eta[:, None] * D + (eta * c1 - np.sqrt(np.maximum(k, 0)))[:, None] * N
            Dt = _normalize_rows(Dt)
            self._trace(P[ct] - off[ct, None] * N[ct], Dt[ct], wt[ct], level + 1, pix[ct])


def render(scene, W, H, depth=0, contribution=0.0, mutations=(), color_shadows=False):
    return Reference(scene, mutations).render(W, H, depth, contribution, color_shadows)


def to_8bit(E):
    """round(clamp(E, 0, 1) * 255) (extensions.md 8.6), in float64."""
    return np.floor(np.clip(E, 0, 1) * 255 + 0.5).astype(np.int32)
