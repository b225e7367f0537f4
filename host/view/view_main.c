/* The interactive window: `rt [options]` without -I (rt-cli.md 3, the
 * manual's "Interactive Mode" and "OpenGL Interface").
 *
 * Title "hmc cs155 ray tracer", opened at 100,100 with the image size (at
 * least 64 x 64) and, as the original, not resizable by the user: a resize
 * from outside is forced back; Image Size in the menu changes it.
 *
 * Modes: PREVIEW (the OpenGL facsimile), RENDERING (the worker thread ray
 * traces; with progressive display the finished rows are drawn over the
 * preview as tiles arrive), IMAGE (the finished ray-traced image). Any
 * camera movement returns to PREVIEW, stopping a render and dropping the
 * image, as the manual says.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "image/image.h"
#include "view/view.h"

static rt_view *view_of(GLFWwindow *w) { return glfwGetWindowUserPointer(w); }

static int win_w(const rt_view *v) { return v->opts.width > VIEW_MIN_SIDE ? v->opts.width : VIEW_MIN_SIDE; }
static int win_h(const rt_view *v) { return v->opts.height > VIEW_MIN_SIDE ? v->opts.height : VIEW_MIN_SIDE; }

void view_redraw(rt_view *v) { v->redraw = 1; }

/* ---- loading ---- */

int view_load(rt_view *v, const char *path)
{
    rt_diag d;
    rt_diag_init(&d);
    rt_load_opts lo = {.max_include_depth = 32,
                       .max_texels = (unsigned long long)v->opts.max_texels,
                       .max_scene_texels = (unsigned long long)v->opts.max_scene_texels,
                       .max_memory = rt_memory_budget(&v->opts)};
    rt_scene *s = NULL;
    int rc = rt_scene_load(path, &lo, &d, &s);
    for (int i = 0; i < d.nmsgs; i++) fprintf(stderr, "%s\n", d.msgs[i]);
    rt_diag_free(&d);
    if (rc) return -1;
    view_cancel_render(v);
    view_worker_free(&v->worker);
    rt_session_close(v->session); /* the next raytrace loads the new file */
    v->session = NULL;
    if (v->scene) rt_scene_free(v->scene);
    v->scene = s;
    if (v->source != path) snprintf(v->source, sizeof v->source, "%s", path);
    v->opts.source = v->source;
    v->cam = s->camera;
    v->drag_button = -1;
    v->preview_dirty = 1;
    if (s->nlights > VIEW_MAX_GL_LIGHTS)
        fprintf(stderr, "rt: notice: the preview shows the first %d of the scene's %d lights (OpenGL's limit); "
                        "the ray tracer uses all of them\n", VIEW_MAX_GL_LIGHTS, s->nlights);
    view_redraw(v);
    return 0;
}

/* ---- render state ---- */

void view_cancel_render(rt_view *v)
{
    if (v->worker.started) v->worker.stop = 1; /* joined by view_poll_worker or the next start */
    free(v->image);
    v->image = NULL;
    v->mode = MODE_PREVIEW;
    v->pixels_done = 0;
    view_redraw(v);
}

static void update_pixels(rt_view *v, const float *rgb, long upto)
{
    long total = (long)v->opts.width * v->opts.height;
    if (upto > total) upto = total;
    for (long i = v->pixels_done * 3; i < upto * 3; i++) v->pixels[i] = rt_to_8bit(rgb[i]);
    if (upto != v->pixels_done) view_redraw(v);
    v->pixels_done = upto;
}

void view_poll_worker(rt_view *v)
{
    view_worker *wk = &v->worker;
    if (!wk->started) return;
    if (!atomic_load(&wk->finished)) {
        if (v->mode == MODE_RENDERING && v->progressive && !wk->stop) update_pixels(v, wk->rgb, atomic_load(&wk->done));
        return;
    }
    int rc = view_worker_join(wk);
    if (wk->stop || v->mode != MODE_RENDERING) { /* stopped by a camera change, a new scene or a resize */
        if (!v->opts.quiet) fprintf(stderr, "raytrace stopped\n");
        return;
    }
    if (rc) {
        fprintf(stderr, "rt: error: %s\n", wk->err);
        v->mode = MODE_PREVIEW;
        view_redraw(v);
        return;
    }
    free(v->image);
    v->image = wk->rgb;
    wk->rgb = NULL;
    v->pixels_done = 0;
    update_pixels(v, v->image, (long)v->opts.width * v->opts.height);
    v->mode = MODE_IMAGE;
    if (!v->opts.quiet) fprintf(stderr, "elapsed time %.2fs, program %s\n", wk->seconds, wk->stats.program);
    fprintf(stderr, "done!\n");
    view_redraw(v);
}

void view_set_size(rt_view *v, int w, int h)
{
    unsigned char *p = realloc(v->pixels, (size_t)w * (size_t)h * 3);
    if (!p) {
        fprintf(stderr, "rt: error: out of memory for a %d x %d image; the size is unchanged\n", w, h);
        return;
    }
    v->pixels = p;
    view_cancel_render(v);
    v->opts.width = w;
    v->opts.height = h;
    glfwSetWindowSize(v->win, win_w(v), win_h(v));
    view_redraw(v);
}

void view_camera_changed(rt_view *v)
{
    if (v->mode != MODE_PREVIEW) view_cancel_render(v);
    view_redraw(v);
}

/* ---- drawing ---- */

static void draw_pixels(rt_view *v, long n)
{
    int W = v->opts.width, wh = win_h(v), ww = win_w(v);
    glViewport(0, 0, ww, wh);
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glOrtho(0, ww, 0, wh, -1, 1);
    glMatrixMode(GL_MODELVIEW);
    glLoadIdentity();
    glDisable(GL_DEPTH_TEST);
    glDisable(GL_LIGHTING);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glPixelZoom(1, -1); /* row 0 of the image is its top */
    long rows = n / W, rest = n % W;
    glRasterPos2i(0, 0);
    glBitmap(0, 0, 0, 0, 0, (GLfloat)wh, NULL);
    if (rows) glDrawPixels(W, (GLsizei)rows, GL_RGB, GL_UNSIGNED_BYTE, v->pixels);
    if (rest) {
        glRasterPos2i(0, 0);
        glBitmap(0, 0, 0, 0, 0, (GLfloat)(wh - rows), NULL);
        glDrawPixels((GLsizei)rest, 1, GL_RGB, GL_UNSIGNED_BYTE, v->pixels + (size_t)rows * W * 3);
    }
    glPixelZoom(1, 1);
}

static void draw_preview(rt_view *v)
{
    if (v->preview_dirty) {
        view_preview_build(&v->preview, v->scene, &v->toggles);
        v->preview_dirty = 0;
    }
    int ww = win_w(v), wh = win_h(v), W = v->opts.width, H = v->opts.height;
    glViewport(0, 0, ww, wh);
    glClearColor(0, 0, 0, 1);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    glViewport(0, wh - H, W, H); /* the image sits at the top-left of a window that is at least 64 x 64 */
    view_preview_draw(&v->preview, v->scene, &v->cam, &v->toggles, W, H);
}

void view_draw_frame(rt_view *v)
{
    if (v->mode == MODE_IMAGE && v->image) {
        glViewport(0, 0, win_w(v), win_h(v));
        glClearColor(0, 0, 0, 1);
        glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
        draw_pixels(v, (long)v->opts.width * v->opts.height);
    } else {
        draw_preview(v);
        if (v->mode == MODE_RENDERING && v->progressive && v->pixels_done > 0) draw_pixels(v, v->pixels_done);
    }
    glViewport(0, 0, win_w(v), win_h(v));
    view_menu_draw(&v->menu, win_w(v), win_h(v));
}

/* ---- input ---- */

void view_mouse_button(rt_view *v, int button, int action, int mods, double x, double y)
{
    v->mouse_x = x, v->mouse_y = y;
    view_menu *m = &v->menu;
    if (m->open) {
        if (action == GLFW_PRESS && (button == GLFW_MOUSE_BUTTON_LEFT || button == GLFW_MOUSE_BUTTON_RIGHT)) {
            if (!view_menu_inside(m, x, y)) {
                m->open = 0;
            } else {
                view_action a = view_menu_hit(m, x, y);
                if (a != ACT_NONE) {
                    m->open = 0;
                    view_redraw(v);
                    view_run_action(v, a);
                } else {
                    view_menu_motion(m, x, y, win_w(v), win_h(v));
                }
            }
            if (button == GLFW_MOUSE_BUTTON_RIGHT) m->right_held = m->open;
        } else if (action == GLFW_RELEASE && button == GLFW_MOUSE_BUTTON_RIGHT && m->right_held) {
            /* GLUT style: press, move to an entry, release on it */
            m->right_held = 0;
            view_action a = view_menu_hit(m, x, y);
            int moved = fabs(x - m->press_x) > 3 || fabs(y - m->press_y) > 3;
            if (a != ACT_NONE) {
                m->open = 0;
                view_redraw(v);
                view_run_action(v, a);
            } else if (moved && !view_menu_inside(m, x, y)) {
                m->open = 0; /* released outside: nothing chosen */
            } /* else a click: the menu stays open for a second click */
        }
        view_redraw(v);
        return;
    }
    if (button == GLFW_MOUSE_BUTTON_RIGHT) {
        if (action == GLFW_PRESS) {
            v->drag_button = -1;
            view_menu_open(m, x, y, win_w(v), win_h(v));
            m->right_held = 1;
            view_redraw(v);
        }
        return;
    }
    if (button != GLFW_MOUSE_BUTTON_LEFT && button != GLFW_MOUSE_BUTTON_MIDDLE) return;
    if (action == GLFW_PRESS && v->drag_button < 0 && v->scene) {
        v->drag_button = button;
        /* sampled at the press; counts only when Shift alone is held */
        v->drag_shift = (mods & (GLFW_MOD_SHIFT | GLFW_MOD_CONTROL | GLFW_MOD_ALT | GLFW_MOD_SUPER)) == GLFW_MOD_SHIFT;
        v->drag_x0 = x, v->drag_y0 = y;
        v->drag_cam0 = v->cam;
    } else if (action == GLFW_RELEASE && button == v->drag_button) {
        view_mouse_move(v, x, y);
        v->drag_button = -1;
    }
}

void view_mouse_move(rt_view *v, double x, double y)
{
    v->mouse_x = x, v->mouse_y = y;
    if (v->menu.open) {
        view_menu_motion(&v->menu, x, y, win_w(v), win_h(v));
        view_redraw(v);
        return;
    }
    if (v->drag_button < 0 || !v->scene) return;
    double dx = x - v->drag_x0, dy = y - v->drag_y0;
    if (dx == 0 && dy == 0 && memcmp(&v->cam, &v->drag_cam0, sizeof v->cam) == 0) return; /* a click keeps the image */
    rt_camera c;
    if (v->drag_button == GLFW_MOUSE_BUTTON_LEFT) {
        if (v->drag_shift)
            view_roll(&v->drag_cam0, dx, &c);
        else
            view_rotate(&v->drag_cam0, dx, dy, &c);
    } else {
        if (v->drag_shift)
            view_dolly(&v->drag_cam0, dy, &c);
        else
            view_pan(&v->drag_cam0, dx, dy, &c);
    }
    if (memcmp(&c, &v->cam, sizeof c) == 0) return; /* a click without motion keeps the image */
    v->cam = c;
    view_camera_changed(v);
}

void view_char(rt_view *v, unsigned int ch)
{
    view_action a = view_key_action(ch);
    if (a == ACT_NONE) return;
    if (v->menu.open) {
        v->menu.open = 0;
        view_redraw(v);
    }
    view_run_action(v, a);
}

void view_special_key(rt_view *v, int key)
{
    if (key == GLFW_KEY_ESCAPE) {
        if (v->menu.open) {
            v->menu.open = 0;
            view_redraw(v);
        } else if (v->mode == MODE_RENDERING) {
            view_cancel_render(v); /* Esc stops a raytrace */
        }
    } else if (key == GLFW_KEY_F1) {
        view_char(v, '?');
    }
}

/* ---- GLFW callbacks ---- */

/* The position comes from the motion events seen so far, in event order:
 * glfwGetCursorPos asks the X server where the pointer is now, which may be
 * ahead of the queued button event. */
static void cb_button(GLFWwindow *w, int button, int action, int mods)
{
    rt_view *v = view_of(w);
    view_mouse_button(v, button, action, mods, v->mouse_x, v->mouse_y);
}

static void cb_cursor(GLFWwindow *w, double x, double y) { view_mouse_move(view_of(w), x, y); }
static void cb_char(GLFWwindow *w, unsigned int cp) { view_char(view_of(w), cp); }

static void cb_key(GLFWwindow *w, int key, int scancode, int action, int mods)
{
    (void)scancode, (void)mods;
    if (action == GLFW_PRESS) view_special_key(view_of(w), key);
}

static void cb_size(GLFWwindow *w, int width, int height)
{
    rt_view *v = view_of(w);
    if (width != win_w(v) || height != win_h(v)) glfwSetWindowSize(w, win_w(v), win_h(v)); /* forced back */
    view_redraw(v);
}

static void cb_refresh(GLFWwindow *w) { view_redraw(view_of(w)); }
static void cb_error(int code, const char *msg) { fprintf(stderr, "rt: GLFW error %d: %s\n", code, msg); }

/* ---- main ---- */

int rt_view_main(const rt_options *opts)
{
    rt_view *v = calloc(1, sizeof *v);
    if (!v) return 1;
    v->opts = *opts;
    v->toggles = (view_toggles){.lighting = 1, .transforms = 1, .textures = 1, .transparency = 1, .culling = 0};
    v->progressive = !opts->no_progressive;
    v->drag_button = -1;
    v->opts.source = NULL;
    int rc = 0;
    const char *script = getenv("RT_VIEW_SCRIPT");
    if (script && script[0]) {
        v->script = view_script_open(script);
        if (!v->script) {
            free(v);
            return 2;
        }
    }
    v->pixels = malloc((size_t)v->opts.width * (size_t)v->opts.height * 3);
    glfwSetErrorCallback(cb_error);
    if (!v->pixels || !glfwInit()) {
        /* 2, as when interactive mode is not built: the mode is unavailable here */
        fprintf(stderr, "rt: error: cannot open the interactive window (no display?); use rt -I for batch renders\n");
        view_script_free(v->script);
        free(v->pixels);
        free(v);
        return 2;
    }
    glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
    glfwWindowHint(GLFW_VISIBLE, GLFW_FALSE);
    glfwWindowHint(GLFW_DOUBLEBUFFER, GLFW_TRUE);
    glfwWindowHint(GLFW_DEPTH_BITS, 24);
    v->win = glfwCreateWindow(win_w(v), win_h(v), VIEW_TITLE, NULL, NULL);
    if (!v->win) {
        fprintf(stderr, "rt: error: cannot create an OpenGL window\n");
        glfwTerminate();
        view_script_free(v->script);
        free(v->pixels);
        free(v);
        return 1;
    }
    glfwSetWindowUserPointer(v->win, v);
    glfwSetWindowPos(v->win, 100, 100);
    glfwMakeContextCurrent(v->win);
    glfwSwapInterval(0);
    glfwSetMouseButtonCallback(v->win, cb_button);
    glfwSetCursorPosCallback(v->win, cb_cursor);
    glfwSetCharCallback(v->win, cb_char);
    glfwSetKeyCallback(v->win, cb_key);
    glfwSetWindowSizeCallback(v->win, cb_size);
    glfwSetWindowRefreshCallback(v->win, cb_refresh);
    glfwShowWindow(v->win);
    glfwGetCursorPos(v->win, &v->mouse_x, &v->mouse_y);

    if (opts->source && view_load(v, opts->source) != 0) {
        rc = 2; /* the scene named by -s did not load: its errors are printed above */
        v->quit = 1;
    }
    if (!v->quit && !v->opts.quiet)
        fprintf(stderr, "rt: interactive mode: drag to move the camera, right button for the menu, "
                        "? for help, q to quit\n");
    v->redraw = 1;
    while (!v->quit && !glfwWindowShouldClose(v->win)) {
        view_poll_worker(v);
        if (v->script && !view_script_done(v->script) && view_script_step(v, v->script) != 0) {
            rc = 2;
            break;
        }
        if (v->quit) break;
        if (v->redraw) {
            v->redraw = 0;
            view_draw_frame(v);
            glfwSwapBuffers(v->win);
        }
        if (v->script && !view_script_done(v->script))
            glfwWaitEventsTimeout(0.01);
        else
            glfwWaitEventsTimeout(v->worker.started ? 0.1 : 0.5);
    }
    if (v->exit_code) rc = v->exit_code;
    if (v->worker.started) v->worker.stop = 1;
    view_worker_free(&v->worker);
    rt_session_close(v->session);
    view_preview_free(&v->preview);
    glfwDestroyWindow(v->win);
    glfwTerminate();
    if (v->scene) rt_scene_free(v->scene);
    view_script_free(v->script);
    free(v->image);
    free(v->pixels);
    free(v);
    return rc;
}
