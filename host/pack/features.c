#define _DEFAULT_SOURCE
#include "pack/features.h"
#include "pack/maps.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const prim_define[RT_PRIM_TYPES] = {"RT_HAS_SPHERE", "RT_HAS_TRIANGLE", "RT_HAS_BOX",
                                                       "RT_HAS_CYLINDER", "RT_HAS_CONE", "RT_HAS_TORUS",
                                                       "RT_HAS_CSG"};

static int add(char *buf, size_t n, size_t *len, const char *def)
{
    int w = snprintf(buf + *len, n - *len, "%s-D%s", *len ? " " : "", def);
    if (w < 0 || (size_t)w >= n - *len) return -1;
    *len += (size_t)w;
    return 0;
}

/* RT_CSG_MAX_LOOP: the largest loop bound of the scene's CSG objects (each
 * object stops at its own, rt_csg_node.loop, or at this, whichever is less),
 * rounded up to a power of two (at least 32) so that scenes of similar trees
 * share a cached kernel. RT_TEST_CSG_LOOP=N (a test hook) sets it to N, so a
 * test can make rays reach the bound and see them counted. 0: no CSG. */
static int csg_max_loop(const rt_packed *p)
{
    int m = 0;
    for (int i = 0; i < p->nobjects; i++)
        if (p->prims[i].type == RT_PRIM_CSG) {
            int root;
            memcpy(&root, &p->prims[i].d[0], sizeof root);
            if (p->csg_nodes[root].loop > m) m = p->csg_nodes[root].loop;
        }
    if (m == 0) return 0;
    const char *t = getenv("RT_TEST_CSG_LOOP");
    if (t && atoi(t) > 0) return atoi(t);
    int b = 32;
    while (b < m && b < (1 << 30)) b *= 2;
    return b;
}

/* RT_PACKET: camera rays traced RT_PACKET at a time as a packet
 * (kernels/packet.cl), 1 = one ray a work-item. Packets need a hierarchy
 * (octree or bbox) and are float only; they are left out with a lens (depth
 * of field): lens samples scatter the origins of neighbouring rays, so the
 * packets lose the coherence they live on. Images are identical either way.
 * 16: a 4 x 4 tile of the launch order (kernels/layout.h RT_STRIP_W), 1.2-1.3x
 * the camera-ray rate of 8 in a row (bench/embree_bench.py). RT_PACKET=N in
 * the environment (1, 4, 8 or 16) overrides it, to compare. */
#define RT_PACKET_LANES 16

static int packet_lanes(const rt_scene *scene, const rt_options *o)
{
    if (o->accel == RT_ACCEL_NONE || o->double_precision) return 1;
    const char *e = getenv("RT_PACKET");
    int n = e ? atoi(e) : 0;
    if (n == 1 || n == 4 || n == 8 || n == 16) return n; /* it must divide RT_RUN and RT_LOCAL_SIZE */
    if (scene->has_focal_blur && scene->aperture > 0) return 1;
    return RT_PACKET_LANES;
}

static int soft_lights(const rt_packed *p)
{
    for (int i = 0; i < p->nlights; i++)
        if (p->lights[i].type != RT_DEV_LIGHT_DIR && p->lights[i].pos[3] > 0) return 1;
    return 0;
}

int rt_kernel_defines(const rt_packed *p, const rt_scene *scene, const rt_options *o, int node_stack, char *buf,
                      size_t n)
{
    const rt_features *f = &p->features;
    int all = o->generic_kernel;
    size_t len = 0;
    buf[0] = 0;
    int r = 0;
    for (int t = 0; t < RT_PRIM_TYPES; t++)
        if (all || f->prim_types[t]) r |= add(buf, n, &len, prim_define[t]);
    int csg_loop = csg_max_loop(p);
    if (csg_loop > 0) {
        char d[40];
        snprintf(d, sizeof d, "RT_CSG_MAX_LOOP=%d", csg_loop);
        r |= add(buf, n, &len, d);
    }
    if (all || f->any_xform) r |= add(buf, n, &len, "RT_HAS_XFORM");
    if (all || f->light_types[RT_DEV_LIGHT_SPOT]) r |= add(buf, n, &len, "RT_HAS_SPOT_LIGHT");
    /* a transparency map can make an opaque material transparent */
    int transmit = f->any_transmit || f->any_alpha;
    /* recursion: the stack is sized by the define; the depth itself is a run-time value */
    int depth = all ? RT_MAX_DEPTH : (f->any_reflect || transmit) ? o->depth : 0;
    if (depth > 0) {
        char d[32];
        snprintf(d, sizeof d, "RT_MAX_DEPTH=%d", depth);
        r |= add(buf, n, &len, d);
        if (all || transmit) r |= add(buf, n, &len, "RT_HAS_TRANSMIT");
    }
    if (all || o->jitter >= 2) r |= add(buf, n, &len, "RT_JITTER");
    if (all || (o->shadow_rays >= 2 && soft_lights(p))) r |= add(buf, n, &len, "RT_SOFT_SHADOWS");
    if (all || (scene->has_focal_blur && scene->aperture > 0)) r |= add(buf, n, &len, "RT_DOF");
    if (all || o->fisheye > 0) r |= add(buf, n, &len, "RT_FISHEYE");
    if (all || (o->color_shadows && transmit)) r |= add(buf, n, &len, "RT_COLOR_SHADOWS");
    /* maps (extensions.md 4): bump maps only with -b, as the original */
    int bump = f->any_bump && o->bump;
    if (all || f->any_texture) r |= add(buf, n, &len, "RT_TEXTURE");
    if (all || bump) r |= add(buf, n, &len, "RT_BUMP");
    if (all || f->any_alpha) r |= add(buf, n, &len, "RT_ALPHA");
    if (all || f->any_cutout) r |= add(buf, n, &len, "RT_CUTOUT");
    int pmaps = f->pattern_maps & ~(bump ? 0 : RT_MAP_BUMP);
    if (all || pmaps) {
        r |= add(buf, n, &len, "RT_PATTERN");
        /* each distinct summation function as code: -DRT_PF_EXPR_<k>(x)=... */
        for (int k = 0; k < p->nexprs; k++) {
            char d[RT_MAX_PF_CODE + 32];
            snprintf(d, sizeof d, "RT_PF_EXPR_%d(x)=%s", k, p->exprs[k]);
            r |= add(buf, n, &len, d);
        }
    }
    static const char *const accel[] = {"RT_ACCEL_NONE", "RT_ACCEL_BBOX", "RT_ACCEL_OCTREE"};
    r |= add(buf, n, &len, accel[o->accel]);
    if (o->accel != RT_ACCEL_NONE) {
        /* rounded up to a power of two (at least 8) so that scenes of similar
         * trees share a cached kernel; at most twice the entries needed */
        int stack = 8;
        while (stack < node_stack) stack *= 2;
        char d[32];
        snprintf(d, sizeof d, "RT_NODE_STACK=%d", stack);
        r |= add(buf, n, &len, d);
    }
    int lanes = packet_lanes(scene, o);
    if (lanes > 1) {
        char d[32];
        snprintf(d, sizeof d, "RT_PACKET=%d", lanes);
        r |= add(buf, n, &len, d);
    }
    if (o->double_precision) r |= add(buf, n, &len, "RT_DOUBLE");
    return r ? -1 : 0;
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
    f->flags = (o->color_shadows ? RT_FRAME_COLOR_SHADOWS : 0) |
               (o->sampler == RT_SAMPLER_STRATIFIED ? RT_FRAME_STRATIFIED : 0) | (o->bump ? RT_FRAME_BUMP : 0);
    if (o->error_image || o->sample_image || o->target_error > 0) f->flags |= RT_FRAME_MOMENTS;
    if (o->target_error > 0) {
        /* adaptive: the cap's samples in rounds, each a stratified set of its
         * own (its sub-pixel grid; lens samples unstratified), so every
         * whole round is an unbiased estimate; the cap is a whole number of
         * rounds */
        int cap = (f->jitter > 1 ? f->jitter : 1) * f->blur_rays;
        f->round = cap < RT_ADAPTIVE_ROUND ? cap : RT_ADAPTIVE_ROUND;
        f->jitter = cap / f->round * f->round;
        f->blur_rays = 1;
    }
}

void rt_warn_unrendered(const rt_packed *p, const rt_scene *s, const rt_options *o, rt_diag *d)
{
    /* every parsed feature is rendered now (CSG: kernels/csg.cl, maps: kernels/maps.cl) */
    (void)p;
    (void)s;
    (void)o;
    (void)d;
}
