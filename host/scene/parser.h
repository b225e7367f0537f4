/* Private interface between the scene loader (load.c), the model (scene.c), the parser
 * (parser.c) and the linker (link.c). Not part of the public API. */
#ifndef RT_SCENE_PARSER_H
#define RT_SCENE_PARSER_H

#include <stddef.h>
#include <stdint.h>

#include "scene/scene.h"

/* Identity of a file on disk, so that `a.ray` and `./a.ray` are one file
 * when looking for include cycles. Not valid for in-memory text. */
typedef struct rt_file_id {
    int valid;
    unsigned long long dev, ino;
} rt_file_id;

/* One file being parsed. Frames chain from an included file up to the top
 * file; the chain is the include stack. */
typedef struct rt_parse_frame {
    const char *file; /* interned path */
    rt_file_id id;
    rt_loc include_loc; /* the #rayfile_include being followed from this file */
    const struct rt_parse_frame *parent;
} rt_parse_frame;

typedef struct rt_loader {
    rt_diag *diag;
    rt_scene *root;    /* owns the interned file names of every scene */
    int max_depth;     /* of includes */
    int nincluded;     /* files read for #rayfile_include, at most RT_MAX_INCLUDED_FILES */
    uint64_t max_texels, max_scene_texels; /* map budgets (rt_load_opts, defaults filled in) */
    uint64_t texels;   /* decoded so far, all maps of all files */
    double max_memory; /* bytes, 0 = no budget (rt_load_opts) */
    double nshapes;    /* shape items read, all files */
    const rt_memory_file *files; /* rt_load_opts files: read from these only */
    size_t nfiles;
    int keep_bytes;
} rt_loader;

/* Each include is read and kept anew, so a few files that include one
 * another twice over would make 2^32 scenes at depth 32: a load stops here. */
#define RT_MAX_INCLUDED_FILES 4096

/* Parses and links the text of one file into `scene` (zero-initialised).
 * `file` is interned in ld->root. `parent` is NULL for the top file, which
 * must have a #camera. Returns 0, or -1 after reporting the error. */
int rt_parse_file_text(rt_loader *ld, rt_scene *scene, const char *text, size_t len,
                       const char *file, rt_file_id id, const rt_parse_frame *parent);

/* link.c: resolves material, macro, include and gradient names of one scene
 * (not of its includes, which were linked when they were parsed).
 * Returns 0, or -1 after reporting the error. */
int rt_scene_link(rt_scene *scene, rt_diag *diag);

/* scene.c */
const char *rt_scene_intern_file(rt_scene *root, const char *path); /* NULL: out of memory */
/* A scene or include file, whole: a regular file of at most RT_MAX_SCENE_BYTES
 * (never blocks: FIFOs, devices, directories are refused). 0 with its
 * identity in *id (may be NULL), or -1 with the reason in why. */
int rt_read_file(const char *path, char **text, size_t *len, rt_file_id *id, char *why, size_t whylen);
/* A scene or include file for the loader: from its memory files (the same
 * size limit; no identity) when it has them, else rt_read_file. */
int rt_loader_read(const rt_loader *ld, const char *path, char **text, size_t *len, rt_file_id *id, char *why,
                   size_t whylen);
/* The loader's memory file of that path, or NULL. */
const rt_memory_file *rt_loader_memory_file(const rt_loader *ld, const char *path);
const char *rt_file_kind(unsigned mode); /* "a FIFO", "a directory", ... for st_mode */
/* Records a file read for the scene in root->inputs, once per path. bytes
 * (may be NULL): its contents, which the record takes when it is a new one
 * (returns 1: the caller must not free them; the scene does). 0 when
 * recorded without them, -1 out of memory. */
int rt_scene_add_input(rt_scene *root, const char *path, rt_file_id id, unsigned char *bytes, size_t len);
rt_file_id rt_file_identity(const char *path);
void rt_shape_free(rt_shape *s);
void rt_material_clear(rt_material *m); /* frees its images */
void rt_macro_clear(rt_macro *m);
void rt_gradient_clear(rt_gradient *g);
void rt_include_clear(rt_include *inc);

#endif
