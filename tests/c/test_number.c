/* The exact number reader (scene/number.c) against the C library's strtod:
 * the same double, bit for bit, and the same length read, on edge cases and
 * on random decimal strings of every shape (short and long mantissas, points
 * anywhere, exponents from far below the subnormals to past overflow). */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/lexer.h"
#include "scene/number.h"

#include "check.h"

static uint64_t bits(double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    return u;
}

/* 1 when rt_decimal_read agrees with strtod on s (decimal syntax only). */
static int same_as_strtod(const char *s)
{
    char *end;
    double want = strtod(s, &end);
    double got = 12345.0;
    int n = rt_decimal_read(s, strlen(s), &got);
    if (n != (int)(end - s) || (n > 0 && bits(got) != bits(want))) {
        fprintf(stderr, "  '%s': strtod %.17g (%d bytes), rt_decimal_read %.17g (%d bytes)\n", s, want,
                (int)(end - s), got, n);
        return 0;
    }
    return 1;
}

static uint64_t rng_state = 0x9e3779b97f4a7c15u;
static uint64_t next(void)
{ /* xorshift64*: fixed seed, the same strings every run */
    rng_state ^= rng_state >> 12, rng_state ^= rng_state << 25, rng_state ^= rng_state >> 27;
    return rng_state * 0x2545f4914f6cdd1du;
}
static int below(int n) { return (int)(next() % (uint64_t)n); }

static void random_decimal(char *buf)
{
    char *p = buf;
    int r = below(4);
    if (r == 0) *p++ = '-';
    if (r == 1) *p++ = '+';
    /* digits before and after the point: mostly short (scene files), sometimes up to 40 */
    int a = below(5) == 0 ? below(41) : below(8), b = below(5) == 0 ? below(41) : below(9);
    if (a + b == 0) a = 1;
    for (int i = 0; i < a; i++) *p++ = (char)('0' + (i == 0 && below(3) ? 1 + below(9) : below(10)));
    if (b || below(2)) *p++ = '.';
    for (int i = 0; i < b; i++) *p++ = (char)('0' + below(10));
    if (below(3) == 0) {
        *p++ = below(2) ? 'e' : 'E';
        int s = below(3);
        if (s == 1) *p++ = '-';
        if (s == 2) *p++ = '+';
        int e = below(4) == 0 ? below(400) : below(30);
        p += sprintf(p, "%d", e);
    }
    if (below(8) == 0) *p++ = "xe.+-#a"[below(7)]; /* a trailing non-number part */
    *p = '\0';
}

int main(void)
{
    static const char *const edge[] = {
        "0", "-0", "+0", "0.0", "-0.0", ".0", "0.", "-.0e5", "0e400", "-0e-400", "1", "-1", "1.5", ".5", "5.",
        "3.14159", "0.1", "0.2", "0.3", "1e22", "1e23", "1e-22", "1e-23", "9007199254740992", "9007199254740993",
        "9007199254740994", "18446744073709551615", "18446744073709551616", "1234567890123456789",
        "12345678901234567890", "0.1234567890123456789", "123456789012345678901234567890e-20",
        "4.9e-324", "2.4703282292062327e-324", "2.4703282292062328e-324", "2.2250738585072011e-308",
        "2.2250738585072014e-308", "1.7976931348623157e308", "1.7976931348623159e308", "1e309", "1e-400",
        "1e", "1e+", "1e-", "1e+x", "1.e3", ".e3", "1.5E+03", "7e0022", "5e-0022",
        "0.000000000000000000000000000000000000001", "100000000000000000000000",
        "00000000000000000000000000001.5", "1.00000000000000000000000000001", "2.5x", "3#", "1.2.3", "1e5e5",
        "-.", "+", "-", ".", "", "e5", "x", "#sphere", "--",
    };
    for (size_t i = 0; i < sizeof edge / sizeof *edge; i++) CHECK(same_as_strtod(edge[i]));

    /* hexadecimal, inf and nan are strtod syntaxes but not decimal ones: read
     * as the decimal prefix ("0x10" -> "0"), or not at all */
    double v = 99;
    CHECK(rt_decimal_read("0x10", strlen("0x10"), &v) == 1 && v == 0);
    CHECK(rt_decimal_read("-0X1p3", strlen("-0X1p3"), &v) == 2 && v == 0 && signbit(v));
    CHECK(rt_decimal_read("inf", strlen("inf"), &v) == 0);
    CHECK(rt_decimal_read("-infinity", strlen("-infinity"), &v) == 0);
    CHECK(rt_decimal_read("nan", strlen("nan"), &v) == 0);
    CHECK(rt_decimal_read("+NaN(1)", strlen("+NaN(1)"), &v) == 0);
    CHECK(rt_number_double("0x10", &v) == RT_NUM_PREFIX && v == 0);
    CHECK(rt_number_double("inf", &v) == RT_NUM_INVALID);
    CHECK(rt_number_double("1e400", &v) == RT_NUM_RANGE);
    CHECK(rt_number_double("-2.5", &v) == RT_NUM_OK && v == -2.5);
    /* the length bounds the read: a token inside a buffer, no terminator needed */
    CHECK(rt_decimal_read("12.5e3", 4, &v) == 4 && v == 12.5);
    CHECK(rt_decimal_read("12.5e3", 5, &v) == 4 && v == 12.5);
    CHECK(rt_decimal_read("-", 1, &v) == 0);

    /* the lexer's copy-free path takes whole valid numbers only, with their
     * positions; anything else stays for rt_lexer_next (comments, words,
     * prefixes, hexadecimal, a token pending from a peek) */
    {
        const char *src = " 1.5  -2\n  3e2 // c\n 4x 0x10 #sphere";
        rt_diag dg;
        rt_diag_init(&dg);
        rt_lexer lx;
        rt_lexer_init(&lx, src, strlen(src), "t.ray", &dg);
        int line = 0, col = 0;
        CHECK(rt_lexer_number_fast(&lx, &v, &line, &col) && v == 1.5 && line == 1 && col == 2);
        CHECK(rt_lexer_number_fast(&lx, &v, &line, &col) && v == -2 && line == 1 && col == 7);
        CHECK(rt_lexer_number_fast(&lx, &v, &line, &col) && v == 300 && line == 2 && col == 3);
        CHECK(!rt_lexer_number_fast(&lx, &v, &line, &col)); /* the comment */
        rt_token t;
        CHECK(rt_lexer_next(&lx, &t) == RT_LEX_OK && strcmp(t.text, "4x") == 0 && t.line == 3 && t.col == 2);
        CHECK(!rt_lexer_number_fast(&lx, &v, &line, &col));
        const rt_token *ahead;
        CHECK(rt_lexer_peek(&lx, &ahead) == RT_LEX_OK && strcmp(ahead->text, "0x10") == 0);
        CHECK(!rt_lexer_number_fast(&lx, &v, &line, &col));
        CHECK(rt_lexer_next(&lx, &t) == RT_LEX_OK && strcmp(t.text, "0x10") == 0 && t.col == 5);
        CHECK(rt_lexer_next(&lx, &t) == RT_LEX_OK && strcmp(t.text, "#sphere") == 0);
        CHECK(!rt_lexer_number_fast(&lx, &v, &line, &col) && rt_lexer_next(&lx, &t) == RT_LEX_EOF);
        rt_diag_free(&dg);
    }

    /* random decimal strings, and the floats the packer makes from them */
    char buf[256];
    int agree = 0, total = 200000, float_agree = 0;
    for (int i = 0; i < total; i++) {
        random_decimal(buf);
        agree += same_as_strtod(buf);
        double d = 0;
        if (rt_decimal_read(buf, strlen(buf), &d) > 0) float_agree += bits((double)(float)d) == bits((double)(float)strtod(buf, NULL));
        else float_agree++;
    }
    CHECK(agree == total);
    CHECK(float_agree == total);

    /* random doubles printed as scene writers do (%.6g, %.9g, %.17g) read back exactly */
    int round_trip = 0, n2 = 100000;
    for (int i = 0; i < n2; i++) {
        uint64_t u = next();
        double d;
        memcpy(&d, &u, sizeof d);
        if (!isfinite(d)) d = (double)(int64_t)u * 1e-9;
        static const char *const fmt[] = {"%.6g", "%.9g", "%.17g", "%.3f"};
        snprintf(buf, sizeof buf, fmt[i % 4], d);
        round_trip += same_as_strtod(buf);
    }
    CHECK(round_trip == n2);
    return check_report("test_number");
}
