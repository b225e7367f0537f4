/* Acceleration structures over the primitives' world bounds, flattened to
 * rt_node arrays that the kernels traverse iteratively (kernels/accel.cl). */
#ifndef RT_ACCEL_H
#define RT_ACCEL_H

#include <stddef.h>

#include "layout.h"

/* A primitive's world-space bounds. */
typedef struct rt_bounds {
    float lo[3], hi[3];
} rt_bounds;

/* The hierarchy kinds (--accel; auto: rt_accel_choose picks one). */
typedef enum rt_accel { RT_ACCEL_NONE = 0, RT_ACCEL_BBOX, RT_ACCEL_OCTREE, RT_ACCEL_AUTO } rt_accel;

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

/* --accel auto: the kind of least estimated cost for n primitive bounds
 * and about `rays` rays, each kind's cost (primitive tests a ray, the
 * build's share included) and the reason in words. */
typedef struct rt_accel_choice {
    rt_accel kind;
    double cost[3];
    char reason[256];
} rt_accel_choice;
void rt_accel_choose(const rt_bounds *bounds, int n, const rt_bounds *scene, double rays, rt_accel_choice *out);

/* Threads the builders use: n >= 1, or 0 (the default) for every online
 * core, at most RT_ACCEL_MAX_THREADS. The structures built do not depend on
 * it. Not to be changed while a build runs. */
#define RT_ACCEL_MAX_THREADS 64
void rt_accel_set_threads(int n);

#endif
