/* Acceleration structures over the primitives' world bounds, flattened to
 * rt_node arrays that the kernels traverse iteratively (kernels/accel.cl). */
#ifndef RT_ACCEL_H
#define RT_ACCEL_H

#include <stddef.h>

#include "api/options.h"
#include "layout.h"
#include "pack/pack.h"

typedef struct rt_accel_tree {
    rt_node *nodes;
    int nnodes;
    int *leaf_prims; /* primitive indices referenced by leaves */
    int nleaf_prims;
    int depth;       /* deepest level (root = 0) */
    int stack_depth; /* traversal stack entries the kernel needs (RT_NODE_STACK) */
    double build_seconds;
    size_t bytes;    /* nodes + leaf_prims */
} rt_accel_tree;

/* Builds `kind` over n primitive bounds. Returns 0, or -1 (out of memory). */
int rt_accel_build(const rt_bounds *bounds, int n, const rt_bounds *scene, rt_accel kind, int max_depth, int leaf_size,
                   rt_accel_tree *out);
void rt_accel_free(rt_accel_tree *t);

#endif
