/* Axis-aligned box lo..hi (d[] = lo.xyz hi.xyz; the host turns the centre and
 * full sizes of ray-format.md 6.2 into corners; min/max guard against a
 * negative size).
 *
 * Intersection: slabs. For each axis the ray is inside lo_k < o_k + t d_k < hi_k
 * for t between (lo_k - o_k)/d_k and (hi_k - o_k)/d_k; the box is the
 * intersection [tn, tf] of the three intervals. A zero d_k is tested
 * directly (no 0 * inf = NaN). The entry tn is the hit, or the exit tf when
 * tn <= tmin (origin inside). Outward normal: -sign(d_k) e_k on the entry
 * face, +sign(d_k) e_k on the exit face. */

static RT_HOT bool box_hit(const __global float *g, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n)
{
    real lo[3], hi[3];
    real oo[3] = {o.x, o.y, o.z}, dd[3] = {d.x, d.y, d.z};
    for (int k = 0; k < 3; k++) {
        real a = (real)g[k], b = (real)g[3 + k];
        lo[k] = fmin(a, b);
        hi[k] = fmax(a, b);
    }
    real tn = -RT_INF, tf = RT_INF;
    int an = -1, af = -1;
    for (int k = 0; k < 3; k++) {
        if (dd[k] == R(0)) {
            if (oo[k] < lo[k] || oo[k] > hi[k]) return false;
            continue;
        }
        real t1 = (lo[k] - oo[k]) / dd[k], t2 = (hi[k] - oo[k]) / dd[k];
        if (t1 > t2) {
            real s = t1;
            t1 = t2;
            t2 = s;
        }
        if (t1 > tn) tn = t1, an = k;
        if (t2 < tf) tf = t2, af = k;
    }
    if (!(tn <= tf)) return false;
    real th;
    int axis;
    real sgn;
    if (an >= 0 && tn > tmin && tn < tmax) {
        th = tn, axis = an, sgn = dd[an] > R(0) ? R(-1) : R(1);
    } else if (af >= 0 && tf > tmin && tf < tmax) {
        th = tf, axis = af, sgn = dd[af] > R(0) ? R(1) : R(-1);
    } else {
        return false;
    }
    *t = th;
    *n = (real3)(axis == 0 ? sgn : R(0), axis == 1 ? sgn : R(0), axis == 2 ? sgn : R(0));
    return true;
}

static RT_INLINE bool box_inside(const __global float *g, int flags, real3 p)
{
    real pp[3] = {p.x, p.y, p.z};
    for (int k = 0; k < 3; k++) {
        real a = (real)g[k], b = (real)g[3 + k];
        if (!(pp[k] > fmin(a, b) && pp[k] < fmax(a, b))) return false;
    }
    return true;
}

/* (x - a) / (b - a): 0 at a, 1 at b; 0 for an empty extent */
static RT_INLINE real box_frac(real x, real a, real b)
{
    return b != a ? (x - a) / (b - a) : R(0);
}

/* extensions.md 8.5: each face as seen from outside, +z up on the four side
 * faces and +y up on the two z faces, u left to right, v top to bottom:
 *   +x: u = (y - lo.y)/ey  v = (hi.z - z)/ez     -x: u = (hi.y - y)/ey  v as +x
 *   +y: u = (hi.x - x)/ex  v = (hi.z - z)/ez     -y: u = (x - lo.x)/ex  v as +y
 *   +z: u = (x - lo.x)/ex  v = (hi.y - y)/ey     -z: u = (hi.x - x)/ex  v as +z
 * (right = view direction x up, the view direction being -outward normal).
 * The face: the axis is the largest |n| component (immune to the caller
 * flipping n toward the ray), the side the nearer of the two planes to p. */
static RT_INLINE real2 box_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 lo = fmin(ld3(g), ld3(g + 3)), hi = fmax(ld3(g), ld3(g + 3));
    real3 an = fabs(n);
    int axis = (an.x >= an.y && an.x >= an.z) ? 0 : (an.y >= an.z ? 1 : 2);
    real u, v;
    if (axis == 0) {
        bool pos = fabs(p.x - hi.x) <= fabs(p.x - lo.x);
        u = pos ? box_frac(p.y, lo.y, hi.y) : box_frac(p.y, hi.y, lo.y);
        v = box_frac(p.z, hi.z, lo.z);
    } else if (axis == 1) {
        bool pos = fabs(p.y - hi.y) <= fabs(p.y - lo.y);
        u = pos ? box_frac(p.x, hi.x, lo.x) : box_frac(p.x, lo.x, hi.x);
        v = box_frac(p.z, hi.z, lo.z);
    } else {
        bool pos = fabs(p.z - hi.z) <= fabs(p.z - lo.z);
        u = pos ? box_frac(p.x, lo.x, hi.x) : box_frac(p.x, hi.x, lo.x);
        v = box_frac(p.y, hi.y, lo.y);
    }
    return (real2)(u, v);
}
