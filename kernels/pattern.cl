/* Procedural patterns (extensions.md 3 and 8.5): Perlin's improved gradient
 * noise in 1 to 4 dimensions, the manual's octave sum through the material's
 * summation function, and colour-gradient lookup. Self-contained (needs
 * real.h and layout.h only), so small test kernels include it as it is. The
 * host has the same algorithm in host/pack/noise.c (tests compare them).
 *
 * Noise (Perlin, "Improving Noise", SIGGRAPH 2002): lattice cell of the
 * point, hash of a corner (i, j, k) = P(P(P(X + i) + Y + j) + Z + k) with P
 * Perlin's published permutation (indices taken mod 256, which is his
 * table repeated), the gradient of the corner dotted with the offset from
 * it, blended with the quintic fade 6t^5 - 15t^4 + 10t^3. 3-D: his 12 edge
 * gradients (16 with 4 repeated). 1-, 2- and 4-D are built the same way,
 * with the gradient sets of Gustavson's noise1234 (1-D: +-1..8; 2-D: 8
 * directions (+-1, +-2), (+-2, +-1); 4-D: the 32 edges of the hypercube) and
 * his scale factors 0.188, 0.507, 0.87. Every result is clamped to [-1, 1].
 * The lattice index is the floor taken mod 256 exactly (floor(x) - 256 *
 * floor(floor(x) / 256): exact in float for every finite x); a non-finite
 * coordinate gives 0. */

#include "perlin_perm.h"
__constant uchar rt_perm[256] = RT_PERLIN_PERM;

#define NOISE_P(i) ((int)rt_perm[(i) & 255])

static RT_INLINE real noise_fade(real t) { return t * t * t * (t * (t * R(6) - R(15)) + R(10)); }
static RT_INLINE real noise_lerp(real t, real a, real b) { return a + t * (b - a); }

/* cell index (floor mod 256) and offset in the cell; false for a non-finite x */
static RT_INLINE bool noise_cell(real x, int *X, real *f)
{
    if (!isfinite(x)) return false;
    real fl = floor(x);
    *X = (int)(fl - R(256) * floor(fl / R(256)));
    *f = x - fl;
    return true;
}

static RT_INLINE real noise_grad1(int h, real x)
{
    h &= 15;
    real g = R(1 + (h & 7));
    return (h & 8) ? -g * x : g * x;
}

static RT_INLINE real noise_grad2(int h, real x, real y)
{
    h &= 7;
    real u = h < 4 ? x : y, v = h < 4 ? y : x;
    return ((h & 1) ? -u : u) + ((h & 2) ? R(-2) * v : R(2) * v);
}

static RT_INLINE real noise_grad3(int h, real x, real y, real z)
{
    h &= 15;
    real u = h < 8 ? x : y;
    real v = h < 4 ? y : (h == 12 || h == 14) ? x : z;
    return ((h & 1) ? -u : u) + ((h & 2) ? -v : v);
}

static RT_INLINE real noise_grad4(int h, real x, real y, real z, real w)
{
    h &= 31;
    real u = h < 24 ? x : y, v = h < 16 ? y : z, s = h < 8 ? z : w;
    return ((h & 1) ? -u : u) + ((h & 2) ? -v : v) + ((h & 4) ? -s : s);
}

static real noise1(real x)
{
    int X;
    if (!noise_cell(x, &X, &x)) return R(0);
    real n = noise_lerp(noise_fade(x), noise_grad1(NOISE_P(X), x), noise_grad1(NOISE_P(X + 1), x - R(1)));
    return clamp(R(0.188) * n, R(-1), R(1));
}

static real noise2(real x, real y)
{
    int X, Y;
    if (!noise_cell(x, &X, &x) || !noise_cell(y, &Y, &y)) return R(0);
    real u = noise_fade(x), v = noise_fade(y);
    int A = NOISE_P(X) + Y, B = NOISE_P(X + 1) + Y;
    real n = noise_lerp(v, noise_lerp(u, noise_grad2(NOISE_P(A), x, y), noise_grad2(NOISE_P(B), x - R(1), y)),
                        noise_lerp(u, noise_grad2(NOISE_P(A + 1), x, y - R(1)),
                                   noise_grad2(NOISE_P(B + 1), x - R(1), y - R(1))));
    return clamp(R(0.507) * n, R(-1), R(1));
}

static real noise3(real x, real y, real z)
{
    int X, Y, Z;
    if (!noise_cell(x, &X, &x) || !noise_cell(y, &Y, &y) || !noise_cell(z, &Z, &z)) return R(0);
    real u = noise_fade(x), v = noise_fade(y), w = noise_fade(z);
    int A = NOISE_P(X) + Y, AA = NOISE_P(A) + Z, AB = NOISE_P(A + 1) + Z;
    int B = NOISE_P(X + 1) + Y, BA = NOISE_P(B) + Z, BB = NOISE_P(B + 1) + Z;
    real x1 = x - R(1), y1 = y - R(1), z1 = z - R(1);
    real n = noise_lerp(
        w,
        noise_lerp(v, noise_lerp(u, noise_grad3(NOISE_P(AA), x, y, z), noise_grad3(NOISE_P(BA), x1, y, z)),
                   noise_lerp(u, noise_grad3(NOISE_P(AB), x, y1, z), noise_grad3(NOISE_P(BB), x1, y1, z))),
        noise_lerp(v, noise_lerp(u, noise_grad3(NOISE_P(AA + 1), x, y, z1), noise_grad3(NOISE_P(BA + 1), x1, y, z1)),
                   noise_lerp(u, noise_grad3(NOISE_P(AB + 1), x, y1, z1), noise_grad3(NOISE_P(BB + 1), x1, y1, z1))));
    return clamp(n, R(-1), R(1));
}

static real noise4(real x, real y, real z, real w)
{
    int X, Y, Z, W;
    if (!noise_cell(x, &X, &x) || !noise_cell(y, &Y, &y) || !noise_cell(z, &Z, &z) || !noise_cell(w, &W, &w))
        return R(0);
    real f[4] = {noise_fade(x), noise_fade(y), noise_fade(z), noise_fade(w)};
    real c[16];
    for (int k = 0; k < 16; k++) {
        int i = k & 1, j = (k >> 1) & 1, l = (k >> 2) & 1, m = (k >> 3) & 1;
        int h = NOISE_P(NOISE_P(NOISE_P(NOISE_P(X + i) + Y + j) + Z + l) + W + m);
        c[k] = noise_grad4(h, x - (real)i, y - (real)j, z - (real)l, w - (real)m);
    }
    /* blend along x, then y, z, w (corner bit 0 = x) */
    for (int a = 0, n = 16; a < 4; a++, n >>= 1)
        for (int k = 0; k < n / 2; k++) c[k] = noise_lerp(f[a], c[2 * k], c[2 * k + 1]);
    return clamp(R(0.87) * c[0], R(-1), R(1));
}

/* The summation function at instruction k of code (layout.h RT_PF_OP_*;
 * identity for k < 0): a stack machine over the host's postfix program, so
 * one program serves every expression. Each op is the one builtin or
 * operator that the expression names, evaluated in real, unfused. */
#pragma OPENCL FP_CONTRACT OFF
static real pattern_fn(__global const int4 *code, int k, real x)
{
    if (k < 0) return x;
    real st[RT_PF_STACK];
    int sp = 0;
    for (;; k++) {
        int4 c = code[k];
        real a = sp > 0 ? st[sp - 1] : R(0), b = sp > 1 ? st[sp - 2] : R(0);
        switch (c.x) {
        case RT_PF_OP_END: return sp > 0 ? st[0] : R(0);
#ifdef RT_DOUBLE
        case RT_PF_OP_NUM: st[sp++] = as_double(((ulong)(uint)c.w << 32) | (ulong)(uint)c.z); continue;
#else
        case RT_PF_OP_NUM: st[sp++] = as_float(c.y); continue;
#endif
        case RT_PF_OP_X: st[sp++] = x; continue;
        case RT_PF_OP_NEG: a = -a; break;
        case RT_PF_OP_ABS: a = fabs(a); break;
        case RT_PF_OP_SIN: a = sin(a); break;
        case RT_PF_OP_COS: a = cos(a); break;
        case RT_PF_OP_TAN: a = tan(a); break;
        case RT_PF_OP_SQRT: a = sqrt(a); break;
        case RT_PF_OP_EXP: a = exp(a); break;
        case RT_PF_OP_LOG: a = log(a); break;
        case RT_PF_OP_FLOOR: a = floor(a); break;
        case RT_PF_OP_FRACT: a = a - floor(a); break;
        /* two operands: b (below) op a (the top) */
        case RT_PF_OP_ADD: sp--, a = b + a; break;
        case RT_PF_OP_SUB: sp--, a = b - a; break;
        case RT_PF_OP_MUL: sp--, a = b * a; break;
        case RT_PF_OP_DIV: sp--, a = b / a; break;
        case RT_PF_OP_POW: sp--, a = pow(b, a); break;
        case RT_PF_OP_MIN: sp--, a = fmin(b, a); break;
        case RT_PF_OP_MAX: sp--, a = fmax(b, a); break;
        case RT_PF_OP_CLAMP: sp -= 2, a = clamp(sp > 0 ? st[sp - 1] : R(0), b, a); break;
        default: return R(0);
        }
        st[sp - 1] = a;
    }
}

/* The manual's sum at object point p: q = scale * p + offset, for octave i
 * frequency 2^i, amplitude persistence^i, sum of amplitude * f(noise(2^i q))
 * over the sum of amplitudes (0 if that is 0). */
static real pattern_value(__global const rt_dev_pattern *pt, __global const int4 *code, real3 p)
{
    real3 q = (real)pt->scale * p + (real3)((real)pt->offset);
    real sum = R(0), total = R(0), amp = R(1), freq = R(1);
    real pers = (real)pt->persistence;
    int e = pt->expr;
    for (int i = 0; i < pt->octaves; i++) {
        real3 s = freq * q;
        sum += amp * pattern_fn(code, e, noise3(s.x, s.y, s.z));
        total += amp;
        amp *= pers;
        freq *= R(2);
    }
    return total != R(0) ? sum / total : R(0);
}

/* Gradient keys k[0 .. n) sorted by t (stable): below the first key its
 * colour, above the last the last colour, else linear between the last key
 * <= t and the next (so at a key shared by several entries the last of them
 * applies from that key on: a hard step). NaN gives the first colour. */
static real3 gradient_lookup(__global const float4 *k, int n, real t)
{
    if (n <= 0) return (real3)(R(0), R(0), R(0));
    if (!(t >= (real)k[0].x)) return (real3)(k[0].y, k[0].z, k[0].w);
    int i = 0;
    while (i + 1 < n && (real)k[i + 1].x <= t) i++;
    real3 c0 = (real3)(k[i].y, k[i].z, k[i].w);
    if (i + 1 >= n) return c0;
    real3 c1 = (real3)(k[i + 1].y, k[i + 1].z, k[i + 1].w);
    real f = (t - (real)k[i].x) / ((real)k[i + 1].x - (real)k[i].x);
    return c0 + f * (c1 - c0);
}

static real3 pattern_color(__global const rt_dev_pattern *pt, __global const float4 *keys,
                           __global const int4 *code, real3 p)
{
    return gradient_lookup(keys + pt->first_key, pt->nkeys, pattern_value(pt, code, p));
}
