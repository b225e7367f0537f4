/* Clinger's fast path: a decimal with at most 19 significant digits w and a
 * power of ten 10^e with w < 2^53 and |e| <= 22 has w and 10^e exactly
 * representable as doubles, so one IEEE multiplication or division rounds
 * correctly and gives strtod's result. Everything else (long mantissas,
 * large exponents, subnormals, overflow) goes to strtod on a copy of the
 * decimal prefix alone, so strtod's other syntaxes cannot come in. */
#include "scene/number.h"

#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static const double pow10_exact[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                       1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

static int is_digit(char c) { return c >= '0' && c <= '9'; }

/* An exponent part ("e", sign, digits) at *p: its value (saturated far past
 * any double's range) with *p moved past it, or 0 with *p unmoved where no
 * digit follows the "e" (then the "e" is not part of the number). */
static int exponent_read(const char **pp, const char *end)
{
    const char *p = *pp;
    int e = 0;
    if (p < end && (*p == 'e' || *p == 'E')) {
        const char *q = p + 1;
        int eneg = 0;
        if (q < end && (*q == '+' || *q == '-')) eneg = *q++ == '-';
        if (q < end && is_digit(*q)) {
            for (; q < end && is_digit(*q); q++)
                if (e < 100000) e = 10 * e + (*q - '0');
            if (eneg) e = -e;
            *pp = q;
        }
    }
    return e;
}

static int decimal_slow(const char *s, int n, double *out);

/* Any length of mantissa: digits past the 19th significant one are dropped
 * from w (and such a number goes to strtod). */
static int decimal_read_long(const char *s, size_t len, double *out)
{
    const char *p = s, *end = s + len;
    int neg = 0;
    if (p < end && (*p == '+' || *p == '-')) neg = *p++ == '-';
    uint64_t w = 0;
    int sig = 0;      /* significant digits accumulated in w (leading zeros skipped) */
    int dropped = 0;  /* significant digits beyond 19: the fast path cannot take them */
    int scale = 0;    /* decimal exponent adjustment from the point and dropped digits */
    int mdigits = 0;
    for (; p < end && is_digit(*p); p++, mdigits++) {
        if (sig < 19) {
            if (w || *p != '0') w = 10 * w + (uint64_t)(*p - '0'), sig += w != 0;
        } else {
            dropped = 1;
            scale++;
        }
    }
    if (p < end && *p == '.') {
        p++;
        for (; p < end && is_digit(*p); p++, mdigits++) {
            if (sig < 19) {
                if (w || *p != '0') w = 10 * w + (uint64_t)(*p - '0'), sig += w != 0;
                scale--;
            } else {
                dropped = 1;
            }
        }
    }
    if (mdigits == 0) return 0;
    int e = exponent_read(&p, end);
    int n = (int)(p - s);
    if (w == 0 && !dropped) { /* all digits zero: a signed zero whatever the exponent */
        *out = neg ? -0.0 : 0.0;
        return n;
    }
    long ex = (long)e + scale;
    if (!dropped && w <= (UINT64_C(1) << 53) && ex >= -22 && ex <= 22) {
        double v = (double)w;
        v = ex >= 0 ? v * pow10_exact[ex] : v / pow10_exact[-ex];
        *out = neg ? -v : v;
        return n;
    }
    return decimal_slow(s, n, out);
}

/* The common case first: a mantissa of at most 19 digits, leading zeros
 * included, accumulates exactly in w with no digit dropped, so one loop a
 * part with no significance bookkeeping gives the same (w, exponent) as
 * decimal_read_long; a longer mantissa is read again by that. */
int rt_decimal_read(const char *s, size_t len, double *out)
{
    const char *p = s, *end = s + len;
    int neg = 0;
    if (p < end && (*p == '+' || *p == '-')) neg = *p++ == '-';
    uint64_t w = 0;
    const char *d0 = p;
    for (; p < end && is_digit(*p); p++) w = 10 * w + (uint64_t)(*p - '0');
    int mdigits = (int)(p - d0), scale = 0;
    if (p < end && *p == '.') {
        const char *f0 = ++p;
        for (; p < end && is_digit(*p); p++) w = 10 * w + (uint64_t)(*p - '0');
        scale = -(int)(p - f0);
        mdigits -= scale;
    }
    if (mdigits == 0) return 0;
    if (mdigits > 19) return decimal_read_long(s, len, out);
    int e = exponent_read(&p, end);
    int n = (int)(p - s);
    if (w == 0) { /* all digits zero: a signed zero whatever the exponent */
        *out = neg ? -0.0 : 0.0;
        return n;
    }
    long ex = (long)e + scale;
    if (w <= (UINT64_C(1) << 53) && ex >= -22 && ex <= 22) {
        double v = (double)w;
        v = ex >= 0 ? v * pow10_exact[ex] : v / pow10_exact[-ex];
        *out = neg ? -v : v;
        return n;
    }
    return decimal_slow(s, n, out);
}

/* The slow, exact path: strtod on the decimal prefix s[0 .. n) only. */
static int decimal_slow(const char *s, int n, double *out)
{
    char local[1100]; /* any token of a scene (RT_TOKEN_MAX, 1024) fits */
    char *buf = (size_t)n < sizeof local ? local : malloc((size_t)n + 1);
    if (!buf) return 0; /* out of memory for a number longer than any token */
    memcpy(buf, s, (size_t)n);
    buf[n] = '\0';
    *out = strtod(buf, NULL);
    if (buf != local) free(buf);
    return n;
}
