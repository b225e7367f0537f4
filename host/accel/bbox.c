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
 * takes at most RT_BVH_WIDTH - 1 entries a level, so this bounds it). If the
 * binned split leaves one side empty, the node is split at the median instead. Work is O(n log n)
 * expected, O(n * RT_BVH_MAX_DEPTH) at worst; memory is n references and at
 * most 2n - 1 nodes (fewer after the collapse: the binary tree is freed). */
#include <float.h>
#include <math.h>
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

/* A primitive as the builder moves it: its bounds, centroid and index.
 * Partitioning these in place keeps every pass over a node sequential. */
typedef struct item {
    float lo[3], hi[3], c[3];
    int id;
} item;

typedef struct bvh_task {
    int node, begin, end, depth;
    fbox box, cb;
} bvh_task;

typedef struct bvh_builder {
    item *items;
    rt_node *nodes;
    int nnodes, cap;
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

static double area(const fbox *b)
{
    double e0 = (double)b->hi[0] - b->lo[0], e1 = (double)b->hi[1] - b->lo[1], e2 = (double)b->hi[2] - b->lo[2];
    if (e0 < 0) return 0; /* empty */
    return e0 * e1 + e1 * e2 + e2 * e0;
}

static int new_nodes(bvh_builder *B, int count)
{
    if (B->nnodes + count > B->cap) {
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

static void swap_items(item *a, int i, int j)
{
    item t = a[i];
    a[i] = a[j];
    a[j] = t;
}

/* Reorders items[begin, end) so that items[k] has the k-th smallest centroid
 * along axis, smaller ones before it and larger ones after (quickselect). */
static void select_kth(bvh_builder *B, int begin, int end, int k, int axis)
{
    item *a = B->items;
    while (end - begin > 1) {
        float pivot = a[begin + (end - begin) / 2].c[axis];
        int i = begin, j = end - 1;
        while (i <= j) {
            while (a[i].c[axis] < pivot) i++;
            while (a[j].c[axis] > pivot) j--;
            if (i <= j) swap_items(a, i++, j--);
        }
        if (k <= j)
            end = j + 1;
        else if (k >= i)
            begin = i;
        else
            return;
    }
}

static inline int bin_of(const item *it, int axis, float c0, float scale)
{
    int bin = (int)((it->c[axis] - c0) * scale);
    return bin >= RT_BVH_BINS ? RT_BVH_BINS - 1 : bin < 0 ? 0 : bin;
}

static void bounds_of(const item *it, int begin, int end, fbox *box, fbox *cb)
{
    fbox_empty(box);
    fbox_empty(cb);
    for (int j = begin; j < end; j++) {
        fbox_grow(box, it[j].lo, it[j].hi);
        fbox_grow(cb, it[j].c, it[j].c);
    }
}

/* Builds the subtree of node `ni` over items[begin, end), whose bounds are
 * box and whose centroids' bounds are cb (the parent's bins give both). */
static int build(bvh_builder *B, int ni, int begin, int end, int depth, const fbox *box, const fbox *cbp)
{
    int n = end - begin;
    const item *it = B->items;
    fbox cb = *cbp;
    rt_node *nd = &B->nodes[ni];
    memcpy(nd->lo, box->lo, sizeof box->lo);
    memcpy(nd->hi, box->hi, sizeof box->hi);
    nd->first_prim = begin; /* references are the items' order: each subtree a contiguous range */
    nd->nprims = n;
    nd->first_child = -1;
    nd->nchildren = 0;
    int axis = 0;
    for (int k = 1; k < 3; k++)
        if (cb.hi[k] - cb.lo[k] > cb.hi[axis] - cb.lo[axis]) axis = k;
    float c0 = cb.lo[axis], ext = cb.hi[axis] - cb.lo[axis];
    if (n <= B->leaf_size || depth >= RT_BVH_MAX_DEPTH || !(ext > 0)) return 0;
    if (B->spawn && depth == RT_BVH_TASK_DEPTH && n >= RT_BVH_TASK_MIN) {
        if (B->ntasks == B->cap_tasks) {
            int cap = B->cap_tasks ? 2 * B->cap_tasks : 16;
            bvh_task *t = realloc(B->tasks, sizeof *t * (size_t)cap);
            if (!t) return -1;
            B->tasks = t;
            B->cap_tasks = cap;
        }
        B->tasks[B->ntasks++] = (bvh_task){ni, begin, end, depth, *box, cb};
        return 0;
    }

    /* binned SAH */
    int cnt[RT_BVH_BINS] = {0};
    fbox bb[RT_BVH_BINS], bc[RT_BVH_BINS]; /* bounds and centroid bounds of each bin */
    for (int i = 0; i < RT_BVH_BINS; i++) fbox_empty(&bb[i]), fbox_empty(&bc[i]);
    float scale = (float)(RT_BVH_BINS / (double)ext);
    for (int j = begin; j < end; j++) {
        int bin = bin_of(&it[j], axis, c0, scale);
        cnt[bin]++;
        fbox_grow(&bb[bin], it[j].lo, it[j].hi);
        fbox_grow(&bc[bin], it[j].c, it[j].c);
    }
    double right_area[RT_BVH_BINS];
    int right_cnt[RT_BVH_BINS];
    fbox acc;
    fbox_empty(&acc);
    int c = 0;
    for (int i = RT_BVH_BINS - 1; i > 0; i--) {
        fbox_grow(&acc, bb[i].lo, bb[i].hi);
        c += cnt[i];
        right_area[i] = area(&acc);
        right_cnt[i] = c;
    }
    fbox_empty(&acc);
    c = 0;
    double best = DBL_MAX;
    int best_split = -1;
    for (int i = 1; i < RT_BVH_BINS; i++) { /* left = bins [0, i) */
        fbox_grow(&acc, bb[i - 1].lo, bb[i - 1].hi);
        c += cnt[i - 1];
        if (c == 0 || right_cnt[i] == 0) continue;
        double cost = area(&acc) * c + right_area[i] * right_cnt[i];
        if (cost < best) best = cost, best_split = i;
    }
    int mid;
    if (best_split > 0) {
        int i = begin, j = end - 1;
        while (i <= j) {
            if (bin_of(&B->items[i], axis, c0, scale) < best_split)
                i++;
            else
                swap_items(B->items, i, j--);
        }
        mid = i;
    } else {
        mid = begin; /* fall through to the median */
    }
    fbox lb, lc, rb, rc; /* the children's bounds: from the bins, or counted again after a median split */
    if (mid == begin || mid == end) {
        mid = begin + n / 2;
        select_kth(B, begin, end, mid, axis);
        bounds_of(it, begin, mid, &lb, &lc);
        bounds_of(it, mid, end, &rb, &rc);
    } else {
        fbox_empty(&lb), fbox_empty(&lc), fbox_empty(&rb), fbox_empty(&rc);
        for (int i = 0; i < RT_BVH_BINS; i++) {
            fbox_grow(i < best_split ? &lb : &rb, bb[i].lo, bb[i].hi);
            fbox_grow(i < best_split ? &lc : &rc, bc[i].lo, bc[i].hi);
        }
    }
    int first = new_nodes(B, 2);
    if (first < 0) return -1;
    nd = &B->nodes[ni]; /* new_nodes may move the array */
    nd->first_child = first;
    nd->nchildren = 2;
    if (build(B, first, begin, mid, depth + 1, &lb, &lc)) return -1;
    return build(B, first + 1, mid, end, depth + 1, &rb, &rc);
}

/* ---- the subtrees on worker threads ---- */

typedef struct task_pool {
    const bvh_builder *top;
    bvh_builder *local; /* one per task: its subtree, local node 0 its root */
    unsigned char *failed; /* one per task: out of memory */
} task_pool;

static void build_task(void *ctx, int t)
{
    task_pool *P = ctx;
    const bvh_task *task = &P->top->tasks[t];
    bvh_builder *L = &P->local[t];
    L->items = P->top->items;
    L->leaf_size = P->top->leaf_size;
    P->failed[t] = new_nodes(L, 1) < 0 || build(L, 0, task->begin, task->end, task->depth, &task->box, &task->cb);
}

/* Builds the tasks' subtrees and appends them to B's nodes in task order. */
static int run_tasks(bvh_builder *B)
{
    if (B->ntasks == 0) return 0;
    task_pool P = {.top = B};
    P.local = calloc((size_t)B->ntasks, sizeof *P.local);
    P.failed = calloc((size_t)B->ntasks, 1);
    if (!P.local || !P.failed) {
        free(P.local);
        free(P.failed);
        return -1;
    }
    rt_parallel_for(B->ntasks, build_task, &P);
    int r = 0;
    for (int t = 0; t < B->ntasks; t++) r |= P.failed[t] ? -1 : 0;
    free(P.failed);
    for (int t = 0; t < B->ntasks && r == 0; t++) {
        const bvh_builder *L = &P.local[t];
        int base = new_nodes(B, L->nnodes - 1); /* local node j > 0 becomes base + j - 1 */
        if (base < 0) {
            r = -1;
            break;
        }
        for (int j = 0; j < L->nnodes; j++) {
            rt_node nd = L->nodes[j];
            if (nd.first_child >= 0) nd.first_child += base - 1;
            B->nodes[j == 0 ? B->tasks[t].node : base + j - 1] = nd;
        }
    }
    for (int t = 0; t < B->ntasks; t++) free(P.local[t].nodes);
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
    for (int c = 0; c < bin[bi].nchildren; c++) kids[nk++] = bin[bi].first_child + c;
    while (nk < RT_BVH_WIDTH) {
        int best = -1;
        double ba = -1;
        for (int k = 0; k < nk; k++) {
            const rt_node *c = &bin[kids[k]];
            if (c->first_child >= 0 && c->nchildren <= RT_BVH_WIDTH - nk + 1 && node_area(c) > ba)
                ba = node_area(c), best = k;
        }
        if (best < 0) break;
        const rt_node *c = &bin[kids[best]];
        int add = c->nchildren - 1;
        memmove(kids + best + 1 + add, kids + best + 1, sizeof(int) * (size_t)(nk - best - 1));
        for (int j = 0; j < c->nchildren; j++) kids[best + j] = c->first_child + j;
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

int rt_bvh_build(const rt_bounds *bounds, int n, const rt_bounds *scene, int leaf_size, rt_accel_tree *out)
{
    (void)scene;
    bvh_builder B = {.leaf_size = leaf_size, .spawn = 1};
    B.items = malloc(sizeof *B.items * (size_t)n);
    int *refs = NULL;
    if (!B.items) goto fail;
    for (int j = 0; j < n; j++) {
        item *it = &B.items[j];
        it->id = j;
        for (int k = 0; k < 3; k++) {
            it->lo[k] = bounds[j].lo[k], it->hi[k] = bounds[j].hi[k];
            it->c[k] = 0.5f * bounds[j].lo[k] + 0.5f * bounds[j].hi[k];
        }
    }
    fbox box, cb;
    bounds_of(B.items, 0, n, &box, &cb);
    if (new_nodes(&B, 1) < 0 || build(&B, 0, 0, n, 0, &box, &cb) || run_tasks(&B)) goto fail;
    refs = rt_alloc_aligned(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (!refs) goto fail;
    for (int j = 0; j < n; j++) refs[j] = B.items[j].id;
    free(B.items);
    B.items = NULL;
    bvh_builder Wd = {0};
    if (new_nodes(&Wd, 1) < 0) goto fail;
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
    out->leaf_prims = refs;
    out->nleaf_prims = n;
    return 0;
fail:
    free(B.items);
    free(B.nodes);
    free(B.tasks);
    free(refs);
    return -1;
}
