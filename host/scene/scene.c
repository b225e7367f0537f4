/* The scene model's helpers: interned file names, reading files (and the
 * record of those read), freeing scenes. The parser uses them; load.c
 * drives the parser. */
#define _POSIX_C_SOURCE 200809L

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include "image/image.h"
#include "scene/parser.h"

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

struct rt_names {
    char **slot; /* open addressing, linear probing; at most half full */
    size_t cap, n;
};

static size_t name_hash(const char *s)
{
    size_t h = 1469598103934665603u; /* FNV-1a */
    for (; *s; s++) h = (h ^ (unsigned char)*s) * 1099511628211u;
    return h;
}

static int names_insert(struct rt_names *t, char *s)
{
    size_t i = name_hash(s) & (t->cap - 1);
    while (t->slot[i]) i = (i + 1) & (t->cap - 1);
    t->slot[i] = s;
    return 0;
}

const char *rt_scene_intern_name(rt_scene *s, const char *text)
{
    if (!text[0]) return "";
    struct rt_names *t = s->names;
    if (!t && !(t = s->names = calloc(1, sizeof *t))) return NULL;
    if (t->cap) {
        for (size_t i = name_hash(text) & (t->cap - 1); t->slot[i]; i = (i + 1) & (t->cap - 1))
            if (strcmp(t->slot[i], text) == 0) return t->slot[i];
    }
    if (2 * (t->n + 1) > t->cap) {
        struct rt_names g = {calloc(t->cap ? 2 * t->cap : 64, sizeof(char *)), t->cap ? 2 * t->cap : 64, t->n};
        if (!g.slot) return NULL;
        for (size_t i = 0; i < t->cap; i++)
            if (t->slot[i]) names_insert(&g, t->slot[i]);
        free(t->slot);
        *t = g;
    }
    size_t n = strlen(text);
    char *copy = malloc(n + 1);
    if (!copy) return NULL;
    memcpy(copy, text, n + 1);
    names_insert(t, copy);
    t->n++;
    return copy;
}

const char *rt_file_kind(unsigned mode)
{
    if (S_ISDIR(mode)) return "a directory";
    if (S_ISFIFO(mode)) return "a FIFO";
    if (S_ISCHR(mode)) return "a character device";
    if (S_ISBLK(mode)) return "a block device";
    if (S_ISSOCK(mode)) return "a socket";
    return "not a regular file";
}

/* O_NONBLOCK: opening a FIFO with no writer would wait forever; any file
 * that is not regular is refused after the open, so nothing ever blocks,
 * and the size is known before a byte is read. */
int rt_read_file(const char *path, char **text, size_t *len, rt_file_id *id, char *why, size_t whylen)
{
    *text = NULL;
    *len = 0;
    if (id) *id = (rt_file_id){0, 0, 0};
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        snprintf(why, whylen, "%s", strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fd, &st) != 0) {
        snprintf(why, whylen, "%s", strerror(errno));
        close(fd);
        return -1;
    }
    if (!S_ISREG(st.st_mode)) {
        snprintf(why, whylen, "%s: %s", rt_file_kind(st.st_mode),
                 S_ISDIR(st.st_mode) ? "not a scene file" : "only regular files are read");
        close(fd);
        return -1;
    }
    if ((unsigned long long)st.st_size > RT_MAX_SCENE_BYTES) {
        snprintf(why, whylen, "%lld bytes, over the limit of %llu bytes (1 GiB) for a scene file",
                 (long long)st.st_size, (unsigned long long)RT_MAX_SCENE_BYTES);
        close(fd);
        return -1;
    }
    size_t size = (size_t)st.st_size, got = 0;
    char *buf = malloc(size ? size : 1);
    if (!buf) {
        snprintf(why, whylen, "out of memory for %zu bytes", size);
        close(fd);
        return -1;
    }
    while (got < size) { /* a file that shrinks meanwhile ends early; one that grows is cut at its size */
        ssize_t n = read(fd, buf + got, size - got);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0) {
            snprintf(why, whylen, "%s", strerror(errno));
            free(buf);
            close(fd);
            return -1;
        }
        if (n == 0) break;
        got += (size_t)n;
    }
    close(fd);
    if (id) *id = (rt_file_id){1, (unsigned long long)st.st_dev, (unsigned long long)st.st_ino};
    *text = buf;
    *len = got;
    return 0;
}

const rt_memory_file *rt_loader_memory_file(const rt_loader *ld, const char *path)
{
    for (size_t i = 0; i < ld->nfiles; i++)
        if (ld->files[i].path && strcmp(ld->files[i].path, path) == 0) return &ld->files[i];
    return NULL;
}

int rt_loader_read(const rt_loader *ld, const char *path, char **text, size_t *len, rt_file_id *id, char *why,
                   size_t whylen)
{
    if (!ld->files) return rt_read_file(path, text, len, id, why, whylen);
    *text = NULL;
    *len = 0;
    if (id) *id = (rt_file_id){0, 0, 0};
    const rt_memory_file *f = rt_loader_memory_file(ld, path);
    if (!f) {
        snprintf(why, whylen, "%s", strerror(ENOENT)); /* as the file missing from the disk would say */
        return -1;
    }
    if ((unsigned long long)f->len > RT_MAX_SCENE_BYTES) {
        snprintf(why, whylen, "%llu bytes, over the limit of %llu bytes (1 GiB) for a scene file",
                 (unsigned long long)f->len, (unsigned long long)RT_MAX_SCENE_BYTES);
        return -1;
    }
    char *buf = malloc(f->len ? f->len : 1);
    if (!buf) {
        snprintf(why, whylen, "out of memory for %zu bytes", f->len);
        return -1;
    }
    if (f->len) memcpy(buf, f->data, f->len);
    *text = buf;
    *len = f->len;
    return 0;
}

int rt_scene_add_input(rt_scene *root, const char *path, rt_file_id id, unsigned char *bytes, size_t len)
{
    for (int i = 0; i < root->ninputs; i++)
        if (strcmp(root->inputs[i].path, path) == 0) return 0;
    rt_input_file *grown = realloc(root->inputs, sizeof *grown * (size_t)(root->ninputs + 1));
    char *copy = strdup(path);
    if (!grown || !copy) {
        free(copy);
        if (grown) root->inputs = grown;
        return -1;
    }
    root->inputs = grown;
    root->inputs[root->ninputs++] = (rt_input_file){copy, id.valid, id.dev, id.ino, bytes, bytes ? len : 0};
    return bytes != NULL;
}

const rt_input_file *rt_scene_input_same_as(const rt_scene *scene, const char *path)
{
    struct stat st;
    if (stat(path, &st) != 0) return NULL;
    for (int i = 0; i < scene->ninputs; i++)
        if (scene->inputs[i].on_disk && scene->inputs[i].dev == (unsigned long long)st.st_dev &&
            scene->inputs[i].ino == (unsigned long long)st.st_ino)
            return &scene->inputs[i];
    return NULL;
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

static void free_shapes(rt_scene *s)
{
    for (int i = 0; i < s->nshapes; i++) rt_shape_free(s->shapes[i]);
    free(s->shapes);
    s->shapes = NULL;
    s->nshapes = 0;
    for (int i = 0; i < s->nmacros; i++) rt_macro_clear(&s->macros[i]);
    for (int i = 0; i < s->nincludes; i++)
        if (s->includes[i].scene) free_shapes(s->includes[i].scene);
    s->shapes_freed = 1;
}

void rt_scene_free_shapes(rt_scene *s)
{
    if (!s || (s->shapes_freed && !s->shapes)) return;
    free_shapes(s);
#ifdef __GLIBC__
    malloc_trim(0); /* a million small blocks: their pages go back now, not only for reuse */
#endif
}

void rt_scene_free_shape(rt_scene *s, int i)
{
    rt_shape *sh = s->shapes[i];
    if (!sh || sh->kind > RT_SHAPE_TORUS) return;
    rt_shape_free(sh);
    s->shapes[i] = NULL;
    s->shapes_freed = 1;
#ifdef __GLIBC__
    if (++s->nfreed % 65536 == 0) malloc_trim(0); /* freed blocks stay resident until trimmed */
#endif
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
    for (int i = 0; i < s->ninputs; i++) free(s->inputs[i].path), free(s->inputs[i].data);
    free(s->inputs);
    if (s->names) {
        for (size_t i = 0; i < s->names->cap; i++) free(s->names->slot[i]);
        free(s->names->slot);
        free(s->names);
    }
    free(s);
}
