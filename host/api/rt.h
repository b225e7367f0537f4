/* librt's public interface: a render session from command-line options to
 * an image. Used by the rt binary and, through ctypes, by rtcl (Python),
 * so both run the same parser, packer, feature analysis and kernels. */
#ifndef RT_API_H
#define RT_API_H

#include <signal.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "api/options.h"

typedef struct rt_session rt_session;

typedef struct rt_render_stats {
    double rays, shadow_rays, camera_rays;
    double node_visits, prim_tests;
    unsigned max_node_visits, max_prim_tests;
    double stack_overflows, loop_limits;
    double render_seconds, build_seconds;
    int build_cached;
    int launches;
    int interrupted;
    /* the acceleration structure (host/accel): nodes, deepest level, traversal
     * stack entries, leaf references, bytes of nodes + references, build
     * seconds; and the seconds to parse, link and pack the scene before it */
    int accel_nodes, accel_depth, accel_stack, accel_refs;
    double accel_bytes, accel_build_seconds, parse_seconds;
    double render_cpu_seconds; /* CPU time of the process (all threads) during the render */
    /* launches: tiles finished, the longest launch in seconds and the most
     * pixel-samples one launch traced */
    int tiles;
    double max_launch_seconds, max_launch_samples;
    /* with --target-error or an error image: the estimated standard error
     * (mean and largest over pixels) and the samples a pixel (mean, max) */
    double error_mean, error_max, samples_mean;
    int samples_max;
    int accel_prims; /* primitives the structure is built over (leaf refs / this: the duplication) */
    /* the kernel program that rendered (the last, if a specialised one took
     * over), why (--kernel auto's decision), its defines */
    char program[512];
    char program_defines[2048];
    char program_key[20]; /* its binary cache key ("" without the cache) */
    int program_generic; /* it was the generic program or a bucket: prebuilt, not the scene's own */
    int build_running; /* an interrupted render left a specialised build running: leave with _exit */
    /* the session's scene parses and program builds so far, this render's included */
    int scene_loads, program_builds; /* builds are real ones: loads from the binary cache do not count */
    /* the program that started the render was kept on the device from an
     * earlier render of the session: nothing was built or loaded for it */
    int program_kept;
} rt_render_stats;

/* sizeof(rt_render_stats), checked by bindings that mirror it (rtcl). */
size_t rt_render_stats_size(void);

/* Called after each launch: pixels finished (whole tiles; in launch order,
 * row-major with rt_session_set_row_order) of total, elapsed seconds, rays so far. */
typedef void (*rt_progress_fn)(void *user, long done, long total, double elapsed, double rays);

/* A file given in memory: its path as librt resolves it (what
 * rt_session_file names) and its bytes. */
typedef struct rt_source_file {
    const char *path;
    const unsigned char *data;
    size_t len;
} rt_source_file;

/* Where a scene comes from: a file (path), or text of len bytes whose
 * relative includes and maps resolve in base_dir (NULL: the current
 * directory); its messages name "BASE_DIR/<string>".
 *
 * files non-NULL (nfiles entries, maybe none): every file the loader opens (the scene file, each
 * #rayfile_include, each texture, bump, transparency and cutout map) is
 * read from this table and never from the disk, looked up by the path
 * librt resolves for it (an include's or map's path joined with the naming
 * file's directory, ./ stripped, `..` and absolute paths kept as written);
 * a path not in the table is a missing file (ENOENT). The scene and include
 * size limit, the map size limit and texel budgets, and the include depth
 * and count limits apply as to files on disk. The table is read only
 * during rt_session_open. A farm ships the files another session read
 * (rt_session_file, rt_session_file_data) and opens them so: no temporary
 * directory, no text rewritten, the same paths in every message.
 *
 * keep_files: the session keeps the bytes of every file it read, as read
 * (rt_session_file_data), for shipping them. */
typedef struct rt_source {
    const char *path;
    const char *text;
    size_t len;
    const char *base_dir;
    const rt_source_file *files;
    size_t nfiles;
    int keep_files;
} rt_source;

/* Loads and links the scene (src, or opts->source when src is NULL), packs
 * it and builds the acceleration structure; the options are copied. No
 * OpenCL yet. Returns 0, or 2 (scene error) with the session holding the
 * diagnostics when *out is non-NULL, or a message in err. */
int rt_session_open(rt_session **out, const rt_options *opts, const rt_source *src, char *err, size_t errlen);
void rt_session_close(rt_session *s);

/* Replaces the render options (size, depth, jitter, ...) keeping the parsed
 * scene, and the hierarchy unless --light-radius or the --accel / --octree
 * options changed; the device is reopened only if --device changed (the
 * program is chosen at each render, among those kept on the device). The
 * camera set by rt_session_set_camera stays. Returns 0, or 2 with a message. */
int rt_session_set_options(rt_session *s, const rt_options *opts, char *err, size_t errlen);

/* Every file the scene read, once per path: the scene file (not a text
 * source), its includes and the maps it opened (a map that then failed to
 * decode too), in the order read, each by the path librt opened (joined as
 * rt_source files are looked up). rt_session_file_data: its bytes as read
 * (for a map, the part of the file its format needs), with keep_files;
 * returns 0, or -1 when they were not kept. */
int rt_session_nfiles(const rt_session *s);
const char *rt_session_file(const rt_session *s, int i);
int rt_session_file_data(const rt_session *s, int i, const void **data, size_t *len);

const rt_options *rt_session_options(const rt_session *s);
int rt_session_ndiag(const rt_session *s);
const char *rt_session_diag(const rt_session *s, int i);

/* --accel auto: the reason for the kind chosen (rt_session_options' accel),
 * "" when the kind was given by name. */
const char *rt_session_accel_reason(const rt_session *s);
/* --precision auto: "float", "camera-relative float" or "double", with the
 * reason; "" when given by name. */
const char *rt_session_precision_reason(const rt_session *s);

/* The -D defines of the program specialised to the scene (what it needs);
 * and of the kernel program for a CPU device that rtcl builds (the generic
 * one, or the specialised one with --kernel specialised or where the generic
 * one does not fit the scene), its full build options and the camera rays a
 * work-item traces (its RT_PACKET). */
const char *rt_session_defines(const rt_session *s);
const char *rt_session_build_options(const rt_session *s);
int rt_session_packet(const rt_session *s);
const char *rt_session_kernel_dir(void);

/* rt --warm-cache: builds the generic programs of the device (--device;
 * float, and double where the device has it) and the buckets (coarse
 * feature classes, rt_kernel_config_buckets) into the binary cache and
 * launches each once, so the driver's first-launch code generation is
 * cached too. Reports each on log. Returns 0, or 1 with a message. */
int rt_warm_cache(const char *device, FILE *log, char *err, size_t errlen);

/* Space-separated names of the kernel's buffer arguments, in order; each is
 * available from rt_session_buffer. The kernel's remaining arguments are
 * (int first_pixel, int npixels, int sample_first, int sample_count,
 * long4 *out (fixed-point sample sums), uint *stats). */
const char *rt_session_kernel_buffers(void);
int rt_session_buffer(const rt_session *s, const char *name, const void **data, size_t *bytes);

/* Renders into rgb (width*height*3 floats, row 0 on top) on the device chosen
 * by --device, opened at the session's first render and kept; the program is
 * chosen each render as --kernel says (host/api/choice.c), and the programs
 * built are kept on the device, keyed by their build options, so a render
 * with an unchanged configuration builds and loads nothing (with or without
 * the binary cache; stats program_kept, program_builds). `stop`, if non-NULL,
 * is polled between launches (Ctrl-C). Returns 0, or 1 with a message
 * (device or render error; the device is then opened afresh next time). */
int rt_session_render(rt_session *s, float *rgb, rt_progress_fn progress, void *user,
                      volatile sig_atomic_t *stop, rt_render_stats *stats, char *err, size_t errlen);

/* As rt_session_render, and with moments (--target-error, or any of the
 * two images asked for): each pixel's estimated standard error and its
 * samples into error_image and sample_image (width*height floats each;
 * either may be NULL). */
int rt_session_render_ex(rt_session *s, float *rgb, float *error_image, float *sample_image, rt_progress_fn progress,
                         void *user, volatile sig_atomic_t *stop, rt_render_stats *stats, char *err, size_t errlen);

/* Adaptive sampling of the session: target error (0: uniform), samples a
 * round, the minimum rounds, and whether the kernel writes moments
 * (kernels/layout.h RT_FRAME_MOMENTS); Python's renderer runs the same rounds. */
void rt_session_adaptive(const rt_session *s, double *target_error, int *round, int *min_rounds, int *moments);

/* Adaptive sampling's schedule (host/cl/launch.h): samples after rounds
 * 0 .. r (2, 4, 6, 8, 12, 16, 24, 32, ...). */
long rt_adaptive_count(int r);

/* rt_pixel_error (host/cl/launch.h): a pixel's error from its moments. */
double rt_pixel_error(const int64_t *moments, long n);

void rt_session_image_size(const rt_session *s, int *w, int *h);

/* Camera samples per pixel: max(1,j) * max(1,f) (f only with #focal_blur). */
int rt_session_samples(const rt_session *s);

/* Fixed point of the kernels' sample sums: units of 2^-rt_fix_bits(n)
 * (32 up to 1024 samples a pixel), each sample clamped to 2^(62-bits) / n. */
int rt_fix_bits(int nsamples);
/* Pixel value from a kernel's fixed-point sample sum: sum * 2^-bits / nsamples. */
float rt_fix_mean(int64_t sum, int nsamples);
/* rt_fix_mean of sum[0 .. n) into out[0 .. n). */
void rt_fix_means(const int64_t *sum, long n, int nsamples, float *out);

/* Pixels per launch used by rt_session_render; 0 = adaptive (the default). */
void rt_session_set_tile(rt_session *s, int pixels);

/* Launch order (kernels/render.cl): by default a launch's pixels are runs of
 * RT_RUN, strips of 128 x 4 pixels in 4 x 4 tiles, spread over the image, so
 * launch costs are even; row-major order (for the interactive view, which
 * draws the finished rows) with on = 1. rt_launch_stride gives the default
 * order's run stride for a width x height image (0 names row-major order),
 * rt_launch_count the launch indices of a render in order stride, and
 * rt_launch_pixel the pixel (y * width + x) of launch index q (-1 outside
 * the image). */
void rt_session_set_row_order(rt_session *s, int on);
/* Interactive use (the view): the scene is rendered again and again, so
 * --kernel auto's cost model counts on more renders to come (host/api/
 * choice.h RT_INTERACTIVE_RENDERS): the generic program renders at once and,
 * where that pays, the specialised one is built on a thread and takes over
 * when ready; the next renders find it cached. */
void rt_session_set_interactive(rt_session *s, int on);
long rt_launch_stride(long width, long height);
long rt_launch_count(long width, long height, long stride);
long rt_launch_pixel(long q, long width, long height, long stride);
/* A launch of launch indices [first, first + n) writes its counters
 * (kernels/layout.h RT_STAT_*) as this many rows, one a block of packet
 * indices (the kernel's RT_PACKET: first / packet is row 0). */
long rt_stats_rows(long first, long n, int packet);

/* The camera renders use (the scene's, or the one set): eye, direction, up
 * as given and the half-height angle in degrees. */
void rt_session_camera(const rt_session *s, double eye[3], double dir[3], double up[3], double *half_angle);

/* Replaces the scene's camera (interactive mode, Python): eye, viewing direction, up
 * and half-height angle in degrees, made orthonormal as the parser does for
 * #camera. Returns 0, or -1 if dir or up is zero or they are parallel. */
int rt_session_set_camera(rt_session *s, const double eye[3], const double dir[3], const double up[3],
                          double half_angle);

#endif
