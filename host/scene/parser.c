/* RAY parser: ray-format.md with the project's decisions (extensions.md).
 *
 * Strict where the original was lenient: whole-word directives, numbers
 * checked, the first error stops parsing with file:line:col. Every object is
 * attached to the scene as soon as it is created, so that on an error
 * rt_scene_free reclaims everything.
 */
#include "scene/parser.h"
#include "util/basis.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "image/image.h"
#include "scene/expr.h"
#include "scene/lexer.h"
#include "scene/names.h"

#define MAX_NESTING 256 /* groups, macros and CSG inside each other */

typedef enum word_id {
    W_NONE = -1,
    W_VERSION,
    W_RAYFILE_END,
    W_BACKGROUND,
    W_AMBIENT,
    W_CAMERA,
    W_FOCAL_BLUR,
    W_LIGHT_DIR,
    W_LIGHT_POINT,
    W_LIGHT_SPOT,
    W_MATERIAL,
    W_GRAD_BEGIN,
    W_GRAD_END,
    W_MACRO_BEGIN,
    W_MACRO_END,
    W_RAYFILE_INCLUDE,
    W_TRANSLATE,
    W_ROTATE,
    W_SCALE,
    W_GROUP_END,
    W_CSG_END,
    /* shape items: allowed at the top level and inside groups, macros and CSG */
    W_GROUP_BEGIN,
    W_CSG_BEGIN,
    W_SPHERE,
    W_TRIANGLE,
    W_BOX,
    W_CYLINDER,
    W_CONE,
    W_TORUS,
    W_MACRO_INSTANCE,
    W_RAYFILE_INSTANCE,
    W_COUNT
} word_id;

static const char *const words[W_COUNT] = {
    [W_VERSION] = "#version",
    [W_RAYFILE_END] = "#rayfile_end",
    [W_BACKGROUND] = "#background",
    [W_AMBIENT] = "#ambient",
    [W_CAMERA] = "#camera",
    [W_FOCAL_BLUR] = "#focal_blur",
    [W_LIGHT_DIR] = "#light_dir",
    [W_LIGHT_POINT] = "#light_point",
    [W_LIGHT_SPOT] = "#light_spot",
    [W_MATERIAL] = "#material",
    [W_GRAD_BEGIN] = "#grad_begin",
    [W_GRAD_END] = "#grad_end",
    [W_MACRO_BEGIN] = "#macro_begin",
    [W_MACRO_END] = "#macro_end",
    [W_RAYFILE_INCLUDE] = "#rayfile_include",
    [W_TRANSLATE] = "#translate",
    [W_ROTATE] = "#rotate",
    [W_SCALE] = "#scale",
    [W_GROUP_END] = "#group_end",
    [W_CSG_END] = "#csg_end",
    [W_GROUP_BEGIN] = "#group_begin",
    [W_CSG_BEGIN] = "#csg_begin",
    [W_SPHERE] = "#sphere",
    [W_TRIANGLE] = "#triangle",
    [W_BOX] = "#box",
    [W_CYLINDER] = "#cylinder",
    [W_CONE] = "#cone",
    [W_TORUS] = "#torus",
    [W_MACRO_INSTANCE] = "#macro_instance",
    [W_RAYFILE_INSTANCE] = "#rayfile_instance",
};

static int is_shape_word(word_id w) { return w >= W_GROUP_BEGIN && w < W_COUNT; }

typedef struct parser {
    rt_loader *ld;
    rt_diag *diag;
    rt_scene *scene;
    rt_lexer lx;
    const char *file;        /* interned */
    char dir[RT_PATH_MAX];   /* directory of file, "" when it has none */
    rt_parse_frame frame;
    int depth;               /* of includes: 0 for the top file */
    int nesting;             /* of groups, macros and CSG */
    rt_names materials, gradients, macros, includes; /* of this file's scene, by name */
    word_id last_word;       /* the directive found last (a scene is mostly runs of one) */
} parser;

static word_id lookup_word(parser *p, const char *text)
{
    if (text[0] != '#') return W_NONE;
    if (p->last_word != W_NONE && strcmp(words[p->last_word], text) == 0) return p->last_word;
    for (int i = 0; i < W_COUNT; i++) /* the second byte first: one strcmp, mostly */
        if (words[i][1] == text[1] && strcmp(words[i], text) == 0) return p->last_word = (word_id)i;
    return W_NONE;
}

/* A list of shape items to append to: the scene's top level, a macro, a
 * group's or a CSG node's children. */
typedef struct shape_list {
    rt_shape ***items;
    int *n;
} shape_list;

/* ---- diagnostics ---- */

static int verror(parser *p, int line, int col, const char *fmt, va_list ap)
{
    char msg[2048];
    vsnprintf(msg, sizeof msg, fmt, ap);
    rt_diag_error(p->diag, p->file, line, col, "%s", msg);
    return -1;
}

static int error_at(parser *p, int line, int col, const char *fmt, ...) __attribute__((format(printf, 4, 5)));
static int error_at(parser *p, int line, int col, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    verror(p, line, col, fmt, ap);
    va_end(ap);
    return -1;
}

static int error_tok(parser *p, const rt_token *t, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int error_tok(parser *p, const rt_token *t, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    verror(p, t->line, t->col, fmt, ap);
    va_end(ap);
    return -1;
}

static int error_eof(parser *p, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static int error_eof(parser *p, const char *fmt, ...)
{
    int line, col;
    rt_lexer_eof_pos(&p->lx, &line, &col);
    va_list ap;
    va_start(ap, fmt);
    verror(p, line, col, fmt, ap);
    va_end(ap);
    return -1;
}

static void warn_at(parser *p, int line, int col, const char *fmt, ...) __attribute__((format(printf, 4, 5)));
static void warn_at(parser *p, int line, int col, const char *fmt, ...)
{
    char msg[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    rt_diag_warn(p->diag, p->file, line, col, "%s", msg);
}

static int out_of_memory(parser *p, const rt_token *t) { return error_tok(p, t, "out of memory"); }

/* "unknown directive '#cameraX' (did you mean #camera?)": the original matched
 * by prefix, so a known word that begins the token is the likely intent. */
static int unknown_directive(parser *p, const rt_token *t, const char *expected)
{
    const char *guess = NULL;
    for (int i = 0; i < W_COUNT; i++) {
        size_t n = strlen(words[i]);
        if (strncmp(t->text, words[i], n) == 0 && (!guess || n > strlen(guess))) guess = words[i];
    }
    if (guess)
        return error_tok(p, t, "unknown directive '%s' (did you mean %s?)", t->text, guess);
    return error_tok(p, t, "unknown directive '%s' (expected %s)", t->text, expected);
}

/* ---- arrays ---- */

/* Grows *arr so that index n fits; capacities are powers of two, so a
 * reallocation happens only when n is one. */
static int grow(void **arr, int n, size_t elem)
{
    if (n > 0 && (n & (n - 1)) != 0) return 0;
    size_t cap = n ? 2 * (size_t)n : 1;
    void *g = realloc(*arr, cap * elem);
    if (!g) return -1;
    *arr = g;
    return 0;
}

static int list_push(shape_list l, rt_shape *s)
{
    if (grow((void **)l.items, *l.n, sizeof **l.items) != 0) return -1;
    (*l.items)[(*l.n)++] = s;
    return 0;
}

/* "1.5 GiB" */
static const char *human_bytes(double b, char buf[32])
{
    static const char *const unit[] = {"bytes", "KiB", "MiB", "GiB", "TiB"};
    int u = 0;
    while (b >= 1024 && u < 4) b /= 1024, u++;
    snprintf(buf, 32, u ? "%.1f %s" : "%.0f %s", b, unit[u]);
    return buf;
}

/* The memory estimate, checked as each shape is read: its model and what it
 * will cost as a primitive on the way to the image (RT_BYTES_PER_PRIM). */
static int over_memory_budget(parser *p, rt_shape_kind kind, const rt_token *t)
{
    rt_loader *ld = p->ld;
    ld->nshapes++;
    ld->root->model_bytes += (double)RT_SHAPE_SIZE(kind) + RT_SHAPE_OVERHEAD;
    double need = ld->root->model_bytes + ld->nshapes * RT_BYTES_PER_PRIM;
    if (!ld->max_memory || need <= ld->max_memory) return 0;
    char a[32], b[32];
    error_tok(p, t, "the scene needs more memory than the budget of %s: %.0f shape items so far need about %s "
                    "from file to image (--max-memory raises the budget)",
              human_bytes(ld->max_memory, a), ld->nshapes, human_bytes(need, b));
    return 1;
}

static rt_shape *new_shape(parser *p, rt_shape_kind kind, const rt_token *t, shape_list dst)
{
    if (over_memory_budget(p, kind, t)) return NULL;
    rt_shape *s = calloc(1, RT_SHAPE_SIZE(kind));
    if (!s || list_push(dst, s) != 0) {
        free(s);
        out_of_memory(p, t);
        return NULL;
    }
    s->kind = kind;
    s->loc = (rt_loc){p->file, t->line, t->col};
    s->name = s->material_name = s->ref_name = "";
    s->material = -1;
    s->ref = -1;
    if (kind == RT_SHAPE_GROUP) rt_mat4_identity(&s->xform);
    return s;
}

/* ---- numbers ---- */

typedef struct num_pos {
    int line, col;
} num_pos;

/* Reads `count` numbers of directive `what`; positions go to pos if given. */
static int read_numbers(parser *p, const char *what, int count, double *out, num_pos *pos)
{
    for (int i = 0; i < count; i++) {
        int line, col;
        if (rt_lexer_number_fast(&p->lx, &out[i], &line, &col)) {
            if (pos) pos[i] = (num_pos){line, col};
            continue;
        }
        const rt_token *ahead;
        rt_lex_status st = rt_lexer_peek(&p->lx, &ahead);
        double dummy;
        rt_num_status ns = st == RT_LEX_OK ? rt_number_double(ahead->text, &dummy) : RT_NUM_INVALID;
        if (ns == RT_NUM_OK) { /* the common case: the value is read once, the token just consumed */
            if (pos) pos[i] = (num_pos){ahead->line, ahead->col};
            out[i] = dummy;
            rt_token t;
            rt_lexer_next(&p->lx, &t);
            continue;
        }
        char ctx[160] = "";
        /* the context text is built only when the number is missing or bad */
        if (ns > RT_NUM_PREFIX)
            snprintf(ctx, sizeof ctx, "%.100s needs %d number%s, %d read", what, count,
                     count == 1 ? "" : "s", i);
        rt_token t;
        if (rt_lexer_double(&p->lx, &out[i], ctx[0] ? ctx : NULL, &t) != 0) return -1;
        if (pos) pos[i] = (num_pos){t.line, t.col};
    }
    return 0;
}

/* ---- words and flags ---- */

/* A name or path value: the next token, verbatim. */
static int read_word(parser *p, rt_token *t, const char *what)
{
    rt_lex_status st = rt_lexer_next(&p->lx, t);
    if (st == RT_LEX_ERROR) return -1;
    if (st == RT_LEX_EOF) return error_eof(p, "unexpected end of file (expected %s)", what);
    if (t->text[0] == '#' || strncmp(t->text, "--", 2) == 0)
        return error_tok(p, t, "expected %s, got '%s'", what, t->text);
    return 0;
}

/* Copies a flag value whose length parse_flags has already checked. */
static void set_text(char *dst, const char *src) { memcpy(dst, src, strlen(src) + 1); }

static int copy_name(parser *p, const rt_token *t, char *dst, size_t size, const char *what)
{
    size_t n = strlen(t->text);
    if (n >= size)
        return error_tok(p, t, "%s too long (%zu characters; at most %zu)", what, n, size - 1);
    memcpy(dst, t->text, n + 1);
    return 0;
}

typedef enum flag_kind { FLAG_NAME, FLAG_PATH, FLAG_DOUBLE, FLAG_INT, FLAG_BOOL } flag_kind;

typedef struct flag_spec {
    const char *sym;
    flag_kind kind;
    int required;
} flag_spec;

typedef struct flag_value {
    int given;
    int line, col; /* of the value (of the flag for BOOL) */
    char text[RT_PATH_MAX];
    double num;
    int inum;
} flag_value;

#define MAX_FLAGS 12

/* 1 when the next token reads as a value of this kind with no message that
 * would name the flag (so that text need not be built). */
static int flag_value_ok(parser *p, flag_kind kind)
{
    const rt_token *t;
    if (rt_lexer_peek(&p->lx, &t) != RT_LEX_OK) return 0;
    double d;
    int i;
    switch (kind) {
    case FLAG_DOUBLE: return rt_number_double(t->text, &d) <= RT_NUM_PREFIX;
    case FLAG_INT: return rt_number_int(t->text, &i) <= RT_NUM_PREFIX;
    default: return t->text[0] != '#' && strncmp(t->text, "--", 2) != 0;
    }
}

/* Flags up to and including the `--` (ray-format.md section 3). */
static int parse_flags(parser *p, const rt_token *dir, const flag_spec *specs, int nspecs,
                       flag_value *vals)
{
    for (int i = 0; i < nspecs; i++) vals[i].given = 0;
    for (;;) {
        rt_token t;
        rt_lex_status st = rt_lexer_next(&p->lx, &t);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF)
            return error_tok(p, dir, "missing '--' after flags of %s (end of file reached)", dir->text);
        if (strncmp(t.text, "--", 2) == 0) break;
        int k = -1;
        for (int i = 0; i < nspecs; i++) /* the second byte first: one strcmp, mostly */
            if (specs[i].sym[1] == t.text[1] && strcmp(t.text, specs[i].sym) == 0) k = i;
        if (k < 0) {
            if (t.text[0] == '-') {
                warn_at(p, t.line, t.col, "ignoring unrecognized flag '%s' for %s", t.text, dir->text);
                continue;
            }
            return error_tok(p, &t, "unexpected symbol '%s' in the flags of %s (expected a flag or '--')",
                             t.text, dir->text);
        }
        flag_value *v = &vals[k];
        if (v->given) return error_tok(p, &t, "duplicate flag '%s' in %s", t.text, dir->text);
        v->given = 1;
        v->line = t.line;
        v->col = t.col;
        /* the context text is built only when a message may need it */
        if (specs[k].kind == FLAG_BOOL) continue;
        char what[160];
        if (!flag_value_ok(p, specs[k].kind))
            snprintf(what, sizeof what, "a value for flag %s of %.40s", specs[k].sym, dir->text);
        else
            what[0] = '\0'; /* never shown */
        rt_token vt;
        switch (specs[k].kind) {
        case FLAG_BOOL: continue;
        case FLAG_DOUBLE:
            if (rt_lexer_double(&p->lx, &v->num, what, &vt) != 0) return -1;
            break;
        case FLAG_INT:
            if (rt_lexer_int(&p->lx, &v->inum, what, &vt) != 0) return -1;
            break;
        case FLAG_NAME:
        case FLAG_PATH:
            if (read_word(p, &vt, what) != 0) return -1;
            if (copy_name(p, &vt, v->text, specs[k].kind == FLAG_NAME ? RT_NAME_MAX : RT_PATH_MAX,
                          specs[k].kind == FLAG_NAME ? "name" : "value") != 0)
                return -1;
            break;
        }
        v->line = vt.line;
        v->col = vt.col;
    }
    for (int i = 0; i < nspecs; i++)
        if (specs[i].required && !vals[i].given)
            return error_tok(p, dir, "missing required flag %s for %s", specs[i].sym, dir->text);
    return 0;
}

/* ---- top-level settings ---- */

static int parse_color(parser *p, const rt_token *dir, double out[3])
{
    return read_numbers(p, dir->text, 3, out, NULL);
}

static int parse_camera(parser *p, const rt_token *dir)
{
    double v[10];
    if (read_numbers(p, dir->text, 10, v, NULL) != 0) return -1;
    rt_camera c;
    memset(&c, 0, sizeof c);
    memcpy(c.eye, v, sizeof c.eye);
    memcpy(c.dir, v + 3, sizeof c.dir);
    memcpy(c.up, v + 6, sizeof c.up);
    c.half_angle = v[9];
    switch (rt_camera_basis(c.dir, c.up, c.fdir, c.fright, c.fup)) {
    case RT_BASIS_DIR_ZERO: return error_tok(p, dir, "camera viewing direction is zero");
    case RT_BASIS_UP_ZERO: return error_tok(p, dir, "camera up vector is zero");
    case RT_BASIS_PARALLEL:
        return error_tok(p, dir, "camera up vector (%g %g %g) is parallel to the viewing direction", c.up[0],
                         c.up[1], c.up[2]);
    default: break;
    }
    if (!(c.half_angle > 0 && c.half_angle < 90))
        warn_at(p, dir->line, dir->col,
                "camera half-height angle %g is outside (0, 90) degrees: the view is degenerate",
                c.half_angle);
    p->scene->camera = c;
    p->scene->has_camera = 1;
    return 0;
}

static int parse_focal_blur(parser *p, const rt_token *dir)
{
    double v[2];
    num_pos pos[2];
    if (read_numbers(p, dir->text, 2, v, pos) != 0) return -1;
    if (!(v[0] > 0)) return error_at(p, pos[0].line, pos[0].col, "focal distance must be > 0, got %g", v[0]);
    if (!(v[1] >= 0)) return error_at(p, pos[1].line, pos[1].col, "aperture must be >= 0, got %g", v[1]);
    p->scene->has_focal_blur = 1;
    p->scene->focus = v[0];
    p->scene->aperture = v[1];
    return 0;
}

/* ---- lights ---- */

static void sanitize_attenuation(double a[3])
{
    for (int i = 0; i < 3; i++)
        if (a[i] < 0) a[i] = 0;
    if (a[0] == 0 && a[1] == 0 && a[2] == 0) a[0] = 1;
}

static int parse_light(parser *p, const rt_token *dir, word_id w)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 0}, {"-r", FLAG_DOUBLE, 0}};
    flag_value f[2];
    int nspecs = w == W_LIGHT_DIR ? 1 : 2;
    if (parse_flags(p, dir, specs, nspecs, f) != 0) return -1;
    if (nspecs == 2 && f[1].given && !(f[1].num >= 0))
        return error_at(p, f[1].line, f[1].col, "light radius must be >= 0, got %g", f[1].num);

    rt_light l;
    memset(&l, 0, sizeof l);
    l.loc = (rt_loc){p->file, dir->line, dir->col};
    if (f[0].given) set_text(l.name, f[0].text);
    l.radius = nspecs == 2 && f[1].given ? f[1].num : -1;
    double v[14];
    num_pos pos[14];
    int n = w == W_LIGHT_DIR ? 6 : w == W_LIGHT_POINT ? 9 : 14;
    if (read_numbers(p, dir->text, n, v, pos) != 0) return -1;
    memcpy(l.color, v, sizeof l.color);
    int dir_at = -1;
    if (w == W_LIGHT_DIR) {
        l.kind = RT_LIGHT_DIR;
        memcpy(l.dir, v + 3, sizeof l.dir);
        dir_at = 3;
    } else {
        memcpy(l.pos, v + 3, sizeof l.pos);
        if (w == W_LIGHT_POINT) {
            l.kind = RT_LIGHT_POINT;
            memcpy(l.atten, v + 6, sizeof l.atten);
        } else {
            l.kind = RT_LIGHT_SPOT;
            memcpy(l.dir, v + 6, sizeof l.dir);
            memcpy(l.atten, v + 9, sizeof l.atten);
            l.cutoff = v[12];
            l.dropoff = v[13];
            dir_at = 6;
        }
        sanitize_attenuation(l.atten);
    }
    if (dir_at >= 0 && rt_normalize3(l.dir) != 0)
        return error_at(p, pos[dir_at].line, pos[dir_at].col, "%s direction is zero", dir->text);

    rt_scene *s = p->scene;
    if (grow((void **)&s->lights, s->nlights, sizeof *s->lights) != 0) return out_of_memory(p, dir);
    s->lights[s->nlights++] = l;
    return 0;
}

/* A later definition of a name replaces the earlier one, in its place:
 * returns the earlier one's position (the caller moves the new one there),
 * or -1 after indexing the new one at `last`, or -2 out of memory. */
static int earlier_of(rt_names *ix, rt_name_table t, int last)
{
    const char *name = (const char *)t.first + t.offset + (size_t)last * t.stride;
    int j = rt_names_find(ix, t, name);
    if (j >= 0) return j;
    return rt_names_add(ix, t, last) == 0 ? -1 : -2;
}

/* ---- materials ---- */

static int join_path(parser *p, int line, int col, const char *path, char out[RT_PATH_MAX])
{
    int n;
    if (path[0] == '/' || !p->dir[0]) {
        n = snprintf(out, RT_PATH_MAX, "%s", path);
    } else {
        while (strncmp(path, "./", 2) == 0) path += 2;
        size_t dl = strlen(p->dir);
        n = snprintf(out, RT_PATH_MAX, "%s%s%s", p->dir, p->dir[dl - 1] == '/' ? "" : "/", path);
    }
    if (n < 0 || n >= RT_PATH_MAX)
        return error_at(p, line, col, "path '%s' too long after joining with the directory '%s'", path,
                        p->dir);
    return 0;
}

/* A map that cannot be read is a warning and the map does nothing (as in the
 * original); so is one over the texel budget, per map and for the scene. */
static void load_map(parser *p, const rt_material *m, const char *kind, const flag_value *f,
                     const char *path, rt_image **dst)
{
    char err[1024] = "", warn[1024] = "";
    rt_loader *ld = p->ld;
    uint64_t left = ld->max_scene_texels > ld->texels ? ld->max_scene_texels - ld->texels : 0;
    int scene_limited = left < ld->max_texels;
    uint64_t budget = scene_limited ? left : ld->max_texels;
    if (budget == 0) {
        warn_at(p, f->line, f->col,
                "cannot load %s '%s' for material '%s': the scene's maps already hold %llu texels, the limit "
                "for a scene (--max-scene-texels raises it)",
                kind, f->text, m->name, (unsigned long long)ld->texels);
        return;
    }
    rt_image *img = calloc(1, sizeof *img);
    if (!img) {
        warn_at(p, f->line, f->col, "cannot load %s '%s' for material '%s': out of memory", kind,
                f->text, m->name);
        return;
    }
    unsigned long long id[2] = {0, 0};
    unsigned char *raw = NULL;
    size_t rawlen = 0;
    int rc;
    if (ld->files) {
        const rt_memory_file *mf = rt_loader_memory_file(ld, path);
        if (mf)
            rc = rt_image_load(path, mf->data ? mf->data : (const unsigned char *)"", mf->len, budget, img, NULL,
                               &raw, &rawlen, err, sizeof err, warn, sizeof warn);
        else { /* as a file missing from the disk */
            snprintf(err, sizeof err, "cannot open '%.900s': %s", path, strerror(ENOENT));
            rc = -1;
        }
    } else {
        rc = rt_image_load(path, NULL, 0, budget, img, id, &raw, &rawlen, err, sizeof err, warn, sizeof warn);
    }
    if (raw || id[0] || id[1]) { /* opened: an input, whether or not it decodes */
        rt_file_id fid = {!ld->files, id[0], id[1]};
        int kept = rt_scene_add_input(ld->root, path, fid, ld->keep_bytes ? raw : NULL, rawlen);
        if (kept < 0) warn_at(p, f->line, f->col, "out of memory");
        if (kept == 1) raw = NULL;
    }
    free(raw);
    if (rc != 0) {
        free(img);
        const char *hint = rc != -2 ? ""
                           : scene_limited ? " (what is left of the scene's limit; --max-scene-texels raises it)"
                                           : " (a map's limit; --max-texels raises it)";
        warn_at(p, f->line, f->col, "cannot load %s '%s' for material '%s': %s%s", kind, f->text,
                m->name, err[0] ? err : "unknown error", hint);
        return;
    }
    ld->texels += (uint64_t)img->width * (uint64_t)img->height;
    ld->root->model_bytes += (double)img->width * (double)img->height * RT_BYTES_PER_TEXEL;
    if (warn[0]) warn_at(p, f->line, f->col, "%s '%s' for material '%s': %s", kind, f->text, m->name, warn);
    *dst = img;
}

enum { MF_N, MF_T, MF_U, MF_A, MF_X, MF_P, MF_PO, MF_PP, MF_PG, MF_PF, MF_PS, MF_PA, MF_COUNT };

static int parse_material(parser *p, const rt_token *dir)
{
    static const flag_spec specs[MF_COUNT] = {
        [MF_N] = {"-n", FLAG_NAME, 1},    [MF_T] = {"-t", FLAG_PATH, 0},
        [MF_U] = {"-u", FLAG_PATH, 0},    [MF_A] = {"-a", FLAG_PATH, 0},
        [MF_X] = {"-x", FLAG_PATH, 0},    [MF_P] = {"-p", FLAG_BOOL, 0},
        [MF_PO] = {"-po", FLAG_INT, 0},   [MF_PP] = {"-pp", FLAG_DOUBLE, 0},
        [MF_PG] = {"-pg", FLAG_NAME, 0},  [MF_PF] = {"-pf", FLAG_PATH, 0},
        [MF_PS] = {"-ps", FLAG_DOUBLE, 0}, [MF_PA] = {"-pa", FLAG_DOUBLE, 0},
    };
    flag_value f[MF_COUNT];
    if (parse_flags(p, dir, specs, MF_COUNT, f) != 0) return -1;
    if (f[MF_PO].given && f[MF_PO].inum < 1)
        return error_at(p, f[MF_PO].line, f[MF_PO].col, "-po (octaves) must be >= 1, got %d",
                        f[MF_PO].inum);
    if (f[MF_PF].given) {
        char err[256];
        int col = 1;
        if (rt_expr_check(f[MF_PF].text, err, sizeof err, &col) != 0)
            return error_at(p, f[MF_PF].line, f[MF_PF].col + col - 1,
                            "invalid -pf expression '%s': %s (at character %d)", f[MF_PF].text, err, col);
    }

    rt_scene *s = p->scene;
    if (grow((void **)&s->materials, s->nmaterials, sizeof *s->materials) != 0)
        return out_of_memory(p, dir);
    rt_material *m = &s->materials[s->nmaterials++];
    memset(m, 0, sizeof *m);
    m->loc = (rt_loc){p->file, dir->line, dir->col};
    set_text(m->name, f[MF_N].text);
    m->procedural = f[MF_P].given;
    m->octaves = f[MF_PO].given ? f[MF_PO].inum : 3;
    m->persistence = f[MF_PP].given ? f[MF_PP].num : 0.5;
    m->pscale = f[MF_PS].given ? f[MF_PS].num : 1.0;
    m->poffset = f[MF_PA].given ? f[MF_PA].num : 0.0;
    m->gradient = -1;
    if (f[MF_PG].given) set_text(m->grad_name, f[MF_PG].text);
    if (f[MF_PF].given) set_text(m->expr, f[MF_PF].text);

    const struct {
        int flag;
        const char *kind;
        char *path;
        rt_image **img;
    } maps[] = {
        {MF_T, "texture", m->tex_path, &m->tex},
        {MF_U, "bump map", m->bump_path, &m->bump},
        {MF_A, "transparency map", m->alpha_path, &m->alpha},
        {MF_X, "cutout map", m->cut_path, &m->cut},
    };
    for (size_t i = 0; i < sizeof maps / sizeof maps[0]; i++) {
        const flag_value *fv = &f[maps[i].flag];
        if (!fv->given) continue;
        set_text(maps[i].path, fv->text);
        char path[RT_PATH_MAX];
        if (join_path(p, fv->line, fv->col, fv->text, path) != 0) return -1;
        load_map(p, m, maps[i].kind, fv, path, maps[i].img);
    }

    double v[15];
    num_pos pos[15];
    if (read_numbers(p, dir->text, 15, v, pos) != 0) return -1;
    memcpy(m->ambient, v, sizeof m->ambient);
    memcpy(m->diffuse, v + 3, sizeof m->diffuse);
    memcpy(m->specular, v + 6, sizeof m->specular);
    memcpy(m->emissive, v + 9, sizeof m->emissive);
    m->kshine = v[12];
    m->ktrans = v[13];
    m->refind = v[14];
    if (!(m->kshine >= 0 && m->kshine <= 1)) {
        warn_at(p, pos[12].line, pos[12].col, "kshine %g clamped to [0,1]", m->kshine);
        m->kshine = m->kshine < 0 ? 0 : 1;
    }
    if (!(m->ktrans >= 0 && m->ktrans <= 1)) {
        warn_at(p, pos[13].line, pos[13].col, "ktrans %g clamped to [0,1]", m->ktrans);
        m->ktrans = m->ktrans < 0 ? 0 : 1;
    }
    if (m->refind < 1) {
        warn_at(p, pos[14].line, pos[14].col, "refind %g below 1 set to 1", m->refind);
        m->refind = 1;
    }

    /* a later material of the same name replaces the earlier one, in its place */
    int i = earlier_of(&p->materials, RT_NAME_TABLE(s->materials, rt_material), s->nmaterials - 1);
    if (i == -2) return out_of_memory(p, dir);
    if (i >= 0) {
        rt_material_clear(&s->materials[i]);
        s->materials[i] = *m;
        s->nmaterials--;
    }
    return 0;
}

/* ---- gradients ---- */

static int parse_gradient(parser *p, const rt_token *dir)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 1}};
    flag_value f[1];
    if (parse_flags(p, dir, specs, 1, f) != 0) return -1;
    rt_scene *s = p->scene;
    if (grow((void **)&s->gradients, s->ngradients, sizeof *s->gradients) != 0)
        return out_of_memory(p, dir);
    rt_gradient *g = &s->gradients[s->ngradients++];
    memset(g, 0, sizeof *g);
    g->loc = (rt_loc){p->file, dir->line, dir->col};
    set_text(g->name, f[0].text);
    for (;;) {
        const rt_token *t;
        rt_lex_status st = rt_lexer_peek(&p->lx, &t);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF)
            return error_tok(p, dir, "missing #grad_end for the #grad_begin opened at line %d "
                             "(end of file reached)", dir->line);
        if (strcmp(t->text, words[W_GRAD_END]) == 0) {
            rt_token end;
            rt_lexer_next(&p->lx, &end);
            break;
        }
        double v[4];
        if (read_numbers(p, "a #grad_begin entry (t r g b, then #grad_end)", 4, v, NULL) != 0) return -1;
        if (grow((void **)&g->keys, g->nkeys, sizeof *g->keys) != 0) return out_of_memory(p, dir);
        g->keys[g->nkeys++] = (rt_grad_key){v[0], {v[1], v[2], v[3]}};
    }
    if (g->nkeys == 0)
        return error_tok(p, dir, "gradient '%s' has no entries (expected t r g b ... #grad_end)", g->name);
    for (int i = 1; i < g->nkeys; i++) { /* insertion sort: stable */
        rt_grad_key k = g->keys[i];
        int j = i;
        while (j > 0 && g->keys[j - 1].t > k.t) {
            g->keys[j] = g->keys[j - 1];
            j--;
        }
        g->keys[j] = k;
    }
    int i = earlier_of(&p->gradients, RT_NAME_TABLE(s->gradients, rt_gradient), s->ngradients - 1);
    if (i == -2) return out_of_memory(p, dir);
    if (i >= 0) {
        rt_gradient_clear(&s->gradients[i]);
        s->gradients[i] = *g;
        s->ngradients--;
    }
    return 0;
}

/* ---- shapes ---- */

static int parse_shape_item(parser *p, const rt_token *dir, word_id w, shape_list dst);

/* Shape items up to the closing word. */
static int parse_block(parser *p, const rt_token *open, word_id close, shape_list dst)
{
    if (++p->nesting > MAX_NESTING)
        return error_tok(p, open, "groups, macros and CSG nested too deeply (more than %d levels)",
                         MAX_NESTING);
    for (;;) {
        rt_token t;
        rt_lex_status st = rt_lexer_next(&p->lx, &t);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF)
            return error_tok(p, open, "missing %s for the %s opened at line %d (end of file reached)",
                             words[close], open->text, open->line);
        word_id w = lookup_word(p, t.text);
        if (w == close) break;
        if (is_shape_word(w)) {
            if (parse_shape_item(p, &t, w, dst) != 0) return -1;
            continue;
        }
        if (t.text[0] != '#')
            return error_tok(p, &t, "unexpected '%s' inside %s (opened at line %d; expected a shape or %s)",
                             t.text, open->text, open->line, words[close]);
        if (w == W_NONE) {
            char expected[96];
            snprintf(expected, sizeof expected, "a shape or %s", words[close]);
            return unknown_directive(p, &t, expected);
        }
        return error_tok(p, &t, "%s not allowed inside %s (opened at line %d)", t.text, open->text,
                         open->line);
    }
    p->nesting--;
    return 0;
}

enum { SF_N, SF_M, SF_T, SF_U, SF_A, SF_X, SF_C, SF_COUNT };

static int positive(parser *p, const num_pos *pos, const double *v, int i, const char *what)
{
    if (v[i] > 0) return 0;
    return error_at(p, pos[i].line, pos[i].col, "%s must be > 0, got %g", what, v[i]);
}

static int parse_primitive(parser *p, const rt_token *dir, word_id w, shape_list dst)
{
    static const flag_spec specs[SF_COUNT] = {
        [SF_N] = {"-n", FLAG_NAME, 0}, [SF_M] = {"-m", FLAG_NAME, 1}, [SF_T] = {"-t", FLAG_BOOL, 0},
        [SF_U] = {"-u", FLAG_DOUBLE, 0}, [SF_A] = {"-a", FLAG_BOOL, 0}, [SF_X] = {"-x", FLAG_BOOL, 0},
        [SF_C] = {"-c", FLAG_BOOL, 0},
    };
    flag_value f[SF_COUNT];
    int nspecs = (w == W_CYLINDER || w == W_CONE) ? SF_COUNT : SF_C;
    if (parse_flags(p, dir, specs, nspecs, f) != 0) return -1;

    static const rt_shape_kind kinds[] = {
        [W_SPHERE] = RT_SHAPE_SPHERE, [W_TRIANGLE] = RT_SHAPE_TRIANGLE, [W_BOX] = RT_SHAPE_BOX,
        [W_CYLINDER] = RT_SHAPE_CYLINDER, [W_CONE] = RT_SHAPE_CONE, [W_TORUS] = RT_SHAPE_TORUS,
    };
    rt_shape *s = new_shape(p, kinds[w], dir, dst);
    if (!s) return -1;
    if ((f[SF_N].given && !(s->name = rt_scene_intern_name(p->scene, f[SF_N].text))) ||
        !(s->material_name = rt_scene_intern_name(p->scene, f[SF_M].text)))
        return out_of_memory(p, dir);
    s->texture = f[SF_T].given;
    s->bump = f[SF_U].given ? f[SF_U].num : 0;
    s->alpha = f[SF_A].given;
    s->cutout = f[SF_X].given;
    s->closed = nspecs == SF_COUNT && f[SF_C].given;

    double v[15];
    num_pos pos[15];
    switch (w) {
    case W_SPHERE:
        if (read_numbers(p, dir->text, 4, v, pos) != 0) return -1;
        if (positive(p, pos, v, 3, "sphere radius") != 0) return -1;
        memcpy(s->data, v, 4 * sizeof *v);
        break;
    case W_TRIANGLE:
        s->has_uv = s->texture || s->bump != 0;
        if (!s->has_uv) {
            if (read_numbers(p, dir->text, 9, v, pos) != 0) return -1;
            memcpy(s->data, v, 9 * sizeof *v);
            break;
        }
        /* written x y z u v per vertex; stored as the three vertices, then the u v pairs */
        if (read_numbers(p, "#triangle with -t or -u (x y z u v per vertex)", 15, v, pos) != 0) return -1;
        for (int k = 0; k < 3; k++) {
            memcpy(s->data + 3 * k, v + 5 * k, 3 * sizeof *v);
            memcpy(s->data + 9 + 2 * k, v + 5 * k + 3, 2 * sizeof *v);
        }
        break;
    case W_BOX:
        if (read_numbers(p, dir->text, 6, v, pos) != 0) return -1;
        for (int k = 0; k < 6; k++) s->data[k] = k < 3 ? v[k] : fabs(v[k]);
        break;
    case W_CYLINDER:
    case W_CONE:
        if (read_numbers(p, dir->text, 5, v, pos) != 0) return -1;
        if (positive(p, pos, v, 3, w == W_CONE ? "cone radius" : "cylinder radius") != 0 ||
            positive(p, pos, v, 4, w == W_CONE ? "cone height" : "cylinder length") != 0)
            return -1;
        memcpy(s->data, v, 5 * sizeof *v);
        break;
    case W_TORUS:
        if (read_numbers(p, dir->text, 5, v, pos) != 0) return -1;
        if (positive(p, pos, v, 3, "torus major radius") != 0 ||
            positive(p, pos, v, 4, "torus minor radius") != 0)
            return -1;
        memcpy(s->data, v, 5 * sizeof *v);
        break;
    default: break;
    }
    return 0;
}

/* FALL2005: zero or more #translate / #rotate / #scale, composed in the
 * order written (M = T1 T2 ... Tn). */
static int parse_transform_list(parser *p, const rt_token *dir, rt_mat4 *m)
{
    rt_mat4_identity(m);
    for (;;) {
        const rt_token *ahead;
        rt_lex_status st = rt_lexer_peek(&p->lx, &ahead);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF) return 0; /* the body reports the missing #group_end */
        word_id w = lookup_word(p, ahead->text);
        if (ahead->text[0] != '#')
            return error_tok(p, ahead, "unexpected '%s' in the transform of %s (expected #translate, "
                             "#rotate, #scale, a shape or #group_end)", ahead->text, dir->text);
        if (w != W_TRANSLATE && w != W_ROTATE && w != W_SCALE) return 0;
        rt_token t;
        rt_lexer_next(&p->lx, &t);
        double v[4];
        rt_mat4 step;
        if (read_numbers(p, t.text, w == W_ROTATE ? 4 : 3, v, NULL) != 0) return -1;
        if (w == W_TRANSLATE) rt_mat4_translate(v[0], v[1], v[2], &step);
        if (w == W_SCALE) rt_mat4_scale(v[0], v[1], v[2], &step);
        if (w == W_ROTATE && rt_mat4_rotate(v[0], v[1], v[2], v[3], &step) != 0)
            return error_tok(p, &t, "zero rotation axis in #rotate");
        rt_mat4_mul(m, &step, m);
    }
}

static int parse_group(parser *p, const rt_token *dir, shape_list dst)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 0}};
    flag_value f[1];
    if (parse_flags(p, dir, specs, 1, f) != 0) return -1;
    rt_shape *g = new_shape(p, RT_SHAPE_GROUP, dir, dst);
    if (!g) return -1;
    if (f[0].given && !(g->name = rt_scene_intern_name(p->scene, f[0].text))) return out_of_memory(p, dir);
    if (p->scene->version == 2002) {
        if (read_numbers(p, "#group_begin (FALL2002: a 4x4 matrix, row by row)", 16, g->xform.m, NULL) != 0)
            return -1;
    } else if (parse_transform_list(p, dir, &g->xform) != 0) {
        return -1;
    }
    rt_mat4 inv;
    if (rt_mat4_inverse_affine(&g->xform, &inv) != 0)
        return error_tok(p, dir, "singular group transform (the matrix has no inverse)");
    return parse_block(p, dir, W_GROUP_END, (shape_list){&g->children, &g->nchildren});
}

static int parse_csg(parser *p, const rt_token *dir, shape_list dst)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 0}, {"-o", FLAG_NAME, 1}};
    static const char *const ops[] = {[RT_CSG_UNION] = "union", [RT_CSG_INTERSECTION] = "intersection",
                                      [RT_CSG_DIFFERENCE] = "difference", [RT_CSG_XOR] = "xor",
                                      [RT_CSG_INV] = "inv"};
    flag_value f[2];
    if (parse_flags(p, dir, specs, 2, f) != 0) return -1;
    int op = -1;
    for (int i = 0; i < 5; i++)
        if (strcmp(f[1].text, ops[i]) == 0) op = i;
    if (op < 0)
        return error_at(p, f[1].line, f[1].col, "unknown CSG operation '%s' (expected union, "
                        "intersection, difference, xor or inv)", f[1].text);
    rt_shape *c = new_shape(p, RT_SHAPE_CSG, dir, dst);
    if (!c) return -1;
    if (f[0].given && !(c->name = rt_scene_intern_name(p->scene, f[0].text))) return out_of_memory(p, dir);
    c->csg_op = (rt_csg_op)op;
    if (parse_block(p, dir, W_CSG_END, (shape_list){&c->children, &c->nchildren}) != 0) return -1;
    int need = op == RT_CSG_INV ? 1 : 2;
    if (c->nchildren != need)
        return error_tok(p, dir, "#csg_begin -o %s needs %d operand%s, got %d", ops[op], need,
                         need == 1 ? "" : "s", c->nchildren);
    return 0;
}

static int parse_instance(parser *p, const rt_token *dir, word_id w, shape_list dst)
{
    rt_token name;
    const char *what = w == W_MACRO_INSTANCE ? "a macro name after #macro_instance"
                                             : "an include name after #rayfile_instance";
    if (read_word(p, &name, what) != 0) return -1;
    rt_shape *s = new_shape(p, w == W_MACRO_INSTANCE ? RT_SHAPE_MACRO_INSTANCE : RT_SHAPE_RAYFILE_INSTANCE,
                            dir, dst);
    if (!s) return -1;
    size_t n = strlen(name.text);
    if (n >= RT_NAME_MAX)
        return error_tok(p, &name, "name too long (%zu characters; at most %d)", n, RT_NAME_MAX - 1);
    if (!(s->ref_name = rt_scene_intern_name(p->scene, name.text))) return out_of_memory(p, &name);
    return 0;
}

static int parse_shape_item(parser *p, const rt_token *dir, word_id w, shape_list dst)
{
    switch (w) {
    case W_GROUP_BEGIN: return parse_group(p, dir, dst);
    case W_CSG_BEGIN: return parse_csg(p, dir, dst);
    case W_MACRO_INSTANCE:
    case W_RAYFILE_INSTANCE: return parse_instance(p, dir, w, dst);
    default: return parse_primitive(p, dir, w, dst);
    }
}

/* ---- macros and includes ---- */

static int parse_macro(parser *p, const rt_token *dir)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 1}};
    flag_value f[1];
    if (parse_flags(p, dir, specs, 1, f) != 0) return -1;
    rt_scene *s = p->scene;
    if (grow((void **)&s->macros, s->nmacros, sizeof *s->macros) != 0) return out_of_memory(p, dir);
    int idx = s->nmacros++;
    rt_macro *m = &s->macros[idx];
    memset(m, 0, sizeof *m);
    m->loc = (rt_loc){p->file, dir->line, dir->col};
    set_text(m->name, f[0].text);
    /* s->macros is not reallocated while the body is read: #macro_begin is top-level only */
    if (parse_block(p, dir, W_MACRO_END, (shape_list){&m->children, &m->nchildren}) != 0) return -1;
    int i = earlier_of(&p->macros, RT_NAME_TABLE(s->macros, rt_macro), idx);
    if (i == -2) return out_of_memory(p, dir);
    if (i >= 0) {
        rt_macro_clear(&s->macros[i]);
        s->macros[i] = *m;
        s->nmacros--;
    }
    return 0;
}

static int same_file(const rt_parse_frame *f, rt_file_id id, const char *path)
{
    if (f->id.valid && id.valid) return f->id.dev == id.dev && f->id.ino == id.ino;
    return strcmp(f->file, path) == 0;
}

/* "include cycle: a.ray -> b.ray -> a.ray", reported at the include that
 * starts the cycle (in the outermost file of it). */
static int report_cycle(parser *p, const rt_parse_frame *start, const char *again)
{
    const rt_parse_frame *chain[64];
    int n = 0;
    for (const rt_parse_frame *f = &p->frame; f && n < 64; f = f->parent) {
        chain[n++] = f;
        if (f == start) break;
    }
    char msg[1800] = "include cycle: ";
    size_t len = strlen(msg);
    if (chain[n - 1] != start) len += (size_t)snprintf(msg + len, sizeof msg - len, "... -> ");
    for (int i = n - 1; i >= 0 && len < sizeof msg; i--)
        len += (size_t)snprintf(msg + len, sizeof msg - len, "%s -> ", chain[i]->file);
    if (len < sizeof msg) snprintf(msg + len, sizeof msg - len, "%s", again);
    rt_diag_error(p->diag, start->include_loc.file, start->include_loc.line, start->include_loc.col,
                  "%s", msg);
    return -1;
}

static int parse_include(parser *p, const rt_token *dir)
{
    static const flag_spec specs[] = {{"-n", FLAG_NAME, 1}, {"-f", FLAG_PATH, 1}};
    flag_value f[2];
    if (parse_flags(p, dir, specs, 2, f) != 0) return -1;
    const flag_value *fp = &f[1];
    char path[RT_PATH_MAX];
    if (join_path(p, fp->line, fp->col, fp->text, path) != 0) return -1;
    if (p->depth + 1 > p->ld->max_depth)
        return error_at(p, fp->line, fp->col, "include depth exceeds %d (including '%s')", p->ld->max_depth,
                        fp->text);
    if (++p->ld->nincluded > RT_MAX_INCLUDED_FILES)
        return error_at(p, fp->line, fp->col, "more than %d included files read for one scene (including '%s'; "
                        "files that include the same file over and over?)", RT_MAX_INCLUDED_FILES, fp->text);
    p->frame.include_loc = (rt_loc){p->file, fp->line, fp->col};
    /* memory files have no identity: a cycle is the same path again */
    rt_file_id id = p->ld->files ? (rt_file_id){0, 0, 0} : rt_file_identity(path);
    for (const rt_parse_frame *fr = &p->frame; fr; fr = fr->parent)
        if (same_file(fr, id, path)) return report_cycle(p, fr, path);

    char *text;
    size_t len;
    char why[256];
    rt_file_id read_id;
    if (rt_loader_read(p->ld, path, &text, &len, &read_id, why, sizeof why) != 0)
        return error_at(p, fp->line, fp->col, "cannot open included rayfile '%s': %s", fp->text, why);
    const char *parse = text;
    int kept = rt_scene_add_input(p->ld->root, path, read_id, p->ld->keep_bytes ? (unsigned char *)text : NULL, len);
    if (kept < 0) {
        free(text);
        return out_of_memory(p, dir);
    }
    if (kept == 1) text = NULL; /* the scene keeps it */

    rt_scene *s = p->scene;
    rt_scene *sub = calloc(1, sizeof *sub);
    const char *file = rt_scene_intern_file(p->ld->root, path);
    if (!sub || !file || grow((void **)&s->includes, s->nincludes, sizeof *s->includes) != 0) {
        free(text);
        free(sub);
        return out_of_memory(p, dir);
    }
    int idx = s->nincludes++;
    rt_include *inc = &s->includes[idx];
    memset(inc, 0, sizeof *inc);
    inc->loc = (rt_loc){p->file, dir->line, dir->col};
    set_text(inc->name, f[0].text);
    set_text(inc->path, path);
    inc->scene = sub;
    int rc = rt_parse_file_text(p->ld, sub, parse, len, file, id, &p->frame);
    free(text);
    if (rc != 0) return -1;
    inc = &s->includes[idx];
    int i = earlier_of(&p->includes, RT_NAME_TABLE(s->includes, rt_include), idx);
    if (i == -2) return out_of_memory(p, dir);
    if (i >= 0) {
        rt_include_clear(&s->includes[i]);
        s->includes[i] = *inc;
        s->nincludes--;
    }
    return 0;
}

/* ---- file ---- */

static int parse_version(parser *p)
{
    rt_token t;
    for (;;) { /* anything before #version is skipped, so a rayfile can sit inside an e-mail */
        rt_lex_status st = rt_lexer_next(&p->lx, &t);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF) return error_eof(p, "no RayFile found (missing #version directive)");
        if (strcmp(t.text, words[W_VERSION]) == 0) break;
    }
    rt_token tag;
    rt_lex_status st = rt_lexer_next(&p->lx, &tag);
    if (st == RT_LEX_ERROR) return -1;
    if (st == RT_LEX_EOF)
        return error_eof(p, "unexpected end of file (expected HMCCS155FALL2002 or HMCCS155FALL2005 "
                         "after #version)");
    static const struct {
        const char *tag;
        int version;
    } tags[] = {{"HMCCS155FALL2002", 2002}, {"HMCCS155FALL2005", 2005}};
    for (int i = 0; i < 2; i++) {
        size_t n = strlen(tags[i].tag);
        if (strncmp(tag.text, tags[i].tag, n) != 0) continue;
        if (tag.text[n])
            warn_at(p, tag.line, tag.col, "version tag '%s' read as %s", tag.text, tags[i].tag);
        p->scene->version = tags[i].version;
        return 0;
    }
    return error_tok(p, &tag, "unrecognized version tag '%s' (expected HMCCS155FALL2002 or "
                     "HMCCS155FALL2005)", tag.text);
}

static int misplaced_at_top(parser *p, const rt_token *t, word_id w)
{
    switch (w) {
    case W_VERSION: return error_tok(p, t, "second #version (it may appear only once, at the start)");
    case W_GROUP_END: return error_tok(p, t, "#group_end without a matching #group_begin");
    case W_CSG_END: return error_tok(p, t, "#csg_end without a matching #csg_begin");
    case W_MACRO_END: return error_tok(p, t, "#macro_end without a matching #macro_begin");
    case W_GRAD_END: return error_tok(p, t, "#grad_end without a matching #grad_begin");
    default:
        return error_tok(p, t, "%s is allowed only in the transform of a FALL2005 #group_begin", t->text);
    }
}

static int parse_body(parser *p)
{
    rt_scene *s = p->scene;
    shape_list top = {&s->shapes, &s->nshapes};
    for (;;) {
        rt_token t;
        rt_lex_status st = rt_lexer_next(&p->lx, &t);
        if (st == RT_LEX_ERROR) return -1;
        if (st == RT_LEX_EOF) return 0;
        if (t.text[0] != '#') return error_tok(p, &t, "unexpected '%s' (expected a directive)", t.text);
        word_id w = lookup_word(p, t.text);
        int rc;
        switch (w) {
        case W_RAYFILE_END: return 0; /* the rest of the file is never looked at */
        case W_BACKGROUND: rc = parse_color(p, &t, s->background); break;
        case W_AMBIENT: rc = parse_color(p, &t, s->ambient); break;
        case W_CAMERA: rc = parse_camera(p, &t); break;
        case W_FOCAL_BLUR: rc = parse_focal_blur(p, &t); break;
        case W_LIGHT_DIR:
        case W_LIGHT_POINT:
        case W_LIGHT_SPOT: rc = parse_light(p, &t, w); break;
        case W_MATERIAL: rc = parse_material(p, &t); break;
        case W_GRAD_BEGIN: rc = parse_gradient(p, &t); break;
        case W_MACRO_BEGIN: rc = parse_macro(p, &t); break;
        case W_RAYFILE_INCLUDE: rc = parse_include(p, &t); break;
        case W_NONE: return unknown_directive(p, &t, "a directive such as #camera, #material or a shape");
        default:
            if (is_shape_word(w))
                rc = parse_shape_item(p, &t, w, top);
            else
                rc = misplaced_at_top(p, &t, w);
        }
        if (rc != 0) return -1;
    }
}

int rt_parse_file_text(rt_loader *ld, rt_scene *scene, const char *text, size_t len,
                       const char *file, rt_file_id id, const rt_parse_frame *parent)
{
    parser *p = calloc(1, sizeof *p);
    if (!p) {
        rt_diag_error(ld->diag, file, 0, 0, "out of memory");
        return -1;
    }
    p->ld = ld;
    p->last_word = W_NONE;
    p->diag = ld->diag;
    p->scene = scene;
    p->file = file;
    p->frame = (rt_parse_frame){file, id, {file, 0, 0}, parent};
    for (const rt_parse_frame *f = parent; f; f = f->parent) p->depth++;
    snprintf(scene->path, sizeof scene->path, "%s", file);
    const char *slash = strrchr(file, '/');
    if (slash) {
        size_t n = (size_t)(slash - file);
        if (n == 0) n = 1; /* "/scene.ray": the root directory */
        if (n >= sizeof p->dir) n = sizeof p->dir - 1;
        memcpy(p->dir, file, n);
        p->dir[n] = '\0';
    }
    rt_lexer_init(&p->lx, text, len, file, ld->diag);

    int rc = parse_version(p);
    if (rc == 0) rc = parse_body(p);
    rt_names_free(&p->materials);
    rt_names_free(&p->gradients);
    rt_names_free(&p->macros);
    rt_names_free(&p->includes);
    if (rc == 0) rc = rt_scene_link(scene, ld->diag);
    if (rc == 0 && !parent && !scene->has_camera) {
        rt_diag_error(ld->diag, file, 0, 0, "no #camera in scene");
        rc = -1;
    }
    free(p);
    return rc;
}
