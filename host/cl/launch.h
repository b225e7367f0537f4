/* The launch scheduler: traces a render's pixels in launches of tiles and
 * sample passes on a built program, adding up the kernel's fixed-point
 * sums. Also the launch order and the fixed point they share with the
 * kernels (kernels/render.cl). */
#ifndef RT_CL_LAUNCH_H
#define RT_CL_LAUNCH_H

#include <signal.h>
#include <stdint.h>

#include "cl/cl.h"

/* A kernel buffer argument: its bytes (copied to the device). */
typedef struct rt_launch_buffer {
    const char *name;
    const void *data;
    size_t bytes;
} rt_launch_buffer;

typedef void (*rt_launch_progress_fn)(void *user, long done, long total, double elapsed, double rays);

typedef struct rt_launch_config {
    const rt_launch_buffer *bufs; /* the kernel's buffer arguments, in order */
    int nbufs;
    long width, height;
    int nsamples;  /* camera samples a pixel */
    int tile;      /* > 0: one launch a tile of this many indices, every sample */
    int row_order; /* launch in row-major order */
    rt_launch_progress_fn progress;
    void *user;
    volatile sig_atomic_t *stop; /* polled between launches */
    /* the kernel writes moments (kernels/layout.h RT_FRAME_MOMENTS): each
     * pixel's error and samples are known, into these when non-NULL */
    int moments;
    float *error_image, *sample_image; /* width * height each */
    /* adaptive sampling (round > 0; implies moments): rounds of the
     * schedule (rt_adaptive_count) up to nsamples; a pixel stops after min_rounds rounds once its
     * error (rt_adaptive_error) is at most target_error */
    int round, min_rounds;
    double target_error;
    /* After each finished launch (launches so far, the seconds the rest of
     * the render would take at that launch's rate): may hand back another
     * program, rendering the same image, to launch from then on (--kernel
     * auto, host/api/choice.c); NULL keeps the one there is. */
    rt_cl_program *(*on_launch)(void *choice, int launches, double remaining);
    void *choice;
} rt_launch_config;

typedef struct rt_launch_stats {
    double rays, shadow_rays, camera_rays, node_visits, prim_tests;
    unsigned max_node_visits, max_prim_tests;
    double stack_overflows, loop_limits;
    double render_seconds, render_cpu_seconds;
    int launches, tiles, interrupted;
    double max_launch_seconds, max_launch_samples;
    /* with moments: the mean and largest estimated error (pixels of >= 2
     * samples) and samples a pixel */
    double error_mean, error_max, samples_mean;
    int samples_max;
} rt_launch_stats;

/* Renders into rgb (width * height * 3 floats; a pixel stays black until
 * its tile is done) with prog (a work-item traces prog->config.packet
 * launch indices). Returns 0, or 1 with a message. */
int rt_launch_render(rt_cl *cl, rt_cl_program *prog, const rt_launch_config *cfg, float *rgb, rt_launch_stats *st,
                     char *err, size_t errlen);

/* A pixel's standard error of the mean from its RT_OUT_MOMENTS results
 * over n samples: the largest channel's, in units of radiance clamped to
 * [0,1]; +inf when n < 2. */
double rt_pixel_error(const int64_t *moments, long n);

/* Adaptive sampling's schedule: the samples a pixel has after rounds
 * 0 .. r (2, 4, 8, 12, ..., 32, 40, ...), and the whole rounds in n samples. */
long rt_adaptive_count(int r);
/* The size of the round that starts at n samples. */
long rt_adaptive_round_size(long n);
int rt_adaptive_rounds(long n);
/* A multiple of every round's size up to RT_MAX_SAMPLES' (the round sums'
 * weights, launch.c round_spread). */
#define RT_ADAPTIVE_K (1L << 12)

/* An adaptive render's estimate of a pixel's error after its n samples
 * (whole rounds): the standard error of its mean from the spread of its
 * round means (moments' sums, and rq: each channel's sum of squared round
 * sums, each weighted by RT_ADAPTIVE_K over its round's size), or, if
 * larger, the standard error n samples would have at the per-sample
 * variance `pool` of its neighbourhood (launch.c neighbourhood_pool);
 * +inf below two rounds. */
double rt_adaptive_error(const int64_t *moments, const int64_t *rq, long n, double pool);

/* The factor (<= 1) an adaptive render's error image scales its pixels'
 * own estimates by: the ratio of the largest-scale spread to the rounds'
 * over the image (launch.c); half: each pixel's sums at the largest power
 * of two below its count. */
double rt_adaptive_calibration(const int64_t *img, const int64_t *rq, const int64_t *half, const int *count,
                               long total);

/* One launch of no pixels with the render's work-group size and nbufs
 * dummy buffer arguments: the kernel returns at once, but the driver
 * generates its code (PoCL does at a program's first launch; rt
 * --warm-cache). Returns 0, or 1 with a message. */
int rt_launch_warm(rt_cl *cl, const rt_cl_program *prog, int nbufs, char *err, size_t errlen);

/* The launch order (kernels/render.cl; declared for users in api/rt.h). */
long rt_launch_stride(long width, long height);
long rt_launch_count(long width, long height, long stride);
long rt_launch_pixel(long q, long width, long height, long stride);
long rt_stats_rows(long first, long n, int packet);

/* The kernels' fixed point (api/rt.h). */
int rt_fix_bits(int nsamples);
float rt_fix_mean(int64_t sum, int nsamples);
void rt_fix_means(const int64_t *sum, long n, int nsamples, float *out);

#endif
