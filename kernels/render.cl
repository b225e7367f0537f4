/* The entry kernel: one work-item per pixel of a launch (a tile of
 * consecutive pixels in row-major order), averaging max(1,f) * max(1,j)
 * camera rays. Every feature is switched by a -D define from the host's
 * feature analysis (host/pack/features.c); absent features compile no code. */

#include "real.h"
#include "layout.h"

#ifndef RT_MAX_DEPTH
#define RT_MAX_DEPTH 0
#endif
#ifndef RT_SHADOW_CROSSINGS
#define RT_SHADOW_CROSSINGS 64 /* colour-shadow surfaces crossed by one shadow ray */
#endif

#include "rng.cl"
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
#include "camera.cl"
#include "shade.cl"

__kernel void rt_render(__global const rt_prim *prims, __global const rt_xform *xforms,
                        __global const rt_dev_material *materials, __global const rt_dev_light *lights,
                        __global const rt_node *nodes, __global const int *leaf_prims,
                        __constant const rt_frame *frame, int first_pixel, int npixels, __global float4 *out,
                        __global uint *stats)
{
    int gid = get_global_id(0);
    if (gid >= npixels) return;
    scene_t S;
    S.prims = prims;
    S.xforms = xforms;
    S.materials = materials;
    S.lights = lights;
    S.nodes = nodes;
    S.leaf_prims = leaf_prims;
    S.frame = frame;
    stats_t st = {0, 0, 0, 0, 0, 0, 0, 0};

    int pix = first_pixel + gid;
    int px = pix % frame->width, py = pix / frame->width;
    int nj = max(1, frame->jitter);
#ifdef RT_DOF
    int nf = max(1, frame->blur_rays);
#else
    int nf = 1;
#endif
    real3 sum = (real3)(0, 0, 0);
    for (int f = 0; f < nf; f++) {
        for (int j = 0; j < nj; j++) {
            int s = f * nj + j;
            rng_t rng = rng_make((uint)frame->seed, (uint)pix, (uint)s);
            real2 sub = camera_subpixel(frame, j, nj, &rng);
            real3 o, d;
            if (!camera_ray(frame, (real)px + sub.x, (real)py + sub.y, &rng, &o, &d)) {
                sum += ld3c(frame->background);
                continue;
            }
            sum += trace(&S, o, d, &rng, &st);
        }
    }
    real3 c = sum / (real)(nf * nj);
    out[gid] = (float4)((float)c.x, (float)c.y, (float)c.z, 0.0f);

    __global uint *row = stats + (size_t)gid * RT_STATS_PER_PIXEL;
    row[RT_STAT_RAYS] = st.rays;
    row[RT_STAT_SHADOW_RAYS] = st.shadow_rays;
    row[RT_STAT_NODE_VISITS] = st.visits;
    row[RT_STAT_PRIM_TESTS] = st.tests;
    row[RT_STAT_MAX_NODE_VISITS] = st.max_visits;
    row[RT_STAT_MAX_PRIM_TESTS] = st.max_tests;
    row[RT_STAT_STACK_OVERFLOW] = st.overflow;
    row[RT_STAT_LOOP_LIMIT] = st.loop_limit;
}
