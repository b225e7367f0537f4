/* Parser, linker and expressions: the scene model built from RAY text, and
 * the errors and warnings with their locations. */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "scene/expr.h"
#include "scene/scene.h"

#include "check.h"

/* Three lines, so a test's own text starts at line 4. */
#define HEAD                               \
    "#version HMCCS155FALL2002\n"          \
    "#camera 0 0 0  0 0 -1  0 1 0  30\n"   \
    "#material -n m -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
#define HEAD05                             \
    "#version HMCCS155FALL2005\n"          \
    "#camera 0 0 0  0 0 -1  0 1 0  30\n"   \
    "#material -n m -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
#define MAT(name) "#material -n " name " -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"

typedef struct loaded {
    rt_diag diag;
    rt_scene *scene;
    int rc;
} loaded;

static void load_opts(loaded *l, const char *text, const rt_load_opts *opts)
{
    rt_diag_init(&l->diag);
    l->scene = (rt_scene *)1; /* must be reset to NULL on failure */
    l->rc = rt_scene_load_string(text, strlen(text), "mem.ray", opts, &l->diag, &l->scene);
    if (l->rc != 0 && l->diag.first_error == NULL) fprintf(stderr, "  failure without an error message\n");
}

static void load(loaded *l, const char *text) { load_opts(l, text, NULL); }

static void unload(loaded *l)
{
    rt_scene_free(l->scene);
    rt_diag_free(&l->diag);
}

static int has_msg(const loaded *l, const char *sub)
{
    for (int i = 0; i < l->diag.nmsgs; i++)
        if (strstr(l->diag.msgs[i], sub)) return 1;
    fprintf(stderr, "  no message contains \"%s\"; messages:\n", sub);
    for (int i = 0; i < l->diag.nmsgs; i++) fprintf(stderr, "    %s\n", l->diag.msgs[i]);
    return 0;
}

/* Loads text that must fail: rc 2, no scene, first error starting with
 * `where` ("mem.ray:4:1: error: ") and containing `sub`. */
static int fails_with(const char *text, const char *where, const char *sub)
{
    loaded l;
    load(&l, text);
    int ok = l.rc == 2 && l.scene == NULL && l.diag.first_error &&
             strncmp(l.diag.first_error, where, strlen(where)) == 0 && strstr(l.diag.first_error, sub);
    if (!ok)
        fprintf(stderr, "  expected an error \"%s...%s\", got rc %d: %s\n", where, sub, l.rc,
                l.diag.first_error ? l.diag.first_error : "(none)");
    unload(&l);
    return ok;
}

static int loads_clean(const char *text)
{
    loaded l;
    load(&l, text);
    int ok = l.rc == 0 && l.diag.nmsgs == 0;
    if (!ok) fprintf(stderr, "  expected a clean load, got rc %d, first: %s\n", l.rc,
                     l.diag.nmsgs ? l.diag.msgs[0] : "(none)");
    unload(&l);
    return ok;
}

static int near(double a, double b) { return fabs(a - b) < 1e-12; }
static int near3(const double *a, double x, double y, double z)
{
    return near(a[0], x) && near(a[1], y) && near(a[2], z);
}

/* ---- basics ---- */

static void test_minimal(void)
{
    loaded l;
    load(&l, HEAD "#sphere -n s -m m -- 1 2 3 4\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        rt_scene *s = l.scene;
        CHECK(s->version == 2002 && s->has_camera && !s->has_focal_blur);
        CHECK(strcmp(s->path, "mem.ray") == 0);
        CHECK(near3(s->camera.fdir, 0, 0, -1) && near3(s->camera.fright, 1, 0, 0) &&
              near3(s->camera.fup, 0, 1, 0));
        CHECK(s->camera.half_angle == 30);
        CHECK(s->nmaterials == 1 && s->materials[0].octaves == 3 && s->materials[0].persistence == 0.5 &&
              s->materials[0].pscale == 1 && s->materials[0].poffset == 0 && s->materials[0].gradient == -1 &&
              s->materials[0].refind == 1 && !s->materials[0].procedural && !s->materials[0].tex);
        CHECK(s->nshapes == 1);
        const rt_shape *sh = s->shapes[0];
        CHECK(sh->kind == RT_SHAPE_SPHERE && sh->material == 0 && strcmp(sh->name, "s") == 0);
        CHECK(sh->data[0] == 1 && sh->data[1] == 2 && sh->data[2] == 3 && sh->data[3] == 4);
        CHECK(sh->loc.line == 4 && sh->loc.col == 1 && strcmp(sh->loc.file, "mem.ray") == 0);
    }
    unload(&l);
}

static void test_camera(void)
{
    loaded l;
    /* frame from a direction and an up vector that are not unit or orthogonal;
     * comments between the numbers of one vector */
    load(&l, "#version HMCCS155FALL2002\n"
             "#camera 1 /* eye */ 2 3 // rest of line\n 0 0 -2 /* a\n b */ 0 1 1 45\n"
             "#camera 0 0 0  0 0 -1  0 1 0  30\n" /* last wins */
             "#camera 5 6 7  0 0 -2  0 1 1  45\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_camera *c = &l.scene->camera;
        CHECK(near3(c->eye, 5, 6, 7) && near3(c->dir, 0, 0, -2) && near3(c->up, 0, 1, 1));
        CHECK(near3(c->fdir, 0, 0, -1) && near3(c->fright, 1, 0, 0) && near3(c->fup, 0, 1, 0));
        CHECK(c->half_angle == 45);
    }
    unload(&l);

    CHECK(fails_with("#version HMCCS155FALL2002\n#camera 0 0 0 0 0 0 0 1 0 30\n", "mem.ray:2:1: error: ",
                     "camera viewing direction is zero"));
    CHECK(fails_with("#version HMCCS155FALL2002\n#camera 0 0 0 0 0 -1 0 0 0 30\n", "mem.ray:2:1: error: ",
                     "camera up vector is zero"));
    CHECK(fails_with("#version HMCCS155FALL2002\n\n#camera 0 0 0 0 0 -1 0 0 3 30\n", "mem.ray:3:1: error: ",
                     "parallel to the viewing direction"));
    CHECK(fails_with("#version HMCCS155FALL2002\n" MAT("m") "#sphere -m m -- 0 0 0 1\n", "mem.ray: error: ",
                     "no #camera in scene"));
    CHECK(fails_with("#version HMCCS155FALL2002\n#camera 0 0 0 0 0 -1 0 1 0\n#sphere", "mem.ray:3:1: error: ",
                     "expected a number, got '#sphere' (#camera needs 10 numbers, 9 read)"));
}

static void test_settings(void)
{
    loaded l;
    load(&l, HEAD "#ambient 1 1 1\n#ambient .5 .25 0\n#background 0 0 .5\n#focal_blur 3 0.5\n#focal_blur 5 0\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        CHECK(near3(l.scene->ambient, .5, .25, 0) && near3(l.scene->background, 0, 0, .5));
        CHECK(l.scene->has_focal_blur && l.scene->focus == 5 && l.scene->aperture == 0);
    }
    unload(&l);
    CHECK(fails_with(HEAD "#focal_blur 0 1\n", "mem.ray:4:13: error: ", "focal distance must be > 0"));
    CHECK(fails_with(HEAD "#focal_blur 1 -1\n", "mem.ray:4:15: error: ", "aperture must be >= 0"));

    /* `1.0//x` is one token read as 1 with a warning; what follows is data */
    load(&l, HEAD "#background 1.0//x 0 0\n");
    CHECK(l.rc == 0 && l.diag.nwarnings == 1);
    CHECK(has_msg(&l, "mem.ray:4:13: warning: number '1.0//x' read as 1"));
    if (l.rc == 0) CHECK(near3(l.scene->background, 1, 0, 0));
    unload(&l);
}

static void test_file_layout(void)
{
    /* anything before #version is skipped; everything after #rayfile_end is ignored */
    CHECK(loads_clean("Dear TA, here is my scene: #sphere -m nothing\n" HEAD
                      "#rayfile_end\n#rayfile_end\n#nonsense ( {\n"));
    CHECK(fails_with("// just a comment\nno scene here\n", "mem.ray:2:", "no RayFile found (missing #version directive)"));
    CHECK(fails_with("", "mem.ray:1:1: error: ", "no RayFile found"));
    CHECK(fails_with("#version HMCCS155FALL2003\n", "mem.ray:1:10: error: ", "unrecognized version tag 'HMCCS155FALL2003'"));
    CHECK(fails_with("#version", "mem.ray:1:9: error: ", "unexpected end of file"));
    loaded l;
    load(&l, "#version HMCCS155FALL2005_extra\n#camera 0 0 0 0 0 -1 0 1 0 30\n");
    CHECK(l.rc == 0 && l.scene && l.scene->version == 2005);
    CHECK(has_msg(&l, "mem.ray:1:10: warning: version tag 'HMCCS155FALL2005_extra' read as HMCCS155FALL2005"));
    unload(&l);

    CHECK(fails_with(HEAD "foo 1 2\n", "mem.ray:4:1: error: ", "unexpected 'foo' (expected a directive)"));
    CHECK(fails_with(HEAD "#foo 1 2\n", "mem.ray:4:1: error: ", "unknown directive '#foo'"));
    CHECK(fails_with(HEAD "  #cameraXYZ 1 2\n", "mem.ray:4:3: error: ",
                     "unknown directive '#cameraXYZ' (did you mean #camera?)"));
    CHECK(fails_with(HEAD "#group_end\n", "mem.ray:4:1: error: ", "#group_end without a matching #group_begin"));
    CHECK(fails_with(HEAD "#translate 1 2 3\n", "mem.ray:4:1: error: ", "#translate is allowed only"));
    CHECK(fails_with(HEAD "#version HMCCS155FALL2002\n", "mem.ray:4:1: error: ", "second #version"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0 nan\n", "mem.ray:4:23: error: ", "expected a number, got 'nan'"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0 -inf\n", "mem.ray:4:23: error: ", "expected a number, got '-inf'"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 abc 1\n", "mem.ray:4:21: error: ", "expected a number, got 'abc'"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 1e999 1\n", "mem.ray:4:21: error: ", "out of range"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0\n", "mem.ray:4:22: error: ",
                     "unexpected end of file (#sphere needs 4 numbers, 3 read)"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0 /* unterminated\n", "mem.ray:4:23: error: ",
                     "unterminated block comment"));
}

/* ---- flags ---- */

static void test_flags(void)
{
    loaded l;
    load(&l, HEAD "#sphere -q -m m -- 0 0 0 1\n");
    CHECK(l.rc == 0 && l.diag.nwarnings == 1);
    CHECK(has_msg(&l, "mem.ray:4:9: warning: ignoring unrecognized flag '-q'"));
    unload(&l);

    /* -c exists on cylinders and cones only */
    load(&l, HEAD "#sphere -m m -c -- 0 0 0 1\n#cylinder -m m -c -- 0 0 0 1 2\n#cone -m m -- 0 0 0 1 2\n");
    CHECK(l.rc == 0 && l.diag.nwarnings == 1 && has_msg(&l, "mem.ray:4:14: warning: ignoring unrecognized flag '-c'"));
    if (l.rc == 0) CHECK(!l.scene->shapes[0]->closed && l.scene->shapes[1]->closed && !l.scene->shapes[2]->closed);
    unload(&l);

    /* the value of an unknown flag is not skipped */
    CHECK(fails_with(HEAD "#sphere -q 5 -m m -- 0 0 0 1\n", "mem.ray:4:12: error: ", "unexpected symbol '5'"));
    CHECK(fails_with(HEAD "#sphere -m m -m m -- 0 0 0 1\n", "mem.ray:4:14: error: ", "duplicate flag '-m'"));
    CHECK(fails_with(HEAD "#sphere -n s -- 0 0 0 1\n", "mem.ray:4:1: error: ", "missing required flag -m"));
    CHECK(fails_with(HEAD "#sphere -m m 0 0 0 1\n", "mem.ray:4:14: error: ", "unexpected symbol '0'"));
    CHECK(fails_with(HEAD "\n#sphere -m m", "mem.ray:5:1: error: ", "missing '--' after flags of #sphere"));
    CHECK(fails_with(HEAD "#sphere -m -- 0 0 0 1\n", "mem.ray:4:12: error: ",
                     "expected a value for flag -m of #sphere, got '--'"));
    CHECK(fails_with(HEAD "#sphere -m m -u -- 0 0 0 1\n", "mem.ray:4:17: error: ", "expected a number, got '--'"));
    CHECK(fails_with(HEAD "#light_dir 1 1 1 0 0 1\n", "mem.ray:4:12: error: ", "unexpected symbol '1'"));
    /* a token beginning with -- ends the flags */
    CHECK(loads_clean(HEAD "#sphere -m m --x 0 0 0 1\n"));
    /* flags in any order, comments between them */
    CHECK(loads_clean(HEAD "#sphere /* c */ -t -n s // c\n -m m -- 0 0 0 1\n"));
    /* names longer than the name buffer are an error, not silently cut */
    char text[600];
    char name[200];
    memset(name, 'n', 150);
    name[150] = '\0';
    snprintf(text, sizeof text, HEAD "#sphere -m %s -- 0 0 0 1\n", name);
    CHECK(fails_with(text, "mem.ray:4:12: error: ", "name too long"));
}

/* ---- lights ---- */

static void test_lights(void)
{
    loaded l;
    load(&l, HEAD "#light_dir -n d -- 1 2 3  0 0 -2\n"
                  "#light_point -n p -r 0.25 -- 1 1 1  1 2 3  -1 0 0\n"
                  "#light_point -- 1 1 1  0 0 0  2 -1 3\n"
                  "#light_spot -- 1 1 1  0 0 0  0 3 0  0 0 0  8 0.5\n"
                  "#light_point -n p -- 1 1 1  0 0 0  0 0.5 0\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0 && l.scene->nlights == 5) {
        const rt_light *L = l.scene->lights;
        CHECK(L[0].kind == RT_LIGHT_DIR && strcmp(L[0].name, "d") == 0 && near3(L[0].color, 1, 2, 3));
        CHECK(near3(L[0].dir, 0, 0, -1) && L[0].radius < 0);
        CHECK(L[1].kind == RT_LIGHT_POINT && near3(L[1].pos, 1, 2, 3) && near3(L[1].atten, 1, 0, 0));
        CHECK(L[1].radius == 0.25);
        CHECK(near3(L[2].atten, 2, 0, 3) && L[2].radius < 0);
        CHECK(L[3].kind == RT_LIGHT_SPOT && near3(L[3].dir, 0, 1, 0) && near3(L[3].atten, 1, 0, 0));
        CHECK(L[3].cutoff == 8 && L[3].dropoff == 0.5);
        CHECK(near3(L[4].atten, 0, 0.5, 0)); /* lights are not keyed by name: both "p" stay */
    } else {
        CHECK(0);
    }
    unload(&l);
    CHECK(fails_with(HEAD "#light_dir -- 1 1 1 0 0 0\n", "mem.ray:4:21: error: ", "#light_dir direction is zero"));
    CHECK(fails_with(HEAD "#light_spot -- 1 1 1  0 0 0  0 0 0  1 0 0 10 1\n", "mem.ray:4:30: error: ",
                     "#light_spot direction is zero"));
    CHECK(fails_with(HEAD "#light_point -r -1 -- 1 1 1 0 0 0 1 0 0\n", "mem.ray:4:17: error: ",
                     "light radius must be >= 0"));
    CHECK(fails_with(HEAD "#group_begin --\n 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n #light_point -- 1 1 1 0 0 0 1 0 0\n",
                     "mem.ray:6:2: error: ", "#light_point not allowed inside #group_begin (opened at line 4)"));
}

/* ---- materials ---- */

static void test_materials(void)
{
    loaded l;
    load(&l, HEAD "#material -n k -- 0 0 0  0 0 0  0 0 0  0 0 0  1.5 -0.5 0.5\n");
    CHECK(l.rc == 0 && l.diag.nwarnings == 3);
    CHECK(has_msg(&l, "mem.ray:4:47: warning: kshine 1.5 clamped to [0,1]"));
    CHECK(has_msg(&l, "mem.ray:4:51: warning: ktrans -0.5 clamped to [0,1]"));
    CHECK(has_msg(&l, "mem.ray:4:56: warning: refind 0.5 below 1 set to 1"));
    if (l.rc == 0) {
        const rt_material *k = &l.scene->materials[1];
        CHECK(k->kshine == 1 && k->ktrans == 0 && k->refind == 1);
    }
    unload(&l);

    load(&l, HEAD "#material -n p -p -po 5 -pp 0.25 -ps 2 -pa 0.5 -pg g -pf 1-abs(x)^2 --\n"
                  " .1 .2 .3  .4 .5 .6  .7 .8 .9  1 0 0  .5 .25 1.5\n"
                  "#grad_begin -n g -- 0 0 0 0  1 1 1 1 #grad_end\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_material *p = &l.scene->materials[1];
        CHECK(strcmp(p->name, "p") == 0 && p->procedural && p->octaves == 5 && p->persistence == 0.25);
        CHECK(p->pscale == 2 && p->poffset == 0.5 && p->gradient == 0 && strcmp(p->grad_name, "g") == 0);
        CHECK(strcmp(p->expr, "1-abs(x)^2") == 0);
        CHECK(near3(p->ambient, .1, .2, .3) && near3(p->diffuse, .4, .5, .6) && near3(p->specular, .7, .8, .9));
        CHECK(near3(p->emissive, 1, 0, 0) && p->kshine == .5 && p->ktrans == .25 && p->refind == 1.5);
    }
    unload(&l);

    /* a later material of the same name replaces the earlier one, in its place */
    load(&l, HEAD MAT("other") "#sphere -m m -- 0 0 0 1\n"
                  "#material -n m -- 1 1 1 0 0 0 0 0 0 0 0 0 0 0 1\n");
    CHECK(l.rc == 0 && l.scene && l.scene->nmaterials == 2);
    if (l.rc == 0) {
        CHECK(l.scene->shapes[0]->material == 0 && l.scene->materials[0].ambient[0] == 1);
        CHECK(l.scene->materials[0].loc.line == 6);
    }
    unload(&l);

    load(&l, HEAD "#material -n i -po 2.5 -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n");
    CHECK(l.rc == 0 && l.scene && l.scene->materials[1].octaves == 2);
    CHECK(has_msg(&l, "mem.ray:4:20: warning: number '2.5' read as 2"));
    unload(&l);

    CHECK(fails_with(HEAD "#material -n z -po 0 -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n", "mem.ray:4:20: error: ",
                     "-po (octaves) must be >= 1, got 0"));
    CHECK(fails_with(HEAD "#material -n e -pf sin(x -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n", "mem.ray:4:25: error: ",
                     "invalid -pf expression 'sin(x'"));
    CHECK(fails_with(HEAD "#material -n e -pf x+y -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n", "mem.ray:4:22: error: ",
                     "unknown name 'y'"));
    CHECK(fails_with(HEAD "#material -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n", "mem.ray:4:1: error: ",
                     "missing required flag -n"));
    CHECK(fails_with(HEAD "#material -n q -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n#sphere", "mem.ray:5:1: error: ",
                     "#material needs 15 numbers, 14 read"));
    CHECK(fails_with(HEAD "#material -n q -pg nog -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n", "mem.ray:4:1: error: ",
                     "undefined gradient 'nog'"));
}

static void test_material_maps(void)
{
    loaded l;
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("../shared/external-scenes/hmc-rayFiles-2015/11.texture.ray", NULL, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_material *m = &l.scene->materials[0];
        CHECK(strcmp(m->tex_path, "stripes.bmp") == 0 && m->tex != NULL); /* relative to the .ray file */
        CHECK(l.scene->shapes[0]->texture);
    }
    unload(&l);

    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("../shared/external-scenes/hmc-rayFiles-2015/test_cone.ray", NULL, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.diag.nwarnings == 1 && l.diag.nerrors == 0);
    CHECK(has_msg(&l, "test_cone.ray:32:27: warning: cannot load texture 'warning.bmp' for material 'mTextured': "));
    if (l.rc == 0) CHECK(l.scene->materials[0].tex == NULL && strcmp(l.scene->materials[0].tex_path, "warning.bmp") == 0);
    unload(&l);

    load(&l, HEAD "#material -n t -t none.bmp -u none.bmp -a none.png -x none.ppm --\n"
                  " 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n");
    CHECK(l.rc == 0 && l.diag.nwarnings == 4);
    CHECK(has_msg(&l, "cannot load texture 'none.bmp' for material 't'"));
    CHECK(has_msg(&l, "cannot load bump map 'none.bmp' for material 't'"));
    CHECK(has_msg(&l, "cannot load transparency map 'none.png' for material 't'"));
    CHECK(has_msg(&l, "cannot load cutout map 'none.ppm' for material 't'"));
    if (l.rc == 0) {
        const rt_material *t = &l.scene->materials[1];
        CHECK(!t->tex && !t->bump && !t->alpha && !t->cut && strcmp(t->cut_path, "none.ppm") == 0);
    }
    unload(&l);
}

/* ---- shapes ---- */

static void test_shapes(void)
{
    loaded l;
    load(&l, HEAD "#triangle -m m -t -- 0 0 0 .1 .2  1 0 0 .3 .4  0 1 0 .5 .6\n"
                  "#triangle -m m -u 0 -- 0 0 0  1 0 0  2 0 0\n" /* zero area is fine */
                  "#triangle -m m -u 2 -- 0 0 0 0 0  1 0 0 1 0  0 1 0 0 1\n"
                  "#box -m m -a -x -- 1 2 3  -4 5 -6\n"
                  "#box -m m -- 0 0 0  0 1 1\n"
                  "#cylinder -m m -c -- 1 2 3 .5 2\n"
                  "#cone -m m -- 1 2 3 .5 2\n"
                  "#torus -m m -- 0 0 0 2 .5\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0 && l.scene->nshapes == 8) {
        rt_shape **s = l.scene->shapes;
        const double tri[15] = {0, 0, 0, 1, 0, 0, 0, 1, 0, .1, .2, .3, .4, .5, .6};
        int same = 1;
        for (int i = 0; i < 15; i++) same &= near(s[0]->data[i], tri[i]);
        CHECK(s[0]->kind == RT_SHAPE_TRIANGLE && s[0]->has_uv && s[0]->texture && same);
        CHECK(!s[1]->has_uv && s[1]->bump == 0 && s[1]->data[6] == 2);
        CHECK(s[2]->has_uv && s[2]->bump == 2 && s[2]->data[14] == 1);
        CHECK(s[3]->kind == RT_SHAPE_BOX && near3(s[3]->data + 3, 4, 5, 6) && s[3]->alpha && s[3]->cutout);
        CHECK(s[4]->data[3] == 0);
        CHECK(s[5]->kind == RT_SHAPE_CYLINDER && s[5]->closed && s[5]->data[3] == .5 && s[5]->data[4] == 2);
        CHECK(s[6]->kind == RT_SHAPE_CONE && !s[6]->closed);
        CHECK(s[7]->kind == RT_SHAPE_TORUS && s[7]->data[3] == 2 && s[7]->data[4] == .5);
        for (int i = 0; i < 8; i++) CHECK(s[i]->material == 0 && s[i]->loc.line == 4 + i);
    } else {
        CHECK(0);
    }
    unload(&l);

    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0 0\n", "mem.ray:4:23: error: ", "sphere radius must be > 0, got 0"));
    CHECK(fails_with(HEAD "#sphere -m m -- 0 0 0 -1\n", "mem.ray:4:23: error: ", "sphere radius must be > 0"));
    CHECK(fails_with(HEAD "#torus -m m -- 0 0 0 1 -1\n", "mem.ray:4:24: error: ", "torus minor radius must be > 0"));
    CHECK(fails_with(HEAD "#torus -m m -- 0 0 0 0 1\n", "mem.ray:4:22: error: ", "torus major radius must be > 0"));
    CHECK(fails_with(HEAD "#cylinder -m m -- 0 0 0 1 0\n", "mem.ray:4:27: error: ", "cylinder length must be > 0"));
    CHECK(fails_with(HEAD "#cone -m m -- 0 0 0 -2 1\n", "mem.ray:4:21: error: ", "cone radius must be > 0"));
    CHECK(fails_with(HEAD "#triangle -m m -t -- 0 0 0 0 0  1 0 0 0 0  0 1 0\n#sphere", "mem.ray:5:1: error: ",
                     "needs 15 numbers, 13 read"));
    CHECK(fails_with(HEAD "#sphere -m nope -- 0 0 0 1\n", "mem.ray:4:1: error: ", "undefined material 'nope'"));
    /* the earliest unresolved name in the file is reported, even inside a later-walked macro */
    CHECK(fails_with(HEAD "#macro_begin -n a -- #sphere -m early -- 0 0 0 1 #macro_end\n"
                          "#sphere -m late -- 0 0 0 1\n",
                     "mem.ray:4:22: error: ", "undefined material 'early'"));
}

/* ---- groups ---- */

static void test_groups(void)
{
    loaded l;
    load(&l, HEAD05 "#group_begin -n outer --\n"
                    "  #group_begin -- #sphere -m m -- 0 0 0 1 #group_end\n"
                    "  #rotate 90 0 0 1\n" /* not a transform any more: it follows a shape */
                    "#group_end\n");
    CHECK(l.rc == 2 && has_msg(&l, "mem.ray:6:3: error: #rotate not allowed inside #group_begin (opened at line 4)"));
    unload(&l);

    load(&l, HEAD05 "#group_begin -n g --\n #translate 1 0 0 #rotate 90 0 0 1 #scale 2 2 2\n"
                    " #sphere -m m -- 0 0 0 1\n #group_begin -- #group_end\n#group_end\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_shape *g = l.scene->shapes[0];
        CHECK(g->kind == RT_SHAPE_GROUP && strcmp(g->name, "g") == 0 && g->nchildren == 2);
        double out[3];
        rt_mat4_apply_point(&g->xform, (double[3]){1, 0, 0}, out); /* scale, rotate, translate */
        CHECK(near3(out, 1, 2, 0));
        const rt_mat4 *id = &g->children[1]->xform;
        CHECK(id->m[0] == 1 && id->m[3] == 0 && id->m[5] == 1 && id->m[10] == 1);
    }
    unload(&l);

    CHECK(fails_with(HEAD05 "#group_begin -- 1 0 0\n", "mem.ray:4:17: error: ", "unexpected '1' in the transform of #group_begin"));
    CHECK(fails_with(HEAD05 "#group_begin --\n#rotate 90 0 0 0\n#group_end\n", "mem.ray:5:1: error: ", "zero rotation axis"));
    CHECK(fails_with(HEAD05 "#group_begin --\n#scale 0 1 1\n#group_end\n", "mem.ray:4:1: error: ", "singular group transform"));
    CHECK(fails_with(HEAD "#group_begin -- 1 0 0 0  0 1 0 0  0 0 0 0  0 0 0 1 #group_end\n", "mem.ray:4:1: error: ",
                     "singular group transform"));
    CHECK(fails_with(HEAD "#group_begin -- 1 0 0 0  0 1 0 0  0 0 1 0 #group_end\n", "mem.ray:4:43: error: ",
                     "expected a number, got '#group_end'"));
    CHECK(fails_with(HEAD "\n#group_begin -- 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n #sphere -m m -- 0 0 0 1\n",
                     "mem.ray:5:1: error: ", "missing #group_end for the #group_begin opened at line 5"));
    CHECK(fails_with(HEAD05 "#group_begin --\n #group_end #group_begin -- #sphere -m m -- 0 0 0 1\n foo\n#group_end\n", "mem.ray:6:2: error: ",
                     "unexpected 'foo' inside #group_begin (opened at line 5; expected a shape or #group_end)"));
    CHECK(fails_with(HEAD05 "#group_begin --\n #spherex\n#group_end\n", "mem.ray:5:2: error: ",
                     "unknown directive '#spherex' (did you mean #sphere?)"));
    CHECK(fails_with(HEAD05 "#group_begin --\n #camera 0 0 0 0 0 -1 0 1 0 30\n#group_end\n", "mem.ray:5:2: error: ",
                     "#camera not allowed inside #group_begin"));

    /* nesting is bounded, so a hostile file cannot exhaust the stack */
    size_t n = 300, cap = 40 + n * 32;
    char *deep = malloc(cap);
    size_t len = (size_t)snprintf(deep, cap, HEAD05);
    for (size_t i = 0; i < n; i++) len += (size_t)snprintf(deep + len, cap - len, "#group_begin --\n");
    CHECK(fails_with(deep, "mem.ray:", "nested too deeply"));
    free(deep);
}

/* ---- macros ---- */

static void test_macros(void)
{
    loaded l;
    load(&l, HEAD "#macro_instance mac\n"
                  "#macro_begin -n mac -- #sphere -m m -- 0 0 0 1 #macro_end\n"
                  "#macro_begin -n mac -- #sphere -m m -- 0 0 0 2 #box -m m -- 0 0 0 1 1 1 #macro_end\n"
                  "#macro_begin -n other -- #macro_instance mac #macro_end\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        rt_scene *s = l.scene;
        CHECK(s->nmacros == 2 && strcmp(s->macros[0].name, "mac") == 0 && s->macros[0].nchildren == 2);
        CHECK(s->macros[0].children[0]->data[3] == 2 && s->macros[0].children[1]->material == 0);
        CHECK(s->shapes[0]->kind == RT_SHAPE_MACRO_INSTANCE && s->shapes[0]->ref == 0 &&
              strcmp(s->shapes[0]->ref_name, "mac") == 0);
        CHECK(s->macros[1].children[0]->ref == 0);
    }
    unload(&l);

    CHECK(fails_with(HEAD "#macro_instance nope\n", "mem.ray:4:1: error: ", "undefined macro 'nope'"));
    CHECK(fails_with(HEAD "#macro_instance\n", "mem.ray:4:16: error: ", "unexpected end of file (expected a macro name"));
    CHECK(fails_with(HEAD "#macro_begin -n a --\n #macro_instance a\n#macro_end\n", "mem.ray:5:2: error: ",
                     "macro 'a' instances itself"));
    CHECK(fails_with(HEAD05 "#macro_begin -n a -- #macro_instance b #macro_end\n"
                            "#macro_begin -n b -- #group_begin -- #macro_instance a #group_end #macro_end\n",
                     "mem.ray:5:38: error: ", "macro 'a' instances itself (a -> b -> a)"));
    CHECK(fails_with(HEAD "#macro_begin -- #macro_end\n", "mem.ray:4:1: error: ", "missing required flag -n"));
    CHECK(fails_with(HEAD "#macro_begin -n a --\n #material -n x -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n#macro_end\n",
                     "mem.ray:5:2: error: ", "#material not allowed inside #macro_begin (opened at line 4)"));
    CHECK(fails_with(HEAD "#macro_begin -n a --\n #sphere -m m -- 0 0 0 1\n", "mem.ray:4:1: error: ",
                     "missing #macro_end"));
    CHECK(fails_with(HEAD "#rayfile_instance r\n", "mem.ray:4:1: error: ", "undefined rayfile include 'r'"));
}

/* ---- CSG ---- */

static void test_csg(void)
{
    loaded l;
    load(&l, HEAD05 "#csg_begin -o difference --\n #sphere -m m -- 0 0 0 1\n"
                    " #csg_begin -n in -o inv -- #box -m m -- 0 0 0 1 1 1 #csg_end\n#csg_end\n"
                    "#group_begin -- #csg_begin -o xor -- #macro_instance k #sphere -m m -- 0 0 0 1 #csg_end #group_end\n"
                    "#macro_begin -n k -- #csg_begin -o union -- #sphere -m m -- 0 0 0 1 #sphere -m m -- 1 0 0 1 #csg_end #macro_end\n"
                    "#csg_begin -o intersection -- #sphere -m m -- 0 0 0 1 #sphere -m m -- 1 0 0 1 #csg_end\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        rt_shape **s = l.scene->shapes;
        CHECK(l.scene->nshapes == 3);
        CHECK(s[0]->kind == RT_SHAPE_CSG && s[0]->csg_op == RT_CSG_DIFFERENCE && s[0]->nchildren == 2);
        CHECK(s[0]->children[1]->kind == RT_SHAPE_CSG && s[0]->children[1]->csg_op == RT_CSG_INV &&
              strcmp(s[0]->children[1]->name, "in") == 0 && s[0]->children[1]->children[0]->material == 0);
        CHECK(s[1]->children[0]->csg_op == RT_CSG_XOR && s[1]->children[0]->children[0]->ref == 0);
        CHECK(l.scene->macros[0].children[0]->csg_op == RT_CSG_UNION);
        CHECK(s[2]->csg_op == RT_CSG_INTERSECTION);
    }
    unload(&l);

    CHECK(fails_with(HEAD "#csg_begin -o difference -- #sphere -m m -- 0 0 0 1 #csg_end\n", "mem.ray:4:1: error: ",
                     "#csg_begin -o difference needs 2 operands, got 1"));
    CHECK(fails_with(HEAD "#csg_begin -o inv -- #sphere -m m -- 0 0 0 1 #sphere -m m -- 0 0 0 1 #csg_end\n",
                     "mem.ray:4:1: error: ", "#csg_begin -o inv needs 1 operand, got 2"));
    CHECK(fails_with(HEAD "#csg_begin -o minus -- #csg_end\n", "mem.ray:4:15: error: ",
                     "unknown CSG operation 'minus' (expected union, intersection, difference, xor or inv)"));
    CHECK(fails_with(HEAD "#csg_begin -n c -- #csg_end\n", "mem.ray:4:1: error: ", "missing required flag -o"));
    CHECK(fails_with(HEAD "#csg_begin -o union -- #sphere -m m -- 0 0 0 1\n", "mem.ray:4:1: error: ",
                     "missing #csg_end for the #csg_begin opened at line 4"));
}

/* ---- gradients ---- */

static void test_gradients(void)
{
    loaded l;
    load(&l, HEAD "#grad_begin -n g -- 1 0 1 0  0 0 0 0 /* c */ 0.5 0 0 1  0.5 1 1 1 #grad_end\n"
                  "#grad_begin -n h -- 0 1 1 1 #grad_end\n#grad_begin -n h -- 0 0 0 1 #grad_end\n");
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_gradient *g = &l.scene->gradients[0];
        CHECK(l.scene->ngradients == 2 && g->nkeys == 4 && strcmp(g->name, "g") == 0);
        CHECK(g->keys[0].t == 0 && g->keys[1].t == 0.5 && g->keys[2].t == 0.5 && g->keys[3].t == 1);
        CHECK(g->keys[1].rgb[2] == 1 && g->keys[1].rgb[0] == 0 && g->keys[2].rgb[0] == 1); /* stable */
        CHECK(l.scene->gradients[1].keys[0].rgb[0] == 0); /* the later "h" replaced the earlier */
    }
    unload(&l);
    CHECK(fails_with(HEAD "#grad_begin -n g -- #grad_end\n", "mem.ray:4:1: error: ", "gradient 'g' has no entries"));
    CHECK(fails_with(HEAD "#grad_begin -n g -- 0 0 0 0\n", "mem.ray:4:1: error: ", "missing #grad_end"));
    CHECK(fails_with(HEAD "#grad_begin -n g -- 0 0 0 0 1 1 #grad_end\n", "mem.ray:4:33: error: ",
                     "expected a number, got '#grad_end'"));
    CHECK(fails_with(HEAD "#grad_begin -- 0 0 0 0 #grad_end\n", "mem.ray:4:1: error: ", "missing required flag -n"));
}

/* ---- includes ---- */

typedef struct tmpdir {
    char path[256];
    char files[16][300];
    int nfiles;
} tmpdir;

static const char *write_file(tmpdir *t, const char *name, const char *text)
{
    char path[300];
    snprintf(path, sizeof path, "%s/%s", t->path, name);
    char *p = memcpy(t->files[t->nfiles++], path, sizeof path);
    FILE *f = fopen(p, "wb");
    if (f) {
        fputs(text, f);
        fclose(f);
    }
    return p;
}

static void remove_all(tmpdir *t)
{
    for (int i = t->nfiles - 1; i >= 0; i--) remove(t->files[i]);
    rmdir(t->path);
}

static void test_includes(void)
{
    tmpdir t = {.nfiles = 0};
    snprintf(t.path, sizeof t.path, "/tmp/rt_test_parser_XXXXXX");
    if (!mkdtemp(t.path)) {
        CHECK(!"mkdtemp failed");
        return;
    }
    char sub[300], msg[1200];
    snprintf(sub, sizeof sub, "%s/sub", t.path);
    mkdir(sub, 0700);

    /* an included file keeps its own materials and needs no camera */
    const char *main_ray = write_file(&t, "main.ray", HEAD "#rayfile_instance part\n"
                                                      "#rayfile_include -n part -f sub/part.ray --\n");
    write_file(&t, "sub/part.ray", "#version HMCCS155FALL2005\n" MAT("own") MAT("m")
                                   "#light_point -- 1 1 1 0 0 0 1 0 0\n#sphere -m m -- 0 0 0 1\n");
    loaded l;
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(main_ray, NULL, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        rt_scene *s = l.scene;
        CHECK(s->nincludes == 1 && strcmp(s->includes[0].name, "part") == 0);
        rt_scene *inc = s->includes[0].scene;
        snprintf(msg, sizeof msg, "%s/sub/part.ray", t.path);
        CHECK(strcmp(s->includes[0].path, msg) == 0 && strcmp(inc->path, msg) == 0);
        CHECK(inc->version == 2005 && inc->nmaterials == 2 && !inc->has_camera && inc->nlights == 1);
        CHECK(inc->shapes[0]->material == 1 && strcmp(inc->shapes[0]->loc.file, msg) == 0);
        CHECK(s->shapes[0]->kind == RT_SHAPE_RAYFILE_INSTANCE && s->shapes[0]->ref == 0);
    }
    unload(&l);

    /* a cycle through two files, reported at the include that starts it */
    const char *a = write_file(&t, "a.ray", HEAD "\n#rayfile_include -n b -f b.ray --\n");
    write_file(&t, "b.ray", "#version HMCCS155FALL2002\n#rayfile_include -n a -f ./a.ray --\n");
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(a, NULL, &l.diag, &l.scene);
    snprintf(msg, sizeof msg, "%s:5:26: error: include cycle: %s -> %s/b.ray -> %s/a.ray", a, a, t.path, t.path);
    CHECK(l.rc == 2 && l.scene == NULL && l.diag.first_error && strcmp(l.diag.first_error, msg) == 0);
    if (l.diag.first_error && strcmp(l.diag.first_error, msg) != 0)
        fprintf(stderr, "  got      %s\n  expected %s\n", l.diag.first_error, msg);
    unload(&l);

    const char *self = write_file(&t, "self.ray", HEAD "#rayfile_include -n me -f self.ray --\n");
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(self, NULL, &l.diag, &l.scene);
    snprintf(msg, sizeof msg, "include cycle: %s -> %s", self, self);
    CHECK(l.rc == 2 && has_msg(&l, msg));
    unload(&l);

    /* depth: d0 -> d1 -> d2 -> d3 */
    const char *d0 = write_file(&t, "d0.ray", HEAD "#rayfile_include -n x -f d1.ray --\n");
    write_file(&t, "d1.ray", "#version HMCCS155FALL2002\n#rayfile_include -n x -f d2.ray --\n");
    write_file(&t, "d2.ray", "#version HMCCS155FALL2002\n#rayfile_include -n x -f d3.ray --\n");
    write_file(&t, "d3.ray", "#version HMCCS155FALL2002\n");
    rt_load_opts two = {.max_include_depth = 2};
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(d0, &two, &l.diag, &l.scene);
    snprintf(msg, sizeof msg, "%s/d2.ray:2:26: error: include depth exceeds 2", t.path);
    CHECK(l.rc == 2 && has_msg(&l, msg));
    unload(&l);
    rt_load_opts three = {.max_include_depth = 3};
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(d0, &three, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.scene->includes[0].scene->includes[0].scene->includes[0].scene->version == 2002);
    unload(&l);

    /* errors inside an included file name that file */
    const char *bad = write_file(&t, "bad.ray", HEAD "#rayfile_include -n x -f broken.ray --\n");
    write_file(&t, "broken.ray", "#version HMCCS155FALL2002\n#sphere -m nothing -- 0 0 0 1\n");
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(bad, NULL, &l.diag, &l.scene);
    snprintf(msg, sizeof msg, "%s/broken.ray:2:1: error: undefined material 'nothing'", t.path);
    CHECK(l.rc == 2 && l.diag.first_error && strcmp(l.diag.first_error, msg) == 0);
    unload(&l);

    const char *missing = write_file(&t, "missing.ray", HEAD "#rayfile_include -n x -f nofile.ray --\n");
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(missing, NULL, &l.diag, &l.scene);
    snprintf(msg, sizeof msg, "%s:4:26: error: cannot open included rayfile 'nofile.ray': No such file or directory",
             missing);
    CHECK(l.rc == 2 && l.diag.first_error && strcmp(l.diag.first_error, msg) == 0);
    unload(&l);

    CHECK(fails_with(HEAD "#rayfile_include -n x --\n", "mem.ray:4:1: error: ", "missing required flag -f"));
    remove_all(&t);

    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("/nonexistent/scene.ray", NULL, &l.diag, &l.scene);
    CHECK(l.rc == 2 && l.scene == NULL &&
          has_msg(&l, "/nonexistent/scene.ray: error: cannot open scene file '/nonexistent/scene.ray'"));
    unload(&l);
}

/* ---- expressions ---- */

static void test_expressions(void)
{
    static const struct {
        const char *expr;
        double x, want;
    } table[] = {
        {"x", 0.5, 0.5},
        {"1-abs(x)^2", -0.5, 0.75},
        {"-x^2", 3, -9},            /* ^ binds tighter than unary minus */
        {"-2^2", 0, -4},
        {"2^3^2", 0, 512},          /* right-associative */
        {"(2^3)^2", 0, 64},
        {"2^-1", 0, 0.5},
        {"--x", 2, 2},
        {"-(x+1)", 1, -2},
        {"x-1-1", 0, -2},           /* left-associative */
        {"8/2/2", 0, 2},
        {"2*3+4*5", 0, 26},
        {"2+3*4^2", 0, 50},
        {"min(x,0.25)+max(x,1)", 0.5, 1.25},
        {"clamp(x*2,0,1)", 0.8, 1},
        {"clamp(x*2,0,1)", 0.2, 0.4},
        {"fract(x)", -0.25, 0.75},
        {"floor(x)", -0.25, -1},
        {"pow(x,3)", 2, 8},
        {"sqrt(x)+exp(0)+log(1)", 4, 3},
        {"cos(0)*tan(0)+1/4", 0, 0.25},
        {"abs(sin(x*8.0))", 0.5, 0.7568024953079282},   /* |sin 4| */
        {"1e-1*10", 0, 1},
        {".5+5.", 0, 5.5},
        {"((((x))))", 7, 7},
    };
    for (size_t i = 0; i < sizeof table / sizeof table[0]; i++) {
        double got = rt_expr_eval(table[i].expr, table[i].x);
        int ok = fabs(got - table[i].want) < 1e-12;
        if (!ok) fprintf(stderr, "  %s at x=%g: got %.17g, want %.17g\n", table[i].expr, table[i].x, got, table[i].want);
        CHECK(ok);
        CHECK(rt_expr_check(table[i].expr, NULL, 0, NULL) == 0);
    }

    static const struct {
        const char *expr;
        int col;
        const char *msg;
    } bad[] = {
        {"", 1, "empty expression"},
        {"sin(x", 6, "expected ',' or ')'"},
        {"x+", 3, "expected a number, x, a function or '('"},
        {"foo(x)", 1, "unknown name 'foo'"},
        {"y", 1, "unknown name 'y'"},
        {"sinx", 1, "unknown name 'sinx'"},
        {"sin", 4, "expected '(' after sin"},
        {"min(x)", 6, "min takes 2 arguments, got 1"},
        {"clamp(x,1)", 10, "clamp takes 3 arguments, got 2"},
        {"abs(x,1)", 7, "abs takes 1 argument"},
        {"2x", 2, "unexpected 'x'"},
        {"x)", 2, "unbalanced ')'"},
        {"(x", 1, "unbalanced '('"},
        {"x**2", 3, "expected a number"},
        {"x^", 3, "expected a number"},
        {"1..2", 3, "unexpected '.'"},
        {"+x", 1, "expected a number"},
        {"1e999", 1, "out of range"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char err[256] = "";
        int col = -1;
        int rc = rt_expr_check(bad[i].expr, err, sizeof err, &col);
        int ok = rc == -1 && col == bad[i].col && strstr(err, bad[i].msg);
        if (!ok) fprintf(stderr, "  '%s': rc %d col %d err '%s'\n", bad[i].expr, rc, col, err);
        CHECK(ok);
        CHECK(isnan(rt_expr_eval(bad[i].expr, 0)));
    }

    static const struct {
        const char *expr, *c;
    } code[] = {
        {"x^2", "pow(x,R(2.0))"},
        {"-x^2", "(-pow(x,R(2.0)))"},
        {"1-abs(x)^2", "(R(1.0)-pow(fabs(x),R(2.0)))"},
        {"fract(x*2)", "((x*R(2.0))-floor((x*R(2.0))))"},
        {"clamp(x,0,1)", "clamp(x,R(0.0),R(1.0))"},
        {"min(x,0.5)+max(x,.1)", "(fmin(x,R(0.5))+fmax(x,R(0.1)))"},
        {"sin(x*8.0)", "sin((x*R(8.0)))"},
        {"1e20/x", "(R(1e+20)/x)"},
        {"pow(x,3)", "pow(x,R(3.0))"},
    };
    for (size_t i = 0; i < sizeof code / sizeof code[0]; i++) {
        char out[256];
        int rc = rt_expr_to_c(code[i].expr, out, sizeof out);
        int ok = rc == 0 && strcmp(out, code[i].c) == 0;
        if (!ok) fprintf(stderr, "  to_c '%s': rc %d '%s', want '%s'\n", code[i].expr, rc, out, code[i].c);
        CHECK(ok);
    }
    char small[8];
    CHECK(rt_expr_to_c("sin(x)+cos(x)", small, sizeof small) == -1);
    CHECK(rt_expr_to_c("sin(", small, sizeof small) == -1);

    /* bounded nesting */
    char deep[1202];
    memset(deep, '(', 600);
    deep[600] = 'x';
    memset(deep + 601, ')', 600);
    deep[1201] = '\0';
    char err[256];
    int col;
    CHECK(rt_expr_check(deep, err, sizeof err, &col) == -1 && strstr(err, "nested too deeply"));
}


/* ---- files given in memory ---- */

#define TEX2 "P3\n2 2\n255\n255 0 0  0 255 0\n0 0 255  255 255 255\n"

static rt_memory_file mem_file(const char *path, const char *text)
{
    return (rt_memory_file){path, (const unsigned char *)text, strlen(text)};
}

static void test_memory_files(void)
{
    /* an absolute scene path, an include through a sub-directory, a map through `..`, an
     * absolute map path: every lookup is the path the loader joins, nothing read from disk */
    rt_memory_file files[] = {
        mem_file("/nowhere/top.ray", HEAD "#rayfile_include -n part -f sub/part.ray --\n"
                                     "#material -n t -t /elsewhere/abs.ppm -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
                                     "#rayfile_instance part\n"),
        mem_file("/nowhere/sub/part.ray", "#version HMCCS155FALL2002\n"
                                          "#material -n p -t ./../tex.ppm -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
                                          "#sphere -m p -t -- 0 0 0 1\n"),
        mem_file("/nowhere/sub/../tex.ppm", TEX2),
        mem_file("/elsewhere/abs.ppm", TEX2),
    };
    rt_load_opts mem = {.files = files, .nfiles = 4};
    loaded l;
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("/nowhere/top.ray", &mem, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.diag.nmsgs == 0);
    if (l.rc == 0) {
        const rt_scene *s = l.scene;
        CHECK(s->nincludes == 1 && s->includes[0].scene->materials[0].tex != NULL);
        CHECK(s->includes[0].scene->materials[0].tex->width == 2 && s->includes[0].scene->materials[0].tex->rgb[0] == 1);
        CHECK(s->materials[1].tex != NULL);
        const char *order[] = {"/nowhere/top.ray", "/nowhere/sub/part.ray", "/nowhere/sub/../tex.ppm",
                               "/elsewhere/abs.ppm"};
        CHECK(s->ninputs == 4);
        for (int i = 0; i < 4 && i < s->ninputs; i++)
            CHECK(strcmp(s->inputs[i].path, order[i]) == 0 && !s->inputs[i].on_disk && !s->inputs[i].data);
    }
    unload(&l);

    /* a path not in the table is missing, even where the disk has it; a map: a warning as for a
     * missing file, an include: the error */
    rt_memory_file only_top[] = {mem_file("top.ray", HEAD "#material -n t -t ../shared/external-scenes/"
                                                     "hmc-rayFiles-2015/stripes.bmp -- 0 0 0 0 0 0 0 0 0 0 0 0 0 0 1\n"
                                                     "#rayfile_include -n x -f README.md --\n")};
    rt_load_opts one = {.files = only_top, .nfiles = 1};
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("top.ray", &one, &l.diag, &l.scene);
    CHECK(l.rc == 2 && has_msg(&l, "top.ray:4:19: warning: cannot load texture '../shared/external-scenes/hmc-rayFiles"
                                   "-2015/stripes.bmp' for material 't': cannot open '../shared/external-scenes/"
                                   "hmc-rayFiles-2015/stripes.bmp': No such file or directory"));
    CHECK(has_msg(&l, "top.ray:5:26: error: cannot open included rayfile 'README.md': No such file or directory"));
    unload(&l);
    rt_diag_init(&l.diag);
    CHECK(rt_scene_load("/nowhere/sub/part.ray", &one, &l.diag, &l.scene) == 2 &&
          has_msg(&l, "cannot open scene file '/nowhere/sub/part.ray': No such file or directory"));
    unload(&l);

    /* the limits of files on disk: the texel budget (from the header), the scene size, cycles */
    rt_load_opts small = {.files = files, .nfiles = 4, .max_texels = 3};
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load("/nowhere/top.ray", &small, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.diag.nwarnings == 2 && has_msg(&l, "has 4 texels, over the limit of 3 texels"));
    unload(&l);
    rt_memory_file huge[] = {{"big.ray", (const unsigned char *)"", RT_MAX_SCENE_BYTES + 1}};
    rt_load_opts big = {.files = huge, .nfiles = 1};
    rt_diag_init(&l.diag);
    CHECK(rt_scene_load("big.ray", &big, &l.diag, &l.scene) == 2 && has_msg(&l, "over the limit of 1073741824 bytes"));
    unload(&l);
    rt_memory_file cycle[] = {mem_file("d/a.ray", HEAD "#rayfile_include -n b -f b.ray --\n"),
                              mem_file("d/b.ray", "#version HMCCS155FALL2002\n#rayfile_include -n a -f ./a.ray --\n")};
    rt_load_opts cyc = {.files = cycle, .nfiles = 2};
    rt_diag_init(&l.diag);
    CHECK(rt_scene_load("d/a.ray", &cyc, &l.diag, &l.scene) == 2 &&
          has_msg(&l, "d/a.ray:4:26: error: include cycle: d/a.ray -> d/b.ray -> d/a.ray"));
    unload(&l);

    /* keep_bytes: each file's bytes as read; loading them from memory builds the same scene */
    rt_load_opts keep = {.keep_bytes = 1};
    const char *dir = "../shared/external-scenes/hmc-rayFiles-2015/11.texture.ray";
    rt_diag_init(&l.diag);
    l.rc = rt_scene_load(dir, &keep, &l.diag, &l.scene);
    CHECK(l.rc == 0 && l.scene && l.scene->ninputs == 2);
    if (l.rc == 0 && l.scene->ninputs == 2) {
        rt_memory_file back[2];
        for (int i = 0; i < 2; i++) {
            const rt_input_file *in = &l.scene->inputs[i];
            CHECK(in->on_disk && in->data != NULL);
            back[i] = (rt_memory_file){in->path, in->data, in->len};
            FILE *f = fopen(in->path, "rb");
            static unsigned char buf[1 << 18];
            size_t n = f ? fread(buf, 1, sizeof buf, f) : 0;
            if (f) fclose(f);
            /* the whole .ray file; of the map, the part its format needs (here all of it) */
            CHECK(n == in->len && memcmp(buf, in->data, n) == 0);
        }
        rt_load_opts again = {.files = back, .nfiles = 2};
        loaded m;
        rt_diag_init(&m.diag);
        m.rc = rt_scene_load(dir, &again, &m.diag, &m.scene);
        CHECK(m.rc == 0 && m.diag.nmsgs == 0);
        if (m.rc == 0) {
            const rt_image *a = l.scene->materials[0].tex, *b = m.scene->materials[0].tex;
            CHECK(a && b && a->width == b->width && a->height == b->height &&
                  memcmp(a->rgb, b->rgb, sizeof(float) * 3 * (size_t)a->width * (size_t)a->height) == 0);
            CHECK(m.scene->nshapes == l.scene->nshapes && !m.scene->inputs[0].on_disk);
        }
        unload(&m);
    }
    unload(&l);
}

int main(void)
{
    test_minimal();
    test_camera();
    test_settings();
    test_file_layout();
    test_flags();
    test_lights();
    test_materials();
    test_material_maps();
    test_shapes();
    test_groups();
    test_macros();
    test_csg();
    test_gradients();
    test_includes();
    test_memory_files();
    test_expressions();
    return check_report("test_parser");
}
