#define _DEFAULT_SOURCE
#include "api/features.h"
#include "cl/launch.h"
#include "pack/maps.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The cap on CSG loop bounds (rt_frame.csg_loop): each object stops at its
 * own bound, rt_csg_node.loop, so no cap; RT_TEST_CSG_LOOP=N (a test hook)
 * sets it to N, so a test can make rays reach the bound and see them
 * counted. */
static int csg_loop_cap(void)
{
    const char *t = getenv("RT_TEST_CSG_LOOP");
    return t && atoi(t) > 0 ? atoi(t) : 1 << 30;
}

/* Camera rays traced RT_PACKET at a time as a packet (kernels/packet.cl), 1
 * = one ray a work-item. Packets need a hierarchy (octree or bbox) and are
 * float only; they are left out with a lens (depth of field): lens samples
 * scatter the origins of neighbouring rays, so the packets lose the
 * coherence they live on. Images are identical either way. 16: a 4 x 4
 * tile of the launch order (kernels/layout.h RT_STRIP_W), 1.2-1.3x the
 * camera-ray rate of 8 in a row (bench/embree_bench.py). RT_PACKET=N in the
 * environment (1, 4, 8 or 16) overrides it, to compare. Camera-ray packets
 * are for CPU devices: on a GPU the lanes of a work-group already run rays
 * side by side. */
static int packet_env(void)
{
    const char *e = getenv("RT_PACKET");
    int n = e ? atoi(e) : 0;
    return n == 1 || n == 4 || n == 8 || n == 16 ? n : 0; /* it must divide RT_RUN and RT_LOCAL_SIZE */
}

static int packet_lanes(const rt_scene *scene, const rt_options *o)
{
    if (o->accel == RT_ACCEL_NONE || o->double_precision) return 1;
    if (packet_env()) return packet_env();
    if (scene->has_focal_blur && scene->aperture > 0) return 1;
    return RT_PACKET_LANES;
}

static int soft_lights(const rt_packed *p)
{
    for (int i = 0; i < p->nlights; i++)
        if (p->lights[i].type != RT_DEV_LIGHT_DIR && p->lights[i].pos[3] > 0) return 1;
    return 0;
}

void rt_kernel_config_generic(int device_is_cpu, int double_precision, rt_kernel_config *c)
{
    memset(c, 0, sizeof *c);
    c->generic = 1;
    c->features = RT_KF_ALL;
    c->ray_stack = RT_MAX_DEPTH;
    c->node_stack = RT_GENERIC_NODE_STACK;
    c->accel = -1;
    c->packet = device_is_cpu && !double_precision ? RT_PACKET_LANES : 1;
    c->double_precision = double_precision;
}

void rt_kernel_config_specialised(const rt_packed *p, const rt_scene *scene, const rt_options *o, int node_stack,
                                  int device_is_cpu, rt_kernel_config *c)
{
    const rt_features *f = &p->features;
    memset(c, 0, sizeof *c);
    unsigned k = 0;
    for (int t = 0; t < RT_PRIM_TYPES; t++)
        if (f->prim_types[t]) k |= RT_KF_SPHERE << t;
    if (f->any_xform) k |= RT_KF_XFORM;
    if (f->light_types[RT_DEV_LIGHT_SPOT]) k |= RT_KF_SPOT_LIGHT;
    /* a transparency map can make an opaque material transparent */
    int transmit = f->any_transmit || f->any_alpha;
    /* recursion: the stack holds the depth; the depth itself is a run-time value */
    c->ray_stack = (f->any_reflect || transmit) ? o->depth : 0;
    if (c->ray_stack > 0 && transmit) k |= RT_KF_TRANSMIT;
    if (o->jitter >= 2) k |= RT_KF_JITTER;
    if (o->shadow_rays >= 2 && soft_lights(p)) k |= RT_KF_SOFT_SHADOWS;
    if (scene->has_focal_blur && scene->aperture > 0) k |= RT_KF_DOF;
    if (o->fisheye > 0) k |= RT_KF_FISHEYE;
    if (o->color_shadows && transmit) k |= RT_KF_COLOR_SHADOWS;
    /* maps (extensions.md 4): bump maps only with -b, as the original */
    int bump = f->any_bump && o->bump;
    if (f->any_texture) k |= RT_KF_TEXTURE;
    if (bump) k |= RT_KF_BUMP;
    if (f->any_alpha) k |= RT_KF_ALPHA;
    if (f->any_cutout) k |= RT_KF_CUTOUT;
    if (f->pattern_maps & ~(bump ? 0 : RT_MAP_BUMP)) k |= RT_KF_PATTERN;
    c->features = k;
    c->accel = o->accel;
    if (o->accel != RT_ACCEL_NONE) {
        /* rounded up to a power of two (at least 8) so that scenes of similar
         * trees share a cached program; at most twice the entries needed */
        c->node_stack = 8;
        while (c->node_stack < node_stack) c->node_stack *= 2;
    }
    c->packet = device_is_cpu ? packet_lanes(scene, o) : 1;
    c->double_precision = o->double_precision;
}

/* The buckets, float only (double renders are the exception: the generic
 * program renders them): the small scenes, with no hierarchy, where the
 * generic program's run-time dispatch costs most (up to 1.3x of a
 * specialised render), in the common feature classes: the plain shapes,
 * transforms, spot lights, -j, hard shadows, a pinhole camera, no maps or
 * CSG. Each feature a scene lacks still costs it several percent (a box
 * case or transforms: 1.07x each on scenes/lights.ray, the box test's
 * ray setup being hoisted out of the loop over objects), so the classes
 * split where that cost falls: spheres alone without recursion; spheres
 * and triangles, opaque or transparent (refraction and colour shadows);
 * with boxes and transforms, opaque or transparent; the cylinder, cone and
 * torus. Recursion to RT_BUCKET_RAY_STACK. */
#define RT_BUCKET_RAY_STACK 8
#define KF_TYPE(t) (RT_KF_SPHERE << (t))
#define KF_BUCKET_SPHERES (RT_KF_SPHERE | RT_KF_SPOT_LIGHT | RT_KF_JITTER)
#define KF_BUCKET_OPAQUE (KF_BUCKET_SPHERES | KF_TYPE(RT_PRIM_TRIANGLE))
#define KF_BUCKET_CLEAR (KF_BUCKET_OPAQUE | RT_KF_TRANSMIT | RT_KF_COLOR_SHADOWS)
#define KF_BUCKET_PLAIN (KF_BUCKET_OPAQUE | KF_TYPE(RT_PRIM_BOX) | RT_KF_XFORM)
#define KF_BUCKET_TRANSPARENT (KF_BUCKET_PLAIN | RT_KF_TRANSMIT | RT_KF_COLOR_SHADOWS)
#define KF_BUCKET_SHAPES \
    (KF_BUCKET_PLAIN | KF_TYPE(RT_PRIM_CYLINDER) | KF_TYPE(RT_PRIM_CONE) | KF_TYPE(RT_PRIM_TORUS))

int rt_kernel_config_buckets(int device_is_cpu, int double_precision, rt_kernel_config *out, const char **name,
                             int max)
{
    static const struct {
        const char *name;
        unsigned features;
        int ray_stack;
    } b[] = {{"spheres", KF_BUCKET_SPHERES, 0},
             {"opaque", KF_BUCKET_OPAQUE, RT_BUCKET_RAY_STACK},
             {"clear", KF_BUCKET_CLEAR, RT_BUCKET_RAY_STACK},
             {"plain", KF_BUCKET_PLAIN, RT_BUCKET_RAY_STACK},
             {"transparent", KF_BUCKET_TRANSPARENT, RT_BUCKET_RAY_STACK},
             {"shapes", KF_BUCKET_SHAPES, RT_BUCKET_RAY_STACK}};
    int n = 0;
    for (int i = 0; i < (int)(sizeof b / sizeof b[0]) && n < max && !double_precision; i++, n++) {
        rt_kernel_config *c = &out[n];
        memset(c, 0, sizeof *c);
        c->features = b[i].features;
        c->ray_stack = b[i].ray_stack;
        c->accel = RT_ACCEL_NONE;
        /* no hierarchy, so no packets; on a CPU blocks of pixels a work-item
         * all the same, their lanes traced one by one (kernels/render.cl
         * RT_TRACE_PACKETS): the work-item's set-up and counters once a block */
        c->packet = device_is_cpu ? RT_PACKET_LANES : 1;
        if (name) name[n] = b[i].name;
    }
    return n;
}

int rt_kernel_config_covers(const rt_kernel_config *c, const rt_kernel_config *need)
{
    if (c->double_precision != need->double_precision || (need->features & ~c->features) ||
        c->ray_stack < need->ray_stack)
        return 0;
    if (c->accel >= 0 && c->accel != need->accel) return 0;
    if (need->accel != RT_ACCEL_NONE && c->node_stack < need->node_stack) return 0;
    /* the generic program's packet code runs packets or single rays
     * (RT_PACKET_ANY); a program without a hierarchy traces its blocks' rays
     * one by one */
    int any = (c->generic || c->accel == RT_ACCEL_NONE) && c->packet > 1;
    return c->packet == need->packet || (any && need->packet == 1);
}

const char *rt_kernel_generic_unfit(const rt_scene *scene, const rt_options *o, int node_stack)
{
    if (o->accel != RT_ACCEL_NONE && node_stack > RT_GENERIC_NODE_STACK)
        return "the hierarchy needs a deeper traversal stack than the generic program's";
    int n = packet_lanes(scene, o);
    if (n > 1 && n != RT_PACKET_LANES) return "RT_PACKET sets another packet width";
    return NULL;
}

static void v4(float d[4], const double s[3])
{
    d[0] = (float)s[0], d[1] = (float)s[1], d[2] = (float)s[2], d[3] = 0;
}

void rt_make_frame(const rt_scene *s, const rt_packed *p, const rt_options *o, int nnodes, rt_frame *f)
{
    memset(f, 0, sizeof *f);
    const rt_camera *c = &s->camera;
    double eye[3] = {c->eye[0] - p->origin[0], c->eye[1] - p->origin[1], c->eye[2] - p->origin[2]};
    v4(f->eye, eye); /* the packed coordinates' (rebased: camera-relative) */
    v4(f->dir, c->fdir);
    v4(f->right, c->fright);
    v4(f->up, c->fup);
    v4(f->background, s->background);
    v4(f->ambient, s->ambient);
    f->dist = (float)((0.5 * o->height) / tan(c->half_angle * M_PI / 180.0));
    f->contribution = (float)o->contribution;
    if (s->has_focal_blur) {
        f->focus = (float)s->focus;
        f->aperture = (float)s->aperture;
    }
    f->fisheye = (float)(o->fisheye * M_PI / 180.0);
    double ext = 0;
    for (int k = 0; k < 3; k++) ext = fmax(ext, (double)p->scene_bounds.hi[k] - p->scene_bounds.lo[k]);
    f->eps = (float)(1e-9 * ext);
    f->width = o->width;
    f->height = o->height;
    f->depth = o->depth;
    f->seed = (rt_i32)o->seed;
    f->jitter = o->jitter;
    f->shadow_rays = o->shadow_rays;
    /* focal-blur rays count only with a lens (8.4); the kernel multiplies by it */
    f->blur_rays = (s->has_focal_blur && s->aperture > 0) ? o->blur_rays : 1;
    f->nprims = p->nobjects; /* what RT_ACCEL_NONE tests: the top-level objects */
    f->nlights = p->nlights;
    f->nnodes = nnodes;
    /* colour shadows only where something lets light through, as the
     * specialised program compiles them (rt_kernel_config_specialised):
     * elsewhere a shadow ray is an any-hit query, not a walk of nearest hits */
    int transmit = p->features.any_transmit || p->features.any_alpha;
    f->flags = (o->color_shadows && transmit ? RT_FRAME_COLOR_SHADOWS : 0) |
               (o->sampler == RT_SAMPLER_STRATIFIED ? RT_FRAME_STRATIFIED : 0) | (o->bump ? RT_FRAME_BUMP : 0);
    if (o->error_image || o->sample_image || o->target_error > 0) f->flags |= RT_FRAME_MOMENTS;
    if (o->target_error > 0) {
        /* adaptive: the cap's samples in rounds of the schedule
         * (rt_adaptive_count: 2, 4, 6, 8, 12, 16, 24, ... samples), the
         * cap, at most RT_MAX_SAMPLES (the exact sums' range), rounded down
         * to one of its counts (kernels: every sample from the pixel's
         * sequences, rng_sequence) */
        int cap = (f->jitter > 1 ? f->jitter : 1) * f->blur_rays;
        if (cap > RT_MAX_SAMPLES) cap = RT_MAX_SAMPLES;
        f->round = cap < RT_ADAPTIVE_ROUND ? cap : RT_ADAPTIVE_ROUND;
        f->jitter = cap < RT_ADAPTIVE_ROUND ? cap : (int)rt_adaptive_count(rt_adaptive_rounds(cap) - 1);
        f->blur_rays = 1;
    }
    f->flags |= (o->accel == RT_ACCEL_NONE ? RT_FRAME_NO_ACCEL : 0) | (o->accel == RT_ACCEL_OCTREE ? RT_FRAME_OCTREE : 0) |
                (packet_lanes(s, o) > 1 ? RT_FRAME_PACKETS : 0);
    f->csg_loop = csg_loop_cap();
}

void rt_warn_unrendered(const rt_packed *p, const rt_scene *s, const rt_options *o, rt_diag *d)
{
    /* every parsed feature is rendered now (CSG: kernels/csg.cl, maps: kernels/maps.cl) */
    (void)p;
    (void)s;
    (void)o;
    (void)d;
}
