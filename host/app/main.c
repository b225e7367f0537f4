/* rt: batch renders (-I), help, device listing; the interactive preview
 * lives in host/view. Exit codes (extensions.md 8.6): 0 done; 1 device,
 * render or output-write error; 2 usage, scene or input-file error. */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "api/rt.h"
#include "cl/cl.h"
#include "image/image.h"

#ifdef RT_HAVE_VIEW
int rt_view_main(const rt_options *opts);
#endif

static volatile sig_atomic_t g_stop = 0;

static void on_sigint(int sig)
{
    (void)sig;
    if (g_stop) _exit(1); /* a second Ctrl-C: leave now (temp files are unlinked by the writer only) */
    g_stop = 1;
}

/* A signal ignored at start (nohup, a shell's background job) stays ignored:
 * whoever started rt asked that it not stop on it. */
static void catch_unless_ignored(int sig)
{
    struct sigaction old;
    if (sigaction(sig, NULL, &old) == 0 && old.sa_handler == SIG_IGN) return;
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_sigint;
    sigaction(sig, &sa, NULL);
}

typedef struct progress_state {
    int tty;
    int last_pct;
} progress_state;

static void fmt_time(double s, char *buf, size_t n)
{
    if (s < 0 || s > 1e7) {
        snprintf(buf, n, "--:--");
        return;
    }
    int t = (int)(s + 0.5);
    if (t >= 3600)
        snprintf(buf, n, "%d:%02d:%02d", t / 3600, t / 60 % 60, t % 60);
    else
        snprintf(buf, n, "%02d:%02d", t / 60, t % 60);
}

static void on_progress(void *user, long done, long total, double elapsed, double rays)
{
    progress_state *p = user;
    int pct = (int)(100.0 * (double)done / (double)total);
    if (!p->tty && pct < 100 && pct - p->last_pct < 10) return; /* logs get a line per 10% */
    p->last_pct = pct;
    char el[32], eta[32];
    fmt_time(elapsed, el, sizeof el);
    fmt_time(done > 0 ? elapsed * (double)(total - done) / (double)done : -1, eta, sizeof eta);
    int width = 30, fill = (int)((double)width * (double)done / (double)total);
    char bar[64];
    for (int i = 0; i < width; i++) bar[i] = i < fill ? '#' : '.';
    bar[width] = 0;
    double rate = elapsed > 0 ? rays / elapsed : 0;
    fprintf(stderr, "%s[%s] %3d%%  %.2f Mrays/s  elapsed %s  eta %s%s", p->tty ? "\r" : "", bar, pct, rate / 1e6, el,
            eta, p->tty ? (done == total ? "\n" : "") : "\n");
    fflush(stderr);
}

static void print_stats(const rt_render_stats *st, const rt_session *s)
{
    static const char *const accel_name[] = {"none", "bbox", "octree"};
    double traced = st->rays > 0 ? st->rays : 1;
    fprintf(stderr,
            "stats: rays cast %.0f (camera %.0f, shadow %.0f, secondary %.0f)\n"
            "stats: render %.3f s (cpu %.3f s), %.3f Mrays/s, %d launches, %d tiles, longest launch %.3f s (%.0f "
            "pixel-samples)\n"
            "stats: node visits per ray %.2f mean, %u max; primitive tests per ray %.2f mean, %u max\n"
            "stats: traversal stack overflows %.0f, loop bounds reached %.0f\n"
            "stats: accel %s: %d nodes, depth %d, stack %d, %d leaf refs, %.0f bytes, build %.3f s (parse %.3f s), "
            "%.2f refs per primitive\n"
            "stats: kernel build %.3f s (%s), program %s, defines: %s\n"
            "stats: kernel cache key %s\n",
            st->rays, st->camera_rays, st->shadow_rays, st->rays - st->camera_rays - st->shadow_rays,
            st->render_seconds, st->render_cpu_seconds,
            st->render_seconds > 0 ? st->rays / st->render_seconds / 1e6 : 0, st->launches, st->tiles,
            st->max_launch_seconds, st->max_launch_samples,
            st->node_visits / traced, st->max_node_visits, st->prim_tests / traced, st->max_prim_tests,
            st->stack_overflows, st->loop_limits, accel_name[rt_session_options(s)->accel], st->accel_nodes,
            st->accel_depth, st->accel_stack, st->accel_refs, st->accel_bytes, st->accel_build_seconds,
            st->parse_seconds, st->accel_refs / (st->accel_prims > 0 ? (double)st->accel_prims : 1.0),
            st->build_seconds, st->program_kept ? "kept" : st->build_cached ? "cached" : "cold", st->program, st->program_defines,
            st->program_key[0] ? st->program_key : "(no cache)");
    if (rt_session_accel_reason(s)[0])
        fprintf(stderr, "stats: accel auto chose %s: %s\n", accel_name[rt_session_options(s)->accel],
                rt_session_accel_reason(s));
    if (rt_session_precision_reason(s)[0]) fprintf(stderr, "stats: precision auto chose %s\n", rt_session_precision_reason(s));
    if (st->samples_max > 0)
        fprintf(stderr, "stats: estimated error %.6f mean, %.6f max; samples per pixel %.2f mean, %d max\n",
                st->error_mean, st->error_max, st->samples_mean, st->samples_max);
}

/* A one-channel image (error, samples) written as grey. */
static int write_grey(const char *path, int w, int h, const float *v, char *err, size_t errlen)
{
    size_t n = (size_t)w * (size_t)h;
    float *rgb = malloc(sizeof(float) * 3 * n);
    if (!rgb) {
        snprintf(err, errlen, "out of memory writing %s", path);
        return 1;
    }
    for (size_t i = 0; i < n; i++) rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = v[i];
    int r = rt_image_write(path, w, h, rgb, err, errlen);
    free(rgb);
    return r;
}

int main(int argc, char **argv)
{
    const char *const *args = (const char *const *)argv + 1;
    int nargs = argc - 1;
    rt_options o;
    rt_options_default(&o);
    char err[8192];
    if (rt_options_parse(&o, nargs, args, err, sizeof err)) {
        fprintf(stderr, "rt: error: %s\n\n%s", err, rt_usage());
        return 2;
    }
    if (o.help) {
        fputs(rt_usage(), stdout);
        return 0;
    }
    if (o.list_devices) return rt_cl_list_devices(stdout) ? 1 : 0;
    if (o.warm_cache) {
        if (!rt_warm_cache(o.device, o.quiet ? NULL : stderr, err, sizeof err)) return 0;
        fprintf(stderr, "rt: error: %s\n", err);
        return 1;
    }
    if (o.interactive) {
#ifdef RT_HAVE_VIEW
        return rt_view_main(&o);
#else
        fprintf(stderr, "rt: error: interactive mode is not built yet; use rt -I -s SCENE -d IMAGE\n");
        return 2;
#endif
    }
    if (rt_options_check_batch(&o, err, sizeof err)) {
        fprintf(stderr, "rt: error: %s\n\n%s", err, rt_usage());
        return 2;
    }
    const char *outs[3] = {o.dest, o.error_image, o.sample_image};
    for (int i = 0; i < 3; i++)
        if (outs[i] && rt_image_format_from_path(outs[i]) == RT_FMT_UNKNOWN) {
            fprintf(stderr, "rt: error: unsupported image type '%s' (use .bmp, .ppm, .png or .pfm)\n", outs[i]);
            return 2;
        }

    rt_session *s = NULL;
    o.free_shapes = 1; /* one render: the packed scene is all it needs */
    int r = rt_session_open(&s, &o, NULL, err, sizeof err);
    if (s)
        for (int i = 0; i < rt_session_ndiag(s); i++) fprintf(stderr, "%s\n", rt_session_diag(s, i));
    else if (r)
        fprintf(stderr, "rt: error: %s\n", err);
    if (r) {
        rt_session_close(s);
        return 2;
    }
    if (!o.quiet) {
        char block[2048];
        rt_options_describe(&o, block, sizeof block);
        fputs(block, stderr);
    }

    size_t n = (size_t)o.width * (size_t)o.height * 3;
    float *rgb = malloc(sizeof(float) * n);
    float *errimg = o.error_image ? malloc(sizeof(float) * n / 3) : NULL;
    float *sppimg = o.sample_image ? malloc(sizeof(float) * n / 3) : NULL;
    if (!rgb || (o.error_image && !errimg) || (o.sample_image && !sppimg)) {
        free(rgb), free(errimg), free(sppimg);
        fprintf(stderr, "rt: error: out of memory for a %d x %d image\n", o.width, o.height);
        rt_session_close(s);
        return 1;
    }
    catch_unless_ignored(SIGINT);
    catch_unless_ignored(SIGTERM);

    progress_state ps = {.tty = isatty(2), .last_pct = -100};
    rt_render_stats st;
    r = rt_session_render_ex(s, rgb, errimg, sppimg, o.quiet ? NULL : on_progress, &ps, &g_stop, &st, err, sizeof err);
    if (r) {
        fprintf(stderr, "rt: error: %s\n", err);
    } else if (st.interrupted && !o.partial) {
        fprintf(stderr, "rt: interrupted: nothing written (--partial writes the finished tiles)\n");
        r = 1;
    } else {
        if (!o.quiet) fprintf(stderr, "Writing %s%s\n", o.dest, st.interrupted ? " (partial)" : "");
        /* a second Ctrl-C _exits: not while the temp file exists (it waits the few ms of the write) */
        sigset_t block, old;
        sigemptyset(&block);
        sigaddset(&block, SIGINT);
        sigaddset(&block, SIGTERM);
        sigprocmask(SIG_BLOCK, &block, &old);
        int wr = rt_image_write(o.dest, o.width, o.height, rgb, err, sizeof err);
        if (!wr && errimg) wr = write_grey(o.error_image, o.width, o.height, errimg, err, sizeof err);
        if (!wr && sppimg) wr = write_grey(o.sample_image, o.width, o.height, sppimg, err, sizeof err);
        sigprocmask(SIG_SETMASK, &old, NULL);
        if (wr) {
            fprintf(stderr, "rt: error: %s\n", err);
            r = 1;
        } else if (st.interrupted) {
            r = 1;
        }
        if (!o.quiet) fprintf(stderr, "elapsed time %.2fs\n", st.render_seconds + st.build_seconds);
    }
    if (!r || st.interrupted)
        if (o.stats) print_stats(&st, s);
    if (!r && st.stack_overflows > 0)
        fprintf(stderr, "rt: warning: %.0f ray-stack overflows (rays dropped)\n", st.stack_overflows);
    free(rgb), free(errimg), free(sppimg);
    rt_session_close(s);
    if (st.build_running) { /* a kernel build thread is inside the driver: no exit handlers under it */
        fflush(stdout);
        fflush(stderr);
        _exit(r);
    }
    return r;
}
