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
 * h at its extremum. Measured (tests/test_prims.py, float32 against float64
 * roots of the quartic): the relative error of t stays within a small
 * multiple of FLT_EPSILON times the condition (see the test), so double
 * precision is not needed; RT_TORUS_DOUBLE still makes this one solve double
 * in a float build (needs cl_khr_fp64). */

#if defined(RT_TORUS_DOUBLE) && !defined(RT_DOUBLE)
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#define TORUS_WIDE 1
#endif

#if defined(RT_DOUBLE) || defined(TORUS_WIDE)
typedef double treal;
typedef double3 treal3;
#define TORUS_EPS DBL_EPSILON
#define TORUS_MAXIT 64
#else
typedef float treal;
typedef float3 treal3;
#define TORUS_EPS FLT_EPSILON
#define TORUS_MAXIT 40
#endif
#define TR(x) ((treal)(x))

/* h (which = 0) or h' (which = 1) at u, and its derivative. On the axis rho'
 * jumps from -|dn_xy| to +|dn_xy| (the kink): side -1 / +1 picks the limit from
 * below / above u. */
static RT_INLINE void torus_eval(treal3 p0, treal3 dn, treal Rm, treal r2, treal kap, treal u, int which, int side,
                                 treal *f, treal *df)
{
    treal3 p = fma((treal3)(u), dn, p0);
    treal rho2 = p.x * p.x + p.y * p.y;
    treal rho = sqrt(rho2);
    /* h' = 2 (p.dn - R rho'), rho' = (p.dn)_xy / rho */
    treal drho = rho > TR(0) ? (p.x * dn.x + p.y * dn.y) / rho : (treal)side * sqrt(dn.x * dn.x + dn.y * dn.y);
    treal g1 = TR(2) * (dot(p, dn) - Rm * drho);
    if (which == 0) {
        treal e = rho - Rm;
        *f = e * e + p.z * p.z - r2;
        *df = g1;
    } else {
        *f = g1;
        *df = TR(2) * (dot(dn, dn) - (rho > TR(0) ? Rm * kap / (rho2 * rho) : TR(0)));
    }
}

/* The root in [lo, hi] of h or h' (monotone there), given its values flo, fhi
 * of opposite signs at the ends: Newton from the regula falsi point, any step
 * leaving the bracket replaced by bisection. */
static RT_INLINE treal torus_root(treal3 p0, treal3 dn, treal Rm, treal r2, treal kap, int which, treal lo, treal hi,
                                  treal flo, treal fhi)
{
    bool neg_lo = flo < TR(0);
    treal x = lo + (hi - lo) * (flo / (flo - fhi));
    if (!(x > lo && x < hi)) x = TR(0.5) * (lo + hi);
    for (int it = 0; it < TORUS_MAXIT; it++) {
        treal f, df;
        torus_eval(p0, dn, Rm, r2, kap, x, which, 0, &f, &df);
        if (f == TR(0)) return x;
        if ((f < TR(0)) == neg_lo)
            lo = x;
        else
            hi = x;
        treal tol = TORUS_EPS * (TR(1) + fabs(x));
        if (hi - lo <= tol) return TR(0.5) * (lo + hi);
        treal xn = x - f / df;
        if (!(xn > lo && xn < hi)) xn = TR(0.5) * (lo + hi);
        if (fabs(xn - x) <= tol) return xn;
        x = xn;
    }
    return x;
}

static RT_INLINE bool torus_hit(const __global float *g, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n)
{
    treal Rr = fabs(TR(g[3])), rr = fabs(TR(g[4]));
    if (!(rr > TR(0))) return false;
    treal3 O = (treal3)(o.x, o.y, o.z), D = (treal3)(d.x, d.y, d.z);
    treal3 c = (treal3)(g[0], g[1], g[2]);
    treal dd = dot(D, D);
    if (!(dd > TR(0))) return false;

    /* 1. f = O - c exactly as fh + fl (TwoSum); p0 = f + tc D nearest c */
    treal3 fh = O - c;
    treal3 bv = fh - O;
    treal3 fl = (O - (fh - bv)) + (-c - bv);
    treal tc = -dot(fh, D) / dd;
    treal L = Rr + rr;
    treal inv = TR(1) / L;
    treal s = sqrt(dd);
    treal3 dn = D / s;
    treal3 p0 = (fma((treal3)(tc), D, fh) + fl) * inv;
    treal Rm = Rr * inv, rm = rr * inv, r2 = rm * rm;
    /* bounding sphere (radius 1, padded), slab |z| <= r (padded), (tmin, tmax).
     * p0 is nearest c only up to the rounding of tc (an ulp of tc along the
     * ray), so the chord is centred on um = -p0.dn, not on u = 0. */
    const treal pad = TR(1.001);
    treal um = -dot(p0, dn);
    treal3 pp = fma((treal3)(um), dn, p0);
    treal q2 = dot(pp, pp);
    if (!(q2 < pad * pad)) return false;
    treal hw = sqrt(pad * pad - q2);
    treal ua = um - hw, ub = um + hw;
    treal zr = rm * pad;
    if (dn.z != TR(0)) {
        treal z1 = (-zr - p0.z) / dn.z, z2 = (zr - p0.z) / dn.z;
        ua = fmax(ua, fmin(z1, z2));
        ub = fmin(ub, fmax(z1, z2));
    } else if (fabs(p0.z) > zr) {
        return false;
    }
    treal sc_u = s * inv; /* u = (t - tc) s / L */
    ua = fmax(ua, (TR(tmin) - tc) * sc_u);
    ub = fmin(ub, (TR(tmax) - tc) * sc_u);
    if (!(ua < ub)) return false;

    /* 2. pieces of known curvature: cut at u* - s, u*, u* + s */
    treal axy = dn.x * dn.x + dn.y * dn.y;
    treal cr = p0.x * dn.y - p0.y * dn.x;
    treal kap = cr * cr;
    treal xs[5];
    xs[0] = ua;
    xs[1] = xs[2] = xs[3] = ub;
    xs[4] = ub;
    if (axy > TR(0)) {
        treal us = -(p0.x * dn.x + p0.y * dn.y) / axy;
        treal rmin2 = kap / axy;
        treal rc = cbrt(Rm * kap);
        treal sw = TR(0);
        if (rc * rc > rmin2) sw = sqrt((rc * rc - rmin2) / axy);
        if (us == us && sw == sw) { /* not NaN */
            xs[1] = clamp(us - sw, ua, ub);
            xs[2] = clamp(us, ua, ub);
            xs[3] = clamp(us + sw, ua, ub);
        }
    }

    for (int k = 0; k < 4; k++) {
        treal l = xs[k], hgh = xs[k + 1];
        if (!(hgh > l)) continue;
        bool convex = (k == 0 || k == 3);
        /* h and the one-sided h' inside the piece at both ends */
        treal fa, ga, fb, gb;
        torus_eval(p0, dn, Rm, r2, kap, l, 0, 1, &fa, &ga);
        torus_eval(p0, dn, Rm, r2, kap, hgh, 0, -1, &fb, &gb);
        /* up to two brackets [b0, b1], [b1, b2] with a sign change */
        treal br[3];
        int nb = 0;
        if ((fa < TR(0)) != (fb < TR(0))) {
            br[0] = l, br[1] = hgh, nb = 1; /* opposite signs: exactly one root */
        } else if (convex ? (fa > TR(0) && ga < TR(0) && gb > TR(0)) : (fa < TR(0) && ga > TR(0) && gb < TR(0))) {
            /* same sign on the side where the extremum may cross zero; the
             * tangents at both ends bound h: skip when the bound keeps the sign */
            treal xi = (fb - fa + ga * l - gb * hgh) / (ga - gb);
            treal bound = fa + ga * (xi - l);
            if (!(convex ? bound > TR(0) : bound < TR(0))) {
                treal m = torus_root(p0, dn, Rm, r2, kap, 1, l, hgh, ga, gb);
                treal fm, gm;
                torus_eval(p0, dn, Rm, r2, kap, m, 0, 0, &fm, &gm);
                if ((fm < TR(0)) != (fa < TR(0)) || fm == TR(0)) br[0] = l, br[1] = m, br[2] = hgh, nb = 2;
            }
        }
        for (int j = 0; j < nb; j++) {
            treal x0 = br[j], x1 = br[j + 1];
            treal f0, f1, gg;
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
            treal u;
            if (f0 == TR(0))
                u = x0;
            else if (f1 == TR(0))
                u = x1;
            else
                u = torus_root(p0, dn, Rm, r2, kap, 0, x0, x1, f0, f1);
            real th = (real)(tc + u / sc_u);
            if (!(th > tmin && th < tmax)) continue;
            /* 3. outward normal: from the tube's centre circle to p */
            treal3 p = fma((treal3)(u), dn, p0);
            treal rho = sqrt(p.x * p.x + p.y * p.y);
            treal3 nn;
            if (rho > TR(0)) {
                treal e = (rho - Rm) / rho;
                nn = (treal3)(p.x * e, p.y * e, p.z);
            } else {
                nn = (treal3)(TR(0), TR(0), p.z >= TR(0) ? TR(1) : TR(-1)); /* a spindle's point on the axis */
            }
            if (!(nn.x != TR(0) || nn.y != TR(0) || nn.z != TR(0))) nn = (treal3)(TR(0), TR(0), TR(1));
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
