/* rt_accel_build: dispatches on the kind (octree.c and bbox.c, which
 * sanitise the bounds as they copy them, or `none`: one leaf holding every
 * primitive), then does what all kinds share: pads the node boxes for robust
 * slab tests, computes the tree depth and the exact traversal stack the
 * kernel needs, counts bytes and times the build. */
#define _POSIX_C_SOURCE 200809L
#include "accel/accel.h"

#include <float.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <math.h>
#include <stdlib.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "accel/build.h"
#include "util/aligned.h"
#include "util/clock.h"

/* Node boxes grow by this fraction of their coordinates' magnitude and of
 * their extent (plus one ulp) before upload. A slab test's float rounding
 * error is a few ulps of max(|box coordinate|, |ray origin|) in (lo - o),
 * and transformed primitives' hit points carry a few ulps of theirs; the
 * kernel also widens each slab interval relatively in t (accel.cl). With
 * both, a ray that hits a primitive never misses the boxes that hold it, so
 * every kind finds the same nearest hit as testing every primitive. */
#define RT_BOX_PAD_REL (1.0 / 262144.0) /* 2^-18 */

static int build_single_leaf(int n, const rt_bounds *scene, rt_accel_tree *out)
{
    out->nodes = rt_calloc_aligned(1, sizeof(rt_node));
    out->leaf_prims = rt_alloc_aligned(sizeof(int) * (size_t)(n > 0 ? n : 1));
    if (!out->nodes || !out->leaf_prims) return -1;
    memcpy(out->nodes[0].lo, scene->lo, sizeof scene->lo);
    memcpy(out->nodes[0].hi, scene->hi, sizeof scene->hi);
    out->nodes[0].first_child = -1;
    out->nodes[0].first_prim = 0;
    out->nodes[0].nprims = n;
    for (int i = 0; i < n; i++) out->leaf_prims[i] = i;
    out->nnodes = 1;
    out->nleaf_prims = n;
    return 0;
}

/* Pads nodes [c PAD_CHUNK, (c + 1) PAD_CHUNK), a chunk on each core. */
#define PAD_CHUNK 16384
static void pad_chunk(void *ctx, int c)
{
    rt_accel_tree *t = ctx;
    int i1 = t->nnodes - c * PAD_CHUNK > PAD_CHUNK ? (c + 1) * PAD_CHUNK : t->nnodes;
    for (int i = c * PAD_CHUNK; i < i1; i++) {
        float l[4] = {0}, h[4] = {0};
        for (int k = 0; k < 3; k++) {
            double lo = t->nodes[i].lo[k], hi = t->nodes[i].hi[k];
            double m = fabs(lo) > fabs(hi) ? fabs(lo) : fabs(hi);
            double pad = RT_BOX_PAD_REL * (m + (hi - lo));
            l[k] = (float)(lo - pad), h[k] = (float)(hi + pad);
        }
        rt_float_step3(l, 0);
        rt_float_step3(h, 1);
        memcpy(t->nodes[i].lo, l, sizeof t->nodes[i].lo);
        memcpy(t->nodes[i].hi, h, sizeof t->nodes[i].hi);
    }
}

static void pad_boxes(rt_accel_tree *t) { rt_parallel_for((t->nnodes + PAD_CHUNK - 1) / PAD_CHUNK, pad_chunk, t); }

/* The traversal (kernels/accel.cl) tests a node's children, goes on with the
 * nearest one and pushes the others (at most nchildren - 1). So the stack a
 * subtree needs is need(leaf) = 0, need(n) = nchildren(n) - 1 + max over
 * children need(c): the exact worst case over all rays, since any child may
 * be the nearest one. Children have larger indices than their parent, so
 * one backward pass computes it, and the depth with it. */
static int tree_shape(rt_accel_tree *t)
{
    int *need = calloc((size_t)t->nnodes, sizeof(int));
    int *depth = calloc((size_t)t->nnodes, sizeof(int));
    if (!need || !depth) {
        free(need);
        free(depth);
        return -1;
    }
    for (int i = t->nnodes - 1; i >= 0; i--) {
        const rt_node *nd = &t->nodes[i];
        if (nd->first_child < 0) continue;
        int mn = 0, md = 0;
        for (int c = 0; c < nd->nchildren; c++) {
            if (need[nd->first_child + c] > mn) mn = need[nd->first_child + c];
            if (depth[nd->first_child + c] > md) md = depth[nd->first_child + c];
        }
        need[i] = nd->nchildren - 1 + mn;
        depth[i] = md + 1;
    }
    t->stack_depth = need[0] > 1 ? need[0] : 1;
    t->depth = depth[0];
    free(need);
    free(depth);
    return 0;
}

/* Moves *p (bytes) to an RT_HOST_ALIGN-aligned array unless it is one, so a
 * CPU device uses it in place (host/cl/launch.c); once the build's
 * temporaries are freed. Returns 0, or -1 (memory; *p is kept). */
static int realign(void **p, size_t bytes)
{
    if ((uintptr_t)*p % RT_HOST_ALIGN == 0) return 0;
    void *q = rt_alloc_aligned(bytes);
    if (!q) return -1;
    memcpy(q, *p, bytes);
    free(*p);
    *p = q;
    return 0;
}

int rt_accel_build(const rt_bounds *bounds, int n, const rt_bounds *scene, rt_accel kind, int max_depth, int leaf_size,
                   rt_accel_tree *out)
{
    double t0 = rt_now();
    memset(out, 0, sizeof *out);
    if (leaf_size < 1) leaf_size = 1;
    if (max_depth < 0) max_depth = 0;
    int r;
    if (kind == RT_ACCEL_NONE || n <= 0) {
        r = build_single_leaf(n > 0 ? n : 0, scene, out);
    } else {
        if (kind == RT_ACCEL_BBOX)
            r = rt_bvh_build(bounds, n, scene, leaf_size, out);
        else
            r = rt_octree_build(bounds, n, scene, max_depth, leaf_size, out);
    }
    if (r || tree_shape(out)) {
        rt_accel_free(out);
        return -1;
    }
    pad_boxes(out);
    if (realign((void **)&out->nodes, sizeof(rt_node) * (size_t)out->nnodes) ||
        realign((void **)&out->leaf_prims, sizeof(int) * (size_t)(out->nleaf_prims > 0 ? out->nleaf_prims : 1))) {
        rt_accel_free(out);
        return -1;
    }
    out->bytes = sizeof(rt_node) * (size_t)out->nnodes + sizeof(int) * (size_t)out->nleaf_prims;
#ifdef __GLIBC__
    malloc_trim(0); /* the temporaries' pages, in the builder threads' heaps too, go back now */
#endif
    out->build_seconds = rt_now() - t0;
    return 0;
}

static int accel_threads; /* 0: every online core */

void rt_accel_set_threads(int n) { accel_threads = n < 0 ? 0 : n; }

int rt_accel_threads(void)
{
    long n = accel_threads;
    if (n == 0) n = sysconf(_SC_NPROCESSORS_ONLN);
    if (n < 1) n = 1;
    return n > RT_ACCEL_MAX_THREADS ? RT_ACCEL_MAX_THREADS : (int)n;
}

/* A parallel loop's state, on the heap and counted: the caller returns once
 * every item is done, without waiting for a helper thread that has not
 * been scheduled yet (on a loaded machine a thread created now may start a
 * time slice later; it then finds nothing left, touches only this and
 * exits). */
typedef struct pfor {
    int n, chunk;
    atomic_int next;
    atomic_int refs;
    void (*fn)(void *, int);
    void *ctx;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int done; /* items finished (under mu) */
} pfor;

static void pfor_release(pfor *P)
{
    if (atomic_fetch_sub(&P->refs, 1) != 1) return;
    pthread_mutex_destroy(&P->mu);
    pthread_cond_destroy(&P->cv);
    free(P);
}

static void pfor_run(pfor *P)
{
    for (;;) {
        int i0 = atomic_fetch_add(&P->next, P->chunk);
        if (i0 >= P->n) return;
        int i1 = i0 + P->chunk < P->n ? i0 + P->chunk : P->n;
        for (int i = i0; i < i1; i++) P->fn(P->ctx, i);
        pthread_mutex_lock(&P->mu);
        P->done += i1 - i0;
        if (P->done == P->n) pthread_cond_broadcast(&P->cv);
        pthread_mutex_unlock(&P->mu);
    }
}

static void *pfor_worker(void *arg)
{
    pfor_run(arg);
    pfor_release(arg);
    return NULL;
}

void rt_parallel_for(int n, void (*fn)(void *ctx, int i), void *ctx)
{
    int nthreads = rt_accel_threads();
    if (nthreads > n) nthreads = n;
    pfor *P = nthreads > 1 ? malloc(sizeof *P) : NULL;
    if (!P) { /* one thread, or no memory for more */
        for (int i = 0; i < n; i++) fn(ctx, i);
        return;
    }
    /* chunks: a few per thread, so a slow item or a descheduled thread leaves work to the others */
    P->n = n, P->chunk = n / (16 * nthreads) > 1 ? n / (16 * nthreads) : 1;
    P->fn = fn, P->ctx = ctx, P->done = 0;
    atomic_init(&P->next, 0);
    atomic_init(&P->refs, 1);
    pthread_mutex_init(&P->mu, NULL);
    pthread_cond_init(&P->cv, NULL);
    pthread_attr_t at;
    int detached = pthread_attr_init(&at) == 0;
    if (detached && pthread_attr_setdetachstate(&at, PTHREAD_CREATE_DETACHED) != 0) {
        pthread_attr_destroy(&at);
        detached = 0;
    }
    for (int i = 1; detached && i < nthreads; i++) {
        pthread_t th;
        atomic_fetch_add(&P->refs, 1);
        if (pthread_create(&th, &at, pfor_worker, P) != 0) atomic_fetch_sub(&P->refs, 1);
    }
    if (detached) pthread_attr_destroy(&at);
    pfor_run(P); /* this thread too: with no thread started it does every item */
    pthread_mutex_lock(&P->mu);
    while (P->done < n) pthread_cond_wait(&P->cv, &P->mu);
    pthread_mutex_unlock(&P->mu);
    pfor_release(P);
}

void rt_accel_free(rt_accel_tree *t)
{
    free(t->nodes);
    free(t->leaf_prims);
    memset(t, 0, sizeof *t);
}
