#include "accel/accel.h"

#include <stdlib.h>
#include <string.h>

/* Until the octree and bounding-box builders land (issue 3), every kind is
 * one leaf holding all primitives: the kernel then tests each one. */
int rt_accel_build(const rt_bounds *bounds, int n, const rt_bounds *scene, rt_accel kind, int max_depth, int leaf_size,
                   rt_accel_tree *out)
{
    (void)bounds, (void)kind, (void)max_depth, (void)leaf_size;
    memset(out, 0, sizeof *out);
    out->nodes = calloc(1, sizeof(rt_node));
    out->leaf_prims = malloc(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (!out->nodes || !out->leaf_prims) {
        rt_accel_free(out);
        return -1;
    }
    memcpy(out->nodes[0].lo, scene->lo, sizeof scene->lo);
    memcpy(out->nodes[0].hi, scene->hi, sizeof scene->hi);
    out->nodes[0].first_child = -1;
    out->nodes[0].first_prim = 0;
    out->nodes[0].nprims = n;
    for (int i = 0; i < n; i++) out->leaf_prims[i] = i;
    out->nnodes = 1;
    out->nleaf_prims = n;
    out->stack_depth = 1;
    out->bytes = sizeof(rt_node) + sizeof(int) * (size_t)n;
    return 0;
}

void rt_accel_free(rt_accel_tree *t)
{
    free(t->nodes);
    free(t->leaf_prims);
    memset(t, 0, sizeof *t);
}
