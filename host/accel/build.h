/* Internal to host/accel: the builders behind rt_accel_build (accel.c).
 *
 * Each builder fills out->nodes / nnodes / leaf_prims / nleaf_prims, with
 * node 0 the root and every node's children stored contiguously at indices
 * greater than the node's own. Every node (interior ones too) gets
 * first_prim / nprims covering the leaf references of its whole subtree, which
 * lie contiguously in leaf_prims (references are emitted depth first): the
 * kernel's stack-overflow fallback tests a subtree linearly from that range.
 * accel.c then pads the boxes, computes depth and stack_depth and the byte
 * count, and times the build. Bounds given to the builders are sanitised
 * (lo <= hi, finite). Both return 0 or -1 (out of memory). */
#ifndef RT_ACCEL_BUILD_H
#define RT_ACCEL_BUILD_H

#include "accel/accel.h"

int rt_octree_build(const rt_bounds *bounds, int n, const rt_bounds *scene, int max_depth, int leaf_size,
                    rt_accel_tree *out);
int rt_bvh_build(const rt_bounds *bounds, int n, const rt_bounds *scene, int leaf_size, rt_accel_tree *out);

/* The thread count rt_accel_set_threads asked for (>= 1). */
int rt_accel_threads(void);

/* fn(ctx, i) for i in [0, n), on up to rt_accel_threads() threads (this
 * one among them), items handed out one at a time; returns when all are
 * done. fn must not depend on which thread or in what order items run. */
void rt_parallel_for(int n, void (*fn)(void *ctx, int i), void *ctx);

/* Deepest BVH level: bounds the kernel stack (one entry per level). */
#define RT_BVH_MAX_DEPTH 48

#endif
