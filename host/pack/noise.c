/* Host twin of kernels/pattern.cl: see the comment there for the algorithm. */
#include "pack/noise.h"

#include <math.h>

#include "perlin_perm.h"
#include "scene/expr.h"

static const unsigned char perm[256] = RT_PERLIN_PERM;

#define P(i) ((int)perm[(i) & 255])

static double fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }
static double lerp(double t, double a, double b) { return a + t * (b - a); }
static double clamp1(double v) { return v < -1 ? -1 : v > 1 ? 1 : v; }

static int cell(double x, int *X, double *f)
{
    if (!isfinite(x)) return 0;
    double fl = floor(x);
    *X = (int)(fl - 256.0 * floor(fl / 256.0));
    *f = x - fl;
    return 1;
}

static double grad1(int h, double x)
{
    h &= 15;
    double g = 1 + (h & 7);
    return (h & 8) ? -g * x : g * x;
}

static double grad2(int h, double x, double y)
{
    h &= 7;
    double u = h < 4 ? x : y, v = h < 4 ? y : x;
    return ((h & 1) ? -u : u) + ((h & 2) ? -2.0 * v : 2.0 * v);
}

static double grad3(int h, double x, double y, double z)
{
    h &= 15;
    double u = h < 8 ? x : y;
    double v = h < 4 ? y : (h == 12 || h == 14) ? x : z;
    return ((h & 1) ? -u : u) + ((h & 2) ? -v : v);
}

static double grad4(int h, double x, double y, double z, double w)
{
    h &= 31;
    double u = h < 24 ? x : y, v = h < 16 ? y : z, s = h < 8 ? z : w;
    return ((h & 1) ? -u : u) + ((h & 2) ? -v : v) + ((h & 4) ? -s : s);
}

double rt_noise1(double x)
{
    int X;
    if (!cell(x, &X, &x)) return 0;
    return clamp1(0.188 * lerp(fade(x), grad1(P(X), x), grad1(P(X + 1), x - 1)));
}

double rt_noise2(double x, double y)
{
    int X, Y;
    if (!cell(x, &X, &x) || !cell(y, &Y, &y)) return 0;
    double u = fade(x), v = fade(y);
    int A = P(X) + Y, B = P(X + 1) + Y;
    double n = lerp(v, lerp(u, grad2(P(A), x, y), grad2(P(B), x - 1, y)),
                    lerp(u, grad2(P(A + 1), x, y - 1), grad2(P(B + 1), x - 1, y - 1)));
    return clamp1(0.507 * n);
}

double rt_noise3(double x, double y, double z)
{
    int X, Y, Z;
    if (!cell(x, &X, &x) || !cell(y, &Y, &y) || !cell(z, &Z, &z)) return 0;
    double u = fade(x), v = fade(y), w = fade(z);
    int A = P(X) + Y, AA = P(A) + Z, AB = P(A + 1) + Z;
    int B = P(X + 1) + Y, BA = P(B) + Z, BB = P(B + 1) + Z;
    double x1 = x - 1, y1 = y - 1, z1 = z - 1;
    double n = lerp(w,
                    lerp(v, lerp(u, grad3(P(AA), x, y, z), grad3(P(BA), x1, y, z)),
                         lerp(u, grad3(P(AB), x, y1, z), grad3(P(BB), x1, y1, z))),
                    lerp(v, lerp(u, grad3(P(AA + 1), x, y, z1), grad3(P(BA + 1), x1, y, z1)),
                         lerp(u, grad3(P(AB + 1), x, y1, z1), grad3(P(BB + 1), x1, y1, z1))));
    return clamp1(n);
}

double rt_noise4(double x, double y, double z, double w)
{
    int X, Y, Z, W;
    if (!cell(x, &X, &x) || !cell(y, &Y, &y) || !cell(z, &Z, &z) || !cell(w, &W, &w)) return 0;
    double f[4] = {fade(x), fade(y), fade(z), fade(w)};
    double c[16];
    for (int k = 0; k < 16; k++) {
        int i = k & 1, j = (k >> 1) & 1, l = (k >> 2) & 1, m = (k >> 3) & 1;
        int h = P(P(P(P(X + i) + Y + j) + Z + l) + W + m);
        c[k] = grad4(h, x - i, y - j, z - l, w - m);
    }
    for (int a = 0, n = 16; a < 4; a++, n >>= 1)
        for (int k = 0; k < n / 2; k++) c[k] = lerp(f[a], c[2 * k], c[2 * k + 1]);
    return clamp1(0.87 * c[0]);
}

double rt_pattern_value(int octaves, double persistence, double scale, double offset, const char *expr,
                        const double p[3])
{
    double q[3] = {scale * p[0] + offset, scale * p[1] + offset, scale * p[2] + offset};
    double sum = 0, total = 0, amp = 1, freq = 1;
    int fn = expr && expr[0];
    for (int i = 0; i < octaves; i++) {
        double n = rt_noise3(freq * q[0], freq * q[1], freq * q[2]);
        sum += amp * (fn ? rt_expr_eval(expr, n) : n);
        total += amp;
        amp *= persistence;
        freq *= 2;
    }
    return total != 0 ? sum / total : 0;
}

void rt_gradient_eval(const rt_grad_key *k, int n, double t, double rgb[3])
{
    if (n <= 0) {
        rgb[0] = rgb[1] = rgb[2] = 0;
        return;
    }
    int i = 0;
    if (t >= k[0].t)
        while (i + 1 < n && k[i + 1].t <= t) i++;
    if (!(t >= k[0].t) || i + 1 >= n) {
        for (int c = 0; c < 3; c++) rgb[c] = k[i].rgb[c];
        return;
    }
    double f = (t - k[i].t) / (k[i + 1].t - k[i].t);
    for (int c = 0; c < 3; c++) rgb[c] = k[i].rgb[c] + f * (k[i + 1].rgb[c] - k[i].rgb[c]);
}
