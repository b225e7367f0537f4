#include "util/basis.h"

#include <math.h>
#include <string.h>

static double norm3(const double v[3]) { return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

int rt_normalize3(double v[3])
{
    double n = norm3(v);
    if (!(n > 0) || !isfinite(n)) return -1;
    for (int i = 0; i < 3; i++) v[i] /= n;
    return 0;
}

static void cross3(const double a[3], const double b[3], double out[3])
{
    double r[3] = {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
    memcpy(out, r, sizeof r);
}

int rt_camera_basis(const double dir[3], const double up[3], double fdir[3], double fright[3], double fup[3])
{
    double f[3], u[3], r[3];
    memcpy(f, dir, sizeof f);
    memcpy(u, up, sizeof u);
    if (rt_normalize3(f) != 0) return RT_BASIS_DIR_ZERO;
    if (rt_normalize3(u) != 0) return RT_BASIS_UP_ZERO;
    cross3(f, u, r);
    if (!(norm3(r) > 1e-6)) return RT_BASIS_PARALLEL;
    rt_normalize3(r);
    memcpy(fdir, f, sizeof f);
    memcpy(fright, r, sizeof r);
    cross3(r, f, fup);
    return RT_BASIS_OK;
}
