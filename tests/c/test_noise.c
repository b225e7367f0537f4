/* Host noise, octave sum and gradient lookup (host/pack/noise.c), and how
 * the packer turns procedural materials into device patterns and keys. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "pack/noise.h"
#include "pack/pack.h"
#include "scene/scene.h"

#include "check.h"

static unsigned rng_state = 12345u;
static double rnd(double lo, double hi)
{
    rng_state = rng_state * 1664525u + 1013904223u;
    return lo + (hi - lo) * (rng_state >> 8) / 16777216.0;
}

static void test_known_value(void)
{
    /* Perlin's reference ImprovedNoise.java gives noise(3.14, 42, 7) = 0.13691995878400012 */
    CHECK(fabs(rt_noise3(3.14, 42, 7) - 0.13691995878400012) < 1e-15);
}

static void test_lattice_and_range(void)
{
    for (int i = -5; i <= 5; i++)
        for (int j = -5; j <= 5; j++) {
            CHECK(rt_noise1(i) == 0);
            CHECK(rt_noise2(i, j) == 0);
            CHECK(rt_noise3(i, j, i + j) == 0);
            CHECK(rt_noise4(i, j, -i, 2 * j) == 0);
        }
    double lo = 0, hi = 0;
    int bad = 0;
    for (int k = 0; k < 20000; k++) {
        double x = rnd(-50, 50), y = rnd(-50, 50), z = rnd(-50, 50), w = rnd(-50, 50);
        double v[4] = {rt_noise1(x), rt_noise2(x, y), rt_noise3(x, y, z), rt_noise4(x, y, z, w)};
        for (int d = 0; d < 4; d++) {
            if (!(v[d] >= -1 && v[d] <= 1)) bad++;
            lo = fmin(lo, v[d]), hi = fmax(hi, v[d]);
        }
    }
    CHECK(bad == 0);
    CHECK(lo < -0.5 && hi > 0.5); /* not degenerate */
    CHECK(rt_noise3(NAN, 0, 0) == 0 && rt_noise3(INFINITY, 0.5, 0.5) == 0);
}

static void test_continuity(void)
{
    /* |grad| <= a few units: steps of 1e-3 change the value by < 1e-2 */
    double worst = 0;
    for (int k = 0; k < 2000; k++) {
        double x = rnd(-20, 20), y = rnd(-20, 20), z = rnd(-20, 20), w = rnd(-20, 20), h = 1e-3;
        worst = fmax(worst, fabs(rt_noise1(x + h) - rt_noise1(x)));
        worst = fmax(worst, fabs(rt_noise2(x + h, y - h) - rt_noise2(x, y)));
        worst = fmax(worst, fabs(rt_noise3(x + h, y, z - h) - rt_noise3(x, y, z)));
        worst = fmax(worst, fabs(rt_noise4(x, y + h, z, w + h) - rt_noise4(x, y, z, w)));
    }
    CHECK(worst < 1e-2);
    /* across a cell boundary */
    CHECK(fabs(rt_noise3(1 - 1e-9, 0.3, 0.7) - rt_noise3(1 + 1e-9, 0.3, 0.7)) < 1e-7);
}

static void test_pattern_sum(void)
{
    double p[3] = {0.3, 1.7, -2.2};
    /* one octave, identity: the noise at q = S p + A */
    double q[3] = {2 * 0.3 + 0.5, 2 * 1.7 + 0.5, 2 * -2.2 + 0.5};
    CHECK(fabs(rt_pattern_value(1, 0.5, 2, 0.5, NULL, p) - rt_noise3(q[0], q[1], q[2])) < 1e-15);
    /* three octaves, persistence 0.5, f = abs */
    double want = (fabs(rt_noise3(q[0], q[1], q[2])) + 0.5 * fabs(rt_noise3(2 * q[0], 2 * q[1], 2 * q[2])) +
                   0.25 * fabs(rt_noise3(4 * q[0], 4 * q[1], 4 * q[2]))) /
                  1.75;
    CHECK(fabs(rt_pattern_value(3, 0.5, 2, 0.5, "abs(x)", p) - want) < 1e-15);
    /* amplitudes summing to 0 give 0, not a division by zero */
    CHECK(rt_pattern_value(2, -1, 1, 0, NULL, p) == 0);
}

static int near_rgb(const double c[3], double r, double g, double b)
{
    return fabs(c[0] - r) < 1e-12 && fabs(c[1] - g) < 1e-12 && fabs(c[2] - b) < 1e-12;
}

static void test_gradient_eval(void)
{
    /* the manual's example */
    rt_grad_key k[3] = {{0.0, {0, 0, 0}}, {0.5, {0, 0, 1}}, {1.0, {0, 1, 0}}};
    double c[3];
    rt_gradient_eval(k, 3, 0.25, c);
    CHECK(near_rgb(c, 0, 0, 0.5));
    rt_gradient_eval(k, 3, 0.75, c);
    CHECK(near_rgb(c, 0, 0.5, 0.5));
    rt_gradient_eval(k, 3, -3, c);
    CHECK(near_rgb(c, 0, 0, 0));
    rt_gradient_eval(k, 3, 7, c);
    CHECK(near_rgb(c, 0, 1, 0));
    /* a hard step: the last of the entries at 0.5 applies from 0.5 on */
    rt_grad_key s[4] = {{0.0, {1, 0, 0}}, {0.5, {0, 1, 0}}, {0.5, {0, 0, 1}}, {1.0, {1, 1, 1}}};
    rt_gradient_eval(s, 4, 0.5, c);
    CHECK(near_rgb(c, 0, 0, 1));
    rt_gradient_eval(s, 4, 0.25, c);
    CHECK(near_rgb(c, 0.5, 0.5, 0));
    rt_gradient_eval(s, 4, 0.75, c);
    CHECK(near_rgb(c, 0.5, 0.5, 1));
    rt_gradient_eval(s, 0, 0.5, c);
    CHECK(near_rgb(c, 0, 0, 0));
}

static void test_pack(void)
{
    const char *src = "#version HMCCS155FALL2005\n"
                      "#camera 0 0 5 0 0 -1 0 1 0 30\n"
                      "#grad_begin -n g -- 1 0 1 0  0 1 0 0  0.5 0 0 1 #grad_end\n"
                      "#material -n a -p -po 4 -pp 0.25 -pg g -pf abs(x) -ps 2 -pa 0.5 -- "
                      "0 0 0 1 1 1 0 0 0 0 0 0 0 0 1\n"
                      "#material -n b -p -pf abs(x) -- 0 0 0 1 1 1 0 0 0 0 0 0 0 0 1\n"
                      "#material -n c -p -pf sin(x) -- 0 0 0 1 1 1 0 0 0 0 0 0 0 0 1\n"
                      "#sphere -m a -t -- 0 0 0 1\n"
                      "#sphere -m b -t -- 0 0 0 1\n"
                      "#sphere -m c -t -- 0 0 0 1\n"
                      "#rayfile_end\n";
    rt_diag d;
    rt_diag_init(&d);
    rt_scene *s = NULL;
    CHECK(rt_scene_load_string(src, strlen(src), "mem.ray", NULL, &d, &s) == 0);
    if (!s) return;
    rt_packed p;
    CHECK(rt_pack_scene(s, NULL, &d, &p) == 0);
    CHECK(p.npatterns == 3);
    CHECK(p.nexprs == 2); /* abs(x) once, sin(x) */
    CHECK(p.materials[0].pattern == 0 && p.materials[1].pattern == 1 && p.materials[2].pattern == 2);
    const rt_dev_pattern *a = &p.patterns[0];
    CHECK(a->octaves == 4 && a->persistence == 0.25f && a->scale == 2.0f && a->offset == 0.5f && a->expr == 0);
    /* programs in pf_code: abs(x) = x abs end from 0, sin(x) from 3 */
    CHECK(p.patterns[1].expr == 0 && p.patterns[2].expr == 3 && p.npf_code == 6);
    CHECK(p.pf_code[1][0] == RT_PF_OP_ABS && p.pf_code[4][0] == RT_PF_OP_SIN && p.pf_code[5][0] == RT_PF_OP_END);
    /* keys sorted by t */
    CHECK(a->nkeys == 3);
    const float *k = p.gradient_keys + 4 * a->first_key;
    CHECK(k[0] == 0 && k[1] == 1 && k[4] == 0.5f && k[7] == 1 && k[8] == 1 && k[10] == 1);
    /* default: the grey ramp from -1 black to 1 white */
    const rt_dev_pattern *b = &p.patterns[1];
    CHECK(b->octaves == 3 && b->persistence == 0.5f && b->scale == 1 && b->offset == 0 && b->nkeys == 2);
    k = p.gradient_keys + 4 * b->first_key;
    CHECK(k[0] == -1 && k[1] == 0 && k[4] == 1 && k[5] == 1);
    CHECK(p.features.pattern_maps == RT_MAP_TEXTURE);
    rt_packed_free(&p);
    rt_scene_free(s);
    rt_diag_free(&d);
}

int main(void)
{
    test_known_value();
    test_lattice_and_range();
    test_continuity();
    test_pattern_sum();
    test_gradient_eval();
    test_pack();
    return check_report("test_noise");
}
