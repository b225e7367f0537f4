/* Traversal of the acceleration structure. RT_ACCEL_NONE tests every
 * primitive; the octree and bounding-box hierarchy come in issue 3. */

static void accel_traverse(const scene_t *S, real3 o, real3 d, real tmin, hit_t *hit, bool any, uint *visits,
                           uint *tests, stats_t *st)
{
    int n = S->frame->nprims;
    for (int i = 0; i < n; i++) {
        real t;
        real3 nn;
        (*tests)++;
        if (prim_hit(S, i, o, d, tmin, hit->t, &t, &nn)) {
            hit->t = t;
            hit->prim = i;
            hit->n = nn;
            if (any) return;
        }
    }
}
