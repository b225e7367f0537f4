#define _DEFAULT_SOURCE
#include "pack/pack.h"
#include "pack/maps.h"
#include "util/aligned.h"

#include <float.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

_Static_assert(sizeof(rt_prim) == 96, "rt_prim layout");
_Static_assert(sizeof(rt_xform) == 64, "rt_xform layout");
_Static_assert(sizeof(rt_dev_material) == 96, "rt_dev_material layout");
_Static_assert(sizeof(rt_dev_light) == 96, "rt_dev_light layout");
_Static_assert(sizeof(rt_frame) == 176, "rt_frame layout");
_Static_assert(sizeof(rt_node) == 48, "rt_node layout");
_Static_assert(sizeof(rt_ref) == 48, "rt_ref layout");
_Static_assert(sizeof(rt_csg_node) == 32, "rt_csg_node layout");
_Static_assert(sizeof(rt_dev_texture) == 16, "rt_dev_texture layout");
_Static_assert(sizeof(rt_dev_pattern) == 32, "rt_dev_pattern layout");

#define RT_DEFAULT_MAX_PRIMS (1 << 25)

typedef struct packer {
    rt_packed *out;
    int cap_prims, cap_xforms, cap_materials;
    int max_prims;
    rt_diag *diag;
    /* each distinct rt_scene gets one block of materials; keyed by pointer */
    const rt_scene **scenes;
    int *scene_offsets;
    int nscenes;
    /* CSG objects met, packed after the top-level objects (csg_pack) */
    struct csg_pending *csg;
    int ncsg, cap_csg;
    int rebase; /* world coordinates are packed less origin (rt_pack_opts) */
    double origin[3];
} packer;

static int grow(void **p, int *cap, int need, size_t elem)
{
    if (need <= *cap) return 0;
    int n = *cap ? *cap * 2 : 64;
    while (n < need) n *= 2;
    void *q = realloc(*p, (size_t)n * elem);
    if (!q) return -1;
    *p = q;
    *cap = n;
    return 0;
}

/* extensions.md 8.6: a number that is a double but does not fit the kernels'
 * float (|x| > FLT_MAX, 3.4e38), or a host sum or product of them that
 * overflows, is a scene error with its location, never an inf or NaN on the
 * device. */
static int all_finite(const float *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* world bounds round outward: an extent past the float range ends at +-FLT_MAX */
static int inside_float_range(const float *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!(fabsf(v[i]) < FLT_MAX)) return 0;
    return 1;
}

static int fit_float(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!(fabs(v[i]) <= FLT_MAX)) return 0;
    return 1;
}

#define RT_TOO_LARGE "too large for the renderer's single-precision floats (at most 3.4e38)"

static void f3(float dst[4], const double src[3], float w)
{
    dst[0] = (float)src[0], dst[1] = (float)src[1], dst[2] = (float)src[2], dst[3] = w;
}

/* Material block of a scene: appended the first time the scene is met. */
static int material_offset(packer *pk, const rt_scene *s)
{
    for (int i = 0; i < pk->nscenes; i++)
        if (pk->scenes[i] == s) return pk->scene_offsets[i];
    const rt_scene **ns = realloc(pk->scenes, sizeof *ns * (size_t)(pk->nscenes + 1));
    if (!ns) return -1;
    pk->scenes = ns;
    int *no = realloc(pk->scene_offsets, sizeof *no * (size_t)(pk->nscenes + 1));
    if (!no) return -1;
    pk->scene_offsets = no;
    rt_packed *o = pk->out;
    int base = o->nmaterials;
    if (grow((void **)&o->materials, &pk->cap_materials, base + s->nmaterials, sizeof(rt_dev_material)))
        return -1;
    for (int i = 0; i < s->nmaterials; i++) {
        const rt_material *m = &s->materials[i];
        rt_dev_material *d = &o->materials[base + i];
        memset(d, 0, sizeof *d);
        f3(d->ambient, m->ambient, 0);
        f3(d->diffuse, m->diffuse, 0);
        f3(d->specular, m->specular, 0);
        f3(d->emissive, m->emissive, 0);
        d->shine = (float)(128.0 * m->kshine);
        d->ktrans = (float)m->ktrans;
        d->refind = (float)m->refind;
        d->pattern = -1;
        d->tex_map = d->bump_map = d->alpha_map = d->cut_map = -1;
        if (rt_pack_material_maps(o, s, m, d, pk->diag)) return -2;
        rt_features *f = &o->features;
        if (m->specular[0] > 0 || m->specular[1] > 0 || m->specular[2] > 0) f->any_reflect = 1;
        if (m->ktrans > 0) f->any_transmit = 1;
        if (!all_finite(d->ambient, 16) || !all_finite(&d->shine, 3)) {
            rt_diag_error(pk->diag, m->loc.file, m->loc.line, m->loc.col, "material '%s': a number is " RT_TOO_LARGE,
                          m->name);
            return -2;
        }
    }
    o->nmaterials = base + s->nmaterials;
    pk->scenes[pk->nscenes] = s;
    pk->scene_offsets[pk->nscenes] = base;
    pk->nscenes++;
    return base;
}

/* determinant of the 3x3 linear part */
static double det3(const rt_mat4 *t)
{
    const double *m = t->m;
    return m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8]) +
           m[2] * (m[4] * m[9] - m[5] * m[8]);
}

static int is_identity(const rt_mat4 *m)
{
    static const double id[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
    for (int i = 0; i < 12; i++)
        if (m->m[i] != id[i]) return 0;
    return 1;
}

/* Adds the world-to-object transform of `o2w` and returns its index. */
static int add_xform(packer *pk, const rt_mat4 *o2w)
{
    rt_mat4 inv;
    if (rt_mat4_inverse_affine(o2w, &inv)) return -2;
    rt_packed *o = pk->out;
    if (grow((void **)&o->xforms, &pk->cap_xforms, o->nxforms + 1, sizeof(rt_xform))) return -3;
    rt_xform *x = &o->xforms[o->nxforms];
    memset(x, 0, sizeof *x);
    for (int i = 0; i < 12; i++) x->m[i] = (float)inv.m[i];
    return o->nxforms++;
}

/* Object-space bounds of a primitive, from its packed data. */
static void object_bounds(const rt_prim *p, double lo[3], double hi[3])
{
    const float *g = p->d;
    switch (p->type) {
    case RT_PRIM_SPHERE:
        for (int k = 0; k < 3; k++) lo[k] = g[k] - g[3], hi[k] = g[k] + g[3];
        break;
    case RT_PRIM_TRIANGLE:
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(g[k], fmin(g[3 + k], g[6 + k]));
            hi[k] = fmax(g[k], fmax(g[3 + k], g[6 + k]));
        }
        break;
    case RT_PRIM_BOX:
        for (int k = 0; k < 3; k++) lo[k] = g[k], hi[k] = g[3 + k];
        break;
    case RT_PRIM_CYLINDER:
    case RT_PRIM_CONE:
        lo[0] = g[0] - g[3], hi[0] = g[0] + g[3];
        lo[1] = g[1] - g[3], hi[1] = g[1] + g[3];
        lo[2] = g[2], hi[2] = g[2] + g[4];
        break;
    case RT_PRIM_TORUS: {
        double a = (double)g[3] + g[4];
        lo[0] = g[0] - a, hi[0] = g[0] + a;
        lo[1] = g[1] - a, hi[1] = g[1] + a;
        lo[2] = g[2] - g[4], hi[2] = g[2] + g[4];
        break;
    }
    default:
        lo[0] = lo[1] = lo[2] = hi[0] = hi[1] = hi[2] = 0;
    }
}

/* World bounds: the 8 transformed corners of the object box. */
static void world_bounds(const double lo[3], const double hi[3], const rt_mat4 *o2w, rt_bounds *b)
{
    double wl[3] = {DBL_MAX, DBL_MAX, DBL_MAX}, wh[3] = {-DBL_MAX, -DBL_MAX, -DBL_MAX};
    if (!o2w) /* untransformed: the box itself, as the corners would give it */
        for (int k = 0; k < 3; k++) wl[k] = fmin(lo[k], hi[k]), wh[k] = fmax(lo[k], hi[k]);
    for (int c = 0; c < 8 && o2w; c++) {
        double p[3] = {(c & 1) ? hi[0] : lo[0], (c & 2) ? hi[1] : lo[1], (c & 4) ? hi[2] : lo[2]};
        double q[3];
        if (o2w)
            rt_mat4_apply_point(o2w, p, q);
        else
            memcpy(q, p, sizeof q);
        for (int k = 0; k < 3; k++) wl[k] = fmin(wl[k], q[k]), wh[k] = fmax(wh[k], q[k]);
    }
    /* round outward so float bounds always contain the double ones */
    for (int k = 0; k < 3; k++) {
        b->lo[k] = nextafterf((float)wl[k], -FLT_MAX);
        b->hi[k] = nextafterf((float)wh[k], FLT_MAX);
    }
}

static int prim_type_of(rt_shape_kind k)
{
    switch (k) {
    case RT_SHAPE_SPHERE: return RT_PRIM_SPHERE;
    case RT_SHAPE_TRIANGLE: return RT_PRIM_TRIANGLE;
    case RT_SHAPE_BOX: return RT_PRIM_BOX;
    case RT_SHAPE_CYLINDER: return RT_PRIM_CYLINDER;
    case RT_SHAPE_CONE: return RT_PRIM_CONE;
    case RT_SHAPE_TORUS: return RT_PRIM_TORUS;
    default: return -1;
    }
}

/* extensions.md 4: a map a shape switches on uses the material's image, else
 * its -p pattern, else does nothing, with this warning. */
static void warn_sourceless_maps(packer *pk, const rt_shape *s, const rt_material *m)
{
    struct {
        int on;
        const rt_image *img;
        const char *map, *flag;
    } maps[4] = {{s->texture, m->tex, "texture", "-t"},
                 {s->bump != 0, m->bump, "bump", "-u"},
                 {s->alpha, m->alpha, "transparency", "-a"},
                 {s->cutout, m->cut, "cutout", "-x"}};
    for (int i = 0; i < 4; i++)
        if (maps[i].on && !maps[i].img && !m->procedural)
            /* unique: a shape in a macro or include is met once per instance */
            rt_diag_warn_unique(pk->diag, s->loc.file, s->loc.line, s->loc.col,
                         "%s map switched on (%s) but material '%s' has no %s source: the map does nothing",
                         maps[i].map, maps[i].flag, m->name, maps[i].map);
}

static int add_primitive(packer *pk, const rt_scene *sc, const rt_shape *s, const rt_mat4 *o2w, int mat_base)
{
    warn_sourceless_maps(pk, s, &sc->materials[s->material]);
    rt_packed *o = pk->out;
    if (o->nprims >= pk->max_prims) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col,
                      "scene expands to more than %d primitives (macro or rayfile instancing?)",
                      pk->max_prims);
        return 2;
    }
    int cap = pk->cap_prims;
    if (grow((void **)&o->prims, &pk->cap_prims, o->nprims + 1, sizeof(rt_prim)) ||
        grow((void **)&o->bounds, &cap, o->nprims + 1, sizeof(rt_bounds))) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "out of memory");
        return 2;
    }
    rt_prim *p = &o->prims[o->nprims];
    memset(p, 0, sizeof *p);
    p->type = prim_type_of(s->kind);
    p->material = mat_base + s->material;
    p->xform = -1;
    p->pattern_xform = -1;
    p->csg = -1;
    p->bump = (float)s->bump;
    p->flags = (s->closed ? RT_PF_CLOSED : 0) | (s->texture ? RT_PF_TEXTURE : 0) |
               (s->bump != 0 ? RT_PF_BUMP : 0) | (s->alpha ? RT_PF_ALPHA : 0) |
               (s->cutout ? RT_PF_CUTOUT : 0) | (s->has_uv ? RT_PF_UV : 0);
    const double *g = s->data;
    int identity = is_identity(o2w);
    /* rebased: the world transform gets a translation by -origin first, and
     * untransformed shapes' positions move by it, in double */
    rt_mat4 shifted;
    const double *org = pk->origin;
    if (pk->rebase) {
        rt_mat4 t;
        rt_mat4_translate(-org[0], -org[1], -org[2], &t);
        rt_mat4_mul(&t, o2w, &shifted);
        o2w = &shifted;
    }
    double sh[3] = {0, 0, 0}; /* the shift of an untransformed shape's position */
    if (pk->rebase && identity)
        for (int k = 0; k < 3; k++) sh[k] = org[k];
    switch (p->type) {
    case RT_PRIM_TRIANGLE:
    {
        /* Baked into world space: exact shared edges, no per-ray transform.
         * A mirroring transform (det < 0) reverses the winding, so v1 and v2
         * (with their u v) swap to keep (v1-v0)x(v2-v0) equal to the
         * inverse-transpose image of the object normal (extensions.md 8.1). */
        int order[3] = {0, 1, 2};
        if (det3(o2w) < 0) order[1] = 2, order[2] = 1;
        for (int v = 0; v < 3; v++) {
            double w[3];
            rt_mat4_apply_point(o2w, &g[3 * order[v]], w);
            for (int k = 0; k < 3; k++) p->d[3 * v + k] = (float)w[k];
            p->d[9 + 2 * v] = (float)g[9 + 2 * order[v]];
            p->d[10 + 2 * v] = (float)g[10 + 2 * order[v]];
        }
        break;
    }
    case RT_PRIM_BOX:
        for (int k = 0; k < 3; k++) {
            p->d[k] = (float)(g[k] - sh[k] - 0.5 * g[3 + k]);
            p->d[3 + k] = (float)(g[k] - sh[k] + 0.5 * g[3 + k]);
        }
        break;
    default: /* sphere, cylinder, cone, torus: the position first */
        for (int k = 0; k < 5; k++) p->d[k] = (float)(g[k] - (k < 3 ? sh[k] : 0));
    }
    if (!identity) {
        int x = add_xform(pk, o2w);
        if (x < 0) {
            rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col,
                          x == -2 ? "the group transforms of this shape are singular" : "out of memory");
            return 2;
        }
        if (p->type == RT_PRIM_TRIANGLE)
            p->pattern_xform = x;
        else
            p->xform = x;
        o->features.any_xform |= p->type != RT_PRIM_TRIANGLE;
    }
    double lo[3], hi[3];
    object_bounds(p, lo, hi);
    rt_bounds *wb = &o->bounds[o->nprims];
    world_bounds(lo, hi, (identity || p->type == RT_PRIM_TRIANGLE) ? NULL : o2w, wb);
    if (!all_finite(p->d, 16) || !isfinite(p->bump) || !inside_float_range(wb->lo, 3) || !inside_float_range(wb->hi, 3) ||
        (!identity && !all_finite(o->xforms[o->nxforms - 1].m, 12))) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col,
                      "a number of this shape, its extent or its group transform is " RT_TOO_LARGE);
        return 2;
    }
    o->features.prim_types[p->type]++;
    /* a map counts as used only where it has a source (extensions.md 4) */
    const rt_material *m = &sc->materials[s->material];
    if (s->texture && (m->tex || m->procedural)) o->features.any_texture = 1;
    if (s->bump != 0 && (m->bump || m->procedural)) o->features.any_bump = 1;
    if (s->alpha && (m->alpha || m->procedural)) o->features.any_alpha = 1;
    if (s->cutout && (m->cut || m->procedural)) o->features.any_cutout = 1;
    if (m->procedural) o->features.any_procedural = 1;
    if (m->procedural) {
        rt_features *f = &o->features;
        if (s->texture && !m->tex) f->pattern_maps |= RT_MAP_TEXTURE;
        if (s->bump != 0 && !m->bump) f->pattern_maps |= RT_MAP_BUMP;
        if (s->alpha && !m->alpha) f->pattern_maps |= RT_MAP_ALPHA;
        if (s->cutout && !m->cut) f->pattern_maps |= RT_MAP_CUTOUT;
    }
    o->nprims++;
    return 0;
}

static int pack_items(packer *pk, const rt_scene *sc, rt_shape *const *items, int n, const rt_mat4 *o2w,
                      int depth);

/* ---- CSG (extensions.md 5) ----
 * A CSG object is one top-level prim of type RT_PRIM_CSG (added where the
 * #csg_begin stands, so it takes part in the acceleration structure like any
 * object). Its member primitives are packed after every top-level object
 * (rt_pack_scene), each object's members contiguous, with prim.csg their
 * parent node; the tree goes to csg_nodes in evaluation order (layout.h
 * rt_csg_node). An operand holding several shapes (a group, a macro or a
 * rayfile instance) is their union, as a balanced tree of union nodes.
 *
 * The object's bounds are those of what can be visible: a visible point is on
 * a member's surface, so with V(X) the box of X's visible surface and S(X) the
 * box of X's solid (a triangle's is empty: no inside; inv's is unbounded):
 *   union, xor    V = V(a) u V(b)                  S = S(a) u S(b) (xor: a superset)
 *   intersection  V = V(a) n S(b)  u  V(b) n S(a)  S = S(a) n S(b)
 *   difference    V = V(a)  u  V(b) n S(a)         S = S(a)
 *   inv           V = V(a)                         S = everything
 * so an inverted solid is bounded by its members' surfaces too. */

typedef struct csg_pending {
    const rt_scene *sc;
    const rt_shape *s;
    rt_mat4 o2w;
    int depth;
    int prim; /* its top-level prim */
} csg_pending;

typedef struct csg_box {
    double lo[3], hi[3];
    int empty, all; /* all: unbounded */
} csg_box;

typedef struct csg_tmp {
    int op, c[2]; /* c: a csg_tmp index >= 0, RT_CSG_EMPTY or RT_CSG_MEMBER(prim) */
    int need;     /* evaluation stack entries (Sethi-Ullman: the deeper subtree first) */
    int loop;     /* crossings a ray can make with the members */
    int first_prim, end_prim;
    csg_box vis, solid;
    int out;      /* index in csg_nodes */
} csg_tmp;

typedef struct csg_builder {
    packer *pk;
    csg_tmp *t;
    int n, cap;
} csg_builder;

static csg_box box_none(void)
{
    csg_box b;
    memset(&b, 0, sizeof b);
    b.empty = 1;
    return b;
}

static csg_box box_union(csg_box a, csg_box b)
{
    if (a.all || b.empty) return a;
    if (b.all || a.empty) return b;
    for (int k = 0; k < 3; k++) a.lo[k] = fmin(a.lo[k], b.lo[k]), a.hi[k] = fmax(a.hi[k], b.hi[k]);
    return a;
}

static csg_box box_inter(csg_box a, csg_box b)
{
    if (a.all || b.empty) return b;
    if (b.all || a.empty) return a;
    for (int k = 0; k < 3; k++) {
        a.lo[k] = fmax(a.lo[k], b.lo[k]), a.hi[k] = fmin(a.hi[k], b.hi[k]);
        if (a.lo[k] > a.hi[k]) return box_none();
    }
    return a;
}

/* what a child reference contributes */
typedef struct csg_info {
    csg_box vis, solid;
    int need, loop, first_prim, end_prim, is_node;
} csg_info;

static csg_info csg_child(const csg_builder *B, int c)
{
    csg_info r;
    memset(&r, 0, sizeof r);
    r.vis = r.solid = box_none();
    r.first_prim = INT_MAX, r.end_prim = INT_MIN;
    if (c >= 0) {
        const csg_tmp *t = &B->t[c];
        r.vis = t->vis, r.solid = t->solid, r.need = t->need, r.loop = t->loop;
        r.first_prim = t->first_prim, r.end_prim = t->end_prim, r.is_node = 1;
    } else if (c != RT_CSG_EMPTY) {
        int m = RT_CSG_MEMBER(c);
        const rt_packed *o = B->pk->out;
        const rt_bounds *b = &o->bounds[m];
        r.vis.empty = 0;
        for (int k = 0; k < 3; k++) r.vis.lo[k] = b->lo[k], r.vis.hi[k] = b->hi[k];
        int type = o->prims[m].type;
        r.solid = type == RT_PRIM_TRIANGLE ? box_none() : r.vis; /* a triangle has no inside */
        r.loop = type == RT_PRIM_TORUS ? 4 : type == RT_PRIM_TRIANGLE ? 1 : 2;
        r.first_prim = m, r.end_prim = m + 1;
    }
    return r;
}

/* A new node over children a, b (b = RT_CSG_EMPTY for inv); returns its index or -1 (out of memory). */
static int csg_node(csg_builder *B, int op, int a, int b)
{
    if (grow((void **)&B->t, &B->cap, B->n + 1, sizeof(csg_tmp))) return -1;
    csg_info A = csg_child(B, a), Bc = csg_child(B, b);
    csg_tmp *t = &B->t[B->n];
    memset(t, 0, sizeof *t);
    t->op = op, t->c[0] = a, t->c[1] = b;
    switch (op) {
    case RT_CSG_OP_INTERSECTION:
        t->vis = box_union(box_inter(A.vis, Bc.solid), box_inter(Bc.vis, A.solid));
        t->solid = box_inter(A.solid, Bc.solid);
        break;
    case RT_CSG_OP_DIFFERENCE:
        t->vis = box_union(A.vis, box_inter(Bc.vis, A.solid));
        t->solid = A.solid;
        break;
    case RT_CSG_OP_INV:
        t->vis = A.vis;
        t->solid = box_none();
        t->solid.empty = 0, t->solid.all = 1;
        break;
    default: /* union, xor */
        t->vis = box_union(A.vis, Bc.vis);
        t->solid = box_union(A.solid, Bc.solid);
    }
    if (A.is_node && Bc.is_node) {
        int hi = A.need > Bc.need ? A.need : Bc.need, lo = A.need > Bc.need ? Bc.need : A.need;
        t->need = hi > lo + 1 ? hi : lo + 1;
    } else {
        t->need = A.is_node ? A.need : Bc.is_node ? Bc.need : 1;
    }
    t->loop = A.loop + Bc.loop;
    t->first_prim = A.first_prim < Bc.first_prim ? A.first_prim : Bc.first_prim;
    t->end_prim = A.end_prim > Bc.end_prim ? A.end_prim : Bc.end_prim;
    return B->n++;
}

static int csg_build(csg_builder *B, const rt_scene *sc, const rt_shape *s, const rt_mat4 *o2w, int depth, int *ref);

/* The union of shape items (RT_CSG_EMPTY for none), as a balanced tree. */
static int csg_items(csg_builder *B, const rt_scene *sc, rt_shape *const *items, int n, const rt_mat4 *o2w,
                     int depth, int *ref)
{
    *ref = RT_CSG_EMPTY;
    if (n <= 0) return 0;
    int *refs = malloc(sizeof(int) * (size_t)n);
    if (!refs) {
        rt_diag_error(B->pk->diag, items[0]->loc.file, items[0]->loc.line, items[0]->loc.col, "out of memory");
        return 2;
    }
    int m = 0;
    for (int i = 0; i < n; i++) {
        int r = csg_build(B, sc, items[i], o2w, depth, &refs[m]);
        if (r) {
            free(refs);
            return r;
        }
        if (refs[m] != RT_CSG_EMPTY) m++;
    }
    while (m > 1) {
        int k = 0;
        for (int i = 0; i < m; i += 2) {
            if (i + 1 == m) {
                refs[k++] = refs[i];
                continue;
            }
            int u = csg_node(B, RT_CSG_OP_UNION, refs[i], refs[i + 1]);
            if (u < 0) {
                free(refs);
                rt_diag_error(B->pk->diag, items[0]->loc.file, items[0]->loc.line, items[0]->loc.col, "out of memory");
                return 2;
            }
            refs[k++] = u;
        }
        m = k;
    }
    if (m == 1) *ref = refs[0];
    free(refs);
    return 0;
}

static int csg_build(csg_builder *B, const rt_scene *sc, const rt_shape *s, const rt_mat4 *o2w, int depth, int *ref)
{
    packer *pk = B->pk;
    if (depth > 256) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "shapes nested more than 256 deep");
        return 2;
    }
    switch (s->kind) {
    case RT_SHAPE_GROUP: {
        rt_mat4 m;
        rt_mat4_mul(o2w, &s->xform, &m);
        return csg_items(B, sc, s->children, s->nchildren, &m, depth + 1, ref);
    }
    case RT_SHAPE_MACRO_INSTANCE: {
        const rt_macro *mac = &sc->macros[s->ref];
        return csg_items(B, sc, mac->children, mac->nchildren, o2w, depth + 1, ref);
    }
    case RT_SHAPE_RAYFILE_INSTANCE: {
        const rt_scene *inc = sc->includes[s->ref].scene;
        return csg_items(B, inc, inc->shapes, inc->nshapes, o2w, depth + 1, ref);
    }
    case RT_SHAPE_CSG: {
        int a = RT_CSG_EMPTY, b = RT_CSG_EMPTY;
        int r = s->nchildren > 0 ? csg_build(B, sc, s->children[0], o2w, depth + 1, &a) : 0;
        if (!r && s->csg_op != RT_CSG_INV && s->nchildren > 1) r = csg_build(B, sc, s->children[1], o2w, depth + 1, &b);
        if (r) return r;
        *ref = csg_node(B, (int)s->csg_op, a, b);
        if (*ref < 0) {
            rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "out of memory");
            return 2;
        }
        return 0;
    }
    default: {
        int base = material_offset(pk, sc);
        if (base < 0) {
            if (base == -1) rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "out of memory");
            return 2;
        }
        int r = add_primitive(pk, sc, s, o2w, base);
        if (r) return r;
        *ref = RT_CSG_MEMBER(pk->out->nprims - 1);
        return 0;
    }
    }
}

/* Appends node i's subtree to csg_nodes in evaluation order; returns its index or -1. */
static int csg_emit(csg_builder *B, int i, int *cap)
{
    rt_packed *o = B->pk->out;
    int first = o->ncsg_nodes;
    int c0 = B->t[i].c[0], c1 = B->t[i].c[1];
    int swap = c0 >= 0 && c1 >= 0 && B->t[c1].need > B->t[c0].need;
    int order[2] = {swap ? c1 : c0, swap ? c0 : c1};
    for (int k = 0; k < 2; k++)
        if (order[k] >= 0 && csg_emit(B, order[k], cap) < 0) return -1;
    if (grow((void **)&o->csg_nodes, cap, o->ncsg_nodes + 1, sizeof(rt_csg_node))) return -1;
    const csg_tmp *t = &B->t[i];
    int me = o->ncsg_nodes++;
    rt_csg_node *nd = &o->csg_nodes[me];
    memset(nd, 0, sizeof *nd);
    nd->op = t->op | (swap ? RT_CSG_SWAP : 0);
    for (int k = 0; k < 2; k++) {
        int c = t->c[k];
        nd->child[k] = c >= 0 ? B->t[c].out : c;
        if (c < RT_CSG_EMPTY) o->prims[RT_CSG_MEMBER(c)].csg = me;
    }
    nd->first_node = first;
    nd->first_prim = t->end_prim > t->first_prim ? t->first_prim : 0;
    nd->nprims = t->end_prim > t->first_prim ? t->end_prim - t->first_prim : 0;
    nd->loop = t->loop + 2; /* the margin */
    B->t[i].out = me;
    return me;
}

/* Packs the members and the tree of the CSG object whose top-level prim is c->prim. */
/* The box csg_hit tests a ray against before its members (d[1..6]: lo, hi):
 * the visible box padded outward by RT_CSG_BOX_PAD of its magnitude and
 * extent (as the hierarchy pads its nodes, accel.c), so a ray that reaches
 * a boundary point of the object always enters it; an empty object's box is
 * a point at the origin (it holds no boundary either way). */
#define RT_CSG_BOX_PAD (1.0 / 65536.0)
static void csg_kernel_box(const csg_box *v, float *d)
{
    for (int k = 0; k < 3; k++) {
        double lo = v->empty ? 0.0 : v->lo[k], hi = v->empty ? 0.0 : v->hi[k];
        double pad = RT_CSG_BOX_PAD * (fmax(fabs(lo), fabs(hi)) + (hi - lo));
        lo = fmax(lo - pad, -FLT_MAX), hi = fmin(hi + pad, FLT_MAX);
        d[k] = nextafterf((float)lo, -FLT_MAX);
        d[3 + k] = nextafterf((float)hi, FLT_MAX);
    }
}

static int csg_pack(packer *pk, const csg_pending *c, int *cap_nodes)
{
    csg_builder B = {.pk = pk};
    int root;
    int r = csg_build(&B, c->sc, c->s, &c->o2w, c->depth, &root);
    const rt_loc *l = &c->s->loc;
    if (!r && B.t[root].need > RT_CSG_STACK) {
        rt_diag_error(pk->diag, l->file, l->line, l->col, "CSG tree too large to evaluate (more than %d levels)",
                      RT_CSG_STACK);
        r = 2;
    }
    int out = -1;
    if (!r && (out = csg_emit(&B, root, cap_nodes)) < 0) {
        rt_diag_error(pk->diag, l->file, l->line, l->col, "out of memory");
        r = 2;
    }
    if (!r) {
        rt_packed *o = pk->out;
        rt_prim *p = &o->prims[c->prim];
        memcpy(&p->d[0], &out, sizeof out);
        rt_bounds *b = &o->bounds[c->prim];
        const csg_box *v = &B.t[root].vis;
        for (int k = 0; k < 3; k++) {
            /* nothing can be visible: a point box (a ray through it finds no boundary) */
            b->lo[k] = v->empty ? 0.0f : (float)v->lo[k];
            b->hi[k] = v->empty ? 0.0f : (float)v->hi[k];
        }
        csg_kernel_box(v, &p->d[1]);
    }
    free(B.t);
    return r;
}

/* The top-level prim of a CSG object; its members come later (csg_pack). */
static int add_csg_object(packer *pk, const rt_scene *sc, const rt_shape *s, const rt_mat4 *o2w, int depth)
{
    rt_packed *o = pk->out;
    if (o->nprims >= pk->max_prims) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col,
                      "scene expands to more than %d primitives (macro or rayfile instancing?)", pk->max_prims);
        return 2;
    }
    int cap = pk->cap_prims;
    if (grow((void **)&o->prims, &pk->cap_prims, o->nprims + 1, sizeof(rt_prim)) ||
        grow((void **)&o->bounds, &cap, o->nprims + 1, sizeof(rt_bounds)) ||
        grow((void **)&pk->csg, &pk->cap_csg, pk->ncsg + 1, sizeof(csg_pending))) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "out of memory");
        return 2;
    }
    rt_prim *p = &o->prims[o->nprims];
    memset(p, 0, sizeof *p);
    p->type = RT_PRIM_CSG;
    p->xform = p->pattern_xform = p->csg = -1;
    memset(&o->bounds[o->nprims], 0, sizeof(rt_bounds));
    csg_pending *c = &pk->csg[pk->ncsg++];
    c->sc = sc, c->s = s, c->o2w = *o2w, c->depth = depth, c->prim = o->nprims;
    o->features.prim_types[RT_PRIM_CSG]++;
    o->features.any_csg = 1;
    o->nprims++;
    return 0;
}


static int pack_item(packer *pk, const rt_scene *sc, const rt_shape *s, const rt_mat4 *o2w, int depth)
{
    if (depth > 256) {
        rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "shapes nested more than 256 deep");
        return 2;
    }
    int base = material_offset(pk, sc);
    if (base < 0) {
        if (base == -1) rt_diag_error(pk->diag, s->loc.file, s->loc.line, s->loc.col, "out of memory");
        return 2;
    }
    switch (s->kind) {
    case RT_SHAPE_GROUP: {
        rt_mat4 m;
        rt_mat4_mul(o2w, &s->xform, &m);
        return pack_items(pk, sc, s->children, s->nchildren, &m, depth + 1);
    }
    case RT_SHAPE_MACRO_INSTANCE: {
        const rt_macro *mac = &sc->macros[s->ref];
        return pack_items(pk, sc, mac->children, mac->nchildren, o2w, depth + 1);
    }
    case RT_SHAPE_RAYFILE_INSTANCE: {
        const rt_scene *inc = sc->includes[s->ref].scene;
        return pack_items(pk, inc, inc->shapes, inc->nshapes, o2w, depth + 1);
    }
    case RT_SHAPE_CSG:
        return add_csg_object(pk, sc, s, o2w, depth);
    default:
        return add_primitive(pk, sc, s, o2w, base);
    }
}

static int pack_items(packer *pk, const rt_scene *sc, rt_shape *const *items, int n, const rt_mat4 *o2w,
                      int depth)
{
    for (int i = 0; i < n; i++) {
        int r = pack_item(pk, sc, items[i], o2w, depth);
        if (r) return r;
    }
    return 0;
}

static int pack_lights(const rt_scene *s, const rt_pack_opts *opts, rt_packed *o, rt_diag *diag)
{
    const double zero[3] = {0, 0, 0}, *org = opts->rebase ? opts->origin : zero;
    o->lights = calloc((size_t)(s->nlights ? s->nlights : 1), sizeof(rt_dev_light));
    o->nlights = s->nlights;
    for (int i = 0; i < s->nlights; i++) {
        const rt_light *l = &s->lights[i];
        rt_dev_light *d = &o->lights[i];
        d->type = l->kind == RT_LIGHT_DIR ? RT_DEV_LIGHT_DIR : l->kind == RT_LIGHT_POINT ? RT_DEV_LIGHT_POINT : RT_DEV_LIGHT_SPOT;
        f3(d->color, l->color, 0);
        double pos[3] = {l->pos[0] - org[0], l->pos[1] - org[1], l->pos[2] - org[2]};
        f3(d->pos, pos, (float)(l->radius >= 0 ? l->radius : opts->light_radius));
        f3(d->dir, l->dir, 0);
        f3(d->atten, l->atten, 0);
        if (l->kind == RT_LIGHT_SPOT) {
            double drop = l->dropoff < 0 ? 0 : l->dropoff > 1 ? 1 : l->dropoff;
            d->spot[0] = (float)cos(l->cutoff * M_PI / 180.0);
            d->spot[1] = (float)(128.0 * drop);
        }
        o->features.light_types[d->type]++;
        if (!all_finite(d->color, 20)) {
            rt_diag_error(diag, l->loc.file, l->loc.line, l->loc.col, "a number of this light is " RT_TOO_LARGE);
            return 2;
        }
    }
    return 0;
}

/* What a list of shape items expands to, counted up to just past the
 * limits before anything is allocated: macros that instance one another
 * many times over would otherwise fill memory before the primitive limit
 * is reached or, empty, take forever. */
typedef struct expansion {
    double prims, items, max_prims, max_items;
} expansion;

static void count_expansion(const rt_scene *sc, rt_shape *const *items, int n, int depth, expansion *e)
{
    for (int i = 0; i < n && e->prims <= e->max_prims && e->items <= e->max_items && depth <= 256; i++) {
        const rt_shape *s = items[i];
        e->items++;
        if (s->kind == RT_SHAPE_GROUP || s->kind == RT_SHAPE_CSG)
            count_expansion(sc, s->children, s->nchildren, depth + 1, e);
        else if (s->kind == RT_SHAPE_MACRO_INSTANCE)
            count_expansion(sc, sc->macros[s->ref].children, sc->macros[s->ref].nchildren, depth + 1, e);
        else if (s->kind == RT_SHAPE_RAYFILE_INSTANCE)
            count_expansion(sc->includes[s->ref].scene, sc->includes[s->ref].scene->shapes,
                            sc->includes[s->ref].scene->nshapes, depth + 1, e);
        else
            e->prims++;
    }
}

/* The top-level items; consume: free each once packed (rt_pack_scene_freeing). */
static int pack_top(packer *pk, const rt_scene *scene, rt_scene *consume, const rt_mat4 *id)
{
    if (!consume) return pack_items(pk, scene, scene->shapes, scene->nshapes, id, 0);
    for (int i = 0; i < scene->nshapes; i++) {
        int r = pack_item(pk, scene, scene->shapes[i], id, 0);
        if (r) return r;
        rt_scene_free_shape(consume, i);
    }
    return 0;
}

static int pack_scene(const rt_scene *scene, rt_scene *consume, const rt_pack_opts *opts, rt_diag *diag,
                      rt_packed *out);

int rt_pack_scene(const rt_scene *scene, const rt_pack_opts *opts, rt_diag *diag, rt_packed *out)
{
    return pack_scene(scene, NULL, opts, diag, out);
}

int rt_pack_scene_freeing(rt_scene *scene, const rt_pack_opts *opts, rt_diag *diag, rt_packed *out)
{
    int r = pack_scene(scene, scene, opts, diag, out);
    rt_scene_free_shapes(scene);
    return r;
}

static int pack_scene(const rt_scene *scene, rt_scene *consume, const rt_pack_opts *opts, rt_diag *diag,
                      rt_packed *out)
{
    memset(out, 0, sizeof *out);
    packer pk = {.out = out, .diag = diag};
    pk.max_prims = opts && opts->max_prims > 0 ? opts->max_prims : RT_DEFAULT_MAX_PRIMS;
    if (opts && opts->rebase) {
        pk.rebase = 1;
        memcpy(pk.origin, opts->origin, sizeof pk.origin);
        memcpy(out->origin, opts->origin, sizeof out->origin);
    }
    rt_pack_opts defaults = {.light_radius = 0.1};
    if (!opts) opts = &defaults;
    expansion ex = {0, 0, pk.max_prims, 4.0 * pk.max_prims};
    for (int i = 0; i < scene->nshapes; i++) {
        count_expansion(scene, scene->shapes + i, 1, 0, &ex);
        if (ex.prims > ex.max_prims || ex.items > ex.max_items) {
            const rt_loc *at = &scene->shapes[i]->loc;
            rt_diag_error(diag, at->file, at->line, at->col, "scene expands to more than %.0f %s (macro or rayfile instancing?)",
                          ex.prims > ex.max_prims ? ex.max_prims : ex.max_items,
                          ex.prims > ex.max_prims ? "primitives" : "shape items");
            return 2;
        }
    }
    double need = scene->model_bytes + ex.prims * RT_BYTES_PER_PRIM + opts->image_bytes;
    if (opts->max_memory > 0 && need > opts->max_memory) {
        rt_diag_error(diag, scene->path, 0, 0,
                      "the scene needs about %.0f MiB from file to image (%.0f primitives after instancing; %.0f MiB "
                      "of it the image's buffers), over the memory budget of %.0f MiB (--max-memory raises the budget)",
                      need / 1048576, ex.prims, opts->image_bytes / 1048576, opts->max_memory / 1048576);
        return 2;
    }
    /* the primitives at their final number (a CSG object adds one more,
     * which grow reallocates for), aligned so a CPU device reads them in place */
    if (ex.prims > 0) {
        out->prims = rt_alloc_aligned(sizeof(rt_prim) * (size_t)ex.prims);
        out->bounds = malloc(sizeof(rt_bounds) * (size_t)ex.prims);
        if (!out->prims || !out->bounds) {
            rt_packed_free(out);
            rt_diag_error(diag, scene->path, 0, 0, "out of memory");
            return 2;
        }
        pk.cap_prims = (int)ex.prims;
    }
    rt_mat4 id;
    rt_mat4_identity(&id);
    int r = material_offset(&pk, scene) < 0 ? 2 : pack_top(&pk, scene, consume, &id);
    out->nobjects = out->nprims;
    int cap_csg_nodes = 0;
    for (int i = 0; !r && i < pk.ncsg; i++) r = csg_pack(&pk, &pk.csg[i], &cap_csg_nodes);
    free(pk.csg);
    const rt_camera *c = &scene->camera;
    if (!r && (!fit_float(c->eye, 3) || !fit_float(scene->background, 3) || !fit_float(scene->ambient, 3) ||
               (scene->has_focal_blur && (!fit_float(&scene->focus, 1) || !fit_float(&scene->aperture, 1))))) {
        rt_diag_error(diag, scene->path, 0, 0, "a number of #camera, #background, #ambient or #focal_blur is " RT_TOO_LARGE);
        r = 2;
    }
    if (!r) r = pack_lights(scene, opts, out, diag);
    free(pk.scenes);
    free(pk.scene_offsets);
    if (r) {
        rt_packed_free(out);
        return r;
    }
    rt_bounds *sb = &out->scene_bounds;
    if (out->nobjects == 0) {
        memset(sb, 0, sizeof *sb);
    } else {
        *sb = out->bounds[0];
        for (int i = 1; i < out->nobjects; i++)
            for (int k = 0; k < 3; k++) {
                sb->lo[k] = fminf(sb->lo[k], out->bounds[i].lo[k]);
                sb->hi[k] = fmaxf(sb->hi[k], out->bounds[i].hi[k]);
            }
    }
    /* device buffers may not be empty */
    if (!out->prims) out->prims = calloc(1, sizeof(rt_prim));
    if (!out->bounds) out->bounds = calloc(1, sizeof(rt_bounds));
    if (!out->xforms) out->xforms = calloc(1, sizeof(rt_xform));
    if (!out->materials) out->materials = calloc(1, sizeof(rt_dev_material));
    if (!out->csg_nodes) out->csg_nodes = calloc(1, sizeof(rt_csg_node));
    if (!out->textures) out->textures = calloc(1, sizeof(rt_dev_texture));
    if (!out->texels) out->texels = calloc(3, sizeof(float));
    if (!out->patterns) out->patterns = calloc(1, sizeof(rt_dev_pattern));
    if (!out->gradient_keys) out->gradient_keys = calloc(4, sizeof(float));
    return 0;
}

void rt_packed_free(rt_packed *p)
{
    free(p->prims);
    free(p->bounds);
    free(p->xforms);
    free(p->materials);
    free(p->lights);
    free(p->csg_nodes);
    rt_pack_maps_free(p);
    memset(p, 0, sizeof *p);
}

rt_ref *rt_pack_refs(const rt_packed *p, const int *leaf_prims, int n)
{
    rt_ref *r = rt_calloc_aligned(n > 0 ? (size_t)n : 1, sizeof *r);
    if (!r) return NULL;
    for (int j = 0; j < n; j++) {
        const rt_prim *q = &p->prims[leaf_prims[j]];
        r[j].prim = leaf_prims[j];
        int plain = q->xform < 0 && !(q->flags & RT_PF_CUTOUT);
        r[j].kind = !plain ? RT_REF_OTHER
                    : q->type == RT_PRIM_SPHERE ? RT_REF_SPHERE
                    : q->type == RT_PRIM_TRIANGLE ? RT_REF_TRIANGLE
                                                  : RT_REF_OTHER;
        int ng = r[j].kind == RT_REF_SPHERE ? 4 : r[j].kind == RT_REF_TRIANGLE ? 9 : 0;
        memcpy(r[j].g, q->d, sizeof(float) * (size_t)ng);
    }
    return r;
}
