/* A kernel program's configuration as -D defines. No OpenCL call: the
 * fuzzers link it without a device. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>

#include "cl/cl.h"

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
