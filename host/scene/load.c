/* Loading scenes: a file or text in, a parsed and linked rt_scene out. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/parser.h"

#define DEFAULT_MAX_INCLUDE_DEPTH 32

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
    if (id.valid && rt_scene_add_input(s, name, id.dev, id.ino) != 0) {
        rt_diag_error(diag, name, 0, 0, "out of memory");
        rt_scene_free(s);
        return 2;
    }
    rt_loader ld = {.diag = diag, .root = s};
    ld.max_depth = opts && opts->max_include_depth > 0 ? opts->max_include_depth : DEFAULT_MAX_INCLUDE_DEPTH;
    ld.max_texels = opts && opts->max_texels ? opts->max_texels : RT_DEFAULT_MAX_TEXELS;
    ld.max_scene_texels = opts && opts->max_scene_texels ? opts->max_scene_texels : RT_DEFAULT_MAX_SCENE_TEXELS;
    ld.max_memory = opts ? opts->max_memory : 0;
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
    char why[256];
    rt_file_id id;
    if (rt_read_file(path, &text, &len, &id, why, sizeof why) != 0)
        rt_diag_error(d, path, 0, 0, "cannot open scene file '%s': %s", path, why);
    else
        rc = load(text, len, path, id, opts, d, out);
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
