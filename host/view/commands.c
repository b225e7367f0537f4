/* Menu and key actions. As in the original, values are typed on the
 * terminal the program was started from: prompts go to stderr and answers
 * are read from stdin, a whole line each (the window waits meanwhile). The
 * test hook can queue answers with "input" lines instead. Every action
 * prints "done!" when it finishes. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "image/image.h"
#include "scene/write.h"
#include "view/view.h"

view_action view_key_action(unsigned int ch)
{
    switch (ch) {
    case 'o': return ACT_OPEN;
    case 'l': return ACT_RELOAD;
    case 'i': return ACT_SAVE_IMAGE;
    case 'w': return ACT_SAVE_RAY;
    case 'r': return ACT_RAYTRACE;
    case 'z': return ACT_SIZE;
    case 'j': return ACT_JITTER;
    case 'h': return ACT_SHADOW_RAYS;
    case 'd': return ACT_DEPTH;
    case 'c': return ACT_CONTRIBUTION;
    case 'f': return ACT_BLUR_RAYS;
    case 'e': return ACT_FISHEYE;
    case 'a': return ACT_LIGHT_RADIUS;
    case 's': return ACT_SEED;
    case '1': return ACT_TOGGLE_LIGHTING;
    case '2': return ACT_TOGGLE_TRANSFORMS;
    case '3': return ACT_TOGGLE_TEXTURES;
    case '4': case 'b': return ACT_TOGGLE_BUMP;
    case '5': return ACT_TOGGLE_TRANSPARENCY;
    case '6': return ACT_TOGGLE_CULLING;
    case '7': case 'k': return ACT_TOGGLE_COLOR_SHADOWS;
    case '8': return ACT_TOGGLE_PROGRESSIVE;
    case 'p': return ACT_PRINT_OPTIONS;
    case '?': return ACT_HELP;
    case 'q': case 'Q': return ACT_QUIT;
    default: return ACT_NONE;
    }
}

void view_print_help(void)
{
    fputs("mouse and keyboard (rt-cli.md section 3; docs/interactive.md):\n"
          "  left-drag             rotate: horizontal about the camera's up vector, vertical about its\n"
          "                        right vector, 0.01 rad per pixel (the scene follows the mouse)\n"
          "  shift + left-drag     roll about the viewing direction, 0.01 rad per pixel\n"
          "  middle-drag           move in the camera's right/up plane, 0.05 units per pixel\n"
          "  shift + middle-drag   move along the viewing direction: up = forward, 0.05 units per pixel\n"
          "  right button          menu (press, move, release on an entry; or click, then click an entry)\n"
          "  Esc                   close the menu, or stop a raytrace\n"
          "keys:\n"
          "  File:    o open   l reload   i save image   w save rayfile\n"
          "  Render:  r raytrace   z image size   j jittering   h shadow rays   d recursive depth\n"
          "           c contribution limit   f focal blur rays   e fisheye angle   a light radius   s seed\n"
          "  Options: 1 lighting   2 transforms   3 textures   4/b bump maps   5 transparency\n"
          "           6 backface culling   7/k color shadows   8 progressive display\n"
          "  p print options   ? or F1 help   q/Q quit\n"
          "values are typed on the terminal rt was started from.\n"
          "see the rt manual for more detail.\n",
          stderr);
}

int view_read_line(rt_view *v, const char *prompt, char *buf, size_t n)
{
    fputs(prompt, stderr);
    fflush(stderr);
    if (v->script && view_script_input(v->script, buf, n) == 0) {
        fprintf(stderr, "%s\n", buf);
        return 0;
    }
    if (!fgets(buf, (int)n, stdin)) {
        fputs("\n(no input)\n", stderr);
        clearerr(stdin);
        return -1;
    }
    buf[strcspn(buf, "\r\n")] = 0;
    return 0;
}

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t') s++;
    size_t n = strlen(s);
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t')) s[--n] = 0;
    return s;
}

static int read_int(rt_view *v, const char *prompt, long lo, long hi, int *out)
{
    char buf[256];
    if (view_read_line(v, prompt, buf, sizeof buf)) return -1;
    char *s = trim(buf), *end;
    errno = 0;
    long x = strtol(s, &end, 10);
    if (end == s || *trim(end) || errno || x < lo || x > hi) {
        fprintf(stderr, "rt: '%s' is not an integer in [%ld, %ld]; nothing changed\n", s, lo, hi);
        return -1;
    }
    *out = (int)x;
    return 0;
}

static int read_double(rt_view *v, const char *prompt, double lo, double hi, double *out)
{
    char buf[256];
    if (view_read_line(v, prompt, buf, sizeof buf)) return -1;
    char *s = trim(buf), *end;
    double x = strtod(s, &end);
    if (end == s || *trim(end) || !isfinite(x) || x < lo || x > hi) {
        fprintf(stderr, "rt: '%s' is not a number in [%g, %g]; nothing changed\n", s, lo, hi);
        return -1;
    }
    *out = x;
    return 0;
}

/* one word, as the original's file-name prompts */
static int read_word(rt_view *v, const char *prompt, char *out, size_t n)
{
    char buf[RT_PATH_MAX];
    if (view_read_line(v, prompt, buf, sizeof buf)) return -1;
    char *s = trim(buf);
    s[strcspn(s, " \t")] = 0;
    if (!*s) return -1;
    snprintf(out, n, "%s", s);
    return 0;
}

int view_save_image(rt_view *v, const char *path)
{
    if (v->mode != MODE_IMAGE || !v->image) {
        fprintf(stderr, "no image to save\n");
        return -1;
    }
    if (rt_image_format_from_path(path) == RT_FMT_UNKNOWN) {
        fprintf(stderr, "couldn't save image to %s (use .bmp, .ppm, .png or .pfm)\n", path);
        return -1;
    }
    char err[1024];
    if (rt_image_write(path, v->opts.width, v->opts.height, v->image, err, sizeof err)) {
        fprintf(stderr, "couldn't save image to %s: %s\n", path, err);
        return -1;
    }
    fprintf(stderr, "Writing %s\n", path);
    return 0;
}

int view_save_rayfile(rt_view *v, const char *path)
{
    if (!v->scene) {
        fprintf(stderr, "no scene to save\n");
        return -1;
    }
    char err[1024];
    if (rt_scene_write_file(v->scene, &v->cam, path, err, sizeof err)) {
        fprintf(stderr, "couldn't save rayfile to %s: %s\n", path, err);
        return -1;
    }
    fprintf(stderr, "Writing %s\n", path);
    return 0;
}

/* Renders on the view's session: opened at the first raytrace of a scene,
 * then given the current settings and camera, so a raytrace after a camera
 * move or a changed setting neither parses nor packs the scene again. */
int view_start_raytrace(rt_view *v)
{
    if (!v->scene) {
        fprintf(stderr, "no scene loaded (File > Open, key o)\n");
        return -1;
    }
    view_cancel_render(v);
    view_worker_free(&v->worker); /* the session is not in use while it is changed */
    char err[2048] = "";
    int rc = 0;
    if (!v->session) {
        rc = rt_session_open(&v->session, &v->opts, NULL, err, sizeof err);
        for (int i = 0; v->session && i < rt_session_ndiag(v->session); i++) {
            const char *d = rt_session_diag(v->session, i);
            if (strstr(d, ": error: ")) fprintf(stderr, "%s\n", d); /* warnings were shown when the scene was loaded */
        }
        if (rc && !err[0]) snprintf(err, sizeof err, "the scene could not be loaded");
    } else {
        rc = rt_session_set_options(v->session, &v->opts, err, sizeof err);
    }
    if (!rc && rt_session_set_camera(v->session, v->cam.eye, v->cam.dir, v->cam.up, v->cam.half_angle) != 0) {
        snprintf(err, sizeof err, "the camera is degenerate (up parallel to the viewing direction)");
        rc = 2;
    }
    if (rc) {
        fprintf(stderr, "rt: error: %s\n", err);
        rt_session_close(v->session);
        v->session = NULL;
        return -1;
    }
    if (view_worker_start(&v->worker, v->session, v->opts.width, v->opts.height, v->opts.quiet)) {
        fprintf(stderr, "rt: error: cannot start the render thread\n");
        return -1;
    }
    v->mode = MODE_RENDERING;
    v->pixels_done = 0;
    view_redraw(v);
    return 0;
}

static void toggle(rt_view *v, int *flag, const char *what, int rebuild)
{
    *flag = !*flag;
    fprintf(stderr, "%s %s\n", what, *flag ? "on" : "off");
    if (rebuild) v->preview_dirty = 1;
    view_redraw(v);
}

static void print_options(rt_view *v)
{
    char block[2048];
    rt_options_describe(&v->opts, block, sizeof block);
    fputs(block, stderr);
    const view_toggles *t = &v->toggles;
    fprintf(stderr,
            "       light radius: %g\n"
            "               seed: %d\n"
            "          bump maps: %s\n"
            "      color shadows: %s\n"
            "preview: lighting %s, transforms %s, textures %s, transparency %s, backface culling %s\n"
            "progressive display: %s\n",
            v->opts.light_radius, (int)v->opts.seed, v->opts.bump ? "on" : "off",
            v->opts.color_shadows ? "on" : "off", t->lighting ? "on" : "off", t->transforms ? "on" : "off",
            t->textures ? "on" : "off", t->transparency ? "on" : "off", t->culling ? "on" : "off",
            v->progressive ? "on" : "off");
}

void view_run_action(rt_view *v, view_action a)
{
    char path[RT_PATH_MAX];
    rt_options *o = &v->opts;
    int i;
    double x;
    switch (a) {
    case ACT_OPEN: {
        char buf[RT_PATH_MAX];
        if (view_read_line(v, "Open file (string) : ", buf, sizeof buf)) return;
        char *s = trim(buf);
        size_t n = strlen(s);
        if (n >= 2 && s[0] == '"' && s[n - 1] == '"') {
            s[n - 1] = 0;
            s++;
        }
        if (!*s || view_load(v, s)) return;
        break;
    }
    case ACT_RELOAD:
        if (!v->source[0]) {
            fprintf(stderr, "no scene loaded\n");
            return;
        }
        snprintf(path, sizeof path, "%s", v->source);
        if (view_load(v, path)) return;
        break;
    case ACT_SAVE_IMAGE:
        if (v->mode != MODE_IMAGE || !v->image) {
            fprintf(stderr, "no image to save\n");
            return;
        }
        if (read_word(v, "Save image (string: .bmp .ppm .png .pfm) : ", path, sizeof path) ||
            view_save_image(v, path))
            return;
        break;
    case ACT_SAVE_RAY:
        if (!v->scene) {
            fprintf(stderr, "no scene to save\n");
            return;
        }
        if (read_word(v, "Save RayFile (string) : ", path, sizeof path) || view_save_rayfile(v, path)) return;
        break;
    case ACT_RAYTRACE:
        if (view_start_raytrace(v)) return;
        return; /* done! comes when the image is finished */
    case ACT_SIZE: {
        char buf[256];
        fprintf(stderr, "image size: %d x %d\n", o->width, o->height);
        if (view_read_line(v, "Image size (int int) : ", buf, sizeof buf)) return;
        long w, h;
        char *end1, *end2;
        w = strtol(buf, &end1, 10);
        h = strtol(end1, &end2, 10);
        if (end1 == buf || end2 == end1 || *trim(end2) || w < 1 || h < 1 || w > RT_MAX_SIDE || h > RT_MAX_SIDE ||
            w * h > RT_MAX_PIXELS) {
            fprintf(stderr, "rt: width and height must be integers in [1, %d] (at most 2^28 pixels)\n", RT_MAX_SIDE);
            return;
        }
        view_set_size(v, (int)w, (int)h);
        break;
    }
    case ACT_JITTER:
        if (read_int(v, "Jitter rays (int) : ", 0, RT_MAX_SAMPLES, &i)) return;
        o->jitter = i;
        break;
    case ACT_SHADOW_RAYS:
        if (read_int(v, "Shadow rays (int) : ", 0, RT_MAX_SAMPLES, &i)) return;
        o->shadow_rays = i;
        break;
    case ACT_DEPTH:
        if (read_int(v, "Recursive depth (int) : ", 0, RT_MAX_DEPTH, &i)) return;
        o->depth = i;
        break;
    case ACT_CONTRIBUTION:
        if (read_double(v, "Contribution limit (double) : ", 0, 1e30, &x)) return;
        o->contribution = x;
        break;
    case ACT_BLUR_RAYS:
        if (read_int(v, "Focal blur rays (int) : ", 1, RT_MAX_SAMPLES, &i)) return;
        o->blur_rays = i;
        break;
    case ACT_FISHEYE:
        if (read_double(v, "Fisheye angle (double, degrees 0..180, 0 = off) : ", 0, 180, &x)) return;
        o->fisheye = x;
        break;
    case ACT_LIGHT_RADIUS:
        if (read_double(v, "Light radius (double) : ", 0, 1e30, &x)) return;
        o->light_radius = x;
        break;
    case ACT_SEED:
        if (read_int(v, "Seed (int) : ", INT_MIN, INT_MAX, &i)) return;
        o->seed = (unsigned)i;
        break;
    case ACT_TOGGLE_LIGHTING: toggle(v, &v->toggles.lighting, "Lights", 0); break;
    case ACT_TOGGLE_TRANSFORMS: toggle(v, &v->toggles.transforms, "Transforms", 1); break;
    case ACT_TOGGLE_TEXTURES: toggle(v, &v->toggles.textures, "Textures", 1); break;
    case ACT_TOGGLE_BUMP: toggle(v, &o->bump, "Bump maps", 0); break;
    case ACT_TOGGLE_TRANSPARENCY: toggle(v, &v->toggles.transparency, "Transparency", 0); break;
    case ACT_TOGGLE_CULLING: toggle(v, &v->toggles.culling, "Backface culling", 0); break;
    case ACT_TOGGLE_COLOR_SHADOWS: toggle(v, &o->color_shadows, "Color shadows", 0); break;
    case ACT_TOGGLE_PROGRESSIVE: toggle(v, &v->progressive, "Progressive display", 0); break;
    case ACT_PRINT_OPTIONS: print_options(v); break;
    case ACT_HELP: view_print_help(); break;
    case ACT_QUIT: v->quit = 1; return;
    default: return;
    }
    fprintf(stderr, "done!\n");
}
