/* Matrix helpers (scene/xform.c) and how the parser builds group transforms. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "scene/scene.h"

#include "check.h"

/* 1e-12: every value here is a few sums of products of O(1) numbers */
static int near3(const double a[3], double x, double y, double z)
{
    return fabs(a[0] - x) < 1e-12 && fabs(a[1] - y) < 1e-12 && fabs(a[2] - z) < 1e-12;
}

static int is_identity(const rt_mat4 *m)
{
    for (int i = 0; i < 16; i++)
        if (fabs(m->m[i] - (i % 5 == 0 ? 1.0 : 0.0)) > 1e-12) return 0;
    return 1;
}

static void test_rotate(void)
{
    rt_mat4 r;
    double out[3];
    CHECK(rt_mat4_rotate(90, 0, 0, 1, &r) == 0);
    rt_mat4_apply_vector(&r, (double[3]){1, 0, 0}, out);
    CHECK(near3(out, 0, 1, 0)); /* right-handed: x goes to y about +z */
    rt_mat4_apply_vector(&r, (double[3]){0, 1, 0}, out);
    CHECK(near3(out, -1, 0, 0));

    CHECK(rt_mat4_rotate(90, 1, 0, 0, &r) == 0);
    rt_mat4_apply_vector(&r, (double[3]){0, 1, 0}, out);
    CHECK(near3(out, 0, 0, 1));

    /* y -> z -> x about +y: z goes to x; this is the entry the 2015 skeleton got wrong */
    CHECK(rt_mat4_rotate(90, 0, 5, 0, &r) == 0); /* axis normalised first */
    rt_mat4_apply_vector(&r, (double[3]){0, 0, 1}, out);
    CHECK(near3(out, 1, 0, 0));

    /* 120 degrees about (1,1,1) cycles the axes */
    CHECK(rt_mat4_rotate(120, 1, 1, 1, &r) == 0);
    rt_mat4_apply_vector(&r, (double[3]){1, 0, 0}, out);
    CHECK(near3(out, 0, 1, 0));

    /* a rotation is orthonormal: R^T R = I */
    CHECK(rt_mat4_rotate(37, 0.3, -2, 0.7, &r) == 0);
    rt_mat4 rt = r;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++) rt.m[4 * i + j] = r.m[4 * j + i];
    rt_mat4 prod;
    rt_mat4_mul(&rt, &r, &prod);
    CHECK(is_identity(&prod));

    CHECK(rt_mat4_rotate(30, 0, 0, 0, &r) == -1);
}

static void test_translate_scale(void)
{
    rt_mat4 t, s;
    double out[3];
    rt_mat4_translate(1, 2, 3, &t);
    CHECK(t.m[3] == 1 && t.m[7] == 2 && t.m[11] == 3); /* translation in the last column */
    rt_mat4_apply_point(&t, (double[3]){1, 1, 1}, out);
    CHECK(near3(out, 2, 3, 4));
    rt_mat4_apply_vector(&t, (double[3]){1, 1, 1}, out);
    CHECK(near3(out, 1, 1, 1)); /* vectors ignore translation */
    rt_mat4_scale(2, 3, 4, &s);
    rt_mat4_apply_point(&s, (double[3]){1, 1, 1}, out);
    CHECK(near3(out, 2, 3, 4));
}

/* snowman2.ray: #translate 0 0 -10, #rotate 45 0 0 1, #scale 2 1 1 gives
 * M = T R S: scale first, then rotate, then translate. */
static void test_composition_order(void)
{
    rt_mat4 t, r, s, m;
    rt_mat4_translate(0, 0, -10, &t);
    rt_mat4_rotate(45, 0, 0, 1, &r);
    rt_mat4_scale(2, 1, 1, &s);
    rt_mat4_mul(&t, &r, &m);
    rt_mat4_mul(&m, &s, &m); /* output may alias an input */
    double out[3];
    rt_mat4_apply_point(&m, (double[3]){1, 0, 0}, out);
    CHECK(near3(out, sqrt(2.0), sqrt(2.0), -10));

    /* the parser composes the same way, reading the file */
    rt_diag d;
    rt_diag_init(&d);
    rt_scene *sc;
    int rc = rt_scene_load("../shared/external-scenes/hmc-rayFiles-2015/snowman2.ray", NULL, &d, &sc);
    CHECK(rc == 0);
    if (rc == 0) {
        CHECK(sc->nshapes == 1 && sc->shapes[0]->kind == RT_SHAPE_GROUP);
        const rt_shape *g = sc->shapes[0];
        double diff = 0;
        for (int i = 0; i < 16; i++) diff = fmax(diff, fabs(g->xform.m[i] - m.m[i]));
        CHECK(diff < 1e-12);
        /* the nested "bottom" group: #translate 0 -1 0 */
        CHECK(g->nchildren == 3 && g->children[0]->kind == RT_SHAPE_GROUP);
        CHECK(g->children[0]->xform.m[7] == -1);
        CHECK(strcmp(g->children[0]->name, "bottom") == 0);
    }
    rt_scene_free(sc);
    rt_diag_free(&d);
}

/* FALL2002: 16 numbers, row by row; translation is the 4th of each row. */
static void test_fall2002_rows(void)
{
    const char *text = "#version HMCCS155FALL2002\n"
                       "#camera 0 0 0  0 0 -1  0 1 0  30\n"
                       "#material -n m -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
                       "#group_begin --\n"
                       "  1 0 0 5\n  0 2 0 6\n  0 0 3 7\n  0 0 0 1\n"
                       "  #sphere -m m -- 0 0 0 1\n"
                       "#group_end\n";
    rt_diag d;
    rt_diag_init(&d);
    rt_scene *sc;
    CHECK(rt_scene_load_string(text, strlen(text), "rows.ray", NULL, &d, &sc) == 0);
    if (sc) {
        const rt_mat4 *m = &sc->shapes[0]->xform;
        double out[3];
        rt_mat4_apply_point(m, (double[3]){1, 1, 1}, out);
        CHECK(near3(out, 6, 8, 10));
        CHECK(m->m[3] == 5 && m->m[7] == 6 && m->m[11] == 7 && m->m[15] == 1);
    }
    rt_scene_free(sc);
    rt_diag_free(&d);
}

static void test_inverse(void)
{
    rt_mat4 t, r, s, m, inv, prod;
    rt_mat4_translate(3, -4, 5, &t);
    rt_mat4_rotate(33, 1, 2, 3, &r);
    rt_mat4_scale(2, 0.5, 7, &s);
    rt_mat4_mul(&t, &r, &m);
    rt_mat4_mul(&m, &s, &m);
    CHECK(rt_mat4_inverse_affine(&m, &inv) == 0);
    rt_mat4_mul(&m, &inv, &prod);
    CHECK(is_identity(&prod));
    rt_mat4_mul(&inv, &m, &prod);
    CHECK(is_identity(&prod));

    /* the bottom row is ignored: taken as 0 0 0 1 */
    rt_mat4 odd = m;
    odd.m[12] = 9;
    odd.m[15] = 4;
    CHECK(rt_mat4_inverse_affine(&odd, &inv) == 0);
    double p[3] = {1, 2, 3}, q[3], back[3];
    rt_mat4_apply_point(&odd, p, q);
    rt_mat4_apply_point(&inv, q, back);
    CHECK(fabs(back[0] - 1) < 1e-12 && fabs(back[1] - 2) < 1e-12 && fabs(back[2] - 3) < 1e-12);

    rt_mat4_scale(1, 0, 1, &s);
    CHECK(rt_mat4_inverse_affine(&s, &inv) == -1);
    rt_mat4 zero;
    memset(&zero, 0, sizeof zero);
    CHECK(rt_mat4_inverse_affine(&zero, &inv) == -1);
    /* singular is relative to the matrix's size: a tiny uniform scale is fine */
    rt_mat4_scale(1e-6, 1e-6, 1e-6, &s);
    CHECK(rt_mat4_inverse_affine(&s, &inv) == 0 && fabs(inv.m[0] - 1e6) < 1e-3);
}

int main(void)
{
    test_rotate();
    test_translate_scale();
    test_composition_order();
    test_fall2002_rows();
    test_inverse();
    return check_report("test_xform");
}
