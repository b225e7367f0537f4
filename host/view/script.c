/* The test hook: RT_VIEW_SCRIPT=FILE runs FILE's commands from the window's
 * event loop, one line each, through the same handlers as the GLFW
 * callbacks (docs/interactive.md lists them):
 *
 *   open PATH                       load a scene (as File > Open)
 *   press  left|middle|right X Y [shift]    a button press at window pixel X Y
 *   move X Y                        pointer motion
 *   release left|middle|right X Y
 *   drag X0 Y0 X1 Y1 [shift] [middle]       press, move, release
 *   key C | key escape | key f1     a typed character, or a special key
 *   menu ENTRY[/ENTRY]              right-press, move onto each entry, release
 *                                   (labels as shown, "..." optional)
 *   input TEXT                      queue TEXT as the answer to the next prompt
 *   wait-render                     wait until no raytrace is running
 *   wait-progress N                 wait until N pixels are shown (or the raytrace ended)
 *   sleep SECONDS                   keep handling events for a while
 *   expect-mode preview|rendering|image     fail unless the window is in that mode
 *   save-image PATH                 the ray-traced image (as File > Save Image)
 *   save-ray PATH                   the scene and camera (as File > Save RayFile)
 *   save-window PATH                the window as drawn now (glReadPixels)
 *   save-mask PATH                  white where the preview covers a pixel (its depth buffer)
 *   dump-camera PATH                eye, dir, up, the frame and the angle, %.17g
 *   dump-stats PATH                 the last finished raytrace: which kernel program, why, builds
 *   quit
 *
 * Blank lines and lines starting with # are skipped. A failing command
 * prints "rt: script LINE: ..." and rt exits with status 2.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "image/image.h"
#include "view/view.h"
#include "util/clock.h"

struct view_script {
    char **lines;
    int n, pos;
    int waiting_render;
    long waiting_pixels; /* wait-progress: > 0 while waiting */
    double sleep_until;
    char **input; /* queued answers */
    int ninput, input_pos;
};

view_script *view_script_open(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "rt: error: cannot open RT_VIEW_SCRIPT '%s'\n", path);
        return NULL;
    }
    view_script *s = calloc(1, sizeof *s);
    char buf[4096];
    while (s && fgets(buf, sizeof buf, f)) {
        buf[strcspn(buf, "\r\n")] = 0;
        char **l = realloc(s->lines, sizeof *l * (size_t)(s->n + 1));
        if (!l) break;
        s->lines = l;
        s->lines[s->n++] = strdup(buf);
    }
    fclose(f);
    return s;
}

void view_script_free(view_script *s)
{
    if (!s) return;
    for (int i = 0; i < s->n; i++) free(s->lines[i]);
    for (int i = 0; i < s->ninput; i++) free(s->input[i]);
    free(s->lines);
    free(s->input);
    free(s);
}

int view_script_done(const view_script *s) { return s->pos >= s->n && !s->waiting_render && !s->waiting_pixels; }

int view_script_input(view_script *s, char *buf, size_t n)
{
    if (s->input_pos >= s->ninput) return -1;
    snprintf(buf, n, "%s", s->input[s->input_pos++]);
    return 0;
}

static int fail(const view_script *s, const char *fmt, const char *arg)
{
    fprintf(stderr, "rt: script %d: ", s->pos);
    fprintf(stderr, fmt, arg);
    fputc('\n', stderr);
    return -1;
}

static int button_of(const char *w)
{
    if (!w) return -1;
    if (!strcmp(w, "left")) return GLFW_MOUSE_BUTTON_LEFT;
    if (!strcmp(w, "middle")) return GLFW_MOUSE_BUTTON_MIDDLE;
    if (!strcmp(w, "right")) return GLFW_MOUSE_BUTTON_RIGHT;
    return -1;
}

static int write_image_bytes(const char *path, int w, int h, const float *rgb_bottom_up)
{
    /* glReadPixels rows are bottom-up; images are top-down */
    float *top = malloc(sizeof(float) * 3 * (size_t)w * (size_t)h);
    if (!top) return -1;
    for (int y = 0; y < h; y++)
        memcpy(top + (size_t)y * w * 3, rgb_bottom_up + (size_t)(h - 1 - y) * w * 3, sizeof(float) * 3 * (size_t)w);
    char err[512];
    int r = rt_image_write(path, w, h, top, err, sizeof err);
    if (r) fprintf(stderr, "rt: %s\n", err);
    free(top);
    return r;
}

/* The image-size area of the window (its top-left W x H) as drawn now. */
static int save_window(rt_view *v, const char *path)
{
    int W = v->opts.width, H = v->opts.height, wh = v->opts.height > VIEW_MIN_SIDE ? v->opts.height : VIEW_MIN_SIDE;
    view_draw_frame(v);
    float *buf = malloc(sizeof(float) * 3 * (size_t)W * (size_t)H);
    if (!buf) return -1;
    glReadBuffer(GL_BACK);
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, wh - H, W, H, GL_RGB, GL_FLOAT, buf);
    int r = write_image_bytes(path, W, H, buf);
    free(buf);
    view_redraw(v);
    return r;
}

static int save_mask(rt_view *v, const char *path)
{
    int W = v->opts.width, H = v->opts.height, wh = v->opts.height > VIEW_MIN_SIDE ? v->opts.height : VIEW_MIN_SIDE;
    view_mode mode = v->mode;
    view_menu menu = v->menu;
    int transp = v->toggles.transparency;
    v->mode = MODE_PREVIEW; /* draw the preview alone, every object opaque so that it writes depth */
    v->menu.open = 0;
    v->toggles.transparency = 0;
    view_draw_frame(v);
    v->mode = mode;
    v->menu = menu;
    v->toggles.transparency = transp;
    float *depth = malloc(sizeof(float) * (size_t)W * (size_t)H);
    float *rgb = malloc(sizeof(float) * 3 * (size_t)W * (size_t)H);
    if (!depth || !rgb) {
        free(depth);
        free(rgb);
        return -1;
    }
    glPixelStorei(GL_PACK_ALIGNMENT, 1);
    glReadPixels(0, wh - H, W, H, GL_DEPTH_COMPONENT, GL_FLOAT, depth);
    for (size_t i = 0; i < (size_t)W * H; i++) rgb[3 * i] = rgb[3 * i + 1] = rgb[3 * i + 2] = depth[i] < 1.0f ? 1.f : 0.f;
    int r = write_image_bytes(path, W, H, rgb);
    free(depth);
    free(rgb);
    view_redraw(v);
    return r;
}

static int dump_camera(const rt_view *v, const char *path)
{
    FILE *f = fopen(path, "w");
    if (!f) return -1;
    const rt_camera *c = &v->cam;
    const struct {
        const char *name;
        const double *x;
    } rows[] = {{"eye", c->eye}, {"dir", c->dir}, {"up", c->up}, {"fdir", c->fdir}, {"fright", c->fright},
                {"fup", c->fup}};
    for (size_t i = 0; i < sizeof rows / sizeof rows[0]; i++)
        fprintf(f, "%s %.17g %.17g %.17g\n", rows[i].name, rows[i].x[0], rows[i].x[1], rows[i].x[2]);
    fprintf(f, "half_angle %.17g\n", c->half_angle);
    static const char *const modes[] = {"preview", "rendering", "image"};
    fprintf(f, "mode %s\n", modes[v->mode]);
    fprintf(f, "size %d %d\n", v->opts.width, v->opts.height);
    return fclose(f);
}

/* The last finished raytrace's program (--kernel auto's choice and how it
 * went) and the session's counts, one "name value" a line. */
static int dump_stats(const rt_view *v, const char *path)
{
    const rt_render_stats *st = &v->worker.stats;
    FILE *f = fopen(path, "w");
    if (!f) return -1;
    fprintf(f, "program %s\nprogram_generic %d\nprogram_kept %d\nprogram_builds %d\nscene_loads %d\nlaunches %d\n",
            st->program, st->program_generic, st->program_kept, st->program_builds, st->scene_loads, st->launches);
    return fclose(f);
}

static int menu_select(rt_view *v, view_script *s, char *path)
{
    view_mouse_button(v, GLFW_MOUSE_BUTTON_RIGHT, GLFW_PRESS, 0, 4, 4);
    double x = 4, y = 4;
    int lvl = 0;
    for (char *part = strtok(path, "/"); part; part = strtok(NULL, "/"), lvl++) {
        if (view_menu_find(&v->menu, lvl, part, &x, &y) < 0) {
            v->menu.open = 0;
            return fail(s, "no menu entry '%s'", part);
        }
        view_mouse_move(v, x, y);
    }
    view_mouse_button(v, GLFW_MOUSE_BUTTON_RIGHT, GLFW_RELEASE, 0, x, y);
    return 0;
}

static int run_line(rt_view *v, view_script *s, char *line)
{
    char *save = NULL;
    char *cmd = strtok_r(line, " \t", &save);
    if (!cmd || cmd[0] == '#') return 0;
    char *args[8] = {0};
    int na = 0;
    char *rest = save; /* for "input" */
    if (strcmp(cmd, "input") == 0) {
        char **q = realloc(s->input, sizeof *q * (size_t)(s->ninput + 1));
        if (!q) return -1;
        s->input = q;
        s->input[s->ninput++] = strdup(rest ? rest : "");
        return 0;
    }
    while (na < 8 && (args[na] = strtok_r(NULL, " \t", &save))) na++;
    double a[4] = {0};
    for (int i = 0; i < 4 && i < na; i++) a[i] = atof(args[i]);

    if (!strcmp(cmd, "open")) {
        if (na < 1 || view_load(v, args[0])) return fail(s, "cannot open '%s'", na ? args[0] : "");
    } else if (!strcmp(cmd, "press") || !strcmp(cmd, "release")) {
        int b = button_of(args[0]);
        if (b < 0 || na < 3) return fail(s, "usage: %s left|middle|right X Y [shift]", cmd);
        int mods = na > 3 && !strcmp(args[3], "shift") ? GLFW_MOD_SHIFT : 0;
        view_mouse_button(v, b, cmd[0] == 'p' ? GLFW_PRESS : GLFW_RELEASE, mods, atof(args[1]), atof(args[2]));
    } else if (!strcmp(cmd, "move")) {
        if (na < 2) return fail(s, "usage: %s X Y", cmd);
        view_mouse_move(v, a[0], a[1]);
    } else if (!strcmp(cmd, "drag")) {
        if (na < 4) return fail(s, "usage: %s X0 Y0 X1 Y1 [shift] [middle]", cmd);
        int mods = 0, b = GLFW_MOUSE_BUTTON_LEFT;
        for (int i = 4; i < na; i++) {
            if (!strcmp(args[i], "shift")) mods = GLFW_MOD_SHIFT;
            else if (!strcmp(args[i], "middle")) b = GLFW_MOUSE_BUTTON_MIDDLE;
            else return fail(s, "unknown drag modifier '%s'", args[i]);
        }
        view_mouse_button(v, b, GLFW_PRESS, mods, a[0], a[1]);
        view_mouse_move(v, a[2], a[3]);
        view_mouse_button(v, b, GLFW_RELEASE, mods, a[2], a[3]);
    } else if (!strcmp(cmd, "key")) {
        if (na < 1) return fail(s, "usage: %s C", cmd);
        if (!strcmp(args[0], "escape")) view_special_key(v, GLFW_KEY_ESCAPE);
        else if (!strcmp(args[0], "f1")) view_special_key(v, GLFW_KEY_F1);
        else if (strlen(args[0]) == 1) view_char(v, (unsigned char)args[0][0]);
        else return fail(s, "unknown key '%s'", args[0]);
    } else if (!strcmp(cmd, "menu")) {
        if (na < 1) return fail(s, "usage: %s ENTRY[/ENTRY]", cmd);
        /* labels may contain spaces: join the words again */
        char path[512] = "";
        for (int i = 0; i < na; i++) {
            if (i) strncat(path, " ", sizeof path - strlen(path) - 1);
            strncat(path, args[i], sizeof path - strlen(path) - 1);
        }
        return menu_select(v, s, path);
    } else if (!strcmp(cmd, "wait-render")) {
        s->waiting_render = 1;
    } else if (!strcmp(cmd, "wait-progress")) {
        if (na < 1 || atol(args[0]) < 1) return fail(s, "usage: %s N (pixels, N >= 1)", cmd);
        s->waiting_pixels = atol(args[0]);
    } else if (!strcmp(cmd, "sleep")) {
        s->sleep_until = rt_now() + a[0];
    } else if (!strcmp(cmd, "expect-mode")) {
        static const char *const modes[] = {"preview", "rendering", "image"};
        if (na < 1 || strcmp(args[0], modes[v->mode]) != 0) return fail(s, "the window is in mode %s", modes[v->mode]);
    } else if (!strcmp(cmd, "save-image")) {
        if (na < 1 || view_save_image(v, args[0])) return fail(s, "save-image %s failed", na ? args[0] : "");
    } else if (!strcmp(cmd, "save-ray")) {
        if (na < 1 || view_save_rayfile(v, args[0])) return fail(s, "save-ray %s failed", na ? args[0] : "");
    } else if (!strcmp(cmd, "save-window")) {
        if (na < 1 || save_window(v, args[0])) return fail(s, "save-window %s failed", na ? args[0] : "");
    } else if (!strcmp(cmd, "save-mask")) {
        if (na < 1 || save_mask(v, args[0])) return fail(s, "save-mask %s failed", na ? args[0] : "");
    } else if (!strcmp(cmd, "dump-camera")) {
        if (na < 1 || dump_camera(v, args[0])) return fail(s, "dump-camera %s failed", na ? args[0] : "");
    } else if (!strcmp(cmd, "dump-stats")) {
        if (na < 1 || v->worker.started || dump_stats(v, args[0]))
            return fail(s, "dump-stats %s failed (after wait-render)", na ? args[0] : "");
    } else if (!strcmp(cmd, "quit")) {
        v->quit = 1;
    } else {
        return fail(s, "unknown command '%s'", cmd);
    }
    return 0;
}

int view_script_step(rt_view *v, view_script *s)
{
    while (s->pos < s->n || s->waiting_render || s->waiting_pixels) {
        if (s->waiting_pixels) {
            if (v->mode == MODE_RENDERING && v->pixels_done < s->waiting_pixels) return 0;
            s->waiting_pixels = 0;
            continue;
        }
        if (s->waiting_render) {
            if (v->mode == MODE_RENDERING || v->worker.started) return 0;
            s->waiting_render = 0;
            continue;
        }
        if (s->sleep_until > 0) {
            if (rt_now() < s->sleep_until) return 0;
            s->sleep_until = 0;
        }
        char *line = strdup(s->lines[s->pos++]);
        if (!line) return -1;
        int r = run_line(v, s, line);
        free(line);
        if (r) return -1;
        if (v->quit) return 0;
        if (s->waiting_render || s->waiting_pixels || s->sleep_until > 0) return 0;
    }
    return 0;
}
