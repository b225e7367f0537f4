#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "accel/accel.h"
#include "api/choice.h"
#include "api/rt.h"
#include "cl/cl.h"
#include "cl/launch.h"
#include "image/image.h"
#include "api/features.h"
#include "pack/pack.h"
#include "scene/scene.h"
#include "util/basis.h"
#include "util/clock.h"

struct rt_session {
    rt_options opts; /* its strings are the session's own copies */
    char *source, *dest, *device;
    rt_diag diag;
    rt_scene *scene;
    rt_packed packed;
    rt_accel_tree accel;
    rt_ref *refs; /* the leaves' references (kernels/layout.h); NULL: slim, accel.leaf_prims are */
    rt_frame frame;
    /* the program rtcl builds (a CPU device; generic or specialised as
     * --kernel says; rt_session_render decides for its device), its build
     * options, and the specialised program's defines (what the scene needs) */
    rt_kernel_config config;
    char build_options[4096];
    char defines[2048];
    int tile;
    int row_order; /* launch in row-major order (the interactive view draws rows as they finish) */
    int interactive; /* renders again and again (the view): --kernel auto specialises in the background */
    double parse_seconds; /* load + pack */
    char accel_reason[256]; /* --accel auto: why this kind (empty: chosen by name) */
    char precision_reason[256]; /* --precision auto: what and why (empty: chosen by name) */
    rt_options req; /* the options as given: opts has --accel and --precision auto resolved */
    /* the device, kept across renders: opened at the first render */
    rt_cl cl;
    int cl_open;
    rt_program_store programs; /* the programs built on cl, kept for the renders to come */
    int scene_loads, program_builds; /* programs built, not loaded from the cache */
    char *path; /* the scene file (NULL: a text), read again where freed shapes must be packed again */
};


/* An image written over a file the scene read would destroy an input: the
 * destination (if it exists) is compared by device and inode with each. */
static int dest_is_input(const rt_session *s, const char *dest, char *err, size_t errlen)
{
    const rt_input_file *in = dest && s->scene ? rt_scene_input_same_as(s->scene, dest) : NULL;
    if (!in) return 0;
    snprintf(err, errlen, "destination '%s' is '%s', a file the scene reads: refusing to overwrite it", dest,
             in->path);
    return 2;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Median over the top-level objects of (distance / size): from the origin
 * (or the camera, whichever is farther) with camera 0, else from the
 * camera. A coordinate of magnitude D holds D / 2^24 in float; an object of
 * size S then has edges moved by D / (S 2^24) of itself and spawned rays
 * offset by a share that grows with D / S. */
static double median_ratio(const rt_packed *p, const double eye[3], int from_camera)
{
    int n = p->nobjects, m = 0;
    double *r = malloc(sizeof(double) * (size_t)(n > 0 ? n : 1));
    if (!r) return HUGE_VAL;
    double e = fmax(fabs(eye[0]), fmax(fabs(eye[1]), fabs(eye[2])));
    for (int i = 0; i < n; i++) {
        const rt_bounds *b = &p->bounds[i];
        double size = 0, dist = from_camera ? 0 : e;
        for (int k = 0; k < 3; k++) {
            size = fmax(size, (double)b->hi[k] - b->lo[k]);
            double lo = b->lo[k] - (from_camera ? eye[k] : 0), hi = b->hi[k] - (from_camera ? eye[k] : 0);
            dist = fmax(dist, fmax(fabs(lo), fabs(hi)));
        }
        if (size > 0 && isfinite(size) && isfinite(dist)) r[m++] = dist / size;
    }
    qsort(r, (size_t)m, sizeof *r, cmp_double);
    double med = m ? (m % 2 ? r[m / 2] : 0.5 * (r[m / 2 - 1] + r[m / 2])) : 0;
    free(r);
    return med;
}

/* --precision auto (bench/REPORT.md section 5: float moves edges once an
 * object lies more than ~100 times its size from the origin): float where
 * the objects' median distance / size is at most RT_FLOAT_RATIO; else the
 * scene rebased so the camera is at the origin where that brings it within
 * the ratio (procedural patterns are in world space: they would move, so
 * not with them); else double. Returns 1 to rebase. */
#define RT_FLOAT_RATIO 100.0
static int choose_precision(rt_session *s)
{
    const double *eye = s->scene->camera.eye;
    double world = median_ratio(&s->packed, eye, 0), cam = median_ratio(&s->packed, eye, 1);
    int rebase = 0;
    const char *what;
    if (world <= RT_FLOAT_RATIO) {
        what = "float";
        s->opts.double_precision = 0;
    } else if (cam <= RT_FLOAT_RATIO && !s->packed.features.any_procedural) {
        what = "camera-relative float";
        s->opts.double_precision = 0;
        rebase = 1;
    } else {
        what = "double";
        s->opts.double_precision = 1;
    }
    snprintf(s->precision_reason, sizeof s->precision_reason,
             "%s: objects' median distance / size %.3g from the origin, %.3g from the camera (float holds to %g)%s",
             what, world, cam, RT_FLOAT_RATIO,
             world > RT_FLOAT_RATIO && cam <= RT_FLOAT_RATIO && s->packed.features.any_procedural
                 ? "; procedural patterns (world space) rule out rebasing"
                 : "");
    return rebase;
}

/* The generic and the specialised program for a device, and why the
 * generic one cannot render the scene (NULL: it can); *use: the one
 * rtcl builds (--kernel specialised, or a scene the generic cannot render:
 * the specialised one). */
static void kernel_configs(const rt_session *s, int is_cpu, rt_kernel_config *use, rt_kernel_config *generic,
                           rt_kernel_config *special)
{
    rt_kernel_config g, p;
    rt_kernel_config_generic(is_cpu, s->opts.double_precision, &g);
    rt_kernel_config_specialised(&s->packed, s->scene, &s->opts, s->accel.stack_depth, is_cpu, &p);
    const char *unfit = rt_kernel_generic_unfit(s->scene, &s->opts, s->accel.stack_depth);
    if (use) *use = s->opts.kernel == RT_KERNEL_SPECIALISED || unfit ? p : g;
    if (generic) *generic = g;
    if (special) *special = p;
}

static char *dup_or_null(const char *t) { return t ? strdup(t) : NULL; }

/* Copies o into the session, with its own copies of the strings. */
static int take_options(rt_session *s, const rt_options *o)
{
    char *src = dup_or_null(o->source), *dest = dup_or_null(o->dest), *dev = dup_or_null(o->device);
    if ((o->source && !src) || (o->dest && !dest) || (o->device && !dev)) {
        free(src), free(dest), free(dev);
        return -1;
    }
    free(s->source), free(s->dest), free(s->device);
    s->opts = *o;
    s->opts.source = s->source = src;
    s->opts.dest = s->dest = dest;
    s->opts.device = s->device = dev;
    if (s->opts.target_error > 0 && s->opts.jitter == 0) s->opts.jitter = RT_ADAPTIVE_DEFAULT_CAP;
    s->req = s->opts;
    return 0;
}

static int pack_const(rt_scene *sc, const rt_pack_opts *po, rt_diag *d, rt_packed *out)
{
    return rt_pack_scene(sc, po, d, out);
}

/* Reads the scene (src: a file or a text), replacing the one there is. */
static int load_scene(rt_session *s, const rt_source *src, char *err, size_t errlen)
{
    rt_scene_free(s->scene);
    s->scene = NULL;
    rt_load_opts lo = {.max_include_depth = 32,
                       .max_texels = (unsigned long long)s->opts.max_texels,
                       .max_scene_texels = (unsigned long long)s->opts.max_scene_texels,
                       .max_memory = rt_memory_budget(&s->opts),
                       .keep_bytes = src->keep_files};
    rt_memory_file *mem = NULL;
    if (src->files) { /* even an empty table: then every file is missing */
        mem = calloc(src->nfiles ? src->nfiles : 1, sizeof *mem);
        if (!mem) {
            snprintf(err, errlen, "out of memory");
            return 2;
        }
        for (size_t i = 0; i < src->nfiles; i++)
            mem[i] = (rt_memory_file){src->files[i].path, src->files[i].data, src->files[i].len};
        lo.files = mem, lo.nfiles = src->nfiles;
    }
    int rc = 0;
    if (src->path) {
        rc = rt_scene_load(src->path, &lo, &s->diag, &s->scene);
    } else {
        /* the text's relative includes and maps resolve in base_dir */
        char name[RT_PATH_MAX + 16];
        const char *dir = src->base_dir && src->base_dir[0] ? src->base_dir : NULL;
        snprintf(name, sizeof name, "%s%s<string>", dir ? dir : "", dir && dir[strlen(dir) - 1] != '/' ? "/" : "");
        rc = rt_scene_load_string(src->text, src->len, name, &lo, &s->diag, &s->scene);
    }
    free(mem);
    if (rc) return 2;
    s->scene_loads++;
    return 0;
}

/* Slim leaf references (kernels/layout.h RT_FRAME_SLIM_REFS: the object's
 * index alone) once the 48-byte ones with their copy of the geometry would
 * take RT_SLIM_REFS_BYTES: a large scene's memory before its speed (bench/
 * speed_report.md section 3: renders 1.2-1.5x as long). RT_TEST_SLIM_REFS=0
 * or 1 (a test hook) decides instead. */
#define RT_SLIM_REFS_BYTES ((double)(32 << 20))
static int slim_refs(const rt_accel_tree *t)
{
    const char *e = getenv("RT_TEST_SLIM_REFS");
    if (e && (e[0] == '0' || e[0] == '1') && !e[1]) return e[0] == '1';
    return (double)sizeof(rt_ref) * t->nleaf_prims >= RT_SLIM_REFS_BYTES;
}

/* The frame (kernels/layout.h) of the scene, the hierarchy and the options. */
static void make_frame(rt_session *s)
{
    rt_make_frame(s->scene, &s->packed, &s->opts, s->accel.nnodes, &s->frame);
    if (!s->refs) s->frame.flags |= RT_FRAME_SLIM_REFS;
}

/* Packs the loaded scene and builds its hierarchy (again, when options
 * that shape them changed). */
static int pack_and_build(rt_session *s)
{
    double t = rt_now();
    rt_packed_free(&s->packed);
    rt_accel_free(&s->accel);
    free(s->refs);
    s->refs = NULL;
    memset(&s->packed, 0, sizeof s->packed);
    memset(&s->accel, 0, sizeof s->accel);
    s->opts.accel = s->req.accel, s->opts.double_precision = s->req.double_precision;
    s->accel_reason[0] = s->precision_reason[0] = 0;
    rt_pack_opts po = {.light_radius = s->opts.light_radius,
                       .max_memory = rt_memory_budget(&s->opts),
                       .image_bytes = rt_image_bytes(&s->opts)};
    /* free_shapes: each shape freed once packed, so the model and the
     * primitives are never held whole at once (a file can be read again) */
    int consume = s->opts.free_shapes && s->path;
    if ((consume ? rt_pack_scene_freeing : pack_const)(s->scene, &po, &s->diag, &s->packed)) return 2;
    if (s->opts.double_precision == RT_PRECISION_AUTO) {
        int rebase = choose_precision(s);
        if (rebase) { /* pack again, camera-relative */
            rt_packed_free(&s->packed);
            po.rebase = 1;
            memcpy(po.origin, s->scene->camera.eye, sizeof po.origin);
            if (s->scene->shapes_freed) { /* the same file again, for its shapes */
                rt_source again = {.path = s->path};
                char why[256] = "";
                if (load_scene(s, &again, why, sizeof why)) {
                    if (why[0]) rt_diag_error(&s->diag, NULL, 0, 0, "%s", why);
                    return 2;
                }
            }
            if ((consume ? rt_pack_scene_freeing : pack_const)(s->scene, &po, &s->diag, &s->packed)) return 2;
        }
    }
    if (s->opts.free_shapes) rt_scene_free_shapes(s->scene); /* before the build, whose temporaries are large */
    s->parse_seconds += rt_now() - t;
    if (s->opts.accel == RT_ACCEL_AUTO) {
        /* rays: camera samples, and a shadow ray per light per sample for a start */
        double rays = (double)s->opts.width * s->opts.height * (s->opts.jitter > 1 ? s->opts.jitter : 1) *
                      (1 + s->packed.nlights * (s->opts.shadow_rays > 1 ? s->opts.shadow_rays : 1));
        rt_accel_choice ch;
        rt_accel_choose(s->packed.bounds, s->packed.nobjects, &s->packed.scene_bounds, rays, &ch);
        s->opts.accel = ch.kind;
        snprintf(s->accel_reason, sizeof s->accel_reason, "%s", ch.reason);
    }
    if (rt_accel_build(s->packed.bounds, s->packed.nobjects, &s->packed.scene_bounds, s->opts.accel,
                       s->opts.octree_depth, s->opts.octree_leaf, &s->accel)) {
        rt_diag_error(&s->diag, NULL, 0, 0, "out of memory building the acceleration structure");
        return 2;
    }
    if (!slim_refs(&s->accel) && !(s->refs = rt_pack_refs(&s->packed, s->accel.leaf_prims, s->accel.nleaf_prims))) {
        rt_diag_error(&s->diag, NULL, 0, 0, "out of memory building the acceleration structure");
        return 2;
    }
    return 0;
}

/* The kernel's configuration (build options, defines) and the frame, from
 * the scene, the hierarchy and the options. */
static int configure(rt_session *s)
{
    rt_kernel_config special;
    kernel_configs(s, 1, &s->config, NULL, &special);
    if (rt_cl_config_defines(&special, s->defines, sizeof s->defines) ||
        rt_cl_config_options(&s->config, s->build_options, sizeof s->build_options)) {
        rt_diag_error(&s->diag, NULL, 0, 0, "kernel build options too long");
        return 2;
    }
    make_frame(s);
    return 0;
}

int rt_session_open(rt_session **out, const rt_options *opts, const rt_source *src, char *err, size_t errlen)
{
    *out = NULL;
    err[0] = 0;
    rt_session *s = calloc(1, sizeof *s);
    if (!s || take_options(s, opts)) {
        free(s);
        snprintf(err, errlen, "out of memory");
        return 2;
    }
    rt_diag_init(&s->diag);
    rt_source from_options = {.path = s->opts.source};
    if (!src) src = &from_options;
    if (!src->path && !src->text) {
        snprintf(err, errlen, "no scene given (-s SOURCE)");
        rt_session_close(s);
        return 2;
    }
    *out = s;
    double t_load = rt_now();
    /* a file read again where freed shapes must be packed again: not one given in memory */
    if (src->path && !src->files && !(s->path = strdup(src->path))) {
        snprintf(err, errlen, "out of memory");
        return 2;
    }
    if (load_scene(s, src, err, errlen)) return 2;
    s->parse_seconds = rt_now() - t_load;
    char why[2400];
    const char *outs[3] = {s->opts.dest, s->opts.error_image, s->opts.sample_image};
    for (int i = 0; i < 3; i++)
        if (dest_is_input(s, outs[i], why, sizeof why)) {
            rt_diag_error(&s->diag, NULL, 0, 0, "%s", why);
            return 2;
        }
    if (pack_and_build(s)) return 2;
    rt_warn_unrendered(&s->packed, s->scene, &s->opts, &s->diag);
    return configure(s);
}

/* Drops the device (the next render opens it again). */
static void release_device(rt_session *s)
{
    rt_program_store_clear(&s->programs);
    if (s->cl_open) rt_cl_close(&s->cl);
    s->cl_open = 0;
}

int rt_session_set_options(rt_session *s, const rt_options *o, char *err, size_t errlen)
{
    err[0] = 0;
    rt_options old = s->req;
    int same_device = (!old.device && !o->device) || (old.device && o->device && strcmp(old.device, o->device) == 0);
    int repack = old.light_radius != o->light_radius || old.accel != o->accel ||
                 old.double_precision != o->double_precision || old.octree_depth != o->octree_depth ||
                 old.octree_leaf != o->octree_leaf;
    const char *outs[3] = {o->dest, o->error_image, o->sample_image};
    for (int i = 0; i < 3; i++)
        if (dest_is_input(s, outs[i], err, errlen)) return 2;
    if (repack && s->scene->shapes_freed) {
        snprintf(err, errlen, "the scene's shapes were freed once packed (free_shapes): these options need it packed again");
        return 2;
    }
    double need = s->scene->model_bytes + s->packed.nprims * RT_BYTES_PER_PRIM + rt_image_bytes(o),
           budget = rt_memory_budget(o);
    if (budget > 0 && need > budget) { /* the pack's estimate, with the new image size */
        snprintf(err, errlen, "the scene needs about %.0f MiB from file to image (%.0f MiB of it the %d x %d image's "
                 "buffers), over the memory budget of %.0f MiB (--max-memory raises the budget)",
                 need / 1048576, rt_image_bytes(o) / 1048576, o->width, o->height, budget / 1048576);
        return 2;
    }
    rt_accel kind = s->opts.accel;
    int precision = s->opts.double_precision;
    if (take_options(s, o)) {
        snprintf(err, errlen, "out of memory");
        return 2;
    }
    if (!repack) s->opts.accel = kind, s->opts.double_precision = precision; /* as resolved for this scene */
    if (!same_device) release_device(s);
    int nerr = s->diag.nerrors;
    if ((repack && pack_and_build(s)) || configure(s)) {
        snprintf(err, errlen, "%s", s->diag.nerrors > nerr ? s->diag.msgs[s->diag.nmsgs - 1] : "cannot apply the options");
        return 2;
    }
    return 0;
}

void rt_session_close(rt_session *s)
{
    if (!s) return;
    release_device(s);
    if (s->scene) rt_scene_free(s->scene);
    rt_packed_free(&s->packed);
    rt_accel_free(&s->accel);
    free(s->refs);
    rt_diag_free(&s->diag);
    free(s->source), free(s->dest), free(s->device), free(s->path);
    free(s);
}

int rt_session_nfiles(const rt_session *s) { return s->scene ? s->scene->ninputs : 0; }
const char *rt_session_file(const rt_session *s, int i)
{
    return s->scene && i >= 0 && i < s->scene->ninputs ? s->scene->inputs[i].path : NULL;
}

int rt_session_file_data(const rt_session *s, int i, const void **data, size_t *len)
{
    if (!s->scene || i < 0 || i >= s->scene->ninputs || !s->scene->inputs[i].data) return -1;
    *data = s->scene->inputs[i].data;
    *len = s->scene->inputs[i].len;
    return 0;
}

const rt_options *rt_session_options(const rt_session *s) { return &s->opts; }
const char *rt_session_accel_reason(const rt_session *s) { return s->accel_reason; }
const char *rt_session_precision_reason(const rt_session *s) { return s->precision_reason; }
int rt_session_ndiag(const rt_session *s) { return s->diag.nmsgs; }
const char *rt_session_diag(const rt_session *s, int i) { return i >= 0 && i < s->diag.nmsgs ? s->diag.msgs[i] : NULL; }
const char *rt_session_defines(const rt_session *s) { return s->defines; }
const char *rt_session_build_options(const rt_session *s) { return s->build_options; }
const char *rt_session_kernel_dir(void) { return rt_kernel_dir(); }
int rt_session_packet(const rt_session *s) { return s->config.packet; }
void rt_session_set_tile(rt_session *s, int pixels) { s->tile = pixels; }
void rt_session_set_row_order(rt_session *s, int on) { s->row_order = on; }
void rt_session_set_interactive(rt_session *s, int on) { s->interactive = on; }

/* The kernel's buffer arguments, in order (kernels/render.cl rt_render);
 * the scalar and output arguments follow them. */
static const char *const kernel_buffers[] = {"prims",  "xforms",   "materials", "lights",   "nodes",    "leaf_refs",
                                             "frame",  "textures", "texels",    "patterns", "gradients",
                                             "csg_nodes", "pf_code"};
#define NBUF ((int)(sizeof kernel_buffers / sizeof *kernel_buffers))

const char *rt_session_kernel_buffers(void)
{
    static char list[512];
    if (!list[0])
        for (int i = 0; i < NBUF; i++) {
            if (i) strcat(list, " ");
            strcat(list, kernel_buffers[i]);
        }
    return list;
}

int rt_session_buffer(const rt_session *s, const char *name, const void **data, size_t *bytes)
{
    const rt_packed *p = &s->packed;
#define B(n, ptr, count, type)                                                                                   \
    if (strcmp(name, n) == 0) {                                                                                  \
        *data = ptr;                                                                                             \
        *bytes = sizeof(type) * (size_t)((count) > 0 ? (count) : 1);                                           \
        return 0;                                                                                                \
    }
    B("prims", p->prims, p->nprims, rt_prim)
    B("xforms", p->xforms, p->nxforms, rt_xform)
    B("materials", p->materials, p->nmaterials, rt_dev_material)
    B("lights", p->lights, p->nlights, rt_dev_light)
    B("nodes", s->accel.nodes, s->accel.nnodes, rt_node)
    if (!s->refs) B("leaf_refs", s->accel.leaf_prims, s->accel.nleaf_prims, rt_i32)
    B("leaf_refs", s->refs, s->accel.nleaf_prims, rt_ref)
    B("leaf_prims", s->accel.leaf_prims, s->accel.nleaf_prims, int)
    B("frame", &s->frame, 1, rt_frame)
    B("textures", p->textures, p->ntextures, rt_dev_texture)
    B("texels", p->texels, 3 * p->ntexels, float)
    B("patterns", p->patterns, p->npatterns, rt_dev_pattern)
    B("gradients", p->gradient_keys, 4 * (size_t)p->ngradient_keys, float)
    B("csg_nodes", p->csg_nodes, p->ncsg_nodes, rt_csg_node)
    static const rt_i32 no_code[4] = {RT_PF_OP_END, 0, 0, 0}; /* a buffer is never empty */
    B("pf_code", p->npf_code ? (const void *)p->pf_code : no_code, p->npf_code, rt_i32[4])
    B("bounds", p->bounds, p->nprims, rt_bounds)
#undef B
    return -1;
}

int rt_session_samples(const rt_session *s)
{
    int jit = s->frame.jitter > 1 ? s->frame.jitter : 1;
    int blur = s->frame.blur_rays > 1 ? s->frame.blur_rays : 1;
    return jit * blur;
}

void rt_session_adaptive(const rt_session *s, double *target_error, int *round, int *min_rounds, int *moments)
{
    *moments = (s->frame.flags & RT_FRAME_MOMENTS) != 0;
    *target_error = s->frame.round > 0 ? s->opts.target_error : 0;
    *round = s->frame.round;
    *min_rounds = RT_ADAPTIVE_MIN_ROUNDS;
}

/* Which program rendered, and why (--stats). */
static void program_stats(const rt_program_choice *pc, rt_render_stats *st)
{
    char defines[2048];
    if (rt_cl_config_defines(&pc->cur.config, defines, sizeof defines)) defines[0] = 0;
    snprintf(st->program, sizeof st->program, "%s", pc->why);
    snprintf(st->program_defines, sizeof st->program_defines, "%s", defines);
    snprintf(st->program_key, sizeof st->program_key, "%s", pc->cur.key);
    st->program_generic = pc->generic_now;
}

/* The launch scheduler's hook (host/cl/launch.c): the cost model decides
 * once, on the second launch (the first may carry the driver's first-launch
 * code generation); at any launch boundary after, the specialised program
 * takes over once built. */
static rt_cl_program *program_on_launch(void *user, int launches, double remaining)
{
    rt_program_choice *pc = user;
    if (launches == 2) rt_program_consider(pc, remaining);
    return rt_program_take_over(pc, launches) ? &pc->cur : NULL;
}

int rt_session_render(rt_session *s, float *rgb, rt_progress_fn progress, void *user, volatile sig_atomic_t *stop,
                      rt_render_stats *stats, char *err, size_t errlen)
{
    return rt_session_render_ex(s, rgb, NULL, NULL, progress, user, stop, stats, err, errlen);
}

int rt_session_render_ex(rt_session *s, float *rgb, float *error_image, float *sample_image, rt_progress_fn progress,
                         void *user, volatile sig_atomic_t *stop, rt_render_stats *stats, char *err, size_t errlen)
{
    rt_render_stats local;
    if (!stats) stats = &local;
    memset(stats, 0, sizeof *stats);
    stats->accel_nodes = s->accel.nnodes;
    stats->accel_depth = s->accel.depth;
    stats->accel_stack = s->accel.stack_depth;
    stats->accel_refs = s->accel.nleaf_prims;
    stats->accel_prims = s->packed.nobjects;
    /* what the device holds of the hierarchy: nodes and references */
    stats->accel_bytes = (double)(sizeof(rt_node) * (size_t)s->accel.nnodes +
                                  (s->refs ? sizeof(rt_ref) : sizeof(rt_i32)) * (size_t)s->accel.nleaf_prims);
    stats->accel_build_seconds = s->accel.build_seconds;
    stats->parse_seconds = s->parse_seconds;
    if (!s->cl_open) {
        if (rt_cl_open(&s->cl, s->opts.device, err, errlen)) return 1;
        s->cl_open = 1;
    }
    /* the program is chosen each render (--kernel auto may have built a
     * specialised one in the background since), from those kept on the device */
    rt_kernel_config generic, special;
    kernel_configs(s, s->cl.is_cpu, NULL, &generic, &special);
    rt_program_choice pc;
    if (rt_program_open(&pc, &s->cl, &s->programs, s->opts.kernel, &generic, &special,
                        rt_kernel_generic_unfit(s->scene, &s->opts, s->accel.stack_depth), err, errlen)) {
        release_device(s);
        return 1;
    }
    pc.eager = s->interactive;
    pc.device = s->opts.device;
    if (!pc.kept && !pc.cur.cached) s->program_builds++; /* a load from the cache is no build */
    stats->build_seconds = pc.cur.build_seconds;
    stats->build_cached = pc.cur.cached || pc.kept;
    stats->program_kept = pc.kept;

    rt_launch_buffer bufs[NBUF];
    for (int i = 0; i < NBUF; i++) {
        bufs[i].name = kernel_buffers[i];
        rt_session_buffer(s, kernel_buffers[i], &bufs[i].data, &bufs[i].bytes);
    }
    rt_launch_config cfg = {.bufs = bufs,
                            .nbufs = NBUF,
                            .width = s->opts.width,
                            .height = s->opts.height,
                            .nsamples = rt_session_samples(s),
                            .on_launch = program_on_launch,
                            .choice = &pc,
                            .tile = s->tile,
                            .row_order = s->row_order,
                            .progress = progress,
                            .user = user,
                            .stop = stop,
                            .moments = (s->frame.flags & RT_FRAME_MOMENTS) != 0,
                            .error_image = error_image,
                            .sample_image = sample_image,
                            .round = s->frame.round,
                            .min_rounds = RT_ADAPTIVE_MIN_ROUNDS,
                            .target_error = s->opts.target_error};
    rt_launch_stats ls;
    int r = rt_launch_render(&s->cl, &pc.cur, &cfg, rgb, &ls, err, errlen);
    stats->rays = ls.rays;
    stats->shadow_rays = ls.shadow_rays;
    stats->camera_rays = ls.camera_rays;
    stats->node_visits = ls.node_visits;
    stats->prim_tests = ls.prim_tests;
    stats->max_node_visits = ls.max_node_visits;
    stats->max_prim_tests = ls.max_prim_tests;
    stats->stack_overflows = ls.stack_overflows;
    stats->loop_limits = ls.loop_limits;
    stats->render_seconds = ls.render_seconds;
    stats->render_cpu_seconds = ls.render_cpu_seconds;
    stats->launches = ls.launches;
    stats->tiles = ls.tiles;
    stats->interrupted = ls.interrupted;
    stats->max_launch_seconds = ls.max_launch_seconds;
    stats->max_launch_samples = ls.max_launch_samples;
    stats->error_mean = ls.error_mean;
    stats->error_max = ls.error_max;
    stats->samples_mean = ls.samples_mean;
    stats->samples_max = ls.samples_max;
    program_stats(&pc, stats);
    stats->build_running = rt_program_close(&pc, !(stop && *stop));
    snprintf(stats->program, sizeof stats->program, "%s", pc.why); /* with how its build ended */
    if (pc.build_started) s->program_builds++; /* the specialised build in the background */
    stats->scene_loads = s->scene_loads;
    stats->program_builds = s->program_builds;
    if (r) release_device(s); /* a failed launch may leave the queue unusable: the next render starts afresh */
    return r;
}

void rt_session_image_size(const rt_session *s, int *w, int *h)
{
    *w = s->opts.width;
    *h = s->opts.height;
}

/* Render from a camera other than the file's (the view, Python): the frame
 * is rt_camera_basis's, as the parser's for #camera, so a scene saved with
 * this camera renders the same pixels. Returns 0, or -1 for a zero or
 * degenerate camera. */
int rt_session_set_camera(rt_session *s, const double eye[3], const double dir[3], const double up[3],
                          double half_angle)
{
    rt_camera c;
    memset(&c, 0, sizeof c);
    memcpy(c.eye, eye, sizeof c.eye);
    memcpy(c.dir, dir, sizeof c.dir);
    memcpy(c.up, up, sizeof c.up);
    c.half_angle = half_angle;
    if (rt_camera_basis(dir, up, c.fdir, c.fright, c.fup) != RT_BASIS_OK) return -1;
    s->scene->camera = c;
    make_frame(s);
    return 0;
}

int rt_warm_cache(const char *device, FILE *log, char *err, size_t errlen)
{
    rt_cl cl;
    if (rt_cl_open(&cl, device, err, errlen)) return 1;
    int r = 0;
    for (int dbl = 0; dbl < 2 && !r; dbl++) {
        if (dbl && !cl.has_double) break;
        /* the generic program first (every scene renders with it), then the buckets */
        rt_kernel_config c[1 + RT_BUCKETS_MAX];
        const char *name[1 + RT_BUCKETS_MAX];
        rt_kernel_config_generic(cl.is_cpu, dbl, &c[0]);
        name[0] = "generic";
        int n = 1 + rt_kernel_config_buckets(cl.is_cpu, dbl, c + 1, name + 1, RT_BUCKETS_MAX);
        for (int i = 0; i < n && !r; i++) {
            rt_cl_program p;
            double t0 = rt_now();
            if (rt_cl_build(&cl, &c[i], &p, err, errlen)) {
                r = 1;
                break;
            }
            if (p.warning[0] && log) fprintf(log, "rt: warning: %s\n", p.warning);
            double t1 = rt_now();
            r = rt_launch_warm(&cl, &p, NBUF, err, errlen);
            if (!r && log)
                fprintf(log, "rt: %s%s %s program for %s: %s %.2f s, first launch %.2f s\n", i ? "bucket " : "",
                        name[i], dbl ? "double" : "float", cl.device_name,
                        p.cached ? "loaded from the cache in" : "built in", t1 - t0, rt_now() - t1);
            rt_cl_program_release(&p);
        }
    }
    rt_cl_close(&cl);
    return r;
}

void rt_session_camera(const rt_session *s, double eye[3], double dir[3], double up[3], double *half_angle)
{
    const rt_camera *c = &s->scene->camera;
    memcpy(eye, c->eye, sizeof c->eye);
    memcpy(dir, c->dir, sizeof c->dir);
    memcpy(up, c->up, sizeof c->up);
    *half_angle = c->half_angle;
}

size_t rt_render_stats_size(void) { return sizeof(rt_render_stats); }
