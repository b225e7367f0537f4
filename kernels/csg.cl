/* CSG objects (extensions.md 5; the manual's "Constructive Solid Geometry").
 *
 * A CSG object is one top-level prim (RT_PRIM_CSG) whose d[0] holds its root
 * node (layout.h rt_csg_node); its members are ordinary prims after the
 * top-level objects. It is visible only on its members' surfaces:
 *
 *   csg_hit: intersect the ray with every member in (lo, tmax); the nearest
 *   member hit(s) make an event at t. Classify the event: the tree is
 *   evaluated for the points just before and just after t (csg_eval); if the
 *   two differ, t is on the boundary of the solid and is the hit; otherwise
 *   the ray is cast on from just past t (lo = t + tol). The loop is bounded
 *   (below). A ray that misses the object's padded box has no event that
 *   could be a hit and is answered at once (by prim_hit, before csg_hit is
 *   called); a member's hit past the new lo
 *   found by an earlier pass is reused rather than recomputed, with the same
 *   bits (csg_cacheable).
 *
 * Classification. A member hit at the event is inside its solid just after t
 * when the ray enters it (d . n < 0, n its outward normal) and just before
 * when it leaves; every other member is classified by its inside test at the
 * point (X_inside of prim_*.cl, in its object space; open cylinders and cones
 * are closed solids there, a triangle contains nothing). All members hit
 * within tol of the nearest one belong to the same event, so coincident faces
 * (a box minus a box sharing a face) are crossed together and leave no film
 * or hole. Each event is decided on its own from the geometry at the point:
 * nothing is accumulated along the ray (no parity), so a ray starting on a
 * surface, a grazing hit or a lost root cannot corrupt the rest of the ray.
 * A triangle is classified like a surface whose inside is behind its normal,
 * so it shows exactly where the tree's value depends on it (in a union where
 * it is outside the other operand, in an intersection where it is inside).
 *
 * Normal: the member's, turned so that it points out of the resulting solid
 * (against the ray when the ray enters the solid, along it when it leaves):
 * on a subtracted operand's surface that is into the removed volume. *id is
 * the member, so shading uses the member's material.
 *
 * Tolerance: tol(t) = (RT_CSG_REL (|o|max + |t| |d|) + frame eps) / |d| in t,
 * a few ten float ulps of the length scale: more than the error of two
 * computations of one surface (member transforms differ), less than the
 * spawn offset of shade.cl (RT_OFF_REL = 1e-5 relative), so a secondary ray
 * from a CSG surface does not re-find it, and surfaces closer than tol count
 * as one. Hits within tol of tmin are skipped (a ray starting on a surface).
 *
 * Loop bound: a ray crosses each convex member at most twice, a torus four
 * times, a triangle once; the host stores that sum plus 2 in each node
 * (rt_csg_node.loop), and the frame's csg_loop (host/api/features.c) caps it. A
 * ray with events left after that many is counted in stats loop_limit
 * (--stats "loop bounds reached") and reports no hit; never a silent loop.
 *
 * Inverted solids (manual: "results may not be what was expected"): inv A is
 * unbounded, but only A's surface is drawn, with its normal turned inward;
 * the object's bounds are A's. A camera outside A is inside the inverted
 * solid, and so are the lights: nothing is "filled in", the scene renders as
 * if A were there with inward normals, and shadows fall as A's would. */

#ifndef RT_CSG_GROUP
#define RT_CSG_GROUP 4 /* members one event can hold (more coincident ones are classified by their inside tests) */
#endif

#ifdef RT_DOUBLE
#define RT_CSG_REL R(1e-13)
#else
#define RT_CSG_REL R(4e-6)
#endif

/* Is p (world) inside member i's solid? */
static RT_INLINE bool csg_member_inside(const scene_t *S, int i, real3 p)
{
    __global const rt_prim *q = S->prims + i;
    __global const float *g = q->d;
#ifdef RT_HAS_XFORM
    if (q->xform >= 0) p = xf_point(S->xforms[q->xform].m, p);
#endif
    switch (q->type) {
#ifdef RT_HAS_SPHERE
    case RT_PRIM_SPHERE: return sphere_inside(g, q->flags, p);
#endif
#ifdef RT_HAS_BOX
    case RT_PRIM_BOX: return box_inside(g, q->flags, p);
#endif
#ifdef RT_HAS_CYLINDER
    case RT_PRIM_CYLINDER: return cylinder_inside(g, q->flags, p);
#endif
#ifdef RT_HAS_CONE
    case RT_PRIM_CONE: return cone_inside(g, q->flags, p);
#endif
#ifdef RT_HAS_TORUS
    case RT_PRIM_TORUS: return torus_inside(g, q->flags, p);
#endif
    default: return false; /* a triangle has no inside */
    }
}

/* A leaf's value at the event: bit 0 inside just before it, bit 1 just after. */
static RT_INLINE int csg_leaf(const scene_t *S, int c, real3 p, const int *gid, const int *gent, int ng)
{
    if (c == RT_CSG_EMPTY) return 0;
    int m = RT_CSG_MEMBER(c);
    for (int k = 0; k < ng; k++)
        if (gid[k] == m) return gent[k] ? 2 : 1;
    return csg_member_inside(S, m, p) ? 3 : 0;
}

/* The tree's value (bits as csg_leaf) for nodes [first, root] in evaluation
 * order; node results on a stack of 2-bit entries (the host keeps it within
 * RT_CSG_STACK). */
static int csg_eval(const scene_t *S, int first, int root, real3 p, const int *gid, const int *gent, int ng)
{
    ulong stk = 0;
    for (int k = first; k <= root; k++) {
        __global const rt_csg_node *nd = S->csg_nodes + k;
        int op = nd->op, c0 = nd->child[0], c1 = nd->child[1];
        int a, b;
        /* the subtree evaluated last is on top */
        if (op & RT_CSG_SWAP) {
            if (c0 >= 0) {
                a = (int)(stk & 3UL);
                stk >>= 2;
            } else {
                a = csg_leaf(S, c0, p, gid, gent, ng);
            }
            if (c1 >= 0) {
                b = (int)(stk & 3UL);
                stk >>= 2;
            } else {
                b = csg_leaf(S, c1, p, gid, gent, ng);
            }
        } else {
            if (c1 >= 0) {
                b = (int)(stk & 3UL);
                stk >>= 2;
            } else {
                b = csg_leaf(S, c1, p, gid, gent, ng);
            }
            if (c0 >= 0) {
                a = (int)(stk & 3UL);
                stk >>= 2;
            } else {
                a = csg_leaf(S, c0, p, gid, gent, ng);
            }
        }
        int v;
        switch (op & RT_CSG_OP_MASK) {
        case RT_CSG_OP_UNION: v = a | b; break;
        case RT_CSG_OP_INTERSECTION: v = a & b; break;
        case RT_CSG_OP_DIFFERENCE: v = a & ~b & 3; break;
        case RT_CSG_OP_XOR: v = a ^ b; break;
        default: v = ~a & 3; break; /* inv */
        }
        stk = (stk << 2) | (ulong)v;
    }
    return (int)(stk & 3UL);
}

/* Members whose nearest hit csg_hit remembers between events (the first
 * RT_CSG_CACHE of an object). A member's hit in (lo, tmax) is the smallest
 * of a set of roots that does not depend on lo for the sphere, box,
 * triangle, cylinder and cone tests (each picks the first root past lo), so
 * while the remembered hit is past the next lo it is what a new test would
 * return, bit for bit, and a member with no hit past some lo has none past a
 * larger one. Not the torus (its solver brackets roots within the interval)
 * nor a cut-out member (its search steps on from each cut point). */
#ifndef RT_CSG_CACHE
#define RT_CSG_CACHE 8
#endif

static RT_INLINE bool csg_cacheable(const scene_t *S, int m)
{
    __global const rt_prim *q = S->prims + m;
#ifdef RT_CUTOUT
    if (q->flags & RT_PF_CUTOUT) return false;
#endif
    return q->type != RT_PRIM_TORUS;
}

/* The ray's first boundary point of CSG object i in (tmin, tmax), for a
 * ray that enters its box (csg_box_enter, tested by the caller). */
static RT_RARE bool csg_hit(const scene_t *S, int i, real3 o, real3 d, real tmin, real tmax, real *t, real3 *n,
                            int *id)
{
    int root = as_int(S->prims[i].d[0]);
    __global const rt_csg_node *R = S->csg_nodes + root;
    int first = R->first_prim, end = R->first_prim + R->nprims, first_node = R->first_node;
    int bound = min(R->loop, S->frame->csg_loop);
    real dl = length(d);
    if (!(dl > R(0))) return false;
    real3 ao = fabs(o);
    real so = fmax(fmax(ao.x, ao.y), ao.z);
    real eps = (real)S->frame->eps;
    real lo = tmin + (RT_CSG_REL * (so + fabs(tmin) * dl) + eps) / dl;
    /* bit k of known: member first + k's nearest hit past an earlier lo is
     * remembered; of had: it has one, ct[k] at cn[k] (csg_cacheable) */
    uint known = 0, had = 0;
    real ct[RT_CSG_CACHE];
    real3 cn[RT_CSG_CACHE];
    for (int it = 0;; it++) {
        int gid[RT_CSG_GROUP], gent[RT_CSG_GROUP];
        real gt[RT_CSG_GROUP];
        real3 gn[RT_CSG_GROUP];
        int ng = 0;
        real best = tmax, reach = RT_INF; /* reach: best + tol(best) */
        for (int m = first; m < end; m++) {
            real tm;
            real3 nm;
            int c = m - first;
            uint bit = c < RT_CSG_CACHE ? 1u << c : 0u;
            if (known & bit) {
                if (!(had & bit)) continue; /* no hit past an earlier lo */
                if (ct[c] > lo) {
                    tm = ct[c], nm = cn[c];
                } else if (!prim_surface_hit(S, m, o, d, lo, tmax, &tm, &nm)) {
                    had &= ~bit;
                    continue;
                } else {
                    ct[c] = tm, cn[c] = nm;
                }
            } else {
                bool hm = prim_surface_hit(S, m, o, d, lo, tmax, &tm, &nm);
                if (bit && csg_cacheable(S, m)) {
                    known |= bit;
                    if (hm) {
                        had |= bit;
                        ct[c] = tm, cn[c] = nm;
                    }
                }
                if (!hm) continue;
            }
            if (tm < best) {
                best = tm;
                reach = best + (RT_CSG_REL * (so + best * dl) + eps) / dl;
                int k2 = 0;
                for (int k = 0; k < ng; k++)
                    if (gt[k] <= reach) {
                        gid[k2] = gid[k], gent[k2] = gent[k], gt[k2] = gt[k], gn[k2] = gn[k];
                        k2++;
                    }
                ng = k2;
            }
            if (!(tm <= reach)) continue;
            int k = ng;
            if (ng == RT_CSG_GROUP) { /* full: replace the farthest if this one is nearer */
                k = 0;
                for (int j = 1; j < ng; j++)
                    if (gt[j] > gt[k]) k = j;
                if (!(tm < gt[k])) continue;
            } else {
                ng++;
            }
            gid[k] = m, gent[k] = dot(nm, d) < R(0), gt[k] = tm, gn[k] = nm;
        }
        if (ng == 0) return false;
        if (it >= bound) {
            (*S->loop_limit)++;
            return false;
        }
        int k0 = 0; /* the nearest; ties: the first member */
        for (int k = 1; k < ng; k++)
            if (gt[k] < gt[k0] || (gt[k] == gt[k0] && gid[k] < gid[k0])) k0 = k;
        real th = gt[k0];
        real3 p = fma((real3)(th), d, o);
        int v = csg_eval(S, first_node, root, p, gid, gent, ng);
        if ((v & 1) != (v >> 1)) {
            real3 nn = gn[k0];
            bool entering = (v >> 1) != 0;
            if ((dot(nn, d) < R(0)) != entering) nn = -nn;
            *t = th;
            *n = nn;
            *id = gid[k0];
            return true;
        }
        lo = th + (RT_CSG_REL * (so + th * dl) + eps) / dl;
    }
}
