/* Loading and freeing scenes: files in, a parsed and linked rt_scene out. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "image/image.h"
#include "scene/parser.h"

#define DEFAULT_MAX_INCLUDE_DEPTH 32

const char *rt_scene_intern_file(rt_scene *root, const char *path)
{
    for (int i = 0; i < root->nfiles; i++)
        if (strcmp(root->files[i], path) == 0) return root->files[i];
    size_t n = strlen(path);
    char *copy = malloc(n + 1);
    char **grown = realloc(root->files, sizeof *grown * (size_t)(root->nfiles + 1));
    if (!copy || !grown) {
        free(copy);
        if (grown) root->files = grown;
        return NULL;
    }
    memcpy(copy, path, n + 1);
    root->files = grown;
    root->files[root->nfiles++] = copy;
    return copy;
}

int rt_read_file(const char *path, char **text, size_t *len)
{
    *text = NULL;
    *len = 0;
    errno = 0;
    FILE *f = fopen(path, "rb");
    if (!f) return errno ? errno : ENOENT;
    struct stat st;
    if (fstat(fileno(f), &st) == 0 && S_ISDIR(st.st_mode)) {
        fclose(f);
        return EISDIR;
    }
    size_t cap = 1 << 16, n = 0;
    char *buf = malloc(cap);
    int too_big = 0;
    while (buf) {
        n += fread(buf + n, 1, cap - n, f);
        if (n < cap) break;
        if (cap >= (size_t)1 << 30) { /* 1 GiB: /dev/zero and the like end here */
            too_big = 1;
            break;
        }
        char *g = realloc(buf, cap * 2);
        if (!g) {
            free(buf);
            buf = NULL;
            break;
        }
        buf = g;
        cap *= 2;
    }
    int err = buf ? (ferror(f) ? EIO : too_big ? EFBIG : 0) : ENOMEM;
    fclose(f);
    if (err) {
        free(buf);
        return err;
    }
    *text = buf;
    *len = n;
    return 0;
}

rt_file_id rt_file_identity(const char *path)
{
    rt_file_id id = {0, 0, 0};
    struct stat st;
    if (stat(path, &st) == 0) {
        id.valid = 1;
        id.dev = (unsigned long long)st.st_dev;
        id.ino = (unsigned long long)st.st_ino;
    }
    return id;
}

void rt_shape_free(rt_shape *s)
{
    if (!s) return;
    for (int i = 0; i < s->nchildren; i++) rt_shape_free(s->children[i]);
    free(s->children);
    free(s);
}

/* The parser allocates the rt_image itself; image.c owns its pixels. */
static void image_free(rt_image *img)
{
    if (!img) return;
    rt_image_free(img);
    free(img);
}

void rt_material_clear(rt_material *m)
{
    image_free(m->tex);
    image_free(m->bump);
    image_free(m->alpha);
    image_free(m->cut);
    m->tex = m->bump = m->alpha = m->cut = NULL;
}

void rt_macro_clear(rt_macro *m)
{
    for (int i = 0; i < m->nchildren; i++) rt_shape_free(m->children[i]);
    free(m->children);
    m->children = NULL;
    m->nchildren = 0;
}

void rt_gradient_clear(rt_gradient *g)
{
    free(g->keys);
    g->keys = NULL;
    g->nkeys = 0;
}

void rt_include_clear(rt_include *inc)
{
    rt_scene_free(inc->scene);
    inc->scene = NULL;
}

void rt_scene_free(rt_scene *s)
{
    if (!s) return;
    for (int i = 0; i < s->nshapes; i++) rt_shape_free(s->shapes[i]);
    free(s->shapes);
    free(s->lights);
    for (int i = 0; i < s->nmaterials; i++) rt_material_clear(&s->materials[i]);
    free(s->materials);
    for (int i = 0; i < s->ngradients; i++) rt_gradient_clear(&s->gradients[i]);
    free(s->gradients);
    for (int i = 0; i < s->nmacros; i++) rt_macro_clear(&s->macros[i]);
    free(s->macros);
    for (int i = 0; i < s->nincludes; i++) rt_include_clear(&s->includes[i]);
    free(s->includes);
    for (int i = 0; i < s->nfiles; i++) free(s->files[i]);
    free(s->files);
    free(s);
}

static int load(const char *text, size_t len, const char *name, rt_file_id id,
                const rt_load_opts *opts, rt_diag *diag, rt_scene **out)
{
    rt_scene *s = calloc(1, sizeof *s);
    const char *file = s ? rt_scene_intern_file(s, name) : NULL;
    if (!file) {
        rt_diag_error(diag, name, 0, 0, "out of memory");
        rt_scene_free(s);
        return 2;
    }
    rt_loader ld = {diag, s, opts && opts->max_include_depth > 0 ? opts->max_include_depth
                                                                 : DEFAULT_MAX_INCLUDE_DEPTH, 0};
    if (rt_parse_file_text(&ld, s, text, len, file, id, NULL) != 0) {
        rt_scene_free(s);
        return 2;
    }
    *out = s;
    return 0;
}

/* Callers may pass no diag; messages then go nowhere. */
static rt_diag *diag_or(rt_diag *diag, rt_diag *local)
{
    if (diag) return diag;
    rt_diag_init(local);
    return local;
}

int rt_scene_load(const char *path, const rt_load_opts *opts, rt_diag *diag, rt_scene **out)
{
    rt_diag local;
    rt_diag *d = diag_or(diag, &local);
    *out = NULL;
    char *text;
    size_t len;
    int rc = 2;
    int err = rt_read_file(path, &text, &len);
    if (err)
        rt_diag_error(d, path, 0, 0, "cannot open scene file '%s': %s", path, strerror(err));
    else
        rc = load(text, len, path, rt_file_identity(path), opts, d, out);
    free(text);
    if (d == &local) rt_diag_free(&local);
    return rc;
}

int rt_scene_load_string(const char *text, size_t len, const char *name, const rt_load_opts *opts,
                         rt_diag *diag, rt_scene **out)
{
    rt_diag local;
    rt_diag *d = diag_or(diag, &local);
    *out = NULL;
    rt_file_id none = {0, 0, 0};
    int rc = load(text, len, name ? name : "<string>", none, opts, d, out);
    if (d == &local) rt_diag_free(&local);
    return rc;
}
