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
 * Work is O(references * depth): each level reads each reference once.
 *
 * The build works on the primitives in Morton order of their centres (a
 * copy of their bounds in that order), so a node's primitives lie close
 * together in memory and each level reads its bounds nearly in sequence,
 * not scattered over the whole array (at 1M primitives two thirds of the
 * time went to those cache misses). Nothing of the tree depends on the
 * order: each leaf's list is mapped back to the primitives' indices and
 * sorted, as a build in index order gives it. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "accel/build.h"
#include "util/aligned.h"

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

/* A node's list of primitives is a range of one shared array: of the
 * level being split (cur), of its children's level (next), or, once it is a
 * leaf, of the finished leaves' lists (leaves). One array a level instead of
 * a block a node: a million objects' build held 290 bytes an object, most of
 * it the allocator's. */
typedef struct onode {
    obox box; /* tight */
    size_t off; /* its list's first entry */
    int n;
    int depth;
    int first_child, nchildren;
} onode;

/* Bounds are sanitised (no NaN): plain comparisons, not libm's fmin. */
static inline double dmin(double a, double b) { return a < b ? a : b; }
static inline double dmax(double a, double b) { return a > b ? a : b; }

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
    const rt_bounds *bounds; /* in Morton order */
    const int *perm;         /* perm[i]: the index of the i-th of them */
    onode *nodes;
    int nnodes, cap;
    size_t refs, max_refs;
    int max_depth, leaf_size;
    int *cur, *next;    /* the lists of the level being split, of its children */
    size_t nnext;
    int *leaves;        /* the lists of the leaves so far */
    size_t nleaves, cap_leaves;
    int *out_prims;
    int nout;
} octree_builder;

/* The split a node would get, worked out from the node alone (rules 0 and
 * 1), so the nodes of one level are analysed in parallel; rule 2 and the
 * children's slots are then decided in node order, as a serial breadth-first
 * build would, so the tree does not depend on the thread count. A level is
 * analysed RT_OCT_BATCH nodes at a time (a plan is 470 bytes: a whole
 * level of a million objects' octree at once held 190 MB of them); what
 * the fill needs of a committed split is a fill_plan. */
#define RT_OCT_BATCH 16384
typedef struct split_plan {
    int split; /* rules 0 and 1 allow it */
    int count[8];
    obox tight[8];
    size_t sum;
    uint8_t *mask; /* the set of octants of each primitive of the node */
} split_plan;

typedef struct fill_plan {
    uint8_t *mask;   /* the split plan's, NULL: no split */
    uint8_t present; /* octants with a child (children in octant order from first_child) */
} fill_plan;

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

/* The passes over a node's primitives, a range [j0, j1) of its list at a
 * time: a node of RT_OCT_PAR_MIN primitives or more (the first levels,
 * which have too few nodes to share out) is cut into chunks on every core,
 * their results joined in chunk order (min and max keep the same one of
 * equal values either way, counts add), so the plan is the same. */
#define RT_OCT_PAR_MIN 65536
#define RT_OCT_PAR_CHUNK 16384

typedef struct pass_ctx {
    const octree_builder *B;
    const int *prims;
    obox box; /* the node's */
    /* pass 2 */
    int axes;
    double mid[3];
    obox cell[8];
    uint8_t valid, low_of[3], high_of[3];
    uint8_t *mask;
} pass_ctx;

typedef struct pass_out {
    obox sb;
    int count[8];
    obox tight[8];
    size_t sum;
} pass_out;

/* The box of the primitives' parts that do not cover the node's extent, on
 * each axis. Clipped to the node's box once at the end: the least of
 * max(lo_j, c) is max(least lo_j, c), bit for bit (equal values: both keep
 * c, or the same one of the lo_j, by the rules of dmin and dmax). */
static void pass_centre(const pass_ctx *P, int j0, int j1, pass_out *o)
{
    obox sb;
    box_empty(&sb);
    for (int j = j0; j < j1; j++) {
        const rt_bounds *b = &P->B->bounds[P->prims[j]];
        for (int k = 0; k < 3; k++)
            if (!((double)b->lo[k] <= P->box.lo[k] && (double)b->hi[k] >= P->box.hi[k])) {
                sb.lo[k] = dmin(sb.lo[k], (double)b->lo[k]);
                sb.hi[k] = dmax(sb.hi[k], (double)b->hi[k]);
            }
    }
    for (int k = 0; k < 3; k++)
        if (sb.lo[k] <= sb.hi[k]) /* some primitive, not the empty box */
            sb.lo[k] = dmax(sb.lo[k], P->box.lo[k]), sb.hi[k] = dmin(sb.hi[k], P->box.hi[k]);
    o->sb = sb;
}

/* octants of each primitive, child counts and tight boxes */
static void pass_octants(const pass_ctx *P, int j0, int j1, pass_out *out)
{
    int count[8] = {0};
    v4 tlo[8], thi[8]; /* each octant's primitives' box, in float (exact), clipped to its cell at the end */
    for (int o = 0; o < 8; o++) tlo[o] = v4_set1(FLT_MAX), thi[o] = v4_set1(-FLT_MAX);
    size_t sum = 0;
    for (int j = j0; j < j1; j++) {
        const rt_bounds *b = &P->B->bounds[P->prims[j]];
        unsigned m = P->valid;
        for (int k = 0; k < 3; k++)
            if ((P->axes >> k) & 1)
                m &= ((double)b->lo[k] <= P->mid[k] ? P->low_of[k] : 0u) |
                     ((double)b->hi[k] >= P->mid[k] ? P->high_of[k] : 0u);
        P->mask[j] = (uint8_t)m;
        v4 lo = v4_load(b->lo), hi = v4_load(b->hi);
        for (unsigned r = m; r; r &= r - 1) {
            int o = __builtin_ctz(r);
            count[o]++;
            sum++;
            tlo[o] = v4_min(tlo[o], lo), thi[o] = v4_max(thi[o], hi);
        }
    }
    /* as pass_centre: clipping the least lo (greatest hi) is the least of the clipped, bit for bit; the
     * float min and max keep the same one of equal values as dmin and dmax */
    for (int o = 0; o < 8; o++) {
        box_empty(&out->tight[o]);
        if (!count[o]) continue;
        float l[4], h[4];
        v4_store(l, tlo[o]);
        v4_store(h, thi[o]);
        for (int k = 0; k < 3; k++)
            out->tight[o].lo[k] = dmax((double)l[k], P->cell[o].lo[k]),
            out->tight[o].hi[k] = dmin((double)h[k], P->cell[o].hi[k]);
    }
    memcpy(out->count, count, sizeof count);
    out->sum = sum;
}

static void box_join(obox *acc, const obox *b)
{
    for (int k = 0; k < 3; k++) acc->lo[k] = dmin(acc->lo[k], b->lo[k]), acc->hi[k] = dmax(acc->hi[k], b->hi[k]);
}

typedef struct pass_job {
    const pass_ctx *P;
    int n, second;
    pass_out *out; /* one per chunk */
} pass_job;

static void pass_chunk(void *ctx, int c)
{
    pass_job *J = ctx;
    int j0 = c * RT_OCT_PAR_CHUNK, j1 = j0 + RT_OCT_PAR_CHUNK < J->n ? j0 + RT_OCT_PAR_CHUNK : J->n;
    (J->second ? pass_octants : pass_centre)(J->P, j0, j1, &J->out[c]);
}

/* One pass over the node's n primitives, on every core if par; *o joined. */
static int run_pass(const pass_ctx *P, int n, int second, int par, pass_out *o)
{
    if (!par) {
        (second ? pass_octants : pass_centre)(P, 0, n, o);
        return 0;
    }
    int nc = (n + RT_OCT_PAR_CHUNK - 1) / RT_OCT_PAR_CHUNK;
    pass_job J = {P, n, second, malloc(sizeof(pass_out) * (size_t)nc)};
    if (!J.out) return -1;
    rt_parallel_for(nc, pass_chunk, &J);
    *o = J.out[0];
    for (int c = 1; c < nc; c++) {
        box_join(&o->sb, &J.out[c].sb);
        for (int q = 0; second && q < 8; q++) {
            o->count[q] += J.out[c].count[q];
            box_join(&o->tight[q], &J.out[c].tight[q]);
        }
        o->sum += J.out[c].sum;
    }
    free(J.out);
    return 0;
}

/* Rules 0 and 1 for node nd (its passes on every core if par). Returns 0,
 * or -1 (memory). */
static int analyse(const octree_builder *B, const onode *ndp, split_plan *pl, int par)
{
    const onode nd = *ndp;
    pl->split = 0;
    pl->mask = NULL;
    if (nd.n <= B->leaf_size || nd.depth >= B->max_depth) return 0;
    /* the split point: the centre of the box, on each axis leaving out the
     * primitives that cover the box's whole extent along it (they go to both
     * sides of any plane, so they say nothing about where to cut) */
    pass_ctx P = {.B = B, .prims = B->cur + nd.off, .box = nd.box};
    pass_out po;
    if (run_pass(&P, nd.n, 0, par, &po)) return -1;
    obox sb = po.sb;
    double ext[3], emax = 0, *mid = P.mid;
    for (int k = 0; k < 3; k++) {
        ext[k] = sb.hi[k] > sb.lo[k] ? sb.hi[k] - sb.lo[k] : 0;
        emax = dmax(emax, ext[k]);
        mid[k] = 0.5 * (sb.lo[k] + sb.hi[k]);
    }
    if (!(emax > 0)) return 0;
    int axes = 0;
    for (int k = 0; k < 3; k++)
        if (ext[k] > 0 && ext[k] >= RT_OCT_MIN_AXIS_RATIO * emax) axes |= 1 << k;
    P.axes = axes;

    /* the child cells */
    for (int o = 0; o < 8; o++)
        for (int k = 0; k < 3; k++) {
            int split_k = (axes >> k) & 1, high = (o >> k) & 1;
            P.cell[o].lo[k] = split_k && high ? mid[k] : nd.box.lo[k];
            P.cell[o].hi[k] = split_k && !high ? mid[k] : nd.box.hi[k];
        }

    /* pass 2: octants of each primitive, child counts and tight boxes */
    P.mask = pl->mask = malloc((size_t)nd.n);
    if (!P.mask) return -1;
    /* octant sets: those on the low and on the high side of each cut axis
     * (octants with a bit set on an axis not cut do not exist) */
    P.valid = 0;
    for (int o = 0; o < 8; o++)
        if (!(o & ~axes)) P.valid |= (uint8_t)(1u << o);
    for (int k = 0; k < 3; k++) {
        P.low_of[k] = P.high_of[k] = 0;
        for (int o = 0; o < 8; o++) *((o >> k) & 1 ? &P.high_of[k] : &P.low_of[k]) |= (uint8_t)(1u << o);
    }
    if (run_pass(&P, nd.n, 1, par, &po)) return -1;
    int *count = pl->count;
    obox *tight = pl->tight;
    memcpy(count, po.count, sizeof po.count);
    memcpy(tight, po.tight, sizeof po.tight);

    /* rule 1: expected primitive tests must drop */
    int area = measure(&nd.box, 1) > 0;
    double whole = measure(&nd.box, area), after = 0;
    if (!(whole > 0)) return 0;
    for (int o = 0; o < 8; o++)
        if (count[o]) after += (double)count[o] * measure(&tight[o], area) / whole + RT_OCT_NODE_COST;
    if (!(after < (double)nd.n)) return 0;
    pl->sum = po.sum;
    pl->split = 1;
    return 0;
}

/* Rule 2 and the children's nodes of node i, in node order; a split hands
 * its mask to *fp. Returns 0 or -1. */
static int commit(octree_builder *B, int i, split_plan *pl, fill_plan *fp)
{
    onode nd = B->nodes[i];
    if (!pl->split) return 0;
    if (B->refs - (size_t)nd.n + pl->sum > B->max_refs) {
        pl->split = 0;
        return 0;
    }
    int first = B->nnodes, nch = 0;
    for (int o = 0; o < 8; o++) {
        if (!pl->count[o]) continue;
        onode c = {.box = pl->tight[o], .off = B->nnext, .n = 0, .depth = nd.depth + 1, .first_child = -1,
                   .nchildren = 0};
        if (push_node(B, &c)) return -1;
        B->nnext += (size_t)pl->count[o];
        fp->present |= (uint8_t)(1u << o);
        nch++;
    }
    onode *p = &B->nodes[i];
    p->first_child = first;
    p->nchildren = nch;
    B->refs = B->refs - (size_t)nd.n + pl->sum;
    fp->mask = pl->mask;
    pl->mask = NULL;
    return 0;
}

/* Pass 2: the children's lists of a committed split (children are distinct
 * per parent, so parents fill theirs in parallel). */
static void fill(octree_builder *B, int i, fill_plan *fp)
{
    onode *nd = &B->nodes[i];
    const int *prims = B->cur + nd->off;
    if (fp->mask) {
        onode *child[8] = {0}; /* each present octant's node: children in octant order from first_child */
        for (int o = 0, k = 0; o < 8; o++)
            if ((fp->present >> o) & 1) child[o] = &B->nodes[nd->first_child + k++];
        for (int j = 0; j < nd->n; j++)
            for (unsigned r = fp->mask[j]; r; r &= r - 1) {
                onode *c = child[__builtin_ctz(r)];
                B->next[c->off + (size_t)c->n++] = prims[j];
            }
    }
    free(fp->mask);
    fp->mask = NULL;
}

/* One breadth-first level: plans for the batch from node i0, fills for the
 * level from node f0. */
typedef struct level_job {
    octree_builder *B;
    split_plan *plans;
    fill_plan *fills;
    int i0, f0;
    int failed;
} level_job;

static void analyse_one(void *ctx, int k)
{
    level_job *J = ctx;
    const onode *nd = &J->B->nodes[J->i0 + k];
    if (nd->n >= RT_OCT_PAR_MIN) return; /* analysed before, on every core */
    if (analyse(J->B, nd, &J->plans[k], 0)) J->failed = 1; /* any thread: only ever set */
}

static void fill_one(void *ctx, int k)
{
    level_job *J = ctx;
    fill(J->B, J->f0 + k, &J->fills[k]);
}

/* Appends node i's list to the leaves' lists. Returns 0 or -1. */
static int keep_leaf(octree_builder *B, int i)
{
    onode *nd = &B->nodes[i];
    if (B->nleaves + (size_t)nd->n > B->cap_leaves) {
        size_t cap = B->cap_leaves ? 2 * B->cap_leaves : 4096;
        while (cap < B->nleaves + (size_t)nd->n) cap *= 2;
        int *p = realloc(B->leaves, sizeof(int) * cap);
        if (!p) return -1;
        B->leaves = p;
        B->cap_leaves = cap;
    }
    memcpy(B->leaves + B->nleaves, B->cur + nd->off, sizeof(int) * (size_t)nd->n);
    nd->off = B->nleaves;
    B->nleaves += (size_t)nd->n;
    return 0;
}

static int split_level(octree_builder *B, int i0, int i1)
{
    int n = i1 - i0, r = 0;
    level_job J = {.B = B, .f0 = i0};
    J.plans = malloc(sizeof *J.plans * (size_t)(n < RT_OCT_BATCH ? n : RT_OCT_BATCH)); /* analyse sets each */
    J.fills = calloc((size_t)n, sizeof *J.fills);
    if (!J.plans || !J.fills) r = -1;
    B->nnext = 0;
    for (int b0 = i0; b0 < i1 && r == 0; b0 += RT_OCT_BATCH) {
        int b1 = i1 - b0 > RT_OCT_BATCH ? b0 + RT_OCT_BATCH : i1;
        J.i0 = b0;
        for (int i = b0; i < b1; i++)
            if (B->nodes[i].n >= RT_OCT_PAR_MIN && analyse(B, &B->nodes[i], &J.plans[i - b0], 1)) J.failed = 1;
        rt_parallel_for(b1 - b0, analyse_one, &J);
        if (J.failed) r = -1;
        for (int i = b0; i < b1 && r == 0; i++) {
            r = commit(B, i, &J.plans[i - b0], &J.fills[i - i0]);
            if (r == 0 && !J.fills[i - i0].mask) r = keep_leaf(B, i);
        }
        for (int k = 0; k < b1 - b0; k++) {
            free(J.plans[k].mask);
            J.plans[k].mask = NULL;
        }
    }
    if (r == 0 && !(B->next = malloc(sizeof(int) * (B->nnext ? B->nnext : 1)))) r = -1;
    if (r == 0) rt_parallel_for(n, fill_one, &J);
    for (int k = 0; J.fills && k < n; k++) free(J.fills[k].mask);
    free(J.plans);
    free(J.fills);
    /* the children's lists become the level to split */
    free(B->cur);
    B->cur = B->next;
    B->next = NULL;
    return r;
}

/* Depth-first emission of the leaf references, so every subtree's
 * references are one contiguous range (see build.h); a node's off and n
 * become its range. Depth <= 20. */
static int int_order(const void *a, const void *b)
{
    int x = *(const int *)a, y = *(const int *)b;
    return (x > y) - (x < y);
}

/* The ranges, depth first: each leaf's (node, where its list is in leaves)
 * is noted in *todo; its list is written later, on every core (emit_leaves). */
typedef struct leaf_todo {
    int node;
    size_t from;
} leaf_todo;

static void emit(octree_builder *B, int i, leaf_todo *todo, int *ntodo)
{
    onode *nd = &B->nodes[i];
    int first = B->nout;
    if (nd->first_child < 0) {
        todo[(*ntodo)++] = (leaf_todo){i, nd->off};
        B->nout += nd->n;
    } else {
        for (int c = 0; c < nd->nchildren; c++) emit(B, nd->first_child + c, todo, ntodo);
    }
    nd->off = (size_t)first;
    nd->n = B->nout - first;
}

/* Each leaf's list mapped back to the primitives' indices and sorted, a
 * chunk of leaves on each core (the leaves' ranges are disjoint). */
#define RT_OCT_EMIT_CHUNK 1024
typedef struct emit_job {
    octree_builder *B;
    const leaf_todo *todo;
    int ntodo;
} emit_job;

static void emit_chunk(void *ctx, int c)
{
    emit_job *J = ctx;
    const octree_builder *B = J->B;
    int t1 = J->ntodo - c * RT_OCT_EMIT_CHUNK > RT_OCT_EMIT_CHUNK ? (c + 1) * RT_OCT_EMIT_CHUNK : J->ntodo;
    for (int t = c * RT_OCT_EMIT_CHUNK; t < t1; t++) {
        const onode *nd = &B->nodes[J->todo[t].node];
        int *o = B->out_prims + nd->off;
        const int *l = B->leaves + J->todo[t].from;
        for (int j = 0; j < nd->n; j++) o[j] = B->perm[l[j]];
        if (nd->n > 16) {
            qsort(o, (size_t)nd->n, sizeof *o, int_order);
        } else {
            for (int j = 1; j < nd->n; j++) {
                int v = o[j], k = j;
                for (; k > 0 && o[k - 1] > v; k--) o[k] = o[k - 1];
                o[k] = v;
            }
        }
    }
}

/* The nodes as rt_node, written over the builder's own array (rt_node i
 * ends before onode i + 1 begins, and onode i is read whole first), which
 * then shrinks: no second array of nodes beside the first. */
static rt_node *to_rt_nodes(octree_builder *B)
{
    _Static_assert(sizeof(rt_node) <= sizeof(onode), "rt_node fits over onode");
    for (int i = 0; i < B->nnodes; i++) {
        onode nd = B->nodes[i];
        rt_node o;
        memset(&o, 0, sizeof o);
        for (int k = 0; k < 3; k++) o.lo[k] = (float)nd.box.lo[k], o.hi[k] = (float)nd.box.hi[k];
        o.first_child = nd.first_child;
        o.nchildren = nd.nchildren;
        o.first_prim = (int)nd.off;
        o.nprims = nd.n;
        memcpy((char *)B->nodes + sizeof(rt_node) * (size_t)i, &o, sizeof o);
    }
    rt_node *out = realloc(B->nodes, sizeof(rt_node) * (size_t)(B->nnodes > 0 ? B->nnodes : 1));
    if (!out) out = (rt_node *)(void *)B->nodes; /* a shrink that failed: the array as it is */
    B->nodes = NULL;
    return out;
}

/* Morton order: 10 bits of each axis of the box centres in the bounds of
 * all centres, interleaved; sorted (radix, stable) with the index. */
static uint32_t spread10(uint32_t x)
{
    x &= 1023;
    x = (x | (x << 16)) & 0x030000FFu;
    x = (x | (x << 8)) & 0x0300F00Fu;
    x = (x | (x << 4)) & 0x030C30C3u;
    x = (x | (x << 2)) & 0x09249249u;
    return x;
}

typedef struct morton_job {
    const rt_bounds *raw, *scene;
    uint64_t *key;
    double lo[3], scale[3];
    int n;
} morton_job;

#define RT_OCT_CHUNK 16384

static void morton_chunk(void *ctx, int c)
{
    morton_job *J = ctx;
    int i1 = (c + 1) * RT_OCT_CHUNK < J->n ? (c + 1) * RT_OCT_CHUNK : J->n;
    for (int i = c * RT_OCT_CHUNK; i < i1; i++) {
        /* the raw bounds' centre: any order gives the tree, so the bounds
         * are sanitised once, in the gather (a NaN or infinite centre
         * takes an end of the range: q > 0 and q < 1023 are false for NaN) */
        const float *lo = J->raw[i].lo, *hi = J->raw[i].hi;
        uint32_t code = 0;
        for (int k = 0; k < 3; k++) {
            double q = (0.5 * ((double)lo[k] + hi[k]) - J->lo[k]) * J->scale[k];
            uint32_t v = q > 0 ? (q < 1023 ? (uint32_t)q : 1023u) : 0u;
            code |= spread10(v) << k;
        }
        J->key[i] = (uint64_t)code << 32 | (uint32_t)i;
    }
}

typedef struct gather_job {
    const rt_bounds *raw, *scene;
    rt_bounds *out;
    const int *perm;
    int n;
} gather_job;

static void gather_chunk(void *ctx, int c)
{
    gather_job *J = ctx;
    int i1 = (c + 1) * RT_OCT_CHUNK < J->n ? (c + 1) * RT_OCT_CHUNK : J->n;
    for (int i = c * RT_OCT_CHUNK; i < i1; i++) {
        if (i + 32 < i1) __builtin_prefetch(&J->raw[J->perm[i + 32]]); /* a scattered read: hide its miss */
        rt_bounds_sanitise(&J->raw[J->perm[i]], J->scene, J->out[i].lo, J->out[i].hi);
    }
}

typedef struct radix_job {
    const uint64_t *from;
    uint64_t *to;
    size_t *count; /* 1024 a chunk: its digits' counts, then where its keys of each digit go */
    int n, shift;
} radix_job;

static void radix_count(void *ctx, int c)
{
    radix_job *J = ctx;
    size_t *count = J->count + (size_t)c * 1024;
    memset(count, 0, sizeof *count * 1024);
    int i1 = (c + 1) * RT_OCT_CHUNK < J->n ? (c + 1) * RT_OCT_CHUNK : J->n;
    for (int i = c * RT_OCT_CHUNK; i < i1; i++) count[(J->from[i] >> J->shift) & 1023]++;
}

static void radix_scatter(void *ctx, int c)
{
    radix_job *J = ctx;
    size_t *at = J->count + (size_t)c * 1024;
    int i1 = (c + 1) * RT_OCT_CHUNK < J->n ? (c + 1) * RT_OCT_CHUNK : J->n;
    for (int i = c * RT_OCT_CHUNK; i < i1; i++) J->to[at[(J->from[i] >> J->shift) & 1023]++] = J->from[i];
}

/* The sanitised bounds in Morton order (*sorted) and the order (*perm). */
static int morton_order(const rt_bounds *raw, int n, const rt_bounds *scene, rt_bounds **sorted, int **perm)
{
    *sorted = NULL;
    *perm = NULL;
    size_t cnt = (size_t)(n > 0 ? n : 1);
    uint64_t *key = malloc(sizeof *key * cnt), *tmp = malloc(sizeof *tmp * cnt);
    int nchunks = (n + RT_OCT_CHUNK - 1) / RT_OCT_CHUNK;
    if (!key || !tmp) {
        free(key);
        free(tmp);
        return -1;
    }
    morton_job M = {.raw = raw, .scene = scene, .key = key, .n = n};
    for (int k = 0; k < 3; k++) { /* the scene's box stands in for the centres' (any box gives a valid order) */
        double lo = scene->lo[k], ext = (double)scene->hi[k] - lo;
        M.lo[k] = isfinite(lo) ? lo : 0;
        M.scale[k] = ext > 0 && isfinite(ext) ? 1024.0 / ext : 0;
    }
    rt_parallel_for(nchunks, morton_chunk, &M);
    /* LSD radix sort of the 30-bit codes, stable: each chunk's digits
     * counted and its keys scattered on every core, a chunk's keys of one
     * digit after those of the chunks before it */
    radix_job R = {.n = n, .count = malloc(sizeof *R.count * 1024 * (size_t)(nchunks > 0 ? nchunks : 1))};
    if (!R.count) {
        free(key);
        free(tmp);
        return -1;
    }
    for (R.shift = 32; R.shift < 62; R.shift += 10) {
        R.from = key, R.to = tmp;
        rt_parallel_for(nchunks, radix_count, &R);
        size_t sum = 0;
        for (int d = 0; d < 1024; d++)
            for (int c = 0; c < nchunks; c++) {
                size_t k = R.count[(size_t)c * 1024 + d];
                R.count[(size_t)c * 1024 + d] = sum;
                sum += k;
            }
        rt_parallel_for(nchunks, radix_scatter, &R);
        uint64_t *t = key;
        key = tmp;
        tmp = t;
    }
    free(R.count);
    free(tmp);
    int *p = malloc(sizeof *p * cnt);
    rt_bounds *s = p ? malloc(sizeof *s * (cnt + 1)) : NULL; /* one more: a four-float load of the last hi */
    if (!s) {
        free(p);
        free(key);
        return -1;
    }
    memset(&s[cnt], 0, sizeof *s);
    for (int i = 0; i < n; i++) p[i] = (int)(uint32_t)key[i];
    free(key);
    gather_job G = {raw, scene, s, p, n};
    rt_parallel_for(nchunks, gather_chunk, &G);
    *sorted = s;
    *perm = p;
    return 0;
}

/* The root's list (every primitive) and box, a chunk on each core. */
typedef struct root_job {
    const rt_bounds *bounds;
    int *cur;
    obox *box; /* one per chunk */
    int n;
} root_job;

static void root_chunk(void *ctx, int c)
{
    root_job *J = ctx;
    int j1 = (c + 1) * RT_OCT_CHUNK < J->n ? (c + 1) * RT_OCT_CHUNK : J->n;
    obox b;
    box_empty(&b);
    for (int j = c * RT_OCT_CHUNK; j < j1; j++) {
        J->cur[j] = j;
        for (int k = 0; k < 3; k++) b.lo[k] = dmin(b.lo[k], J->bounds[j].lo[k]), b.hi[k] = dmax(b.hi[k], J->bounds[j].hi[k]);
    }
    J->box[c] = b;
}

int rt_octree_build(const rt_bounds *raw, int n, const rt_bounds *scene, int max_depth, int leaf_size,
                    rt_accel_tree *out)
{
    rt_bounds *bounds;
    int *perm;
    if (morton_order(raw, n, scene, &bounds, &perm)) return -1;
    octree_builder B = {.bounds = bounds, .perm = perm, .max_depth = max_depth, .leaf_size = leaf_size};
    B.max_refs = (size_t)RT_OCT_REF_FACTOR * (size_t)n + 4096;
    onode root = {.off = 0, .n = n, .depth = 0, .first_child = -1, .nchildren = 0};
    B.cur = malloc(sizeof(int) * (size_t)n);
    int r = -1;
    if (!B.cur) goto done;
    int nchunks = (n + RT_OCT_CHUNK - 1) / RT_OCT_CHUNK;
    root_job R = {bounds, B.cur, malloc(sizeof(obox) * (size_t)(nchunks > 0 ? nchunks : 1)), n};
    if (!R.box) goto done;
    rt_parallel_for(nchunks, root_chunk, &R);
    box_empty(&root.box);
    for (int c = 0; c < nchunks; c++) box_join(&root.box, &R.box[c]); /* in chunk order: the serial loop's box */
    free(R.box);
    B.refs = (size_t)n;
    if (push_node(&B, &root)) goto done;
    /* breadth first: the budget of rule 2 is spent level by level */
    for (int i0 = 0; i0 < B.nnodes;) {
        int i1 = B.nnodes;
        if (split_level(&B, i0, i1)) goto done;
        i0 = i1;
    }
    free(B.cur); /* the last level's lists: none, every node there stayed a leaf */
    B.cur = NULL;

    out->leaf_prims = rt_alloc_aligned(sizeof(int) * (B.refs > 0 ? B.refs : 1));
    if (!out->leaf_prims) goto done;
    B.out_prims = out->leaf_prims;
    leaf_todo *todo = malloc(sizeof *todo * (size_t)(B.nnodes > 0 ? B.nnodes : 1));
    if (!todo) goto done;
    int ntodo = 0;
    emit(&B, 0, todo, &ntodo);
    emit_job E = {&B, todo, ntodo};
    rt_parallel_for((ntodo + RT_OCT_EMIT_CHUNK - 1) / RT_OCT_EMIT_CHUNK, emit_chunk, &E);
    free(todo);
    free(B.leaves);
    B.leaves = NULL;
    out->nnodes = B.nnodes;
    out->nodes = to_rt_nodes(&B); /* rt_accel_build aligns it, once the build's bounds are freed */
    out->nleaf_prims = B.nout;
    r = 0;
done:
    free(B.cur);
    free(B.next);
    free(B.leaves);
    free(B.nodes);
    free(bounds);
    free(perm);
    return r;
}
