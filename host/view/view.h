/* Interactive mode: a GLFW window with a legacy-OpenGL preview of
 * the scene for placing the camera, an in-window menu, and ray tracing into
 * the window on a worker thread. docs/interactive.md is the user's guide.
 *
 * Threads: everything here runs on the main thread (GLFW and OpenGL), except
 * worker.c's render thread, which only touches its view_worker.
 */
#ifndef RT_VIEW_H
#define RT_VIEW_H

#include <signal.h>
#include <stdatomic.h>
#include <stddef.h>

#include <pthread.h>

#define GLFW_INCLUDE_NONE
#include <GL/gl.h>
#include <GLFW/glfw3.h>

#include "api/options.h"
#include "api/rt.h"
#include "scene/scene.h"

#define VIEW_TITLE "hmc cs155 ray tracer"
#define VIEW_MIN_SIDE 64          /* rt-cli.md 3: the window is never smaller */
#define VIEW_ROTATE_RATE 0.01     /* radians per pixel */
#define VIEW_MOVE_RATE 0.05       /* scene units per pixel */
#define VIEW_NEAR 0.1             /* gluPerspective of the original preview */
#define VIEW_FAR 500.0
#define VIEW_MAX_GL_LIGHTS 8

/* ---- camera controls (controls.c): pure functions of the pose at press ---- */

/* Recomputes fdir/fright/fup from dir/up exactly as the parser does. Returns -1 if degenerate. */
int view_camera_frame(rt_camera *c);
/* left-drag: yaw about the pressed up vector by RATE*dx, pitch about the pressed right vector by RATE*dy */
void view_rotate(const rt_camera *c0, double dx, double dy, rt_camera *out);
/* shift + left-drag: roll about the viewing direction, RATE*dx, the scene turning clockwise for dx > 0 */
void view_roll(const rt_camera *c0, double dx, rt_camera *out);
/* middle-drag: the camera moves against the mouse in its right/up plane */
void view_pan(const rt_camera *c0, double dx, double dy, rt_camera *out);
/* shift + middle-drag: forward for dy < 0 (dragging up) */
void view_dolly(const rt_camera *c0, double dy, rt_camera *out);

/* ---- preview (preview.c, tessellate.c) ---- */

typedef struct view_gl_texture {
    const rt_image *img;
    GLuint id;
} view_gl_texture;

typedef struct view_preview {
    GLuint lists; /* two display lists: lists (opaque), lists + 1 (transparent) */
    int built;
    int has_transparent;
    view_gl_texture *textures;
    int ntextures;
    int nlights_ignored; /* scene lights beyond VIEW_MAX_GL_LIGHTS */
} view_preview;

typedef struct view_toggles {
    int lighting, transforms, textures, transparency, culling;
} view_toggles;

/* (Re)compiles the display lists of `scene` (NULL: empty). */
void view_preview_build(view_preview *p, const rt_scene *scene, const view_toggles *t);
void view_preview_free(view_preview *p);
/* Draws the scene from `cam` into the current viewport of w x h pixels (the image size). */
void view_preview_draw(const view_preview *p, const rt_scene *scene, const rt_camera *cam, const view_toggles *t,
                       int w, int h);

/* Tessellated primitives in object coordinates, with normals and texture
 * coordinates, counter-clockwise seen from outside (tessellate.c). */
void view_draw_shape(const rt_shape *s);

/* ---- bitmap font (font.c) ---- */

#define VIEW_FONT_W 6  /* advance in pixels */
#define VIEW_FONT_H 12 /* line height */
/* Draws text with its top-left corner at window pixel (x, y), y down, in a
 * window of height winh, in the current colour. Needs an ortho projection. */
void view_text(int x, int y, int winh, const char *text);

/* ---- menu (menu.c) ---- */

typedef enum view_action {
    ACT_NONE = 0,
    ACT_OPEN, ACT_RELOAD, ACT_SAVE_IMAGE, ACT_SAVE_RAY,
    ACT_RAYTRACE, ACT_SIZE, ACT_JITTER, ACT_SHADOW_RAYS, ACT_DEPTH, ACT_CONTRIBUTION,
    ACT_BLUR_RAYS, ACT_FISHEYE, ACT_LIGHT_RADIUS, ACT_SEED,
    ACT_TOGGLE_LIGHTING, ACT_TOGGLE_TRANSFORMS, ACT_TOGGLE_TEXTURES, ACT_TOGGLE_BUMP, ACT_TOGGLE_TRANSPARENCY,
    ACT_TOGGLE_CULLING, ACT_TOGGLE_COLOR_SHADOWS, ACT_TOGGLE_PROGRESSIVE,
    ACT_PRINT_OPTIONS, ACT_HELP, ACT_QUIT,
    ACT_SUBMENU /* an entry that opens a submenu */
} view_action;

typedef struct view_menu_item {
    const char *label;
    const char *key; /* the documented key, shown on the right */
    view_action action;
    const struct view_menu_item *sub; /* ACT_SUBMENU */
    int nsub;
} view_menu_item;

typedef struct view_menu_level {
    const view_menu_item *items;
    int n;
    int x, y, w, h; /* window pixels, y down */
    int hover;      /* -1 none */
} view_menu_level;

typedef struct view_menu {
    int open;
    view_menu_level level[2]; /* top menu and at most one submenu */
    int nlevels;
    double press_x, press_y; /* where the right button opened it */
    int right_held;
} view_menu;

void view_menu_open(view_menu *m, double x, double y, int winw, int winh);
/* Pointer motion: updates hover and opens submenus. */
void view_menu_motion(view_menu *m, double x, double y, int winw, int winh);
/* The actionable item under (x, y), ACT_NONE if none (submenu headers are none). */
view_action view_menu_hit(const view_menu *m, double x, double y);
/* Centre of the entry `label` in level `lvl` (for the test hook); -1 if absent. */
int view_menu_find(const view_menu *m, int lvl, const char *label, double *x, double *y);
int view_menu_inside(const view_menu *m, double x, double y);
void view_menu_draw(const view_menu *m, int winw, int winh);

/* ---- ray tracing worker (worker.c) ---- */

typedef struct view_worker {
    pthread_t thread;
    int started;             /* a thread exists and is not yet joined */
    atomic_int finished;     /* set by the thread at its end */
    atomic_long done;        /* pixels finished, in row-major order */
    volatile sig_atomic_t stop;
    int w, h;
    float *rgb;              /* w*h*3, row 0 on top; filled as tiles finish */
    rt_session *session;     /* the view's; only the thread uses it until joined */
    int rc;                  /* 0, or 1/2 with err */
    char err[2048];
    rt_render_stats stats;
    double seconds;
    int quiet;
} view_worker;

/* Starts rendering the session on a new thread. */
int view_worker_start(view_worker *wk, rt_session *session, int w, int h, int quiet);
/* Joins a finished (or stopped) worker; returns its rc. */
int view_worker_join(view_worker *wk);
void view_worker_free(view_worker *wk);

/* ---- the window (view_main.c, commands.c, script.c) ---- */

typedef enum view_mode { MODE_PREVIEW = 0, MODE_RENDERING, MODE_IMAGE } view_mode;

typedef struct view_script view_script;

typedef struct rt_view {
    GLFWwindow *win;
    rt_options opts;               /* current render settings; strings are owned copies below */
    char source[RT_PATH_MAX];      /* current scene file, "" = none */
    rt_scene *scene;               /* for the preview */
    rt_session *session;           /* for raytraces: opened at the first, closed when a scene loads */
    rt_camera cam;
    view_toggles toggles;
    view_preview preview;
    int preview_dirty;

    /* mouse drag: button (-1 none), shift sampled at press, pose at press */
    int drag_button, drag_shift;
    double drag_x0, drag_y0;
    rt_camera drag_cam0;
    double mouse_x, mouse_y;

    view_menu menu;

    view_mode mode;
    view_worker worker;
    int progressive;               /* !-p */
    float *image;                  /* the finished ray-traced image (MODE_IMAGE) */
    unsigned char *pixels;         /* 8-bit copy for drawing */
    long pixels_done;

    view_script *script;
    int quit, exit_code;
    int redraw;
} rt_view;

int rt_view_main(const rt_options *opts);

/* view_main.c */
void view_redraw(rt_view *v);
void view_draw_frame(rt_view *v); /* into the back buffer, no swap */
void view_mouse_button(rt_view *v, int button, int action, int mods, double x, double y);
void view_mouse_move(rt_view *v, double x, double y);
void view_char(rt_view *v, unsigned int codepoint);
void view_special_key(rt_view *v, int key);
void view_camera_changed(rt_view *v);
void view_set_size(rt_view *v, int w, int h);
int view_load(rt_view *v, const char *path);
void view_cancel_render(rt_view *v);
void view_poll_worker(rt_view *v);

/* commands.c: menu and key actions; values are read from the terminal
 * (stdin), or from the script's queued "input" lines */
void view_run_action(rt_view *v, view_action a);
view_action view_key_action(unsigned int ch);
int view_start_raytrace(rt_view *v);
int view_save_image(rt_view *v, const char *path);
int view_save_rayfile(rt_view *v, const char *path);
int view_read_line(rt_view *v, const char *prompt, char *buf, size_t n);
void view_print_help(void);

/* script.c: the test hook, RT_VIEW_SCRIPT=file */
view_script *view_script_open(const char *path);
void view_script_free(view_script *s);
/* Runs commands until one has to wait (wait-render, sleep) or the script ends.
 * Returns 0 to go on, or -1 on a script error (the message is printed). */
int view_script_step(rt_view *v, view_script *s);
int view_script_done(const view_script *s);
/* A queued "input" line for the next prompt, if any. */
int view_script_input(view_script *s, char *buf, size_t n);

#endif
