/* Sphere |p - c| = r (d[] = c.xyz r; the radius is not validated, so |r| is
 * used).
 *
 * Intersection: |f + t d|^2 = r^2 with f = o - c, i.e. a t^2 - 2 b t + c0 = 0,
 * a = d.d, b = -f.d, c0 = f.f - r^2. Two rewrites keep float32 accurate:
 *  - the discriminant b^2 - a c0 equals a (r^2 - |l|^2), l = f + (b/a) d the
 *    perpendicular from the centre to the ray line (no cancellation of two
 *    large squares for a far origin; l is formed with one fma so its error
 *    is an ulp of |l|, not of |f|);
 *  - the roots are q/a and c0/q with q = b + sign(b) sqrt(disc), so neither
 *    root is a difference of nearly equal numbers. */

/* The normal p - c at a hit th of the ray, outward (unnormalised). */
static RT_HOT real3 sphere_normal(const __global float *g, real3 o, real3 d, real th)
{
    return fma((real3)(th), d, o - ld3(g));
}

static RT_HOT bool sphere_hit(const __global float *g, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n)
{
    /* the arithmetic is spelled out, not fused by the compiler, so that
     * packet.cl's sphere_lanes, the same operations on lanes, gives the same bits */
#pragma OPENCL FP_CONTRACT OFF
    real r = fabs((real)g[3]);
    real a = d.x * d.x + d.y * d.y + d.z * d.z;
    if (!(a > R(0))) return false;
    real fx = o.x - (real)g[0], fy = o.y - (real)g[1], fz = o.z - (real)g[2];
    real b = -(fx * d.x + fy * d.y + fz * d.z);
    real ba = b / a;
    real lx = fma(ba, d.x, fx), ly = fma(ba, d.y, fy), lz = fma(ba, d.z, fz);
    real disc = a * (r * r - (lx * lx + ly * ly + lz * lz));
    if (disc < R(0)) return false;
    real q = b + copysign(sqrt(disc), b);
    real t0, t1;
    if (q != R(0)) {
        t0 = ((fx * fx + fy * fy + fz * fz) - r * r) / q;
        t1 = q / a;
        if (t0 > t1) {
            real s = t0;
            t0 = t1;
            t1 = s;
        }
    } else {
        t0 = t1 = R(0); /* b = 0 and disc = 0: the origin touches the sphere tangentially */
    }
    real th;
    if (t0 > tmin && t0 < tmax)
        th = t0;
    else if (t1 > tmin && t1 < tmax)
        th = t1; /* origin inside: the exit */
    else
        return false;
    *t = th;
    *n = sphere_normal(g, o, d, th);
    return true;
}

static RT_INLINE bool sphere_inside(const __global float *g, int flags, real3 p)
{
    real3 f = p - ld3(g);
    real r = (real)g[3];
    return dot(f, f) < r * r;
}

/* ray-format.md 6.2 / extensions.md 8.5: from the unit outward normal m,
 * u = (atan2(m.y, m.x) - pi/2) / 2pi wrapped to [0,1), v = 0.5 - asin(m.z)/pi.
 * m is taken as (p - c)/|p - c| (the outward normal, whichever way the
 * caller turned n); n only when p is the centre. */
static RT_INLINE real2 sphere_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 m = p - ld3(g);
    if (!(dot(m, m) > R(0))) m = n;
    real len = length(m);
    if (!(len > R(0))) return (real2)(R(0), R(0));
    m /= len;
    real u = atan2(m.y, m.x) / (R(2) * RT_PI) - R(0.25);
    if (u < R(0)) u += R(1);
    if (u >= R(1)) u -= R(1);
    real v = R(0.5) - asin(clamp(m.z, R(-1), R(1))) / RT_PI;
    return (real2)(u, v);
}
