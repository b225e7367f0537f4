"""Primitive intersection kernels (kernels/prim_*.cl) against float64 numpy references.

One small test program holds every primitive; it is built once per module for float
and (where the device has cl_khr_fp64) for -DRT_DOUBLE. Rays come from fixed seeds.

Tolerances, in the units of the problem:
- hit/miss: compared only on "certain" rays, those whose float64 answer (hit or miss,
  and when hit the same sheet: t and normal nearly equal) does not change when the ray
  is shifted sideways by DELTA (1e-4 of the object's size, plus 2 ulps of the length
  scale below) in four directions. The rest lie within that of a silhouette, an edge
  or a rim, where float rounding may decide either way.
- t: the hit point's error along the ray, |t - t_ref| |d|, may be K_T ulps of the
  problem's length scale (the origin's distance plus the object's size: coordinates
  of that size are rounded, and the quadratic/quartic is solved from them), times the
  condition of the intersection 1/cos(angle between ray and normal) (a surface moved
  by e along its normal moves the hit by e/cos along the ray).
- normal: that point error divided by the local radius of curvature (the normal turns
  by dp/rc when the point moves by dp on the surface), plus a few ulps.
"""
import math

import numpy as np
import pytest

cl = pytest.importorskip("pyopencl")

from conftest import KERNELS

SPHERE, TRIANGLE, BOX, CYLINDER, CONE, TORUS = range(6)
PF_CLOSED, PF_UV = 1, 32
EPS = {"float": float(np.finfo(np.float32).eps), "double": float(np.finfo(np.float64).eps)}
DELTA = 1e-4  # sideways shift for the certainty test, relative to the object size
K_T = 8  # ulps of the length scale allowed along the ray (measured worst: about 1.5, float and double)
K_N = 8  # ulps for the normal (measured worst: about 2.5)
WG = 16  # work-group size of the test kernels

SOURCE = r"""
#include "real.h"
#include "layout.h"
#include "prim_sphere.cl"
#include "prim_triangle.cl"
#include "prim_box.cl"
#include "prim_cylinder.cl"
#include "prim_cone.cl"
#include "prim_torus.cl"

static bool tk_hit(int type, const __global float *g, int flags, real3 o, real3 d, real tmin, real tmax,
                   real *t, real3 *n)
{
    switch (type) {
    case RT_PRIM_SPHERE: return sphere_hit(g, o, d, tmin, tmax, t, n);
    case RT_PRIM_TRIANGLE: return triangle_hit(g, o, d, tmin, tmax, t, n);
    case RT_PRIM_BOX: return box_hit(g, o, d, tmin, tmax, t, n);
    case RT_PRIM_CYLINDER: return cylinder_hit(g, flags, o, d, tmin, tmax, t, n);
    case RT_PRIM_CONE: return cone_hit(g, flags, o, d, tmin, tmax, t, n);
    case RT_PRIM_TORUS: return torus_hit(g, o, d, tmin, tmax, t, n);
    }
    return false;
}

/* nearest hit over nprims primitives of one type; out: prim index (-1), t, n.xyz */
__kernel void hits(int count, int type, int nprims, __global const float *prims, int flags, __global const float *rays,
                   __global real *out)
{
    int i = get_global_id(0);
    if (i >= count) return;
    __global const float *r = rays + 8 * i;
    real3 o = (real3)(r[0], r[1], r[2]), d = (real3)(r[3], r[4], r[5]);
    real best = r[7];
    int hit = -1;
    real3 bn = (real3)(0, 0, 0);
    for (int k = 0; k < nprims; k++) {
        real t;
        real3 n;
        if (tk_hit(type, prims + 16 * k, flags, o, d, r[6], best, &t, &n)) best = t, hit = k, bn = n;
    }
    out[5 * i] = hit;
    out[5 * i + 1] = best;
    out[5 * i + 2] = bn.x;
    out[5 * i + 3] = bn.y;
    out[5 * i + 4] = bn.z;
}

__kernel void insides(int count, int type, __global const float *g, int flags, __global const float *pts, __global int *out)
{
    int i = get_global_id(0);
    if (i >= count) return;
    real3 p = (real3)(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    bool b = false;
    switch (type) {
    case RT_PRIM_SPHERE: b = sphere_inside(g, flags, p); break;
    case RT_PRIM_TRIANGLE: b = triangle_inside(g, flags, p); break;
    case RT_PRIM_BOX: b = box_inside(g, flags, p); break;
    case RT_PRIM_CYLINDER: b = cylinder_inside(g, flags, p); break;
    case RT_PRIM_CONE: b = cone_inside(g, flags, p); break;
    case RT_PRIM_TORUS: b = torus_inside(g, flags, p); break;
    }
    out[i] = b;
}

__kernel void uvs(int count, int type, __global const float *g, int flags, __global const float *pn, __global real *out)
{
    int i = get_global_id(0);
    if (i >= count) return;
    real3 p = (real3)(pn[6 * i], pn[6 * i + 1], pn[6 * i + 2]);
    real3 n = (real3)(pn[6 * i + 3], pn[6 * i + 4], pn[6 * i + 5]);
    real2 uv = (real2)(0, 0);
    switch (type) {
    case RT_PRIM_SPHERE: uv = sphere_uv(g, flags, p, n); break;
    case RT_PRIM_TRIANGLE: uv = triangle_uv(g, flags, p, n); break;
    case RT_PRIM_BOX: uv = box_uv(g, flags, p, n); break;
    case RT_PRIM_CYLINDER: uv = cylinder_uv(g, flags, p, n); break;
    case RT_PRIM_CONE: uv = cone_uv(g, flags, p, n); break;
    case RT_PRIM_TORUS: uv = torus_uv(g, flags, p, n); break;
    }
    out[2 * i] = uv.x;
    out[2 * i + 1] = uv.y;
}
"""


class Prog:
    def __init__(self, ctx, queue, prec, extra=()):
        self.ctx, self.queue, self.prec = ctx, queue, prec
        opts = ["-I", str(KERNELS)] + (["-DRT_DOUBLE"] if prec == "double" else []) + list(extra)
        prg = cl.Program(ctx, SOURCE).build(options=opts)
        self.k_hits, self.k_insides, self.k_uvs = cl.Kernel(prg, "hits"), cl.Kernel(prg, "insides"), cl.Kernel(prg, "uvs")
        self.rdt = np.float64 if prec == "double" else np.float32
        self.eps = EPS[prec]

    def _run(self, kernel, n, *args):
        # one fixed work-group size: PoCL compiles a kernel once per local size
        kernel(self.queue, (-(-n // WG) * WG,), (WG,), np.int32(n), *args)

    def _buf(self, a):
        mf = cl.mem_flags
        return cl.Buffer(self.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))

    def hits(self, typ, prims, rays, flags=0):
        """prims: (P,16) or (16,) float32; rays: (N,8) o d tmin tmax -> idx (N,), t (N,), n (N,3)"""
        prims = np.atleast_2d(np.asarray(prims, np.float32))
        rays = np.asarray(rays, np.float32)
        n = len(rays)
        out = np.empty((n, 5), self.rdt)
        ob = cl.Buffer(self.ctx, cl.mem_flags.WRITE_ONLY, out.nbytes)
        self._run(self.k_hits, n, np.int32(typ), np.int32(len(prims)), self._buf(prims),
                      np.int32(flags), self._buf(rays), ob)
        cl.enqueue_copy(self.queue, out, ob)
        return out[:, 0].astype(int), out[:, 1].astype(np.float64), out[:, 2:].astype(np.float64)

    def insides(self, typ, g, pts, flags=0):
        pts = np.asarray(pts, np.float32)
        out = np.empty(len(pts), np.int32)
        ob = cl.Buffer(self.ctx, cl.mem_flags.WRITE_ONLY, out.nbytes)
        self._run(self.k_insides, len(pts), np.int32(typ), self._buf(np.asarray(g, np.float32)),
                         np.int32(flags), self._buf(pts), ob)
        cl.enqueue_copy(self.queue, out, ob)
        return out.astype(bool)

    def uvs(self, typ, g, p, n, flags=0):
        pn = np.hstack([np.asarray(p, np.float32).reshape(-1, 3), np.asarray(n, np.float32).reshape(-1, 3)])
        out = np.empty((len(pn), 2), self.rdt)
        ob = cl.Buffer(self.ctx, cl.mem_flags.WRITE_ONLY, out.nbytes)
        self._run(self.k_uvs, len(pn), np.int32(typ), self._buf(np.asarray(g, np.float32)),
                     np.int32(flags), self._buf(pn), ob)
        cl.enqueue_copy(self.queue, out, ob)
        return out.astype(np.float64)


@pytest.fixture(scope="module")
def progs(cl_context, cl_queue):
    p = {"float": Prog(cl_context, cl_queue, "float")}
    if "cl_khr_fp64" in cl_context.devices[0].extensions:
        p["double"] = Prog(cl_context, cl_queue, "double")
    return p


PRECS = ["float", "double"]


@pytest.fixture(params=PRECS)
def prog(request, progs):
    if request.param not in progs:
        pytest.skip("device without cl_khr_fp64")
    return progs[request.param]


def prim(*vals):
    g = np.zeros(16, np.float32)
    g[: len(vals)] = vals
    return g


# ---------------------------------------------------------------- float64 references
# Each returns None (miss) or (t, unit outward normal) for the nearest hit in (tmin, tmax).


def _nearest(cands, tmin, tmax):
    best = None
    for t, n in cands:
        if tmin < t < tmax and (best is None or t < best[0]):
            best = (t, n / np.linalg.norm(n))
    return best


def _quad_roots(a, b, c):
    """real roots of a t^2 + 2 b t + c (float64)"""
    if a == 0:
        return [-c / (2 * b)] if b != 0 else []
    disc = b * b - a * c
    if disc < 0:
        return []
    q = -(b + np.copysign(np.sqrt(disc), b))  # no cancellation between -b and the root
    return [q / a, c / q] if q != 0 else [0.0, 0.0]


def ref_sphere(g, o, d, tmin, tmax, flags=0):
    c, r = g[:3], abs(g[3])
    f = o - c
    ts = _quad_roots(d @ d, f @ d, f @ f - r * r)
    return _nearest([(t, o + t * d - c) for t in ts], tmin, tmax)


def ref_box(g, o, d, tmin, tmax, flags=0):
    lo, hi = np.minimum(g[:3], g[3:6]), np.maximum(g[:3], g[3:6])
    cands = []
    for k in range(3):
        if d[k] == 0:
            continue
        for plane, sgn in ((lo[k], -1.0), (hi[k], 1.0)):
            t = (plane - o[k]) / d[k]
            p = o + t * d
            j = [m for m in range(3) if m != k]
            if all(lo[m] <= p[m] <= hi[m] for m in j):
                n = np.zeros(3)
                n[k] = sgn
                cands.append((t, n))
    return _nearest(cands, tmin, tmax)


def ref_cylinder(g, o, d, tmin, tmax, flags=0):
    b, r, L = g[:3], abs(g[3]), g[4]
    z0, z1 = min(0, L), max(0, L)
    f = o - b
    cands = []
    for t in _quad_roots(d[0] ** 2 + d[1] ** 2, f[0] * d[0] + f[1] * d[1], f[0] ** 2 + f[1] ** 2 - r * r):
        p = f + t * d
        if z0 <= p[2] <= z1:
            cands.append((t, np.array([p[0], p[1], 0.0])))
    if flags & PF_CLOSED and d[2] != 0:
        for z, s in ((z0, -1.0), (z1, 1.0)):
            t = (z - f[2]) / d[2]
            p = f + t * d
            if p[0] ** 2 + p[1] ** 2 <= r * r:
                cands.append((t, np.array([0, 0, s])))
    return _nearest(cands, tmin, tmax)


def ref_cone(g, o, d, tmin, tmax, flags=0):
    # in long double: b^2 - a c cancels badly for a slim cone (k^2 small) near its apex
    g, o, d = (np.asarray(x, np.longdouble) for x in (g, o, d))
    b, r, h = g[:3], abs(g[3]), g[4]
    k2 = (r / h) ** 2
    f = o - b
    e = f - np.array([0, 0, h])  # from the apex
    cands = []
    a = d[0] ** 2 + d[1] ** 2 - k2 * d[2] ** 2
    bb = e[0] * d[0] + e[1] * d[1] - k2 * e[2] * d[2]
    cc = e[0] ** 2 + e[1] ** 2 - k2 * e[2] ** 2
    for t in _quad_roots(a, bb, cc):
        p = f + t * d
        if min(0, h) <= p[2] <= max(0, h):
            cands.append((t, np.array([p[0], p[1], -k2 * (p[2] - h)])))
    if flags & PF_CLOSED and d[2] != 0:
        t = -f[2] / d[2]
        p = f + t * d
        if p[0] ** 2 + p[1] ** 2 <= r * r:
            cands.append((t, np.array([0, 0, -np.sign(h)])))
    h = _nearest(cands, tmin, tmax)
    return None if h is None else (float(h[0]), h[1].astype(np.float64))


def ref_triangle(g, o, d, tmin, tmax, flags=0):
    """Moller-Trumbore in float64 (a different method from the kernel's)"""
    v0, v1, v2 = g[0:3], g[3:6], g[6:9]
    e1, e2 = v1 - v0, v2 - v0
    pv = np.cross(d, e2)
    det = e1 @ pv
    if det == 0:
        return None
    tv = o - v0
    u = (tv @ pv) / det
    qv = np.cross(tv, e1)
    v = (d @ qv) / det
    if u < 0 or v < 0 or u + v > 1:
        return None
    return _nearest([((e2 @ qv) / det, np.cross(e1, e2))], tmin, tmax)


def torus_h(p, R, r):
    rho = math.hypot(p[0], p[1])
    return (rho - R) ** 2 + p[2] ** 2 - r * r, (rho + R) ** 2 + p[2] ** 2 - r * r


def ref_torus(g, o, d, tmin, tmax, flags=0):
    """np.roots of the quartic (|p|^2 + R^2 - r^2)^2 - 4 R^2 (x^2 + y^2) in float64, written
    about the point p0 of the ray nearest the centre (so a far origin costs nothing); the
    roots of the inner (lemon) factor of a spindle torus are dropped (see prim_torus.cl),
    the others polished by Newton on that factor (rho - R)^2 + z^2 - r^2, which unlike the
    expanded quartic keeps float64 accuracy for a thin tube."""
    c, R, r = g[:3], abs(g[3]), abs(g[4])
    f = o - c
    s = math.sqrt(d @ d)
    dn = d / s
    tc = -(f @ dn)
    p0 = f + tc * dn
    b = p0 @ dn
    cc = p0 @ p0 + R * R - r * r
    axy, bxy, cxy = dn[0] ** 2 + dn[1] ** 2, p0[0] * dn[0] + p0[1] * dn[1], p0[0] ** 2 + p0[1] ** 2
    coef = [1.0, 4 * b, 4 * b * b + 2 * cc - 4 * R * R * axy, 4 * b * cc - 8 * R * R * bxy, cc * cc - 4 * R * R * cxy]
    L = R + r
    cands = []
    for u in np.roots(coef):
        if abs(u.imag) > 1e-6 * L:
            continue
        u = u.real
        p = p0 + u * dn
        h1, h2 = torus_h(p, R, r)
        if abs(h1) > abs(h2):
            continue  # lemon sheet
        for _ in range(3):
            p = p0 + u * dn
            rho = math.hypot(p[0], p[1])
            dh = 2 * (p @ dn) - (2 * R * (p[0] * dn[0] + p[1] * dn[1]) / rho if rho > 0 else 0)
            if dh == 0:
                break
            u -= torus_h(p, R, r)[0] / dh
        p = p0 + u * dn
        rho = math.hypot(p[0], p[1])
        n = np.array([p[0] * (1 - R / rho), p[1] * (1 - R / rho), p[2]]) if rho > 0 else np.array([0, 0, 1.0])
        cands.append(((tc + u) / s, n))
    return _nearest(cands, tmin, tmax)


REFS = {SPHERE: ref_sphere, TRIANGLE: ref_triangle, BOX: ref_box, CYLINDER: ref_cylinder, CONE: ref_cone,
        TORUS: ref_torus}


def _perp(d):
    a = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 * np.linalg.norm(d) else np.array([0, 1.0, 0])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    return e1, e2 / np.linalg.norm(e2)


def reference(typ, g, rays, flags, size, eps, lscale=None):
    """float64 answers and certainty for each ray (see the module docstring). The sideways
    shift is DELTA * size plus 2 ulps of the ray's length scale (|o - c| + size, or lscale):
    the kernel's rounding of o - c may move the ray by half an ulp of it (the torus
    computes o - c exactly, so its lscale is its own size)."""
    g64 = np.asarray(g, np.float32).astype(np.float64)
    c = g64[:3].copy()
    # solved in the object's frame (origin c: exact for float32 data in float64) and about
    # the point of the ray nearest c (t shared: t = tc + t'), that point formed in long
    # double, so that the float64 reference does not itself lose digits to a far origin
    # or to coordinates much larger than the object
    gl = g64.copy()
    for k in ((0, 3, 6) if typ == TRIANGLE else (0, 3) if typ == BOX else (0,)):
        gl[k:k + 3] -= c
    cl_ = c.astype(np.longdouble)

    def ref(o, d, tmin, tmax):
        tc = -((o - c) @ d) / (d @ d)
        oc = (o.astype(np.longdouble) - cl_ + np.longdouble(tc) * d.astype(np.longdouble)).astype(np.float64)
        h = REFS[typ](gl, oc, d, tmin - tc, tmax - tc, flags)
        return None if h is None else (h[0] + tc, h[1])

    out = []
    for ray in np.asarray(rays, np.float32).astype(np.float64):
        o, d, tmin, tmax = ray[:3], ray[3:6], ray[6], ray[7]
        h0 = ref(o, d, tmin, tmax)
        shift = DELTA * size + 2 * eps * (lscale or np.linalg.norm(o - c) + size)
        sure = True
        e1, e2 = _perp(d)
        for e in (e1, -e1, e2, -e2):
            h = ref(o + shift * e, d, tmin, tmax)
            if (h is None) != (h0 is None):
                sure = False
            elif h is not None:
                if abs(h[0] - h0[0]) * np.linalg.norm(d) > 0.01 * size or h[1] @ h0[1] < math.cos(0.05):
                    sure = False
        out.append((h0, sure))
    return out


def check_hits(prog, typ, g, rays, flags=0, size=1.0, rc=None, nscale=None, min_sure=0.8, label=""):
    # nscale also serves as the lateral scale of the certainty test (see reference)
    """Compares the kernel with the reference on the certain rays; returns the max relative
    t error. size: the object's feature size; rc(p_ref): radius of curvature at the hit
    (default size); nscale: the length scale of the point the normal is computed from
    (default the ray's, |o - c| + size; the torus works from a point near its centre)."""
    idx, t, n = prog.hits(typ, g, rays, flags)
    assert np.all(np.isfinite(t[idx >= 0])) and np.all(np.isfinite(n[idx >= 0])), "NaN/inf in a hit"
    refs = reference(typ, g, rays, flags, size, prog.eps, nscale)
    rays64 = np.asarray(rays, np.float32).astype(np.float64)
    c = np.asarray(g, np.float64)[:3]
    nsure = nhit = 0
    max_rel = max_ang = 0.0
    worst_t = worst_n = 0.0  # error / allowed
    for i, (h, sure) in enumerate(refs):
        if not sure:
            continue
        nsure += 1
        o, d = rays64[i, :3], rays64[i, 3:6]
        assert (idx[i] >= 0) == (h is not None), f"{label} ray {i}: kernel hit={idx[i] >= 0} t={t[i]}, ref={h}"
        if h is None:
            continue
        nhit += 1
        tr, nr = h
        dl = np.linalg.norm(d)
        cos = max(abs(d @ nr) / dl, 0.01)
        scale = np.linalg.norm(o - c) + size
        err_len = abs(t[i] - tr) * dl
        tol_len = K_T * prog.eps * scale / cos
        worst_t = max(worst_t, err_len / tol_len)
        max_rel = max(max_rel, abs(t[i] - tr) / abs(tr))
        nn = n[i] / np.linalg.norm(n[i])
        ang = math.atan2(np.linalg.norm(np.cross(nn, nr)), nn @ nr)  # (acos loses half the digits near 0)
        radius = rc(o + tr * d) if rc else size
        tol_ang = K_T * prog.eps * (nscale or scale) / cos / radius + K_N * prog.eps
        worst_n = max(worst_n, ang / tol_ang)
        max_ang = max(max_ang, ang)
        assert err_len <= tol_len, f"{label} ray {i}: t {t[i]!r} vs {tr!r} (tol {tol_len / dl:.3g})"
        assert ang <= tol_ang, f"{label} ray {i}: normal {nn} vs {nr}, angle {ang:.3g} > {tol_ang:.3g}"
    assert nsure >= min_sure * len(rays), f"{label}: only {nsure} of {len(rays)} rays away from silhouettes"
    assert nhit >= 0.2 * len(rays), f"{label}: only {nhit} hits: the rays do not exercise the primitive"
    print(f"{label} [{prog.prec}] {nhit} hits / {nsure} sure / {len(rays)}: max rel t err {max_rel:.2e}, "
          f"max normal angle {max_ang:.2e}, worst t {worst_t:.3f} / normal {worst_n:.3f} of tolerance")
    return max_rel


def aimed_rays(rng, n, centre, lo, hi, dist, inside_frac=0.0, tmin=0.0, tmax=np.inf):
    """n rays from random directions at distance dist from centre, aimed at uniform points
    of the box lo..hi, with random non-unit direction lengths; inside_frac of them start
    at a point of the box instead."""
    centre = np.asarray(centre, np.float64)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    o = centre + dist * u
    target = rng.uniform(lo, hi, size=(n, 3))
    k = int(inside_frac * n)
    o[:k] = rng.uniform(lo, hi, size=(k, 3))
    dirs = target - o
    dirs[:k] = rng.normal(size=(k, 3))
    dirs *= rng.uniform(0.2, 5.0, size=(n, 1)) / np.linalg.norm(dirs, axis=1)[:, None]
    rays = np.empty((n, 8), np.float32)
    rays[:, :3], rays[:, 3:6], rays[:, 6], rays[:, 7] = o, dirs, tmin, tmax
    return rays


# ---------------------------------------------------------------- random rays per primitive


def test_sphere_random(prog):
    rng = np.random.default_rng(1)
    g = prim(0.3, -0.2, 0.5, 1.5)
    rays = aimed_rays(rng, 400, g[:3], g[:3] - 1.8, g[:3] + 1.8, 6.0, inside_frac=0.15)
    check_hits(prog, SPHERE, g, rays, size=1.5, label="sphere")


def test_sphere_far_and_small(prog):
    rng = np.random.default_rng(2)
    g = prim(100.0, 50.0, -20.0, 0.01)
    rays = aimed_rays(rng, 200, g[:3], g[:3] - 0.012, g[:3] + 0.012, 100.0)
    check_hits(prog, SPHERE, g, rays, size=0.01, label="sphere far")


def test_box_random(prog):
    rng = np.random.default_rng(3)
    g = prim(-1.0, -0.5, 0.0, 2.0, 0.5, 3.0)
    rays = aimed_rays(rng, 400, [0.5, 0, 1.5], [-1.3, -0.8, -0.3], [2.3, 0.8, 3.3], 8.0, inside_frac=0.15)
    check_hits(prog, BOX, g, rays, size=3.0, label="box")
    # axis-parallel rays (d has zero components), including ones in a face plane
    o = np.array([[0.5, 0.0, -5], [0.5, 0.0, 10], [-1.0, 0.0, -5], [5, 0.2, 1.0], [0.5, -0.5, -5]], np.float64)
    d = np.array([[0, 0, 1], [0, 0, -2], [0, 0, 1], [-1, 0, 0], [0, 0, 1]], np.float64)
    rays = np.hstack([o, d, np.zeros((5, 1)), np.full((5, 1), np.inf)]).astype(np.float32)
    idx, t, n = prog.hits(BOX, g, rays)
    assert list(idx[:2]) == [0, 0] and t[0] == pytest.approx(5.0) and t[1] == pytest.approx(3.5)
    assert list(n[0]) == [0, 0, -1] and list(n[1]) == [0, 0, 1] and list(n[3]) == [1, 0, 0]
    assert np.all(np.isfinite(t))


def test_cylinder_random(prog):
    rng = np.random.default_rng(4)
    for flags in (0, PF_CLOSED):
        for L in (2.5, -2.5):
            g = prim(0.2, 0.1, -1.0, 0.8, L)
            zlo, zhi = -1.0 + min(0, L), -1.0 + max(0, L)
            rays = aimed_rays(rng, 300, [0.2, 0.1, (zlo + zhi) / 2], [-0.8, -0.9, zlo - 0.2],
                              [1.2, 1.1, zhi + 0.2], 6.0, inside_frac=0.15)
            check_hits(prog, CYLINDER, g, rays, flags, size=2.5, rc=lambda p: 0.8,
                       label=f"cylinder flags={flags} len={L}")


def test_cone_random(prog):
    rng = np.random.default_rng(5)
    for flags in (0, PF_CLOSED):
        for h in (2.0, -2.0):
            g = prim(-0.3, 0.4, 0.5, 1.0, h)
            zlo, zhi = 0.5 + min(0, h), 0.5 + max(0, h)
            b = np.array([-0.3, 0.4, 0.5])

            def rc(p, b=b):  # the normal turns around the axis: curvature radius ~ distance from the axis
                return max(math.hypot(p[0] - b[0], p[1] - b[1]), 1e-3)

            rays = aimed_rays(rng, 300, [-0.3, 0.4, (zlo + zhi) / 2], [-1.4, -0.7, zlo - 0.2],
                              [0.8, 1.5, zhi + 0.2], 6.0, inside_frac=0.15)
            check_hits(prog, CONE, g, rays, flags, size=2.0, rc=rc, label=f"cone flags={flags} h={h}")


def test_triangle_random(prog):
    rng = np.random.default_rng(6)
    g = prim(0.0, 0.0, 0.0, 2.0, 0.2, 0.1, 0.3, 1.7, -0.4)
    rays = aimed_rays(rng, 400, [0.8, 0.6, 0], [-0.2, -0.2, -0.5], [2.2, 1.9, 0.3], 5.0)
    check_hits(prog, TRIANGLE, g, rays, size=2.0, rc=lambda p: np.inf, label="triangle")


def test_triangle_two_sided_normal(prog):
    g = prim(0, 0, 0, 1, 0, 0, 0, 1, 0)  # (v1-v0)x(v2-v0) = +z
    rays = np.array([[0.2, 0.2, 3, 0, 0, -1, 0, np.inf], [0.2, 0.2, -3, 0, 0, 2, 0, np.inf]], np.float32)
    idx, t, n = prog.hits(TRIANGLE, g, rays)
    assert list(idx) == [0, 0] and t[0] == pytest.approx(3) and t[1] == pytest.approx(1.5)
    for k in range(2):
        assert n[k] / np.linalg.norm(n[k]) == pytest.approx([0, 0, 1])  # not turned toward the ray


def _icosphere(levels):
    t = (1 + 5 ** 0.5) / 2
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11],
         [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    v = [np.array(x, np.float64) / np.linalg.norm(x) for x in v]
    for _ in range(levels):
        mid, nf = {}, []

        def m(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                x = v[a] + v[b]
                v.append(x / np.linalg.norm(x))
                mid[key] = len(v) - 1
            return mid[key]

        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    return np.array(v, np.float32), np.array(f)


def test_triangle_mesh_watertight(prog):
    """Rays through the shared edges and vertices of a closed mesh (and random ones into it)
    must all hit: no ray may slip between two triangles."""
    rng = np.random.default_rng(7)
    v, f = _icosphere(2)
    v = (v * 3.0 + np.float32([10.0, -4.0, 2.5])).astype(np.float32)  # off-origin: non-trivial rounding
    prims = np.zeros((len(f), 16), np.float32)
    prims[:, :9] = v[f].reshape(len(f), 9)
    edges = {(min(a, b), max(a, b)) for tri in f for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0]))}
    edges = np.array(sorted(edges))
    v64 = v.astype(np.float64)
    n = 1500
    e = edges[rng.integers(0, len(edges), n)]
    s = rng.uniform(0, 1, (n, 1))
    targets = v64[e[:, 0]] + s * (v64[e[:, 1]] - v64[e[:, 0]])  # points on shared edges
    targets[:200] = v64[rng.integers(0, len(v), 200)]  # exactly at vertices
    centre = v64.mean(axis=0)
    # from outside, through the edge point into the mesh (within ~60 degrees of the outward
    # normal there, so that the ray really enters: a ray grazing a silhouette edge may miss)
    w = targets - centre
    w /= np.linalg.norm(w, axis=1)[:, None]
    u = rng.normal(size=(n, 3))
    w += 0.5 * u / np.linalg.norm(u, axis=1)[:, None]
    o = targets + rng.uniform(4, 40, (n, 1)) * w / np.linalg.norm(w, axis=1)[:, None]
    d = targets - o
    rays = np.hstack([o, d, np.zeros((n, 1)), np.full((n, 1), np.inf)]).astype(np.float32)
    idx, t, _ = prog.hits(TRIANGLE, prims, rays)
    missed = np.flatnonzero(idx < 0)
    assert len(missed) == 0, f"{len(missed)} of {n} rays through shared edges/vertices slipped through"
    assert np.all(np.abs(t - 1) < 1e-3)  # and hit at the targeted point (t = 1)
    # rays from inside the closed mesh always hit too
    o2 = centre + rng.uniform(-1, 1, (n, 3))
    rays2 = np.hstack([o2, rng.normal(size=(n, 3)), np.zeros((n, 1)), np.full((n, 1), np.inf)]).astype(np.float32)
    idx2, _, _ = prog.hits(TRIANGLE, prims, rays2)
    assert np.all(idx2 >= 0)


# ---------------------------------------------------------------- torus

TORI = {  # name: (R, r)
    "ring": (1.0, 0.25),
    "fat": (1.0, 0.9),
    "thin 1e-2": (1.0, 1e-2),
    "thin 1e-3": (1.0, 1e-3),
    "horn": (1.0, 1.0),
    "spindle": (1.0, 1.5),
    "spindle 1e-3": (1e-3, 1.0),
}


def _torus_rays(rng, n, g, dist):
    R, r = float(g[3]), float(g[4])
    c = g[:3].astype(np.float64)
    # targets on and near the tube: a random point on the circle plus a random offset of ~1.3 r
    phi = rng.uniform(0, 2 * np.pi, n)
    ring = np.stack([R * np.cos(phi), R * np.sin(phi), np.zeros(n)], 1)
    off = rng.uniform(-1.3 * r, 1.3 * r, (n, 3))
    return _aim(rng, c, c + ring + off, dist)


def _aim(rng, c, targets, dist):
    n = len(targets)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    o = c + dist * u
    d = (targets - o) * rng.uniform(0.2, 5.0, (n, 1)) / np.linalg.norm(targets - o, axis=1)[:, None]
    return np.hstack([o, d, np.zeros((n, 1)), np.full((n, 1), np.inf)]).astype(np.float32)


def torus_rc(g):
    """lower bound of the principal radii of curvature at p: r across the tube, and
    rho / sin(normal, axis) >= rho around the axis (which matters near a spindle's cusps)"""
    c, r = g[:3].astype(np.float64), float(abs(g[4]))
    return lambda p: max(min(r, math.hypot(p[0] - c[0], p[1] - c[1])), 1e-6 * r)


TORUS_ERR = {}


@pytest.mark.parametrize("name", list(TORI))
@pytest.mark.parametrize("far", [False, True], ids=["near", "far1e4"])
def test_torus_random(prog, name, far):
    R, r = TORI[name]
    rng = np.random.default_rng(100 + 2 * list(TORI).index(name) + far)
    g = prim(0.5, -0.25, 0.75, R, r)
    L = R + r
    dist = 1e4 * max(R, r) if far else 3.0 * L
    rays = _torus_rays(rng, 150, g, dist)
    rel = check_hits(prog, TORUS, g, rays, size=r, rc=torus_rc(g), nscale=L, min_sure=0.5,
                     label=f"torus {name} {dist:g}")
    TORUS_ERR[(prog.prec, name, far)] = rel


def test_torus_from_inside_the_tube(prog):
    rng = np.random.default_rng(11)
    g = prim(0, 0, 0, 1.0, 0.3)
    n = 200
    phi = rng.uniform(0, 2 * np.pi, n)
    o = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], 1) + rng.uniform(-0.15, 0.15, (n, 3))
    d = rng.normal(size=(n, 3))
    rays = np.hstack([o, d, np.zeros((n, 1)), np.full((n, 1), np.inf)]).astype(np.float32)
    idx, t, nn = prog.hits(TORUS, g, rays)
    assert np.all(idx == 0)
    for i in range(n):
        h = ref_torus(g.astype(np.float64), rays[i, :3].astype(np.float64), rays[i, 3:6].astype(np.float64), 0, np.inf)
        assert t[i] == pytest.approx(h[0], rel=1e-4, abs=1e-5)
        assert (nn[i] / np.linalg.norm(nn[i])) @ h[1] > 0.999  # the exit, outward normal


def test_torus_axis_rays(prog):
    """Rays along the axis go through the hole (miss) when r < R; a spindle torus (r > R)
    is hit at its dimples z = +-sqrt(r^2 - R^2), without NaN."""
    for R, r, hit in ((1.0, 0.25, False), (1.0, 0.999, False), (1e3, 1.0, False), (1.0, 1.5, True), (1.0, 3.0, True)):
        g = prim(0.5, -0.25, 0.75, R, r)
        rays = np.array([[0.5, -0.25, 0.75 - 10 * r, 0, 0, 1, 0, np.inf],
                         [0.5, -0.25, 0.75 + 1e4 * r, 0, 0, -3, 0, np.inf],
                         [0.5, -0.25, 0.75, 0, 0, 1, 0, np.inf]], np.float32)  # from the centre
        idx, t, n = prog.hits(TORUS, g, rays)
        assert np.all(np.isfinite(t[idx >= 0])) and np.all(np.isfinite(n))
        if not hit:
            assert list(idx) == [-1, -1, -1], (R, r)
        else:
            zd = math.sqrt(r * r - R * R)
            assert list(idx) == [0, 0, 0]
            assert t[0] == pytest.approx(10 * r - zd, rel=1e-5)
            assert t[1] == pytest.approx((1e4 * r - zd) / 3, rel=1e-5)
            assert t[2] == pytest.approx(zd, rel=1e-4)  # from inside the solid: the exit at the dimple


def test_torus_tangent_rays(prog):
    """Rays tangent to the tube: on the top circle (z = r), the outer equator and the inner
    equator. No NaN; a reported hit lies at the tangent point (a double root: its float
    position is known to about sqrt(eps) of the size); rays moved off by 1e-3 r to the
    outside miss and those moved in by 1e-3 r hit, near the tangent point."""
    R, r = 1.0, 0.25
    c = np.array([0.5, -0.25, 0.75])
    g = prim(*c, R, r)
    cases = []  # (o, d, t_tangent, offset direction outward)
    for z in (r, -r):  # horizontal, touching the top/bottom circle at (x, 0) x = -R then +R... use y = 0 line
        cases.append((c + [-5, 0, z], [1, 0, 0], 5 - R, [0, 0, np.sign(z)]))
    cases.append((c + [R + r, -5, 0], [0, 1, 0], 5, [1, 0, 0]))  # outer equator, in its plane
    cases.append((c + [R + r, 0, -5], [0, 0, 2], 5 / 2, [1, 0, 0]))  # outer equator, vertical
    cases.append((c + [R - r, 0, -5], [0, 0, 2], 5 / 2, [-1, 0, 0]))  # inner equator, vertical in the hole
    cases.append((c + [-3, -3, r], [1, 1, 0], 3 - R / 2 ** 0.5, [0, 0, 1]))  # diagonal over the top
    sq = math.sqrt(prog.eps)
    for o, d, tt, out in cases:
        o, d, out = np.array(o), np.array(d, np.float64), np.array(out, np.float64)
        rays = np.array([np.r_[o, d, 0, np.inf], np.r_[o + 1e-3 * r * out, d, 0, np.inf],
                         np.r_[o - 1e-3 * r * out, d, 0, np.inf]], np.float32)
        idx, t, n = prog.hits(TORUS, g, rays)
        assert np.all(np.isfinite(t[idx >= 0])) and np.all(np.isfinite(n))
        dl = np.linalg.norm(d)
        if idx[0] >= 0:
            assert abs(t[0] - tt) * dl < 30 * sq * (R + r), (o, d, t[0], tt)
        assert idx[1] < 0, (o, d, "outside offset hit")
        # moved in by e = 1e-3 r: a chord of half-length sqrt(2 rc e) <= 0.2 r about the tangent point
        assert idx[2] >= 0 and abs(t[2] - tt) * dl < 0.2 * r, (o, d, "inside offset", t[2], tt)


def test_torus_parallel_and_equatorial(prog):
    """Deterministic sweeps with closed-form answers. Rays parallel to the axis at distance
    rho from it hit iff |rho - R| < r, at z = -sqrt(r^2 - (rho - R)^2), from near and from
    1e4 (R + r) away; rays across the hole in the equatorial plane meet the four circles
    |x| = R -+ r in turn (stepping tmin past each hit), also from far away."""
    for R, r in ((1.0, 0.25), (1.0, 1e-3), (1e-3, 1.0), (2.0, 2.5), (1e3, 1.0)):
        g = prim(0.5, -0.25, 0.75, R, r)
        c, R, r = g[:3].astype(np.float64), float(g[3]), float(g[4])  # the values the kernel sees
        L = R + r
        k = np.linspace(-1.5, 1.5, 61)
        k = k[np.abs(np.abs(k) - 1) > 0.02]  # not within 2% of r of the silhouette
        rho = np.abs(R + k * r)
        phi = np.linspace(0, 2 * np.pi, len(k), endpoint=False)
        for z0 in (3 * L, 1e4 * L):
            o = np.stack([c[0] + rho * np.cos(phi), c[1] + rho * np.sin(phi), np.full(len(k), c[2] - z0)], 1)
            rays = np.hstack([o, np.tile([0, 0, 2.0], (len(k), 1)), np.zeros((len(k), 1)),
                              np.full((len(k), 1), np.inf)]).astype(np.float32)
            idx, t, _ = prog.hits(TORUS, g, rays)
            o32 = rays[:, :3].astype(np.float64)
            e = np.abs(np.hypot(o32[:, 0] - c[0], o32[:, 1] - c[1]) - R)
            want_hit = e < r
            assert np.array_equal(idx >= 0, want_hit), (R, r, z0)
            zt = c[2] - o32[:, 2] - np.sqrt(np.maximum(r * r - e * e, 0))
            # distance along the ray: ulps of the origin's distance, plus the tube's
            # condition near its rim (dz/drho = (rho - R)/sqrt(r^2 - (rho - R)^2) <= 7 here)
            tol = 8 * prog.eps * (z0 + 8 * L)
            assert np.all(np.abs(2 * t[want_hit] - zt[want_hit]) <= tol), (R, r, z0)
        if r >= R:
            continue  # the equatorial sweep needs a hole
        # far away only where t's own ulps (at 1e4 L) are well below the tube's width
        for x0 in (3 * L,) + ((1e4 * L,) if r > 0.1 * R else ()):
            base = np.r_[c[0] - x0, c[1], c[2], 0.5, 0, 0].astype(np.float32)
            ox = float(base[0])
            want = (c[0] - ox + np.array([-(R + r), -(R - r), R - r, R + r])) / 0.5
            tmins = np.r_[0, (want[:-1] + want[1:]) / 2, want[-1] + r]  # between the hits
            for k, w in enumerate(np.r_[want, np.inf]):
                idx, t, n = prog.hits(TORUS, g, np.array([np.r_[base, tmins[k], np.inf]], np.float32))
                if w == np.inf:
                    assert idx[0] < 0
                else:
                    assert idx[0] == 0 and abs(t[0] - w) * 0.5 <= 8 * prog.eps * (x0 + L), (R, r, x0, t[0], w)


def test_torus_double_define(cl_context, cl_queue):
    """-DRT_TORUS_DOUBLE (the torus solve alone in double inside a float build) compiles
    and agrees with the float64 reference."""
    if "cl_khr_fp64" not in cl_context.devices[0].extensions:
        pytest.skip("device without cl_khr_fp64")
    p = Prog(cl_context, cl_queue, "float", ["-DRT_TORUS_DOUBLE"])
    for name, far in (("thin 1e-3", False), ("ring", True)):
        R, r = TORI[name]
        g = prim(0.5, -0.25, 0.75, R, r)
        rays = _torus_rays(np.random.default_rng(200 + far), 150, g, 1e4 * max(R, r) if far else 3 * (R + r))
        check_hits(p, TORUS, g, rays, size=r, rc=torus_rc(g), nscale=R + r, min_sure=0.5,
                   label=f"torus RT_TORUS_DOUBLE {name}")


def test_torus_accuracy_summary(progs):
    """Reports the max relative t error of the random torus cases (run after them)."""
    if not TORUS_ERR:
        pytest.skip("torus cases not run")
    for prec in PRECS:
        errs = {k[1:]: v for k, v in TORUS_ERR.items() if k[0] == prec}
        if errs:
            worst = max(errs, key=errs.get)
            print(f"torus [{prec}] max relative t error {errs[worst]:.2e} ({worst})")
    # float32: a few ulps of t even for r/R = 1e-3 and origins 1e4 (R + r) away (measured
    # 2.5 ulps; the cases themselves check the condition-scaled tolerance)
    assert max((v for k, v in TORUS_ERR.items() if k[0] == "float"), default=0.0) < 16 * EPS["float"]


# ---------------------------------------------------------------- tmin / tmax, inside origins, caps


def test_tmin_tmax(prog):
    cases = [  # typ, g, flags, o, d, t_entry, t_exit
        (SPHERE, prim(0, 0, 0, 1), 0, [0, 0, -3], [0, 0, 2], 1.0, 2.0),
        (BOX, prim(-1, -1, -1, 1, 1, 1), 0, [0, 0, -3], [0, 0, 2], 1.0, 2.0),
        (CYLINDER, prim(0, 0, 0, 1, 2), 0, [-3, 0, 1], [2, 0, 0], 1.0, 2.0),
        (CONE, prim(0, 0, 0, 1, 2), 0, [-3, 0, 0.5], [2, 0, 0], 1.125, 1.875),
        (TORUS, prim(0, 0, 0, 2, 1), 0, [-5, 0, 0], [2, 0, 0], 1.0, 2.0),
    ]
    for typ, g, flags, o, d, t0, t1 in cases:
        base = np.r_[o, d]
        rays = np.array([np.r_[base, 0, np.inf],  # entry
                         np.r_[base, 0.5 * (t0 + t1), np.inf],  # from inside: exit
                         np.r_[base, 0, 0.5 * (t0 + t1)],  # entry before tmax
                         np.r_[base, 0, 0.99 * t0],  # tmax before the entry: miss
                         np.r_[base, 1.01 * t1, np.inf],  # tmin after the exit (torus: next tube)
                         np.r_[base, t0, np.inf]], np.float32)  # open interval: t0 itself excluded
        idx, t, n = prog.hits(typ, g, rays, flags)
        assert t[0] == pytest.approx(t0, rel=1e-5) and t[1] == pytest.approx(t1, rel=1e-5), typ
        assert t[2] == pytest.approx(t0, rel=1e-5) and idx[3] < 0, typ
        assert t[5] > t0 and t[5] == pytest.approx(t1, rel=1e-5), typ
        if typ == TORUS:
            assert t[4] == pytest.approx(3.0, rel=1e-5)  # the far side of the tube through the hole
        else:
            assert idx[4] < 0, typ
        # outward normals: against the ray at the entry, along it at the exit
        dn = np.array(d, np.float64) / np.linalg.norm(d)
        assert n[0] @ dn < 0 and n[1] @ dn > 0, typ


def test_inside_origin_exit_hit(prog):
    """A ray starting inside returns the exit with the outward normal."""
    cases = [(SPHERE, prim(1, 2, 3, 2), 0, [1.5, 2, 3]), (BOX, prim(0, 0, 0, 2, 3, 4), 0, [1, 1, 1]),
             (CYLINDER, prim(0, 0, 0, 1, 3), PF_CLOSED, [0.2, 0.1, 1]), (CYLINDER, prim(0, 0, 0, 1, 3), 0, [0.2, 0.1, 1]),
             (CONE, prim(0, 0, 0, 1, 3), PF_CLOSED, [0.1, 0.1, 1]), (CONE, prim(0, 0, 0, 1, 3), 0, [0.1, 0.1, 1])]
    rng = np.random.default_rng(12)
    for typ, g, flags, o in cases:
        d = rng.normal(size=(100, 3))
        d[:6] = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]]
        rays = np.hstack([np.tile(o, (100, 1)), d, np.zeros((100, 1)), np.full((100, 1), np.inf)]).astype(np.float32)
        idx, t, n = prog.hits(typ, g, rays, flags)
        g64 = g.astype(np.float64)
        for i in range(100):
            h = REFS[typ](g64, rays[i, :3].astype(np.float64), rays[i, 3:6].astype(np.float64), 0, np.inf, flags)
            assert (idx[i] >= 0) == (h is not None), (typ, flags, d[i])
            if h is not None:
                assert t[i] == pytest.approx(h[0], rel=1e-5), (typ, flags, d[i])
                assert (n[i] / np.linalg.norm(n[i])) @ h[1] > 0.9999
                assert n[i] @ rays[i, 3:6] > 0  # outward = along the leaving ray


def test_caps_open_closed(prog):
    cyl = prim(0, 0, 0, 1, 2)
    cone = prim(0, 0, 0, 1, 2)
    down = np.array([[0.3, 0.2, 5, 0, 0, -1, 0, np.inf],  # down the axis: cap, or through the open tube
                     [0.3, 0.2, -5, 0, 0, 1, 0, np.inf],  # up from below
                     [0.3, 0.2, 5, 0.2, 0, -1, 0, np.inf]], np.float32)  # slanted: open tube's inner wall
    idx, t, n = prog.hits(CYLINDER, cyl, down, PF_CLOSED)
    assert list(idx) == [0, 0, 0] and t[0] == pytest.approx(3) and t[1] == pytest.approx(5)
    assert list(n[0]) == [0, 0, 1] and list(n[1]) == [0, 0, -1]
    idx, t, n = prog.hits(CYLINDER, cyl, down, 0)
    assert list(idx) == [-1, -1, 0]
    # inner wall: (0.3 + 0.2 t)^2 + 0.2^2 = 1 at z = 5 - t in [0, 2]; the outward normal faces away from the ray
    x = math.sqrt(0.96)
    assert t[2] == pytest.approx((x - 0.3) / 0.2, rel=1e-5)
    assert n[2] / np.linalg.norm(n[2]) == pytest.approx([x, 0.2, 0], abs=1e-5)
    # cone: the apex side has no cap; from below the base cap (closed) or the inside of the surface (open)
    idx, t, n = prog.hits(CONE, cone, down[1:2], PF_CLOSED)
    assert idx[0] == 0 and t[0] == pytest.approx(5) and list(n[0]) == [0, 0, -1]
    idx, t, n = prog.hits(CONE, cone, down[1:2], 0)
    rho = math.hypot(0.3, 0.2)  # surface radius 1 - z/2 = rho at z = 2 (1 - rho)
    assert idx[0] == 0 and t[0] == pytest.approx(5 + 2 * (1 - rho), rel=1e-5)
    assert n[0][2] > 0  # outward normal of the side points up and out
    idx, t, n = prog.hits(CONE, cone, down[:1], PF_CLOSED)  # from above: the outside of the side
    assert idx[0] == 0 and t[0] == pytest.approx(5 - 2 * (1 - rho), rel=1e-5)


# ---------------------------------------------------------------- inside tests


def _inside_ref(typ, g, p):
    g = g.astype(np.float64)
    if typ == SPHERE:
        return np.sum((p - g[:3]) ** 2, 1) - g[3] ** 2  # negative inside
    if typ == BOX:
        lo, hi = np.minimum(g[:3], g[3:6]), np.maximum(g[:3], g[3:6])
        return np.max(np.maximum(lo - p, p - hi), 1)
    f = p - g[:3]
    rho = np.hypot(f[:, 0], f[:, 1])
    if typ == CYLINDER:
        z0, z1 = min(0, g[4]), max(0, g[4])
        return np.maximum(rho - abs(g[3]), np.maximum(z0 - f[:, 2], f[:, 2] - z1))
    if typ == CONE:
        h, r = g[4], abs(g[3])
        z0, z1 = min(0, h), max(0, h)
        return np.maximum(rho - r * (1 - f[:, 2] / h), np.maximum(z0 - f[:, 2], f[:, 2] - z1))
    if typ == TORUS:
        return np.hypot(rho - abs(g[3]), f[:, 2]) - abs(g[4])
    raise ValueError(typ)


def test_inside(prog):
    rng = np.random.default_rng(13)
    cases = [(SPHERE, prim(0.5, 0, -1, 1.2)), (BOX, prim(-1, -2, -0.5, 1, 0.5, 2)), (CYLINDER, prim(0, 0, -1, 1, 2)),
             (CYLINDER, prim(0, 0, 1, 1, -2)), (CONE, prim(0, 0, -1, 1, 2)), (CONE, prim(0, 0, 1, 1.5, -2)),
             (TORUS, prim(0, 0, 0, 1.5, 0.5)), (TORUS, prim(0, 0, 0, 0.5, 1.0))]
    for typ, g in cases:
        p = rng.uniform(-2.2, 2.2, (4000, 3)).astype(np.float32)
        ref = _inside_ref(typ, g, p.astype(np.float64))
        for flags in (0, PF_CLOSED):  # open cylinders and cones count as closed
            got = prog.insides(typ, g, p, flags)
            sure = np.abs(ref) > 1e-5  # away from the boundary (float rounding of p and g)
            assert np.array_equal(got[sure], ref[sure] < 0), typ
            assert 0.01 < np.mean(got) < 0.99
    tri = prim(0, 0, 0, 1, 0, 0, 0, 1, 0)
    assert not prog.insides(TRIANGLE, tri, np.array([[0.2, 0.2, 0], [0.2, 0.2, 0.1]])).any()


# ---------------------------------------------------------------- texture coordinates


def test_uv_sphere(prog):
    g = prim(1, 2, 3, 2)
    c = np.array([1, 2, 3.0])
    s = 1 / math.sqrt(2)
    pts = np.array([[2, 0, 0], [0, 2, 0], [-2, 0, 0], [0, -2, 0], [0, 0, 2], [0, 0, -2], [2 * s, 0, 2 * s]]) + c
    uv = prog.uvs(SPHERE, g, pts, pts - c)
    # u = (atan2(y, x) - pi/2) / 2pi wrapped: +x -> 0.75, +y -> 0, -x -> 0.25, -y -> 0.5; v: +z pole 0, -z pole 1
    expect = [[0.75, 0.5], [0.0, 0.5], [0.25, 0.5], [0.5, 0.5], [None, 0.0], [None, 1.0], [0.75, 0.25]]
    for (u, v), (eu, ev) in zip(uv, expect):
        if eu is not None:
            assert u == pytest.approx(eu, abs=1e-6)
        assert v == pytest.approx(ev, abs=1e-6)
        assert 0 <= u < 1


def test_uv_triangle(prog):
    g = prim(0, 0, 0, 2, 0, 0, 0, 2, 0, 0.1, 0.2, 0.9, 0.3, 0.4, 0.8)
    pts = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [2 / 3, 2 / 3, 0], [1, 1, 0]])
    n = np.tile([0, 0, 1.0], (5, 1))
    uv = prog.uvs(TRIANGLE, g, pts, n, 0)
    assert uv == pytest.approx(np.array([[0, 0], [1, 0], [0, 1], [1 / 3, 1 / 3], [0.5, 0.5]]), abs=1e-6)
    uv = prog.uvs(TRIANGLE, g, pts, n, PF_UV)
    want = [[0.1, 0.2], [0.9, 0.3], [0.4, 0.8], [(0.1 + 0.9 + 0.4) / 3, (0.2 + 0.3 + 0.8) / 3], [0.65, 0.55]]
    assert uv == pytest.approx(np.array(want), abs=1e-6)


def test_uv_box(prog):
    g = prim(-1, -2, -3, 1, 2, 3)  # extents 2, 4, 6
    # (point, normal, (u, v)): each face seen from outside, +z up on the sides, +y up on the z faces
    cases = [([1, -1, 1.5], [1, 0, 0], (0.25, 0.25)),  # +x: right is +y
             ([-1, -1, 1.5], [-1, 0, 0], (0.75, 0.25)),  # -x: right is -y
             ([0.5, 2, -1.5], [0, 1, 0], (0.25, 0.75)),  # +y: right is -x
             ([0.5, -2, -1.5], [0, -1, 0], (0.75, 0.75)),  # -y: right is +x
             ([0.5, 1, 3], [0, 0, 1], (0.75, 0.25)),  # +z: right +x, up +y
             ([0.5, 1, -3], [0, 0, -1], (0.25, 0.25))]  # -z: right -x, up +y
    p = np.array([c[0] for c in cases], np.float64)
    n = np.array([c[1] for c in cases], np.float64)
    uv = prog.uvs(BOX, g, p, n)
    assert uv == pytest.approx(np.array([c[2] for c in cases]), abs=1e-6)
    uv2 = prog.uvs(BOX, g, p, -n)  # a normal turned toward the ray picks the same face
    assert uv2 == pytest.approx(uv, abs=1e-6)


def test_uv_cylinder_cone(prog):
    cyl = prim(1, 1, 1, 2, 4)
    p = np.array([[3, 1, 1], [1, 3, 5], [-1, 1, 3], [2, 1, 5], [1, 0, 1]], np.float64)
    n = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], np.float64)
    for flags in (0, PF_CLOSED):
        uv = prog.uvs(CYLINDER, cyl, p, n, flags)
        # side: angle of +x -> 0.75, +y -> 0, -x -> 0.25; v = 1 - z/len: 1 at the base, 0 at the top rim
        assert uv[:3] == pytest.approx(np.array([[0.75, 1], [0, 0], [0.25, 0.5]]), abs=1e-6)
        if flags:  # caps: u = 0.5 + x/2r, v = 0.5 - y/2r
            assert uv[3:] == pytest.approx(np.array([[0.75, 0.5], [0.5, 0.75]]), abs=1e-6)
    cone = prim(0, 0, 0, 2, 4)
    p = np.array([[2, 0, 0], [0, 1, 2], [0, 0, 4], [-1, 0, 0], [0, -1.9, 0]], np.float64)
    n = np.array([[2, 0, 1], [0, 2, 1], [0, 0, 1], [0, 0, -1], [0, 0, -1]], np.float64)
    uv = prog.uvs(CONE, cone, p, n, PF_CLOSED)
    assert uv[0] == pytest.approx([0.75, 1], abs=1e-6)  # base rim: as near the cap as the side; the side wins
    assert uv[1] == pytest.approx([0, 0.5], abs=1e-6)
    assert uv[2][1] == pytest.approx(0, abs=1e-6)  # apex: v = 0
    assert uv[3] == pytest.approx([0.25, 0.5], abs=1e-6) and uv[4] == pytest.approx([0.5, 0.975], abs=1e-6)


def test_uv_torus(prog):
    g = prim(1, 2, 3, 2, 0.5)
    c = np.array([1, 2, 3.0])
    p = np.array([[2.5, 0, 0], [2, 0, 0.5], [1.5, 0, 0], [2, 0, -0.5], [0, 2.5, 0], [-2, 0, 0.5]]) + c
    uv = prog.uvs(TORUS, g, p, p - c)
    # u by the angle about z; v = atan2(z, rho - R) / 2pi wrapped: outer 0, top 0.25, inner 0.5, bottom 0.75
    want = [[0.75, 0], [0.75, 0.25], [0.75, 0.5], [0.75, 0.75], [0, 0], [0.25, 0.25]]
    assert uv == pytest.approx(np.array(want), abs=1e-6)
