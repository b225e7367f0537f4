/* The global octree of the manual ("Ray Casting"), over every primitive's
 * world bounds, flattened to rt_node arrays.
 *
 * A node's box is tight: its cell clipped to the union of the bounds of the
 * primitives it holds. A node splits into up to 8 children at the centre of
 * that box while it holds more than leaf_size primitives and is shallower than
 * max_depth; a primitive goes into every child cell its bounds overlap (closed
 * intervals, so one touching the split plane goes to both sides). Children
 * that would be empty are not stored, so a node has 2 to 8 children, stored
 * contiguously; nodes are numbered breadth first.
 *
 * The centre is taken, on each axis, over the primitives that do not cover
 * the node's whole extent along that axis: a ground plane or a stadium wall
 * that spans the node lands in every child wherever the cut is, so it must
 * not hold the cut at its own scale; the cut goes through the middle of what
 * the planes can separate ("teapot in a stadium": the small cluster is
 * reached in a few levels instead of log2(stadium / teapot) halvings of
 * mostly empty space, which the depth limit would stop first).
 *
 * Bounded build (huge or degenerate inputs: a ground plane of two triangles
 * spanning everything, zero-size triangles, all objects at one point, 100k
 * copies of one sphere). Besides the depth and count thresholds, a node stays
 * a leaf when
 *  0. no axis has a cut: along every axis either every primitive covers the
 *     node's extent (copies of one sphere, coincident objects: each copy would
 *     go into every child) or the others span no length (all objects at one
 *     point, zero-size triangles there). Nothing can be separated;
 *  1. splitting would not lower the expected cost of a ray crossing the
 *     node: the sum over children of n_c * area(c) / area(node) (surface
 *     areas of the tight boxes: the chance that a ray through the node
 *     crosses the child) plus RT_OCT_NODE_COST per child box tested must be
 *     below n, the cost of testing the node's primitives (in primitive
 *     tests). When most primitives land in most children (large objects
 *     overlapping each other), each child is at least a quarter of the
 *     node's area, the sum is about twice n and the node stays a leaf: the
 *     rule that stops duplication into all children. For flat boxes (area 0)
 *     the sum of edge lengths stands in for the area;
 *  2. the total of references would exceed RT_OCT_REF_FACTOR * n + 4096:
 *     memory stays O(n) whatever the input (nodes <= 2 * references + 1,
 *     since no stored leaf is empty); nodes are split breadth first, so the
 *     budget is spent level by level, not on one corner;
 * and an axis along which the cut interval is shorter than
 * RT_OCT_MIN_AXIS_RATIO of the longest one is not cut (a flat scene becomes a
 * quadtree instead of copying every primitive to both sides of a plane it
 * lies in). Depth <= max_depth <= 20 by the options.
 * Work is O(references * depth): each level reads each reference once. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "accel/build.h"

#define RT_OCT_REF_FACTOR 8
#define RT_OCT_MIN_AXIS_RATIO 0.25
/* A child's slab test, in primitive tests: about one, now that both are lane
 * tests of a packet (kernels/packet.cl). Measured on camera rays (1280 x 960,
 * bench/embree_bench.py scenes, interleaved in one process): 1.0 against the
 * 0.5 of scalar tests gave 1.1-1.2x the rate on the 100k-sphere and
 * 100k-triangle scenes (half the nodes, three quarters of the references),
 * the same on 10k spheres, and lit renders with shadows and reflections as
 * fast or faster; 2.0 was no better. */
#define RT_OCT_NODE_COST 1.0

typedef struct obox {
    double lo[3], hi[3];
} obox;

typedef struct onode {
    obox box; /* tight */
    int *prims;
    int n;
    int depth;
    int first_child, nchildren;
} onode;

static double measure(const obox *b, int area)
{
    double e0 = b->hi[0] - b->lo[0], e1 = b->hi[1] - b->lo[1], e2 = b->hi[2] - b->lo[2];
    return area ? e0 * e1 + e1 * e2 + e2 * e0 : e0 + e1 + e2;
}

static void box_empty(obox *b)
{
    for (int k = 0; k < 3; k++) b->lo[k] = DBL_MAX, b->hi[k] = -DBL_MAX;
}

typedef struct octree_builder {
    const rt_bounds *bounds;
    onode *nodes;
    int nnodes, cap;
    size_t refs, max_refs;
    uint8_t *mask; /* scratch: the set of octants of each primitive of the node being split */
    int *out_prims;
    int nout;
} octree_builder;

static int push_node(octree_builder *B, const onode *nd)
{
    if (B->nnodes == B->cap) {
        int cap = B->cap ? 2 * B->cap : 64;
        onode *p = realloc(B->nodes, sizeof *p * (size_t)cap);
        if (!p) return -1;
        B->nodes = p;
        B->cap = cap;
    }
    B->nodes[B->nnodes++] = *nd;
    return 0;
}

/* Splits node i if the rules above allow it. Returns 0 or -1 (memory). */
static int split(octree_builder *B, int i, int max_depth, int leaf_size)
{
    onode nd = B->nodes[i];
    if (nd.n <= leaf_size || nd.depth >= max_depth) return 0;
    /* the split point: the centre of the box, on each axis leaving out the
     * primitives that cover the box's whole extent along it (they go to both
     * sides of any plane, so they say nothing about where to cut) */
    obox sb;
    box_empty(&sb);
    for (int j = 0; j < nd.n; j++) {
        const rt_bounds *b = &B->bounds[nd.prims[j]];
        for (int k = 0; k < 3; k++)
            if (!((double)b->lo[k] <= nd.box.lo[k] && (double)b->hi[k] >= nd.box.hi[k])) {
                sb.lo[k] = fmin(sb.lo[k], fmax((double)b->lo[k], nd.box.lo[k]));
                sb.hi[k] = fmax(sb.hi[k], fmin((double)b->hi[k], nd.box.hi[k]));
            }
    }
    double ext[3], emax = 0, mid[3];
    for (int k = 0; k < 3; k++) {
        ext[k] = sb.hi[k] > sb.lo[k] ? sb.hi[k] - sb.lo[k] : 0;
        emax = fmax(emax, ext[k]);
        mid[k] = 0.5 * (sb.lo[k] + sb.hi[k]);
    }
    if (!(emax > 0)) return 0;
    int axes = 0;
    for (int k = 0; k < 3; k++)
        if (ext[k] > 0 && ext[k] >= RT_OCT_MIN_AXIS_RATIO * emax) axes |= 1 << k;

    /* the child cells */
    obox cell[8];
    for (int o = 0; o < 8; o++)
        for (int k = 0; k < 3; k++) {
            int split_k = (axes >> k) & 1, high = (o >> k) & 1;
            cell[o].lo[k] = split_k && high ? mid[k] : nd.box.lo[k];
            cell[o].hi[k] = split_k && !high ? mid[k] : nd.box.hi[k];
        }

    /* pass 1: octants of each primitive, child counts and tight boxes */
    int count[8] = {0};
    obox tight[8];
    for (int o = 0; o < 8; o++) box_empty(&tight[o]);
    size_t sum = 0;
    for (int j = 0; j < nd.n; j++) {
        const rt_bounds *b = &B->bounds[nd.prims[j]];
        int side[3]; /* bit 0: low half, bit 1: high half */
        for (int k = 0; k < 3; k++)
            side[k] = ((axes >> k) & 1) ? ((double)b->lo[k] <= mid[k]) | (((double)b->hi[k] >= mid[k]) << 1) : 1;
        uint8_t m = 0;
        for (int o = 0; o < 8; o++) {
            if (o & ~axes) continue;
            int in = 1;
            for (int k = 0; k < 3 && in; k++)
                if ((axes >> k) & 1) in = (side[k] >> ((o >> k) & 1)) & 1;
            if (!in) continue;
            m |= (uint8_t)(1u << o);
            count[o]++;
            sum++;
            for (int k = 0; k < 3; k++) {
                double lo = fmax((double)b->lo[k], cell[o].lo[k]), hi = fmin((double)b->hi[k], cell[o].hi[k]);
                tight[o].lo[k] = fmin(tight[o].lo[k], lo);
                tight[o].hi[k] = fmax(tight[o].hi[k], hi);
            }
        }
        B->mask[j] = m;
    }

    /* rule 1: expected primitive tests must drop */
    int area = measure(&nd.box, 1) > 0;
    double whole = measure(&nd.box, area), after = 0;
    if (!(whole > 0)) return 0;
    for (int o = 0; o < 8; o++)
        if (count[o]) after += (double)count[o] * measure(&tight[o], area) / whole + RT_OCT_NODE_COST;
    if (!(after < (double)nd.n)) return 0;
    /* rule 2: the reference budget */
    if (B->refs - (size_t)nd.n + sum > B->max_refs) return 0;

    /* pass 2: the children's lists */
    int first = B->nnodes, nch = 0;
    for (int o = 0; o < 8; o++) {
        if (!count[o]) continue;
        onode c = {.box = tight[o], .n = 0, .depth = nd.depth + 1, .first_child = -1, .nchildren = 0};
        c.prims = malloc(sizeof(int) * (size_t)count[o]);
        if (!c.prims || push_node(B, &c)) {
            free(c.prims);
            return -1;
        }
        nch++;
    }
    int slot[8], s = first;
    for (int o = 0; o < 8; o++) slot[o] = count[o] ? s++ : -1;
    for (int j = 0; j < nd.n; j++)
        for (int o = 0; o < 8; o++)
            if (B->mask[j] >> o & 1) {
                onode *c = &B->nodes[slot[o]];
                c->prims[c->n++] = nd.prims[j];
            }
    onode *p = &B->nodes[i];
    free(p->prims);
    p->prims = NULL;
    p->first_child = first;
    p->nchildren = nch;
    B->refs = B->refs - (size_t)nd.n + sum;
    return 0;
}

/* Depth-first emission of the leaf references, so every subtree's
 * references are one contiguous range (see build.h). Depth <= 20. */
static void emit(octree_builder *B, rt_node *out, int i)
{
    onode *nd = &B->nodes[i];
    rt_node *r = &out[i];
    r->first_prim = B->nout;
    if (nd->first_child < 0) {
        memcpy(B->out_prims + B->nout, nd->prims, sizeof(int) * (size_t)nd->n);
        B->nout += nd->n;
        free(nd->prims);
        nd->prims = NULL;
    } else {
        for (int c = 0; c < nd->nchildren; c++) emit(B, out, nd->first_child + c);
    }
    r->nprims = B->nout - r->first_prim;
}

int rt_octree_build(const rt_bounds *bounds, int n, const rt_bounds *scene, int max_depth, int leaf_size,
                    rt_accel_tree *out)
{
    (void)scene;
    octree_builder B = {.bounds = bounds};
    B.max_refs = (size_t)RT_OCT_REF_FACTOR * (size_t)n + 4096;
    B.mask = malloc((size_t)n);
    onode root = {.n = n, .depth = 0, .first_child = -1, .nchildren = 0};
    root.prims = malloc(sizeof(int) * (size_t)n);
    int r = -1;
    if (!B.mask || !root.prims) {
        free(root.prims);
        goto done;
    }
    box_empty(&root.box);
    for (int j = 0; j < n; j++) {
        root.prims[j] = j;
        for (int k = 0; k < 3; k++) {
            root.box.lo[k] = fmin(root.box.lo[k], bounds[j].lo[k]);
            root.box.hi[k] = fmax(root.box.hi[k], bounds[j].hi[k]);
        }
    }
    B.refs = (size_t)n;
    if (push_node(&B, &root)) {
        free(root.prims);
        goto done;
    }
    /* breadth first: the budget of rule 2 is spent level by level */
    for (int i = 0; i < B.nnodes; i++)
        if (split(&B, i, max_depth, leaf_size)) goto done;

    out->nodes = calloc((size_t)B.nnodes, sizeof(rt_node));
    out->leaf_prims = malloc(sizeof(int) * (B.refs > 0 ? B.refs : 1));
    if (!out->nodes || !out->leaf_prims) goto done;
    B.out_prims = out->leaf_prims;
    for (int i = 0; i < B.nnodes; i++) {
        rt_node *o = &out->nodes[i];
        for (int k = 0; k < 3; k++) o->lo[k] = (float)B.nodes[i].box.lo[k], o->hi[k] = (float)B.nodes[i].box.hi[k];
        o->first_child = B.nodes[i].first_child;
        o->nchildren = B.nodes[i].nchildren;
    }
    emit(&B, out->nodes, 0);
    out->nnodes = B.nnodes;
    out->nleaf_prims = B.nout;
    r = 0;
done:
    for (int i = 0; i < B.nnodes; i++) free(B.nodes[i].prims);
    free(B.nodes);
    free(B.mask);
    return r;
}
