/* `--accel bbox`: the manual's group bounding boxes as a bounding-box
 * hierarchy. The packed scene keeps no group structure (groups, macros and
 * rayfile instances are flattened into primitives with their transforms), so
 * the hierarchy is built over the primitives' world bounds instead of taken
 * from the file's groups: a binary BVH, split by the surface area heuristic
 * over RT_BVH_BINS bins of the centroids along the axis of their widest
 * spread. Every primitive is referenced exactly once. The binary tree is
 * then collapsed to RT_BVH_WIDTH (8) children a node (collapse below), the
 * width the traversal tests a node's children at (kernels/accel.cl, the
 * octree's 8): a ray or a packet visits a third as many nodes and fetches
 * and orders a node's children once. Measured on camera rays (1280 x 960,
 * interleaved runs): 1.3-1.4x the binary tree's rate on 100k triangles,
 * 1.0-1.1x on 100k spheres; 4 wide sits between.
 *
 * A node becomes a leaf when it holds at most leaf_size primitives, when all
 * centroids coincide (nothing separates them: copies of one sphere, all
 * objects at one point), or at depth RT_BVH_MAX_DEPTH (the traversal stack
 * takes at most RT_BVH_WIDTH - 1 entries a level, so this bounds it). If no
 * cut between bins leaves both sides non-empty, the node is split at the
 * median instead. Work is O(n log n) expected, O(n * RT_BVH_MAX_DEPTH) at
 * worst; memory is n references, two arrays of n + 1 items (28 bytes) and
 * their bins (a byte each) while building, and at most 2n - 1 nodes (fewer
 * after the collapse: the binary tree is freed). Node arrays are reserved
 * at their bound and only the nodes made are touched (untouched pages cost
 * no memory); the wide tree's array keeps that reservation. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "accel/build.h"
#include "util/aligned.h"

/* SAH bins: 32 gave 1.06x the camera-ray rate of 16 on the 100k-triangle soup
 * (interleaved runs); 64 no more */
#define RT_BVH_BINS 32
#define RT_BVH_WIDTH 8 /* children of a node after the collapse (at most RT_MAX_CHILDREN, kernels/accel.cl) */

typedef struct fbox {
    float lo[3], hi[3];
} fbox;

/* A primitive as the builder moves it: its sanitised bounds and index (its
 * centroid is 0.5 lo + 0.5 hi, computed where needed). A node's items are a
 * range of one of two arrays; splitting it copies them, partitioned and in
 * order, to the same range of the other array, and bins them for the
 * children on the way (one pass over a node's items a level, sequential
 * reads and writes, no data-dependent branch). */
typedef struct item {
    float lo[3];
    int id;
    float hi[3];
} item; /* 28 bytes; a four-float load of hi reads the next item's first float (the arrays have one item more) */

/* A node's SAH bins: count, bounds and centroid bounds of each, and the
 * set of bins used (a small node's SAH and its reset visit those alone). */
typedef struct bins {
    uint32_t used;
    int cnt[RT_BVH_BINS];
    v4 lo[RT_BVH_BINS], hi[RT_BVH_BINS], clo[RT_BVH_BINS], chi[RT_BVH_BINS];
} bins;

/* Where a node's items fall in its bins: along axis, from c0, scale bins a unit. */
typedef struct binning {
    int axis;
    float c0, scale;
} binning;

typedef struct bvh_task {
    int node, begin, end, depth, buf;
    fbox box, cb;
    bins bn; /* the task's root's bins, filled by its parent */
} bvh_task;

/* The children's bins of a node at depth d: pool[2 (d + 1)] and the next,
 * kept empty between uses (bins_reset) so a node costs what it holds. */
#define RT_BVH_POOL (2 * (RT_BVH_MAX_DEPTH + 2))

typedef struct bvh_builder {
    item *items[2];
    uint8_t *bin[2]; /* each item's bin in its node's bins, beside items[] */
    bins *pool;
    int *refs; /* a leaf's range of item ids is written here */
    rt_node *nodes;
    int nnodes, cap;
    int base;  /* the index of nodes[0] in the whole tree's array: a subtree task's nodes are a span of it */
    int fixed; /* nodes is such a span: it cannot grow */
    int leaf_size;
    /* top-level builder: subtrees at RT_BVH_TASK_DEPTH are left as tasks */
    int spawn;
    bvh_task *tasks;
    int ntasks, cap_tasks;
} bvh_builder;

/* Subtrees at this depth (up to 2^depth of them) are built as separate
 * tasks on the worker threads and joined in task order, so the tree is the
 * same whatever the number of threads; nodes with fewer primitives than
 * RT_BVH_TASK_MIN are built where they are met. */
#define RT_BVH_TASK_DEPTH 4
#define RT_BVH_TASK_MIN 1024

/* Inputs are sanitised (no NaN): plain comparisons, not libm's fminf. */
static inline float minf(float a, float b) { return a < b ? a : b; }
static inline float maxf(float a, float b) { return a > b ? a : b; }

static void fbox_empty(fbox *b)
{
    for (int k = 0; k < 3; k++) b->lo[k] = FLT_MAX, b->hi[k] = -FLT_MAX;
}

static inline void fbox_grow(fbox *b, const float lo[3], const float hi[3])
{
    for (int k = 0; k < 3; k++) b->lo[k] = minf(b->lo[k], lo[k]), b->hi[k] = maxf(b->hi[k], hi[k]);
}

/* area of the box lo, hi (their first three lanes), in double as area() */
static inline double area_v4(v4 lo, v4 hi)
{
    float l[4], h[4];
    v4_store(l, lo);
    v4_store(h, hi);
    double e0 = (double)h[0] - l[0], e1 = (double)h[1] - l[1], e2 = (double)h[2] - l[2];
    if (e0 < 0) return 0; /* empty */
    return e0 * e1 + e1 * e2 + e2 * e0;
}

static inline void fbox_of_v4(fbox *b, v4 lo, v4 hi)
{
    float l[4], h[4];
    v4_store(l, lo);
    v4_store(h, hi);
    memcpy(b->lo, l, sizeof b->lo);
    memcpy(b->hi, h, sizeof b->hi);
}

static double area(const fbox *b)
{
    double e0 = (double)b->hi[0] - b->lo[0], e1 = (double)b->hi[1] - b->lo[1], e2 = (double)b->hi[2] - b->lo[2];
    if (e0 < 0) return 0; /* empty */
    return e0 * e1 + e1 * e2 + e2 * e0;
}

/* Room for cap nodes: a binary tree over n items has at most 2n - 1, and
 * reserving that (untouched pages cost no memory) spares the copies of a
 * growing array. */
static int reserve_nodes(bvh_builder *B, int cap)
{
    B->nodes = rt_alloc_aligned(sizeof *B->nodes * (size_t)(cap > 1 ? cap : 1)); /* the output needs no realign */
    B->cap = B->nodes ? (cap > 1 ? cap : 1) : 0;
    return B->nodes ? 0 : -1;
}

static int new_nodes(bvh_builder *B, int count)
{
    if (B->nnodes + count > B->cap) {
        if (B->fixed) return -1; /* a span holds its bound: not reached */
        int cap = B->cap ? 2 * B->cap : 64;
        while (cap < B->nnodes + count) cap *= 2;
        rt_node *p = realloc(B->nodes, sizeof *p * (size_t)cap);
        if (!p) return -1;
        B->nodes = p;
        B->cap = cap;
    }
    int first = B->nnodes;
    B->nnodes += count;
    memset(B->nodes + first, 0, sizeof(rt_node) * (size_t)count);
    return first;
}

static inline float centre_of(const item *it, int axis) { return 0.5f * it->lo[axis] + 0.5f * it->hi[axis]; }

/* Reorders a[begin, end) so that a[k] has the k-th smallest centroid along
 * axis, smaller ones before it and larger ones after (quickselect). */
static void select_kth(item *a, int begin, int end, int k, int axis)
{
    while (end - begin > 1) {
        float pivot = centre_of(&a[begin + (end - begin) / 2], axis);
        int i = begin, j = end - 1;
        while (i <= j) {
            while (centre_of(&a[i], axis) < pivot) i++;
            while (centre_of(&a[j], axis) > pivot) j--;
            if (i <= j) {
                item t = a[i];
                a[i++] = a[j];
                a[j--] = t;
            }
        }
        if (k <= j)
            end = j + 1;
        else if (k >= i)
            begin = i;
        else
            return;
    }
}

static inline int bin_at(float c, float c0, float scale)
{
    int bin = (int)((c - c0) * scale);
    return bin >= RT_BVH_BINS ? RT_BVH_BINS - 1 : bin < 0 ? 0 : bin;
}

static inline void bin_reset(bins *bn, int i)
{
    v4 lo = v4_set1(FLT_MAX), hi = v4_set1(-FLT_MAX);
    bn->cnt[i] = 0, bn->lo[i] = bn->clo[i] = lo, bn->hi[i] = bn->chi[i] = hi;
}

static void bins_empty(bins *bn)
{
    for (int i = 0; i < RT_BVH_BINS; i++) bin_reset(bn, i);
    bn->used = 0;
}

static void bins_reset(bins *bn)
{
    for (uint32_t u = bn->used; u; u &= u - 1) bin_reset(bn, __builtin_ctz(u));
    bn->used = 0;
}

/* Adds an item to bin `bin`; the caller marks it in used (kept in a
 * register over a pass, not a word in memory updated an item). */
static inline void bins_add_v(bins *bn, int bin, v4 lo, v4 hi, v4 c)
{
    bn->cnt[bin]++;
    bn->lo[bin] = v4_min(bn->lo[bin], lo);
    bn->hi[bin] = v4_max(bn->hi[bin], hi);
    bn->clo[bin] = v4_min(bn->clo[bin], c);
    bn->chi[bin] = v4_max(bn->chi[bin], c);
}

/* Lane k of a (its centroid along axis k: the same float as centre_of). */
static inline float v4_lane(v4 a, int k)
{
    float f[4];
    v4_store(f, a);
    return f[k];
}

/* dst += src (src's bins joined into dst's): counts add; min and max keep
 * the later one of equal values (+0 and -0), as bins_add_v does item by item,
 * so bins joined in item order are bit for bit those of one pass. */
static void bins_merge(bins *dst, const bins *src)
{
    for (uint32_t u = src->used; u; u &= u - 1) {
        int i = __builtin_ctz(u);
        dst->cnt[i] += src->cnt[i];
        dst->lo[i] = v4_min(dst->lo[i], src->lo[i]);
        dst->hi[i] = v4_max(dst->hi[i], src->hi[i]);
        dst->clo[i] = v4_min(dst->clo[i], src->clo[i]);
        dst->chi[i] = v4_max(dst->chi[i], src->chi[i]);
    }
    dst->used |= src->used;
}

static void bounds_of(const item *it, int begin, int end, fbox *box, fbox *cb)
{
    v4 lo = v4_set1(FLT_MAX), hi = v4_set1(-FLT_MAX), clo = lo, chi = hi; /* fbox_grow's rule, four floats */
    for (int j = begin; j < end; j++) {
        v4 l = v4_load(it[j].lo), h = v4_load(it[j].hi), c = v4_centre(l, h);
        lo = v4_min(lo, l), hi = v4_max(hi, h), clo = v4_min(clo, c), chi = v4_max(chi, c);
    }
    fbox_of_v4(box, lo, hi);
    fbox_of_v4(cb, clo, chi);
}

/* The node of n items with centroid bounds cb at depth stays a leaf. Else
 * *bg is where its items fall in its bins. */
static int is_leaf(const bvh_builder *B, int n, int depth, const fbox *cb, binning *bg)
{
    int axis = 0;
    for (int k = 1; k < 3; k++)
        if (cb->hi[k] - cb->lo[k] > cb->hi[axis] - cb->lo[axis]) axis = k;
    float ext = cb->hi[axis] - cb->lo[axis];
    bg->axis = axis;
    bg->c0 = cb->lo[axis];
    bg->scale = ext > 0 ? (float)(RT_BVH_BINS / (double)ext) : 0;
    return n <= B->leaf_size || depth >= RT_BVH_MAX_DEPTH || !(ext > 0);
}

/* Bins items[j0, j1) of a node by g into bn, each item's bin into bin[j]. */
static inline void bin_items(const item *it, uint8_t *bin, int j0, int j1, const binning *g, bins *bn)
{
    uint32_t used = bn->used;
    for (int j = j0; j < j1; j++) {
        v4 lo = v4_load(it[j].lo), hi = v4_load(it[j].hi), c = v4_centre(lo, hi);
        int b = bin_at(v4_lane(c, g->axis), g->c0, g->scale);
        bin[j] = (uint8_t)b;
        used |= 1u << b;
        bins_add_v(bn, b, lo, hi, c);
    }
    bn->used = used;
}

/* Copies src[j0, j1) to dst, those of bins below split from at[0] on and
 * the others from at[1] on, in order, binning each for its child (kg, into
 * kb[0] or kb[1]; its bin beside it in dbin). */
static inline void split_items(const item *src, const uint8_t *sbin, item *dst, uint8_t *dbin, int j0, int j1,
                               int split, const binning kg[2], int at[2], bins kb[2])
{
    /* write positions and used sets in registers, not at[right]++ through memory */
    int l = at[0], r = at[1];
    uint32_t ul = kb[0].used, ur = kb[1].used;
    for (int j = j0; j < j1; j++) {
        const item *it = &src[j];
        int right = sbin[j] >= split;
        const binning *g = &kg[right]; /* a leaf child's scale is 0: its bins are filled and unused */
        v4 lo = v4_load(it->lo), hi = v4_load(it->hi), c = v4_centre(lo, hi);
        int b = bin_at(v4_lane(c, g->axis), g->c0, g->scale);
        int to = right ? r : l;
        uint32_t bit = 1u << b, rmask = 0u - (uint32_t)right;
        r += right, l += !right;
        ur |= bit & rmask, ul |= bit & ~rmask;
        dst[to] = *it;
        dbin[to] = (uint8_t)b;
        bins_add_v(&kb[right], b, lo, hi, c);
    }
    at[0] = l, at[1] = r;
    kb[0].used = ul, kb[1].used = ur;
}

/* The first levels' large nodes are binned and split on every core: their
 * items in chunks of RT_BVH_PAR_CHUNK, each chunk binned into bins of its
 * own and copied to offsets counted beforehand, the chunks' bins joined in
 * chunk order (bins_merge), which gives what one pass gives whatever the
 * thread count. Smaller nodes, and those of the subtree tasks (which run in
 * parallel already), take one pass; so does every node when
 * rt_bvh_par_min (build.h) is raised past n. */
#define RT_BVH_PAR_CHUNK 4096
int rt_bvh_par_min = 2 * RT_BVH_PAR_CHUNK;

typedef struct pass_job {
    const item *src;
    item *dst;
    const uint8_t *sbin;
    uint8_t *dbin;
    int begin, end;
    int split;    /* first bin of the right child (a split) */
    binning g[2]; /* the children's binnings; binning alone: g[0], the node's */
    int *at;      /* a split, per chunk: where its left and right items go */
    bins *kb;     /* per chunk: its bins (two for a split) */
} pass_job;

static inline void chunk_range(const pass_job *J, int c, int *j0, int *j1)
{
    *j0 = J->begin + c * RT_BVH_PAR_CHUNK;
    *j1 = J->end - *j0 > RT_BVH_PAR_CHUNK ? *j0 + RT_BVH_PAR_CHUNK : J->end;
}

static void bin_chunk(void *ctx, int c)
{
    const pass_job *J = ctx;
    int j0, j1;
    chunk_range(J, c, &j0, &j1);
    bins_empty(&J->kb[c]);
    bin_items(J->src, J->dbin, j0, j1, &J->g[0], &J->kb[c]);
}

static void count_chunk(void *ctx, int c)
{
    const pass_job *J = ctx;
    int j0, j1, r = 0;
    chunk_range(J, c, &j0, &j1);
    for (int j = j0; j < j1; j++) r += J->sbin[j] >= J->split;
    J->at[2 * c + 1] = r;
}

static void split_chunk(void *ctx, int c)
{
    const pass_job *J = ctx;
    int j0, j1;
    chunk_range(J, c, &j0, &j1);
    bins *kb = &J->kb[2 * c];
    bins_empty(&kb[0]);
    bins_empty(&kb[1]);
    split_items(J->src, J->sbin, J->dst, J->dbin, j0, j1, J->split, J->g, &J->at[2 * c], kb);
}

/* bin_items over [begin, end) in chunks on every core (bin: the node's own). */
static int bin_par(const item *src, uint8_t *bin, int begin, int end, const binning *g, bins *bn)
{
    int nchunks = (end - begin + RT_BVH_PAR_CHUNK - 1) / RT_BVH_PAR_CHUNK;
    pass_job J = {.src = src, .dbin = bin, .begin = begin, .end = end, .g = {*g}};
    J.kb = malloc(sizeof *J.kb * (size_t)nchunks);
    if (!J.kb) return -1;
    rt_parallel_for(nchunks, bin_chunk, &J);
    for (int c = 0; c < nchunks; c++) bins_merge(bn, &J.kb[c]);
    free(J.kb);
    return 0;
}

/* split_items over [begin, end) (mid: the right child's first item) in
 * chunks on every core. */
static int split_par(const item *src, const uint8_t *sbin, item *dst, uint8_t *dbin, int begin, int mid, int end,
                     int split, const binning kg[2], bins kb[2])
{
    int nchunks = (end - begin + RT_BVH_PAR_CHUNK - 1) / RT_BVH_PAR_CHUNK;
    pass_job J = {src, dst, sbin, dbin, begin, end, split, {kg[0], kg[1]}, NULL, NULL};
    J.at = malloc(sizeof *J.at * 2 * (size_t)nchunks);
    J.kb = malloc(sizeof *J.kb * 2 * (size_t)nchunks);
    if (!J.at || !J.kb) {
        free(J.at);
        free(J.kb);
        return -1;
    }
    rt_parallel_for(nchunks, count_chunk, &J);
    int at[2] = {begin, mid};
    for (int c = 0; c < nchunks; c++) {
        int j0, j1;
        chunk_range(&J, c, &j0, &j1);
        int right = J.at[2 * c + 1];
        J.at[2 * c] = at[0], J.at[2 * c + 1] = at[1];
        at[0] += j1 - j0 - right, at[1] += right;
    }
    rt_parallel_for(nchunks, split_chunk, &J);
    for (int c = 0; c < nchunks; c++) bins_merge(&kb[0], &J.kb[2 * c]), bins_merge(&kb[1], &J.kb[2 * c + 1]);
    free(J.at);
    free(J.kb);
    return 0;
}

/* Builds the subtree of node `ni` over items[buf][begin, end), whose bounds
 * are box and whose centroids' bounds are cb (the parent's bins give both);
 * bn: its bins if the parent filled them (and bin[buf] each item's), else
 * NULL. */
static int build(bvh_builder *B, int ni, int begin, int end, int depth, int buf, const fbox *box, const fbox *cb,
                 const bins *bn)
{
    int n = end - begin;
    item *src = B->items[buf], *dst = B->items[buf ^ 1];
    uint8_t *sbin = B->bin[buf], *dbin = B->bin[buf ^ 1];
    rt_node *nd = &B->nodes[ni];
    memcpy(nd->lo, box->lo, sizeof box->lo);
    memcpy(nd->hi, box->hi, sizeof box->hi);
    nd->first_prim = begin; /* references are the items' order: each subtree a contiguous range */
    nd->nprims = n;
    nd->first_child = -1;
    nd->nchildren = 0;
    binning bg;
    if (is_leaf(B, n, depth, cb, &bg)) {
        for (int j = begin; j < end; j++) B->refs[j] = src[j].id;
        return 0;
    }
    bins *own = NULL;
    if (!bn) {
        own = malloc(sizeof *own);
        if (!own) return -1;
        bins_empty(own);
        if (B->spawn && n >= rt_bvh_par_min) {
            if (bin_par(src, sbin, begin, end, &bg, own)) {
                free(own);
                return -1;
            }
        } else
            bin_items(src, sbin, begin, end, &bg, own);
        bn = own;
    }
    if (B->spawn && depth == RT_BVH_TASK_DEPTH && n >= RT_BVH_TASK_MIN) {
        if (B->ntasks == B->cap_tasks) {
            int cap = B->cap_tasks ? 2 * B->cap_tasks : 16;
            bvh_task *t = realloc(B->tasks, sizeof *t * (size_t)cap);
            if (!t) {
                free(own);
                return -1;
            }
            B->tasks = t;
            B->cap_tasks = cap;
        }
        B->tasks[B->ntasks++] = (bvh_task){ni, begin, end, depth, buf, *box, *cb, *bn};
        free(own);
        return 0;
    }

    /* binned SAH over the bins used: an empty bin changes neither side's
     * box nor count, so a cut just after one costs what the cut before it
     * did and never wins (the first of equal costs is taken) */
    int occ[RT_BVH_BINS], nocc = 0; /* the used bins, in bin order */
    for (uint32_t u = bn->used; u; u &= u - 1) occ[nocc++] = __builtin_ctz(u);
    double right_area[RT_BVH_BINS]; /* of the used bins after the k-th */
    int right_cnt[RT_BVH_BINS];
    const v4 vmax = v4_set1(FLT_MAX), vmin = v4_set1(-FLT_MAX);
    v4 alo = vmax, ahi = vmin; /* a side's box, grown bin by bin as fbox_grow does */
    int c = 0;
    for (int k = nocc - 1; k > 0; k--) {
        int i = occ[k];
        alo = v4_min(alo, bn->lo[i]), ahi = v4_max(ahi, bn->hi[i]);
        c += bn->cnt[i];
        right_area[k - 1] = area_v4(alo, ahi);
        right_cnt[k - 1] = c;
    }
    alo = vmax, ahi = vmin;
    c = 0;
    double best = DBL_MAX;
    int best_k = -1, nleft = 0;
    for (int k = 0; k + 1 < nocc; k++) { /* left = used bins [0, k] */
        int i = occ[k];
        alo = v4_min(alo, bn->lo[i]), ahi = v4_max(ahi, bn->hi[i]);
        c += bn->cnt[i];
        double cost = area_v4(alo, ahi) * c + right_area[k] * right_cnt[k];
        if (cost < best) best = cost, best_k = k, nleft = c;
    }
    int best_split = best_k >= 0 ? occ[best_k] + 1 : -1; /* the first bin on the right */
    fbox lb, lc, rb, rc; /* the children's bounds: from the bins, or counted again after a median split */
    if (best_split > 0) {
        v4 b[2][4] = {{vmax, vmin, vmax, vmin}, {vmax, vmin, vmax, vmin}}; /* box and centroid box a side */
        for (int k = 0; k < nocc; k++) {
            int i = occ[k];
            v4 *d = b[k > best_k];
            d[0] = v4_min(d[0], bn->lo[i]), d[1] = v4_max(d[1], bn->hi[i]);
            d[2] = v4_min(d[2], bn->clo[i]), d[3] = v4_max(d[3], bn->chi[i]);
        }
        fbox_of_v4(&lb, b[0][0], b[0][1]), fbox_of_v4(&lc, b[0][2], b[0][3]);
        fbox_of_v4(&rb, b[1][0], b[1][1]), fbox_of_v4(&rc, b[1][2], b[1][3]);
    }
    free(own);
    own = NULL;
    bn = NULL;
    int mid = begin + nleft;
    bins *kb = NULL; /* the children's bins, filled as the items are copied */
    int kleaf[2] = {1, 1};
    if (best_split <= 0) { /* nothing separates the bins: the median */
        mid = begin + n / 2;
        select_kth(src, begin, end, mid, bg.axis);
        bounds_of(src, begin, mid, &lb, &lc);
        bounds_of(src, mid, end, &rb, &rc);
        memcpy(dst + begin, src + begin, sizeof *src * (size_t)n);
    } else {
        binning kg[2];
        kleaf[0] = is_leaf(B, nleft, depth + 1, &lc, &kg[0]);
        kleaf[1] = is_leaf(B, n - nleft, depth + 1, &rc, &kg[1]);
        kb = &B->pool[2 * (depth + 1)];
        if (B->spawn && n >= rt_bvh_par_min) {
            if (split_par(src, sbin, dst, dbin, begin, mid, end, best_split, kg, kb)) return -1;
        } else {
            int at[2] = {begin, mid};
            split_items(src, sbin, dst, dbin, begin, end, best_split, kg, at, kb);
        }
    }
    int first = new_nodes(B, 2);
    int r = first < 0 ? -1 : 0;
    if (r == 0) {
        nd = &B->nodes[ni]; /* new_nodes may move the array */
        nd->first_child = B->base + first;
        nd->nchildren = 2;
        r = build(B, first, begin, mid, depth + 1, buf ^ 1, &lb, &lc, kb && !kleaf[0] ? &kb[0] : NULL);
    }
    if (r == 0) r = build(B, first + 1, mid, end, depth + 1, buf ^ 1, &rb, &rc, kb && !kleaf[1] ? &kb[1] : NULL);
    if (kb) bins_reset(&kb[0]), bins_reset(&kb[1]);
    return r;
}

/* An empty pool of children's bins. */
static bins *new_pool(void)
{
    bins *p = malloc(sizeof *p * RT_BVH_POOL);
    if (p)
        for (int i = 0; i < RT_BVH_POOL; i++) bins_empty(&p[i]);
    return p;
}

/* ---- the subtrees on worker threads ---- */

typedef struct task_pool {
    const bvh_builder *top;
    const int *order; /* the tasks, largest first (the last ones to finish are then small) */
    const int *base;  /* each task's span of the top's nodes */
    bvh_builder *local; /* one per task: its subtree, local node 0 its root */
    unsigned char *failed; /* one per task: out of memory */
} task_pool;

static void build_task(void *ctx, int k)
{
    task_pool *P = ctx;
    int t = P->order[k];
    const bvh_task *task = &P->top->tasks[t];
    bvh_builder *L = &P->local[t];
    L->items[0] = P->top->items[0];
    L->items[1] = P->top->items[1];
    L->bin[0] = P->top->bin[0];
    L->bin[1] = P->top->bin[1];
    L->pool = new_pool();
    L->refs = P->top->refs;
    L->leaf_size = P->top->leaf_size;
    L->nodes = P->top->nodes + P->base[t]; /* its span: 2 n - 1 nodes, the most a subtree of n items has */
    L->cap = 2 * (task->end - task->begin) - 1;
    L->base = P->base[t];
    L->fixed = 1;
    P->failed[t] = !L->pool || new_nodes(L, 1) < 0 ||
                   build(L, 0, task->begin, task->end, task->depth, task->buf, &task->box, &task->cb, &task->bn);
    free(L->pool);
    L->pool = NULL;
}

/* Builds the tasks' subtrees, each straight into its own span of B's nodes
 * after the top's (reserved: see rt_bvh_build), in place of its root there.
 * The spans' unused tails are never referenced (the collapse follows child
 * links) and never touched. *count: the nodes in use. */
static int run_tasks(bvh_builder *B, int *count)
{
    *count = B->nnodes;
    if (B->ntasks == 0) return 0;
    task_pool P = {.top = B};
    int *order = malloc(sizeof *order * 2 * (size_t)B->ntasks), *base = order + B->ntasks;
    P.local = calloc((size_t)B->ntasks, sizeof *P.local);
    P.failed = calloc((size_t)B->ntasks, 1);
    if (!order || !P.local || !P.failed) {
        free(order);
        free(P.local);
        free(P.failed);
        return -1;
    }
    int r = 0, at = B->nnodes;
    for (int t = 0; t < B->ntasks; t++) {
        int k = t, size = B->tasks[t].end - B->tasks[t].begin; /* insertion sort by size, descending: a few dozen */
        for (; k > 0 && B->tasks[order[k - 1]].end - B->tasks[order[k - 1]].begin < size; k--) order[k] = order[k - 1];
        order[k] = t;
        base[t] = at;
        at += 2 * size - 1;
    }
    if (at > B->cap) r = -1; /* the reservation holds them: not reached */
    P.order = order;
    P.base = base;
    if (r == 0) rt_parallel_for(B->ntasks, build_task, &P);
    for (int t = 0; t < B->ntasks; t++) r |= P.failed[t] ? -1 : 0;
    for (int t = 0; t < B->ntasks && r == 0; t++) {
        B->nodes[B->tasks[t].node] = B->nodes[base[t]]; /* the task's root, its children already global */
        *count += P.local[t].nnodes - 1;
    }
    B->nnodes = at;
    free(order);
    free(P.failed);
    free(P.local);
    return r;
}

/* Surface area of node nd's box. */
static double node_area(const rt_node *nd)
{
    fbox b;
    memcpy(b.lo, nd->lo, sizeof b.lo);
    memcpy(b.hi, nd->hi, sizeof b.hi);
    return area(&b);
}

/* Copies the children of binary node bi into wide node wi of W (its box and
 * references already set): the binary children, then, while there are fewer
 * than RT_BVH_WIDTH, the interior child of largest area replaced in place by
 * its two children. In place keeps their order, so each child's references
 * stay one contiguous range and the ranges follow each other, as build.h
 * requires; then each child's own subtree, depth first. */
static int collapse(const rt_node *bin, int bi, bvh_builder *W, int wi)
{
    if (bin[bi].first_child < 0) return 0;
    int kids[RT_BVH_WIDTH], nk = 0;
    double ka[RT_BVH_WIDTH]; /* each kid's area (-1: a leaf), computed once */
    for (int c = 0; c < bin[bi].nchildren; c++) {
        int i = bin[bi].first_child + c;
        ka[nk] = bin[i].first_child >= 0 ? node_area(&bin[i]) : -1;
        kids[nk++] = i;
    }
    while (nk < RT_BVH_WIDTH) {
        int best = -1;
        double ba = -1;
        for (int k = 0; k < nk; k++)
            if (ka[k] > ba && bin[kids[k]].nchildren <= RT_BVH_WIDTH - nk + 1) ba = ka[k], best = k;
        if (best < 0) break;
        const rt_node *c = &bin[kids[best]];
        int add = c->nchildren - 1;
        memmove(kids + best + 1 + add, kids + best + 1, sizeof(int) * (size_t)(nk - best - 1));
        memmove(ka + best + 1 + add, ka + best + 1, sizeof(double) * (size_t)(nk - best - 1));
        for (int j = 0; j < c->nchildren; j++) {
            int i = c->first_child + j;
            kids[best + j] = i;
            ka[best + j] = bin[i].first_child >= 0 ? node_area(&bin[i]) : -1;
        }
        nk += add;
    }
    int first = new_nodes(W, nk);
    if (first < 0) return -1;
    W->nodes[wi].first_child = first;
    W->nodes[wi].nchildren = nk;
    for (int k = 0; k < nk; k++) {
        W->nodes[first + k] = bin[kids[k]];
        W->nodes[first + k].first_child = -1;
        W->nodes[first + k].nchildren = 0;
    }
    for (int k = 0; k < nk; k++)
        if (collapse(bin, kids[k], W, first + k)) return -1;
    return 0;
}

/* The items from the raw bounds, a chunk at a time on every core, with
 * each chunk's bounds and centroid bounds (joined in chunk order: min and
 * max keep the same one of equal values either way). */
#define RT_BVH_FILL_CHUNK 16384
typedef struct fill_job {
    const rt_bounds *raw, *scene;
    item *items;
    fbox *box, *cb; /* one per chunk */
    int n;
} fill_job;

static void fill_chunk(void *ctx, int c)
{
    fill_job *J = ctx;
    int j0 = c * RT_BVH_FILL_CHUNK, j1 = j0 + RT_BVH_FILL_CHUNK < J->n ? j0 + RT_BVH_FILL_CHUNK : J->n;
    for (int j = j0; j < j1; j++) {
        item *it = &J->items[j];
        rt_bounds_sanitise(&J->raw[j], J->scene, it->lo, it->hi);
        it->id = j;
    }
    bounds_of(J->items, j0, j1, &J->box[c], &J->cb[c]);
}

int rt_bvh_build(const rt_bounds *raw, int n, const rt_bounds *scene, int leaf_size, rt_accel_tree *out)
{
    bvh_builder B = {.leaf_size = leaf_size, .spawn = 1};
    int nchunks = (n + RT_BVH_FILL_CHUNK - 1) / RT_BVH_FILL_CHUNK;
    B.items[0] = malloc(sizeof(item) * ((size_t)n + 1));
    B.items[1] = malloc(sizeof(item) * ((size_t)n + 1));
    B.bin[0] = malloc((size_t)(n > 0 ? n : 1));
    B.bin[1] = malloc((size_t)(n > 0 ? n : 1));
    B.pool = new_pool();
    B.refs = rt_alloc_aligned(sizeof(int) * (size_t)(n > 0 ? n : 1));
    fbox *cbox = malloc(sizeof(fbox) * 2 * (size_t)(nchunks > 0 ? nchunks : 1));
    if (!B.items[0] || !B.items[1] || !B.bin[0] || !B.bin[1] || !B.pool || !B.refs || !cbox) goto fail;
    memset(&B.items[0][n], 0, sizeof(item)); /* what the last item's four-float loads read past it */
    memset(&B.items[1][n], 0, sizeof(item));
    fill_job J = {raw, scene, B.items[0], cbox, cbox + nchunks, n};
    rt_parallel_for(nchunks, fill_chunk, &J);
    fbox box, cb;
    fbox_empty(&box);
    fbox_empty(&cb);
    for (int c = 0; c < nchunks; c++) fbox_grow(&box, J.box[c].lo, J.box[c].hi), fbox_grow(&cb, J.cb[c].lo, J.cb[c].hi);
    free(cbox);
    cbox = NULL;
    /* a binary tree over n items has at most 2n - 1 nodes; each task's span
     * holds its root again: at most 2^RT_BVH_TASK_DEPTH of them */
    int nbin = 0;
    if (reserve_nodes(&B, 2 * n - 1 + (1 << RT_BVH_TASK_DEPTH)) || new_nodes(&B, 1) < 0 ||
        build(&B, 0, 0, n, 0, 0, &box, &cb, NULL) || run_tasks(&B, &nbin))
        goto fail;
    free(B.items[0]);
    free(B.items[1]);
    free(B.bin[0]);
    free(B.bin[1]);
    free(B.pool);
    B.items[0] = B.items[1] = NULL;
    B.bin[0] = B.bin[1] = NULL;
    B.pool = NULL;
    bvh_builder Wd = {0};
    if (reserve_nodes(&Wd, nbin) || new_nodes(&Wd, 1) < 0) goto fail; /* the wide tree has fewer nodes */
    Wd.nodes[0] = B.nodes[0];
    Wd.nodes[0].first_child = -1;
    Wd.nodes[0].nchildren = 0;
    if (collapse(B.nodes, 0, &Wd, 0)) {
        free(Wd.nodes);
        goto fail;
    }
    free(B.nodes);
    free(B.tasks);
    out->nodes = Wd.nodes;
    out->nnodes = Wd.nnodes;
    out->leaf_prims = B.refs;
    out->nleaf_prims = n;
    return 0;
fail:
    free(cbox);
    free(B.items[0]);
    free(B.items[1]);
    free(B.bin[0]);
    free(B.bin[1]);
    free(B.pool);
    free(B.nodes);
    free(B.tasks);
    free(B.refs);
    return -1;
}
