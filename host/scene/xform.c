/* 4x4 matrix helpers of scene.h: row-major, column vectors (p' = M p). */
#include <math.h>
#include <string.h>

#include "scene/scene.h"

void rt_mat4_identity(rt_mat4 *m)
{
    memset(m, 0, sizeof *m);
    m->m[0] = m->m[5] = m->m[10] = m->m[15] = 1.0;
}

void rt_mat4_mul(const rt_mat4 *a, const rt_mat4 *b, rt_mat4 *out)
{
    rt_mat4 r; /* out may alias a or b */
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++) {
            double s = 0;
            for (int k = 0; k < 4; k++) s += a->m[4 * i + k] * b->m[4 * k + j];
            r.m[4 * i + j] = s;
        }
    *out = r;
}

void rt_mat4_translate(double x, double y, double z, rt_mat4 *out)
{
    rt_mat4_identity(out);
    out->m[3] = x;
    out->m[7] = y;
    out->m[11] = z;
}

void rt_mat4_scale(double x, double y, double z, rt_mat4 *out)
{
    rt_mat4_identity(out);
    out->m[0] = x;
    out->m[5] = y;
    out->m[10] = z;
}

/* Rodrigues: R = cos(t) I + sin(t) [k]x + (1 - cos(t)) k k^T, counter-clockwise
 * about k seen from its tip (right-handed). */
int rt_mat4_rotate(double deg, double ax, double ay, double az, rt_mat4 *out)
{
    double len = sqrt(ax * ax + ay * ay + az * az);
    if (!(len > 0) || !isfinite(len)) return -1;
    double x = ax / len, y = ay / len, z = az / len;
    double t = deg * (3.14159265358979323846 / 180.0);
    double c = cos(t), s = sin(t), k = 1.0 - c;
    rt_mat4_identity(out);
    double *m = out->m;
    m[0] = c + x * x * k;
    m[1] = x * y * k - z * s;
    m[2] = x * z * k + y * s;
    m[4] = y * x * k + z * s;
    m[5] = c + y * y * k;
    m[6] = y * z * k - x * s;
    m[8] = z * x * k - y * s;
    m[9] = z * y * k + x * s;
    m[10] = c + z * z * k;
    return 0;
}

int rt_mat4_inverse_affine(const rt_mat4 *a, rt_mat4 *out)
{
    const double *m = a->m;
    /* cofactors of the upper-left 3x3 */
    double c00 = m[5] * m[10] - m[6] * m[9];
    double c01 = m[6] * m[8] - m[4] * m[10];
    double c02 = m[4] * m[9] - m[5] * m[8];
    double det = m[0] * c00 + m[1] * c01 + m[2] * c02;
    /* singular relative to the size of the rows, so the test does not depend on the scene's scale */
    double r0 = sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
    double r1 = sqrt(m[4] * m[4] + m[5] * m[5] + m[6] * m[6]);
    double r2 = sqrt(m[8] * m[8] + m[9] * m[9] + m[10] * m[10]);
    if (!isfinite(det) || !(fabs(det) > 1e-12 * r0 * r1 * r2)) return -1;
    double inv[9];
    inv[0] = c00 / det;
    inv[1] = (m[2] * m[9] - m[1] * m[10]) / det;
    inv[2] = (m[1] * m[6] - m[2] * m[5]) / det;
    inv[3] = c01 / det;
    inv[4] = (m[0] * m[10] - m[2] * m[8]) / det;
    inv[5] = (m[2] * m[4] - m[0] * m[6]) / det;
    inv[6] = c02 / det;
    inv[7] = (m[1] * m[8] - m[0] * m[9]) / det;
    inv[8] = (m[0] * m[5] - m[1] * m[4]) / det;
    double t[3] = {m[3], m[7], m[11]};
    rt_mat4 r;
    rt_mat4_identity(&r);
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++) r.m[4 * i + j] = inv[3 * i + j];
        r.m[4 * i + 3] = -(inv[3 * i] * t[0] + inv[3 * i + 1] * t[1] + inv[3 * i + 2] * t[2]);
    }
    *out = r;
    return 0;
}

void rt_mat4_apply_point(const rt_mat4 *a, const double p[3], double out[3])
{
    const double *m = a->m;
    double r[3];
    for (int i = 0; i < 3; i++) r[i] = m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3];
    memcpy(out, r, sizeof r);
}

void rt_mat4_apply_vector(const rt_mat4 *a, const double v[3], double out[3])
{
    const double *m = a->m;
    double r[3];
    for (int i = 0; i < 3; i++) r[i] = m[4 * i] * v[0] + m[4 * i + 1] * v[1] + m[4 * i + 2] * v[2];
    memcpy(out, r, sizeof r);
}
