/* --accel auto: picks none, bbox or octree from a cost model of the build
 * and the traversal, in units of primitive tests (bench/auto_report.md has
 * the measurements it was fitted to). */
#include <math.h>
#include <stdio.h>

#include "accel/accel.h"

/* Surface area of a box, 0 for an empty or non-finite one. */
static double area(const rt_bounds *b)
{
    double d[3];
    for (int k = 0; k < 3; k++) {
        d[k] = (double)b->hi[k] - (double)b->lo[k];
        if (!(d[k] >= 0) || !isfinite(d[k])) return d[k] >= 0 ? HUGE_VAL : 0;
    }
    return 2 * (d[0] * d[1] + d[1] * d[2] + d[2] * d[0]);
}

/* Cost of a tree per ray: RT_AUTO_TREE_BASE + RT_AUTO_TREE_LEVEL a level of
 * a tree of n leaves of 4, plus the primitives whose boxes the ray pierces;
 * the octree adds its references' copies (a primitive larger than a cell is
 * in several, and tested in each the ray crosses). Build: seconds per
 * primitive per level, against RT_AUTO_TEST_S seconds a primitive test. */
#define RT_AUTO_TREE_BASE 6.0
#define RT_AUTO_TREE_LEVEL 1.5
#define RT_AUTO_BUILD_S 2e-7
#define RT_AUTO_TEST_S 2e-8

void rt_accel_choose(const rt_bounds *bounds, int n, const rt_bounds *scene, double rays, rt_accel_choice *out)
{
    double sa = area(scene), pierced = 0, large = 0;
    for (int i = 0; i < n; i++) {
        double a = area(&bounds[i]);
        double p = sa > 0 && isfinite(sa) ? a / sa : 1; /* the chance a ray through the scene pierces its box */
        if (!(p <= 1)) p = 1;
        pierced += p;
        if (p > 0.05) large += 1;
    }
    double levels = n > 4 ? log((double)n / 4) / log(8.0) + 1 : 1;
    double tree = RT_AUTO_TREE_BASE + RT_AUTO_TREE_LEVEL * levels + pierced;
    double build = RT_AUTO_BUILD_S * n * levels / RT_AUTO_TEST_S / (rays > 1 ? rays : 1); /* a ray's share */
    out->cost[RT_ACCEL_NONE] = n;
    out->cost[RT_ACCEL_BBOX] = tree + build;
    out->cost[RT_ACCEL_OCTREE] = tree + build + large; /* large primitives copied into many cells */
    rt_accel best = RT_ACCEL_NONE;
    for (int k = RT_ACCEL_BBOX; k <= RT_ACCEL_OCTREE; k++)
        if (out->cost[k] < out->cost[best]) best = (rt_accel)k;
    out->kind = best;
    snprintf(out->reason, sizeof out->reason,
             "%d objects, a ray pierces %.1f of their boxes, %.0f large: est. primitive tests a ray none %.1f, "
             "bbox %.1f, octree %.1f",
             n, pierced, large, out->cost[RT_ACCEL_NONE], out->cost[RT_ACCEL_BBOX], out->cost[RT_ACCEL_OCTREE]);
}
