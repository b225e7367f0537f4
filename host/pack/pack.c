#define _DEFAULT_SOURCE
#include "pack/pack.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

_Static_assert(sizeof(rt_prim) == 96, "rt_prim layout");
_Static_assert(sizeof(rt_xform) == 64, "rt_xform layout");
_Static_assert(sizeof(rt_dev_material) == 96, "rt_dev_material layout");
_Static_assert(sizeof(rt_dev_light) == 96, "rt_dev_light layout");
_Static_assert(sizeof(rt_frame) == 176, "rt_frame layout");
_Static_assert(sizeof(rt_node) == 48, "rt_node layout");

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
    for (int c = 0; c < 8; c++) {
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
            p->d[k] = (float)(g[k] - 0.5 * g[3 + k]);
            p->d[3 + k] = (float)(g[k] + 0.5 * g[3 + k]);
        }
        break;
    default:
        for (int k = 0; k < 5; k++) p->d[k] = (float)g[k];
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
    if (!all_finite(p->d, 16) || !isfinite(p->bump) || !all_finite(wb->lo, 3) || !all_finite(wb->hi, 3) ||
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
    o->nprims++;
    return 0;
}

static int pack_items(packer *pk, const rt_scene *sc, rt_shape *const *items, int n, const rt_mat4 *o2w,
                      int depth);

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
        /* Rendered as its plain operands until CSG evaluation lands (issue 5). */
        pk->out->features.any_csg = 1;
        return pack_items(pk, sc, s->children, s->nchildren, o2w, depth + 1);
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
    o->lights = calloc((size_t)(s->nlights ? s->nlights : 1), sizeof(rt_dev_light));
    o->nlights = s->nlights;
    for (int i = 0; i < s->nlights; i++) {
        const rt_light *l = &s->lights[i];
        rt_dev_light *d = &o->lights[i];
        d->type = l->kind == RT_LIGHT_DIR ? RT_DEV_LIGHT_DIR : l->kind == RT_LIGHT_POINT ? RT_DEV_LIGHT_POINT : RT_DEV_LIGHT_SPOT;
        f3(d->color, l->color, 0);
        f3(d->pos, l->pos, (float)(l->radius >= 0 ? l->radius : opts->light_radius));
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

int rt_pack_scene(const rt_scene *scene, const rt_pack_opts *opts, rt_diag *diag, rt_packed *out)
{
    memset(out, 0, sizeof *out);
    packer pk = {.out = out, .diag = diag};
    pk.max_prims = opts && opts->max_prims > 0 ? opts->max_prims : RT_DEFAULT_MAX_PRIMS;
    rt_pack_opts defaults = {.light_radius = 0.1};
    if (!opts) opts = &defaults;
    rt_mat4 id;
    rt_mat4_identity(&id);
    int r = material_offset(&pk, scene) < 0 ? 2 : pack_items(&pk, scene, scene->shapes, scene->nshapes, &id, 0);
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
    if (out->nprims == 0) {
        memset(sb, 0, sizeof *sb);
    } else {
        *sb = out->bounds[0];
        for (int i = 1; i < out->nprims; i++)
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
    return 0;
}

void rt_packed_free(rt_packed *p)
{
    free(p->prims);
    free(p->bounds);
    free(p->xforms);
    free(p->materials);
    free(p->lights);
    memset(p, 0, sizeof *p);
}
