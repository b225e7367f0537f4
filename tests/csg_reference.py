"""A float64 reference for CSG objects (extensions.md 5), written from the spec.

A CSG tree is built from plain dicts (the helpers below) and written as RAY
text by `write_ray`, so rt and this reference read one source. Every member
primitive is intersected with the ray analytically in float64 (all its surface
crossings, not just the nearest), every member's solid has an analytic inside
test (open cylinders and cones count as closed), the tree combines those with
the boolean operators, and the hit is the first surface crossing where the
tree's value just before differs from just after (sampled at t -+ delta,
delta ~ 1e-9 of the length scale: crossings of several members at one t,
coincident faces, count as one event; so do crossings closer than GROUP, as
in rt: a sliver of solid thinner than that along the ray is not seen). Its normal is the member's, turned to
point out of the resulting solid. Transforms: rays go to each member's object
space by the inverse of its group matrices (tests/reference.py group_matrix:
FALL2005 #translate/#rotate/#scale in the order written), normals back by the
transpose of that inverse.

Members are numbered in the order rt packs them: depth first, operands left to
right, a group's shapes in order (host/pack/pack.c csg_build).
"""
import numpy as np

from reference import _nums, group_matrix

OPS = ("union", "intersection", "difference", "xor", "inv")
GROUP = 4e-6  # crossings within this of the length scale are one event (rt's RT_CSG_REL, kernels/csg.cl)
NEAR = 1e-6  # crossings of two members this close: which comes first is a matter of rounding


# ---------------------------------------------------------------- scene items

def sphere(c, r, m="a"):
    return {"type": "sphere", "center": c, "radius": r, "material": m}


def box(c, s, m="a"):
    return {"type": "box", "center": c, "size": s, "material": m}


def cylinder(b, r, length, closed=True, m="a"):
    return {"type": "cylinder", "base": b, "radius": r, "length": length, "closed": closed, "material": m}


def cone(b, r, h, closed=True, m="a"):
    return {"type": "cone", "base": b, "radius": r, "height": h, "closed": closed, "material": m}


def torus(c, R, r, m="a"):
    return {"type": "torus", "center": c, "R": R, "r": r, "material": m}


def triangle(v0, v1, v2, m="a"):
    return {"type": "triangle", "v": (v0, v1, v2), "material": m}


def group(transform, *children):
    """transform: [("translate", x, y, z), ("rotate", deg, ax, ay, az), ("scale", sx, sy, sz)]"""
    return {"type": "group", "transform": list(transform), "children": list(children)}


def csg(op, *operands):
    assert op in OPS and len(operands) == (1 if op == "inv" else 2)
    return {"type": "csg", "op": op, "children": list(operands)}


# ---------------------------------------------------------------- RAY writer

def _shape_lines(o, ind, out):
    pad = "  " * ind
    t, mat = o["type"], o.get("material")
    if t == "group":
        head = " ".join(f"#{op[0]} {_nums(*op[1:])}" for op in o["transform"])
        out.append(f"{pad}#group_begin -- {head}")
        for ch in o["children"]:
            _shape_lines(ch, ind + 1, out)
        out.append(f"{pad}#group_end")
    elif t == "csg":
        out.append(f"{pad}#csg_begin -o {o['op']} --")
        for ch in o["children"]:
            _shape_lines(ch, ind + 1, out)
        out.append(f"{pad}#csg_end")
    elif t == "sphere":
        out.append(f"{pad}#sphere -m {mat} -- {_nums(o['center'], o['radius'])}")
    elif t == "box":
        out.append(f"{pad}#box -m {mat} -- {_nums(o['center'], o['size'])}")
    elif t == "cylinder":
        cl = " -c" if o["closed"] else ""
        out.append(f"{pad}#cylinder -m {mat}{cl} -- {_nums(o['base'], o['radius'], o['length'])}")
    elif t == "cone":
        cl = " -c" if o["closed"] else ""
        out.append(f"{pad}#cone -m {mat}{cl} -- {_nums(o['base'], o['radius'], o['height'])}")
    elif t == "torus":
        out.append(f"{pad}#torus -m {mat} -- {_nums(o['center'], o['R'], o['r'])}")
    elif t == "triangle":
        out.append(f"{pad}#triangle -m {mat} -- {_nums(*o['v'])}")
    else:
        raise ValueError(t)


MATERIALS = {
    "a": "0.2 0.1 0.1  0.8 0.3 0.2  0.3 0.3 0.3  0 0 0  0.5 0 1",
    "b": "0.1 0.1 0.2  0.2 0.4 0.8  0.3 0.3 0.3  0 0 0  0.5 0 1",
    "c": "0.1 0.2 0.1  0.3 0.8 0.3  0.3 0.3 0.3  0 0 0  0.5 0 1",
}


def write_ray(objects, camera=((0, -8, 3), (0, 8, -3), (0, 0, 1), 25), lights=("#light_dir -- 1 1 1  0.3 0.5 -1",),
              materials=None, background=(0.1, 0.1, 0.1), ambient=(0.2, 0.2, 0.2)):
    eye, dr, up, ha = camera
    lines = ["#version HMCCS155FALL2005", f"#camera {_nums(eye, dr, up, ha)}", f"#background {_nums(background)}",
             f"#ambient {_nums(ambient)}", *lights]
    for name, m in (materials or MATERIALS).items():
        lines.append(f"#material -n {name} -- {m}")
    for o in objects:
        _shape_lines(o, 0, lines)
    lines.append("#rayfile_end")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- members

def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


class Member:
    """One primitive with its object-to-world matrix M. crossings(O, D) -> t (N, K), n (N, K, 3)
    (world, outward, unnormalised), nan where none; inside(P) -> (N,) bool."""

    K = {"sphere": 2, "box": 2, "cylinder": 4, "cone": 3, "torus": 4, "triangle": 1}

    def __init__(self, o, M, index):
        self.o, self.type, self.index = o, o["type"], index
        self.M = M
        self.Mi = np.linalg.inv(M)
        self.A, self.b = self.Mi[:3, :3], self.Mi[:3, 3]

    def _obj(self, O, D):
        return O @ self.A.T + self.b, D @ self.A.T

    def crossings(self, O, D):
        o, d = self._obj(O, D)
        t, n = getattr(self, "_x_" + self.type)(o, d)
        return t, n @ self.A  # n_world = A^T n_obj (row vectors)

    def inside(self, P):
        p = P @ self.A.T + self.b
        return getattr(self, "_in_" + self.type)(p)

    # --- object-space crossings: arrays (N, K) of t and (N, K, 3) normals
    def _x_sphere(self, o, d):
        c, r = np.asarray(self.o["center"], float), abs(float(self.o["radius"]))
        f = o - c
        a, b, cc = _dot(d, d), _dot(f, d), _dot(f, f) - r * r
        disc = b * b - a * cc
        with np.errstate(invalid="ignore"):
            s = np.sqrt(np.where(disc >= 0, disc, np.nan))
        q = -(b + np.copysign(s, b))
        with np.errstate(invalid="ignore", divide="ignore"):
            t = np.stack([q / a, cc / q], axis=1)
        n = f[:, None, :] + t[..., None] * d[:, None, :]
        return t, n

    def _x_box(self, o, d):
        c, s = np.asarray(self.o["center"], float), np.abs(np.asarray(self.o["size"], float))
        lo, hi = c - s / 2, c + s / 2
        zero = d == 0
        dd = np.where(zero, 1.0, d)
        t1, t2 = (lo - o) / dd, (hi - o) / dd
        inslab = (o > lo) & (o < hi)
        t1 = np.where(zero, -np.inf, t1)
        t2 = np.where(zero, np.inf, t2)
        bad = (zero & ~inslab).any(axis=1)
        a, b = np.fmin(t1, t2), np.fmax(t1, t2)
        an, af = np.argmax(a, axis=1), np.argmin(b, axis=1)
        idx = np.arange(len(o))
        tn, tf = a[idx, an], b[idx, af]
        ok = ~bad & (tn <= tf)
        t = np.stack([np.where(ok, tn, np.nan), np.where(ok, tf, np.nan)], axis=1)
        n = np.zeros((len(o), 2, 3))
        n[idx, 0, an] = -np.sign(d[idx, an])
        n[idx, 1, af] = np.sign(d[idx, af])
        return t, n

    def _x_cylinder(self, o, d):
        b0, r, L = np.asarray(self.o["base"], float), abs(float(self.o["radius"])), float(self.o["length"])
        z0, z1 = min(0.0, L), max(0.0, L)
        f = o - b0
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        bb = f[:, 0] * d[:, 0] + f[:, 1] * d[:, 1]
        cc = f[:, 0] ** 2 + f[:, 1] ** 2 - r * r
        disc = bb * bb - a * cc
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.sqrt(np.where(disc >= 0, disc, np.nan))
            q = -(bb + np.copysign(s, bb))
            ts = [q / a, cc / q]
        out_t, out_n = [], []
        for t in ts:
            p = f + t[:, None] * d
            ok = (p[:, 2] >= z0) & (p[:, 2] <= z1) & (a > 0)
            out_t.append(np.where(ok, t, np.nan))
            out_n.append(p * np.array([1.0, 1.0, 0.0]))
        for z, sg in ((z0, -1.0), (z1, 1.0)):
            with np.errstate(invalid="ignore", divide="ignore"):
                t = (z - f[:, 2]) / d[:, 2]
            p = f + t[:, None] * d
            ok = self.o["closed"] & (p[:, 0] ** 2 + p[:, 1] ** 2 <= r * r) & (d[:, 2] != 0)
            out_t.append(np.where(ok, t, np.nan))
            out_n.append(np.broadcast_to([0.0, 0.0, sg], p.shape))
        return np.stack(out_t, axis=1), np.stack(out_n, axis=1)

    def _x_cone(self, o, d):
        b0, r, h = np.asarray(self.o["base"], float), abs(float(self.o["radius"])), float(self.o["height"])
        zl, zh = min(0.0, h), max(0.0, h)
        f = o - b0
        e = f - np.array([0.0, 0.0, h])
        h2, r2 = h * h, r * r
        A = h2 * (d[:, 0] ** 2 + d[:, 1] ** 2) - r2 * d[:, 2] ** 2
        B = h2 * (e[:, 0] * d[:, 0] + e[:, 1] * d[:, 1]) - r2 * e[:, 2] * d[:, 2]
        C = h2 * (e[:, 0] ** 2 + e[:, 1] ** 2) - r2 * e[:, 2] ** 2
        disc = B * B - A * C
        with np.errstate(invalid="ignore", divide="ignore"):
            s = np.sqrt(np.where(disc >= 0, disc, np.nan))
            q = -(B + np.copysign(s, B))
            ts = [q / A, C / q]
        out_t, out_n = [], []
        for t in ts:
            p = f + t[:, None] * d
            ok = (p[:, 2] >= zl) & (p[:, 2] <= zh)
            out_t.append(np.where(ok, t, np.nan))
            out_n.append(np.stack([h2 * p[:, 0], h2 * p[:, 1], -r2 * (p[:, 2] - h)], axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            t = -f[:, 2] / d[:, 2]
        p = f + t[:, None] * d
        ok = self.o["closed"] & (p[:, 0] ** 2 + p[:, 1] ** 2 <= r2) & (d[:, 2] != 0)
        out_t.append(np.where(ok, t, np.nan))
        out_n.append(np.broadcast_to([0.0, 0.0, -1.0 if h >= 0 else 1.0], p.shape))
        return np.stack(out_t, axis=1), np.stack(out_n, axis=1)

    def _x_torus(self, o, d):
        c, R, r = np.asarray(self.o["center"], float), abs(float(self.o["R"])), abs(float(self.o["r"]))
        x = o - c
        # normalise the direction and move the origin to the point nearest c (well-conditioned quartic)
        dn = np.linalg.norm(d, axis=1)
        u = d / dn[:, None]
        t0 = -_dot(x, u)
        x0 = x + t0[:, None] * u
        R2, r2 = R * R, r * r
        bq = 2 * _dot(x0, u)
        cq = _dot(x0, x0) + R2 - r2
        axy = u[:, 0] ** 2 + u[:, 1] ** 2
        coef = np.stack([np.ones_like(bq), 2 * bq, bq * bq + 2 * cq - 4 * R2 * axy,
                         2 * bq * cq - 8 * R2 * (x0[:, 0] * u[:, 0] + x0[:, 1] * u[:, 1]),
                         cq * cq - 4 * R2 * (x0[:, 0] ** 2 + x0[:, 1] ** 2)], axis=1)
        comp = np.zeros((len(o), 4, 4))
        comp[:, 0, :] = -coef[:, 1:]
        comp[:, 1, 0] = comp[:, 2, 1] = comp[:, 3, 2] = 1
        roots = np.linalg.eigvals(comp)
        s = roots.real.copy()
        real = np.abs(roots.imag) <= 1e-6 * (1 + np.abs(roots.real))

        def h(v):  # the tube distance function and its derivative along the ray
            p = x0[:, None, :] + v[..., None] * u[:, None, :]
            rho = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
            g = rho - R
            val = g * g + p[..., 2] ** 2 - r2
            with np.errstate(invalid="ignore", divide="ignore"):
                drho = np.where(rho > 0, (p[..., 0] * u[:, None, 0] + p[..., 1] * u[:, None, 1]) / rho, 0)
            return val, 2 * (g * drho + p[..., 2] * u[:, None, 2])

        for _ in range(6):  # Newton polish on the tube distance (float64)
            val, der = h(s)
            with np.errstate(invalid="ignore", divide="ignore"):
                step = np.where(der != 0, val / der, 0)
            s = s - np.clip(step, -0.1 * (R + r), 0.1 * (R + r))
        val, _ = h(s)
        ok = real & (np.abs(val) <= 1e-9 * (R + r) ** 2)
        t = np.where(ok, (t0[:, None] + s) / dn[:, None], np.nan)
        p = x[:, None, :] + t[..., None] * d[:, None, :]
        rho = np.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
        with np.errstate(invalid="ignore", divide="ignore"):
            e = np.where(rho > 0, (rho - R) / rho, 0)
        n = np.stack([p[..., 0] * e, p[..., 1] * e, p[..., 2]], axis=-1)
        return t, n

    def _x_triangle(self, o, d):
        v0, v1, v2 = (np.asarray(v, float) for v in self.o["v"])
        e1, e2 = v1 - v0, v2 - v0
        pv = np.cross(d, e2)
        det = pv @ e1
        with np.errstate(invalid="ignore", divide="ignore"):
            s = o - v0
            uu = _dot(s, pv) / det
            qv = np.cross(s, e1)
            vv = _dot(d, qv) / det
            t = (qv @ e2) / det
        ok = (det != 0) & (uu >= 0) & (vv >= 0) & (uu + vv <= 1)
        n = np.broadcast_to(np.cross(e1, e2), o.shape)
        return np.where(ok, t, np.nan)[:, None], n[:, None, :].copy()

    # --- inside tests (closed solids; a triangle has none)
    def _in_sphere(self, p):
        c, r = np.asarray(self.o["center"], float), float(self.o["radius"])
        return _dot(p - c, p - c) < r * r

    def _in_box(self, p):
        c, s = np.asarray(self.o["center"], float), np.abs(np.asarray(self.o["size"], float))
        return np.all(np.abs(p - c) < s / 2, axis=1)

    def _in_cylinder(self, p):
        f = p - np.asarray(self.o["base"], float)
        r, L = float(self.o["radius"]), float(self.o["length"])
        return (f[:, 0] ** 2 + f[:, 1] ** 2 < r * r) & (f[:, 2] > min(0, L)) & (f[:, 2] < max(0, L))

    def _in_cone(self, p):
        f = p - np.asarray(self.o["base"], float)
        r, h = float(self.o["radius"]), float(self.o["height"])
        return (f[:, 2] > min(0, h)) & (f[:, 2] < max(0, h)) & (h * h * (f[:, 0] ** 2 + f[:, 1] ** 2) < r * r * (f[:, 2] - h) ** 2)

    def _in_torus(self, p):
        f = p - np.asarray(self.o["center"], float)
        R, r = abs(float(self.o["R"])), float(self.o["r"])
        e = np.sqrt(f[:, 0] ** 2 + f[:, 1] ** 2) - R
        return e * e + f[:, 2] ** 2 < r * r

    def _in_triangle(self, p):
        return np.zeros(len(p), bool)

    def size(self):
        """A length scale of the member in world space: its bounding radius plus its distance from the origin."""
        g = self.o
        c = {"sphere": "center", "box": "center", "cylinder": "base", "cone": "base", "torus": "center"}.get(self.type)
        if c is None:
            pts = np.asarray(g["v"], float)
        else:
            rad = {"sphere": lambda: g["radius"], "box": lambda: np.linalg.norm(g["size"]) / 2,
                   "cylinder": lambda: abs(g["radius"]) + abs(g["length"]), "cone": lambda: abs(g["radius"]) + abs(g["height"]),
                   "torus": lambda: abs(g["R"]) + abs(g["r"])}[self.type]()
            cc = np.asarray(g[c], float)
            pts = cc + rad * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        w = pts @ self.M[:3, :3].T + self.M[:3, 3]
        return float(np.max(np.linalg.norm(w, axis=1)))


# ---------------------------------------------------------------- trees

class Tree:
    """The CSG tree of one #csg_begin object: nodes ('op', [children]), ('leaf', Member), ('empty',)."""

    def __init__(self, obj, M=None):
        self.members = []
        self.root = self._build(obj, np.eye(4) if M is None else M)

    def _build(self, o, M):
        t = o["type"]
        if t == "csg":
            return (o["op"], [self._build(c, M) for c in o["children"]])
        if t == "group":
            M2 = M @ group_matrix(o)
            kids = [self._build(c, M2) for c in o["children"]]
            kids = [k for k in kids if k[0] != "empty"]
            if not kids:
                return ("empty",)
            node = kids[0]
            for k in kids[1:]:
                node = ("union", [node, k])
            return node
        m = Member(o, M, len(self.members))
        self.members.append(m)
        return ("leaf", m)

    def value(self, P, node=None):
        node = self.root if node is None else node
        kind = node[0]
        if kind == "empty":
            return np.zeros(len(P), bool)
        if kind == "leaf":
            return node[1].inside(P)
        v = [self.value(P, c) for c in node[1]]
        if kind == "union":
            return v[0] | v[1]
        if kind == "intersection":
            return v[0] & v[1]
        if kind == "difference":
            return v[0] & ~v[1]
        if kind == "xor":
            return v[0] ^ v[1]
        return ~v[0]  # inv

    def trace(self, O, D, tmin=0.0, tmax=np.inf, skip=0.0, group=GROUP):
        """First boundary with t in (tmin + skip, tmax) per ray: t (inf = none), member index (-1),
        unit normal pointing out of the solid, and `near`: another member crosses within NEAR (1e-6)
        of the length scale of that hit (which member, so which normal, comes first is then a tie).

        An event is the crossings in [t, t + group L / |D|] from the nearest one not yet passed
        (L = max |O_k| + t |D|: rt's grouping, kernels/csg.cl, for the default); it is a boundary
        when the tree's value just before its first crossing differs from just after its last.
        The hit is then its first crossing."""
        O, D = np.asarray(O, float), np.asarray(D, float)
        N = len(O)
        ts, ns, ids = [], [], []
        for m in self.members:
            t, n = m.crossings(O, D)
            ts.append(t)
            ns.append(n)
            ids.append(np.full(t.shape, m.index))
        T = np.concatenate(ts, axis=1)
        Nn = np.concatenate(ns, axis=1)
        I = np.concatenate(ids, axis=1)
        dl = np.linalg.norm(D, axis=1)
        so = np.max(np.abs(O), axis=1)
        lo = np.broadcast_to(np.asarray(tmin, float) + skip, (N,))[:, None]
        hi = np.broadcast_to(np.asarray(tmax, float), (N,))[:, None]
        T = np.where(np.isfinite(T) & (T > lo) & (T < hi), T, np.inf)
        order = np.argsort(T, axis=1, kind="stable")
        T = np.take_along_axis(T, order, axis=1)
        I = np.take_along_axis(I, order, axis=1)
        Nn = np.take_along_axis(Nn, order[..., None], axis=1)
        K = T.shape[1]
        out_t = np.full(N, np.inf)
        out_id = np.full(N, -1)
        out_n = np.zeros((N, 3))
        near = np.zeros(N, bool)
        pos = np.zeros(N, int)
        done = np.zeros(N, bool)
        rows = np.arange(N)
        for _ in range(K):
            act = ~done & (pos < K)
            act[act] = np.isfinite(T[rows[act], pos[act]])
            if not act.any():
                break
            idx = np.nonzero(act)[0]
            t = T[idx, pos[idx]]
            L = so[idx] + np.abs(t) * dl[idx]
            reach = t + group * L / dl[idx]
            last = np.sum(T[idx] <= reach[:, None], axis=1) - 1
            t_last = T[idx, last]
            delta = 1e-9 * (L + 1) / dl[idx]
            f0 = self.value(O[idx] + (t - delta)[:, None] * D[idx])
            f1 = self.value(O[idx] + (t_last + delta)[:, None] * D[idx])
            b = f0 != f1
            bi = idx[b]
            out_t[bi] = t[b]
            out_id[bi] = I[bi, pos[bi]]
            n = Nn[bi, pos[bi]]
            n = n / np.linalg.norm(n, axis=1)[:, None]
            flip = (_dot(n, D[bi]) < 0) != f1[b]  # entering the solid: the normal faces the ray
            n[flip] = -n[flip]
            out_n[bi] = n
            tol = NEAR * L[b] / dl[bi]
            close = (np.abs(T[bi] - t[b][:, None]) <= tol[:, None]) & (I[bi] != I[bi, pos[bi]][:, None])
            near[bi] = close.any(axis=1)
            done[bi] = True
            pos[idx[~b]] = last[~b] + 1
        return out_t, out_id, out_n, near


def camera_rays(eye, look, up, half_angle_deg, W, H):
    """Pinhole rays through pixel centres, rounded to float32 (what the kernel is given)."""
    eye, look, up = (np.asarray(v, float) for v in (eye, look, up))
    f = look / np.linalg.norm(look)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    ta = np.tan(np.radians(half_angle_deg))
    ys, xs = np.mgrid[0:H, 0:W]
    px = ((xs + 0.5) / W * 2 - 1) * ta * W / H
    py = (1 - (ys + 0.5) / H * 2) * ta
    D = f + px.reshape(-1, 1) * r + py.reshape(-1, 1) * u
    D /= np.linalg.norm(D, axis=1)[:, None]
    O = np.broadcast_to(eye, D.shape)
    return O.astype(np.float32).astype(float), D.astype(np.float32).astype(float), (r, u)
