/* Traversal of the acceleration structure (host/accel, rt_node in layout.h).
 *
 * RT_ACCEL_NONE: every primitive is tested, in index order.
 * RT_ACCEL_OCTREE / RT_ACCEL_BBOX: iterative, front to back. At a node the
 * children's boxes are slab-tested against (tmin, nearest hit so far); the
 * nearest child is entered next and the others are pushed farthest first
 * with their entry distance, so they pop nearest first. A popped node whose
 * entry distance is beyond the nearest hit found since is skipped. In any-hit
 * mode (shadow rays) the first blocker ends the traversal.
 *
 * The stack has RT_NODE_STACK entries, a define from the host: at least the
 * exact worst case of the tree (host/accel/accel.c, tree_shape); the
 * generic program has a fixed maximum and the host uses it only for trees
 * that fit. If a push would
 * overflow it anyway, the overflow is counted (st->overflow) and that child's
 * whole subtree is tested linearly from its reference range (every node has
 * one, see host/accel/build.h): slower, never wrong.
 *
 * The octree keeps a primitive in every leaf its bounds overlap, so one ray
 * can meet it several times. A per-ray mailbox, the ids of the last
 * RT_MAILBOX primitives tested (a shift register in one int8/int16 vector:
 * one compare and one shuffle per reference), skips a repeat of any of them.
 * A primitive is met again mostly in the next few leaves along the ray, so
 * this catches nearly every repeat; one it misses is tested again, which
 * costs a test and cannot change the result (the hit, if any, is not nearer
 * than the nearest hit found). The bounding-box hierarchy references each
 * primitive once and needs no mailbox.
 *
 * Every primitive test takes the ray's own interval (tmin, tmax0), not
 * (tmin, nearest hit so far), and the hit is kept if nearer, or as near and
 * of a smaller primitive id: so the t found for a primitive does not depend
 * on the order of the tests (the torus solver clips its search to the
 * interval, and a different bracket gives a root different in the last bits),
 * nor does the winner of an exact tie (coincident surfaces, a shared edge),
 * and all three kinds, and camera-ray packets (packet.cl), which visit nodes
 * in another order, give identical images. */

/* Keeps hit (t, n) of primitive id if nearer than *hit, or as near and of a smaller id. */
static RT_HOT bool accel_keep(hit_t *hit, bool found, real t, real3 n, int id)
{
    if (!found || !(t < hit->t || (t == hit->t && id < hit->prim))) return false;
    hit->t = t;
    hit->prim = id;
    hit->n = n;
    return true;
}

/* Tests primitive i over the ray's own interval and keeps its hit if nearer. */
static RT_HOT bool accel_try(const scene_t *S, int i, real3 o, real3 d, real3 inv, real tmin, real tmax0, hit_t *hit,
                             uint *tests)
{
    real t;
    real3 nn;
    int id = i;
    (*tests)++;
    bool found = prim_hit(S, i, o, d, inv, tmin, tmax0, &t, &nn, &id);
    return accel_keep(hit, found, t, nn, id);
}

/* A leaf's reference j (layout.h rt_ref): its object's index, how it is
 * tested and the geometry tested (RT_REF_SPHERE, _TRIANGLE: the very test
 * prim_hit makes), from the reference's copy or, with slim references,
 * from the primitive itself. */
typedef struct ref_t {
    int prim, kind;
    __global const float *g;
} ref_t;

static RT_HOT ref_t ref_at(const scene_t *S, int j)
{
    ref_t r;
    if (S->frame->flags & RT_FRAME_SLIM_REFS) {
        r.prim = ((__global const int *)S->refs)[j];
        __global const rt_prim *p = S->prims + r.prim;
        r.kind = p->xform >= 0 || (p->flags & RT_PF_CUTOUT) ? RT_REF_OTHER
                 : p->type == RT_PRIM_SPHERE              ? RT_REF_SPHERE
                 : p->type == RT_PRIM_TRIANGLE            ? RT_REF_TRIANGLE
                                                          : RT_REF_OTHER;
        r.g = p->d;
    } else {
        __global const rt_ref *q = S->refs + j;
        r.prim = q->prim;
        r.kind = q->kind;
        r.g = q->g;
    }
    return r;
}

/* accel_try for a leaf's reference. */
static RT_HOT bool accel_try_ref(const scene_t *S, ref_t r, real3 o, real3 d, real3 inv, real tmin, real tmax0,
                                 hit_t *hit, uint *tests)
{
    real t;
    real3 nn;
    bool found;
    switch (r.kind) {
#ifdef RT_HAS_SPHERE
    case RT_REF_SPHERE: found = sphere_hit(r.g, o, d, tmin, tmax0, &t, &nn); break;
#endif
#ifdef RT_HAS_TRIANGLE
    case RT_REF_TRIANGLE: found = triangle_hit(r.g, o, d, tmin, tmax0, &t, &nn); break;
#endif
    default: return accel_try(S, r.prim, o, d, inv, tmin, tmax0, hit, tests);
    }
    (*tests)++;
    return accel_keep(hit, found, t, nn, r.prim);
}

#ifndef RT_NODE_STACK
#define RT_NODE_STACK 64
#endif
#ifndef RT_MAILBOX
#define RT_MAILBOX 8
#endif
#define RT_MAX_CHILDREN 8

/* Relative widening of each slab interval in t: a few ulps of the rounding
 * in (box - origin) / direction. Boxes are also padded on the host. */
#ifdef RT_DOUBLE
#define RT_SLAB_REL R(1e-14)
#else
#define RT_SLAB_REL R(1e-6)
#endif

/* any() of a comparison mask as an OR tree: PoCL compiles any() to a test
 * and a branch per lane (1.2-1.4x of a packet traversal's time went there). */
static RT_INLINE bool any4(int4 m)
{
    int2 b = m.lo | m.hi;
    return (b.x | b.y) < 0;
}
static RT_INLINE bool any8(int8 m) { return any4(m.lo | m.hi); }
static RT_INLINE bool any16(int16 m) { return any8(m.lo | m.hi); }

/* Which hierarchy: compiled in (RT_ACCEL_NONE, _BBOX, _OCTREE) or, in a
 * program built with RT_ACCEL_ANY, the frame's flags. */
#ifdef RT_ACCEL_ANY
#define ACCEL_NONE(F) (((F)->flags & RT_FRAME_NO_ACCEL) != 0)
#define ACCEL_OCTREE(F) (((F)->flags & RT_FRAME_OCTREE) != 0)
#elif defined(RT_ACCEL_NONE)
#define ACCEL_NONE(F) true
#define ACCEL_OCTREE(F) false
#elif defined(RT_ACCEL_OCTREE)
#define ACCEL_NONE(F) false
#define ACCEL_OCTREE(F) true
#else
#define ACCEL_NONE(F) false
#define ACCEL_OCTREE(F) false
#endif

#if defined(RT_ACCEL_OCTREE) || defined(RT_ACCEL_ANY)
#if RT_MAILBOX == 16
typedef int16 mailbox_t;
#define MAILBOX_ANY any16
#define MAILBOX_PUSH(m, i) ((m) = (int16)((i), (m).s0123, (m).s456789ab, (m).scde))
#elif RT_MAILBOX == 8
typedef int8 mailbox_t;
#define MAILBOX_ANY any8
#define MAILBOX_PUSH(m, i) ((m) = (int8)((i), (m).s0123, (m).s456))
#elif RT_MAILBOX == 4
typedef int4 mailbox_t;
#define MAILBOX_ANY any4
#define MAILBOX_PUSH(m, i) ((m) = (int4)((i), (m).s012))
#else
#error "RT_MAILBOX must be 4, 8 or 16"
#endif
#define MAILBOX_SEEN(m, i) MAILBOX_ANY((m) == (mailbox_t)(i))
#else
typedef int mailbox_t; /* unused */
#endif

#ifndef RT_ACCEL_NONE
/* The slab test, written once for a type T of ray coordinates: real (one
 * ray, node_enter) or a vector of lanes (a camera-ray packet, packet.cl), so
 * a ray computes the same bits either way. M is T's comparison type. Entry
 * distance *tnear of the rays o + t d (inv = 1/d) into box lo..hi within
 * (tmin, tmax); true (M) where they enter. */
#define RT_DEFINE_SLAB(NAME, T, M)                                                                                  \
    static RT_INLINE M NAME(T lox, T loy, T loz, T hix, T hiy, T hiz, T ox, T oy, T oz, T ix, T iy, T iz, T tmin, \
                            T tmax, T *tnear)                                                                     \
    {                                                                                                             \
        T x0 = (lox - ox) * ix, x1 = (hix - ox) * ix;                                                             \
        T y0 = (loy - oy) * iy, y1 = (hiy - oy) * iy;                                                             \
        T z0 = (loz - oz) * iz, z1 = (hiz - oz) * iz;                                                             \
        T tn = SLAB_MAX(SLAB_MAX(SLAB_MIN(x0, x1), SLAB_MIN(y0, y1)), SLAB_MIN(z0, z1));                          \
        T tf = SLAB_MIN(SLAB_MIN(SLAB_MAX(x0, x1), SLAB_MAX(y0, y1)), SLAB_MAX(z0, z1));                          \
        tn = SLAB_MAX(tn - fabs(tn) * RT_SLAB_REL, tmin);                                                         \
        tf = SLAB_MIN(tf + fabs(tf) * RT_SLAB_REL, tmax);                                                         \
        *tnear = tn;                                                                                              \
        return tn <= tf;                                                                                          \
    }
/* min and max for the slab test, whose operands are never NaN (inv is
 * finite, the boxes are finite; tmin, tmax are not NaN): a compare and a
 * select, one instruction on a CPU, where fmin/fmax cost three (their NaN
 * rule). Scalar and vector alike (?: selects lane by lane on vectors). */
#define SLAB_MIN(a, b) ((a) < (b) ? (a) : (b))
#define SLAB_MAX(a, b) ((a) > (b) ? (a) : (b))
RT_DEFINE_SLAB(slab_enter, real, int)

/* Entry distance of the ray into node nd's box within (tmin, tmax). */
static RT_INLINE bool node_enter(__global const rt_node *nd, real3 o, real3 inv, real tmin, real tmax, real *tnear)
{
    return slab_enter(nd->lo[0], nd->lo[1], nd->lo[2], nd->hi[0], nd->hi[1], nd->hi[2], o.x, o.y, o.z, inv.x, inv.y,
                      inv.z, tmin, tmax, tnear);
}

/* Tests refs[first, first + count) (inv: slab_inv(d)). True when any-hit
 * mode found a blocker. */
static RT_HOT bool accel_refs(const scene_t *S, int first, int count, real3 o, real3 d, real3 inv, real tmin,
                              real tmax0, hit_t *hit, bool any_hit, uint *tests, mailbox_t *mb)
{
    for (int j = 0; j < count; j++) {
        ref_t r = ref_at(S, first + j);
#if defined(RT_ACCEL_OCTREE) || defined(RT_ACCEL_ANY)
        if (ACCEL_OCTREE(S->frame)) {
            if (MAILBOX_SEEN(*mb, r.prim)) continue;
            MAILBOX_PUSH(*mb, r.prim);
        }
#endif
        if (accel_try_ref(S, r, o, d, inv, tmin, tmax0, hit, tests) && any_hit) return true;
    }
    return false;
}
#endif

static void accel_traverse(const scene_t *S, real3 o, real3 d, real tmin, hit_t *hit, bool any, uint *visits,
                           uint *tests, stats_t *st)
{
    real tmax0 = hit->t;
#if defined(RT_ACCEL_NONE) || defined(RT_ACCEL_ANY)
    if (ACCEL_NONE(S->frame)) {
        int n = S->frame->nprims;
        real3 inv = slab_inv(d);
        for (int i = 0; i < n; i++) {
            if (accel_try(S, i, o, d, inv, tmin, tmax0, hit, tests) && any) return;
        }
        return;
    }
#endif
#ifndef RT_ACCEL_NONE
    __global const rt_node *nodes = S->nodes;
    real3 inv = slab_inv(d);
    real tn;
    (*visits)++;
    if (!node_enter(nodes, o, inv, tmin, hit->t, &tn)) return;
    mailbox_t mb = (mailbox_t)(-1);
    int stack_node[RT_NODE_STACK];
    real stack_t[RT_NODE_STACK];
    int sp = 0;
    int cur = 0;
    for (;;) {
        __global const rt_node *nd = nodes + cur;
        int fc = nd->first_child;
        int next = -1;
        if (fc < 0) {
            if (accel_refs(S, nd->first_prim, nd->nprims, o, d, inv, tmin, tmax0, hit, any, tests, &mb)) return;
        } else {
            int nc = min(nd->nchildren, RT_MAX_CHILDREN);
            int ids[RT_MAX_CHILDREN];
            real ts[RT_MAX_CHILDREN];
            int m = 0;
            for (int c = 0; c < nc; c++) {
                real t;
                if (node_enter(nodes + fc + c, o, inv, tmin, hit->t, &t)) {
                    int j = m++;
                    while (j > 0 && ts[j - 1] > t) {
                        ts[j] = ts[j - 1];
                        ids[j] = ids[j - 1];
                        j--;
                    }
                    ts[j] = t;
                    ids[j] = fc + c;
                }
            }
            if (m > 0) {
                next = ids[0];
                for (int j = m - 1; j >= 1; j--) {
                    if (sp < RT_NODE_STACK) {
                        stack_node[sp] = ids[j];
                        stack_t[sp] = ts[j];
                        sp++;
                    } else {
                        st->overflow++;
                        __global const rt_node *c = nodes + ids[j];
                        if (accel_refs(S, c->first_prim, c->nprims, o, d, inv, tmin, tmax0, hit, any, tests, &mb))
                            return;
                    }
                }
            }
        }
        while (next < 0 && sp > 0) {
            sp--;
            if (stack_t[sp] <= hit->t) next = stack_node[sp];
        }
        if (next < 0) return;
        cur = next;
        (*visits)++;
    }
#endif
}
