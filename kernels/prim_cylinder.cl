/* Cylinder about +z: base centre b, radius r, length len (d[] = b.xyz r len):
 * x^2 + y^2 = r^2 (relative to b) for z in [0, len] (ray-format.md 6.2; a
 * negative len runs downward, a negative r is taken as |r|). RT_PF_CLOSED adds
 * the disks z = 0 and z = len; without it the tube is open and visible from
 * inside too (the normal returned is the outward one all the same).
 *
 * Side: the 2-D circle problem in x y, solved like the sphere (prim_sphere.cl):
 * a t^2 - 2 b t + c0 = 0 with a = dx^2 + dy^2, b = -f.d (xy), c0 = |f|^2 - r^2
 * (xy), f = o - base; discriminant a (r^2 - |l|^2) with l the 2-D perpendicular
 * from the axis (one fma), roots q/a and c0/q, q = b + sign(b) sqrt(disc).
 * Caps: t = (z_cap - f.z) / d.z, inside if x^2 + y^2 <= r^2.
 * The side's z range and the caps' radius are widened by a few ulps so that a
 * ray grazing the rim cannot slip between the side and a cap by rounding. */

#ifdef RT_DOUBLE
#define CYLINDER_SLACK (R(8) * DBL_EPSILON)
#else
#define CYLINDER_SLACK (R(8) * FLT_EPSILON)
#endif

static RT_INLINE RT_RARE bool cylinder_hit(const __global float *g, int flags, real3 o, real3 d, real tmin, real tmax,
                                           real *t, real3 *n)
{
    real r = fabs((real)g[3]), len = (real)g[4];
    real z0 = fmin(R(0), len), z1 = fmax(R(0), len);
    real zs = CYLINDER_SLACK * (z1 - z0);
    real r2 = r * r;
    real3 f = o - ld3(g);
    real best = tmax;
    int which = -1; /* 0 side, 1 cap z0, 2 cap z1 */

    real a = d.x * d.x + d.y * d.y;
    if (a > R(0)) {
        real b = -(f.x * d.x + f.y * d.y);
        real2 l = fma((real2)(b / a), d.xy, f.xy);
        real disc = a * (r2 - dot(l, l));
        if (disc >= R(0)) {
            real q = b + copysign(sqrt(disc), b);
            real ts[2];
            if (q != R(0)) {
                ts[0] = (dot(f.xy, f.xy) - r2) / q;
                ts[1] = q / a;
            } else {
                ts[0] = ts[1] = R(0);
            }
            for (int i = 0; i < 2; i++) {
                if (ts[i] > tmin && ts[i] < best) {
                    real z = fma(ts[i], d.z, f.z);
                    if (z >= z0 - zs && z <= z1 + zs) best = ts[i], which = 0;
                }
            }
        }
    }
    if ((flags & RT_PF_CLOSED) && d.z != R(0)) {
        real zc[2] = {z0, z1};
        for (int i = 0; i < 2; i++) {
            real tc = (zc[i] - f.z) / d.z;
            if (tc > tmin && tc < best) {
                real2 xy = fma((real2)(tc), d.xy, f.xy);
                if (dot(xy, xy) <= r2 * (R(1) + CYLINDER_SLACK)) best = tc, which = 1 + i;
            }
        }
    }
    if (which < 0) return false;
    *t = best;
    if (which == 0) {
        real2 xy = fma((real2)(best), d.xy, f.xy);
        *n = (real3)(xy.x, xy.y, R(0));
    } else {
        *n = (real3)(R(0), R(0), which == 1 ? R(-1) : R(1));
    }
    return true;
}

/* As a closed solid, open or not (extensions.md 5). */
static RT_INLINE bool cylinder_inside(const __global float *g, int flags, real3 p)
{
    real3 f = p - ld3(g);
    real r = (real)g[3], len = (real)g[4];
    return f.x * f.x + f.y * f.y < r * r && f.z > fmin(R(0), len) && f.z < fmax(R(0), len);
}

/* extensions.md 8.5. Side: u = (atan2(y, x) - pi/2) / 2pi wrapped to [0,1),
 * v = 1 - z/len (0 at the top rim). Caps: u = 0.5 + x/2r, v = 0.5 - y/2r.
 * A point of a closed cylinder is on a cap when it is nearer to a cap plane
 * than to the tube (decided from p, so a normal the caller turned is fine). */
static RT_INLINE real2 cylinder_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 f = p - ld3(g);
    real r = fabs((real)g[3]), len = (real)g[4];
    real rho = sqrt(f.x * f.x + f.y * f.y);
    if (flags & RT_PF_CLOSED) {
        real dcap = fmin(fabs(f.z), fabs(f.z - len));
        if (dcap < fabs(rho - r) && r > R(0)) return (real2)(R(0.5) + f.x / (R(2) * r), R(0.5) - f.y / (R(2) * r));
    }
    real u = atan2(f.y, f.x) / (R(2) * RT_PI) - R(0.25);
    if (u < R(0)) u += R(1);
    if (u >= R(1)) u -= R(1);
    real v = len != R(0) ? R(1) - f.z / len : R(0);
    return (real2)(u, v);
}
