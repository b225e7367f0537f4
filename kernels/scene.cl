/* Ray-scene intersection: transforms, the per-type dispatch, traversal of
 * the acceleration structure, and any-hit shadow queries. */

typedef struct scene_t {
    __global const rt_prim *prims;
    __global const rt_xform *xforms;
    __global const rt_dev_material *materials;
    __global const rt_dev_light *lights;
    __global const rt_node *nodes;
    __global const rt_ref *refs; /* the leaves' references (layout.h) */
    __constant const rt_frame *frame;
    __global const rt_dev_texture *textures; /* maps (maps.cl) */
    __global const float *texels;
    __global const rt_dev_pattern *patterns;
    __global const float4 *gradients;
    uint *loop_limit; /* the ray's stats_t.loop_limit (cut-out loops in prim_hit, CSG loops in csg.cl) */
    __global const rt_csg_node *csg_nodes; /* CSG trees (csg.cl) */
    __global const int4 *pf_code;          /* -pf summation functions (pattern.cl) */
} scene_t;

typedef struct stats_t {
    uint rays, shadow_rays, visits, tests, max_visits, max_tests, overflow, loop_limit;
} stats_t;

typedef struct hit_t {
    real t;
    int prim;
    real3 n; /* world geometric normal (outward; (v1-v0)x(v2-v0) for triangles), unit */
} hit_t;

static RT_INLINE real3 xf_point(__global const float *m, real3 p)
{
    return (real3)(m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3], m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
                   m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]);
}

static RT_INLINE real3 xf_vector(__global const float *m, real3 v)
{
    return (real3)(m[0] * v.x + m[1] * v.y + m[2] * v.z, m[4] * v.x + m[5] * v.y + m[6] * v.z,
                   m[8] * v.x + m[9] * v.y + m[10] * v.z);
}

/* object normal -> world: transpose of the world-to-object 3x3 (the inverse transpose of object-to-world) */
static RT_INLINE real3 xf_normal(__global const float *m, real3 n)
{
    return (real3)(m[0] * n.x + m[4] * n.y + m[8] * n.z, m[1] * n.x + m[5] * n.y + m[9] * n.z,
                   m[2] * n.x + m[6] * n.y + m[10] * n.z);
}

#include "maps.cl"

/* Nearest hit in (tmin, tmax) of the shape of primitive p (geometry g),
 * ray o + t d in its own space; *n unnormalised, in that space. */
static RT_HOT bool shape_hit(__global const rt_prim *p, __global const float *g, real3 o, real3 d, real tmin,
                             real tmax, real *t, real3 *n)
{
    switch (p->type) {
#ifdef RT_HAS_SPHERE
    case RT_PRIM_SPHERE: return sphere_hit(g, o, d, tmin, tmax, t, n);
#endif
#ifdef RT_HAS_TRIANGLE
    case RT_PRIM_TRIANGLE: return triangle_hit(g, o, d, tmin, tmax, t, n);
#endif
#ifdef RT_HAS_BOX
    case RT_PRIM_BOX: return box_hit(g, o, d, tmin, tmax, t, n);
#endif
#ifdef RT_HAS_CYLINDER
    case RT_PRIM_CYLINDER: return cylinder_hit(g, p->flags, o, d, tmin, tmax, t, n);
#endif
#ifdef RT_HAS_CONE
    case RT_PRIM_CONE: return cone_hit(g, p->flags, o, d, tmin, tmax, t, n);
#endif
#ifdef RT_HAS_TORUS
    case RT_PRIM_TORUS: return torus_hit(g, o, d, tmin, tmax, t, n);
#endif
    default: return false;
    }
}

#ifdef RT_CUTOUT
/* The search past a cut-out hit at *t: on along the ray within the
 * primitive, at most RT_CUT_LOOPS more times. Not inlined, and the loop is
 * here only: in a loop around the dispatch the compiler hoists every shape's
 * setup that depends on o and d alone (the torus's square roots and
 * division, the cone's) out of the loop, so every test of any primitive
 * paid for all of them. */
static __attribute__((noinline)) bool cut_search(const scene_t *S, __global const rt_prim *p, real3 o, real3 d,
                                                 real tmax, real *t, real3 *n)
{
    for (int cut = 0;; cut++) {
        if (cut == RT_CUT_LOOPS) {
            (*S->loop_limit)++;
            return false;
        }
        real tmin = *t + *t * RT_CUT_ADVANCE;
        if (!shape_hit(p, p->d, o, d, tmin, tmax, t, n)) return false;
        if (!map_cut(S, p, o + *t * d, *n)) return true;
    }
}
#endif

/* Nearest hit of primitive i (not a CSG object) in (tmin, tmax); *n
 * unnormalised world normal. A cut-out point (RT_PF_CUTOUT, maps.cl) is no
 * hit: the search goes on past it within the primitive (cut_search). */
static RT_HOT bool prim_surface_hit(const scene_t *S, int i, real3 o, real3 d, real tmin, real tmax, real *t,
                                    real3 *n)
{
    __global const rt_prim *p = S->prims + i;
#ifdef RT_HAS_XFORM
    __global const float *m = 0;
    if (p->xform >= 0) {
        m = S->xforms[p->xform].m;
        o = xf_point(m, o);
        d = xf_vector(m, d);
    }
#endif
    bool h = shape_hit(p, p->d, o, d, tmin, tmax, t, n);
#ifdef RT_CUTOUT
    if (h && (p->flags & RT_PF_CUTOUT) && map_cut(S, p, o + *t * d, *n)) h = cut_search(S, p, o, d, tmax, t, n);
#endif
#ifdef RT_HAS_XFORM
    if (h && m) *n = xf_normal(m, *n);
#endif
    return h;
}

/* 1/d for the slab tests. 1/0 = inf would give 0 * inf = NaN for an origin
 * on a slab plane; a finite huge value gives 0 there and keeps every other
 * sign right. */
static RT_INLINE real3 slab_inv(real3 d) { return clamp(R(1) / d, (real3)(-RT_REAL_MAX), (real3)(RT_REAL_MAX)); }

#ifdef RT_HAS_CSG
static bool csg_hit(const scene_t *S, int i, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n, int *id);

/* Does the ray o + t d (inv: slab_inv(d)) meet CSG object's box b (its
 * d[1..6], padded by the host: pack.c csg_kernel_box) within (tmin, tmax)?
 * Every boundary point lies in it, so a ray that misses it has no hit and
 * no event that could be one (csg.cl). The widening covers the rounding of
 * the entry and exit distances. Tested here, before the call of csg_hit:
 * most CSG objects tested in a leaf are missed by the ray. Packets test it
 * lane by lane with the same arithmetic (packet.cl csg_box_lanes). */
#ifdef RT_DOUBLE
#define RT_CSG_BOX_REL R(1e-12)
#else
#define RT_CSG_BOX_REL R(1e-5)
#endif
#define CSG_MIN(a, b) ((a) < (b) ? (a) : (b)) /* a compare and a select (fmin: three) */
#define CSG_MAX(a, b) ((a) > (b) ? (a) : (b))
static RT_INLINE bool csg_box_enter(__global const float *b, real3 o, real3 inv, real tmin, real tmax)
{
    real3 t0 = ((real3)(b[0], b[1], b[2]) - o) * inv, t1 = ((real3)(b[3], b[4], b[5]) - o) * inv;
    real3 n3 = CSG_MIN(t0, t1), f3 = CSG_MAX(t0, t1);
    real tn = CSG_MAX(CSG_MAX(n3.x, n3.y), n3.z), tf = CSG_MIN(CSG_MIN(f3.x, f3.y), f3.z);
    tn -= fabs(tn) * RT_CSG_BOX_REL;
    tf += fabs(tf) * RT_CSG_BOX_REL;
    /* a NaN (inf - inf of an overflowed distance) takes the bound: the ray enters */
    return CSG_MAX(tn, tmin) <= CSG_MIN(tf, tmax);
}
#endif

/* Nearest hit of top-level object i in (tmin, tmax); *n unnormalised world
 * normal; *id the primitive whose surface was hit (i itself, or for a CSG
 * object the member, csg.cl). inv: slab_inv(d), for a CSG object's box. */
static RT_HOT bool prim_hit(const scene_t *S, int i, real3 o, real3 d, real3 inv, real tmin, real tmax, real *t,
                            real3 *n, int *id)
{
#ifdef RT_HAS_CSG
    if (S->prims[i].type == RT_PRIM_CSG)
        return csg_box_enter(S->prims[i].d + 1, o, inv, tmin, tmax) && csg_hit(S, i, o, d, tmin, tmax, t, n, id);
#endif
    return prim_surface_hit(S, i, o, d, tmin, tmax, t, n);
}

static RT_INLINE void stats_ray(stats_t *st, uint visits, uint tests)
{
    st->rays++;
    st->visits += visits;
    st->tests += tests;
    st->max_visits = max(st->max_visits, visits);
    st->max_tests = max(st->max_tests, tests);
}

/* A nearest-hit query is done: its counts go to the ray's stats, the normal
 * is made unit. True when something was hit. */
static RT_INLINE bool scene_hit_done(hit_t *hit, uint visits, uint tests, stats_t *st)
{
    stats_ray(st, visits, tests);
    if (hit->prim < 0) return false;
    hit->n = normalize(hit->n);
    return true;
}

#include "accel.cl"

/* Nearest hit along o + t d, t in (tmin, tmax). */
static bool scene_intersect(const scene_t *S, real3 o, real3 d, real tmin, real tmax, hit_t *hit, stats_t *st)
{
    hit->t = tmax;
    hit->prim = -1;
    uint visits = 0, tests = 0;
    accel_traverse(S, o, d, tmin, hit, false, &visits, &tests, st);
    return scene_hit_done(hit, visits, tests, st);
}

/* Is anything on o + t d for t in (tmin, tmax)? Stops at the first blocker. */
static bool scene_occluded(const scene_t *S, real3 o, real3 d, real tmin, real tmax, stats_t *st)
{
    hit_t hit;
    hit.t = tmax;
    hit.prim = -1;
    uint visits = 0, tests = 0;
    accel_traverse(S, o, d, tmin, &hit, true, &visits, &tests, st);
    stats_ray(st, visits, tests);
    st->shadow_rays++;
    return hit.prim >= 0;
}

#if RT_TRACE_PACKETS
#include "packet.cl" /* after scene_occluded: a sparse packet's rays go one by one */
#endif
