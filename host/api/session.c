#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "accel/accel.h"
#include "api/choice.h"
#include "api/rt.h"
#include "cl/cl.h"
#include "cl/launch.h"
#include "image/image.h"
#include "pack/features.h"
#include "pack/pack.h"
#include "scene/scene.h"

struct rt_session {
    char **argv;
    int argc;
    rt_options opts;
    rt_diag diag;
    rt_scene *scene;
    rt_packed packed;
    rt_accel_tree accel;
    rt_ref *refs; /* the leaves' references (kernels/layout.h) */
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
};

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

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

int rt_session_open(rt_session **out, int argc, const char *const *argv, char *err, size_t errlen)
{
    *out = NULL;
    err[0] = 0;
    rt_session *s = calloc(1, sizeof *s);
    if (!s) {
        snprintf(err, errlen, "out of memory");
        return 2;
    }
    rt_diag_init(&s->diag);
    s->argv = calloc((size_t)argc + 1, sizeof *s->argv);
    for (int i = 0; i < argc && s->argv; i++) s->argv[i] = strdup(argv[i]);
    s->argc = argc;
    rt_options_default(&s->opts);
    if (!s->argv || rt_options_parse(&s->opts, argc, (const char *const *)s->argv, err, errlen)) {
        rt_session_close(s);
        return 2;
    }
    if (!s->opts.source) {
        snprintf(err, errlen, "no scene given (-s SOURCE)");
        rt_session_close(s);
        return 2;
    }
    *out = s;
    if (s->opts.target_error > 0 && s->opts.jitter == 0) s->opts.jitter = RT_ADAPTIVE_DEFAULT_CAP;
    double t_load = now();
    rt_load_opts lo = {.max_include_depth = 32,
                       .max_texels = (unsigned long long)s->opts.max_texels,
                       .max_scene_texels = (unsigned long long)s->opts.max_scene_texels,
                       .max_memory = rt_memory_budget(&s->opts)};
    if (rt_scene_load(s->opts.source, &lo, &s->diag, &s->scene)) return 2;
    char why[2400];
    const char *outs[3] = {s->opts.dest, s->opts.error_image, s->opts.sample_image};
    for (int i = 0; i < 3; i++)
        if (dest_is_input(s, outs[i], why, sizeof why)) {
            rt_diag_error(&s->diag, NULL, 0, 0, "%s", why);
            return 2;
        }
    rt_pack_opts po = {.light_radius = s->opts.light_radius, .max_memory = lo.max_memory};
    if (rt_pack_scene(s->scene, &po, &s->diag, &s->packed)) return 2;
    if (s->opts.double_precision == RT_PRECISION_AUTO) {
        int rebase = choose_precision(s);
        if (rebase) { /* pack again, camera-relative */
            rt_packed_free(&s->packed);
            po.rebase = 1;
            memcpy(po.origin, s->scene->camera.eye, sizeof po.origin);
            if (rt_pack_scene(s->scene, &po, &s->diag, &s->packed)) return 2;
        }
    }
    s->parse_seconds = now() - t_load;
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
    s->refs = rt_pack_refs(&s->packed, s->accel.leaf_prims, s->accel.nleaf_prims);
    if (!s->refs) {
        rt_diag_error(&s->diag, NULL, 0, 0, "out of memory building the acceleration structure");
        return 2;
    }
    rt_warn_unrendered(&s->packed, s->scene, &s->opts, &s->diag);
    rt_kernel_config special;
    kernel_configs(s, 1, &s->config, NULL, &special);
    if (rt_cl_config_defines(&special, s->defines, sizeof s->defines) ||
        rt_cl_config_options(&s->config, s->build_options, sizeof s->build_options)) {
        rt_diag_error(&s->diag, NULL, 0, 0, "kernel build options too long");
        return 2;
    }
    rt_make_frame(s->scene, &s->packed, &s->opts, s->accel.nnodes, &s->frame);
    return 0;
}

void rt_session_close(rt_session *s)
{
    if (!s) return;
    if (s->scene) rt_scene_free(s->scene);
    rt_packed_free(&s->packed);
    rt_accel_free(&s->accel);
    free(s->refs);
    rt_diag_free(&s->diag);
    if (s->argv)
        for (int i = 0; i < s->argc; i++) free(s->argv[i]);
    free(s->argv);
    free(s);
}

const rt_options *rt_session_options(const rt_session *s) { return &s->opts; }
int rt_session_ndiag(const rt_session *s) { return s->diag.nmsgs; }
const char *rt_session_diag(const rt_session *s, int i) { return i >= 0 && i < s->diag.nmsgs ? s->diag.msgs[i] : NULL; }
const char *rt_session_defines(const rt_session *s) { return s->defines; }
const char *rt_session_accel_reason(const rt_session *s) { return s->accel_reason; }
const char *rt_session_precision_reason(const rt_session *s) { return s->precision_reason; }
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
    stats->accel_bytes = (double)(sizeof(rt_node) * (size_t)s->accel.nnodes + sizeof(rt_ref) * (size_t)s->accel.nleaf_prims);
    stats->accel_build_seconds = s->accel.build_seconds;
    stats->parse_seconds = s->parse_seconds;
    rt_cl cl;
    if (rt_cl_open(&cl, s->opts.device, err, errlen)) return 1;
    rt_kernel_config generic, special;
    kernel_configs(s, cl.is_cpu, NULL, &generic, &special);
    rt_program_choice pc;
    if (rt_program_open(&pc, &cl, s->opts.kernel, &generic, &special,
                        rt_kernel_generic_unfit(s->scene, &s->opts, s->accel.stack_depth), err, errlen)) {
        rt_cl_close(&cl);
        return 1;
    }
    pc.eager = s->interactive;
    pc.device = s->opts.device;
    stats->build_seconds = pc.cur.build_seconds;
    stats->build_cached = pc.cur.cached;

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
    int r = rt_launch_render(&cl, &pc.cur, &cfg, rgb, &ls, err, errlen);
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
    rt_cl_close(&cl);
    return r;
}

int rt_session_render_to_file(rt_session *s, const char *path, char *err, size_t errlen)
{
    if (dest_is_input(s, path, err, errlen)) return 2;
    size_t n = (size_t)s->opts.width * (size_t)s->opts.height * 3;
    float *rgb = malloc(sizeof(float) * n);
    if (!rgb) {
        snprintf(err, errlen, "out of memory for a %d x %d image", s->opts.width, s->opts.height);
        return 1;
    }
    int r = rt_session_render(s, rgb, NULL, NULL, NULL, NULL, err, errlen);
    if (!r && rt_image_write(path, s->opts.width, s->opts.height, rgb, err, errlen)) r = 1;
    free(rgb);
    return r;
}

void rt_session_image_size(const rt_session *s, int *w, int *h)
{
    *w = s->opts.width;
    *h = s->opts.height;
}

/* Interactive mode (host/view): render from a camera other than the file's.
 * The frame is made orthonormal exactly as the parser does it for #camera
 * (parser.c parse_camera), so a scene saved with this camera renders the
 * same pixels. Returns 0, or -1 for a zero or degenerate camera. */
int rt_session_set_camera(rt_session *s, const double eye[3], const double dir[3], const double up[3],
                          double half_angle)
{
    rt_camera c;
    memset(&c, 0, sizeof c);
    memcpy(c.eye, eye, sizeof c.eye);
    memcpy(c.dir, dir, sizeof c.dir);
    memcpy(c.up, up, sizeof c.up);
    c.half_angle = half_angle;
    double n = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    double m = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
    if (!(n > 0) || !isfinite(n) || !(m > 0) || !isfinite(m)) return -1;
    double u[3];
    for (int i = 0; i < 3; i++) c.fdir[i] = dir[i] / n, u[i] = up[i] / m;
    double r[3] = {c.fdir[1] * u[2] - c.fdir[2] * u[1], c.fdir[2] * u[0] - c.fdir[0] * u[2],
                   c.fdir[0] * u[1] - c.fdir[1] * u[0]};
    double rn = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    if (!(rn > 1e-6)) return -1;
    for (int i = 0; i < 3; i++) c.fright[i] = r[i] / rn;
    double v[3] = {c.fright[1] * c.fdir[2] - c.fright[2] * c.fdir[1], c.fright[2] * c.fdir[0] - c.fright[0] * c.fdir[2],
                   c.fright[0] * c.fdir[1] - c.fright[1] * c.fdir[0]};
    memcpy(c.fup, v, sizeof c.fup);
    s->scene->camera = c;
    rt_make_frame(s->scene, &s->packed, &s->opts, s->accel.nnodes, &s->frame);
    return 0;
}

int rt_warm_cache(const char *device, FILE *log, char *err, size_t errlen)
{
    rt_cl cl;
    if (rt_cl_open(&cl, device, err, errlen)) return 1;
    int r = 0;
    for (int dbl = 0; dbl < 2 && !r; dbl++) {
        if (dbl && !cl.has_double) break;
        rt_kernel_config c;
        rt_kernel_config_generic(cl.is_cpu, dbl, &c);
        rt_cl_program p;
        double t0 = now();
        if (rt_cl_build(&cl, &c, &p, err, errlen)) {
            r = 1;
            break;
        }
        if (p.warning[0] && log) fprintf(log, "rt: warning: %s\n", p.warning);
        double t1 = now();
        r = rt_launch_warm(&cl, &p, NBUF, err, errlen);
        if (!r && log)
            fprintf(log, "rt: generic %s program for %s: %s %.2f s, first launch %.2f s\n", dbl ? "double" : "float",
                    cl.device_name, p.cached ? "loaded from the cache in" : "built in", t1 - t0, now() - t1);
        rt_cl_program_release(&p);
    }
    rt_cl_close(&cl);
    return r;
}
