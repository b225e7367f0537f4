/* Raytrace on a worker thread, so the window stays responsive: the thread
 * renders the view's session (its settings and camera put in by the main
 * thread, the very code path of `rt -I`); the progress callback
 * publishes how many pixels (row-major, from the top) are final and wakes the
 * main loop, which draws them over the preview. Setting `stop` ends the
 * render after the current tile. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "view/view.h"
#include "util/clock.h"

static void on_progress(void *user, long done, long total, double elapsed, double rays)
{
    (void)total, (void)elapsed, (void)rays;
    view_worker *wk = user;
    atomic_store(&wk->done, done);
    glfwPostEmptyEvent(); /* thread-safe: wakes glfwWaitEvents */
}

static void *run(void *arg)
{
    view_worker *wk = arg;
    double t0 = rt_now();
    if (!wk->quiet) {
        char block[2048];
        rt_options_describe(rt_session_options(wk->session), block, sizeof block);
        fputs(block, stderr);
    }
    rt_session_set_row_order(wk->session, 1); /* the window draws the finished rows over the preview */
    rt_session_set_interactive(wk->session, 1); /* the generic program at once, the specialised one when built */
    wk->rc = rt_session_render(wk->session, wk->rgb, on_progress, wk, &wk->stop, &wk->stats, wk->err, sizeof wk->err);
    wk->seconds = rt_now() - t0;
    atomic_store(&wk->finished, 1);
    glfwPostEmptyEvent();
    return NULL;
}

int view_worker_start(view_worker *wk, rt_session *session, int w, int h, int quiet)
{
    view_worker_free(wk);
    memset(wk, 0, sizeof *wk);
    wk->rgb = calloc((size_t)w * (size_t)h * 3, sizeof(float));
    if (!wk->rgb) return -1;
    wk->w = w, wk->h = h;
    wk->session = session;
    wk->quiet = quiet;
    atomic_init(&wk->finished, 0);
    atomic_init(&wk->done, 0);
    if (pthread_create(&wk->thread, NULL, run, wk) != 0) {
        free(wk->rgb);
        wk->rgb = NULL;
        return -1;
    }
    wk->started = 1;
    return 0;
}

int view_worker_join(view_worker *wk)
{
    if (wk->started) {
        pthread_join(wk->thread, NULL);
        wk->started = 0;
    }
    return wk->rc;
}

void view_worker_free(view_worker *wk)
{
    if (wk->started) {
        wk->stop = 1;
        view_worker_join(wk);
    }
    free(wk->rgb);
    wk->rgb = NULL;
}
