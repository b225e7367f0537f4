/* Camera controls of the interactive window (rt-cli.md 3, extensions.md 8.7).
 *
 * Every drag starts from the pose at the moment the button was pressed
 * (c0) and applies the total motion (dx, dy) in window pixels, x right and
 * y down, so the angles and distances add up from the press:
 *
 *   left-drag          d, u rotated by Rup(0.01 dx) * Rright(0.01 dy)
 *                      (yaw about the pressed up vector, pitch about the
 *                      pressed right vector): dragging right turns the
 *                      camera left, dragging up pitches it down
 *   shift + left       u rotated about d by -0.01 dx: dragging right rolls
 *                      the camera's head to the left, the scene clockwise
 *   middle-drag        eye - 0.05 dx right + 0.05 dy up: the scene follows
 *                      the mouse
 *   shift + middle     eye - 0.05 dy d: dragging up moves forward
 *
 * Rotations are right-handed (Rodrigues) about unit axes; the results keep
 * dir and up as the new #camera vectors, and the frame is then rebuilt as
 * the parser builds it, so the ray tracer and Save RayFile see the same
 * camera.
 */
#include <math.h>
#include <string.h>

#include "view/view.h"
#include "util/basis.h"

static void cross(const double a[3], const double b[3], double o[3])
{
    double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(o, r, sizeof r);
}

/* rt_camera_basis: the parser's and rt_session_set_camera's frame. */
int view_camera_frame(rt_camera *c)
{
    double f[3], r[3], u[3];
    if (rt_camera_basis(c->dir, c->up, f, r, u) != RT_BASIS_OK) return -1;
    memcpy(c->fdir, f, sizeof f);
    memcpy(c->fright, r, sizeof r);
    memcpy(c->fup, u, sizeof u);
    return 0;
}

/* v rotated by angle a (radians, right-handed) about the unit axis k */
static void rotate(const double v[3], const double k[3], double a, double out[3])
{
    double kv[3], c = cos(a), s = sin(a);
    cross(k, v, kv);
    double d = k[0] * v[0] + k[1] * v[1] + k[2] * v[2];
    double r[3];
    for (int i = 0; i < 3; i++) r[i] = v[i] * c + kv[i] * s + k[i] * d * (1 - c);
    memcpy(out, r, sizeof r);
}

static void finish(const rt_camera *c0, rt_camera *out, const double dir[3], const double up[3], const double eye[3])
{
    rt_camera c = *c0;
    memcpy(c.dir, dir, sizeof c.dir);
    memcpy(c.up, up, sizeof c.up);
    memcpy(c.eye, eye, sizeof c.eye);
    if (view_camera_frame(&c) == 0) *out = c; /* a degenerate result keeps the old pose */
    else *out = *c0;
}

void view_rotate(const rt_camera *c0, double dx, double dy, rt_camera *out)
{
    double d[3], u[3];
    rotate(c0->fdir, c0->fright, VIEW_ROTATE_RATE * dy, d);
    rotate(c0->fup, c0->fright, VIEW_ROTATE_RATE * dy, u);
    rotate(d, c0->fup, VIEW_ROTATE_RATE * dx, d);
    rotate(u, c0->fup, VIEW_ROTATE_RATE * dx, u);
    finish(c0, out, d, u, c0->eye);
}

void view_roll(const rt_camera *c0, double dx, rt_camera *out)
{
    double u[3];
    rotate(c0->fup, c0->fdir, -VIEW_ROTATE_RATE * dx, u);
    finish(c0, out, c0->dir, u, c0->eye);
}

void view_pan(const rt_camera *c0, double dx, double dy, rt_camera *out)
{
    double e[3];
    for (int i = 0; i < 3; i++)
        e[i] = c0->eye[i] - VIEW_MOVE_RATE * dx * c0->fright[i] + VIEW_MOVE_RATE * dy * c0->fup[i];
    finish(c0, out, c0->dir, c0->up, e);
}

void view_dolly(const rt_camera *c0, double dy, rt_camera *out)
{
    double e[3];
    for (int i = 0; i < 3; i++) e[i] = c0->eye[i] - VIEW_MOVE_RATE * dy * c0->fdir[i];
    finish(c0, out, c0->dir, c0->up, e);
}
