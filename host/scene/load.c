/* Loading scenes: a file or text in, a parsed and linked rt_scene out. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/parser.h"

#define DEFAULT_MAX_INCLUDE_DEPTH 32

static void loader_init(rt_loader *ld, const rt_load_opts *opts, rt_diag *diag)
{
    *ld = (rt_loader){.diag = diag};
    ld->max_depth = opts && opts->max_include_depth > 0 ? opts->max_include_depth : DEFAULT_MAX_INCLUDE_DEPTH;
    ld->max_texels = opts && opts->max_texels ? opts->max_texels : RT_DEFAULT_MAX_TEXELS;
    ld->max_scene_texels = opts && opts->max_scene_texels ? opts->max_scene_texels : RT_DEFAULT_MAX_SCENE_TEXELS;
    ld->max_memory = opts ? opts->max_memory : 0;
    if (opts && opts->files) ld->files = opts->files, ld->nfiles = opts->nfiles;
    ld->keep_bytes = opts && opts->keep_bytes;
}

/* Parses the top file's text; `file_read`: it is a file (memory or disk),
 * recorded as an input, which may keep the text (*text is then NULL). */
static int load(rt_loader *ld, char **text, size_t len, const char *name, rt_file_id id, int file_read,
                rt_scene **out)
{
    rt_diag *diag = ld->diag;
    rt_scene *s = calloc(1, sizeof *s);
    const char *file = s ? rt_scene_intern_file(s, name) : NULL;
    if (!file) {
        rt_diag_error(diag, name, 0, 0, "out of memory");
        rt_scene_free(s);
        return 2;
    }
    const char *parse = *text;
    if (file_read) {
        int r = rt_scene_add_input(s, name, id, ld->keep_bytes ? (unsigned char *)*text : NULL, len);
        if (r < 0) {
            rt_diag_error(diag, name, 0, 0, "out of memory");
            rt_scene_free(s);
            return 2;
        }
        if (r == 1) *text = NULL; /* the scene keeps it */
    }
    ld->root = s;
    if (rt_parse_file_text(ld, s, parse, len, file, id, NULL) != 0) {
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
    char why[256];
    rt_file_id id;
    rt_loader ld;
    loader_init(&ld, opts, d);
    if (rt_loader_read(&ld, path, &text, &len, &id, why, sizeof why) != 0)
        rt_diag_error(d, path, 0, 0, "cannot open scene file '%s': %s", path, why);
    else
        rc = load(&ld, &text, len, path, id, 1, out);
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
    rt_loader ld;
    loader_init(&ld, opts, d);
    char *t = (char *)text; /* not kept: a string is no file */
    int rc = load(&ld, &t, len, name ? name : "<string>", none, 0, out);
    if (d == &local) rt_diag_free(&local);
    return rc;
}
