"""Camera and light sampling against analytic expectations:
jittered supersampling, soft shadows, depth of field, fisheye, coloured
shadows and the determinism of the counter-based random numbers
(extensions.md 1, 6, 7, 8.2, 8.4).

Every expectation below is computed here from the geometry of the scene
(float64), never from a stored image. Statistical bounds are stated where
they are used; the renders are deterministic for a given device, so a bound
that holds does not flake.

Scenes are written to tmp_path as RAY text, small, and grouped so that each
group shares one kernel build (same -D defines): jitter (triangles,
RT_JITTER), penumbra (triangles, RT_SOFT_SHADOWS), DOF (spheres + triangles,
RT_DOF; dummy primitives out of view keep the types equal), fisheye (spheres,
RT_FISHEYE; + RT_DOF once), colour shadows (spheres + triangles, with and
without RT_COLOR_SHADOWS) and determinism (everything). About 4 s with warm
kernel caches, 13 s cold, on 2 CPU cores.
"""
import math

import numpy as np
import pytest

import rtcl
from rtcl import renderer
from rtcl.renderer import render

HEADER = "#version HMCCS155FALL2002\n"


def write(tmp_path, name, body):
    p = tmp_path / name
    p.write_text(HEADER + body + "\n#rayfile_end\n")
    return p


def rend(ctx, queue, scene, *opts, tile=65536, local_size=None):
    with rtcl.Session(scene, *opts) as s:
        assert s.warnings == [], s.warnings
        img, _ = render(s, ctx, queue, tile=tile, local_size=local_size)
    return img.astype(np.float64)


def defines(scene, *opts):
    with rtcl.Session(scene, *opts) as s:
        return s.defines.split()


def tri(m, a, b, c):
    f = lambda v: " ".join(repr(float(x)) for x in v)  # noqa: E731
    return f"#triangle -m {m} -- {f(a)}   {f(b)}   {f(c)}\n"


def sph(m, c, r):
    return f"#sphere -m {m} -- {float(c[0])!r} {float(c[1])!r} {float(c[2])!r} {float(r)!r}\n"


def emissive(name, rgb=(1, 1, 1)):
    return f"#material -n {name} -- 0 0 0  0 0 0  0 0 0  {rgb[0]} {rgb[1]} {rgb[2]}  0 0 1\n"


def diffuse(name, rgb=(1, 1, 1), kt=0.0):
    return f"#material -n {name} -- 0 0 0  {rgb[0]} {rgb[1]} {rgb[2]}  0 0 0  0 0 0  0 {kt} 1\n"


def image_dist(H, half_angle):
    """D = (H/2) / tan(halfHeightAngle), pixels (ray-format.md #camera)."""
    return 0.5 * H / math.tan(math.radians(half_angle))


# ---------------------------------------------------------------------------
# Jitter (-j): an emissive half-plane seen face on. Camera at z=5 looking
# down -z at the plane z=0: pixel coordinates (px, py) from the top-left map
# to the plane by x = (px - W/2) * 5/D, y = (H/2 - py) * 5/D, so a line in
# the plane is a line in the image and each pixel's covered fraction is the
# area of the unit square on one side of it (computed exactly below).

JIT_W = JIT_H = 48
JIT_HALF = 20.0
JIT_Z = 5.0


def edge_scene(tmp_path, name, p0, p1, W, H):
    """Half-plane to the left of the directed image line p0 -> p1 (pixel
    coordinates, y down), emissive 1 on background 0."""
    D = image_dist(H, JIT_HALF)

    def world(p):
        return ((p[0] - W / 2) * JIT_Z / D, (H / 2 - p[1]) * JIT_Z / D, 0.0)

    p0, p1 = np.array(p0, float), np.array(p1, float)
    t = (p1 - p0) / np.linalg.norm(p1 - p0)
    left = np.array([t[1], -t[0]])  # left of the direction in y-down pixel coordinates
    a, b = p0 - 1000 * t, p0 + 1000 * t
    c = p0 + 1000 * left
    body = (f"#camera 0 0 {JIT_Z}  0 0 -1  0 1 0  {JIT_HALF}\n#background 0 0 0\n#ambient 0 0 0\n"
            + emissive("e") + tri("e", world(a), world(b), world(c)))
    return write(tmp_path, name, body), (p0, left)


def coverage(W, H, p0, n):
    """Exact area of each pixel square on the side {x : n . (x - p0) > 0}."""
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
            area = 0.0
            for i in range(len(out)):
                (x0, y0), (x1, y1) = out[i], out[(i + 1) % len(out)]
                area += x0 * y1 - x1 * y0
            cov[py, px] = abs(area) / 2
    return cov


@pytest.mark.parametrize("sampler", ["random", "stratified"])
def test_jitter_half_covered_pixel_mean_is_covered_fraction(tmp_path, cl_context, cl_queue, sampler):
    """A vertical edge through column 8 at x = 8.6 (covered fraction 0.6 on
    the left): the mean of column 8 over 16 rows and 8 seeds converges to 0.6.
    Bound: 4 sigma of the random sampler, sigma = sqrt(p(1-p) / (N * 16 * 8))
    (stratified sampling with equal strata has no larger variance). N = 10
    and 7 are not squares: the stratified grid (5x2, 7x1) must stay unbiased;
    the former ceil(sqrt(N))^2 grid filled only the first N cells and gave
    0.48 at N = 10."""
    W = H = 16
    path, _ = edge_scene(tmp_path, "edge_v.ray", (8.6, 20.0), (8.6, -4.0), W, H)
    p = 0.6
    for N in (7, 10, 64, 1024):
        vals = [rend(cl_context, cl_queue, path, "-z", W, H, "-j", N, "--sampler", sampler, "--seed", seed)[:, 8, 0]
                for seed in range(8)]
        mean = float(np.mean(vals))
        bound = 4 * math.sqrt(p * (1 - p) / (N * H * 8))
        assert abs(mean - p) <= bound, (sampler, N, mean, bound)
    # columns left of the edge are fully covered, right of it empty: exactly 1 and 0
    img = rend(cl_context, cl_queue, path, "-z", W, H, "-j", 16, "--sampler", sampler)
    assert np.all(img[:, :8] == 1.0) and np.all(img[:, 9:] == 0.0)


def _rms_curve(cl_context, cl_queue, path, cov, sampler, Ns, seeds):
    mask = (cov > 0) & (cov < 1)
    rms = []
    for N in Ns:
        err = [rend(cl_context, cl_queue, path, "-z", JIT_W, JIT_H, "-j", N, "--sampler", sampler, "--seed", s)[..., 0]
               [mask] - cov[mask] for s in seeds]
        rms.append(math.sqrt(float(np.mean(np.square(err)))))
    return np.array(rms)


def test_jitter_error_slopes_random_and_stratified(tmp_path, cl_context, cl_queue):
    """RMS pixel error on a slanted edge (about 60 partly covered pixels,
    3 seeds) for N = 4, 8, ..., 256 jitter samples; least-squares slope of
    log(RMS) on log(N). Expected: -0.5 for random (variance p(1-p)/N);
    about -0.75 for stratified on an edge (only the ~sqrt(N) cells the edge
    crosses have variance, each (1/N)^2: RMS ~ N^-3/4). Asserted: random in
    [-0.6, -0.4], stratified in [-0.9, -0.65] and below random at every N."""
    path, (p0, n) = edge_scene(tmp_path, "edge_s.ray", (3.3, 45.1), (44.2, 2.7), JIT_W, JIT_H)
    cov = coverage(JIT_W, JIT_H, p0, n)
    assert 40 < ((cov > 0) & (cov < 1)).sum() < 100
    Ns = [4, 8, 16, 32, 64, 128, 256]
    seeds = range(3)
    rnd = _rms_curve(cl_context, cl_queue, path, cov, "random", Ns, seeds)
    strat = _rms_curve(cl_context, cl_queue, path, cov, "stratified", Ns, seeds)
    slope_r = np.polyfit(np.log(Ns), np.log(rnd), 1)[0]
    slope_s = np.polyfit(np.log(Ns), np.log(strat), 1)[0]
    print(f"jitter RMS slopes: random {slope_r:.3f}, stratified {slope_s:.3f}")
    assert -0.6 <= slope_r <= -0.4, (slope_r, rnd)
    assert -0.9 <= slope_s <= -0.65, (slope_s, strat)
    assert np.all(strat < rnd), (strat, rnd)


# ---------------------------------------------------------------------------
# Soft shadows (-h): light (radius 0.5, centre C = (-2, 0, 4)) above an
# opaque half-plane occluder {z = 2, x < 0}; the floor z = 0 (diffuse 1).
# The camera sits at z = 1 under the occluder looking straight down at the
# floor, so it sees only the floor (pixel centres map to floor points).
# For a floor point P the light's disk faces P (normal L = (C - P)/|C - P|);
# a disk point q is hidden when the segment P-q crosses the occluder, i.e.
# g(q) = w . q - 2 P.x < 0 with w = (2, 0, P.x) (the plane through P and the
# occluder's edge). With s = g(C) / (r |w_perp|), w_perp the part of w in the
# disk's plane, the visible fraction of the disk is
#     V(s) = 1 - (acos(s) - s sqrt(1 - s^2)) / pi,  s in [-1, 1],
# 0 for s <= -1, 1 for s >= 1. The penumbra is where |s| < 1; its width on
# the floor follows from similar triangles through the occluder's edge and
# the disk's two extreme points (the disk tilted ~45 degrees toward P: 1.48;
# a horizontal disk would give 1.0).

SS_LIGHT = np.array([-2.0, 0.0, 4.0])
SS_RADIUS = 0.5
SS_ATTEN = (1.0, 0.0, 0.05)
SS_W, SS_H = 96, 8
SS_CAM = (2.1, 0.0, 1.0)
SS_D = SS_W / 2 / 1.1  # half the image width covers 1.1 floor units
SS_HALF = math.degrees(math.atan(SS_H / 2 / SS_D))


def penumbra_scene(tmp_path, name, occluder=True):
    z = 2.0 if occluder else -5.0  # below the floor nothing is in the way
    body = (f"#camera {SS_CAM[0]} {SS_CAM[1]} {SS_CAM[2]}  0 0 -1  0 1 0  {SS_HALF!r}\n"
            "#background 0 0 0\n#ambient 0 0 0\n"
            f"#light_point -r {SS_RADIUS} -- 1 1 1  {SS_LIGHT[0]} {SS_LIGHT[1]} {SS_LIGHT[2]}  "
            f"{SS_ATTEN[0]} {SS_ATTEN[1]} {SS_ATTEN[2]}\n"
            + diffuse("floor") + diffuse("occ")
            + tri("floor", (-20, -20, 0), (20, -20, 0), (20, 20, 0)) + tri("floor", (-20, -20, 0), (20, 20, 0), (-20, 20, 0))
            + tri("occ", (0, -50, z), (0, 50, z), (-50, 0, z)))
    return write(tmp_path, name, body)


def penumbra_expect(px, py=SS_H / 2 - 0.5):
    """Floor points of pixel centres (px, py) (arrays) -> s, V(s), unshadowed E."""
    x = SS_CAM[0] + (px + 0.5 - SS_W / 2) / SS_D * SS_CAM[2]
    y = SS_CAM[1] + (SS_H / 2 - (py + 0.5)) / SS_D * SS_CAM[2]
    P = np.stack(np.broadcast_arrays(x, y, np.zeros_like(x)), -1)
    x = P[..., 0]
    d = SS_LIGHT - P
    dist = np.linalg.norm(d, axis=-1)
    L = d / dist[..., None]
    w = np.stack([np.full_like(x, 2.0), np.zeros_like(x), x], -1)
    g = w @ SS_LIGHT - 2 * x
    wp = np.sqrt(np.sum(w * w, -1) - np.sum(w * L, -1) ** 2)
    s = g / (SS_RADIUS * wp)
    sc = np.clip(s, -1, 1)
    V = 1 - (np.arccos(sc) - sc * np.sqrt(1 - sc * sc)) / np.pi
    A = 1 / (SS_ATTEN[0] + SS_ATTEN[1] * dist + SS_ATTEN[2] * dist ** 2)
    return s, V, A * L[..., 2]


def test_soft_shadow_penumbra(tmp_path, cl_context, cl_queue):
    """-h 256, stratified. Width: the pixels with 0 < CH < 1 span the
    predicted 64.5 pixels (1.48 floor units) within 3 pixels (5%; at each end
    about one pixel sees less than 1/256 of the disk, which 256 rays can
    miss: 62 measured). Profile: CH = E / E_unshadowed
    against V(s) over the penumbra: RMS <= 0.012 and max <= 0.05 (measured
    0.0075 and 0.027; the random sampler's own noise, sqrt(V(1-V)/256), is
    ~0.024 RMS, so the bound also shows the stratification works). Full
    shadow is exactly 0, full light exactly the image without the occluder,
    which is A * N.L from the light's centre within 1e-5 (8.2: A from the
    centre; averaging A over the disk would differ by 0.3%)."""
    opts = ("-z", SS_W, SS_H, "-h", 256, "--sampler", "stratified")
    img = rend(cl_context, cl_queue, penumbra_scene(tmp_path, "pen.ray"), *opts)[..., 0]
    free = rend(cl_context, cl_queue, penumbra_scene(tmp_path, "pen0.ray", occluder=False), *opts)[..., 0]
    py, px = np.mgrid[0:SS_H, 0:SS_W].astype(float)
    s, V, E0 = penumbra_expect(px, py)
    # unshadowed: A and N.L from the light's centre (float32 shading: 1e-5)
    assert np.allclose(free, E0, rtol=1e-5, atol=0), np.abs(free / E0 - 1).max()
    full_shadow, full_light = s < -1 - 1e-3, s > 1 + 1e-3
    assert full_shadow.sum() > 5 * SS_H and full_light.sum() > 5 * SS_H
    assert np.all(img[full_shadow] == 0.0)
    assert np.all(img[full_light] == free[full_light])
    ch = img / free
    pen = (s > -1) & (s < 1)
    rms, worst = math.sqrt(float(np.mean(np.square(ch - V)[pen]))), float(np.abs(ch - V).max())
    print(f"penumbra profile error: rms {rms:.4f} max {worst:.4f}")
    assert rms <= 0.012 and worst <= 0.05, (rms, worst)
    # width: predicted from where |s| = 1 (bisection), measured from the pixels in the penumbra
    def root(target):
        lo, hi = -20.0, 120.0
        for _ in range(80):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if penumbra_expect(np.array(mid))[0] < target else (lo, mid)
        return lo
    width_px = root(1.0) - root(-1.0)
    # similar triangles: the penumbra ends where the line from the disk's extreme
    # point q (C +- r a, a in the disk's plane across the edge, the disk facing
    # that end point) through the occluder's edge (x = 0, z = 2) meets the floor:
    # x = -2 q.x / (q.z - 2); iterated because the disk turns to face the end
    ends = []
    for sign in (1, -1):
        x = 2.0
        for _ in range(60):
            L = SS_LIGHT - (x, 0, 0)
            L /= np.linalg.norm(L)
            q = SS_LIGHT + sign * SS_RADIUS * np.array([L[2], 0.0, -L[0]])
            x = -2 * q[0] / (q[2] - 2)
        ends.append(x)
    width_pred = abs(ends[1] - ends[0])
    print(f"penumbra width: similar triangles {width_pred:.4f}, |s| < 1 {width_px / SS_D * SS_CAM[2]:.4f}")
    assert abs(width_pred - width_px / SS_D * SS_CAM[2]) < 1e-6
    assert abs(width_pred - 1.0) > 0.4  # a disk lying flat instead of facing the point: 1.0
    for row in ch:
        n_pen = int(np.sum((row > 0) & (row < 1)))
        assert abs(n_pen - width_px) <= 3, (n_pen, width_px)


def test_soft_shadows_random_sampler_unbiased(tmp_path, cl_context, cl_queue):
    """The random sampler over the disk: CH averaged over the 8 rows matches
    V(s) within 4 sigma, sigma = sqrt(V(1-V) / (64 * 8)) + 1e-3."""
    img = rend(cl_context, cl_queue, penumbra_scene(tmp_path, "pen.ray"), "-z", SS_W, SS_H, "-h", 64,
               "--sampler", "random")[..., 0]
    free = rend(cl_context, cl_queue, penumbra_scene(tmp_path, "pen0.ray", occluder=False), "-z", SS_W, SS_H,
                "-h", 64, "--sampler", "random")[..., 0]
    s, V, _ = penumbra_expect(np.arange(SS_W, dtype=float))  # V does not depend on y
    ch = (img / free).mean(0)
    assert np.all(np.abs(ch - V) <= 4 * np.sqrt(V * (1 - V) / (64 * SS_H)) + 1e-3)


# ---------------------------------------------------------------------------
# Depth of field (#focal_blur FOCUS APERTURE): camera at the origin looking
# down -z; FOCUS 10, APERTURE 1.2. Emissive objects on background 0.

DOF_W = DOF_H = 64
DOF_HALF = 20.0
DOF_FOCUS, DOF_AP = 10.0, 1.2
DOF_D = image_dist(DOF_H, DOF_HALF)
DOF_HEAD = (f"#camera 0 0 0  0 0 -1  0 1 0  {DOF_HALF}\n#focal_blur {DOF_FOCUS} {DOF_AP}\n"
            "#background 0 0 0\n#ambient 0 0 0\n" + emissive("e"))


def test_dof_focal_plane_sharp(tmp_path, cl_context, cl_queue):
    """A vertical edge on the focal plane (z = -10) seen with 64 lens rays
    through pixel centres (-j 1): every lens ray of a pixel meets the same
    focal-plane point, so each row changes from 1 to 0 within at most one
    pixel. The same edge at z = -20 (blur radius 5.3 px by 8.4) is wide, so
    the test can fail."""
    def edge_at(z):
        x = 0.3 * (-z) / DOF_D  # image x = +0.3 px from the centre
        return tri("e", (x, -1000, z), (x, 1000, z), (x - 1000, 0, z)) + sph("e", (0, 0, 50), 0.1)

    for z, lo, hi in ((-DOF_FOCUS, 0, 1), (-2 * DOF_FOCUS, 6, 20)):
        img = rend(cl_context, cl_queue, write(tmp_path, f"f{-z}.ray", DOF_HEAD + edge_at(z)), "-z", DOF_W, DOF_H,
                   "-f", 64)[..., 0]
        partial = ((img > 0) & (img < 1)).sum(1)
        assert lo <= partial.min() and partial.max() <= hi, (z, partial)
        assert np.all(img[:, : DOF_W // 2 - 12] == 1) and np.all(img[:, DOF_W // 2 + 12:] == 0)


def test_dof_blur_radius(tmp_path, cl_context, cl_queue):
    """Two small emissive spheres (image radius rs*D/z = 1.76 px), one in
    front of the focal plane (z = 5, image x = -16 px) and one behind (z = 20,
    x = +16 px). Predicted blur radius (8.4): APERTURE*|z-FOCUS|/z*D/FOCUS =
    10.55 px and 5.28 px. The blurred image is the uniform lens disk of radius
    Rb convolved with the sphere's disk of radius rsi, whose second moment
    about the centroid is (Rb^2 + rsi^2)/2; so Rb = sqrt(2 m2 - rsi^2),
    asserted within 10% of the prediction. The centroids sit at the pinhole
    image positions (within 0.3 px)."""
    body = DOF_HEAD + tri("e", (0, 0, 60), (1, 0, 60), (0, 1, 60))
    specs = []
    for z, X0 in ((5.0, -16.0), (20.0, 16.0)):
        rs = 0.02 * z
        body += sph("e", (X0 * z / DOF_D, 0.0, -z), rs)
        specs.append((z, X0, rs * DOF_D / z, DOF_AP * abs(z - DOF_FOCUS) / z * DOF_D / DOF_FOCUS))
    img = rend(cl_context, cl_queue, write(tmp_path, "blur.ray", body), "-z", DOF_W, DOF_H, "-f", 1024,
               "--sampler", "stratified")[..., 0]
    ys, xs = np.mgrid[0:DOF_H, 0:DOF_W]
    X = xs + 0.5 - DOF_W / 2
    Y = DOF_H / 2 - (ys + 0.5)
    for z, X0, rsi, rb_pred in specs:
        sel = np.abs(X - X0) < 15
        w = np.where(sel, img, 0.0)
        cx, cy = (w * X).sum() / w.sum(), (w * Y).sum() / w.sum()
        m2 = (w * ((X - cx) ** 2 + (Y - cy) ** 2)).sum() / w.sum()
        rb = math.sqrt(2 * m2 - rsi ** 2)
        # the light is conserved: the image integrates to the sphere's image area
        assert abs(w.sum() / (math.pi * rsi ** 2) - 1) < 0.1
        assert abs(cx - X0) < 0.3 and abs(cy) < 0.3, (z, cx, cy)
        assert abs(rb / rb_pred - 1) <= 0.10, (z, rb, rb_pred)


# ---------------------------------------------------------------------------
# Fisheye (-e ANGLE): camera at the origin looking down -z (right = +x,
# up = +y) inside a large emissive sphere (blue) so that every ray hits
# something; small red spheres at known angles. R = min(W, H)/2 = 32.

FE_W, FE_H = 96, 64
FE_R = min(FE_W, FE_H) / 2
FE_BG = (0.25, 0.5, 0.75)
FE_DOTS = [  # (theta, phi) in degrees, distance 10, radius 1 (5.7 degrees)
    (90.0, 0.0), (90.0, 90.0), (90.0, 225.0), (45.0, 180.0), (0.0, 0.0)]


def fisheye_scene(tmp_path):
    body = (f"#camera 0 0 0  0 0 -1  0 1 0  30\n#background {FE_BG[0]} {FE_BG[1]} {FE_BG[2]}\n#ambient 0 0 0\n"
            + emissive("blue", (0, 0, 1)) + emissive("red", (1, 0, 0)) + sph("blue", (0, 0, 0), 100.0))
    for th, ph in FE_DOTS:
        t, p = math.radians(th), math.radians(ph)
        d = (math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), -math.cos(t))
        body += sph("red", tuple(10 * c for c in d), 1.0)
    return write(tmp_path, "fish.ray", body)


def fisheye_expect(angle):
    """Per pixel centre: r (pixels), and the angle (degrees) of its 8.4 ray to
    the nearest red sphere's centre (nan outside the circle)."""
    ys, xs = np.mgrid[0:FE_H, 0:FE_W]
    x = xs + 0.5 - FE_W / 2
    y = FE_H / 2 - (ys + 0.5)
    r = np.hypot(x, y)
    theta = r / FE_R * math.radians(angle)
    phi = np.arctan2(y, x)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), -np.cos(theta)], -1)
    best = np.full(r.shape, 180.0)
    for th, ph in FE_DOTS:
        t, p = math.radians(th), math.radians(ph)
        c = np.array([math.sin(t) * math.cos(p), math.sin(t) * math.sin(p), -math.cos(t)])
        best = np.minimum(best, np.degrees(np.arccos(np.clip(d @ c, -1, 1))))
    return r, np.where(r > FE_R, np.nan, best)


@pytest.mark.parametrize("angle", [90.0, 150.0])
def test_fisheye_mapping(tmp_path, cl_context, cl_queue, angle):
    """Pixel centres (-j 1): outside the circle (r > R) exactly the
    background; inside, red exactly where the 8.4 ray is within the spheres'
    angular radius asin(1/10) = 5.74 degrees (pixels within 0.3 degrees of a
    silhouette are not judged). With ANGLE 90 the spheres at 90 degrees are
    centred on the circle's edge: along their direction, the last pixel
    inside the circle is red, and they reach inward to R (1 - 5.74/90)."""
    img = rend(cl_context, cl_queue, fisheye_scene(tmp_path), "-z", FE_W, FE_H, "-e", angle)
    r, ang = fisheye_expect(angle)
    outside = r > FE_R
    assert outside.sum() > 0.3 * r.size
    assert np.all(img[outside] == np.array(FE_BG, np.float32))
    inside = ~outside
    red = (img[..., 0] == 1) & (img[..., 2] == 0)
    blue = (img[..., 0] == 0) & (img[..., 2] == 1)
    alpha = math.degrees(math.asin(0.1))
    judged = inside & (np.abs(ang - alpha) > 0.3)
    assert np.all(red[judged] == (ang[judged] < alpha)) and np.all((red | blue)[inside])
    if angle == 90.0:
        for ph in (0.0, 90.0, 225.0):
            u = np.array([math.cos(math.radians(ph)), math.sin(math.radians(ph))])
            # pixels of this sphere's blob: red and within 30 degrees of its direction in the image
            ys, xs = np.nonzero(red)
            v = np.stack([xs + 0.5 - FE_W / 2, FE_H / 2 - (ys + 0.5)], -1)
            along = v @ u
            sel = along > 0.5 * FE_R
            sel &= np.abs(v[:, 0] * u[1] - v[:, 1] * u[0]) < 0.5 * along
            rr = np.hypot(v[sel, 0], v[sel, 1])
            assert rr.max() > FE_R - 1.5, (ph, rr.max())  # reaches the edge
            assert abs(rr.min() - FE_R * (1 - alpha / 90)) < 1.5, (ph, rr.min())
        # the 45-degree sphere sits at r = R/2: its blob's centroid
        ys, xs = np.nonzero(red & (r < 0.75 * FE_R))
        x = xs + 0.5 - FE_W / 2
        cx = np.mean(x[x < -4])
        assert abs(cx + FE_R / 2) < 0.5, cx


def test_fisheye_with_focal_blur(tmp_path, cl_context, cl_queue):
    """Fisheye and #focal_blur together (-e 180): a ray at 90 degrees or more
    from the view never meets the focal plane, so it stays the undisplaced
    fisheye ray (no NaN, no ray thrown backwards): beyond 95 degrees the
    image equals the fisheye image without the lens, and it is finite."""
    path = fisheye_scene(tmp_path)
    lens = write(tmp_path, "fish_lens.ray", path.read_text().replace("#rayfile_end", "").replace(HEADER, "")
                 + "#focal_blur 5 1.5\n")
    opts = ("-z", FE_W, FE_H, "-e", 180)
    a = rend(cl_context, cl_queue, path, *opts)
    b = rend(cl_context, cl_queue, lens, *opts, "-f", 4)
    r, _ = fisheye_expect(180.0)
    assert np.isfinite(b).all()
    far = (r <= FE_R) & (r / FE_R * 180 > 95)
    assert far.sum() > 100 and np.array_equal(a[far], b[far])
    assert not np.array_equal(a[r / FE_R * 180 < 60], b[r / FE_R * 180 < 60])  # the lens blurs the rest


# ---------------------------------------------------------------------------
# Coloured shadows (-k): a point light (radius 0: hard) at (0, 0, 5) over the
# floor z = 0; a red transparent sphere (CD = (0.9, 0.3, 0.2), kt = 0.6) and
# an opaque one at z = 2.5; the camera at z = 1.5 under them looking down.

CS_W, CS_H = 64, 32
CS_CAM_Z = 1.5
CS_D = CS_W / 2 / (3.5 / CS_CAM_Z)  # the image spans x in [-3.5, 3.5] on the floor
CS_HALF = math.degrees(math.atan(CS_H / 2 / CS_D))
CS_LIGHT = np.array([0.0, 0.0, 5.0])
CS_RED, CS_KT = np.array([0.9, 0.3, 0.2]), 0.6
CS_SPHERES = [(np.array([-1.0, 0.0, 2.5]), 0.5, True), (np.array([1.0, 0.0, 2.5]), 0.5, False)]


def color_shadow_scene(tmp_path, name="cs.ray"):
    body = (f"#camera 0 0 {CS_CAM_Z}  0 0 -1  0 1 0  {CS_HALF!r}\n#background 0 0 0\n#ambient 0 0 0\n"
            f"#light_point -r 0 -- 1 1 1  {CS_LIGHT[0]} {CS_LIGHT[1]} {CS_LIGHT[2]}  1 0 0\n"
            + diffuse("floor") + diffuse("red", tuple(CS_RED), CS_KT) + diffuse("opaque", (0.9, 0.3, 0.2))
            + tri("floor", (-20, -20, 0), (20, -20, 0), (20, 20, 0)) + tri("floor", (-20, -20, 0), (20, 20, 0), (-20, 20, 0)))
    for c, r, transparent in CS_SPHERES:
        body += sph("red" if transparent else "opaque", tuple(c), r)
    return write(tmp_path, name, body)


def color_shadow_expect():
    ys, xs = np.mgrid[0:CS_H, 0:CS_W]
    P = np.stack([(xs + 0.5 - CS_W / 2) / CS_D * CS_CAM_Z, (CS_H / 2 - (ys + 0.5)) / CS_D * CS_CAM_Z,
                  np.zeros(xs.shape)], -1)
    d = CS_LIGHT - P
    L = d / np.linalg.norm(d, axis=-1, keepdims=True)
    E0 = L[..., 2]  # diffuse 1, light 1, no attenuation
    dists = []
    for c, r, _ in CS_SPHERES:  # distance of the sphere's centre from the shadow ray's line
        t = np.sum((c - P) * L, -1)
        dists.append(np.linalg.norm(P + t[..., None] * L - c, axis=-1) / r)
    return E0, dists


def test_color_shadows(tmp_path, cl_context, cl_queue):
    """-k: through the transparent sphere the shadow ray crosses two surfaces,
    so E = E0 * (CD * kt)^2 = E0 * (0.2916, 0.0324, 0.0144); behind the opaque
    one E = 0 exactly; unshadowed E = E0 = N.L. Pixels whose shadow ray passes
    within 0.9 r of a centre are in the shadow, beyond 1.1 r out of it;
    relative tolerance 1e-5 (float32 shading)."""
    img = rend(cl_context, cl_queue, color_shadow_scene(tmp_path), "-z", CS_W, CS_H, "-k")
    E0, (dr, do) = color_shadow_expect()
    tint = (CS_RED * CS_KT) ** 2
    in_red, in_opaque, lit = dr < 0.9, do < 0.9, (dr > 1.1) & (do > 1.1)
    assert in_red.sum() > 20 and in_opaque.sum() > 20 and lit.sum() > 100
    assert np.allclose(img[in_red], E0[in_red][:, None] * tint, rtol=1e-5, atol=0)
    assert np.all(img[in_opaque] == 0.0)
    assert np.allclose(img[lit], E0[lit][:, None], rtol=1e-5, atol=0)
    # without -k any surface blocks: the transparent sphere's shadow is black too
    img = rend(cl_context, cl_queue, color_shadow_scene(tmp_path), "-z", CS_W, CS_H)
    assert np.all(img[in_red] == 0.0) and np.all(img[in_opaque] == 0.0)
    assert np.allclose(img[lit], E0[lit][:, None], rtol=1e-5, atol=0)


# ---------------------------------------------------------------------------
# "Model no more than a scene needs": which sampling defines a scene gets.


def test_sampling_defines(tmp_path):
    opaque = write(tmp_path, "opaque.ray", "#camera 0 0 5  0 0 -1  0 1 0  20\n" + diffuse("m")
                   + "#light_point -- 1 1 1  0 0 5  1 0 0\n" + sph("m", (0, 0, 0), 1))
    clear = write(tmp_path, "clear.ray", "#camera 0 0 5  0 0 -1  0 1 0  20\n" + diffuse("m", kt=0.5)
                  + "#light_point -- 1 1 1  0 0 5  1 0 0\n" + sph("m", (0, 0, 0), 1))
    hard = write(tmp_path, "hard.ray", "#camera 0 0 5  0 0 -1  0 1 0  20\n" + diffuse("m")
                 + "#light_point -r 0 -- 1 1 1  0 0 5  1 0 0\n#light_dir -- 1 1 1  0 0 -1\n" + sph("m", (0, 0, 0), 1))
    blur = write(tmp_path, "blur.ray", "#camera 0 0 5  0 0 -1  0 1 0  20\n#focal_blur 5 0.1\n" + diffuse("m")
                 + sph("m", (0, 0, 0), 1))
    nofocus = write(tmp_path, "nofocus.ray", "#camera 0 0 5  0 0 -1  0 1 0  20\n#focal_blur 5 0\n" + diffuse("m")
                    + sph("m", (0, 0, 0), 1))
    feats = {"RT_JITTER", "RT_SOFT_SHADOWS", "RT_DOF", "RT_FISHEYE", "RT_COLOR_SHADOWS"}
    only = lambda *a: feats.intersection(d[2:] for d in defines(*a))  # noqa: E731
    assert only(opaque, "-j", 1, "-h", 1, "-f", 8, "-k") == set()  # -k without a transparent material
    assert only(clear, "-k") == {"RT_COLOR_SHADOWS"}
    assert only(opaque, "-j", 2, "-h", 2) == {"RT_JITTER", "RT_SOFT_SHADOWS"}  # --light-radius 0.1 by default
    assert only(opaque, "-h", 8, "--light-radius", 0) == set()
    assert only(hard, "-h", 8) == set()  # -r 0 and directional lights are hard
    assert only(blur, "-f", 4) == {"RT_DOF"} and only(nofocus, "-f", 4) == set()
    assert only(opaque, "-e", 90) == {"RT_FISHEYE"} and only(opaque, "-e", 0) == set()


# ---------------------------------------------------------------------------
# Determinism: the counter-based random numbers depend on (seed, pixel,
# sample, dimension) only.


def determinism_scene(tmp_path):
    body = ("#camera 0 -6 2.5  0 6 -2.5  0 0 1  25\n#focal_blur 6.5 0.15\n#background 0.1 0.1 0.2\n"
            "#ambient 0.1 0.1 0.1\n#light_point -r 0.6 -- 1 1 1  2 -2 5  1 0 0\n"
            "#light_spot -- 0.6 0.6 0.4  -3 -1 4  0.6 0.2 -1  1 0 0  30 0.2\n"
            + diffuse("floor", (0.8, 0.8, 0.8)) + diffuse("ball", (0.9, 0.4, 0.2))
            + tri("floor", (-10, -10, 0), (10, -10, 0), (10, 10, 0)) + tri("floor", (-10, -10, 0), (10, 10, 0), (-10, 10, 0))
            + sph("ball", (0, 0, 1), 1.0) + sph("ball", (-1.8, 1.5, 0.6), 0.6) + sph("ball", (1.7, -1, 0.4), 0.4))
    return write(tmp_path, "det.ray", body)


DET_OPTS = ("-z", 40, 30, "-j", 4, "-h", 4, "-f", 2)


def test_determinism_tiles_and_local_sizes(tmp_path, cl_context, cl_queue):
    """Same seed: bit-identical images whatever the tile (whole image, 64,
    37, 500 pixels per launch) or the work-group size (the host's, one
    packet of 16 pixels, and 1, 7, 16, 64, 128 work-items: rtcl.renderer
    launches the kernel from pyopencl with that local size, the global size
    rounded up to a multiple of it). A kernel that keyed its random numbers
    on get_local_id fails this test."""
    path = determinism_scene(tmp_path)
    opts = DET_OPTS + ("--seed", 5)
    ref = rend(cl_context, cl_queue, path, *opts)
    assert np.unique(ref.reshape(-1, 3), axis=0).shape[0] > 100
    for tile in (64, 37, 500):
        assert np.array_equal(rend(cl_context, cl_queue, path, *opts, tile=tile), ref), tile
    assert renderer.LOCAL_SIZE == 16  # the binary's (host/api/session.c RT_LOCAL_SIZE)
    for local in (1, 7, 16, 64, 128):
        assert np.array_equal(rend(cl_context, cl_queue, path, *opts, tile=333, local_size=local), ref), local


def test_seed_changes_image_not_mean(tmp_path, cl_context, cl_queue):
    """--seed 5 vs 6: most noisy pixels differ, the image means agree within
    4 standard errors of the mean difference, estimated from the per-pixel
    differences (pixels are independent: their random numbers hash the
    pixel index): |mean(a - b)| <= 4 * std(a - b) / sqrt(npixels)."""
    path = determinism_scene(tmp_path)
    a = rend(cl_context, cl_queue, path, *DET_OPTS, "--seed", 5)
    b = rend(cl_context, cl_queue, path, *DET_OPTS, "--seed", 6)
    diff = (a - b).reshape(-1, 3)
    assert np.mean(np.any(diff != 0, axis=1)) > 0.3
    bound = 4 * diff.std(0) / math.sqrt(diff.shape[0])
    assert np.all(np.abs(diff.mean(0)) <= bound), (diff.mean(0), bound)
