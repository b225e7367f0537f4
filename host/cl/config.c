/* A kernel program's configuration as -D defines, and adaptive sampling's round
 * schedule. No OpenCL call: the fuzzers link it without a device. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>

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
