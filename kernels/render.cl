/* The entry kernel: one work-item per pixel of a launch. A pixel has
 * max(1,f) * max(1,j) camera samples; a launch traces samples
 * [sample_first, sample_first + sample_count) of the pixels with launch
 * indices [first_pixel, first_pixel + npixels) and writes their SUM in fixed
 * point (fix_bits below), int64 per channel. Integer sums are associative,
 * so any split of a render into tiles and sample passes (rtcl.farm, the
 * host's launches) adds up to exactly the same image; the host divides by
 * the sample count.
 *
 * Launch order: launch index q names pixel seg * RT_RUN + q % RT_RUN, where
 * seg = (q / RT_RUN) * order_stride mod nseg and nseg = ceil(W H / RT_RUN):
 * runs of RT_RUN consecutive pixels, the runs permuted (order_stride is
 * coprime to nseg). order_stride 1 is row-major; the host's batch renders
 * use a stride near nseg / golden ratio, so the runs of any one launch are
 * spread evenly over the image and its cost is the image's average, not
 * that of whatever rows it lands on (host/api/session.c). A launch index
 * past the image (the last run's tail) writes zeros.
 *
 * Every feature is switched by a -D define from the host's feature analysis
 * (host/pack/features.c); absent features compile no code. */

#include "real.h"
#include "layout.h"

#ifndef RT_MAX_DEPTH
#define RT_MAX_DEPTH 0
#endif
#ifndef RT_SHADOW_CROSSINGS
#define RT_SHADOW_CROSSINGS 64 /* colour-shadow surfaces crossed by one shadow ray */
#endif

/* RT_PACKET > 1 (host/pack/features.c): a work-item renders a block of up to
 * RT_PACKET launch indices (from a multiple of RT_PACKET), tracing their
 * camera rays as one packet (packet.cl); the others in the block return at
 * once. On a
 * CPU device the work-items of a work-group run one after another on one
 * core anyway, so this costs no parallelism; each pixel's samples, shading
 * and results are the same as with one work-item a pixel (RT_PACKET 1). */
#if !defined(RT_PACKET) || defined(RT_PACKET_OFF) /* RT_PACKET_OFF: a GPU (host/api/session.c) */
#undef RT_PACKET
#define RT_PACKET 1
#endif
#if RT_RUN % RT_PACKET
#error "RT_PACKET must divide RT_RUN"
#endif

#include "rng.cl"

/* Fixed point for the sample sums. A render of S samples a pixel sums in
 * units of 2^-b with b = min(32, 42 - ceil(log2 S)) and clamps each sample to
 * |E| <= 2^(62-b) / S, so a pixel's sum stays below 2^62 and never overflows
 * int64: up to 1024 samples that is 2^-32 resolution and a clamp of
 * 2^30 / S >= 2^20; past that the resolution coarsens so the clamp stays
 * at 2^20 (host/api/session.c rt_fix_bits, python/rtcl/renderer.py). */
static RT_INLINE int fix_bits(int nsamples)
{
    int lg = 0;
    while (lg < 31 && (1 << lg) < nsamples) lg++;
    return min(32, 42 - lg);
}

static RT_INLINE long fix1(real v, real scale, real limit)
{
    v = isnan(v) ? R(0) : clamp(v, -limit, limit);
    return convert_long_rte(v * scale); /* exact: a power-of-two scale */
}

static RT_INLINE long4 fix_from_real(real3 c, real scale, real limit)
{
    return (long4)(fix1(c.x, scale, limit), fix1(c.y, scale, limit), fix1(c.z, scale, limit), 0);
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

__kernel void rt_render(__global const rt_prim *prims, __global const rt_xform *xforms,
                        __global const rt_dev_material *materials, __global const rt_dev_light *lights,
                        __global const rt_node *nodes, __global const int *leaf_prims,
                        __constant const rt_frame *frame, __global const rt_dev_texture *textures,
                        __global const float *texels, __global const rt_dev_pattern *patterns,
                        __global const float4 *gradients, __global const rt_csg_node *csg_nodes, int first_pixel, int npixels, int sample_first,
                        int sample_count, int order_stride, __global long4 *out, __global uint *stats)
{
    int gid = get_global_id(0);
    if (gid >= npixels) return;
    /* the block: launch indices from a multiple of RT_PACKET (or the launch's
     * first) to the next multiple or the launch's end, so a block never
     * spans two runs (RT_RUN % RT_PACKET == 0) whatever the tiling */
    int lead = (int)(((long)first_pixel + gid) % RT_PACKET);
    if (lead && gid) return;
    int nlanes = min(RT_PACKET - lead, npixels - gid); /* launch indices gid .. gid + nlanes - 1 */
    scene_t S;
    S.prims = prims;
    S.xforms = xforms;
    S.materials = materials;
    S.lights = lights;
    S.nodes = nodes;
    S.leaf_prims = leaf_prims;
    S.frame = frame;
    S.textures = textures;
    S.texels = texels;
    S.patterns = patterns;
    S.gradients = gradients;
    S.csg_nodes = csg_nodes; /* S.loop_limit: the stats of the lane at work */

    long npix = (long)frame->width * frame->height;
    long nseg = (npix + RT_RUN - 1) / RT_RUN;
    int pix[RT_PACKET]; /* -1: past the launch or the image (writes zeros) */
    stats_t st[RT_PACKET];
    long4 sum[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        long q = (long)first_pixel + gid + k;
        long p = (q / RT_RUN) * order_stride % nseg * RT_RUN + q % RT_RUN;
        pix[k] = k < nlanes && p < npix ? (int)p : -1;
        st[k] = (stats_t){0, 0, 0, 0, 0, 0, 0, 0};
        sum[k] = (long4)(0, 0, 0, 0);
    }

    int nj = max(1, frame->jitter);
    int nf = max(1, frame->blur_rays); /* 1 without a lens (host/pack/features.c) */
    int bits = fix_bits(nf * nj);
    real fix_scale = ldexp(R(1), bits), fix_limit = ldexp(R(1), 62 - bits) / (real)(nf * nj);
    int s_end = min(sample_first + sample_count, nf * nj);
    for (int s = sample_first; s < s_end; s++) {
        int j = s % nj; /* jitter sample within focal-blur sample s / nj */
        rng_t rng[RT_PACKET];
        real3 o[RT_PACKET], d[RT_PACKET];
        int live[RT_PACKET]; /* a camera ray to trace */
        for (int k = 0; k < RT_PACKET; k++) {
            live[k] = 0;
            if (pix[k] < 0) continue;
            int px = pix[k] % frame->width, py = pix[k] / frame->width;
            rng[k] = rng_make((uint)frame->seed, (uint)pix[k], (uint)s);
            real2 sub = camera_subpixel(frame, j, nj, &rng[k]);
            live[k] = camera_ray(frame, (real)px + sub.x, (real)py + sub.y, &rng[k], &o[k], &d[k]);
        }
#if RT_PACKET > 1
        hit_t first[RT_PACKET];
        packet_intersect(&S, live, o, d, first, st);
#endif
        for (int k = 0; k < RT_PACKET; k++) {
            if (pix[k] < 0) continue;
            S.loop_limit = &st[k].loop_limit;
#if RT_PACKET > 1
            real3 c = live[k] ? trace(&S, o[k], d[k], &first[k], &rng[k], &st[k]) : ld3c(frame->background);
#else
            real3 c = live[k] ? trace(&S, o[k], d[k], 0, &rng[k], &st[k]) : ld3c(frame->background);
#endif
            sum[k] += fix_from_real(c, fix_scale, fix_limit);
        }
    }

    for (int k = 0; k < nlanes; k++) {
        out[gid + k] = sum[k];
        __global uint *row = stats + (size_t)(gid + k) * RT_STATS_PER_PIXEL;
        row[RT_STAT_RAYS] = st[k].rays;
        row[RT_STAT_SHADOW_RAYS] = st[k].shadow_rays;
        row[RT_STAT_NODE_VISITS] = st[k].visits;
        row[RT_STAT_PRIM_TESTS] = st[k].tests;
        row[RT_STAT_MAX_NODE_VISITS] = st[k].max_visits;
        row[RT_STAT_MAX_PRIM_TESTS] = st[k].max_tests;
        row[RT_STAT_STACK_OVERFLOW] = st[k].overflow;
        row[RT_STAT_LOOP_LIMIT] = st[k].loop_limit;
    }
}
