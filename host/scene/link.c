/* Name resolution after a whole file is parsed, so references may point
 * forward: shape materials, macro and rayfile instances, material
 * gradients. Each scene links against its own tables. The error reported is
 * the earliest in the file, whatever order the tables are walked in. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/names.h"
#include "scene/parser.h"

typedef struct linker {
    rt_scene *s;
    rt_diag *diag;
    int failed;
    rt_loc at;
    char msg[512];
    rt_names materials, macros, includes, gradients;
    /* the material names looked up last and what they found (names are
     * interned: one pointer a text): a scene is mostly runs of a few */
#define RT_LINK_MEMO 4
    const char *memo_name[RT_LINK_MEMO];
    int memo_material[RT_LINK_MEMO], memo_next;
} linker;

static void problem(linker *l, rt_loc at, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void problem(linker *l, rt_loc at, const char *fmt, ...)
{
    if (l->failed && (l->at.line < at.line || (l->at.line == at.line && l->at.col <= at.col))) return;
    l->failed = 1;
    l->at = at;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(l->msg, sizeof l->msg, fmt, ap);
    va_end(ap);
}

static int find_material(linker *l, const char *name)
{
    for (int i = 0; i < RT_LINK_MEMO; i++)
        if (l->memo_name[i] == name) return l->memo_material[i];
    int m = rt_names_find(&l->materials, RT_NAME_TABLE(l->s->materials, rt_material), name);
    l->memo_name[l->memo_next] = name;
    l->memo_material[l->memo_next] = m;
    l->memo_next = (l->memo_next + 1) % RT_LINK_MEMO;
    return m;
}

static int find_macro(linker *l, const char *name)
{
    return rt_names_find(&l->macros, RT_NAME_TABLE(l->s->macros, rt_macro), name);
}

static int find_include(linker *l, const char *name)
{
    return rt_names_find(&l->includes, RT_NAME_TABLE(l->s->includes, rt_include), name);
}

static int find_gradient(linker *l, const char *name)
{
    return rt_names_find(&l->gradients, RT_NAME_TABLE(l->s->gradients, rt_gradient), name);
}

static void link_shape(linker *l, rt_shape *sh)
{
    switch (sh->kind) {
    case RT_SHAPE_GROUP:
    case RT_SHAPE_CSG:
        for (int i = 0; i < sh->nchildren; i++) link_shape(l, sh->children[i]);
        return;
    case RT_SHAPE_MACRO_INSTANCE:
        sh->ref = find_macro(l, sh->ref_name);
        if (sh->ref < 0) problem(l, sh->loc, "undefined macro '%s'", sh->ref_name);
        return;
    case RT_SHAPE_RAYFILE_INSTANCE:
        sh->ref = find_include(l, sh->ref_name);
        if (sh->ref < 0) problem(l, sh->loc, "undefined rayfile include '%s'", sh->ref_name);
        return;
    default:
        sh->material = find_material(l, sh->material_name);
        if (sh->material < 0) problem(l, sh->loc, "undefined material '%s'", sh->material_name);
        return;
    }
}

/* ---- macros that instance themselves ---- */

typedef struct cycle_search {
    linker *l;
    int *state; /* 0 unvisited, 1 on the stack, 2 done */
    int *stack;
    int depth;
} cycle_search;

static int visit_macro(cycle_search *c, int m);

static int visit_shapes(cycle_search *c, rt_shape **items, int n)
{
    for (int i = 0; i < n; i++) {
        rt_shape *sh = items[i];
        if (sh->kind == RT_SHAPE_GROUP || sh->kind == RT_SHAPE_CSG) {
            if (visit_shapes(c, sh->children, sh->nchildren) != 0) return -1;
            continue;
        }
        if (sh->kind != RT_SHAPE_MACRO_INSTANCE) continue;
        int r = sh->ref;
        if (c->state[r] == 1) {
            const rt_scene *s = c->l->s;
            char chain[400] = "";
            size_t len = 0;
            int from = 0;
            while (c->stack[from] != r) from++;
            if (from < c->depth - 1) { /* indirect: name the path */
                for (int k = from; k < c->depth && len < sizeof chain; k++)
                    len += (size_t)snprintf(chain + len, sizeof chain - len, "%s -> ",
                                            s->macros[c->stack[k]].name);
                if (len < sizeof chain) snprintf(chain + len, sizeof chain - len, "%s", s->macros[r].name);
                problem(c->l, sh->loc, "macro '%s' instances itself (%s)", s->macros[r].name, chain);
            } else {
                problem(c->l, sh->loc, "macro '%s' instances itself", s->macros[r].name);
            }
            return -1;
        }
        /* past the packer's nesting limit a chain is an error there anyway (a cycle
         * too); stopping here bounds the recursion on a chain of 100,000 macros */
        if (c->state[r] == 0 && c->depth < RT_MAX_NESTING && visit_macro(c, r) != 0) return -1;
    }
    return 0;
}

static int visit_macro(cycle_search *c, int m)
{
    c->state[m] = 1;
    c->stack[c->depth++] = m;
    const rt_macro *mac = &c->l->s->macros[m];
    if (visit_shapes(c, mac->children, mac->nchildren) != 0) return -1;
    c->depth--;
    c->state[m] = 2;
    return 0;
}

static int check_macro_cycles(linker *l)
{
    int n = l->s->nmacros;
    if (n == 0) return 0;
    cycle_search c = {l, calloc((size_t)n, sizeof(int)), calloc((size_t)n, sizeof(int)), 0};
    int rc = 0;
    if (!c.state || !c.stack) {
        problem(l, l->s->macros[0].loc, "out of memory");
        rc = -1;
    }
    for (int m = 0; rc == 0 && m < n; m++)
        if (c.state[m] == 0) rc = visit_macro(&c, m);
    free(c.state);
    free(c.stack);
    return rc;
}

int rt_scene_link(rt_scene *s, rt_diag *diag)
{
    linker l;
    memset(&l, 0, sizeof l);
    l.s = s;
    l.diag = diag;
    if (rt_names_build(&l.materials, RT_NAME_TABLE(s->materials, rt_material), s->nmaterials) != 0 ||
        rt_names_build(&l.macros, RT_NAME_TABLE(s->macros, rt_macro), s->nmacros) != 0 ||
        rt_names_build(&l.includes, RT_NAME_TABLE(s->includes, rt_include), s->nincludes) != 0 ||
        rt_names_build(&l.gradients, RT_NAME_TABLE(s->gradients, rt_gradient), s->ngradients) != 0) {
        l.failed = 1;
        l.at = (rt_loc){s->path, 0, 0};
        snprintf(l.msg, sizeof l.msg, "out of memory");
    }
    for (int i = 0; i < s->nshapes && !l.failed; i++) link_shape(&l, s->shapes[i]);
    for (int m = 0; m < s->nmacros; m++)
        for (int i = 0; i < s->macros[m].nchildren; i++) link_shape(&l, s->macros[m].children[i]);
    for (int i = 0; i < s->nmaterials; i++) {
        rt_material *mat = &s->materials[i];
        mat->gradient = -1;
        if (!mat->grad_name[0]) continue;
        mat->gradient = find_gradient(&l, mat->grad_name);
        if (mat->gradient < 0) problem(&l, mat->loc, "undefined gradient '%s'", mat->grad_name);
    }
    if (!l.failed) check_macro_cycles(&l);
    rt_names_free(&l.materials);
    rt_names_free(&l.macros);
    rt_names_free(&l.includes);
    rt_names_free(&l.gradients);
    if (l.failed) {
        rt_diag_error(diag, l.at.file, l.at.line, l.at.col, "%s", l.msg);
        return -1;
    }
    return 0;
}
