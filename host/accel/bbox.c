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

/* SAH bins: 32 gave 1.06x the camera-ray rate of 16 on the 100k-triangle soup
 * (interleaved runs); 64 no more */
#define RT_BVH_BINS 32
#define RT_BVH_WIDTH 8 /* children of a node after the collapse (at most RT_MAX_CHILDREN, kernels/accel.cl) */

typedef struct fbox {
    float lo[3], hi[3];
} fbox;

typedef struct bvh_builder {
    const rt_bounds *bounds;
    float (*cen)[3];
    int *idx;
    rt_node *nodes;
    int nnodes, cap;
    int leaf_size;
} bvh_builder;

static void fbox_empty(fbox *b)
{
    for (int k = 0; k < 3; k++) b->lo[k] = FLT_MAX, b->hi[k] = -FLT_MAX;
}

static void fbox_grow(fbox *b, const float lo[3], const float hi[3])
{
    for (int k = 0; k < 3; k++) b->lo[k] = fminf(b->lo[k], lo[k]), b->hi[k] = fmaxf(b->hi[k], hi[k]);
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

/* Reorders idx[begin, end) so that idx[k] has the k-th smallest centroid
 * along axis, smaller ones before it and larger ones after (quickselect). */
static void select_kth(bvh_builder *B, int begin, int end, int k, int axis)
{
    int *a = B->idx;
    while (end - begin > 1) {
        float pivot = B->cen[a[begin + (end - begin) / 2]][axis];
        int i = begin, j = end - 1;
        while (i <= j) {
            while (B->cen[a[i]][axis] < pivot) i++;
            while (B->cen[a[j]][axis] > pivot) j--;
            if (i <= j) {
                int t = a[i];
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

/* Builds the subtree of node `ni` over idx[begin, end). */
static int build(bvh_builder *B, int ni, int begin, int end, int depth)
{
    int n = end - begin;
    fbox box, cb;
    fbox_empty(&box);
    fbox_empty(&cb);
    for (int j = begin; j < end; j++) {
        const rt_bounds *b = &B->bounds[B->idx[j]];
        fbox_grow(&box, b->lo, b->hi);
        fbox_grow(&cb, B->cen[B->idx[j]], B->cen[B->idx[j]]);
    }
    rt_node *nd = &B->nodes[ni];
    memcpy(nd->lo, box.lo, sizeof box.lo);
    memcpy(nd->hi, box.hi, sizeof box.hi);
    nd->first_prim = begin; /* references are idx itself: each subtree a contiguous range */
    nd->nprims = n;
    nd->first_child = -1;
    nd->nchildren = 0;
    int axis = 0;
    for (int k = 1; k < 3; k++)
        if (cb.hi[k] - cb.lo[k] > cb.hi[axis] - cb.lo[axis]) axis = k;
    float c0 = cb.lo[axis], ext = cb.hi[axis] - cb.lo[axis];
    if (n <= B->leaf_size || depth >= RT_BVH_MAX_DEPTH || !(ext > 0)) return 0;

    /* binned SAH */
    int cnt[RT_BVH_BINS] = {0};
    fbox bb[RT_BVH_BINS];
    for (int i = 0; i < RT_BVH_BINS; i++) fbox_empty(&bb[i]);
    double scale = RT_BVH_BINS / (double)ext;
    for (int j = begin; j < end; j++) {
        int p = B->idx[j];
        int bin = (int)(((double)B->cen[p][axis] - c0) * scale);
        if (bin >= RT_BVH_BINS) bin = RT_BVH_BINS - 1;
        if (bin < 0) bin = 0;
        cnt[bin]++;
        fbox_grow(&bb[bin], B->bounds[p].lo, B->bounds[p].hi);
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
            int p = B->idx[i];
            int bin = (int)(((double)B->cen[p][axis] - c0) * scale);
            if (bin >= RT_BVH_BINS) bin = RT_BVH_BINS - 1;
            if (bin < best_split)
                i++;
            else {
                B->idx[i] = B->idx[j];
                B->idx[j--] = p;
            }
        }
        mid = i;
    } else {
        mid = begin; /* fall through to the median */
    }
    if (mid == begin || mid == end) {
        mid = begin + n / 2;
        select_kth(B, begin, end, mid, axis);
    }
    int first = new_nodes(B, 2);
    if (first < 0) return -1;
    nd = &B->nodes[ni]; /* new_nodes may move the array */
    nd->first_child = first;
    nd->nchildren = 2;
    if (build(B, first, begin, mid, depth + 1)) return -1;
    return build(B, first + 1, mid, end, depth + 1);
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
    bvh_builder B = {.bounds = bounds, .leaf_size = leaf_size};
    B.cen = malloc(sizeof *B.cen * (size_t)n);
    B.idx = malloc(sizeof(int) * (size_t)n);
    int r = -1;
    if (!B.cen || !B.idx) goto fail;
    for (int j = 0; j < n; j++) {
        B.idx[j] = j;
        for (int k = 0; k < 3; k++) B.cen[j][k] = 0.5f * bounds[j].lo[k] + 0.5f * bounds[j].hi[k];
    }
    if (new_nodes(&B, 1) < 0 || build(&B, 0, 0, n, 0)) goto fail;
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
    out->nodes = Wd.nodes;
    out->nnodes = Wd.nnodes;
    out->leaf_prims = B.idx;
    out->nleaf_prims = n;
    free(B.cen);
    return 0;
fail:
    free(B.cen);
    free(B.idx);
    free(B.nodes);
    return r;
}
