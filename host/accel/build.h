/* Internal to host/accel: the builders behind rt_accel_build (accel.c).
 *
 * Each builder fills out->nodes / nnodes / leaf_prims / nleaf_prims, with
 * node 0 the root and every node's children stored contiguously at indices
 * greater than the node's own. Every node (interior ones too) gets
 * first_prim / nprims covering the leaf references of its whole subtree, which
 * lie contiguously in leaf_prims (references are emitted depth first): the
 * kernel's stack-overflow fallback tests a subtree linearly from that range.
 * accel.c then pads the boxes, computes depth and stack_depth and the byte
 * count, and times the build. The builders see every box as
 * rt_bounds_sanitise makes it (lo <= hi, finite, padded). Both return 0 or
 * -1 (out of memory). */
#ifndef RT_ACCEL_BUILD_H
#define RT_ACCEL_BUILD_H

#include "accel/accel.h"

#include <float.h>
#include <stdint.h>
#include <string.h>
#ifdef __SSE__
#include <xmmintrin.h>
#endif
#ifdef __SSE2__
#include <emmintrin.h>
#endif

/* Both take the bounds as given (raw) and sanitise each as they copy it
 * into their own arrays (rt_bounds_sanitise): no sanitised copy beside them. */
int rt_octree_build(const rt_bounds *raw, int n, const rt_bounds *scene, int max_depth, int leaf_size,
                    rt_accel_tree *out);
int rt_bvh_build(const rt_bounds *raw, int n, const rt_bounds *scene, int leaf_size, rt_accel_tree *out);

/* nextafterf(x, -FLT_MAX) (up = 0) and nextafterf(x, FLT_MAX) (up = 1) for
 * x not NaN, without the libm call (a tenth of the build): one step of the
 * bit pattern toward y (tests/c/test_accel.c compares them bit for bit). */
static inline float rt_float_step(float x, int up)
{
    float y = up ? FLT_MAX : -FLT_MAX;
    if (x == y) return y;
    int rise = x < y; /* an infinity steps back toward y */
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    if (x == 0)
        u = rise ? 1u : 0x80000001u; /* the smallest subnormal of that sign */
    else
        u = ((x > 0) == rise) ? u + 1 : u - 1;
    memcpy(&x, &u, sizeof x);
    return x;
}

/* A primitive's box as the builders use it: lo <= hi on every axis (a
 * negative sphere radius or cylinder length gives swapped bounds; the
 * kernels use |r|), NaN replaced by the scene bounds (such a primitive is
 * then kept wherever the scene is), infinities clamped to the float range.
 * Then it grows on every axis by RT_PRIM_PAD_REL of its largest coordinate
 * magnitude and one float step: a float intersection test reports hits up
 * to a few ulps of the primitive's coordinates off the true surface (a
 * triangle 1e6 wide at z = -1 "hits" rays up to ~0.1 above its plane), and
 * the structure must hold the primitive wherever its test can report a hit,
 * or it would miss hits that testing every primitive finds. */
#define RT_PRIM_PAD_REL (1.0 / 1048576.0) /* 2^-20, about 8 float ulps */

/* rt_float_step on the first three of four floats at once (SSE2: the
 * sanitising's steps were a fifth of the BVH build), bit for bit (tests/c/
 * test_accel.c compares them); scalar elsewhere. */
static inline void rt_float_step3(float x[4], int up)
{
#ifdef __SSE2__
    __m128 v = _mm_loadu_ps(x), y = _mm_set1_ps(up ? FLT_MAX : -FLT_MAX), z = _mm_setzero_ps();
    __m128i u = _mm_castps_si128(v);
    __m128i rise = _mm_castps_si128(_mm_cmplt_ps(v, y)), pos = _mm_castps_si128(_mm_cmpgt_ps(v, z));
    __m128i inc = _mm_xor_si128(_mm_xor_si128(pos, rise), _mm_set1_epi32(-1)); /* (x > 0) == rise */
    __m128i r = _mm_add_epi32(u, _mm_sub_epi32(_mm_and_si128(inc, _mm_set1_epi32(2)), _mm_set1_epi32(1)));
    __m128i zr = _mm_or_si128(_mm_and_si128(rise, _mm_set1_epi32(1)),
                              _mm_andnot_si128(rise, _mm_set1_epi32((int)0x80000001u))); /* the smallest subnormal */
    __m128i zero = _mm_castps_si128(_mm_cmpeq_ps(v, z)), eqy = _mm_castps_si128(_mm_cmpeq_ps(v, y));
    r = _mm_or_si128(_mm_and_si128(zero, zr), _mm_andnot_si128(zero, r));
    r = _mm_or_si128(_mm_and_si128(eqy, _mm_castps_si128(y)), _mm_andnot_si128(eqy, r));
    _mm_storeu_ps(x, _mm_castsi128_ps(r));
#else
    for (int k = 0; k < 3; k++) x[k] = rt_float_step(x[k], up);
#endif
}
static inline void rt_bounds_sanitise(const rt_bounds *b, const rt_bounds *scene, float lo_out[3], float hi_out[3])
{
    double lo[3], hi[3], m = 0;
    for (int k = 0; k < 3; k++) {
        lo[k] = b->lo[k], hi[k] = b->hi[k];
        if (lo[k] != lo[k] || hi[k] != hi[k]) lo[k] = scene->lo[k], hi[k] = scene->hi[k];
        if (lo[k] > hi[k]) {
            double t = lo[k];
            lo[k] = hi[k], hi[k] = t;
        }
        lo[k] = lo[k] < -FLT_MAX ? -FLT_MAX : lo[k];
        hi[k] = hi[k] > FLT_MAX ? FLT_MAX : hi[k];
        double a = lo[k] < 0 ? -lo[k] : lo[k], c = hi[k] < 0 ? -hi[k] : hi[k];
        if (a > m) m = a;
        if (c > m) m = c;
    }
    double pad = RT_PRIM_PAD_REL * m;
    float l[4], h[4];
    for (int k = 0; k < 3; k++) l[k] = (float)(lo[k] - pad), h[k] = (float)(hi[k] + pad);
    l[3] = h[3] = 0;
    rt_float_step3(l, 0);
    rt_float_step3(h, 1);
    memcpy(lo_out, l, 3 * sizeof *l);
    memcpy(hi_out, h, 3 * sizeof *h);
}

/* Four floats: SSE where there is SSE; the lane after x, y, z is unused
 * (loaded from whatever follows the three floats, which must be readable:
 * the builders' arrays have room past their last entry; never read back). */
#ifdef __SSE__
typedef __m128 v4;
static inline v4 v4_load(const float *p) { return _mm_loadu_ps(p); }
static inline v4 v4_min(v4 a, v4 b) { return _mm_min_ps(a, b); } /* a < b ? a : b, as minf */
static inline v4 v4_max(v4 a, v4 b) { return _mm_max_ps(a, b); } /* a > b ? a : b, as maxf */
static inline v4 v4_centre(v4 lo, v4 hi)
{
    const v4 h = _mm_set1_ps(0.5f);
    return _mm_add_ps(_mm_mul_ps(h, lo), _mm_mul_ps(h, hi));
}
static inline v4 v4_set1(float x) { return _mm_set1_ps(x); }
static inline void v4_store(float *p, v4 a) { _mm_storeu_ps(p, a); }
#else
typedef struct v4 {
    float f[4];
} v4;
static inline v4 v4_load(const float *p) { return (v4){{p[0], p[1], p[2], 0}}; }
static inline v4 v4_min(v4 a, v4 b)
{
    for (int k = 0; k < 4; k++) a.f[k] = a.f[k] < b.f[k] ? a.f[k] : b.f[k];
    return a;
}
static inline v4 v4_max(v4 a, v4 b)
{
    for (int k = 0; k < 4; k++) a.f[k] = a.f[k] > b.f[k] ? a.f[k] : b.f[k];
    return a;
}
static inline v4 v4_centre(v4 lo, v4 hi)
{
    for (int k = 0; k < 4; k++) lo.f[k] = 0.5f * lo.f[k] + 0.5f * hi.f[k];
    return lo;
}
static inline v4 v4_set1(float x) { return (v4){{x, x, x, x}}; }
static inline void v4_store(float *p, v4 a) { memcpy(p, a.f, sizeof a.f); }
#endif

/* The thread count rt_accel_set_threads asked for (>= 1). */
int rt_accel_threads(void);

/* fn(ctx, i) for i in [0, n), on up to rt_accel_threads() threads (this
 * one among them), items handed out a few at a time; returns when all are
 * done (a helper thread that starts later finds none left and exits; it
 * touches only the loop's own counted state). fn must not depend on which
 * thread or in what order items run. */
void rt_parallel_for(int n, void (*fn)(void *ctx, int i), void *ctx);

/* Nodes of this many items or more are binned and split in chunks on every
 * core (bbox.c); the tree is the one of a single pass whatever it is, which
 * tests/c/test_accel.c checks by raising it past n. */
extern int rt_bvh_par_min;

/* Deepest BVH level: bounds the kernel stack (one entry per level). */
#define RT_BVH_MAX_DEPTH 48

#endif
