/* The acceleration builders (host/accel): structure invariants, the exact
 * traversal stack, conservative coverage, and bounded builds on degenerate
 * inputs. Rendering equivalence is tested in tests/test_accel.py. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <float.h>
#include <stdint.h>

#include "accel/accel.h"
#include "accel/build.h"

#include "check.h"

static unsigned rng_state = 12345;
static double urand(void)
{
    rng_state = rng_state * 1664525u + 1013904223u;
    return (rng_state >> 8) / 16777216.0;
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static rt_bounds scene_of(const rt_bounds *b, int n)
{
    rt_bounds s = b[0];
    for (int i = 1; i < n; i++)
        for (int k = 0; k < 3; k++) s.lo[k] = fminf(s.lo[k], b[i].lo[k]), s.hi[k] = fmaxf(s.hi[k], b[i].hi[k]);
    return s;
}

/* need(n) as the kernel uses the stack, by recursion (the builder does it backwards) */
static int need(const rt_accel_tree *t, int i, int *depth)
{
    const rt_node *nd = &t->nodes[i];
    *depth = 0;
    if (nd->first_child < 0) return 0;
    int m = 0, md = 0;
    for (int c = 0; c < nd->nchildren; c++) {
        int d, x = need(t, nd->first_child + c, &d);
        if (x > m) m = x;
        if (d > md) md = d;
    }
    *depth = md + 1;
    return nd->nchildren - 1 + m;
}

static int box_has(const rt_node *nd, const double p[3])
{
    for (int k = 0; k < 3; k++)
        if (p[k] < nd->lo[k] || p[k] > nd->hi[k]) return 0;
    return 1;
}

/* Is primitive prim referenced by a leaf whose box holds p? */
static int found_at(const rt_accel_tree *t, int i, const double p[3], int prim)
{
    const rt_node *nd = &t->nodes[i];
    if (!box_has(nd, p)) return 0;
    if (nd->first_child < 0) {
        for (int j = 0; j < nd->nprims; j++)
            if (t->leaf_prims[nd->first_prim + j] == prim) return 1;
        return 0;
    }
    for (int c = 0; c < nd->nchildren; c++)
        if (found_at(t, nd->first_child + c, p, prim)) return 1;
    return 0;
}

/* Invariants of any tree: child ranges, subtree reference ranges, stack, depth. */
static void check_tree(const rt_accel_tree *t, int n)
{
    CHECK(t->nnodes >= 1);
    int ok_children = 1, ok_ranges = 1, ok_refs = 1;
    for (int i = 0; i < t->nnodes; i++) {
        const rt_node *nd = &t->nodes[i];
        if (nd->first_child >= 0) {
            if (nd->first_child <= i || nd->nchildren < 1 || nd->nchildren > 8 ||
                nd->first_child + nd->nchildren > t->nnodes)
                ok_children = 0;
            /* children's reference ranges tile the parent's */
            int at = nd->first_prim;
            for (int c = 0; c < nd->nchildren && ok_children; c++) {
                const rt_node *ch = &t->nodes[nd->first_child + c];
                if (ch->first_prim != at) ok_ranges = 0;
                at += ch->nprims;
            }
            if (at != nd->first_prim + nd->nprims) ok_ranges = 0;
        }
        if (nd->first_prim < 0 || nd->first_prim + nd->nprims > t->nleaf_prims) ok_ranges = 0;
    }
    for (int j = 0; j < t->nleaf_prims; j++)
        if (t->leaf_prims[j] < 0 || t->leaf_prims[j] >= n) ok_refs = 0;
    CHECK(ok_children);
    CHECK(ok_ranges);
    CHECK(ok_refs);
    CHECK(t->nodes[0].first_prim == 0 && t->nodes[0].nprims == t->nleaf_prims);
    int d, s = need(t, 0, &d);
    CHECK(t->stack_depth == (s > 1 ? s : 1));
    CHECK(t->depth == d);
    CHECK(t->bytes == sizeof(rt_node) * (size_t)t->nnodes + sizeof(int) * (size_t)t->nleaf_prims);
}

static void random_boxes(rt_bounds *b, int n, double size)
{
    for (int i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            double c = urand() * 2 - 1, e = size * (0.2 + urand());
            b[i].lo[k] = (float)(c - e), b[i].hi[k] = (float)(c + e);
        }
}

static void test_random(rt_accel kind)
{
    enum { N = 3000 };
    rt_bounds *b = malloc(sizeof *b * N);
    random_boxes(b, N, 0.03);
    rt_bounds s = scene_of(b, N);
    rt_accel_tree t;
    CHECK(rt_accel_build(b, N, &s, kind, 20, 4, &t) == 0);
    check_tree(&t, N);
    if (kind == RT_ACCEL_BBOX) {
        int *seen = calloc(N, sizeof(int)), once = 1;
        CHECK(t.nleaf_prims == N);
        for (int j = 0; j < t.nleaf_prims; j++) seen[t.leaf_prims[j]]++;
        for (int i = 0; i < N; i++) once &= seen[i] == 1;
        CHECK(once);
        free(seen);
        /* the binary tree collapsed to 8 wide: a node has fewer than 8
         * children only when none of them has children to take up */
        int wide = 1;
        for (int i = 0; i < t.nnodes; i++) {
            const rt_node *nd = &t.nodes[i];
            if (nd->first_child < 0) continue;
            for (int c = 0; c < nd->nchildren && nd->nchildren < 8; c++)
                if (t.nodes[nd->first_child + c].first_child >= 0) wide = 0;
        }
        CHECK(wide);
    }
    /* coverage: a point of a primitive's bounds lies in a leaf that holds it */
    int covered = 1;
    for (int q = 0; q < 2000; q++) {
        int i = (int)(urand() * N) % N;
        double p[3];
        for (int k = 0; k < 3; k++) p[k] = b[i].lo[k] + urand() * (b[i].hi[k] - b[i].lo[k]);
        if (!found_at(&t, 0, p, i)) covered = 0;
    }
    CHECK(covered);
    CHECK(t.nleaf_prims <= 8 * N + 4096);
    rt_accel_free(&t);
    free(b);
}

/* n degenerate boxes: the build must stay small (references and nodes linear
 * in n, which is what keeps it quick; the time is printed, not asserted:
 * tests assert no wall-clock times, and sanitizers slow builds 3-10x) */
static void bounded(const char *what, rt_bounds *b, int n)
{
    rt_bounds s = scene_of(b, n);
    for (int kind = RT_ACCEL_BBOX; kind <= RT_ACCEL_OCTREE; kind++) {
        rt_accel_tree t;
        double t0 = now();
        int r = rt_accel_build(b, n, &s, (rt_accel)kind, 20, 4, &t);
        double dt = now() - t0;
        CHECK(r == 0);
        check_tree(&t, n);
        CHECK(t.nleaf_prims <= 8 * n + 4096);
        CHECK(t.nnodes <= 2 * t.nleaf_prims + 1);
        if (getenv("RT_TEST_VERBOSE") || t.nleaf_prims > 8 * n + 4096)
            fprintf(stderr, "%s (%s): %.3f s, %d nodes, %d refs\n", what, kind == RT_ACCEL_BBOX ? "bbox" : "octree",
                    dt, t.nnodes, t.nleaf_prims);
        rt_accel_free(&t);
    }
}

static void test_degenerate(void)
{
    enum { N = 100000 };
    rt_bounds *b = malloc(sizeof *b * N);
    /* 100k copies of one sphere */
    for (int i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) b[i].lo[k] = -1, b[i].hi[k] = 1;
    bounded("copies", b, N);
    /* all at one point (zero-size boxes) */
    for (int i = 0; i < N; i++)
        for (int k = 0; k < 3; k++) b[i].lo[k] = b[i].hi[k] = 0.25f;
    bounded("one point", b, N);
    /* a ground plane of two huge flat triangles over 100k small boxes, and zero-area ones */
    random_boxes(b, N, 0.005);
    for (int i = 0; i < 2; i++)
        for (int k = 0; k < 3; k++) b[i].lo[k] = k == 2 ? -1 : -1e6f, b[i].hi[k] = k == 2 ? -1 : 1e6f;
    for (int i = 2; i < 1000; i++) b[i].hi[i % 3] = b[i].lo[i % 3]; /* flat */
    bounded("ground", b, N);
    /* a few huge boxes spanning everything over a tiny cluster ("teapot in a stadium") */
    random_boxes(b, N, 1e-4);
    for (int i = 0; i < 10; i++)
        for (int k = 0; k < 3; k++) b[i].lo[k] = -1000.0f - i, b[i].hi[k] = 1000.0f + i;
    bounded("stadium", b, N);
    free(b);
}

static void test_empty(void)
{
    rt_bounds s = {{0, 0, 0}, {0, 0, 0}};
    for (int kind = 0; kind <= RT_ACCEL_OCTREE; kind++) {
        rt_accel_tree t;
        CHECK(rt_accel_build(NULL, 0, &s, (rt_accel)kind, 10, 4, &t) == 0);
        CHECK(t.nnodes == 1 && t.nleaf_prims == 0 && t.stack_depth == 1);
        rt_accel_free(&t);
    }
}

/* Builds the tree on each of the thread counts and checks it is byte for
 * byte ref. */
static void check_same_tree(const rt_bounds *b, int n, const rt_bounds *s, rt_accel kind,
                            const rt_accel_tree *ref, const int *counts, int ncounts)
{
    for (int c = 0; c < ncounts; c++) {
        rt_accel_tree t;
        rt_accel_set_threads(counts[c]);
        CHECK(rt_accel_build(b, n, s, kind, 20, 4, &t) == 0);
        CHECK(t.stack_depth == ref->stack_depth);
        CHECK(t.nnodes == ref->nnodes && memcmp(t.nodes, ref->nodes, sizeof(rt_node) * (size_t)t.nnodes) == 0);
        CHECK(t.nleaf_prims == ref->nleaf_prims &&
              memcmp(t.leaf_prims, ref->leaf_prims, sizeof(int) * (size_t)t.nleaf_prims) == 0);
        rt_accel_free(&t);
    }
}

/* The builders run on threads (subtrees of the BVH, the nodes of an octree
 * level); the structure must be the same whatever the thread count. Large
 * enough that the BVH's parallel subtrees (1024 primitives and more at
 * depth 4) exist, with sizes mixed so that the octree duplicates. */
static void test_threads(rt_accel kind)
{
    enum { N = 30000 };
    rt_bounds *b = malloc(sizeof *b * N);
    random_boxes(b, N / 2, 0.01);
    random_boxes(b + N / 2, N / 2, 0.05);
    rt_bounds s = scene_of(b, N);
    rt_accel_tree ref;
    rt_accel_set_threads(1);
    CHECK(rt_accel_build(b, N, &s, kind, 20, 4, &ref) == 0);
    CHECK(ref.nnodes > 1000);
    static const int counts[] = {2, 3, 8};
    check_same_tree(b, N, &s, kind, &ref, counts, 3);
    check_tree(&ref, N);
    rt_accel_set_threads(0);
    rt_accel_free(&ref);
    free(b);
}

/* The BVH's first levels are binned and split in chunks on every core, the
 * chunks' bins joined in order; the tree must be byte for byte the one that
 * single passes over each node give (rt_bvh_par_min raised past n), on 1
 * and 3 threads. Boxes of mixed sizes, with repeated centroids (copies of
 * a few boxes) so that equal values meet in the joins. */
static void test_bvh_chunked(void)
{
    enum { N = 70000 };
    rt_bounds *b = malloc(sizeof *b * N);
    random_boxes(b, N / 2, 0.004);
    random_boxes(b + N / 2, N / 4, 0.03);
    for (int i = 3 * N / 4; i < N; i++) b[i] = b[i % 64]; /* copies */
    rt_bounds s = scene_of(b, N);
    int saved = rt_bvh_par_min;
    rt_accel_tree ref;
    rt_accel_set_threads(1);
    rt_bvh_par_min = N + 1; /* single passes only */
    CHECK(rt_accel_build(b, N, &s, RT_ACCEL_BBOX, 20, 4, &ref) == 0);
    rt_bvh_par_min = saved;
    CHECK(saved < N / 4); /* the root and its children are split in chunks */
    static const int counts[] = {1, 3};
    check_same_tree(b, N, &s, RT_ACCEL_BBOX, &ref, counts, 2);
    check_tree(&ref, N);
    rt_accel_set_threads(0);
    rt_accel_free(&ref);
    free(b);
}

/* The builders' float step (one float and three at once) is libm's
 * nextafterf toward -FLT_MAX and FLT_MAX, bit for bit: zeros of both
 * signs, subnormals, FLT_MAX, the infinities (a padded box past the float
 * range) and random bit patterns. */
static void test_float_step(void)
{
    float special[] = {0.0f, -0.0f, 1e-45f, -1e-45f, FLT_MIN, -FLT_MIN, 1.0f, -1.0f, FLT_MAX, -FLT_MAX,
                       INFINITY, -INFINITY};
    int bad = 0, bad3 = 0;
    for (int i = 0; i < 200012; i++) {
        float x;
        if (i < 12) {
            x = special[i];
        } else {
            uint32_t u = (uint32_t)(urand() * 4294967296.0);
            memcpy(&x, &u, sizeof x);
            if (isnan(x)) continue;
        }
        float d = rt_float_step(x, 0), u = rt_float_step(x, 1), nd = nextafterf(x, -FLT_MAX), nu = nextafterf(x, FLT_MAX);
        bad += memcmp(&d, &nd, sizeof d) != 0 || memcmp(&u, &nu, sizeof u) != 0;
        /* the three-lane step: x in one lane, its neighbours' values in the others */
        int lane = i % 3;
        float v[2][4] = {{special[(i + 1) % 12], special[(i + 5) % 12], special[(i + 7) % 12], 0}};
        v[0][lane] = x;
        memcpy(v[1], v[0], sizeof v[0]);
        rt_float_step3(v[0], 0);
        rt_float_step3(v[1], 1);
        for (int k = 0; k < 3; k++) {
            float src = k == lane ? x : special[(i + (k == 0 ? 1 : k == 1 ? 5 : 7)) % 12];
            float ed = nextafterf(src, -FLT_MAX), eu = nextafterf(src, FLT_MAX);
            bad3 += memcmp(&v[0][k], &ed, sizeof ed) != 0 || memcmp(&v[1][k], &eu, sizeof eu) != 0;
        }
    }
    CHECK(bad == 0);
    CHECK(bad3 == 0);
}

/* The octree builds over its primitives in Morton order and maps each
 * leaf back: a leaf lists its primitives in increasing index, as a build
 * in index order gives them; its first levels' large nodes (65,536
 * primitives or more) are analysed in chunks: both sizes checked. */
static void octree_leaf_order(int N)
{
    rt_bounds *b = malloc(sizeof *b * N);
    random_boxes(b, N, 0.02);
    rt_bounds s = scene_of(b, N);
    rt_accel_tree t;
    CHECK(rt_accel_build(b, N, &s, RT_ACCEL_OCTREE, 20, 4, &t) == 0);
    int leaves = 0, sorted = 1;
    for (int i = 0; i < t.nnodes; i++) {
        const rt_node *nd = &t.nodes[i];
        if (nd->first_child >= 0) continue;
        leaves++;
        for (int j = 1; j < nd->nprims; j++) sorted &= t.leaf_prims[nd->first_prim + j - 1] < t.leaf_prims[nd->first_prim + j];
    }
    CHECK(leaves > 100);
    CHECK(sorted);
    check_tree(&t, N);
    rt_accel_free(&t);
    free(b);
}

static void test_octree_leaf_order(void)
{
    octree_leaf_order(20000);
    octree_leaf_order(300000);
}

int main(void)
{
    test_float_step();
    test_octree_leaf_order();
    test_threads(RT_ACCEL_BBOX);
    test_threads(RT_ACCEL_OCTREE);
    test_bvh_chunked();
    test_random(RT_ACCEL_BBOX);
    test_random(RT_ACCEL_OCTREE);
    test_random(RT_ACCEL_NONE);
    test_degenerate();
    test_empty();
    return check_report("test_accel");
}
