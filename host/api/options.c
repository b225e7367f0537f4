#define _DEFAULT_SOURCE /* sysconf(_SC_PHYS_PAGES) */
#include "api/options.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

size_t rt_options_size(void) { return sizeof(rt_options); }

void rt_options_default(rt_options *o)
{
    memset(o, 0, sizeof *o);
    o->interactive = 1;
    o->width = o->height = 300;
    o->blur_rays = 1;
    o->light_radius = 0.1;
    o->sampler = RT_SAMPLER_STRATIFIED;
    o->accel = RT_ACCEL_AUTO;
    o->double_precision = RT_PRECISION_AUTO;
    o->kernel = RT_KERNEL_AUTO;
    o->octree_depth = 20; /* bench/accel_report.md: the sweep that chose both */
    o->octree_leaf = 4;
    o->max_texels = 1 << 24;       /* RT_DEFAULT_MAX_TEXELS (image/image.h): 4096 x 4096 */
    o->max_scene_texels = 1 << 26; /* RT_DEFAULT_MAX_SCENE_TEXELS (scene/scene.h) */
}

const char *rt_usage(void)
{
    return "usage: rt [ -H | --help ]\n"
           "  interactive:     rt [-s source] [-z width height] [-r recursive depth]\n"
           "                      [-c contribution limit] [-j jitter rays] [-h shadow rays] [options]\n"
           "  non-interactive: rt -I|--noninteractive [-Q|--quiet] -s source -d destination\n"
           "                      [-z width height] [-r recursive depth]\n"
           "                      [-c contribution limit] [-j jitter rays] [-h shadow rays] [options]\n"
           "\n"
           "options (short and long forms):\n"
           "  -s, --source FILE        scene (.ray)\n"
           "  -d, --dest FILE          image: .bmp (24-bit), .ppm (ASCII P3), .png, .pfm (float)\n"
           "  -z, --size W H           image size (default 300 300; sides <= 16384, <= 2^28 pixels)\n"
           "  -r, --depth N            recursion depth for reflection and refraction (default 0, <= 64)\n"
           "  -c, --contribution X     contribution limit (default 0 = none)\n"
           "  -j, --jitter N           jittered camera rays per pixel (<= 1: one, centred; <= 4096)\n"
           "  -h, --shadow-rays N      shadow rays per point/spot light (<= 1: one, centred; <= 4096)\n"
           "  -f, --blur-rays N        focal-blur rays per pixel (scenes with #focal_blur; <= 1: one; <= 4096)\n"
           "  -e, --fisheye DEG        fisheye lens angle, 0..180 (default 0 = off)\n"
           "  -b, --bump               turn bump maps on\n"
           "  -k, --color-shadows      colour shadows through transparent objects\n"
           "  -p, --no-progressive     no progressive display (interactive mode)\n"
           "  -Q, --quiet              no option block, no progress\n"
           "      --light-radius R     soft-shadow radius of lights without -r (default 0.1)\n"
           "      --seed N             random seed (default 0)\n"
           "      --sampler random|stratified   sample placement (default stratified)\n"
           "      --accel auto|none|bbox|octree  acceleration structure (default auto: chosen\n"
           "                           per scene by a cost model, printed by --stats)\n"
           "      --octree-depth N     octree maximum depth, 0..20 (default 20)\n"
           "      --octree-leaf N      leaf size of the octree and of bbox (default 4)\n"
           "      --kernel auto|generic|bucket|specialised  kernel program: the generic one\n"
           "                           (every feature, built once), the smallest bucket (a\n"
           "                           feature class, built once) that holds the scene, or\n"
           "                           one built for the scene's features; auto (default):\n"
           "                           a cached specialised one, else the smallest cached\n"
           "                           bucket, else generic; specialised if the render is\n"
           "                           long enough to repay building it (--stats says which\n"
           "                           and why)\n"
           "      --warm-cache         build the generic and bucket kernel programs into the\n"
           "                           cache and exit\n"
           "      --precision auto|float|double kernel arithmetic (default auto: float, with the\n"
           "                           scene moved so the camera is at the origin where objects\n"
           "                           lie far from it for their size, else double; --stats says)\n"
           "      --device P:D|NAME    OpenCL device (default: first GPU, else first device)\n"
           "      --list-devices       list OpenCL platforms and devices and exit\n"
           "      --stats              print ray counts, rates, traversal and build statistics\n"
           "      --partial            on Ctrl-C, write the finished tiles (rest black)\n"
           "      --max-texels N       texels a map image may decode (default 16777216 = 4096^2);\n"
           "                           a larger map is refused from its header, with a warning\n"
           "      --max-scene-texels N texels all map images together may decode (default 67108864)\n"
           "      --max-memory SIZE    memory budget for a scene's estimate from file to image, bytes\n"
           "                           or with K, M, G (default: half of physical memory)\n"
           "      --target-error E     adaptive sampling: rounds of samples a pixel until its\n"
           "                           standard error is <= E (radiance clamped to [0,1]; 1/255\n"
           "                           is one 8-bit level), at least 4 samples (more beside a\n"
           "                           contrast), at most -j samples (x -f with a lens, <= 4096;\n"
           "                           default -j 64)\n"
           "      --error-image F.pfm  each pixel's estimated standard error\n"
           "      --sample-image F.pfm each pixel's samples\n"
           "  -H, --help               this text\n"
           "\n"
           "kernel cache: $RT_CACHE_DIR (default ~/.cache/rt), at most $RT_CACHE_LIMIT_MB\n"
           "megabytes (default 256; the least recently used programs are dropped)\n"
           "\n"
           "exit status: 0 done; 1 device, render or write error; 2 usage, scene or input error\n";
}

typedef struct argp {
    int argc, i;
    const char *const *argv;
    char *err;
    size_t errlen;
} argp;

static int fail(argp *a, const char *fmt, const char *x)
{
    snprintf(a->err, a->errlen, fmt, x);
    return 2;
}

static int next(argp *a, const char *opt, const char **v)
{
    if (a->i + 1 >= a->argc) return fail(a, "option %s needs a value", opt);
    *v = a->argv[++a->i];
    return 0;
}

static int get_int(argp *a, const char *opt, long lo, long hi, int *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (end == v || *end || errno) {
        snprintf(a->err, a->errlen, "option %s: '%s' is not an integer", opt, v);
        return 2;
    }
    if (x < lo || x > hi) {
        snprintf(a->err, a->errlen, "option %s: %ld is out of range [%ld, %ld]", opt, x, lo, hi);
        return 2;
    }
    *out = (int)x;
    return 0;
}

/* -j, -h, -f (extensions.md 8.4): N <= 1 means one sample, so any integer
 * below 1, however negative, is taken as the lowest value the option stores. */
static int get_count(argp *a, const char *opt, long long lo, long long hi, long long *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    char *end;
    errno = 0;
    long long x = strtoll(v, &end, 10);
    if (end == v || *end || errno || x < lo || x > hi) {
        snprintf(a->err, a->errlen, "option %s: '%s' is not an integer in [%lld, %lld]", opt, v, lo, hi);
        return 2;
    }
    *out = x;
    return 0;
}

/* A size in bytes: an integer with an optional K, M, G or T (powers of 1024). */
static int get_size(argp *a, const char *opt, double *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    char *end;
    errno = 0;
    long long x = strtoll(v, &end, 10);
    double scale = 1;
    if (end != v && *end && !end[1]) {
        const char *units = "KMGT", *u = strchr(units, *end == 'k' ? 'K' : *end);
        if (u) {
            for (long k = 0; k <= u - units; k++) scale *= 1024;
            end++;
        }
    }
    if (end == v || *end || errno || x < 1 || (double)x * scale < 1048576) {
        snprintf(a->err, a->errlen, "option %s: '%s' is not a size of at least 1M (bytes, or with K, M, G, T)",
                 opt, v);
        return 2;
    }
    *out = (double)x * scale;
    return 0;
}

static int get_samples(argp *a, const char *opt, int lowest, int *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (end == v || *end || (errno && x > 0)) {
        snprintf(a->err, a->errlen, "option %s: '%s' is not an integer", opt, v);
        return 2;
    }
    if (x > RT_MAX_SAMPLES) {
        snprintf(a->err, a->errlen, "option %s: %ld is out of range [%d, %d] (any N <= 1, negative too, is one sample)",
                 opt, x, lowest, RT_MAX_SAMPLES);
        return 2;
    }
    *out = x < lowest ? lowest : (int)x;
    return 0;
}

static int get_double(argp *a, const char *opt, double lo, double hi, double *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    char *end;
    double x = strtod(v, &end);
    if (end == v || *end || !isfinite(x)) {
        snprintf(a->err, a->errlen, "option %s: '%s' is not a finite number", opt, v);
        return 2;
    }
    if (x < lo || x > hi) {
        snprintf(a->err, a->errlen, "option %s: %g is out of range [%g, %g]", opt, x, lo, hi);
        return 2;
    }
    *out = x;
    return 0;
}

static int get_choice(argp *a, const char *opt, const char *const *names, int n, int *out)
{
    const char *v;
    if (next(a, opt, &v)) return 2;
    for (int k = 0; k < n; k++)
        if (strcmp(v, names[k]) == 0) {
            *out = k;
            return 0;
        }
    char list[256] = "";
    for (int k = 0; k < n; k++) {
        strncat(list, names[k], sizeof list - strlen(list) - 1);
        if (k + 1 < n) strncat(list, ", ", sizeof list - strlen(list) - 1);
    }
    snprintf(a->err, a->errlen, "option %s: '%s' is not one of %s", opt, v, list);
    return 2;
}

static int is(const char *arg, const char *s, const char *l) { return strcmp(arg, s) == 0 || (l && strcmp(arg, l) == 0); }

int rt_options_parse(rt_options *o, int argc, const char *const *argv, char *err, size_t errlen)
{
    argp a = {.argc = argc, .argv = argv, .err = err, .errlen = errlen};
    if (argc > 0 && (is(argv[0], "-I", "--noninteractive"))) {
        o->interactive = 0;
        a.i = 1;
    }
    for (; a.i < argc; a.i++) {
        const char *x = argv[a.i];
        int r = 0;
        if (is(x, "-H", "--help"))
            o->help = 1;
        else if (is(x, "-I", "--noninteractive"))
            return fail(&a, "%s must be the first option", x);
        else if (is(x, "-s", "--source"))
            r = next(&a, x, &o->source);
        else if (is(x, "-d", "--dest"))
            r = next(&a, x, &o->dest);
        else if (is(x, "-z", "--size")) {
            r = get_int(&a, x, 1, RT_MAX_SIDE, &o->width);
            if (!r) r = get_int(&a, x, 1, RT_MAX_SIDE, &o->height);
            if (!r && (long long)o->width * o->height > RT_MAX_PIXELS) {
                snprintf(err, errlen, "image %d x %d has more than 2^28 pixels", o->width, o->height);
                r = 2;
            }
        } else if (is(x, "-r", "--depth"))
            r = get_int(&a, x, 0, RT_MAX_DEPTH, &o->depth);
        else if (is(x, "-c", "--contribution"))
            r = get_double(&a, x, 0, 1e30, &o->contribution);
        else if (is(x, "-j", "--jitter"))
            r = get_samples(&a, x, 0, &o->jitter);
        else if (is(x, "-h", "--shadow-rays"))
            r = get_samples(&a, x, 0, &o->shadow_rays);
        else if (is(x, "-f", "--blur-rays"))
            r = get_samples(&a, x, 1, &o->blur_rays);
        else if (is(x, "-e", "--fisheye"))
            r = get_double(&a, x, 0, 180, &o->fisheye);
        else if (is(x, "-b", "--bump"))
            o->bump = 1;
        else if (is(x, "-Q", "--quiet"))
            o->quiet = 1;
        else if (is(x, "-k", "--color-shadows"))
            o->color_shadows = 1;
        else if (is(x, "-p", "--no-progressive"))
            o->no_progressive = 1;
        else if (is(x, "--light-radius", NULL))
            r = get_double(&a, x, 0, 1e30, &o->light_radius);
        else if (is(x, "--seed", NULL)) {
            int s;
            r = get_int(&a, x, -2147483647L - 1, 2147483647L, &s);
            o->seed = (unsigned)s;
        } else if (is(x, "--device", NULL))
            r = next(&a, x, &o->device);
        else if (is(x, "--list-devices", NULL))
            o->list_devices = 1;
        else if (is(x, "--warm-cache", NULL))
            o->warm_cache = 1;
        else if (is(x, "--stats", NULL))
            o->stats = 1;
        else if (is(x, "--sampler", NULL)) {
            static const char *const n[] = {"random", "stratified"};
            int v;
            r = get_choice(&a, x, n, 2, &v);
            o->sampler = (rt_sampler)v;
        } else if (is(x, "--accel", NULL)) {
            static const char *const n[] = {"none", "bbox", "octree", "auto"};
            int v;
            r = get_choice(&a, x, n, 4, &v);
            o->accel = (rt_accel)v;
        } else if (is(x, "--octree-depth", NULL))
            r = get_int(&a, x, 0, 20, &o->octree_depth);
        else if (is(x, "--octree-leaf", NULL))
            r = get_int(&a, x, 1, 1 << 20, &o->octree_leaf);
        else if (is(x, "--kernel", NULL)) {
            static const char *const n[] = {"specialised", "generic", "auto", "bucket"};
            int v;
            r = get_choice(&a, x, n, 4, &v);
            o->kernel = (rt_kernel_mode)v;
        } else if (is(x, "--precision", NULL)) {
            static const char *const n[] = {"float", "double", "auto"};
            r = get_choice(&a, x, n, 3, &o->double_precision);
        } else if (is(x, "--partial", NULL))
            o->partial = 1;
        else if (is(x, "--max-texels", NULL))
            r = get_count(&a, x, 1, 1LL << 28, &o->max_texels); /* the readers' own limit is 2^28 */
        else if (is(x, "--max-memory", NULL))
            r = get_size(&a, x, &o->max_memory);
        else if (is(x, "--max-scene-texels", NULL))
            r = get_count(&a, x, 1, 1LL << 40, &o->max_scene_texels);
        else if (is(x, "--target-error", NULL))
            r = get_double(&a, x, 0, 1, &o->target_error);
        else if (is(x, "--error-image", NULL))
            r = next(&a, x, &o->error_image);
        else if (is(x, "--sample-image", NULL))
            r = next(&a, x, &o->sample_image);
        else
            return fail(&a, "unrecognized option '%s' (rt --help lists them)", x);
        if (r) return r;
    }
    return 0;
}

double rt_memory_budget(const rt_options *o)
{
    if (o->max_memory > 0) return o->max_memory;
    long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
    return pages > 0 && size > 0 ? RT_DEFAULT_MEMORY_FRACTION * (double)pages * (double)size : 0;
}

double rt_image_bytes(const rt_options *o)
{
    int adaptive = o->target_error > 0, moments = adaptive || o->error_image || o->sample_image;
    return (double)o->width * (double)o->height *
           (RT_PIXEL_BYTES + (moments ? RT_PIXEL_MOMENT_BYTES : 0) + (adaptive ? RT_PIXEL_ADAPTIVE_BYTES : 0));
}

int rt_options_check_batch(const rt_options *o, char *err, size_t errlen)
{
    if (!o->source) {
        snprintf(err, errlen, "non-interactive mode requires -s SOURCE");
        return 2;
    }
    if (!o->dest) {
        snprintf(err, errlen, "non-interactive mode requires -d DESTINATION");
        return 2;
    }
    return 0;
}

void rt_options_describe(const rt_options *o, char *buf, size_t n)
{
    static const char *const accel[] = {"none", "bbox", "octree", "auto"};
    static const char *const sampler[] = {"random", "stratified"};
    static const char *const kernel_mode[] = {"specialised", "generic", "auto", "bucket"};
    snprintf(buf, n,
             "             source: %s\n"
             "        destination: %s\n"
             "         image size: %d x %d\n"
             "    recursive depth: %d\n"
             " contribution limit: %g\n"
             "        jitter rays: %d\n"
             "        shadow rays: %d\n"
             "    focal blur rays: %d\n"
             "      fisheye angle: %g\n"
             "            sampler: %s\n"
             "       acceleration: %s\n"
             "             kernel: %s, %s\n",
             o->source ? o->source : "(none)", o->dest ? o->dest : "(none)", o->width, o->height, o->depth,
             o->contribution, o->jitter, o->shadow_rays, o->blur_rays, o->fisheye, sampler[o->sampler],
             accel[o->accel], kernel_mode[o->kernel],
             o->double_precision == RT_PRECISION_AUTO ? "auto" : o->double_precision ? "double" : "float");
}
