/* Tessellated primitives for the preview, in each shape's own coordinates
 * (the group matrices are on the GL modelview stack). Every face is
 * counter-clockwise seen from outside, so backface culling works; normals
 * are the exact surface normals at the vertices; texture coordinates follow
 * extensions.md 8.5 (v = 0 at the top of the picture, which is row 0 of the
 * uploaded texture, so t = v). Geometry conventions: ray-format.md 6. */
#define _DEFAULT_SOURCE
#include <math.h>

#include "view/view.h"

#define SLICES 32       /* around the z axis */
#define STACKS 16       /* sphere, pole to pole */
#define TORUS_MAJOR 48
#define TORUS_MINOR 24

typedef void (*surface_fn)(const double *d, double a, double b, double p[3], double n[3], double uv[2]);

/* A parametric patch over [0,1]^2: a runs to the right and b upwards as
 * seen from outside, so (a0,b0) (a1,b0) (a1,b1) (a0,b1) is counter-clockwise. */
static void surface(surface_fn f, const double *d, int na, int nb)
{
    glBegin(GL_QUADS);
    for (int j = 0; j < nb; j++)
        for (int i = 0; i < na; i++) {
            static const int corner[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
            for (int k = 0; k < 4; k++) {
                double p[3], n[3], uv[2];
                f(d, (double)(i + corner[k][0]) / na, (double)(j + corner[k][1]) / nb, p, n, uv);
                glTexCoord2d(uv[0], uv[1]);
                glNormal3dv(n);
                glVertex3dv(p);
            }
        }
    glEnd();
}

/* angle about +z measured as for texture u: phi = pi/2 + 2 pi a */
static double phi_of(double a) { return M_PI / 2 + 2 * M_PI * a; }

static void sphere_fn(const double *d, double a, double b, double p[3], double n[3], double uv[2])
{
    double phi = phi_of(a), lat = -M_PI / 2 + M_PI * b;
    n[0] = cos(lat) * cos(phi), n[1] = cos(lat) * sin(phi), n[2] = sin(lat);
    for (int k = 0; k < 3; k++) p[k] = d[k] + d[3] * n[k];
    uv[0] = a, uv[1] = 1 - b;
}

static void cylinder_fn(const double *d, double a, double b, double p[3], double n[3], double uv[2])
{
    double phi = phi_of(a);
    n[0] = cos(phi), n[1] = sin(phi), n[2] = 0;
    p[0] = d[0] + d[3] * n[0], p[1] = d[1] + d[3] * n[1], p[2] = d[2] + d[4] * b;
    uv[0] = a, uv[1] = 1 - b;
}

static void cone_fn(const double *d, double a, double b, double p[3], double n[3], double uv[2])
{
    double phi = phi_of(a), r = d[3], h = d[4];
    double rr = r * (1 - b), len = sqrt(h * h + r * r);
    n[0] = h * cos(phi) / len, n[1] = h * sin(phi) / len, n[2] = r / len;
    p[0] = d[0] + rr * cos(phi), p[1] = d[1] + rr * sin(phi), p[2] = d[2] + h * b;
    uv[0] = a, uv[1] = 1 - b;
}

static void torus_fn(const double *d, double a, double b, double p[3], double n[3], double uv[2])
{
    double phi = phi_of(a), psi = 2 * M_PI * b, R = d[3], r = d[4];
    n[0] = cos(psi) * cos(phi), n[1] = cos(psi) * sin(phi), n[2] = sin(psi);
    p[0] = d[0] + (R + r * cos(psi)) * cos(phi);
    p[1] = d[1] + (R + r * cos(psi)) * sin(phi);
    p[2] = d[2] + r * sin(psi);
    uv[0] = a, uv[1] = b;
}

/* A disk of radius r at height z about (cx, cy), facing +z (up) or -z. */
static void disk(double cx, double cy, double z, double r, int up)
{
    glBegin(GL_TRIANGLE_FAN);
    glNormal3d(0, 0, up ? 1 : -1);
    glTexCoord2d(0.5, 0.5);
    glVertex3d(cx, cy, z);
    for (int i = 0; i <= SLICES; i++) {
        double a = (double)(up ? i : SLICES - i) / SLICES, phi = phi_of(a);
        double x = cos(phi), y = sin(phi);
        glTexCoord2d(0.5 + x / 2, 0.5 - y / 2);
        glVertex3d(cx + r * x, cy + r * y, z);
    }
    glEnd();
}

static void box(const double *d)
{
    /* per face: normal axis and sign, then the in-face right and up axes
     * (right x up = outward normal) with their signs */
    static const int faces[6][6] = {
        {0, 1, 1, 1, 2, 1},  /* +x: right +y, up +z */
        {0, -1, 1, -1, 2, 1}, /* -x: right -y, up +z */
        {1, 1, 0, -1, 2, 1}, /* +y: right -x, up +z */
        {1, -1, 0, 1, 2, 1}, /* -y: right +x, up +z */
        {2, 1, 0, 1, 1, 1},  /* +z: right +x, up +y */
        {2, -1, 0, -1, 1, 1}, /* -z: right -x, up +y */
    };
    glBegin(GL_QUADS);
    for (int f = 0; f < 6; f++) {
        const int *F = faces[f];
        double n[3] = {0, 0, 0};
        n[F[0]] = F[1];
        glNormal3dv(n);
        static const int corner[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
        for (int k = 0; k < 4; k++) {
            double p[3];
            p[F[0]] = d[F[0]] + 0.5 * F[1] * d[3 + F[0]];
            double sr = corner[k][0] ? 0.5 : -0.5, su = corner[k][1] ? 0.5 : -0.5;
            p[F[2]] = d[F[2]] + sr * F[3] * d[3 + F[2]];
            p[F[4]] = d[F[4]] + su * F[5] * d[3 + F[4]];
            glTexCoord2d(corner[k][0], 1 - corner[k][1]);
            glVertex3dv(p);
        }
    }
    glEnd();
}

static void triangle(const rt_shape *s)
{
    const double *v = s->data;
    double e1[3], e2[3], n[3];
    for (int k = 0; k < 3; k++) e1[k] = v[3 + k] - v[k], e2[k] = v[6 + k] - v[k];
    n[0] = e1[1] * e2[2] - e1[2] * e2[1];
    n[1] = e1[2] * e2[0] - e1[0] * e2[2];
    n[2] = e1[0] * e2[1] - e1[1] * e2[0];
    double len = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    if (len > 0)
        for (int k = 0; k < 3; k++) n[k] /= len;
    static const double plain_uv[6] = {0, 0, 1, 0, 0, 1};
    const double *uv = s->has_uv ? v + 9 : plain_uv;
    glBegin(GL_TRIANGLES);
    glNormal3dv(n);
    for (int i = 0; i < 3; i++) {
        glTexCoord2d(uv[2 * i], uv[2 * i + 1]);
        glVertex3dv(v + 3 * i);
    }
    glEnd();
}

void view_draw_shape(const rt_shape *s)
{
    const double *d = s->data;
    switch (s->kind) {
    case RT_SHAPE_SPHERE: surface(sphere_fn, d, SLICES, STACKS); break;
    case RT_SHAPE_TRIANGLE: triangle(s); break;
    case RT_SHAPE_BOX: box(d); break;
    case RT_SHAPE_CYLINDER:
        surface(cylinder_fn, d, SLICES, 1);
        if (s->closed) {
            disk(d[0], d[1], d[2], d[3], 0);
            disk(d[0], d[1], d[2] + d[4], d[3], 1);
        }
        break;
    case RT_SHAPE_CONE:
        surface(cone_fn, d, SLICES, 8);
        if (s->closed) disk(d[0], d[1], d[2], d[3], 0);
        break;
    case RT_SHAPE_TORUS: surface(torus_fn, d, TORUS_MAJOR, TORUS_MINOR); break;
    default: break;
    }
}
