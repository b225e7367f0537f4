/* Render options: the command line of rt-cli.md and extensions.md section 7.
 * Parsed by the library so that rt and rtcl (Python) accept the very same
 * options and defaults. */
#ifndef RT_OPTIONS_H
#define RT_OPTIONS_H

#include <stddef.h>

/* Which kernel program renders (--kernel): the one specialised to the
 * scene, the generic one that holds every feature, as the cost model
 * decides (host/api/choice.c), or the smallest bucket (a prebuilt feature
 * class, api/features.h) that holds the scene. */
typedef enum rt_kernel_mode {
    RT_KERNEL_SPECIALISED = 0,
    RT_KERNEL_GENERIC,
    RT_KERNEL_AUTO,
    RT_KERNEL_BUCKET
} rt_kernel_mode;

#include "accel/accel.h" /* rt_accel */

typedef enum rt_sampler { RT_SAMPLER_RANDOM = 0, RT_SAMPLER_STRATIFIED } rt_sampler;

typedef struct rt_options {
    int interactive;          /* no -I first */
    int help;                 /* -H / --help */
    int list_devices;         /* --list-devices */
    const char *source;       /* -s */
    const char *dest;         /* -d */
    int width, height;        /* -z, 300 300 */
    int depth;                /* -r, 0 */
    double contribution;      /* -c, 0 */
    int jitter;               /* -j, 0 */
    int shadow_rays;          /* -h, 0 */
    int blur_rays;            /* -f, 1 */
    double fisheye;           /* -e degrees, 0 */
    int bump;                 /* -b */
    int quiet;                /* -Q */
    int color_shadows;        /* -k */
    int no_progressive;       /* -p */
    double light_radius;      /* --light-radius, 0.1 */
    unsigned seed;            /* --seed, 0 */
    const char *device;       /* --device */
    int stats;                /* --stats */
    rt_sampler sampler;       /* --sampler */
    rt_accel accel;           /* --accel (auto: decided by the session, host/accel/choose.c) */
    int octree_depth;         /* --octree-depth */
    int octree_leaf;          /* --octree-leaf */
    rt_kernel_mode kernel;    /* --kernel, RT_KERNEL_AUTO */
    int warm_cache;           /* --warm-cache */
    int double_precision;     /* --precision: 0 float, 1 double, RT_PRECISION_AUTO (decided by the session) */
    int partial;              /* --partial */
    long long max_texels;       /* --max-texels: a map's decoded texels (default RT_DEFAULT_MAX_TEXELS) */
    long long max_scene_texels; /* --max-scene-texels: all maps together (RT_DEFAULT_MAX_SCENE_TEXELS) */
    double max_memory;          /* --max-memory in bytes; 0 = the default, rt_memory_budget */
    double target_error;      /* --target-error, 0 = off (uniform sampling) */
    const char *error_image;  /* --error-image */
    const char *sample_image; /* --sample-image */
    /* not on the command line: the session frees the scene's shape tree
     * once packed (rt's batch render sets it; then an option change that
     * packs again, --accel, --precision, --light-radius, --octree-*, fails) */
    int free_shapes;
} rt_options;

#define RT_PRECISION_AUTO 2

/* Limits of extensions.md 8.6 */
#define RT_MAX_SIDE 16384
#define RT_MAX_PIXELS (1 << 28)
#define RT_MAX_SAMPLES 4096
#define RT_MAX_DEPTH 64
/* Adaptive sampling (--target-error): the first rounds' samples (rounds then
 * grow: host/cl/launch.c rt_adaptive_count), rounds at least, and the cap of
 * samples a pixel when -j is not given */
#define RT_ADAPTIVE_ROUND 2
#define RT_ADAPTIVE_MIN_ROUNDS 2
#define RT_ADAPTIVE_DEFAULT_CAP 64

void rt_options_default(rt_options *o);

/* sizeof(rt_options), for callers that hold one as opaque bytes (Python). */
size_t rt_options_size(void);

/* Parses argv[0..argc) (argv[0] is the first option, not the program name).
 * Returns 0, or 2 with a message in err (usage error). `-I` / `--noninteractive`
 * count only as the first argument, as in the original. Checks value ranges
 * but not the presence of -s/-d (see rt_options_check_batch). */
int rt_options_parse(rt_options *o, int argc, const char *const *argv, char *err, size_t errlen);

/* Batch mode needs -s and -d. Returns 0 or 2 with a message. */
int rt_options_check_batch(const rt_options *o, char *err, size_t errlen);

/* The memory budget a scene's estimate is checked against: --max-memory, or
 * by default half of the physical memory. */
#define RT_DEFAULT_MEMORY_FRACTION 0.5
double rt_memory_budget(const rt_options *o);

/* What a render keeps for each of its pixels, in bytes, times the pixels:
 * the float image and the 8-bit copy written out; with moments (an error or
 * sample image, adaptive sampling) the kernel's sums, the sample count and
 * the two float images; adaptive sampling's active byte, neighbourhood
 * floor, round sums and the sums the error image's calibration reads, and
 * its table of each launch index's pixel (host/cl/launch.c). Part of the
 * memory estimate. */
#define RT_PIXEL_BYTES 16.0
#define RT_PIXEL_MOMENT_BYTES 84.0
#define RT_PIXEL_ADAPTIVE_BYTES 94.0
double rt_image_bytes(const rt_options *o);

/* The usage text (rt --help). */
const char *rt_usage(void);

/* The option block printed before a render (unless -Q). */
void rt_options_describe(const rt_options *o, char *buf, size_t n);

#endif
