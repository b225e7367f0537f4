/* Torus about +z: centre c, major radius R, minor radius r (d[] = c.xyz R r),
 * the circle of radius R in the plane z = cz swept by a disk of radius r
 * (ray-format.md 6.2). The solid is {p : dist(p, circle) < r}; its surface
 *   h(p) = (rho - R)^2 + z^2 - r^2 = 0,   rho = sqrt(x^2 + y^2)   (p - c)
 * is the factor of the quartic (|p|^2 + R^2 - r^2)^2 - 4 R^2 rho^2 =
 * h(p) ((rho + R)^2 + z^2 - r^2) that matters: the other factor is positive
 * for a ring torus (r < R), and for a spindle torus (r >= R) its zero set is
 * the inner "lemon" sheet, which lies inside the solid and is not part of
 * its boundary, so it is left out (consistent with torus_inside and CSG).
 *
 * Robust root finding, without the quartic's coefficients (whose float32
 * evaluation loses about eps/r of t for a thin tube and is hopeless for a
 * far-away origin):
 * 1. Reduce: the origin moves along the ray to the point p0 nearest c (error
 *    free: o - c by TwoSum, then one fma), the direction is normalised (t
 *    rescaled at the end) and lengths are divided by R + r, so the local
 *    problem has |p0| < 1 and no cancellation from a far origin (1e4 R in the
 *    tests is as accurate as 1 R). The search interval is the chord of the
 *    bounding sphere |p| <= 1 cut by the slab |z| <= r and by (tmin, tmax).
 * 2. Isolate: along the ray u, h(u) = |p|^2 - 2 R rho(u) + R^2 - r^2 with
 *    h'' = 2 - 2 R k / rho^3, k = (p x dn).z^2 constant, and rho(u) is
 *    smallest at u* (closest approach to the axis). So h is convex except on
 *    the interval around u* where rho^3 < R k (|u - u*| < s with
 *    rho(u* +- s) = cbrt(R k)), where it is concave, and it has a concave kink
 *    at u* when the ray crosses the axis. Cutting at u* - s, u*, u* + s gives
 *    at most 4 pieces of known curvature; a piece has at most two roots, with
 *    the extremum (the root of h', monotone on the piece) between them.
 *    Tangent lines at the piece ends reject most pieces without a search.
 * 3. Solve: each bracket with a sign change is solved by Newton's method
 *    safeguarded by bisection (at most TORUS_MAXIT steps), on h evaluated
 *    directly from p: (rho - R)^2 is exact to an ulp of (rho - R) r, so the
 *    root is accurate to a few ulps of R + r along the ray, for any R/r.
 * The nearest root with tmin < t < tmax is returned. No quartic, so no
 * loss near the axis (rho = 0 is handled: the kink is a piece boundary) or
 * for spindle tori; a ray grazing the tube decides hit or miss by the sign of
 * h at its extremum. Measured (tests/test_prims.py; float32 kernel against
 * float64 np.roots of the quartic, r/R from 1e-4 to 1e3, origins 3 (R + r)
 * and 1e4 (R + r) away, 1500 rays each): max relative error of t 6.4e-7
 * (5 ulps; 3e-7 for R + r ~ 1), the hit point within 1.1 ulps of the length
 * scale times the condition 1/cos(incidence). So double precision is not
 * needed; RT_TORUS_DOUBLE still makes this one solve double in a float
 * build (needs cl_khr_fp64). */

#if defined(RT_TORUS_DOUBLE) && !defined(RT_DOUBLE)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define TORUS_WIDE 1
#endif

#if defined(RT_DOUBLE) || defined(TORUS_WIDE)
typedef double torus_real;
typedef double3 torus_real3;
#define TORUS_EPS DBL_EPSILON
#define TORUS_MAXIT 64
#else
typedef float torus_real;
typedef float3 torus_real3;
#define TORUS_EPS FLT_EPSILON
#define TORUS_MAXIT 40
#endif
#define TORUS_K(x) ((torus_real)(x))

/* h (which = 0) or h' (which = 1) at u, and its derivative. On the axis rho'
 * jumps from -|dn_xy| to +|dn_xy| (the kink): side -1 / +1 picks the limit from
 * below / above u. */
static RT_INLINE void torus_eval(torus_real3 p0, torus_real3 dn, torus_real Rm, torus_real r2, torus_real kap,
                                 torus_real u, int which, int side, torus_real *f, torus_real *df)
{
    torus_real3 p = fma((torus_real3)(u), dn, p0);
    torus_real rho2 = p.x * p.x + p.y * p.y;
    torus_real rho = sqrt(rho2);
    /* h' = 2 (p.dn - R rho'), rho' = (p.dn)_xy / rho */
    torus_real drho =
        rho > TORUS_K(0) ? (p.x * dn.x + p.y * dn.y) / rho : (torus_real)side * sqrt(dn.x * dn.x + dn.y * dn.y);
    torus_real g1 = TORUS_K(2) * (dot(p, dn) - Rm * drho);
    if (which == 0) {
        torus_real e = rho - Rm;
        *f = e * e + p.z * p.z - r2;
        *df = g1;
    } else {
        *f = g1;
        *df = TORUS_K(2) * (dot(dn, dn) - (rho > TORUS_K(0) ? Rm * kap / (rho2 * rho) : TORUS_K(0)));
    }
}

/* The root in [lo, hi] of h or h' (monotone there), given its values flo, fhi
 * of opposite signs at the ends: Newton from the regula falsi point, any step
 * leaving the bracket replaced by bisection. */
static RT_INLINE torus_real torus_root(torus_real3 p0, torus_real3 dn, torus_real Rm, torus_real r2, torus_real kap,
                                       int which, torus_real lo, torus_real hi, torus_real flo, torus_real fhi)
{
    bool neg_lo = flo < TORUS_K(0);
    torus_real x = lo + (hi - lo) * (flo / (flo - fhi));
    if (!(x > lo && x < hi)) x = TORUS_K(0.5) * (lo + hi);
    for (int it = 0; it < TORUS_MAXIT; it++) {
        torus_real f, df;
        torus_eval(p0, dn, Rm, r2, kap, x, which, 0, &f, &df);
        if (f == TORUS_K(0)) return x;
        if ((f < TORUS_K(0)) == neg_lo)
            lo = x;
        else
            hi = x;
        torus_real tol = TORUS_EPS * (TORUS_K(1) + fabs(x));
        if (hi - lo <= tol) return TORUS_K(0.5) * (lo + hi);
        torus_real xn = x - f / df;
        if (!(xn > lo && xn < hi)) xn = TORUS_K(0.5) * (lo + hi);
        if (fabs(xn - x) <= tol) return xn;
        x = xn;
    }
    return x;
}

static RT_INLINE RT_RARE bool torus_hit(const __global float *g, real3 o, real3 d, real tmin, real tmax, real *t,
                                        real3 *n)
{
    torus_real Rr = fabs(TORUS_K(g[3])), rr = fabs(TORUS_K(g[4]));
    if (!(rr > TORUS_K(0))) return false;
    torus_real3 O = (torus_real3)(o.x, o.y, o.z), D = (torus_real3)(d.x, d.y, d.z);
    torus_real3 c = (torus_real3)(g[0], g[1], g[2]);
    torus_real dd = dot(D, D);
    if (!(dd > TORUS_K(0))) return false;

    /* 1. f = O - c exactly as fh + fl (TwoSum); p0 = f + tc D nearest c */
    torus_real3 fh = O - c;
    torus_real3 bv = fh - O;
    torus_real3 fl = (O - (fh - bv)) + (-c - bv);
    torus_real tc = -dot(fh, D) / dd;
    torus_real L = Rr + rr;
    torus_real inv = TORUS_K(1) / L;
    torus_real s = sqrt(dd);
    torus_real3 dn = D / s;
    torus_real3 p0 = (fma((torus_real3)(tc), D, fh) + fl) * inv;
    torus_real Rm = Rr * inv, rm = rr * inv, r2 = rm * rm;
    /* bounding sphere (radius 1, padded), slab |z| <= r (padded), (tmin, tmax).
     * p0 is nearest c only up to the rounding of tc (an ulp of tc along the
     * ray), so the chord is centred on um = -p0.dn, not on u = 0. */
    const torus_real pad = TORUS_K(1.001);
    torus_real um = -dot(p0, dn);
    torus_real3 pp = fma((torus_real3)(um), dn, p0);
    torus_real q2 = dot(pp, pp);
    if (!(q2 < pad * pad)) return false;
    torus_real hw = sqrt(pad * pad - q2);
    torus_real ua = um - hw, ub = um + hw;
    torus_real zr = rm * pad;
    if (dn.z != TORUS_K(0)) {
        torus_real z1 = (-zr - p0.z) / dn.z, z2 = (zr - p0.z) / dn.z;
        ua = fmax(ua, fmin(z1, z2));
        ub = fmin(ub, fmax(z1, z2));
    } else if (fabs(p0.z) > zr) {
        return false;
    }
    torus_real sc_u = s * inv; /* u = (t - tc) s / L */
    ua = fmax(ua, (TORUS_K(tmin) - tc) * sc_u);
    ub = fmin(ub, (TORUS_K(tmax) - tc) * sc_u);
    if (!(ua < ub)) return false;

    /* 2. pieces of known curvature: cut at u* - s, u*, u* + s */
    torus_real axy = dn.x * dn.x + dn.y * dn.y;
    torus_real cr = p0.x * dn.y - p0.y * dn.x;
    torus_real kap = cr * cr;
    torus_real xs[5];
    xs[0] = ua;
    xs[1] = xs[2] = xs[3] = ub;
    xs[4] = ub;
    if (axy > TORUS_K(0)) {
        torus_real us = -(p0.x * dn.x + p0.y * dn.y) / axy;
        torus_real rmin2 = kap / axy;
        torus_real rc = cbrt(Rm * kap);
        torus_real sw = TORUS_K(0);
        if (rc * rc > rmin2) sw = sqrt((rc * rc - rmin2) / axy);
        if (us == us && sw == sw) { /* not NaN */
            xs[1] = clamp(us - sw, ua, ub);
            xs[2] = clamp(us, ua, ub);
            xs[3] = clamp(us + sw, ua, ub);
        }
    }

    for (int k = 0; k < 4; k++) {
        torus_real l = xs[k], hgh = xs[k + 1];
        if (!(hgh > l)) continue;
        bool convex = (k == 0 || k == 3);
        /* h and the one-sided h' inside the piece at both ends */
        torus_real fa, ga, fb, gb;
        torus_eval(p0, dn, Rm, r2, kap, l, 0, 1, &fa, &ga);
        torus_eval(p0, dn, Rm, r2, kap, hgh, 0, -1, &fb, &gb);
        /* up to two brackets [b0, b1], [b1, b2] with a sign change */
        torus_real br[3];
        int nb = 0;
        if ((fa < TORUS_K(0)) != (fb < TORUS_K(0))) {
            br[0] = l, br[1] = hgh, nb = 1; /* opposite signs: exactly one root */
        } else if (convex ? (fa > TORUS_K(0) && ga < TORUS_K(0) && gb > TORUS_K(0))
                          : (fa < TORUS_K(0) && ga > TORUS_K(0) && gb < TORUS_K(0))) {
            /* same sign on the side where the extremum may cross zero; the
             * tangents at both ends bound h: skip when the bound keeps the sign */
            torus_real xi = (fb - fa + ga * l - gb * hgh) / (ga - gb);
            torus_real bound = fa + ga * (xi - l);
            if (!(convex ? bound > TORUS_K(0) : bound < TORUS_K(0))) {
                torus_real m = torus_root(p0, dn, Rm, r2, kap, 1, l, hgh, ga, gb);
                torus_real fm, gm;
                torus_eval(p0, dn, Rm, r2, kap, m, 0, 0, &fm, &gm);
                if ((fm < TORUS_K(0)) != (fa < TORUS_K(0)) || fm == TORUS_K(0))
                    br[0] = l, br[1] = m, br[2] = hgh, nb = 2;
            }
        }
        for (int j = 0; j < nb; j++) {
            torus_real x0 = br[j], x1 = br[j + 1];
            torus_real f0, f1, gg;
            if (j == 0) {
                f0 = fa;
            } else {
                torus_eval(p0, dn, Rm, r2, kap, x0, 0, 0, &f0, &gg);
            }
            if (nb == 1 || j == 1) {
                f1 = fb;
            } else {
                torus_eval(p0, dn, Rm, r2, kap, x1, 0, 0, &f1, &gg);
            }
            torus_real u;
            if (f0 == TORUS_K(0))
                u = x0;
            else if (f1 == TORUS_K(0))
                u = x1;
            else
                u = torus_root(p0, dn, Rm, r2, kap, 0, x0, x1, f0, f1);
            real th = (real)(tc + u / sc_u);
            if (!(th > tmin && th < tmax)) continue;
            /* 3. outward normal: from the tube's centre circle to p */
            torus_real3 p = fma((torus_real3)(u), dn, p0);
            torus_real rho = sqrt(p.x * p.x + p.y * p.y);
            torus_real3 nn;
            if (rho > TORUS_K(0)) {
                torus_real e = (rho - Rm) / rho;
                nn = (torus_real3)(p.x * e, p.y * e, p.z);
            } else {
                nn = (torus_real3)(TORUS_K(0), TORUS_K(0),
                                   p.z >= TORUS_K(0) ? TORUS_K(1) : TORUS_K(-1)); /* a spindle's point on the axis */
            }
            if (!(nn.x != TORUS_K(0) || nn.y != TORUS_K(0) || nn.z != TORUS_K(0)))
                nn = (torus_real3)(TORUS_K(0), TORUS_K(0), TORUS_K(1));
            *t = th;
            *n = (real3)((real)nn.x, (real)nn.y, (real)nn.z);
            return true;
        }
    }
    return false;
}

/* dist(p, circle) < r */
static RT_INLINE bool torus_inside(const __global float *g, int flags, real3 p)
{
    real3 f = p - ld3(g);
    real Rr = fabs((real)g[3]), rr = (real)g[4];
    real e = sqrt(f.x * f.x + f.y * f.y) - Rr;
    return e * e + f.z * f.z < rr * rr;
}

/* extensions.md 8.5: u = (atan2(y, x) - pi/2) / 2pi wrapped to [0,1);
 * v = atan2(z, rho - R) / 2pi wrapped (0 on the outer equator). */
static RT_INLINE real2 torus_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 f = p - ld3(g);
    real Rr = fabs((real)g[3]);
    real u = atan2(f.y, f.x) / (R(2) * RT_PI) - R(0.25);
    if (u < R(0)) u += R(1);
    if (u >= R(1)) u -= R(1);
    real v = atan2(f.z, sqrt(f.x * f.x + f.y * f.y) - Rr) / (R(2) * RT_PI);
    if (v < R(0)) v += R(1);
    if (v >= R(1)) v -= R(1);
    return (real2)(u, v);
}
