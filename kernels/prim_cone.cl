/* Cone about +z: base disk centre b, base radius r, height h, apex b + (0,0,h)
 * (d[] = b.xyz r h, ray-format.md 6.2). Relative to the base, the surface is
 * h^2 (x^2 + y^2) = r^2 (z - h)^2 for z between 0 and h (a negative h points
 * the apex down; |r| is used). RT_PF_CLOSED adds the base disk; without it
 * the surface is open and visible from inside (outward normal returned).
 *
 * Intersection: the quadratic in the form multiplied through by h^2 (no r/h,
 * so a flat cone cannot overflow): with e = p - apex,
 *   F(e) = h^2 (ex^2 + ey^2) - r^2 ez^2,  F(e0 + u d) = A u^2 + 2 B u + C.
 * Float accuracy: the origin is first moved along the ray to the point nearest
 * the middle of the axis (t = ts + u), so |e0| is about the cone's size and C
 * does not lose the hit to cancellation of squares of a far-away origin; the
 * discriminant B^2 - A C is formed from the cross product e0 x d (below), and
 * the roots are q/A and C/q with q = -(B + sign(B) sqrt(B^2 - A C)) (no
 * subtraction of near-equal numbers); A = 0 (ray parallel to a generator)
 * leaves the one root -C/2B. Only the nappe with z in [0, h] counts.
 * Outward normal: grad F = (h^2 x, h^2 y, -r^2 ez), which points away from
 * the axis and toward the apex side; at the apex itself (grad 0) +-z. */

#ifdef RT_DOUBLE
#define CONE_SLACK (R(8) * DBL_EPSILON)
#else
#define CONE_SLACK (R(8) * FLT_EPSILON)
#endif

static RT_INLINE RT_RARE bool cone_hit(const __global float *g, int flags, real3 o, real3 d, real tmin, real tmax,
                                       real *t, real3 *n)
{
    real r = fabs((real)g[3]), h = (real)g[4];
    real dd = dot(d, d);
    if (!(dd > R(0))) return false;
    real zlo = fmin(R(0), h), zhi = fmax(R(0), h);
    real zs = CONE_SLACK * (zhi - zlo);
    real r2 = r * r, h2 = h * h;
    /* shift the origin: f = o + ts d - b, ts putting f nearest (0,0,h/2) */
    real3 fo = o - ld3(g);
    real ts = -dot(fo - (real3)(R(0), R(0), R(0.5) * h), d) / dd;
    real3 f = fma((real3)(ts), d, fo);
    real best = tmax;
    int which = -1; /* 0 side, 1 base cap */

    if (h != R(0)) {
        real ez = f.z - h;
        real A = h2 * (d.x * d.x + d.y * d.y) - r2 * d.z * d.z;
        real B = h2 * (f.x * d.x + f.y * d.y) - r2 * ez * d.z;
        real C = h2 * (f.x * f.x + f.y * f.y) - r2 * ez * ez;
        real us[2];
        int nu = 0;
        if (A != R(0)) {
            /* B^2 - A C without the cancellation of its two large terms: for
             * F = e.M e with M = diag(m), B^2 - A C = -sum_{i<j} m_i m_j (e x d)_k^2,
             * i.e. h^2 (r^2 (cx^2 + cy^2) - h^2 cz^2), c = e x d */
            real3 cr = cross((real3)(f.x, f.y, ez), d);
            real disc = h2 * (r2 * (cr.x * cr.x + cr.y * cr.y) - h2 * cr.z * cr.z);
            if (disc >= R(0)) {
                real q = -(B + copysign(sqrt(disc), B));
                if (q != R(0)) {
                    us[0] = q / A;
                    us[1] = C / q;
                } else {
                    us[0] = us[1] = R(0); /* B = 0 and A C = 0, so C = 0 */
                }
                nu = 2;
            }
        } else if (B != R(0)) {
            us[0] = -C / (R(2) * B);
            nu = 1;
        }
        for (int i = 0; i < nu; i++) {
            real tt = ts + us[i];
            if (tt > tmin && tt < best) {
                real z = fma(us[i], d.z, f.z);
                if (z >= zlo - zs && z <= zhi + zs) best = tt, which = 0;
            }
        }
    }
    if ((flags & RT_PF_CLOSED) && d.z != R(0)) {
        real uc = -f.z / d.z;
        real tt = ts + uc;
        if (tt > tmin && tt < best) {
            real2 xy = fma((real2)(uc), d.xy, f.xy);
            if (dot(xy, xy) <= r2 * (R(1) + CONE_SLACK)) best = tt, which = 1;
        }
    }
    if (which < 0) return false;
    *t = best;
    real sh = h >= R(0) ? R(1) : R(-1);
    if (which == 0) {
        real3 p = fma((real3)(best - ts), d, f);
        real3 gn = (real3)(h2 * p.x, h2 * p.y, -r2 * (p.z - h));
        *n = (gn.x != R(0) || gn.y != R(0) || gn.z != R(0)) ? gn : (real3)(R(0), R(0), sh);
    } else {
        *n = (real3)(R(0), R(0), -sh);
    }
    return true;
}

/* As a closed solid, open or not (extensions.md 5). */
static RT_INLINE bool cone_inside(const __global float *g, int flags, real3 p)
{
    real3 f = p - ld3(g);
    real r = (real)g[3], h = (real)g[4];
    real ez = f.z - h;
    return f.z > fmin(R(0), h) && f.z < fmax(R(0), h) && h * h * (f.x * f.x + f.y * f.y) < r * r * ez * ez;
}

/* extensions.md 8.5. Side: u = (atan2(y, x) - pi/2) / 2pi wrapped to [0,1),
 * v = 1 - z/h (0 at the apex). Base cap: u = 0.5 + x/2r, v = 0.5 - y/2r.
 * A point of a closed cone is on the cap when it is nearer to the base plane
 * than to the side: distance to the side = |rho - r (1 - z/h)| |h| / sqrt(h^2 + r^2). */
static RT_INLINE real2 cone_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 f = p - ld3(g);
    real r = fabs((real)g[3]), h = (real)g[4];
    real rho = sqrt(f.x * f.x + f.y * f.y);
    if ((flags & RT_PF_CLOSED) && r > R(0)) {
        real dside = h != R(0) ? fabs(rho - r * (R(1) - f.z / h)) * fabs(h) / sqrt(h * h + r * r) : RT_INF;
        if (fabs(f.z) < dside) return (real2)(R(0.5) + f.x / (R(2) * r), R(0.5) - f.y / (R(2) * r));
    }
    real u = atan2(f.y, f.x) / (R(2) * RT_PI) - R(0.25);
    if (u < R(0)) u += R(1);
    if (u >= R(1)) u -= R(1);
    real v = h != R(0) ? R(1) - f.z / h : R(0);
    return (real2)(u, v);
}
