/* The OpenGL preview (manual, "OpenGL Interface"; rt-cli.md 3): the scene
 * tree walked as the packer walks it (groups, macros, rayfile instances, CSG
 * operands drawn as plain objects), compiled into two display lists, one for
 * opaque and one for transparent materials (two-pass transparency, alpha =
 * 1 - ktrans). Fixed-function lighting with the scene's first 8 lights,
 * materials as GL materials (shininess 128 kshine, at most 128), projection
 * as the original's gluPerspective(2 halfHeightAngle, W/H, 0.1, 500). */
#define _DEFAULT_SOURCE
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "view/view.h"

typedef struct build_ctx {
    view_preview *p;
    const view_toggles *t;
    const rt_scene *top;
    int transparent_pass;
    int collect; /* only create the textures (outside any display list: texture uploads are not compiled) */
} build_ctx;

static float clampf(double x) { return x < 0 ? 0.f : x > 1 ? 1.f : (float)x; }

static GLuint texture_of(view_preview *p, const rt_image *img)
{
    for (int i = 0; i < p->ntextures; i++)
        if (p->textures[i].img == img) return p->textures[i].id;
    view_gl_texture *t = realloc(p->textures, sizeof *t * (size_t)(p->ntextures + 1));
    if (!t) return 0;
    p->textures = t;
    GLuint id;
    glGenTextures(1, &id);
    glBindTexture(GL_TEXTURE_2D, id);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_REPEAT);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_REPEAT);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
    /* row 0 of the image is the top of the picture (v = 0), uploaded as t = 0 */
    glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB8, img->width, img->height, 0, GL_RGB, GL_FLOAT, img->rgb);
    glBindTexture(GL_TEXTURE_2D, 0);
    p->textures[p->ntextures++] = (view_gl_texture){img, id};
    return id;
}

static void set_material(const build_ctx *c, const rt_material *m)
{
    float alpha = (float)(1.0 - m->ktrans);
    GLfloat amb[4] = {(float)m->ambient[0], (float)m->ambient[1], (float)m->ambient[2], alpha};
    GLfloat dif[4] = {(float)m->diffuse[0], (float)m->diffuse[1], (float)m->diffuse[2], alpha};
    GLfloat spe[4] = {(float)m->specular[0], (float)m->specular[1], (float)m->specular[2], alpha};
    GLfloat emi[4] = {(float)m->emissive[0], (float)m->emissive[1], (float)m->emissive[2], alpha};
    glMaterialfv(GL_FRONT_AND_BACK, GL_AMBIENT, amb);
    glMaterialfv(GL_FRONT_AND_BACK, GL_DIFFUSE, dif);
    glMaterialfv(GL_FRONT_AND_BACK, GL_SPECULAR, spe);
    glMaterialfv(GL_FRONT_AND_BACK, GL_EMISSION, emi);
    double shine = 128.0 * m->kshine;
    glMaterialf(GL_FRONT_AND_BACK, GL_SHININESS, (float)(shine > 128 ? 128 : shine < 0 ? 0 : shine));
    /* with lighting off (Options menu) the preview shows ambient * sceneAmbient + emissive */
    const double *ia = c->top->ambient;
    glColor4f(clampf(m->ambient[0] * ia[0] + m->emissive[0]), clampf(m->ambient[1] * ia[1] + m->emissive[1]),
              clampf(m->ambient[2] * ia[2] + m->emissive[2]), alpha);
}

static void gl_matrix(const rt_mat4 *m, GLdouble g[16])
{
    /* row-major p' = M p  ->  OpenGL column-major; the bottom row is taken as 0 0 0 1 (affine, as the renderer) */
    for (int r = 0; r < 3; r++)
        for (int col = 0; col < 4; col++) g[col * 4 + r] = m->m[r * 4 + col];
    g[3] = g[7] = g[11] = 0;
    g[15] = 1;
}

static void build_items(build_ctx *c, const rt_scene *sc, rt_shape *const *items, int n, int depth);

static void build_item(build_ctx *c, const rt_scene *sc, const rt_shape *s, int depth)
{
    if (depth > 256) return;
    switch (s->kind) {
    case RT_SHAPE_GROUP:
        if (c->t->transforms && !c->collect) {
            GLdouble g[16];
            gl_matrix(&s->xform, g);
            glPushMatrix();
            glMultMatrixd(g);
        }
        build_items(c, sc, s->children, s->nchildren, depth + 1);
        if (c->t->transforms && !c->collect) glPopMatrix();
        return;
    case RT_SHAPE_MACRO_INSTANCE:
        if (s->ref >= 0) build_items(c, sc, sc->macros[s->ref].children, sc->macros[s->ref].nchildren, depth + 1);
        return;
    case RT_SHAPE_RAYFILE_INSTANCE:
        if (s->ref >= 0) {
            const rt_scene *inc = sc->includes[s->ref].scene;
            build_items(c, inc, inc->shapes, inc->nshapes, depth + 1);
        }
        return;
    case RT_SHAPE_CSG: /* the manual: CSG looks strange in the preview; its operands are drawn whole */
        build_items(c, sc, s->children, s->nchildren, depth + 1);
        return;
    default: break;
    }
    if (s->material < 0) return;
    const rt_material *m = &sc->materials[s->material];
    if (c->collect) {
        if (c->t->textures && s->texture && m->tex) texture_of(c->p, m->tex);
        return;
    }
    int transparent = m->ktrans > 0;
    if (transparent) c->p->has_transparent = 1;
    if (transparent != c->transparent_pass) return;
    set_material(c, m);
    GLuint tex = 0;
    if (c->t->textures && s->texture && m->tex)
        for (int i = 0; i < c->p->ntextures; i++)
            if (c->p->textures[i].img == m->tex) tex = c->p->textures[i].id;
    if (tex) {
        glEnable(GL_TEXTURE_2D);
        glBindTexture(GL_TEXTURE_2D, tex);
    }
    view_draw_shape(s);
    if (tex) {
        glBindTexture(GL_TEXTURE_2D, 0);
        glDisable(GL_TEXTURE_2D);
    }
}

static void build_items(build_ctx *c, const rt_scene *sc, rt_shape *const *items, int n, int depth)
{
    for (int i = 0; i < n; i++) build_item(c, sc, items[i], depth);
}

void view_preview_build(view_preview *p, const rt_scene *scene, const view_toggles *t)
{
    if (!p->lists) p->lists = glGenLists(2);
    p->has_transparent = 0;
    p->nlights_ignored = scene && scene->nlights > VIEW_MAX_GL_LIGHTS ? scene->nlights - VIEW_MAX_GL_LIGHTS : 0;
    if (scene) {
        build_ctx c = {p, t, scene, 0, 1};
        build_items(&c, scene, scene->shapes, scene->nshapes, 0);
    }
    for (int pass = 0; pass < 2; pass++) {
        glNewList(p->lists + (GLuint)pass, GL_COMPILE);
        if (scene) {
            build_ctx c = {p, t, scene, pass, 0};
            build_items(&c, scene, scene->shapes, scene->nshapes, 0);
        }
        glEndList();
    }
    p->built = 1;
}

void view_preview_free(view_preview *p)
{
    for (int i = 0; i < p->ntextures; i++) glDeleteTextures(1, &p->textures[i].id);
    free(p->textures);
    p->textures = NULL;
    p->ntextures = 0;
    if (p->lists) glDeleteLists(p->lists, 2);
    p->lists = 0;
    p->built = 0;
}

static void set_lights(const rt_scene *s)
{
    int n = s->nlights < VIEW_MAX_GL_LIGHTS ? s->nlights : VIEW_MAX_GL_LIGHTS;
    for (int i = 0; i < VIEW_MAX_GL_LIGHTS; i++) {
        GLenum L = GL_LIGHT0 + (GLenum)i;
        if (i >= n) {
            glDisable(L);
            continue;
        }
        const rt_light *l = &s->lights[i];
        GLfloat zero[4] = {0, 0, 0, 1};
        GLfloat col[4] = {(float)l->color[0], (float)l->color[1], (float)l->color[2], 1};
        glLightfv(L, GL_AMBIENT, zero);
        glLightfv(L, GL_DIFFUSE, col);
        glLightfv(L, GL_SPECULAR, col);
        if (l->kind == RT_LIGHT_DIR) {
            /* the original puts a directional light at (-d, w = 0) */
            GLfloat pos[4] = {(float)-l->dir[0], (float)-l->dir[1], (float)-l->dir[2], 0};
            glLightfv(L, GL_POSITION, pos);
            glLightf(L, GL_SPOT_CUTOFF, 180);
        } else {
            GLfloat pos[4] = {(float)l->pos[0], (float)l->pos[1], (float)l->pos[2], 1};
            glLightfv(L, GL_POSITION, pos);
            glLightf(L, GL_CONSTANT_ATTENUATION, (float)l->atten[0]);
            glLightf(L, GL_LINEAR_ATTENUATION, (float)l->atten[1]);
            glLightf(L, GL_QUADRATIC_ATTENUATION, (float)l->atten[2]);
            if (l->kind == RT_LIGHT_SPOT && l->cutoff <= 90) {
                GLfloat dir[3] = {(float)l->dir[0], (float)l->dir[1], (float)l->dir[2]};
                double drop = l->dropoff < 0 ? 0 : l->dropoff > 1 ? 1 : l->dropoff;
                glLightfv(L, GL_SPOT_DIRECTION, dir);
                glLightf(L, GL_SPOT_CUTOFF, (float)(l->cutoff < 0 ? 0 : l->cutoff));
                glLightf(L, GL_SPOT_EXPONENT, (float)(128.0 * drop));
            } else {
                glLightf(L, GL_SPOT_CUTOFF, 180); /* GL cannot cut off beyond 90 degrees: no cut-off */
            }
        }
        glEnable(L);
    }
}

void view_preview_draw(const view_preview *p, const rt_scene *scene, const rt_camera *cam, const view_toggles *t,
                       int w, int h)
{
    const double *bg = scene ? scene->background : (const double[3]){0, 0, 0};
    glClearColor((float)bg[0], (float)bg[1], (float)bg[2], 1);
    glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
    if (!scene || !p->built) return;

    /* gluPerspective(2 * halfHeightAngle, W / H, 0.1, 500) */
    double half = cam->half_angle;
    if (!(half > 0.01)) half = 0.01;
    if (half > 89.9) half = 89.9;
    double top = VIEW_NEAR * tan(half * M_PI / 180.0), right = top * (double)w / (double)h;
    glMatrixMode(GL_PROJECTION);
    glLoadIdentity();
    glFrustum(-right, right, -top, top, VIEW_NEAR, VIEW_FAR);

    /* the camera frame of the ray tracer: rows right, up, -dir */
    const double *r = cam->fright, *u = cam->fup, *f = cam->fdir, *e = cam->eye;
    GLdouble m[16] = {r[0], u[0], -f[0], 0, r[1], u[1], -f[1], 0, r[2], u[2], -f[2], 0,
                      -(r[0] * e[0] + r[1] * e[1] + r[2] * e[2]), -(u[0] * e[0] + u[1] * e[1] + u[2] * e[2]),
                      f[0] * e[0] + f[1] * e[1] + f[2] * e[2], 1};
    glMatrixMode(GL_MODELVIEW);
    glLoadMatrixd(m);

    GLfloat amb[4] = {(float)scene->ambient[0], (float)scene->ambient[1], (float)scene->ambient[2], 1};
    glLightModelfv(GL_LIGHT_MODEL_AMBIENT, amb);
    glLightModeli(GL_LIGHT_MODEL_TWO_SIDE, GL_TRUE); /* the renderer lights both sides */
    glLightModeli(GL_LIGHT_MODEL_LOCAL_VIEWER, GL_TRUE);
    glLightModeli(GL_LIGHT_MODEL_COLOR_CONTROL, GL_SEPARATE_SPECULAR_COLOR);
    set_lights(scene);

    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glEnable(GL_NORMALIZE); /* group matrices may scale */
    glShadeModel(GL_SMOOTH);
    glTexEnvi(GL_TEXTURE_ENV, GL_TEXTURE_ENV_MODE, GL_MODULATE);
    if (t->lighting)
        glEnable(GL_LIGHTING);
    else
        glDisable(GL_LIGHTING);
    if (t->culling) {
        glEnable(GL_CULL_FACE);
        glCullFace(GL_BACK);
        glFrontFace(GL_CCW);
    } else {
        glDisable(GL_CULL_FACE);
    }

    glDisable(GL_BLEND);
    glDepthMask(GL_TRUE);
    glCallList(p->lists);
    if (p->has_transparent) {
        if (t->transparency) { /* second pass: blended, depth-tested, no depth writes */
            glEnable(GL_BLEND);
            glBlendFunc(GL_SRC_ALPHA, GL_ONE_MINUS_SRC_ALPHA);
            glDepthMask(GL_FALSE);
            glCallList(p->lists + 1);
            glDepthMask(GL_TRUE);
            glDisable(GL_BLEND);
        } else {
            glCallList(p->lists + 1);
        }
    }
    glDisable(GL_LIGHTING);
    glDisable(GL_CULL_FACE);
    glDisable(GL_DEPTH_TEST);
}
