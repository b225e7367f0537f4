#define _DEFAULT_SOURCE
#include "pack/maps.h"

#include <limits.h>
#include <stdint.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "scene/expr.h"

/* Index of image img among p's textures (appended the first time); -1 for
 * none, -2 out of memory, -3 too many texels. */
static int texture_index(rt_packed *p, const rt_image *img)
{
    if (!img || img->width <= 0 || img->height <= 0 || !img->rgb) return -1;
    for (int i = 0; i < p->ntextures; i++)
        if (p->texture_images[i] == img) return i;
    size_t n = (size_t)img->width * (size_t)img->height;
    if (p->ntexels + n > (size_t)INT_MAX / 3) return -3;
    rt_dev_texture *t = realloc(p->textures, sizeof *t * (size_t)(p->ntextures + 1));
    if (!t) return -2;
    p->textures = t;
    const rt_image **src = realloc(p->texture_images, sizeof *src * (size_t)(p->ntextures + 1));
    if (!src) return -2;
    p->texture_images = src;
    float *tx = realloc(p->texels, sizeof *tx * 3 * (p->ntexels + n));
    if (!tx) return -2;
    p->texels = tx;
    memcpy(tx + 3 * p->ntexels, img->rgb, sizeof *tx * 3 * n);
    rt_dev_texture *d = &t[p->ntextures];
    memset(d, 0, sizeof *d);
    d->offset = (rt_i32)p->ntexels;
    d->width = img->width;
    d->height = img->height;
    src[p->ntextures] = img;
    p->ntexels += n;
    return p->ntextures++;
}

static int add_keys(rt_packed *p, const rt_grad_key *k, int n)
{
    float *g = realloc(p->gradient_keys, sizeof *g * 4 * (size_t)(p->ngradient_keys + n));
    if (!g) return -1;
    p->gradient_keys = g;
    for (int i = 0; i < n; i++) {
        float *d = g + 4 * (size_t)(p->ngradient_keys + i);
        d[0] = (float)k[i].t, d[1] = (float)k[i].rgb[0], d[2] = (float)k[i].rgb[1], d[3] = (float)k[i].rgb[2];
    }
    int first = p->ngradient_keys;
    p->ngradient_keys += n;
    return first;
}

_Static_assert(RT_EXPR_END == RT_PF_OP_END && RT_EXPR_NUM == RT_PF_OP_NUM && RT_EXPR_NEG == RT_PF_OP_NEG &&
                   RT_EXPR_POW == RT_PF_OP_POW && RT_EXPR_FRACT == RT_PF_OP_FRACT && RT_EXPR_CLAMP == RT_PF_OP_CLAMP,
               "host/scene/expr.h's op codes are kernels/layout.h's");

/* First instruction in p->pf_code of the expression's program (appended
 * the first time; the same program is shared); -1 out of memory, -2 too
 * long, -3 too deep a stack. */
static int expr_index(rt_packed *p, const char *expr)
{
    rt_expr_op ops[RT_MAX_PF_OPS];
    int n, depth;
    if (rt_expr_to_postfix(expr, ops, RT_MAX_PF_OPS, &n, &depth)) return -2;
    if (depth > RT_PF_STACK) return -3;
    rt_i32 code[RT_MAX_PF_OPS][4];
    memset(code, 0, sizeof code);
    for (int i = 0; i < n; i++) {
        code[i][0] = (rt_i32)ops[i].op;
        if (ops[i].op != RT_EXPR_NUM) continue;
        float f = (float)ops[i].num; /* what R(c) gives the float kernel: the nearest float */
        uint64_t bits;
        memcpy(&code[i][1], &f, sizeof f);
        memcpy(&bits, &ops[i].num, sizeof bits);
        code[i][2] = (rt_i32)(uint32_t)bits, code[i][3] = (rt_i32)(uint32_t)(bits >> 32);
    }
    for (int e = 0; e < p->nexprs; e++) {
        int at = p->expr_first[e];
        if (at + n <= p->npf_code && memcmp(p->pf_code[at], code, sizeof code[0] * (size_t)n) == 0) return at;
    }
    rt_i32(*c)[4] = realloc(p->pf_code, sizeof *c * (size_t)(p->npf_code + n));
    if (!c) return -1;
    p->pf_code = c;
    int *f = realloc(p->expr_first, sizeof *f * (size_t)(p->nexprs + 1));
    if (!f) return -1;
    p->expr_first = f;
    memcpy(c[p->npf_code], code, sizeof code[0] * (size_t)n);
    f[p->nexprs++] = p->npf_code;
    p->npf_code += n;
    return f[p->nexprs - 1];
}

int rt_pack_material_maps(rt_packed *p, const rt_scene *s, const rt_material *m, rt_dev_material *d, rt_diag *diag)
{
    const rt_loc *l = &m->loc;
    const rt_image *img[4] = {m->tex, m->bump, m->alpha, m->cut};
    int idx[4];
    for (int i = 0; i < 4; i++) {
        idx[i] = texture_index(p, img[i]);
        if (idx[i] == -2) {
            rt_diag_error(diag, l->file, l->line, l->col, "out of memory packing the images of material '%s'", m->name);
            return 2;
        }
        if (idx[i] == -3) {
            rt_diag_error(diag, l->file, l->line, l->col,
                          "material '%s': the scene's map images have more than %d texels in all", m->name,
                          INT_MAX / 3);
            return 2;
        }
    }
    d->tex_map = idx[0], d->bump_map = idx[1], d->alpha_map = idx[2], d->cut_map = idx[3];
    d->pattern = -1;
    if (!m->procedural) return 0;

    rt_dev_pattern pt;
    memset(&pt, 0, sizeof pt);
    pt.octaves = m->octaves;
    if (pt.octaves > RT_MAX_OCTAVES) {
        rt_diag_warn_unique(diag, l->file, l->line, l->col,
                            "material '%s': -po %d octaves add nothing past %d; using %d", m->name, m->octaves,
                            RT_MAX_OCTAVES, RT_MAX_OCTAVES);
        pt.octaves = RT_MAX_OCTAVES;
    }
    pt.persistence = (float)m->persistence;
    pt.scale = (float)m->pscale;
    pt.offset = (float)m->poffset;
    /* built-in grey ramp: t = -1 black .. t = 1 white (extensions.md 3) */
    static const rt_grad_key grey[2] = {{-1, {0, 0, 0}}, {1, {1, 1, 1}}};
    const rt_grad_key *keys = grey;
    int nkeys = 2;
    if (m->gradient >= 0 && m->gradient < s->ngradients) {
        keys = s->gradients[m->gradient].keys;
        nkeys = s->gradients[m->gradient].nkeys;
    }
    pt.first_key = add_keys(p, keys, nkeys);
    pt.nkeys = nkeys;
    pt.expr = -1;
    if (pt.first_key < 0) {
        rt_diag_error(diag, l->file, l->line, l->col, "out of memory packing material '%s'", m->name);
        return 2;
    }
    if (m->expr[0]) {
        pt.expr = expr_index(p, m->expr);
        if (pt.expr < 0) {
            if (pt.expr == -2)
                rt_diag_error(diag, l->file, l->line, l->col,
                              "material '%s': the -pf expression is too long for the kernel (more than %d "
                              "operations)",
                              m->name, RT_MAX_PF_OPS - 1);
            else if (pt.expr == -3)
                rt_diag_error(diag, l->file, l->line, l->col,
                              "material '%s': the -pf expression nests too deeply for the kernel (more than %d "
                              "values pending at once)",
                              m->name, RT_PF_STACK);
            else
                rt_diag_error(diag, l->file, l->line, l->col, "out of memory packing material '%s'", m->name);
            return 2;
        }
    }
    rt_dev_pattern *np = realloc(p->patterns, sizeof *np * (size_t)(p->npatterns + 1));
    if (!np) {
        rt_diag_error(diag, l->file, l->line, l->col, "out of memory packing material '%s'", m->name);
        return 2;
    }
    p->patterns = np;
    np[p->npatterns] = pt;
    d->pattern = p->npatterns++;
    if (!isfinite(pt.persistence) || !isfinite(pt.scale) || !isfinite(pt.offset)) {
        rt_diag_error(diag, l->file, l->line, l->col, "material '%s': a -pp, -ps or -pa number is too large for the "
                      "renderer's single-precision floats (at most 3.4e38)", m->name);
        return 2;
    }
    for (int i = 0; i < 4 * nkeys; i++)
        if (!isfinite(p->gradient_keys[4 * (size_t)pt.first_key + (size_t)i])) {
            rt_diag_error(diag, l->file, l->line, l->col, "material '%s': a number of its gradient is too large for "
                          "the renderer's single-precision floats (at most 3.4e38)", m->name);
            return 2;
        }
    return 0;
}

void rt_pack_maps_free(rt_packed *p)
{
    free(p->textures);
    free(p->texels);
    free(p->patterns);
    free(p->gradient_keys);
    free(p->pf_code);
    free(p->expr_first);
    free(p->texture_images);
}
