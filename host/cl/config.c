/* A kernel program's configuration as -D defines, and adaptive sampling's round
 * schedule. No OpenCL call: the fuzzers link it without a device. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>

#include "accel/accel.h"
#include "cl/cl.h"
#include "cl/launch.h"

/* Define names of the RT_KF_* bits, in bit order. */
static const char *const feature_define[RT_KF_COUNT] = {
    "RT_HAS_SPHERE", "RT_HAS_TRIANGLE", "RT_HAS_BOX",     "RT_HAS_CYLINDER", "RT_HAS_CONE",
    "RT_HAS_TORUS",  "RT_HAS_CSG",      "RT_HAS_XFORM",   "RT_HAS_SPOT_LIGHT", "RT_HAS_TRANSMIT",
    "RT_JITTER",     "RT_SOFT_SHADOWS", "RT_DOF",         "RT_FISHEYE",      "RT_COLOR_SHADOWS",
    "RT_TEXTURE",    "RT_BUMP",         "RT_ALPHA",       "RT_CUTOUT",       "RT_PATTERN"};

static int add(char *buf, size_t n, size_t *len, const char *fmt, int v)
{
    char d[64];
    snprintf(d, sizeof d, fmt, v);
    int w = snprintf(buf + *len, n - *len, "%s-D%s", *len ? " " : "", d);
    if (w < 0 || (size_t)w >= n - *len) return -1;
    *len += (size_t)w;
    return 0;
}

int rt_cl_config_defines(const rt_kernel_config *c, char *buf, size_t n)
{
    static const char *const accel[] = {"RT_ACCEL_NONE", "RT_ACCEL_BBOX", "RT_ACCEL_OCTREE"};
    size_t len = 0;
    int r = 0;
    buf[0] = 0;
    if (c->generic) r |= add(buf, n, &len, "RT_GENERIC", 0);
    for (int k = 0; k < RT_KF_COUNT; k++)
        if (c->features & (1u << k)) r |= add(buf, n, &len, feature_define[k], 0);
    if (c->ray_stack > 0) r |= add(buf, n, &len, "RT_RAY_STACK=%d", c->ray_stack);
    if (c->accel < 0)
        r |= add(buf, n, &len, "RT_ACCEL_ANY", 0);
    else if (c->accel <= 2)
        r |= add(buf, n, &len, accel[c->accel], 0);
    if (c->node_stack > 0) r |= add(buf, n, &len, "RT_NODE_STACK=%d", c->node_stack);
    if (c->packet > 1) r |= add(buf, n, &len, "RT_PACKET=%d", c->packet);
    if (c->packet > 1 && c->generic) r |= add(buf, n, &len, "RT_PACKET_ANY", 0);
    if (c->double_precision) r |= add(buf, n, &len, "RT_DOUBLE", 0);
    return r;
}

/* Compile cost of each RT_KF_* feature's code, in bit order, in units of a
 * program of spheres alone without a hierarchy (1.0: 4.6 CPU seconds on
 * the 2-core development machine). From CPU seconds of specialised builds
 * from source (empty caches) on that machine: spheres alone 4.6 s;
 * scenes/primitives.ray's program (six shapes, transforms, recursion)
 * 8.1 s; glass.ray's (three shapes, transforms, transparency) 8.0 s; the
 * showcase's without a hierarchy (six shapes, CSG, spot lights,
 * transparency, texture and pattern maps) 12.9 s, with its bounding-box
 * tree and packets 24.0 s; spheres with a bounding-box tree 6.5 s, with
 * it and packets 12.9 s (an octree's: 13.7 s); spheres with -j and fisheye
 * 5.2 s. The features these builds do not separate get their share by
 * the size of their code. Estimates are good to about a fifth. */
static const double feature_weight[RT_KF_COUNT] = {
    0.00 /* sphere: in the unit */, 0.08 /* triangle */, 0.08 /* box */, 0.10 /* cylinder */, 0.10 /* cone */,
    0.16 /* torus */, 0.35 /* CSG */, 0.10 /* transforms */, 0.05 /* spot lights */, 0.35 /* transmission */,
    0.05 /* jitter */, 0.10 /* soft shadows */, 0.05 /* depth of field */, 0.05 /* fisheye */,
    0.10 /* colour shadows */, 0.10 /* texture maps */, 0.10 /* bump maps */, 0.05 /* transparency maps */,
    0.10 /* cut-outs */, 0.20 /* patterns */};

double rt_cl_config_weight(const rt_kernel_config *c)
{
    double w = 1.0;
    for (int k = 0; k < RT_KF_COUNT; k++)
        if (c->features & (1u << k)) w += feature_weight[k];
    if (c->ray_stack > 0) w += 0.15; /* the recursion's loop and stack */
    if (c->accel == RT_ACCEL_NONE) return w;
    /* a hierarchy: the traversal, and the packet code, which holds every
     * shape test again (the builds with a tree and packets: 1.34 w + 1.49) */
    int kinds = c->accel < 0 ? 2 : 1; /* the generic program's bbox and octree */
    return w * (c->packet > 1 ? 1.34 : 1.1) + kinds * (c->packet > 1 ? 1.49 : 0.4);
}

/* Adaptive sampling's schedule: rounds of 2 up to 4 samples (the minimum),
 * then of 4 up to 32, then four rounds an octave (8 from 32 to 64, 16 to
 * 128, ...): counts 2, 4, 8, 12, ..., 32, 40, 48, 56, 64, 80, ... Every
 * round is an aligned block of the pixel's sequences (kernels/rng.cl
 * rng_sequence), a power of two that divides the count it ends at; a pixel
 * that needs many samples takes few launches (21 rounds to 256 samples),
 * and stops at most a quarter past the count that would have sufficed. */
long rt_adaptive_round_size(long n)
{
    if (n < 4) return 2;
    long h = 1;
    while (2 * h <= n) h *= 2;
    return h / 4 > 4 ? h / 4 : 4;
}

long rt_adaptive_count(int r)
{
    long n = 0;
    for (int i = 0; i <= r; i++) n += rt_adaptive_round_size(n);
    return n;
}

int rt_adaptive_rounds(long n)
{
    int r = 0;
    for (long c = rt_adaptive_round_size(0); c <= n; c += rt_adaptive_round_size(c)) r++;
    return r;
}
