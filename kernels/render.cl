/* The entry kernel: one work-item per block of RT_PACKET pixels of a
 * launch (one pixel when RT_PACKET is 1, as on a GPU). A pixel has
 * max(1,f) * max(1,j) camera samples; a launch traces samples
 * [sample_first, sample_first + sample_count) of the pixels with launch
 * indices [first_pixel, first_pixel + npixels) and writes their SUM in fixed
 * point (fix_bits below), int64 per channel, three a pixel. Integer sums are associative,
 * so any split of a render into tiles and sample passes (rtcl.farm, the
 * host's launches) adds up to exactly the same image; the host divides by
 * the sample count.
 *
 * Launch order (launch_pixel): order_stride 0 is row-major, launch index q
 * names pixel q. Order s >= 1: the image is cut into strips of RT_STRIP_W x
 * RT_STRIP_H pixels (layout.h), nseg of them, row of strips by row; run
 * q / RT_RUN is strip (q / RT_RUN) * s mod nseg (s is coprime to nseg), and
 * within it q % RT_RUN walks 4 x 4 tiles left to right, each row by row.
 * The host's batch renders use s near nseg / golden ratio, so the runs of
 * any one launch are spread evenly over the image and its cost is the
 * image's average, not that of whatever rows it lands on
 * (block_pixels; host/cl/launch.c rt_launch_pixel). A launch index
 * outside the image (the edge strips' overhang, the row-major tail) writes
 * zeros.
 *
 * Every feature is switched by a -D define from the host's kernel
 * configuration (host/api/features.c rt_kernel_config); absent features
 * compile no code. The generic program has every one, and takes what varies
 * from scene to scene (hierarchy kind, packets, loop bounds, summation
 * functions) from the frame and the buffers at run time. */

#include "real.h"
#include "layout.h"

/* No contraction of a * b + c into a fused multiply-add anywhere: which
 * code a program holds must not change how the code it shares computes,
 * so the generic and every specialised program give the same bits (and
 * the slab and triangle tests rely on unfused products). */
#pragma OPENCL FP_CONTRACT OFF

/* Pending rays of the recursion (shade.cl): -r's stack, at most the -r limit */
#ifndef RT_RAY_STACK
#define RT_RAY_STACK 0
#endif
#ifndef RT_SHADOW_CROSSINGS
#define RT_SHADOW_CROSSINGS 64 /* colour-shadow surfaces crossed by one shadow ray */
#endif

/* RT_PACKET > 1 (host/api/features.c): a work-item renders a block of up to
 * RT_PACKET launch indices (from a multiple of RT_PACKET), tracing their
 * camera rays as one packet (packet.cl). A CPU device runs a work-item as
 * scalar code anyway, so this costs no parallelism; each pixel's samples,
 * shading and results are the same as with one work-item a pixel
 * (RT_PACKET 1). */
#ifndef RT_PACKET
#define RT_PACKET 1
#endif
#if RT_RUN % RT_PACKET
#error "RT_PACKET must divide RT_RUN"
#endif
/* RT_TRACE_PACKETS: the packet code is compiled in. Packets need a
 * hierarchy, so a program without one (RT_ACCEL_NONE: the buckets) takes
 * blocks of RT_PACKET pixels a work-item (its set-up and its row of
 * counters paid once a block) and traces their lanes one by one.
 * RT_PACKET_ANY (the generic program): the packet code is there and the
 * frame says whether this render traces packets (RT_FRAME_PACKETS); without,
 * a block's lanes are traced one by one, with the same result. */
#if RT_PACKET > 1 && !defined(RT_ACCEL_NONE)
#define RT_TRACE_PACKETS 1
#else
#define RT_TRACE_PACKETS 0
#endif
#if RT_TRACE_PACKETS && defined(RT_PACKET_ANY)
#define USE_PACKETS(F) (((F)->flags & RT_FRAME_PACKETS) != 0)
#else
#define USE_PACKETS(F) (RT_TRACE_PACKETS != 0)
#endif

#include "rng.cl"

/* Fixed point for the sample sums. A render of S samples a pixel sums in
 * units of 2^-b with b = min(32, 42 - ceil(log2 S)) and clamps each sample to
 * |E| <= 2^(62-b) / S, so a pixel's sum stays below 2^62 and never overflows
 * int64: up to 1024 samples that is 2^-32 resolution and a clamp of
 * 2^30 / S >= 2^20; past that the resolution coarsens so the clamp stays
 * at 2^20 (host/cl/launch.c rt_fix_bits, python/rtcl/renderer.py). */
static RT_INLINE int fix_bits(int nsamples)
{
    int lg = 0;
    while (lg < 31 && (1 << lg) < nsamples) lg++;
    return min(32, 42 - lg);
}

/* v rounded to the nearest integer, ties to even, as a long (|v| < 2^63):
 * convert_long_rte's value. Below 2^23 (2^52 in double) |v| + 2^23 has an
 * ulp of 1, so the addition rounds |v| to an integer, ties to even; larger
 * values are integers already; and a cast of an integral value is exact.
 * PoCL's convert_long_rte and rint are a dozen instructions with branches
 * each (a tenth of an ambient-only render's time went there). */
static RT_INLINE long round_long(real v)
{
#ifdef RT_DOUBLE
    real big = R(4503599627370496.0);
#else
    real big = R(8388608.0);
#endif
    real a = fabs(v);
    real r = a < big ? (a + big) - big : a;
    return (long)copysign(r, v);
}

/* Sample c in fixed point: each channel clamped to [-limit, limit] (NaN:
 * 0), times scale, rounded to the nearest integer, ties to even (as
 * round_long), the three channels as one vector. The clamp is a compare
 * and a select (clamp's NaN rule costs more, and no NaN is left to it);
 * the product is exact: a power-of-two scale. */
static RT_INLINE long4 fix_from_real(real3 c, real scale, real limit)
{
#ifdef RT_DOUBLE
    real big = R(4503599627370496.0);
#else
    real big = R(8388608.0);
#endif
    real3 v = c < (real3)(-limit) ? (real3)(-limit) : c;
    v = v > (real3)(limit) ? (real3)(limit) : v;
    v = isnan(c) ? (real3)(R(0)) : v;
    v *= scale;
    real3 a = fabs(v);
    real3 r = copysign(a < (real3)(big) ? (a + big) - big : a, v);
    return (long4)((long)r.x, (long)r.y, (long)r.z, 0);
}

/* 2^e, exactly, for e in the normal range (-126 to 127 in float): the
 * fixed-point scale and clamp, by integer operations (no ldexp). */
static RT_INLINE real pow2i(int e)
{
#ifdef RT_DOUBLE
    return as_double((long)(e + 1023) << 52);
#else
    return as_float((e + 127) << 23);
#endif
}
#ifdef RT_HAS_SPHERE
#include "prim_sphere.cl"
#endif
#ifdef RT_HAS_TRIANGLE
#include "prim_triangle.cl"
#endif
#ifdef RT_HAS_BOX
#include "prim_box.cl"
#endif
#ifdef RT_HAS_CYLINDER
#include "prim_cylinder.cl"
#endif
#ifdef RT_HAS_CONE
#include "prim_cone.cl"
#endif
#ifdef RT_HAS_TORUS
#include "prim_torus.cl"
#endif
#include "scene.cl"
#ifdef RT_HAS_CSG
#include "csg.cl"
#endif
#include "camera.cl"
#include "shade.cl"

/* The kernels' buffer arguments (host/api/session.c kernel_buffers) */
#define RT_SCENE_ARGS                                                                                           \
    __global const rt_prim *prims, __global const rt_xform *xforms, __global const rt_dev_material *materials,  \
        __global const rt_dev_light *lights, __global const rt_node *nodes, __global const rt_ref *refs,        \
        __constant const rt_frame *frame, __global const rt_dev_texture *textures, __global const float *texels, \
        __global const rt_dev_pattern *patterns, __global const float4 *gradients,                             \
        __global const rt_csg_node *csg_nodes, __global const int4 *pf_code
#define RT_SCENE_MAKE(S)                                                                                        \
    scene_t S;                                                                                                  \
    S.prims = prims;                                                                                            \
    S.xforms = xforms;                                                                                          \
    S.materials = materials;                                                                                    \
    S.lights = lights;                                                                                          \
    S.nodes = nodes;                                                                                            \
    S.refs = refs;                                                                                              \
    S.frame = frame;                                                                                            \
    S.textures = textures;                                                                                      \
    S.texels = texels;                                                                                          \
    S.patterns = patterns;                                                                                      \
    S.gradients = gradients;                                                                                    \
    S.csg_nodes = csg_nodes;                                                                                    \
    S.pf_code = pf_code /* S.loop_limit: the stats of the lane at work */

/* Work-item gid's block of a launch of launch indices [first, first + n):
 * the indices from a multiple of RT_PACKET (or the launch's first) to the
 * next multiple or the launch's end, so a block never spans two runs
 * (RT_RUN % RT_PACKET == 0) whatever the tiling; the host launches
 * rt_stats_rows(first, n, RT_PACKET) work-items. Returns the block's
 * count of launch indices (0: none), their pixels in pix[] and px[], py[]
 * (pix -1: past the block or outside the image, which writes zeros) and
 * the first one's offset from first in *base. */
static RT_INLINE int block_pixels(__constant const rt_frame *F, int first, int n, int order, __global const int *grains,
                                  int *pix, int *px, int *py, int *base)
{
    long q0 = (long)first / RT_PACKET * RT_PACKET + (long)get_global_id(0) * RT_PACKET;
    long qa = max(q0, (long)first), qb = min(q0 + RT_PACKET, (long)first + n);
    if (qa >= qb) return 0;
    *base = (int)(qa - first);
    int nl = (int)(qb - qa);
    /* grains (adaptive rounds): [first, first + n) index a list of grains,
     * RT_GRAIN_LEN launch indices from grains[i] each (RT_PACKET divides it),
     * so a block is one grain's part: the same pixels as without the list */
    if (grains) qa = (long)grains[qa / RT_GRAIN_LEN] + qa % RT_GRAIN_LEN, qb = qa + nl;
    int w = F->width, h = F->height;
    if (order == 0) { /* row-major: pixel q */
        int x = (int)(qa % w), y = (int)(qa / w);
        for (int k = 0; k < RT_PACKET; k++, x++) {
            if (x == w) x = 0, y++;
            px[k] = x, py[k] = y;
        }
    } else { /* the block lies in one run: strip (qa / RT_RUN) * order mod nseg */
        long sw = (w + RT_STRIP_W - 1) / RT_STRIP_W, nseg = sw * ((h + RT_STRIP_H - 1) / RT_STRIP_H);
        long seg = (qa / RT_RUN) * order % nseg;
        int x0 = (int)(seg % sw) * RT_STRIP_W, y0 = (int)(seg / sw) * RT_STRIP_H, k0 = (int)(qa % RT_RUN);
        for (int k = 0; k < RT_PACKET; k++) {
            int i = k0 + k; /* 4 x 4 tile i / 16, row by row */
            px[k] = x0 + RT_RUN_X(i), py[k] = y0 + RT_RUN_Y(i);
        }
    }
    for (int k = 0; k < RT_PACKET; k++)
        pix[k] = k < qb - qa && px[k] < w && py[k] < h ? py[k] * w + px[k] : -1;
    return nl;
}

/* Camera sample s (jitter sample j of nj) of the block's pixels: rays o, d
 * and their random streams; live[k]: lane k has a ray to trace. */
static RT_INLINE void block_camera_rays(__constant const rt_frame *F, const int *pix, const int *px, const int *py,
                                        int s, int j, int nj, rng_t *rng, real3 *o, real3 *d, int *live)
{
    for (int k = 0; k < RT_PACKET; k++) {
        live[k] = 0;
        o[k] = (real3)(R(0), R(0), R(0)), d[k] = (real3)(R(0), R(0), R(1)); /* a dead lane's: defined (packets compute every lane) */
        if (pix[k] < 0) continue;
        rng[k] = rng_make((uint)F->seed, (uint)pix[k], (uint)s);
        real2 sub = camera_subpixel(F, j, nj, &rng[k]);
        live[k] = camera_ray(F, (real)px[k] + sub.x, (real)py[k] + sub.y, &rng[k], &o[k], &d[k]);
    }
}

/* Sample c clamped to [0,1] in units of 2^-RT_MOMENT_BITS (moments). */
static RT_INLINE long4 moment_q(real3 c)
{
    real3 y = clamp(c, R(0), R(1));
    y = (real3)(isnan(c.x) ? R(0) : y.x, isnan(c.y) ? R(0) : y.y, isnan(c.z) ? R(0) : y.z);
    return (long4)(round_long(y.x * (real)(1 << RT_MOMENT_BITS)), round_long(y.y * (real)(1 << RT_MOMENT_BITS)),
                   round_long(y.z * (real)(1 << RT_MOMENT_BITS)), 0);
}

#if RT_TRACE_PACKETS
/* The shadow rays of a packet's camera hits, traced as packets: for each
 * light, the rays from the lanes' hits toward it (coherent: one light, hits
 * of neighbouring pixels) with any-hit traversal (packet_occluded). Each
 * lane's surface goes to sf[k] (live lanes with a hit) and its traced rays
 * to pre[k] (shade_local); the rays are shadow_ray_of's, exactly what
 * shade_local would trace one by one, so the image is the same. */
static void packet_shadows(scene_t *S, const int *live, const real3 *o, const real3 *d, const hit_t *first,
                           surface_t *sf, uint (*pre)[2], stats_t *st)
{
    int on[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        pre[k][0] = pre[k][1] = 0;
        on[k] = live[k] && first[k].prim >= 0;
        if (!on[k]) continue;
        __global const rt_dev_material *m;
        S->loop_limit = &st[k].loop_limit;
        surface_make(S, o[k], d[k], &first[k], &sf[k], &m);
    }
    int nl = min(S->frame->nlights, RT_PRE_LIGHTS);
    for (int i = 0; i < nl; i++) {
        __global const rt_dev_light *lt = S->lights + i;
        real3 so[RT_PACKET], sd[RT_PACKET];
        float smax[RT_PACKET];
        int ray[RT_PACKET], occ[RT_PACKET], any = 0;
        for (int k = 0; k < RT_PACKET; k++) {
            real3 L, I;
            real ndl, tmax = 0;
            so[k] = (real3)(0, 0, 0), sd[k] = (real3)(0, 0, 1); /* a dead lane's: defined */
            ray[k] = on[k] && light_at(&sf[k], lt, &L, &I, &ndl) &&
                     shadow_ray_of(S, lt, sf[k].p, sf[k].N, ndl, L, sf[k].off, &so[k], &sd[k], &tmax);
            smax[k] = ray[k] ? tmax : 0;
            any |= ray[k];
        }
        if (!any) continue;
        packet_occluded(S, ray, so, sd, smax, occ, st);
        for (int k = 0; k < RT_PACKET; k++)
            if (ray[k]) pre[k][0] |= 1u << i, pre[k][1] |= (uint)occ[k] << i;
    }
}
#endif

/* active (NULL: every pixel): a pixel whose byte is 0 is skipped and its
 * results are zeros (adaptive sampling's finished pixels). grains (NULL:
 * none): the launch covers entries [first_pixel, first_pixel + npixels) of
 * a list of grains of the launch order (block_pixels), an adaptive round's
 * grains with a pixel still sampling, so no work-item goes to a finished
 * part of the image; the results are in the list's order. */
__kernel void rt_render(RT_SCENE_ARGS, int first_pixel, int npixels, int sample_first, int sample_count,
                        int order_stride, __global long *out, __global uint *stats, __global const uchar *active,
                        __global const int *grains)
{
    int pix[RT_PACKET], px[RT_PACKET], py[RT_PACKET], base;
    int nlanes = block_pixels(frame, first_pixel, npixels, order_stride, grains, pix, px, py, &base);
    if (!nlanes) return;
    bool any = true; /* a lane to trace: a block of finished pixels only writes its zeros */
    if (active) {
        any = false;
        for (int k = 0; k < RT_PACKET; k++) {
            if (pix[k] >= 0 && !active[pix[k]]) pix[k] = -1;
            any |= pix[k] >= 0;
        }
    }
    RT_SCENE_MAKE(S);
    stats_t st[RT_PACKET];
    long4 sum[RT_PACKET], m1[RT_PACKET], m2[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        st[k] = (stats_t){0, 0, 0, 0, 0, 0, 0, 0};
        sum[k] = m1[k] = m2[k] = (long4)(0, 0, 0, 0);
    }
    bool moments = (frame->flags & RT_FRAME_MOMENTS) != 0;

    int nj = max(1, frame->jitter);
    int nf = max(1, frame->blur_rays); /* 1 without a lens (host/api/features.c) */
    int nr = frame->round > 0 ? frame->round : nj; /* sub-pixel strata: a round's (adaptive) or the -j grid */
    int bits = fix_bits(nf * nj);
    real fix_scale = pow2i(bits), fix_limit = pow2i(62 - bits) / (real)(nf * nj);
    int s_end = any ? min(sample_first + sample_count, nf * nj) : sample_first;
    for (int s = sample_first; s < s_end; s++) {
        rng_t rng[RT_PACKET];
        real3 o[RT_PACKET], d[RT_PACKET];
        int live[RT_PACKET];
        block_camera_rays(frame, pix, px, py, s, s % nr, nr, rng, o, d, live); /* jitter sample s % nj of lens sample s / nj */
#if RT_TRACE_PACKETS
        hit_t first[RT_PACKET];
        surface_t sfs[RT_PACKET];
        uint pre[RT_PACKET][2];
        bool pk = USE_PACKETS(frame), pre_shadows = pk && frame->nlights > 0;
        if (pk) packet_intersect(&S, live, o, d, first, st, true);
        if (pre_shadows) packet_shadows(&S, live, o, d, first, sfs, pre, st);
#endif
        for (int k = 0; k < RT_PACKET; k++) {
            if (pix[k] < 0) continue;
            S.loop_limit = &st[k].loop_limit;
#if RT_TRACE_PACKETS
            real3 c = live[k] ? trace(&S, o[k], d[k], pk ? &first[k] : 0, pre_shadows ? &sfs[k] : 0,
                                      pre_shadows ? pre[k] : 0, &rng[k], &st[k])
                              : ld3c(frame->background);
#else
            real3 c = live[k] ? trace(&S, o[k], d[k], 0, 0, 0, &rng[k], &st[k]) : ld3c(frame->background);
#endif
            sum[k] += fix_from_real(c, fix_scale, fix_limit);
            if (moments) {
                long4 q = moment_q(c);
                m1[k] += q;
                m2[k] += q * q;
            }
        }
    }

    /* the sums, three int64 a pixel; the block's counters in the work-item's
     * row (its lanes' sums and maxima) */
    stats_t t = st[0];
    for (int k = 0; k < nlanes; k++) {
        if (moments) {
            __global long *o9 = out + (size_t)RT_OUT_MOMENTS * (size_t)(base + k);
            vstore3(sum[k].xyz, 0, o9);
            vstore3(m1[k].xyz, 1, o9);
            vstore3(m2[k].xyz, 2, o9);
        } else {
            vstore3(sum[k].xyz, base + k, out);
        }
        if (k == 0) continue;
        t.rays += st[k].rays;
        t.shadow_rays += st[k].shadow_rays;
        t.visits += st[k].visits;
        t.tests += st[k].tests;
        t.max_visits = max(t.max_visits, st[k].max_visits);
        t.max_tests = max(t.max_tests, st[k].max_tests);
        t.overflow += st[k].overflow;
        t.loop_limit += st[k].loop_limit;
    }
    __global uint *row = stats + (size_t)get_global_id(0) * RT_STATS_PER_ROW;
    row[RT_STAT_RAYS] = t.rays;
    row[RT_STAT_SHADOW_RAYS] = t.shadow_rays;
    row[RT_STAT_NODE_VISITS] = t.visits;
    row[RT_STAT_PRIM_TESTS] = t.tests;
    row[RT_STAT_MAX_NODE_VISITS] = t.max_visits;
    row[RT_STAT_MAX_PRIM_TESTS] = t.max_tests;
    row[RT_STAT_STACK_OVERFLOW] = t.overflow;
    row[RT_STAT_LOOP_LIMIT] = t.loop_limit;
}

/* Camera rays only (rtcl.renderer.cast; bench/embree_bench.py): the nearest
 * hit of each pixel's first camera ray (sample 0, as rt_render traces it:
 * the same traversal, packets included) for launch indices [first_pixel,
 * first_pixel + npixels) of order order_stride: at the pixel's index (y W +
 * x) in out_prim its primitive id (-1: none; for a CSG object the member
 * hit) and in out_t its distance t (inf: none); out_n (or NULL) its unit
 * geometric normal, three floats a pixel. No shading. */
__kernel void rt_cast(RT_SCENE_ARGS, int first_pixel, int npixels, int order_stride, __global int *out_prim,
                      __global float *out_t, __global float *out_n)
{
    int pix[RT_PACKET], px[RT_PACKET], py[RT_PACKET], base;
    int nlanes = block_pixels(frame, first_pixel, npixels, order_stride, 0, pix, px, py, &base);
    if (!nlanes) return;
    RT_SCENE_MAKE(S);
    stats_t st[RT_PACKET];
    rng_t rng[RT_PACKET];
    real3 o[RT_PACKET], d[RT_PACKET];
    int live[RT_PACKET];
    hit_t h[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) st[k] = (stats_t){0, 0, 0, 0, 0, 0, 0, 0};
    block_camera_rays(frame, pix, px, py, 0, 0, max(1, frame->jitter), rng, o, d, live);
    bool pk = USE_PACKETS(frame);
#if RT_TRACE_PACKETS
    if (pk) packet_intersect(&S, live, o, d, h, st, out_n != 0);
#endif
    for (int k = 0; k < nlanes; k++) {
        if (pix[k] < 0) continue;
        if (!pk) {
            S.loop_limit = &st[k].loop_limit;
            if (live[k]) scene_intersect(&S, o[k], d[k], 0, RT_INF, &h[k], &st[k]);
        }
        bool hit = live[k] && h[k].prim >= 0;
        out_prim[pix[k]] = hit ? h[k].prim : -1;
        out_t[pix[k]] = hit ? (float)h[k].t : INFINITY;
        if (out_n) vstore3(hit ? convert_float3(h[k].n) : (float3)(0, 0, 0), pix[k], out_n);
    }
}

/* The shadow rays of the camera hits (rtcl.renderer.ShadowCast): from each
 * pixel's camera hit as rt_cast leaves it (cam_prim, cam_t, cam_n), the
 * shadow ray toward light number `light` that shading would trace
 * (light_at, shadow_ray_of: none where the light adds nothing), at the
 * pixel's index in out_ray, eight floats: origin, tmax, direction, 1 (0: no
 * ray), for launch indices [first_pixel, first_pixel + npixels) of order
 * order_stride. */
__kernel void rt_shadow_rays(RT_SCENE_ARGS, int first_pixel, int npixels, int order_stride, int light,
                             __global const int *cam_prim, __global const float *cam_t, __global const float *cam_n,
                             __global float *out_ray)
{
    int pix[RT_PACKET], px[RT_PACKET], py[RT_PACKET], base;
    int nlanes = block_pixels(frame, first_pixel, npixels, order_stride, 0, pix, px, py, &base);
    if (!nlanes) return;
    RT_SCENE_MAKE(S);
    rng_t rng[RT_PACKET];
    real3 o[RT_PACKET], d[RT_PACKET];
    int live[RT_PACKET];
    block_camera_rays(frame, pix, px, py, 0, 0, max(1, frame->jitter), rng, o, d, live);
    __global const rt_dev_light *lt = lights + light;
    for (int k = 0; k < nlanes; k++) {
        if (pix[k] < 0) continue;
        real3 so = (real3)(0, 0, 0), sd = (real3)(0, 0, 1);
        real tmax = 0;
        int ray = 0;
        if (live[k] && cam_prim[pix[k]] >= 0) {
            hit_t h;
            h.t = cam_t[pix[k]];
            h.prim = cam_prim[pix[k]];
            h.n = (real3)(cam_n[3 * pix[k]], cam_n[3 * pix[k] + 1], cam_n[3 * pix[k] + 2]);
            surface_t sf;
            __global const rt_dev_material *m;
            uint lost = 0;
            S.loop_limit = &lost;
            surface_make(&S, o[k], d[k], &h, &sf, &m);
            real3 L, I;
            real ndl;
            ray = light_at(&sf, lt, &L, &I, &ndl) && shadow_ray_of(&S, lt, sf.p, sf.N, ndl, L, sf.off, &so, &sd, &tmax);
        }
        vstore4((float4)(convert_float3(so), (float)tmax), 2 * pix[k], out_ray);
        vstore4((float4)(convert_float3(sd), ray ? 1.0f : 0.0f), 2 * pix[k] + 1, out_ray);
    }
}

/* Shadow rays only (rtcl.renderer.ShadowCast; bench/embree_bench.py): the
 * rays of rt_shadow_rays (rays: eight floats a pixel), each block's traced
 * as rt_render traces its camera hits' shadow rays (a packet of RT_PACKET
 * with any-hit traversal, or one by one): out_occ at the pixel's index is
 * -1 (no ray), 0 (the light is seen) or 1 (blocked). */
__kernel void rt_shadow(RT_SCENE_ARGS, int first_pixel, int npixels, int order_stride, __global const float *rays,
                        __global int *out_occ)
{
    int pix[RT_PACKET], px[RT_PACKET], py[RT_PACKET], base;
    int nlanes = block_pixels(frame, first_pixel, npixels, order_stride, 0, pix, px, py, &base);
    if (!nlanes) return;
    RT_SCENE_MAKE(S);
    stats_t st[RT_PACKET];
    real3 so[RT_PACKET], sd[RT_PACKET];
    real smax[RT_PACKET]; /* float where packets are (packet_occluded) */
    int ray[RT_PACKET], occ[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        st[k] = (stats_t){0, 0, 0, 0, 0, 0, 0, 0};
        ray[k] = 0, smax[k] = 0;
        so[k] = (real3)(0, 0, 0), sd[k] = (real3)(0, 0, 1);
        if (pix[k] < 0) continue;
        float4 a = vload4(2 * pix[k], rays), b = vload4(2 * pix[k] + 1, rays);
        if (b.w == 0) continue;
        ray[k] = 1;
        so[k] = (real3)(a.x, a.y, a.z), sd[k] = (real3)(b.x, b.y, b.z), smax[k] = a.w;
    }
    bool pk = USE_PACKETS(frame);
#if RT_TRACE_PACKETS
    if (pk) packet_occluded(&S, ray, so, sd, smax, occ, st);
#endif
    for (int k = 0; k < nlanes; k++) {
        if (pix[k] < 0) continue;
        if (!pk) {
            S.loop_limit = &st[k].loop_limit;
            occ[k] = ray[k] && scene_occluded(&S, so[k], sd[k], 0, smax[k], st + k);
        }
        out_occ[pix[k]] = ray[k] ? occ[k] : -1;
    }
}
