#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cl/launch.h"
#include "util/clock.h"
#include "layout.h"

/* Launch sizing (rt_launch_render): a launch traces a tile of pixels for a
 * range of their samples. It aims at RT_TARGET_LAUNCH_S seconds, so
 * progress stays live, Ctrl-C answers fast and no kernel runs long enough to
 * trip a GPU watchdog. The first launch traces RT_FIRST_LAUNCH pixel-samples;
 * each next one is sized from the seconds per pixel-sample just measured,
 * growing at most 2x. That estimate holds because a launch's pixels are runs
 * spread evenly over the image (the launch order, kernels/render.cl), so
 * every launch sees the image's mix of sky and costly geometry; and because
 * a tile too costly for one launch is split into sample passes, one tile
 * of RT_GRAIN pixels at one sample a pixel is the smallest launch. */
#define RT_MAX_TILE (1 << 16)
#define RT_FIRST_LAUNCH 4096
/* A tile has at least this many pixels while the budget allows one sample
 * of each: costly pixels get sample passes over a wider tile rather than a
 * narrow tile of every sample, so a launch has enough work-groups to keep
 * every core of the device busy to its end. */
#define RT_MIN_TILE 1024
#define RT_TARGET_LAUNCH_S 0.25
/* Tiles are multiples of RT_GRAIN launch indices: one camera-ray packet
 * (kernels/render.cl), however long the runs of the launch order are. */
#define RT_GRAIN RT_GRAIN_LEN
/* Pixels a work-group: one packet on a CPU device (a work-item a packet,
 * kernels/render.cl), 16 work-items of a pixel each on a GPU. A CPU device
 * runs a work-group on one core, so small groups keep the cores busy to the
 * end of a launch; with 64 pixels (8 packets of costly pixels) a core often
 * sat idle while the other finished the launch's last group. */
#define RT_LOCAL_SIZE 16

#define RT_LAUNCH_MAX_BUFS 32

static long gcd_long(long a, long b)
{
    while (b) {
        long t = a % b;
        a = b;
        b = t;
    }
    return a;
}

/* Strips of the launch order (kernels/render.cl) in a width x height image. */
static long launch_strips(long width, long height)
{
    return ((width + RT_STRIP_W - 1) / RT_STRIP_W) * ((height + RT_STRIP_H - 1) / RT_STRIP_H);
}

/* The launch order's run stride (kernels/render.cl): the integer nearest
 * nstrips / golden ratio that is coprime to nstrips, so q -> q * stride mod
 * nstrips is a permutation and consecutive runs land far apart, evenly (the
 * golden ratio's multiples mod 1 are the most even sequence there is). */
long rt_launch_stride(long width, long height)
{
    long nruns = launch_strips(width, height);
    if (nruns <= 2) return 1;
    long st = (long)floor(0.6180339887498949 * (double)nruns + 0.5);
    while (gcd_long(st, nruns) != 1) st++;
    return st;
}

long rt_launch_count(long width, long height, long stride)
{
    return stride == 0 ? width * height : launch_strips(width, height) * RT_RUN;
}

/* The corner of the strip that launch index q's run covers (stride >= 1). */
static void run_corner(long q, long width, long height, long stride, long *x0, long *y0)
{
    long sw = (width + RT_STRIP_W - 1) / RT_STRIP_W;
    long seg = (q / RT_RUN) * stride % launch_strips(width, height);
    *x0 = seg % sw * RT_STRIP_W, *y0 = seg / sw * RT_STRIP_H;
}

long rt_launch_pixel(long q, long width, long height, long stride)
{
    long x, y;
    if (stride == 0) {
        x = q % width, y = q / width;
    } else {
        run_corner(q, width, height, stride, &x, &y);
        x += RT_RUN_X(q % RT_RUN), y += RT_RUN_Y(q % RT_RUN);
    }
    return x < width && y < height && q >= 0 ? y * width + x : -1;
}

long rt_stats_rows(long first, long n, int packet)
{
    if (packet < 1) packet = 1;
    return n > 0 ? (first + n - 1) / packet - first / packet + 1 : 0;
}

/* The fixed-point unit of a render of nsamples samples a pixel is
 * 2^-rt_fix_bits(nsamples) (kernels/render.cl fix_bits). */
int rt_fix_bits(int nsamples)
{
    int lg = 0;
    while (lg < 31 && (1 << lg) < nsamples) lg++;
    return lg > 10 ? 42 - lg : 32;
}

/* The pixel value from a fixed-point sample sum (kernels/render.cl). Python
 * (rtcl) does the very same two double operations. */
float rt_fix_mean(int64_t sum, int nsamples)
{
    return (float)(ldexp((double)sum, -rt_fix_bits(nsamples)) / (double)nsamples);
}

/* rt_fix_mean of n sums, by unit = 2^-rt_fix_bits(nsamples) and ns = nsamples:
 * the same two operations. With a power-of-two sample count the division is
 * by a power of two too, so one multiplication by unit / ns gives the same
 * bits (no rounding either way), at a fraction of a division's cost. */
static inline void fix_means(const int64_t *sum, long n, double unit, int nsamples, float *out)
{
    double ns = (double)nsamples;
    if ((nsamples & (nsamples - 1)) == 0) {
        double scale = unit / ns;
        for (long i = 0; i < n; i++) out[i] = (float)((double)sum[i] * scale);
        return;
    }
    for (long i = 0; i < n; i++) out[i] = (float)((double)sum[i] * unit / ns);
}

void rt_fix_means(const int64_t *sum, long n, int nsamples, float *out)
{
    fix_means(sum, n, ldexp(1.0, -rt_fix_bits(nsamples)), nsamples, out);
}

/* Two launches are in flight at once (double buffering): while the device
 * traces one, the host adds up the one before, so the device never waits
 * for the host. Each slot has its own output buffers, allocated in host
 * memory and mapped to read them (no copy on a CPU device); a slot is
 * unmapped before its next launch is enqueued. */
typedef struct launch_state {
    cl_mem bufs[RT_LAUNCH_MAX_BUFS];
    cl_mem out[2], stats[2];
    cl_event done[2]; /* the slot's map of its stats, the last of its launch */
    const cl_long *host_out[2]; /* the slot's maps while it is being added up */
    const cl_uint *host_stats[2];
    cl_long *acc; /* a tile's sums over its sample passes */
    cl_mem active; /* adaptive sampling: a byte a pixel, 0 once it has stopped */
    cl_mem grains; /* adaptive sampling: the round's grains with a pixel still sampling */
} launch_state;

/* One launch: launch indices [first, first + n) (a tile), samples [sf, sf + k). */
typedef struct launch_job {
    long first, n;
    int sf, k;
    int packet; /* of the program that ran it */
    double enqueued;
} launch_job;

static void release(launch_state *L, cl_command_queue q)
{
    if (q) clFinish(q); /* nothing in flight uses what is freed */
    for (int i = 0; i < 2; i++) {
        if (q && L->host_out[i]) clEnqueueUnmapMemObject(q, L->out[i], (void *)L->host_out[i], 0, NULL, NULL);
        if (q && L->host_stats[i]) clEnqueueUnmapMemObject(q, L->stats[i], (void *)L->host_stats[i], 0, NULL, NULL);
    }
    if (q) clFinish(q);
    for (int i = 0; i < RT_LAUNCH_MAX_BUFS; i++)
        if (L->bufs[i]) clReleaseMemObject(L->bufs[i]);
    for (int i = 0; i < 2; i++) {
        if (L->out[i]) clReleaseMemObject(L->out[i]);
        if (L->stats[i]) clReleaseMemObject(L->stats[i]);
        if (L->done[i]) clReleaseEvent(L->done[i]);
    }
    if (L->active) clReleaseMemObject(L->active);
    if (L->grains) clReleaseMemObject(L->grains);
    free(L->acc);
}

/* Maps the results of the launch in slot b (n launch indices from first),
 * after it in the queue; L->done[b] completes when both are readable. */
static cl_int map_results(launch_state *L, cl_command_queue q, int b, long first, long n, int packet, int ch)
{
    cl_int e;
    void *o = clEnqueueMapBuffer(q, L->out[b], CL_FALSE, CL_MAP_READ, 0, sizeof(cl_long) * (size_t)ch * (size_t)n, 0, NULL,
                                 NULL, &e);
    if (e != CL_SUCCESS) return e;
    L->host_out[b] = o;
    size_t rows = (size_t)rt_stats_rows(first, n, packet);
    void *st = clEnqueueMapBuffer(q, L->stats[b], CL_FALSE, CL_MAP_READ, 0, sizeof(cl_uint) * RT_STATS_PER_ROW * rows,
                                  0, NULL, &L->done[b], &e);
    if (e != CL_SUCCESS) return e;
    L->host_stats[b] = st;
    return CL_SUCCESS;
}

static cl_int unmap_results(launch_state *L, cl_command_queue q, int b)
{
    cl_int e = clEnqueueUnmapMemObject(q, L->out[b], (void *)L->host_out[b], 0, NULL, NULL);
    L->host_out[b] = NULL;
    cl_int e2 = clEnqueueUnmapMemObject(q, L->stats[b], (void *)L->host_stats[b], 0, NULL, NULL);
    L->host_stats[b] = NULL;
    return e != CL_SUCCESS ? e : e2;
}

/* Test hook (tests/test_hardening.py): RT_TEST_FAULT=launch makes every
 * launch fail as a device out of resources does. */
static cl_int launch_fault(void)
{
    const char *f = getenv("RT_TEST_FAULT");
    return f && strcmp(f, "launch") == 0 ? CL_OUT_OF_RESOURCES : CL_SUCCESS;
}

/* The kernel arguments that stay for a render: the scene buffers, the launch
 * order, the active pixels (NULL: all) and the grain list (NULL: none). */
static cl_int set_fixed_args(const rt_cl_program *p, const launch_state *L, int nbufs, cl_int stride)
{
    cl_int e = CL_SUCCESS;
    for (int i = 0; i < nbufs && e == CL_SUCCESS; i++)
        e = clSetKernelArg(p->kernel, (cl_uint)i, sizeof(cl_mem), &L->bufs[i]);
    if (e == CL_SUCCESS) e = clSetKernelArg(p->kernel, (cl_uint)nbufs + 4, sizeof stride, &stride);
    if (e == CL_SUCCESS)
        e = clSetKernelArg(p->kernel, (cl_uint)nbufs + 7, sizeof(cl_mem), L->active ? &L->active : NULL);
    return e != CL_SUCCESS ? e
                           : clSetKernelArg(p->kernel, (cl_uint)nbufs + 8, sizeof(cl_mem), L->grains ? &L->grains : NULL);
}

#define CL_CHECK(call, what)                                                                                     \
    do {                                                                                                         \
        cl_int e_ = (call);                                                                                      \
        if (e_ != CL_SUCCESS) {                                                                                  \
            snprintf(err, errlen, "%s failed: %s", what, rt_cl_error_name(e_));                                 \
            goto fail;                                                                                           \
        }                                                                                                        \
    } while (0)

/* The standard error of the mean of a pixel's n samples from its moments
 * (kernels/layout.h RT_FRAME_MOMENTS: m[3..5] sums of q, m[6..8] of q * q),
 * the largest of its three channels, in units of radiance clamped to [0,1].
 * n * S2 - S1^2 is exact in int64 (n <= 4096, q <= 2^16); the double
 * operations after it are those of python/rtcl/renderer.py pixel_error, so
 * both stop the same pixels. +inf below two samples (no estimate). */
double rt_pixel_error(const int64_t *m, long n)
{
    if (n < 2) return HUGE_VAL;
    double worst = 0, nn = (double)n * (double)n * (double)(n - 1);
    for (int c = 0; c < 3; c++) {
        int64_t s1 = m[3 + c], v = (int64_t)n * m[6 + c] - s1 * s1;
        double e = sqrt((double)(v > 0 ? v : 0) / nn) / (double)(1 << RT_MOMENT_BITS);
        if (e > worst) worst = e;
    }
    return worst;
}

/* Adaptive sampling's estimate works on whole rounds: a round's samples are
 * an aligned block of a stratified sequence, so its sum X_r is one
 * replicate, while the samples within it are not independent (stratified:
 * their spread overstates the error). With R rounds of k_r samples (n in
 * all, S the sum), the per-sample variance is estimated from the spread of
 * the round means, sum_r k_r (X_r / k_r - S / n)^2 / (R - 1), and the
 * mean's standard error is its square root over n. In integers (q units,
 * 2^-RT_MOMENT_BITS): rq = sum_r X_r^2 (K / k_r), K = RT_ADAPTIVE_K, and
 * V = n sum_r X_r^2 / k_r - S^2 = (rq / (K / k)) (n / k) - S^2 with k the
 * last (largest) round's size, which divides n: exact in int64
 * (V <= n^2 2^32 <= 2^56), and the error is sqrt(V / ((R - 1) n^2)). */
static int64_t round_spread(const int64_t *rq, const int64_t *s, long n, int c)
{
    long k = rt_adaptive_round_size(n - 1); /* the round that ended at n (n a count of the schedule) */
    int64_t v = rq[c] / (RT_ADAPTIVE_K / k) * (n / k) - s[c] * s[c];
    return v > 0 ? v : 0;
}

/* After the minimum rounds R0 (every pixel has them, n0 samples: what is
 * computed here does not depend on any split of the image):
 * - the floor: the per-sample variance pooled over the pixel's 3 x 3
 *   neighbourhood (clipped at the image's border), the largest channel's.
 *   A pixel's own few rounds can miss a rare event (a shadow ray that
 *   seldom hits) and read an error of 0; its neighbours' seldom all do.
 * - the gate: n stratified samples can all miss a sliver of about 1/n of
 *   the pixel (a horizon, a thin line) of a neighbour's colour, while every
 *   spread reads 0: an error of up to C / n, C the largest difference of a
 *   neighbour's mean from the pixel's (any channel). The pixel takes at
 *   least the rounds that make C / n at most the target (act: 1 + those
 *   rounds; 1 + R0 where the neighbours agree).
 * Sums exact in int64; the double operations after them are those of
 * python/rtcl/renderer.py neighbourhood_pool. */
static void neighbourhood_pool(const int64_t *img, const int64_t *rq, long W, long H, long r0, double target,
                               double *pool, unsigned char *act, int64_t *rows)
{
    long n0 = rt_adaptive_count((int)r0 - 1);
    double rr = (double)n0 * (double)(r0 - 1);
    double gate = target * (double)n0 * (double)(1 << RT_MOMENT_BITS);
    /* rows: each pixel's spreads (3 channels) for rows y - 1 .. y + 1, row
     * yy in band yy % 3, computed once a row, not once a neighbour */
    for (long y = -1; y < H; y++) {
        for (long yy = y < 0 ? 0 : y + 1; yy <= y + 1 && yy < H; yy++) /* row 0 at the start, then row y + 1 */
            for (long x = 0; x < W; x++) {
                size_t q = (size_t)(yy * W + x);
                for (int c = 0; c < 3; c++)
                    rows[3 * (yy % 3 * W + x) + c] = round_spread(rq + 3 * q, img + RT_OUT_MOMENTS * q + 3, n0, c);
            }
        if (y < 0) continue;
        for (long x = 0; x < W; x++) {
            int64_t v[3] = {0, 0, 0}, contrast = 0;
            const int64_t *sp = img + RT_OUT_MOMENTS * (size_t)(y * W + x) + 3;
            long k = 0;
            for (long yy = y > 0 ? y - 1 : 0; yy <= y + 1 && yy < H; yy++)
                for (long xx = x > 0 ? x - 1 : 0; xx <= x + 1 && xx < W; xx++, k++) {
                    size_t q = (size_t)(yy * W + xx);
                    const int64_t *sq = img + RT_OUT_MOMENTS * q + 3;
                    for (int c = 0; c < 3; c++) {
                        v[c] += rows[3 * (yy % 3 * W + xx) + c];
                        int64_t d = sq[c] > sp[c] ? sq[c] - sp[c] : sp[c] - sq[c];
                        if (d > contrast) contrast = d;
                    }
                }
            double worst = 0;
            for (int c = 0; c < 3; c++) {
                double e = (double)v[c] / ((double)k * rr);
                if (e > worst) worst = e;
            }
            pool[y * W + x] = worst;
            if (!act[y * W + x]) continue;
            int r = (int)r0; /* the rounds the pixel takes at least: C / n <= target */
            for (long c = n0; r < 250 && (double)contrast > gate * (double)c; c += rt_adaptive_round_size(c)) r++;
            act[y * W + x] = (unsigned char)(1 + r);
        }
    }
}

double rt_adaptive_error(const int64_t *m, const int64_t *rq, long n, double pool)
{
    long rounds = rt_adaptive_rounds(n);
    if (rounds < 2) return HUGE_VAL;
    double d = (double)(rounds - 1) * (double)n * (double)n, unit = (double)(1 << RT_MOMENT_BITS);
    double worst = sqrt(pool / (double)n) / unit;
    for (int c = 0; c < 3; c++) {
        double e = sqrt((double)round_spread(rq, m + 3, n, c) / d) / unit;
        if (e > worst) worst = e;
    }
    return worst;
}

/* The error image's calibration: the rounds of one sequence are stratified
 * against each other, so the spread of round means overstates the error of
 * their mean, by a factor that depends on the integrand (none for
 * independent noise, about (n / k)^0.25 for an edge). The two parts of a
 * pixel's samples split at the largest power of two a below its count n,
 * the first a and the other b = n - a (each an aligned block, their sums
 * S_A and S_B), compare at the largest scale instead: the mean's variance
 * estimated as D^2 / (a b n^2), D = S_A b - S_B a (with one degree of
 * freedom a pixel, but stratified only within each part: for an edge 1.35x
 * the true error, not (n / k)^0.25). Over the image's pixels of two rounds
 * or more, the ratio of those variances' sum to the round estimates' (all
 * channels), at most 1, scales every pixel's variance: the RMS of the error
 * image becomes the largest-scale estimate's, while each pixel keeps its
 * round estimate's many degrees of freedom. Summed in the pixels' order;
 * python/rtcl/renderer.py adaptive_calibration makes the same operations. */
double rt_adaptive_calibration(const int64_t *img, const int64_t *rq, const int64_t *half, const int *count, long total)
{
    double by_rounds = 0, by_parts = 0;
    for (long p = 0; p < total; p++) {
        long n = count[p], rounds = rt_adaptive_rounds(n), a = 1;
        if (rounds < 2) continue;
        while (2 * a < n) a *= 2;
        long b = n - a;
        const int64_t *s = img + (size_t)RT_OUT_MOMENTS * (size_t)p + 3;
        double nn = (double)(rounds - 1) * (double)n * (double)n;
        for (int c = 0; c < 3; c++) {
            int64_t s_a = half[3 * p + c], s_b = s[c] - s_a;
            double d = (double)(s_a * b - s_b * a);
            by_rounds += (double)round_spread(rq + 3 * p, s, n, c) / nn;
            by_parts += d * d / ((double)a * (double)b * (double)n * (double)n);
        }
    }
    return by_rounds > 0 && by_parts < by_rounds ? sqrt(by_parts / by_rounds) : 1.0;
}

/* The render in progress: the device's buffers and the sizes of launches. */
typedef struct render_run {
    rt_cl *cl;
    rt_cl_program *prog;
    const rt_launch_config *cfg;
    rt_launch_stats *stats;
    launch_state L;
    float *rgb;
    long W, H, total, stride, nq, cap;
    long nv;              /* the launch indices a pass covers: nq, or an adaptive round's grains' */
    int32_t *grains;      /* adaptive: the round's grains still sampling (first launch index each), ng of them */
    int packet, nbuf, ch; /* ch: int64 a launch index, 3 or RT_OUT_MOMENTS */
    int take_over;        /* cfg->on_launch put another program in *prog: from the next launch */
    double ps_done;       /* pixel-samples traced (the cost model's estimate) */
    int fixed;
    double budget, budget_cap, t0, last_done;
    long pixels_done;
    /* moments (adaptive sampling, error image): each pixel's sums and samples */
    int64_t *img;
    int *count;
    unsigned char *act;  /* adaptive: the pixels still sampling */
    long *act_before;    /* adaptive: active pixels among launch indices < q */
    int64_t *rq, *prev;  /* adaptive: each pixel's sum of squared round sums, and its sums before the round */
    int64_t *half;       /* adaptive: its sums at the largest power of two below its count (calibration) */
    double *pool;        /* adaptive: neighbourhood_pool, from the minimum rounds on */
    int64_t *rows;       /* adaptive: neighbourhood_pool's three rows of spreads */
    int32_t *pix;        /* adaptive: each launch index's pixel (rt_launch_pixel), made once, read every round */
} render_run;

/* Active pixels among launch indices [first, first + n) (all without a mask). */
static long active_in(const render_run *R, long first, long n)
{
    return R->act_before ? R->act_before[first + n] - R->act_before[first] : n;
}

/* Launch index q's pixel, or -1 past the image. */
static long pixel_of(const render_run *R, long q)
{
    if (!R->pix) return rt_launch_pixel(q, R->W, R->H, R->stride);
    q = R->grains[q / RT_GRAIN] + q % RT_GRAIN; /* the grain list's entry q */
    return q < R->nq ? R->pix[q] : -1;
}

/* A finished tile's sums a (ch int64 a launch index from first) of samples
 * that make up a whole pixel (uniform renders) or a round of it. */
static void tile_done(render_run *R, const cl_long *a, long first, long n, int k)
{
    if (R->img) { /* into each pixel's sums */
        for (long q = first; q < first + n; q++) {
            long p = pixel_of(R, q);
            if (p < 0 || (R->act && !R->act[p])) continue;
            const cl_long *src = a + (size_t)R->ch * (size_t)(q - first);
            int64_t *dst = R->img + (size_t)RT_OUT_MOMENTS * (size_t)p;
            for (int c = 0; c < RT_OUT_MOMENTS; c++) dst[c] += src[c];
            R->count[p] += k;
            if (!R->act) R->pixels_done++;
        }
        return;
    }
    int nsamples = R->cfg->nsamples;
    double unit = ldexp(1.0, -rt_fix_bits(nsamples)); /* once a tile: the runs below are 4 pixels each */
    long W = R->W, H = R->H, total = R->total, stride = R->stride, q = first, end = first + n;
    float *rgb = R->rgb;
    if (stride == 0 && q < total) { /* row-major: consecutive pixels */
        long len = (end < total ? end : total) - q;
        fix_means(a, 3 * len, unit, nsamples, rgb + 3 * q);
        R->pixels_done += len;
    }
    while (stride != 0 && q < end) { /* a run (a strip) at a time */
        long x0, y0, run_end = (q / RT_RUN + 1) * RT_RUN;
        run_corner(q, W, H, stride, &x0, &y0);
        if (run_end > end) run_end = end;
        for (long len; q < run_end; q += len) { /* a row of a 4 x 4 tile: 4 consecutive pixels */
            long x = x0 + RT_RUN_X(q % RT_RUN), y = y0 + RT_RUN_Y(q % RT_RUN);
            len = 4 - q % 4;
            if (len > run_end - q) len = run_end - q;
            long m = len < W - x ? len : W - x; /* the strip's overhang lies outside the image */
            if (y >= H || m <= 0) continue;
            fix_means(a + 3 * (q - first), 3 * m, unit, nsamples, rgb + 3 * (y * W + x));
            R->pixels_done += m;
        }
    }
}

/* Traces samples [s_lo, s_hi) of every (active) pixel in launches of tiles
 * and sample passes, two in flight. Returns 0, or 1 with a message. */
static int trace_pass(render_run *R, int s_lo, int s_hi, long progress_done, char *err, size_t errlen)
{
    const rt_launch_config *cfg = R->cfg;
    rt_launch_stats *stats = R->stats;
    launch_state *L = &R->L;
    cl_kernel kernel = R->prog->kernel;
    cl_command_queue queue = R->cl->queue;
    int packet = R->packet, NBUF = R->nbuf, ch = R->ch;
    long nq = R->nv, cap = R->cap;
    int ns = s_hi - s_lo; /* samples a pixel in this pass */
    long issue_first = 0, issue_n = 0; /* the tile being issued */
    int issue_sf = s_lo;               /* its next sample pass */
    launch_job job[2];
    int slot = 0, pending = 0; /* job[slot] is the oldest in flight; pending: how many are */
    for (;;) {
        /* keep two launches in flight: plan and enqueue the next one */
        while (pending < 2 && issue_first < nq) {
            if (cfg->stop && *cfg->stop) {
                stats->interrupted = 1; /* what is in flight finishes; an unfinished tile is dropped */
                break;
            }
            if (issue_sf == s_lo) {
                /* a new tile: as many (active) pixels as the budget allows at
                 * every sample, at least RT_MIN_TILE (or what the budget allows
                 * at one sample, at least one run); too costly a tile gets
                 * sample passes. Tiles of finished pixels only are skipped. */
                while (issue_first < nq && active_in(R, issue_first, nq - issue_first) > 0 &&
                       active_in(R, issue_first, RT_GRAIN < nq - issue_first ? RT_GRAIN : nq - issue_first) == 0)
                    issue_first += RT_GRAIN;
                if (issue_first >= nq || active_in(R, issue_first, nq - issue_first) == 0) {
                    issue_first = nq;
                    break;
                }
                double want = R->budget / ns;
                if (want < RT_MIN_TILE) want = R->budget < RT_MIN_TILE ? R->budget : RT_MIN_TILE;
                long want_n = want < RT_GRAIN ? RT_GRAIN : (long)want / RT_GRAIN * RT_GRAIN;
                if (R->fixed) {
                    issue_n = cfg->tile;
                } else if (!R->act_before) {
                    issue_n = want_n;
                } else { /* launch indices holding want_n active pixels, in whole grains */
                    long lo = RT_GRAIN, hi = nq - issue_first;
                    if (hi > cap) hi = cap;
                    while (lo < hi) {
                        long mid = (lo + hi) / 2;
                        if (active_in(R, issue_first, mid) >= want_n) hi = mid; else lo = mid + 1;
                    }
                    issue_n = (lo + RT_GRAIN - 1) / RT_GRAIN * RT_GRAIN;
                }
                if (issue_n > cap) issue_n = cap;
                if (issue_n > nq - issue_first) issue_n = nq - issue_first;
            }
            launch_job *jb = &job[(slot + pending) % 2];
            if (R->take_over) { /* a launch boundary: the same image either way */
                R->take_over = 0;
                CL_CHECK(set_fixed_args(R->prog, L, NBUF, (cl_int)R->stride), "clSetKernelArg");
                kernel = R->prog->kernel;
                packet = R->packet = R->prog->config.packet;
            }
            jb->packet = packet;
            double act = (double)active_in(R, issue_first, issue_n);
            int k = s_hi - issue_sf;
            if (!R->fixed && R->budget / act < k) {
                /* sample passes of at most the budget, the rest split evenly */
                int kmax = R->budget / act < 1 ? 1 : (int)(R->budget / act);
                int passes = (k + kmax - 1) / kmax;
                k = (k + passes - 1) / passes;
            }
            jb->first = issue_first, jb->n = issue_n, jb->sf = issue_sf, jb->k = k;
            issue_sf += k;
            if (issue_sf >= s_hi) issue_first += issue_n, issue_sf = s_lo;
            int b = (slot + pending) % 2;
            cl_int first = (cl_int)jb->first, count = (cl_int)jb->n, csf = jb->sf, ck = jb->k;
            CL_CHECK(clSetKernelArg(kernel, NBUF, sizeof first, &first), "clSetKernelArg");
            CL_CHECK(clSetKernelArg(kernel, NBUF + 1, sizeof count, &count), "clSetKernelArg");
            CL_CHECK(clSetKernelArg(kernel, NBUF + 2, sizeof csf, &csf), "clSetKernelArg");
            CL_CHECK(clSetKernelArg(kernel, NBUF + 3, sizeof ck, &ck), "clSetKernelArg");
            CL_CHECK(clSetKernelArg(kernel, NBUF + 5, sizeof(cl_mem), &L->out[b]), "clSetKernelArg");
            CL_CHECK(clSetKernelArg(kernel, NBUF + 6, sizeof(cl_mem), &L->stats[b]), "clSetKernelArg");
            size_t local = RT_LOCAL_SIZE / packet; /* work-items: a block of packet pixels each */
            size_t items = (size_t)rt_stats_rows(jb->first, jb->n, packet);
            size_t global = (items + local - 1) / local * local;
            cl_int fault = launch_fault();
            CL_CHECK(fault ? fault : clEnqueueNDRangeKernel(queue, kernel, 1, NULL, &global, &local, 0, NULL, NULL),
                     "clEnqueueNDRangeKernel (rt_render)");
            CL_CHECK(map_results(L, queue, b, jb->first, jb->n, jb->packet, ch), "clEnqueueMapBuffer (results)");
            CL_CHECK(clFlush(queue), "clFlush");
            jb->enqueued = rt_now();
            pending++;
        }
        if (pending == 0) break;
        /* the oldest launch: wait for it, then add it up while the next one runs */
        launch_job *jb = &job[slot];
        CL_CHECK(clWaitForEvents(1, &L->done[slot]), "clWaitForEvents (rt_render)");
        clReleaseEvent(L->done[slot]);
        L->done[slot] = NULL;
        double t = rt_now();
        double dt = t - (jb->enqueued > R->last_done ? jb->enqueued : R->last_done); /* the device's time on it */
        R->last_done = t;
        long n = jb->n;
        const cl_long *o = L->host_out[slot];
        int whole = jb->sf == s_lo && jb->k >= ns; /* every sample of the tile in this one launch */
        if (!whole) {
            if (jb->sf == s_lo) memset(L->acc, 0, sizeof(cl_long) * (size_t)ch * (size_t)n);
            for (long i = 0; i < ch * n; i++) L->acc[i] += o[i];
        }
        /* the counters: integer sums and maxima of each, a row at a time (a
         * loop the compiler vectorises; it runs while the device traces) */
        uint64_t sum[RT_STATS_PER_ROW] = {0};
        cl_uint most[RT_STATS_PER_ROW] = {0};
        const cl_uint *r = L->host_stats[slot];
        long rows = rt_stats_rows(jb->first, n, jb->packet);
        for (long i = 0; i < rows; i++, r += RT_STATS_PER_ROW)
            for (int c = 0; c < RT_STATS_PER_ROW; c++) {
                sum[c] += r[c];
                most[c] = r[c] > most[c] ? r[c] : most[c];
            }
        stats->rays += (double)sum[RT_STAT_RAYS];
        stats->shadow_rays += (double)sum[RT_STAT_SHADOW_RAYS];
        stats->node_visits += (double)sum[RT_STAT_NODE_VISITS];
        stats->prim_tests += (double)sum[RT_STAT_PRIM_TESTS];
        if (most[RT_STAT_MAX_NODE_VISITS] > stats->max_node_visits) stats->max_node_visits = most[RT_STAT_MAX_NODE_VISITS];
        if (most[RT_STAT_MAX_PRIM_TESTS] > stats->max_prim_tests) stats->max_prim_tests = most[RT_STAT_MAX_PRIM_TESTS];
        stats->stack_overflows += (double)sum[RT_STAT_STACK_OVERFLOW];
        stats->loop_limits += (double)sum[RT_STAT_LOOP_LIMIT];
        stats->launches++;
        if (dt > stats->max_launch_seconds) stats->max_launch_seconds = dt;
        double traced = (double)active_in(R, jb->first, n) * jb->k;
        if (traced > stats->max_launch_samples) stats->max_launch_samples = traced;
        R->ps_done += traced;
        if (cfg->on_launch && traced > 0) {
            double left = (double)R->nq * cfg->nsamples - R->ps_done;
            if (cfg->on_launch(cfg->choice, stats->launches, left > 0 ? left * dt / traced : 0)) R->take_over = 1;
        }
        if (!R->fixed && dt > 0 && traced > 0) { /* later launches: at the target, the budget growing at most 2x */
            double want = traced * RT_TARGET_LAUNCH_S / dt;
            R->budget = want > 2 * R->budget ? 2 * R->budget : want;
            if (R->budget > R->budget_cap) R->budget = R->budget_cap;
            if (R->budget > (double)cap * cfg->nsamples) R->budget = (double)cap * cfg->nsamples; /* the most a launch can take */
        }
        if (jb->sf + jb->k >= s_hi) { /* the tile is done */
            tile_done(R, whole ? o : L->acc, jb->first, n, ns);
            stats->tiles++;
        }
        CL_CHECK(unmap_results(L, queue, slot), "clEnqueueUnmapMemObject (results)");
        slot ^= 1;
        pending--;
        if (cfg->progress)
            cfg->progress(cfg->user, R->act ? progress_done : R->pixels_done, R->total, rt_now() - R->t0, stats->rays);
    }
    if (issue_first < nq && cfg->stop && *cfg->stop) stats->interrupted = 1;
    return 0;
fail:
    return 1;
}

/* Adaptive sampling: rounds of the schedule (rt_adaptive_count); after each, a pixel with
 * at least cfg->min_rounds rounds stops when its error is at most the
 * target, or at the cap. A pixel's decision reads its own sums only, after
 * whole rounds, so the image is the same whatever the tiles and launches. */
static int adaptive(render_run *R, char *err, size_t errlen)
{
    const rt_launch_config *cfg = R->cfg;
    long stopped = 0;
    for (int r = 0, lo = 0, hi; lo < cfg->nsamples && !R->stats->interrupted; r++, lo = hi) {
        hi = rt_adaptive_count(r) < cfg->nsamples ? (int)rt_adaptive_count(r) : cfg->nsamples;
        int64_t w = RT_ADAPTIVE_K / rt_adaptive_round_size(lo); /* rq's weight of this round's squared sums */
        /* the grains with a pixel still sampling: the round's launches cover
         * those only (a finished grain's work-items would cost a launch as
         * much as the round's samples once few pixels go on) */
        long ng = 0;
        for (long g = 0; g < R->nq; g += RT_GRAIN) {
            int on = 0;
            for (long q = g; q < g + RT_GRAIN && q < R->nq && !on; q++) on = R->pix[q] >= 0 && R->act[R->pix[q]];
            if (on) R->grains[ng++] = (int32_t)g;
        }
        R->nv = ng * RT_GRAIN;
        R->act_before[0] = 0;
        for (long q = 0; q < R->nv; q++) {
            long p = pixel_of(R, q);
            R->act_before[q + 1] = R->act_before[q] + (p >= 0 && R->act[p]);
        }
        if (ng == 0) break;
        cl_int e = clEnqueueWriteBuffer(R->cl->queue, R->L.active, CL_TRUE, 0, (size_t)R->total, R->act, 0, NULL, NULL);
        if (e == CL_SUCCESS)
            e = clEnqueueWriteBuffer(R->cl->queue, R->L.grains, CL_TRUE, 0, sizeof(int32_t) * (size_t)ng, R->grains, 0,
                                     NULL, NULL);
        if (e != CL_SUCCESS) {
            snprintf(err, errlen, "clEnqueueWriteBuffer (active pixels, grains) failed: %s", rt_cl_error_name(e));
            return 1;
        }
        if (trace_pass(R, lo, hi, stopped, err, errlen)) return 1;
        /* this round's sums; a tile adds a whole round to its pixels or nothing,
         * so after an interrupt (--partial) a pixel's rounds still match its count */
        for (long p = 0; p < R->total; p++) {
            if (!R->act[p]) continue;
            const int64_t *m = R->img + (size_t)RT_OUT_MOMENTS * (size_t)p;
            for (int c = 0; c < 3; c++) {
                int64_t x = m[3 + c] - R->prev[3 * p + c];
                if (!(lo & (lo - 1))) R->half[3 * p + c] = R->prev[3 * p + c]; /* lo a power of two (or 0) */
                R->rq[3 * p + c] += x * x * w, R->prev[3 * p + c] = m[3 + c];
            }
        }
        if (R->stats->interrupted) break;
        if (r + 1 == cfg->min_rounds)
            neighbourhood_pool(R->img, R->rq, R->W, R->H, r + 1, cfg->target_error, R->pool, R->act, R->rows);
        for (long p = 0; p < R->total; p++) {
            if (!R->act[p]) continue;
            long n = R->count[p];
            if (n >= cfg->nsamples ||
                (r + 1 >= cfg->min_rounds && r + 2 >= R->act[p] &&
                 rt_adaptive_error(R->img + (size_t)RT_OUT_MOMENTS * (size_t)p, R->rq + 3 * p, n, R->pool[p]) <=
                     cfg->target_error)) {
                R->act[p] = 0;
                stopped++;
            }
        }
    }
    R->pixels_done = stopped;
    return 0;
}

/* A large scene buffer on a CPU device that shares the host's memory is
 * the caller's array itself (CL_MEM_USE_HOST_PTR: PoCL then makes no copy
 * of a million objects' primitives, nodes and references) when the array
 * is aligned to the device's base address alignment (CL_DEVICE_MEM_BASE_ADDR_ALIGN,
 * 128 bytes on PoCL; host/util/aligned.h); else, and on a GPU, a copy.
 * The arrays stay unchanged while a render runs (the session is not
 * changed during one). Returns that alignment in bytes, or 0: copies only. */
#define RT_IN_PLACE_BYTES ((size_t)1 << 16)
static size_t in_place_alignment(const rt_cl *cl)
{
    cl_bool unified = CL_FALSE;
    cl_uint bits = 0;
    if (!cl->is_cpu || clGetDeviceInfo(cl->device, CL_DEVICE_HOST_UNIFIED_MEMORY, sizeof unified, &unified, NULL) ||
        !unified || clGetDeviceInfo(cl->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof bits, &bits, NULL) || bits < 8)
        return 0;
    return bits / 8;
}

int rt_launch_render(rt_cl *clp, rt_cl_program *progp, const rt_launch_config *cfg, float *rgb, rt_launch_stats *stats,
                     char *err, size_t errlen)
{
    memset(stats, 0, sizeof *stats);
    if (cfg->nbufs > RT_LAUNCH_MAX_BUFS) {
        snprintf(err, errlen, "too many kernel buffers");
        return 1;
    }
    render_run run, *R = &run;
    memset(R, 0, sizeof *R);
    launch_state *L = &R->L;
    R->cl = clp, R->prog = progp, R->cfg = cfg, R->stats = stats, R->rgb = rgb;
    R->packet = progp->config.packet, R->nbuf = cfg->nbufs;
    int NBUF = cfg->nbufs;
    long W = cfg->width, H = cfg->height, total = W * H;
    R->W = W, R->H = H, R->total = total;
    R->stride = cfg->row_order ? 0 : rt_launch_stride(W, H);
    R->nq = rt_launch_count(W, H, R->stride);                 /* launch indices */
    R->nv = R->nq;
    R->cap = R->nq < RT_MAX_TILE ? R->nq : RT_MAX_TILE; /* RT_MAX_TILE is a multiple of RT_GRAIN and RT_LOCAL_SIZE */
    int moments = cfg->moments || cfg->round > 0;
    R->ch = moments ? RT_OUT_MOMENTS : 3;
    long cap = R->cap;
    cl_int e;
    size_t total_bytes = 0;
    size_t in_place = in_place_alignment(clp);
    for (int i = 0; i < NBUF; i++) {
        const void *data = cfg->bufs[i].data;
        size_t bytes = cfg->bufs[i].bytes;
        total_bytes += bytes;
        if (bytes > clp->max_alloc) {
            snprintf(err, errlen, "scene buffer '%s' needs %zu bytes, more than the device's largest allocation (%llu)",
                     cfg->bufs[i].name, bytes, (unsigned long long)clp->max_alloc);
            goto fail;
        }
        int use = in_place && bytes >= RT_IN_PLACE_BYTES && (uintptr_t)data % in_place == 0;
        L->bufs[i] = clCreateBuffer(clp->ctx, CL_MEM_READ_ONLY | (use ? CL_MEM_USE_HOST_PTR : CL_MEM_COPY_HOST_PTR),
                                    bytes, (void *)data, &e);
        CL_CHECK(e, "clCreateBuffer (scene)");
    }
    if (total_bytes > clp->global_mem) {
        snprintf(err, errlen, "the scene needs %zu bytes, more than the device's memory (%llu)", total_bytes,
                 (unsigned long long)clp->global_mem);
        goto fail;
    }
    for (int i = 0; i < 2; i++) {
        cl_mem_flags f = CL_MEM_WRITE_ONLY | CL_MEM_ALLOC_HOST_PTR;
        L->out[i] = clCreateBuffer(clp->ctx, f, sizeof(cl_long) * (size_t)R->ch * (size_t)cap, NULL, &e);
        CL_CHECK(e, "clCreateBuffer (image)");
        /* a tile of cap indices from any first spans at most cap / packet + 2
         * blocks (packet 1: another program may take over) */
        size_t rows = (size_t)cap + 2;
        L->stats[i] = clCreateBuffer(clp->ctx, f, sizeof(cl_uint) * RT_STATS_PER_ROW * rows, NULL, &e);
        CL_CHECK(e, "clCreateBuffer (stats)");
    }
    L->acc = malloc(sizeof(cl_long) * (size_t)R->ch * (size_t)cap);
    if (moments) {
        R->img = calloc((size_t)total, sizeof(int64_t) * RT_OUT_MOMENTS);
        R->count = calloc((size_t)total, sizeof(int));
    }
    if (cfg->round > 0) {
        R->act = malloc((size_t)total);
        R->act_before = malloc(sizeof(long) * (size_t)(R->nq + RT_GRAIN + 1)); /* over a round's grains' indices */
        R->pool = calloc((size_t)total, sizeof(double));
        R->rq = calloc((size_t)total * 3, sizeof(int64_t));
        R->prev = calloc((size_t)total * 3, sizeof(int64_t));
        R->half = calloc((size_t)total * 3, sizeof(int64_t));
        R->rows = malloc(sizeof(int64_t) * 9 * (size_t)W);
        R->pix = malloc(sizeof(int32_t) * (size_t)R->nq);
        R->grains = malloc(sizeof(int32_t) * (size_t)(R->nq / RT_GRAIN + 1));
        if (R->act) memset(R->act, 1, (size_t)total);
        for (long q = 0; R->pix && q < R->nq; q++) R->pix[q] = (int32_t)rt_launch_pixel(q, W, H, R->stride);
        L->active = clCreateBuffer(clp->ctx, CL_MEM_READ_ONLY, (size_t)total, NULL, &e);
        CL_CHECK(e, "clCreateBuffer (active pixels)");
        L->grains = clCreateBuffer(clp->ctx, CL_MEM_READ_ONLY, sizeof(int32_t) * (size_t)(R->nq / RT_GRAIN + 1), NULL, &e);
        CL_CHECK(e, "clCreateBuffer (grains)");
    }
    if (!L->acc || (moments && (!R->img || !R->count)) || (cfg->round > 0 && (!R->act || !R->act_before || !R->pool || !R->rq || !R->prev || !R->half || !R->rows || !R->pix || !R->grains))) {
        snprintf(err, errlen, "out of memory");
        goto fail;
    }

    R->t0 = rt_now(), R->last_done = R->t0;
    double c0 = rt_cpu_now();
    memset(rgb, 0, sizeof(float) * 3 * (size_t)total); /* a pixel stays black until its tile is done */
    CL_CHECK(set_fixed_args(progp, L, NBUF, (cl_int)R->stride), "clSetKernelArg");
    R->fixed = cfg->tile > 0; /* a set tile: one launch a tile, every sample of a pass (tests) */
    /* RT_TEST_LAUNCH_SAMPLES (a test hook) caps the pixel-samples of a launch */
    const char *hook = getenv("RT_TEST_LAUNCH_SAMPLES");
    R->budget_cap = hook && atof(hook) >= 1 ? atof(hook) : HUGE_VAL;
    R->budget = RT_FIRST_LAUNCH < R->budget_cap ? RT_FIRST_LAUNCH : R->budget_cap; /* pixel-samples a launch */
    if (cfg->round > 0 ? adaptive(R, err, errlen) : trace_pass(R, 0, cfg->nsamples, 0, err, errlen)) goto fail;
    if (moments) { /* the image, and each pixel's error and samples, from its sums */
        int bits = rt_fix_bits(cfg->nsamples);
        double esum = 0, emax = 0, ssum = 0;
        long nerr = 0;
        int smax = 0;
        double f = R->pool ? rt_adaptive_calibration(R->img, R->rq, R->half, R->count, total) : 1.0;
        for (long p = 0; p < total; p++) {
            const int64_t *m = R->img + (size_t)RT_OUT_MOMENTS * (size_t)p;
            int n = R->count[p];
            for (int c = 0; c < 3; c++) rgb[3 * p + c] = n > 0 ? (float)(ldexp((double)m[c], -bits) / (double)n) : 0.0f;
            /* adaptive: the pixel's own estimate (the floor guards its stop, but
             * overstates a flat pixel beside a noisy one), calibrated */
            double er = R->pool ? rt_adaptive_error(m, R->rq + 3 * p, n, 0.0) * f : rt_pixel_error(m, n);
            if (cfg->error_image) cfg->error_image[p] = (float)er;
            if (cfg->sample_image) cfg->sample_image[p] = (float)n;
            if (n >= 2) esum += er, nerr++, emax = er > emax ? er : emax;
            ssum += n, smax = n > smax ? n : smax;
        }
        stats->error_mean = nerr ? esum / (double)nerr : 0;
        stats->error_max = emax;
        stats->samples_mean = total ? ssum / (double)total : 0;
        stats->samples_max = smax;
        stats->camera_rays = ssum;
        if (cfg->progress) cfg->progress(cfg->user, R->pixels_done, total, rt_now() - R->t0, stats->rays);
    } else {
        stats->camera_rays = (double)R->pixels_done * cfg->nsamples;
    }
    stats->render_seconds = rt_now() - R->t0;
    stats->render_cpu_seconds = rt_cpu_now() - c0;
    release(L, clp->queue);
    free(R->img), free(R->count), free(R->act), free(R->act_before), free(R->pool), free(R->rq), free(R->prev);
    free(R->half), free(R->rows), free(R->pix), free(R->grains);
    return 0;
fail:
    release(L, clp->queue);
    free(R->img), free(R->count), free(R->act), free(R->act_before), free(R->pool), free(R->rq), free(R->prev);
    free(R->half), free(R->rows), free(R->pix), free(R->grains);
    return 1;
}

int rt_launch_warm(rt_cl *cl, const rt_cl_program *p, int nbufs, char *err, size_t errlen)
{
    launch_state L;
    memset(&L, 0, sizeof L);
    cl_int e;
    cl_long zero[32] = {0};
    if (nbufs > RT_LAUNCH_MAX_BUFS) {
        snprintf(err, errlen, "too many kernel buffers");
        return 1;
    }
    for (int i = 0; i < nbufs; i++) {
        L.bufs[i] = clCreateBuffer(cl->ctx, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof zero, zero, &e);
        CL_CHECK(e, "clCreateBuffer");
    }
    cl_int none = 0, one = 1;
    CL_CHECK(set_fixed_args(p, &L, nbufs, one), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs, sizeof none, &none), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs + 1, sizeof none, &none), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs + 2, sizeof none, &none), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs + 3, sizeof one, &one), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs + 5, sizeof(cl_mem), &L.bufs[0]), "clSetKernelArg");
    CL_CHECK(clSetKernelArg(p->kernel, (cl_uint)nbufs + 6, sizeof(cl_mem), &L.bufs[1]), "clSetKernelArg");
    size_t local = RT_LOCAL_SIZE / (size_t)p->config.packet, global = local;
    CL_CHECK(clEnqueueNDRangeKernel(cl->queue, p->kernel, 1, NULL, &global, &local, 0, NULL, NULL),
             "clEnqueueNDRangeKernel (rt_render)");
    CL_CHECK(clFinish(cl->queue), "clFinish");
    release(&L, NULL);
    return 0;
fail:
    release(&L, NULL);
    return 1;
}
