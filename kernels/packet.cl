/* Camera-ray packets: RT_PACKET (4, 8 or 16: it divides RT_RUN) rays traverse the
 * acceleration structure together (render.cl: the camera rays of RT_PACKET
 * neighbouring pixels, a 4 x 4 tile for 16 in the batch renders' launch
 * order; host/api/features.c decides when).
 *
 * Neighbouring camera rays are coherent: they cross nearly the same nodes in
 * nearly the same order. PoCL runs a work-item as scalar code, but explicit
 * vector types are vectorised, so a packet holds its rays' coordinates in
 * vectors of lanes (lanef, one lane a ray) and slab-tests a box for all of
 * them in one go: a node's data is fetched and its children ordered once per
 * packet instead of once per ray. A child is entered when any lane that
 * entered its parent enters it, with the mask of those lanes; its children
 * are tested for those lanes only. Children are taken front to back by the
 * smallest entry distance over their lanes; a popped node is skipped by the
 * lanes whose nearest hit is nearer than their entry distance, and
 * altogether when that is every lane. In a leaf, an untransformed sphere or
 * triangle without a cut-out map is tested for every lane of the mask at
 * once (sphere_lanes, triangle_lanes: the scalar tests' operations on
 * lanes); any other primitive (CSG object, transformed or cut-out
 * primitive, the other types) is tested lane by lane with the scalar code
 * (accel_try), so every feature works unchanged. A lane's hit normal is
 * computed once at the end, from its nearest primitive.
 *
 * A lane's hit is bit for bit what scene_intersect finds for that ray: its
 * slab tests are node_enter's arithmetic (RT_DEFINE_SLAB, lane by lane) with
 * its own nearest hit as the bound, so it enters every node that holds its
 * nearest primitive (the entry distance is at most that hit's t, and node
 * boxes are padded, accel.c), hence tests it; every primitive it tests is
 * tested with the same arithmetic over the ray's own interval (the lane
 * tests do the scalar tests' IEEE operations in the same order, unfused:
 * FP_CONTRACT OFF in both); and ties go to
 * the smaller primitive id (accel_try), so the order of the tests does not
 * matter, nor does a repeated test of one primitive (the octree references
 * a primitive from every leaf it overlaps; the lane tests keep no
 * mailbox). Only its node-visit and primitive-test counts differ from the
 * scalar traversal's: they count the nodes the packet entered with the lane
 * in the mask and the primitives tested for it.
 *
 * Float only (host: not with --precision double), octree and bbox only. */

#ifdef RT_DOUBLE
#error "RT_PACKET is for float kernels"
#endif

/* Lane vectors wider than the CPU's registers (float16 without AVX-512) are
 * split by the compiler; clang warns that their calling convention differs
 * (-Wpsabi) once per use, which PoCL prints on stderr on a cold build. They
 * never cross a binary boundary, so the warning does not apply. */
#ifdef __clang__
#pragma clang diagnostic ignored "-Wpsabi"
#endif

#if RT_PACKET == 4
typedef float4 lanef;
typedef int4 lanei;
#define LANES_LOAD vload4
#define LANES_STORE vstore4
#elif RT_PACKET == 8
typedef float8 lanef;
typedef int8 lanei;
#define LANES_LOAD vload8
#define LANES_STORE vstore8
#elif RT_PACKET == 16
typedef float16 lanef;
typedef int16 lanei;
#define LANES_LOAD vload16
#define LANES_STORE vstore16
#else
#error "RT_PACKET must be 1, 4, 8 or 16"
#endif

RT_DEFINE_SLAB(slab_lanes, lanef, lanei)

/* Whether any lane of mask m is set (accel.cl any4, any8, any16: not any()). */
#if RT_PACKET == 16
#define lanes_any any16
#elif RT_PACKET == 8
#define lanes_any any8
#else
#define lanes_any any4
#endif

/* Smallest lane of v (no lane is NaN): compare-and-select, as SLAB_MIN. */
static RT_INLINE float lanes_min(lanef v)
{
#if RT_PACKET == 16
    float8 a = SLAB_MIN(v.lo, v.hi);
    float4 b = SLAB_MIN(a.lo, a.hi);
#elif RT_PACKET == 8
    float4 b = SLAB_MIN(v.lo, v.hi);
#else
    float4 b = v;
#endif
    float2 c = SLAB_MIN(b.lo, b.hi);
    return SLAB_MIN(c.x, c.y);
}

/* A packet's rays, one a lane, and each lane's nearest hit so far. */
typedef struct packet_t {
    lanef ox, oy, oz, dx, dy, dz;
    lanef ix, iy, iz; /* slab_inv(d) */
#ifdef RT_HAS_TRIANGLE
    lanei kx, ky, kz; /* triangle_hit's axes of each ray, */
    lanef sx, sy, sz; /* its shear */
    lanei tri_ok;     /* and whether d[kz] > 0 */
    int tri_same;     /* every lane has the same kx ky kz: */
    int kx0, ky0, kz0; /* those */
    lanef okx, oky, okz; /* o[kx], o[ky], o[kz] of each lane */
#endif
    lanef ht;    /* nearest hit t (RT_INF: none yet) */
    lanei hp;    /* its primitive id (-1: none) */
    lanei stale; /* its normal is still to compute (found by a lane test) */
    lanei tests; /* minus the lane tests made for each lane */
} packet_t;

/* Child c's slab test for the lanes of mask m: their entry distances in
 * *tn (NaN in the other lanes), and the mask of the lanes that enter. */
static RT_INLINE lanei packet_enter(__global const rt_node *nd, const packet_t *P, lanei m, lanef *tn)
{
    lanef t;
    lanei in = slab_lanes((lanef)(nd->lo[0]), (lanef)(nd->lo[1]), (lanef)(nd->lo[2]), (lanef)(nd->hi[0]),
                          (lanef)(nd->hi[1]), (lanef)(nd->hi[2]), P->ox, P->oy, P->oz, P->ix, P->iy, P->iz,
                          (lanef)(0), P->ht, &t) &
                m;
    *tn = select((lanef)(NAN), t, in);
    return in;
}

#ifdef RT_HAS_SPHERE
/* sphere_hit over (0, inf) for every lane: its t in *t where it hits. */
static RT_INLINE lanei sphere_lanes(const __global float *g, const packet_t *P, lanef *t)
{
#pragma OPENCL FP_CONTRACT OFF
    float r = fabs(g[3]);
    lanef dx = P->dx, dy = P->dy, dz = P->dz;
    lanef a = dx * dx + dy * dy + dz * dz;
    lanef fx = P->ox - g[0], fy = P->oy - g[1], fz = P->oz - g[2];
    lanef b = -(fx * dx + fy * dy + fz * dz);
    lanef ba = b / a;
    lanef lx = fma(ba, dx, fx), ly = fma(ba, dy, fy), lz = fma(ba, dz, fz);
    lanef disc = a * (r * r - (lx * lx + ly * ly + lz * lz));
    lanef q = b + copysign(sqrt(disc), b);
    lanef u0 = ((fx * fx + fy * fy + fz * fz) - r * r) / q, u1 = q / a;
    lanei sw = u0 > u1;
    lanei qz = q == (lanef)(0);
    lanef t0 = select(select(u0, u1, sw), (lanef)(0), qz), t1 = select(select(u1, u0, sw), (lanef)(0), qz);
    lanei in0 = t0 > (lanef)(0) & t0 < (lanef)(RT_INF);
    lanei in1 = t1 > (lanef)(0) & t1 < (lanef)(RT_INF);
    *t = select(t1, t0, in0);
    return (a > (lanef)(0)) & ~(disc < (lanef)(0)) & (in0 | in1);
}
#endif

#ifdef RT_HAS_TRIANGLE
/* Lane k of x y z by the axis index in lane k of a (0, 1 or 2). */
static RT_INLINE lanef lanes_pick(lanei a, lanef x, lanef y, lanef z)
{
    return select(select(x, y, a == (lanei)(1)), z, a == (lanei)(2));
}

/* triangle_hit over (0, inf) for every lane: its t in *t where it hits. The
 * vertices relative to each lane's origin, on that lane's axes kx ky kz: by
 * index when every lane has the same axes (coherent rays nearly always do),
 * else picked lane by lane; the same values either way. */
static RT_INLINE lanei triangle_lanes(const __global float *g, const packet_t *P, lanef *t)
{
#pragma OPENCL FP_CONTRACT OFF
    lanef Akx, Aky, Akz, Bkx, Bky, Bkz, Ckx, Cky, Ckz;
    if (P->tri_same) {
        int x = P->kx0, y = P->ky0, z = P->kz0;
        Akx = g[x] - P->okx, Aky = g[y] - P->oky, Akz = g[z] - P->okz;
        Bkx = g[3 + x] - P->okx, Bky = g[3 + y] - P->oky, Bkz = g[3 + z] - P->okz;
        Ckx = g[6 + x] - P->okx, Cky = g[6 + y] - P->oky, Ckz = g[6 + z] - P->okz;
    } else {
        lanef Ax = g[0] - P->ox, Ay = g[1] - P->oy, Az = g[2] - P->oz;
        lanef Bx = g[3] - P->ox, By = g[4] - P->oy, Bz = g[5] - P->oz;
        lanef Cx = g[6] - P->ox, Cy = g[7] - P->oy, Cz = g[8] - P->oz;
        Akx = lanes_pick(P->kx, Ax, Ay, Az), Aky = lanes_pick(P->ky, Ax, Ay, Az), Akz = lanes_pick(P->kz, Ax, Ay, Az);
        Bkx = lanes_pick(P->kx, Bx, By, Bz), Bky = lanes_pick(P->ky, Bx, By, Bz), Bkz = lanes_pick(P->kz, Bx, By, Bz);
        Ckx = lanes_pick(P->kx, Cx, Cy, Cz), Cky = lanes_pick(P->ky, Cx, Cy, Cz), Ckz = lanes_pick(P->kz, Cx, Cy, Cz);
    }
    lanef ax = Akx - P->sx * Akz, ay = Aky - P->sy * Akz;
    lanef bx = Bkx - P->sx * Bkz, by = Bky - P->sy * Bkz;
    lanef cx = Ckx - P->sx * Ckz, cy = Cky - P->sy * Ckz;
    lanef cxby = cx * by, cybx = cy * bx;
    lanef axcy = ax * cy, aycx = ay * cx;
    lanef bxay = bx * ay, byax = by * ax;
    lanef U = cxby - cybx;
    lanef V = axcy - aycx;
    lanef W = bxay - byax;
    lanef z = (lanef)(0);
    lanei out = ((U < z) | (V < z) | (W < z)) & ((U > z) | (V > z) | (W > z));
    lanef det = U + V + W;
    lanef az = P->sz * Akz, bz = P->sz * Bkz, cz = P->sz * Ckz;
    lanef th = (U * az + V * bz + W * cz) / det;
    *t = th;
    return P->tri_ok & ~out & (det != z) & (th > z) & (th < (lanef)(RT_INF));
}
#endif

#ifdef RT_HAS_CSG
/* csg_box_enter (scene.cl) for the lanes of mask m over (0, tmax0[k])
 * (tmax0 0: (0, inf)), its operations lane by lane: the lanes that enter. */
static RT_INLINE lanei csg_box_lanes(__global const float *b, const packet_t *P, const float *tmax0, lanei m)
{
#pragma OPENCL FP_CONTRACT OFF
    lanef x0 = ((lanef)(b[0]) - P->ox) * P->ix, x1 = ((lanef)(b[3]) - P->ox) * P->ix;
    lanef y0 = ((lanef)(b[1]) - P->oy) * P->iy, y1 = ((lanef)(b[4]) - P->oy) * P->iy;
    lanef z0 = ((lanef)(b[2]) - P->oz) * P->iz, z1 = ((lanef)(b[5]) - P->oz) * P->iz;
    lanef tn = CSG_MAX(CSG_MAX(CSG_MIN(x0, x1), CSG_MIN(y0, y1)), CSG_MIN(z0, z1));
    lanef tf = CSG_MIN(CSG_MIN(CSG_MAX(x0, x1), CSG_MAX(y0, y1)), CSG_MAX(z0, z1));
    tn -= fabs(tn) * RT_CSG_BOX_REL;
    tf += fabs(tf) * RT_CSG_BOX_REL;
    lanef tmax = tmax0 ? LANES_LOAD(0, tmax0) : (lanef)(RT_INF);
    return m & (CSG_MAX(tn, (lanef)(0)) <= CSG_MIN(tf, tmax));
}
#endif

/* Tests refs[first, first + count) lane by lane with the scalar code
 * (accel_refs, its mailbox) for the lanes of mask m, over each lane's own
 * interval (0, tmax0[k]) (tmax0 0: (0, inf)), any-hit or nearest; overflow:
 * count it. */
static void packet_refs_scalar(scene_t *S, packet_t *P, int first, int count, lanei m, const real3 *o,
                               const real3 *d, const float *tmax0, bool any, hit_t *hit, stats_t *st, uint *tests,
                               mailbox_t *mb, bool overflow)
{
    int mk[RT_PACKET], hp[RT_PACKET], sk[RT_PACKET];
    float ht[RT_PACKET];
    LANES_STORE(m, 0, mk);
    LANES_STORE(P->ht, 0, ht);
    LANES_STORE(P->hp, 0, hp);
    LANES_STORE(P->stale, 0, sk);
    for (int k = 0; k < RT_PACKET; k++) {
        if (!mk[k]) continue;
        if (overflow) st[k].overflow++;
        S->loop_limit = &st[k].loop_limit;
        hit[k].t = ht[k];
        hit[k].prim = hp[k];
        accel_refs(S, first, count, o[k], d[k], slab_inv(d[k]), 0, tmax0 ? tmax0[k] : RT_INF, &hit[k], any, &tests[k],
                   &mb[k]);
        if (hit[k].prim != hp[k] || hit[k].t != ht[k]) { /* found here: hit[k].n is its normal */
            ht[k] = hit[k].t;
            hp[k] = hit[k].prim;
            sk[k] = 0;
        }
    }
    P->ht = LANES_LOAD(0, ht);
    P->hp = LANES_LOAD(0, hp);
    P->stale = LANES_LOAD(0, sk);
}

/* Reference j (object i) of kind RT_REF_OTHER for the lanes of mask m,
 * lane by lane; a CSG object only for the lanes that enter its box (the
 * others count a test with no hit, as accel_try does). Out of line: in the
 * leaf loop its code cost the packet traversal of every scene (registers). */
static RT_RARE void packet_other(scene_t *S, packet_t *P, int j, int i, lanei m, const real3 *o, const real3 *d,
                                 const float *tmax0, bool any, hit_t *hit, stats_t *st, uint *tests, mailbox_t *mb)
{
#ifdef RT_HAS_CSG
    if (S->prims[i].type == RT_PRIM_CSG) {
        lanei in = csg_box_lanes(S->prims[i].d + 1, P, tmax0, m);
        P->tests += m & ~in;
        m = in;
        if (!lanes_any(m)) return;
    }
#endif
    packet_refs_scalar(S, P, j, 1, m, o, d, tmax0, any, hit, st, tests, mb, false);
}

/* Tests the primitives of leaf nd for the lanes of mask *m. Any-hit: a
 * lane that finds a blocker leaves *m, and the leaf ends when none is left. */
static RT_INLINE void packet_leaf(scene_t *S, packet_t *P, __global const rt_node *nd, lanei *mp, const real3 *o,
                                  const real3 *d, const float *tmax0, bool any, hit_t *hit, stats_t *st, uint *tests,
                                  mailbox_t *mb)
{
    int first = nd->first_prim, count = nd->nprims;
    lanei m = *mp;
    for (int j = 0; j < count; j++) {
        ref_t r = ref_at(S, first + j);
        int kind = r.kind, i = r.prim;
        if (kind == RT_REF_OTHER) {
            packet_other(S, P, first + j, i, m, o, d, tmax0, any, hit, st, tests, mb);
            if (any) {
                m &= P->hp < (lanei)(0);
                if (!lanes_any(m)) break;
            }
            continue;
        }
        lanef t = (lanef)(0);
        lanei h = (lanei)(0);
#ifdef RT_HAS_SPHERE
        if (kind == RT_REF_SPHERE) h = sphere_lanes(r.g, P, &t);
#endif
#ifdef RT_HAS_TRIANGLE
        if (kind == RT_REF_TRIANGLE) h = triangle_lanes(r.g, P, &t);
#endif
        P->tests += m;
        lanei better = h & m & ((t < P->ht) | ((t == P->ht) & ((lanei)(i) < P->hp)));
        if (lanes_any(better)) {
            P->ht = select(P->ht, t, better);
            P->hp = select(P->hp, (lanei)(i), better);
            P->stale |= better;
            if (any) {
                m &= ~better;
                if (!lanes_any(m)) break;
            }
        }
    }
    *mp = m;
}

/* Nearest hits of rays o[k] + t d[k], t in (0, inf), for the lanes k with
 * live[k]: hit[k] and the counts in st[k] as scene_intersect leaves them
 * (hit[k].n only with normals; without, t and prim alone). Any-hit (any,
 * shadow rays): whether anything lies on each lane's ray for t in
 * (0, tmax0[k]), in hit[k].prim (>= 0: blocked, some blocker's id) as
 * scene_occluded finds it, and its counts; a lane's traversal ends at its
 * first blocker and the packet's when every lane's has.
 * S->loop_limit is pointed at each lane's counter while its primitives are
 * tested lane by lane. */
static RT_INLINE void packet_trace(scene_t *S, const int *live, const real3 *o, const real3 *d, const float *tmax0,
                                   bool any, hit_t *hit, stats_t *st, bool normals)
{
    __global const rt_node *nodes = S->nodes;
    float ox[RT_PACKET], oy[RT_PACKET], oz[RT_PACKET], dx[RT_PACKET], dy[RT_PACKET], dz[RT_PACKET];
    int on[RT_PACKET];
#ifdef RT_HAS_TRIANGLE
    int kx[RT_PACKET], ky[RT_PACKET], kz[RT_PACKET], tok[RT_PACKET];
    float sx[RT_PACKET], sy[RT_PACKET], sz[RT_PACKET];
#endif
    uint visits[RT_PACKET], tests[RT_PACKET];
    mailbox_t mb[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        ox[k] = o[k].x, oy[k] = o[k].y, oz[k] = o[k].z;
        dx[k] = d[k].x, dy[k] = d[k].y, dz[k] = d[k].z;
        hit[k].t = tmax0 ? tmax0[k] : RT_INF;
        hit[k].prim = -1;
        on[k] = live[k] ? -1 : 0;
        visits[k] = live[k] ? 1 : 0; /* the root's test, as accel_traverse counts it */
        tests[k] = 0;
        mb[k] = (mailbox_t)(-1);
#ifdef RT_HAS_TRIANGLE
        { /* triangle_hit's choice of axes and shear for this ray */
            float dd[3] = {d[k].x, d[k].y, d[k].z};
            float ad[3] = {fabs(d[k].x), fabs(d[k].y), fabs(d[k].z)};
            int z = (ad[0] > ad[1]) ? (ad[0] > ad[2] ? 0 : 2) : (ad[1] > ad[2] ? 1 : 2);
            int x = z == 2 ? 0 : z + 1;
            int y = x == 2 ? 0 : x + 1;
            if (dd[z] < 0) {
                int t = x;
                x = y;
                y = t;
            }
            tok[k] = ad[z] > 0 ? -1 : 0;
            float szk = 1.0f / dd[z];
            kx[k] = x, ky[k] = y, kz[k] = z;
            sx[k] = dd[x] * szk, sy[k] = dd[y] * szk, sz[k] = szk;
        }
#endif
    }
    packet_t P;
    P.ox = LANES_LOAD(0, ox), P.oy = LANES_LOAD(0, oy), P.oz = LANES_LOAD(0, oz);
    P.dx = LANES_LOAD(0, dx), P.dy = LANES_LOAD(0, dy), P.dz = LANES_LOAD(0, dz);
    /* slab_inv lane by lane */
    P.ix = clamp((lanef)(1) / P.dx, (lanef)(-RT_REAL_MAX), (lanef)(RT_REAL_MAX));
    P.iy = clamp((lanef)(1) / P.dy, (lanef)(-RT_REAL_MAX), (lanef)(RT_REAL_MAX));
    P.iz = clamp((lanef)(1) / P.dz, (lanef)(-RT_REAL_MAX), (lanef)(RT_REAL_MAX));
#ifdef RT_HAS_TRIANGLE
    P.kx = LANES_LOAD(0, kx), P.ky = LANES_LOAD(0, ky), P.kz = LANES_LOAD(0, kz);
    P.sx = LANES_LOAD(0, sx), P.sy = LANES_LOAD(0, sy), P.sz = LANES_LOAD(0, sz);
    P.tri_ok = LANES_LOAD(0, tok);
    P.kx0 = kx[0], P.ky0 = ky[0], P.kz0 = kz[0];
    P.tri_same = !lanes_any((P.kx != (lanei)(kx[0])) | (P.ky != (lanei)(ky[0])) | (P.kz != (lanei)(kz[0])));
    P.okx = lanes_pick(P.kx, P.ox, P.oy, P.oz);
    P.oky = lanes_pick(P.ky, P.ox, P.oy, P.oz);
    P.okz = lanes_pick(P.kz, P.ox, P.oy, P.oz);
#endif
    if (tmax0)
        P.ht = LANES_LOAD(0, tmax0);
    else
        P.ht = (lanef)(RT_INF);
    P.hp = (lanei)(-1);
    P.stale = (lanei)(0);
    P.tests = (lanei)(0);
    lanei vis = (lanei)(0); /* minus the nodes entered after the root, per lane */
    lanef tn;
    lanei m = packet_enter(nodes, &P, LANES_LOAD(0, on), &tn);
    int stack_node[RT_NODE_STACK];
    lanef stack_t[RT_NODE_STACK];
    int sp = 0;
    int cur = 0;
    while (lanes_any(m)) {
        __global const rt_node *nd = nodes + cur;
        int fc = nd->first_child;
        int next = -1;
        if (fc < 0) {
            packet_leaf(S, &P, nd, &m, o, d, tmax0, any, hit, st, tests, mb);
        } else {
            int nc = min(nd->nchildren, RT_MAX_CHILDREN);
            int ids[RT_MAX_CHILDREN];
            float keys[RT_MAX_CHILDREN];
            lanef ts[RT_MAX_CHILDREN];
            lanei ms[RT_MAX_CHILDREN];
            int n = 0;
            for (int c = 0; c < nc; c++) {
                lanef t;
                lanei in = packet_enter(nodes + fc + c, &P, m, &t);
                if (!lanes_any(in)) continue;
                float key = lanes_min(select((lanef)(INFINITY), t, in)); /* over the lanes that enter */
                int j = n++;
                while (j > 0 && keys[j - 1] > key) {
                    keys[j] = keys[j - 1];
                    ids[j] = ids[j - 1];
                    ts[j] = ts[j - 1];
                    ms[j] = ms[j - 1];
                    j--;
                }
                keys[j] = key;
                ids[j] = fc + c;
                ts[j] = t;
                ms[j] = in;
            }
            if (n > 0) {
                next = ids[0];
                m = ms[0];
                for (int j = n - 1; j >= 1; j--) {
                    if (sp < RT_NODE_STACK) {
                        stack_node[sp] = ids[j];
                        stack_t[sp] = ts[j];
                        sp++;
                        continue;
                    }
                    /* overflow: each lane of the child tests its whole subtree (accel.cl) */
                    __global const rt_node *ch = nodes + ids[j];
                    packet_refs_scalar(S, &P, ch->first_prim, ch->nprims, ms[j] & (any ? P.hp < (lanei)(0) : (lanei)(-1)),
                                       o, d, tmax0, any, hit, st, tests, mb, true);
                }
            }
        }
        while (next < 0 && sp > 0) {
            sp--;
            lanei pm = stack_t[sp] <= P.ht; /* false in NaN lanes: those did not enter */
            if (any) pm &= P.hp < (lanei)(0); /* and a blocked lane is done */
            if (lanes_any(pm)) {
                next = stack_node[sp];
                m = pm;
            }
        }
        if (next < 0) break;
        cur = next;
        vis += m; /* -1 in each lane of the mask */
    }
    int nv[RT_PACKET], nt[RT_PACKET], hp[RT_PACKET], sk[RT_PACKET];
    float ht[RT_PACKET];
    LANES_STORE(vis, 0, nv);
    LANES_STORE(P.tests, 0, nt);
    LANES_STORE(P.ht, 0, ht);
    LANES_STORE(P.hp, 0, hp);
    LANES_STORE(P.stale, 0, sk);
    for (int k = 0; k < RT_PACKET; k++) {
        if (!live[k]) continue;
        hit[k].t = ht[k];
        hit[k].prim = hp[k];
        if (any) { /* as scene_occluded counts it */
            stats_ray(&st[k], visits[k] - (uint)nv[k], tests[k] - (uint)nt[k]);
            st[k].shadow_rays++;
            continue;
        }
        if (!normals) {
            stats_ray(&st[k], visits[k] - (uint)nv[k], tests[k] - (uint)nt[k]);
            continue;
        }
        if (sk[k]) { /* found by a lane test: its normal, as the scalar test computes it */
            __global const rt_prim *p = S->prims + hp[k];
#ifdef RT_HAS_SPHERE
            if (p->type == RT_PRIM_SPHERE) hit[k].n = sphere_normal(p->d, o[k], d[k], ht[k]);
#endif
#ifdef RT_HAS_TRIANGLE
            if (p->type == RT_PRIM_TRIANGLE) hit[k].n = triangle_normal(p->d);
#endif
        }
        scene_hit_done(&hit[k], visits[k] - (uint)nv[k], tests[k] - (uint)nt[k], &st[k]);
    }
}

static void packet_intersect(scene_t *S, const int *live, const real3 *o, const real3 *d, hit_t *hit, stats_t *st,
                             bool normals)
{
    packet_trace(S, live, o, d, 0, false, hit, st, normals);
}

/* A packet's node test costs about as much as this many one-ray tests: with
 * fewer live lanes the rays are traced one by one (the answers are the same
 * either way). Shadow packets are often sparse: only the lanes whose camera
 * ray hit something facing the light have a ray. */
#ifndef RT_PACKET_MIN_LANES
#define RT_PACKET_MIN_LANES 6
#endif

/* Shadow rays as a packet: occ[k] whether anything lies on o[k] + t d[k]
 * for t in (0, tmax0[k]), for the lanes with live[k] (scene_occluded's
 * answer and counts). Rays from one packet's hits toward one light are
 * coherent enough to share the node tests. */
static void packet_occluded(scene_t *S, const int *live, const real3 *o, const real3 *d, const float *tmax0, int *occ,
                            stats_t *st)
{
    int n = 0;
    for (int k = 0; k < RT_PACKET; k++) n += live[k] != 0;
    if (n < RT_PACKET_MIN_LANES) {
        for (int k = 0; k < RT_PACKET; k++) {
            occ[k] = 0;
            if (!live[k]) continue;
            S->loop_limit = &st[k].loop_limit;
            occ[k] = scene_occluded(S, o[k], d[k], 0, tmax0[k], &st[k]);
        }
        return;
    }
    hit_t hit[RT_PACKET];
    packet_trace(S, live, o, d, tmax0, true, hit, st, false);
    for (int k = 0; k < RT_PACKET; k++) occ[k] = live[k] && hit[k].prim >= 0;
}
