/* Triangle v0 v1 v2 (d[0..8], world space), optional per-vertex u v in
 * d[9..14] (RT_PF_UV). Two-sided; the geometric normal is (v1-v0)x(v2-v0).
 *
 * Intersection: the watertight algorithm of Woop, Benthin and Wald, "Watertight
 * Ray/Triangle Intersection", JCGT 2(1), 2013. The ray is made the +z axis of
 * a sheared frame (kz = the largest |d| axis, kx ky the next two, swapped when
 * d[kz] < 0 to keep the winding), the vertices relative to o are sheared into
 * it, and the 2-D edge functions U V W of the three edges are evaluated at the
 * origin. Why it is watertight along a shared edge: the sheared coordinates of
 * a vertex depend only on the vertex and the ray, and the edge function of an
 * edge p q is p.x q.y - p.y q.x, which for the neighbouring triangle (the edge
 * taken the other way round) is exactly the negated value in IEEE arithmetic,
 * provided the products are not fused (FP_CONTRACT OFF below). An edge value
 * of 0 counts as inside for both triangles, so a ray on the edge hits at least
 * one of them and a ray on either side hits exactly the one on its side. */

/* The geometric normal (v1 - v0) x (v2 - v0). */
static RT_HOT real3 triangle_normal(const __global float *g)
{
    real3 v0 = ld3(g), v1 = ld3(g + 3), v2 = ld3(g + 6);
    return cross(v1 - v0, v2 - v0);
}

static RT_HOT bool triangle_hit(const __global float *g, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n)
{
#pragma OPENCL FP_CONTRACT OFF
    real dd[3] = {d.x, d.y, d.z};
    real ad[3] = {fabs(d.x), fabs(d.y), fabs(d.z)};
    int kz = (ad[0] > ad[1]) ? (ad[0] > ad[2] ? 0 : 2) : (ad[1] > ad[2] ? 1 : 2);
    if (!(ad[kz] > R(0))) return false;
    int kx = kz == 2 ? 0 : kz + 1;
    int ky = kx == 2 ? 0 : kx + 1;
    if (dd[kz] < R(0)) {
        int s = kx;
        kx = ky;
        ky = s;
    }
    real sz = R(1) / dd[kz];
    real sx = dd[kx] * sz, sy = dd[ky] * sz;

    real oo[3] = {o.x, o.y, o.z};
    real A[3], B[3], C[3];
    for (int k = 0; k < 3; k++) {
        A[k] = (real)g[k] - oo[k];
        B[k] = (real)g[3 + k] - oo[k];
        C[k] = (real)g[6 + k] - oo[k];
    }
    /* shear: x' = x - sx z, y' = y - sy z */
    real ax = A[kx] - sx * A[kz], ay = A[ky] - sy * A[kz];
    real bx = B[kx] - sx * B[kz], by = B[ky] - sy * B[kz];
    real cx = C[kx] - sx * C[kz], cy = C[ky] - sy * C[kz];
    /* edge functions (scaled barycentrics of v0, v1, v2) */
    real cxby = cx * by, cybx = cy * bx;
    real axcy = ax * cy, aycx = ay * cx;
    real bxay = bx * ay, byax = by * ax;
    real U = cxby - cybx;
    real V = axcy - aycx;
    real W = bxay - byax;
    if ((U < R(0) || V < R(0) || W < R(0)) && (U > R(0) || V > R(0) || W > R(0))) return false;
    real det = U + V + W;
    if (det == R(0)) return false; /* ray in the plane of the triangle, or degenerate triangle */
    /* hit distance: the barycentric combination of the sheared z' = sz z */
    real az = sz * A[kz], bz = sz * B[kz], cz = sz * C[kz];
    real th = (U * az + V * bz + W * cz) / det;
    if (!(th > tmin && th < tmax)) return false;
    *t = th;
    *n = triangle_normal(g);
    return true;
}

/* A triangle has no inside (extensions.md 5). */
static RT_INLINE bool triangle_inside(const __global float *g, int flags, real3 p)
{
    return false;
}

/* Barycentrics of p (projected on the plane): p - v0 = b1 e1 + b2 e2 with
 * b1 = ((p-v0) x e2).N / N.N, b2 = (e1 x (p-v0)).N / N.N, N = e1 x e2;
 * (u,v) = b0 uv0 + b1 uv1 + b2 uv2, default uv (0,0) (1,0) (0,1) = (b1, b2). */
static RT_INLINE real2 triangle_uv(const __global float *g, int flags, real3 p, real3 n)
{
    real3 v0 = ld3(g);
    real3 e1 = ld3(g + 3) - v0, e2 = ld3(g + 6) - v0, w = p - v0;
    real3 N = cross(e1, e2);
    real nn = dot(N, N);
    if (!(nn > R(0))) return (real2)(R(0), R(0));
    real b1 = dot(cross(w, e2), N) / nn;
    real b2 = dot(cross(e1, w), N) / nn;
    if (!(flags & RT_PF_UV)) return (real2)(b1, b2);
    real b0 = R(1) - b1 - b2;
    return (real2)(b0 * (real)g[9] + b1 * (real)g[11] + b2 * (real)g[13],
                   b0 * (real)g[10] + b1 * (real)g[12] + b2 * (real)g[14]);
}
