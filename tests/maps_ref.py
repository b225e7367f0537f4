"""float64 numpy references for maps and procedural textures, written from
extensions.md 2-4 and 8.5 (not from the kernels): Perlin's improved noise
(1-4 D), the octave sum, gradient lookup, texture coordinates of the six
primitives, bilinear texel lookup with wrapping, the bump formulas, and
camera rays / first hits (with tests/reference.py's primitives).

Used by tests/test_noise.py and tests/test_maps.py."""
import math

import numpy as np

import reference as ref

# Perlin's permutation (Improved Noise reference implementation, 2002)
PERM = np.array([
    151, 160, 137, 91, 90, 15, 131, 13, 201, 95, 96, 53, 194, 233, 7, 225, 140, 36, 103, 30, 69, 142, 8, 99, 37,
    240, 21, 10, 23, 190, 6, 148, 247, 120, 234, 75, 0, 26, 197, 62, 94, 252, 219, 203, 117, 35, 11, 32, 57, 177,
    33, 88, 237, 149, 56, 87, 174, 20, 125, 136, 171, 168, 68, 175, 74, 165, 71, 134, 139, 48, 27, 166, 77, 146,
    158, 231, 83, 111, 229, 122, 60, 211, 133, 230, 220, 105, 92, 41, 55, 46, 245, 40, 244, 102, 143, 54, 65, 25,
    63, 161, 1, 216, 80, 73, 209, 76, 132, 187, 208, 89, 18, 169, 200, 196, 135, 130, 116, 188, 159, 86, 164, 100,
    109, 198, 173, 186, 3, 64, 52, 217, 226, 250, 124, 123, 5, 202, 38, 147, 118, 126, 255, 82, 85, 212, 207, 206,
    59, 227, 47, 16, 58, 17, 182, 189, 28, 42, 223, 183, 170, 213, 119, 248, 152, 2, 44, 154, 163, 70, 221, 153,
    101, 155, 167, 43, 172, 9, 129, 22, 39, 253, 19, 98, 108, 110, 79, 113, 224, 232, 178, 185, 112, 104, 218, 246,
    97, 228, 251, 34, 242, 193, 238, 210, 144, 12, 191, 179, 162, 241, 81, 51, 145, 235, 249, 14, 239, 107, 49, 192,
    214, 31, 181, 199, 106, 157, 184, 84, 204, 176, 115, 121, 50, 45, 127, 4, 150, 254, 138, 236, 205, 93, 222, 114,
    67, 29, 24, 72, 243, 141, 128, 195, 78, 66, 215, 61, 156, 180], dtype=np.int64)
# his table doubled, indexed directly as in the reference implementation
PERM2 = np.concatenate([PERM, PERM])


def _fade(t):
    return t * t * t * (t * (t * 6 - 15) + 10)


def _lerp(t, a, b):
    return a + t * (b - a)


def _split(x):
    x = np.asarray(x, np.float64)
    f = np.floor(x)
    return f.astype(np.int64) & 255, x - f


def _sgn(h, bit, v):
    return np.where(h & bit, -v, v)


def _grad1(h, x):
    h = h & 15
    return _sgn(h, 8, (1 + (h & 7)) * x)


def _grad2(h, x, y):
    h = h & 7
    u, v = np.where(h < 4, x, y), np.where(h < 4, y, x)
    return _sgn(h, 1, u) + _sgn(h, 2, 2 * v)


def _grad3(h, x, y, z):
    h = h & 15
    u = np.where(h < 8, x, y)
    v = np.where(h < 4, y, np.where((h == 12) | (h == 14), x, z))
    return _sgn(h, 1, u) + _sgn(h, 2, v)


def _grad4(h, x, y, z, w):
    h = h & 31
    u, v, s = np.where(h < 24, x, y), np.where(h < 16, y, z), np.where(h < 8, z, w)
    return _sgn(h, 1, u) + _sgn(h, 2, v) + _sgn(h, 4, s)


def noise(*coords):
    """Improved noise in len(coords) = 1..4 dimensions (broadcast arrays), clamped to [-1, 1]."""
    dim = len(coords)
    coords = np.broadcast_arrays(*[np.asarray(c, np.float64) for c in coords])
    cells = [_split(c) for c in coords]
    X = [c[0] for c in cells]
    f = [c[1] for c in cells]
    corners = {}
    for k in range(1 << dim):
        bits = [(k >> a) & 1 for a in range(dim)]
        h = np.zeros_like(X[0])
        for a in range(dim):  # hash = P[P[P[X + i] + Y + j] + Z + k] ...
            h = PERM2[h + X[a] + bits[a]] if a == 0 else PERM2[(h + X[a] + bits[a]) & 511]
        off = [f[a] - bits[a] for a in range(dim)]
        corners[k] = (_grad1, _grad2, _grad3, _grad4)[dim - 1](h, *off)
    vals = [corners[k] for k in range(1 << dim)]
    for a in range(dim):  # blend along x first (corner bit 0), then y, ...
        s = _fade(f[a])
        vals = [_lerp(s, vals[2 * k], vals[2 * k + 1]) for k in range(len(vals) // 2)]
    scale = (0.188, 0.507, 1.0, 0.87)[dim - 1]
    return np.clip(scale * vals[0], -1.0, 1.0)


def pattern_value(p, octaves=3, persistence=0.5, scale=1.0, offset=0.0, f=None):
    """The manual's octave sum at object points p (n, 3), q = scale p + offset."""
    q = scale * np.asarray(p, np.float64) + offset
    s = np.zeros(len(q))
    tot = 0.0
    for i in range(octaves):
        n = noise(*(2.0**i * q).T)
        s += persistence**i * (f(n) if f else n)
        tot += persistence**i
    return s / tot if tot != 0 else np.zeros(len(q))


def gradient(keys, t):
    """keys: [(t, r, g, b)] in any order; stable sort, hard steps, clamping (extensions.md 2, 8.5)."""
    keys = sorted(keys, key=lambda k: k[0])  # Python's sort is stable
    kt = np.array([k[0] for k in keys])
    kc = np.array([k[1:] for k in keys], np.float64)
    t = np.asarray(t, np.float64)
    i = np.searchsorted(kt, t, side="right") - 1  # the last key <= t
    out = np.empty(t.shape + (3,))
    lo, hi = i < 0, i >= len(kt) - 1
    out[lo] = kc[0]
    out[hi & ~lo] = kc[-1]
    mid = ~lo & ~hi
    j = i[mid]
    w = (t[mid] - kt[j]) / (kt[j + 1] - kt[j])
    out[mid] = kc[j] + w[:, None] * (kc[j + 1] - kc[j])
    return out


GREY = [(-1, 0, 0, 0), (1, 1, 1, 1)]


def intensity(c):
    return np.asarray(c).sum(axis=-1) / 3.0


# --------------------------------------------------------------------------
# images


def write_ppm(path, img):
    """img (H, W, 3) floats in [0,1], row 0 on top -> P6; returns the float image librt reads back."""
    q = np.clip(np.round(np.asarray(img) * 255), 0, 255).astype(np.uint8)
    h, w = q.shape[:2]
    with open(path, "wb") as f:
        f.write(b"P6\n%d %d\n255\n" % (w, h) + q.tobytes())
    return (q.astype(np.float32) / np.float32(255)).astype(np.float64)


def quad(img, uv):
    """The four texels around uv (8.5): (I00, I10, I01, I11) colours, fx, fy, and the cell (x0, y0)."""
    H, W = img.shape[:2]
    x = uv[:, 0] * W - 0.5
    y = uv[:, 1] * H - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0, y0 = x0.astype(np.int64) % W, y0.astype(np.int64) % H
    x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    return (img[y0, x0], img[y0, x1], img[y1, x0], img[y1, x1]), fx, fy, (x0, y0)


def lookup(img, uv):
    (c00, c10, c01, c11), fx, fy, _ = quad(img, uv)
    fx, fy = fx[:, None], fy[:, None]
    return (1 - fy) * ((1 - fx) * c00 + fx * c10) + fy * ((1 - fx) * c01 + fx * c11)


# --------------------------------------------------------------------------
# texture coordinates (8.5), object space


def _angle_u(x, y):
    return np.mod((np.arctan2(y, x) - math.pi / 2) / (2 * math.pi), 1.0)


def uv_of(kind, o, p, n):
    """(u, v) and a face id (for excluding pixels next to face changes) of
    object points p (n, 3) with outward object normals n on primitive `kind`
    described by the dict o (reference.write_ray's keys, triangles with
    optional 'uv')."""
    N = len(p)
    face = np.zeros(N, np.int64)
    if kind == "sphere":
        m = p - np.asarray(o["center"], float)
        m /= np.linalg.norm(m, axis=1, keepdims=True)
        return np.stack([_angle_u(m[:, 0], m[:, 1]), 0.5 - np.arcsin(np.clip(m[:, 2], -1, 1)) / math.pi], 1), face
    if kind == "triangle":
        v0, v1, v2 = (np.asarray(v, float) for v in o["v"])
        e1, e2, w = v1 - v0, v2 - v0, p - v0
        nn = np.cross(e1, e2)
        b1 = np.cross(w, e2) @ nn / (nn @ nn)
        b2 = np.cross(e1, w) @ nn / (nn @ nn)
        t = np.asarray(o.get("uv", ((0, 0), (1, 0), (0, 1))), float)
        b0 = 1 - b1 - b2
        return b0[:, None] * t[0] + b1[:, None] * t[1] + b2[:, None] * t[2], face
    if kind == "box":
        c, s = np.asarray(o["center"], float), np.abs(np.asarray(o["size"], float))
        lo, hi = c - s / 2, c + s / 2
        ax = np.argmax(np.abs(n), axis=1)
        pos = n[np.arange(N), ax] > 0
        fr = lambda x, a, b: (x - a) / (b - a)  # noqa: E731
        x, y, z = p.T
        u = np.select([(ax == 0) & pos, ax == 0, (ax == 1) & pos, ax == 1, (ax == 2) & pos],
                      [fr(y, lo[1], hi[1]), fr(y, hi[1], lo[1]), fr(x, hi[0], lo[0]), fr(x, lo[0], hi[0]),
                       fr(x, lo[0], hi[0])], fr(x, hi[0], lo[0]))
        v = np.where(ax == 2, fr(y, hi[1], lo[1]), fr(z, hi[2], lo[2]))
        return np.stack([u, v], 1), ax * 2 + pos
    if kind in ("cylinder", "cone"):
        b, r = np.asarray(o["base"], float), float(o["radius"])
        L = float(o["length"] if kind == "cylinder" else o["height"])
        f = p - b
        cap = np.abs(n[:, 2]) > 0.999 * np.linalg.norm(n, axis=1)
        if kind == "cone":  # the side normal is never that steep for these cones
            cap &= np.abs(f[:, 2]) < 1e-6 * L
        side_uv = np.stack([_angle_u(f[:, 0], f[:, 1]), 1 - f[:, 2] / L], 1)
        cap_uv = np.stack([0.5 + f[:, 0] / (2 * r), 0.5 - f[:, 1] / (2 * r)], 1)
        face = np.where(cap, np.where(f[:, 2] > L / 2, 2, 1), 0)
        return np.where(cap[:, None], cap_uv, side_uv), face
    if kind == "torus":
        f = p - np.asarray(o["center"], float)
        rho = np.hypot(f[:, 0], f[:, 1])
        v = np.mod(np.arctan2(f[:, 2], rho - float(o["R"])) / (2 * math.pi), 1.0)
        return np.stack([_angle_u(f[:, 0], f[:, 1]), v], 1), face
    raise ValueError(kind)


# --------------------------------------------------------------------------
# bump (8.5), object space: unit N' from unit N


def bump_frame(N):
    U = np.where((np.abs(N[:, 2]) > 0.999)[:, None], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])
    Rt = np.cross(U, N)
    Rt /= np.linalg.norm(Rt, axis=1, keepdims=True)
    return Rt, np.cross(N, Rt)


def bump_image(N, img, uv, scale):
    (c00, c10, c01, c11), _, _, cell = quad(img, uv)
    i00, i10, i01, i11 = (intensity(c) for c in (c00, c10, c01, c11))
    dx = ((i10 - i00) + (i11 - i01)) / 2
    dy = ((i00 - i01) + (i10 - i11)) / 2
    Rt, Up = bump_frame(N)
    nb = N + scale * (dx[:, None] * Rt + dy[:, None] * Up)
    return nb / np.linalg.norm(nb, axis=1, keepdims=True), cell


def bump_pattern(N, po, color_of, scale):
    """color_of(points (n, 3)) -> colours; gradient from samples at +-0.05."""
    g = []
    for a in range(3):
        e = np.zeros(3)
        e[a] = 0.05
        g.append(intensity(color_of(po + e)) - intensity(color_of(po - e)))
    Rt, Up = bump_frame(N)
    nb = N + scale * (g[0][:, None] * Rt + g[1][:, None] * Up + g[2][:, None] * np.cross(Up, Rt))
    return nb / np.linalg.norm(nb, axis=1, keepdims=True)


# --------------------------------------------------------------------------
# camera and hits


def camera_rays(eye, look, up, half_angle, W, H):
    """Pixel-centre rays (ray-format.md 9): origins (W*H, 3), unit directions, row-major from the top-left."""
    d = np.asarray(look, float)
    d /= np.linalg.norm(d)
    r = np.cross(d, np.asarray(up, float))
    r /= np.linalg.norm(r)
    u = np.cross(r, d)
    D = (H / 2) / math.tan(math.radians(half_angle))
    py, px = np.mgrid[0:H, 0:W]
    x = (px + 0.5 - W / 2).ravel()
    y = (H / 2 - (py + 0.5)).ravel()
    dirs = D * d + y[:, None] * u + x[:, None] * r
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    return np.broadcast_to(np.asarray(eye, float), dirs.shape).copy(), dirs


class Obj:
    """A primitive `kind` with data dict o, world-from-object matrix M (4x4) and a tag."""

    def __init__(self, kind, o, M=None, tag=None):
        self.kind, self.o = kind, o
        self.M = np.eye(4) if M is None else np.asarray(M, float)
        self.W = np.linalg.inv(self.M)  # world to object
        self.prim = ref._PRIMS[kind](o)
        self.tag = tag


def first_hits(objs, O, D, tmin=0.0):
    """Nearest hit per ray: (index into objs or -1, t, object point, object normal (unnormalised), world normal (unit))."""
    N = len(O)
    best = np.full(N, np.inf)
    idx = np.full(N, -1)
    po = np.zeros((N, 3))
    no = np.zeros((N, 3))
    tmin = np.broadcast_to(np.asarray(tmin, float), (N,))
    Os = O + tmin[:, None] * D  # per-ray tmin: shift the origins (the primitives take a scalar tmin)
    for k, ob in enumerate(objs):
        A, tr = ob.W[:3, :3], ob.W[:3, 3]
        Oo, Do = Os @ A.T + tr, D @ A.T
        t, n = ob.prim.hit(Oo, Do, 0.0, best - tmin)
        t = t + tmin
        upd = t < best
        best[upd] = t[upd]
        idx[upd] = k
        po[upd] = Oo[upd] + (t[upd] - tmin[upd])[:, None] * Do[upd]
        no[upd] = n[upd]
    nw = np.zeros((N, 3))
    for k, ob in enumerate(objs):
        s = idx == k
        if s.any():
            w = no[s] @ ob.W[:3, :3]  # inverse transpose
            nw[s] = w / np.linalg.norm(w, axis=1, keepdims=True)
    return idx, best, po, no, nw


def interior(labels, H, W):
    """Pixels whose 3x3 neighbourhood (clipped) has one label (any integer array (H*W,) or (H*W, k))."""
    lab = np.asarray(labels).reshape(H, W, -1)
    p = np.pad(lab, ((1, 1), (1, 1), (0, 0)), mode="edge")
    ok = np.ones((H, W), bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            ok &= (p[1 + dy:1 + dy + H, 1 + dx:1 + dx + W] == lab).all(axis=2)
    return ok.ravel()
