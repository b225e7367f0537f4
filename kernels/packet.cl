/* Camera-ray packets: RT_PACKET (4 or 8: it divides RT_RUN) rays traverse the acceleration
 * structure together (render.cl: the camera rays of RT_PACKET neighbouring
 * pixels; host/pack/features.c decides when).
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
 * altogether when that is every lane. Leaves test their primitives for the
 * lanes of the mask with the scalar code (accel_refs), so every primitive
 * type, CSG object, cut-out map and transform works unchanged.
 *
 * A lane's hit is bit for bit what scene_intersect finds for that ray: its
 * slab tests are node_enter's arithmetic (RT_DEFINE_SLAB, lane by lane) with
 * its own nearest hit as the bound, so it enters every node that holds its
 * nearest primitive (the entry distance is at most that hit's t, and node
 * boxes are padded, accel.c), hence tests it; every primitive it tests is
 * tested by the same scalar code over the ray's own interval; and ties go to
 * the smaller primitive id (accel_try), so the order of the tests does not
 * matter. Only its node-visit and primitive-test counts differ from the
 * scalar traversal's: they count the nodes the packet entered with the lane
 * in the mask and the primitives tested for it.
 *
 * Float only (host: not with --precision double), octree and bbox only. */

#ifdef RT_DOUBLE
#error "RT_PACKET is for float kernels"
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
#else
#error "RT_PACKET must be 1, 4 or 8"
#endif

RT_DEFINE_SLAB(slab_lanes, lanef, lanei)

/* Smallest lane of v; NaN lanes (fmin ignores them) do not count. */
static RT_INLINE float lanes_min(lanef v)
{
#if RT_PACKET == 8
    float4 b = fmin(v.lo, v.hi);
#else
    float4 b = v;
#endif
    float2 c = fmin(b.lo, b.hi);
    return fmin(c.x, c.y);
}

/* Child c's slab test for the lanes of mask m: their entry distances in
 * *tn (NaN in the other lanes), and the mask of the lanes that enter. */
static RT_INLINE lanei packet_enter(__global const rt_node *nd, lanef ox, lanef oy, lanef oz, lanef ix, lanef iy,
                                    lanef iz, lanef ht, lanei m, lanef *tn)
{
    lanef t;
    lanei in = slab_lanes((lanef)(nd->lo[0]), (lanef)(nd->lo[1]), (lanef)(nd->lo[2]), (lanef)(nd->hi[0]),
                          (lanef)(nd->hi[1]), (lanef)(nd->hi[2]), ox, oy, oz, ix, iy, iz, (lanef)(0), ht, &t) &
                m;
    *tn = select((lanef)(NAN), t, in);
    return in;
}

/* Nearest hits of rays o[k] + t d[k], t in (0, inf), for the lanes k with
 * live[k]: hit[k] and the counts in st[k] as scene_intersect leaves them.
 * S->loop_limit is pointed at each lane's counter while its primitives are
 * tested. */
static void packet_intersect(scene_t *S, const int *live, const real3 *o, const real3 *d, hit_t *hit, stats_t *st)
{
    __global const rt_node *nodes = S->nodes;
    float ox[RT_PACKET], oy[RT_PACKET], oz[RT_PACKET], ix[RT_PACKET], iy[RT_PACKET], iz[RT_PACKET];
    float ht[RT_PACKET]; /* each lane's nearest hit so far */
    int on[RT_PACKET], mk[RT_PACKET];
    uint visits[RT_PACKET], tests[RT_PACKET];
    mailbox_t mb[RT_PACKET];
    for (int k = 0; k < RT_PACKET; k++) {
        real3 inv = slab_inv(d[k]);
        ox[k] = o[k].x, oy[k] = o[k].y, oz[k] = o[k].z;
        ix[k] = inv.x, iy[k] = inv.y, iz[k] = inv.z;
        hit[k].t = ht[k] = RT_INF;
        hit[k].prim = -1;
        on[k] = live[k] ? -1 : 0;
        visits[k] = live[k] ? 1 : 0; /* the root's test, as accel_traverse counts it */
        tests[k] = 0;
        mb[k] = (mailbox_t)(-1);
    }
    lanef Ox = LANES_LOAD(0, ox), Oy = LANES_LOAD(0, oy), Oz = LANES_LOAD(0, oz);
    lanef Ix = LANES_LOAD(0, ix), Iy = LANES_LOAD(0, iy), Iz = LANES_LOAD(0, iz);
    lanef Ht = LANES_LOAD(0, ht);
    lanei vis = (lanei)(0); /* minus the nodes entered after the root, per lane */
    lanef tn;
    lanei m = packet_enter(nodes, Ox, Oy, Oz, Ix, Iy, Iz, Ht, LANES_LOAD(0, on), &tn);
    int stack_node[RT_NODE_STACK];
    lanef stack_t[RT_NODE_STACK];
    int sp = 0;
    int cur = 0;
    while (any(m)) {
        __global const rt_node *nd = nodes + cur;
        int fc = nd->first_child;
        int next = -1;
        if (fc < 0) {
            LANES_STORE(m, 0, mk);
            for (int k = 0; k < RT_PACKET; k++) {
                if (!mk[k]) continue;
                S->loop_limit = &st[k].loop_limit;
                accel_refs(S, nd->first_prim, nd->nprims, o[k], d[k], 0, RT_INF, &hit[k], false, &tests[k], &mb[k]);
                ht[k] = hit[k].t;
            }
            Ht = LANES_LOAD(0, ht);
        } else {
            int nc = min(nd->nchildren, RT_MAX_CHILDREN);
            int ids[RT_MAX_CHILDREN];
            float keys[RT_MAX_CHILDREN];
            lanef ts[RT_MAX_CHILDREN];
            lanei ms[RT_MAX_CHILDREN];
            int n = 0;
            for (int c = 0; c < nc; c++) {
                lanef t;
                lanei in = packet_enter(nodes + fc + c, Ox, Oy, Oz, Ix, Iy, Iz, Ht, m, &t);
                if (!any(in)) continue;
                float key = lanes_min(t);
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
                    LANES_STORE(ms[j], 0, mk);
                    for (int k = 0; k < RT_PACKET; k++) {
                        if (!mk[k]) continue;
                        st[k].overflow++;
                        S->loop_limit = &st[k].loop_limit;
                        accel_refs(S, ch->first_prim, ch->nprims, o[k], d[k], 0, RT_INF, &hit[k], false, &tests[k],
                                   &mb[k]);
                        ht[k] = hit[k].t;
                    }
                    Ht = LANES_LOAD(0, ht);
                }
            }
        }
        while (next < 0 && sp > 0) {
            sp--;
            lanei pm = stack_t[sp] <= Ht; /* false in NaN lanes: those did not enter */
            if (any(pm)) {
                next = stack_node[sp];
                m = pm;
            }
        }
        if (next < 0) break;
        cur = next;
        vis += m; /* -1 in each lane of the mask */
    }
    int nv[RT_PACKET];
    LANES_STORE(vis, 0, nv);
    for (int k = 0; k < RT_PACKET; k++)
        if (live[k]) scene_hit_done(&hit[k], visits[k] - (uint)nv[k], tests[k], &st[k]);
}
