/* Save RayFile (see write.h). The writer mirrors the parser: whatever it
 * prints, parser.c reads back into the same model. */
#define _DEFAULT_SOURCE
#include "scene/write.h"

#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef struct writer {
    FILE *f;
    const rt_scene *scene; /* the scene whose files are being referred to */
} writer;

static const char *const csg_ops[] = {
    [RT_CSG_UNION] = "union", [RT_CSG_INTERSECTION] = "intersection", [RT_CSG_DIFFERENCE] = "difference",
    [RT_CSG_XOR] = "xor", [RT_CSG_INV] = "inv"};

static void indent(writer *w, int depth)
{
    for (int i = 0; i < depth; i++) fputs("  ", w->f);
}

/* The shortest of %.15g, %.16g, %.17g that reads back to the same double:
 * exact, and 0.55 stays 0.55. */
static const char *fmt_double(double v, char buf[40])
{
    for (int prec = 15; prec <= 17; prec++) {
        snprintf(buf, 40, "%.*g", prec, v);
        if (strtod(buf, NULL) == v) break;
    }
    return buf;
}

static void num(writer *w, double v)
{
    char buf[40];
    fprintf(w->f, " %s", fmt_double(v, buf));
}

static void nums(writer *w, const double *v, int n)
{
    for (int i = 0; i < n; i++) num(w, v[i]);
}

/* The path the parser would open for `p` written in a file at `file`
 * (parser.c join_path), made absolute against the current directory. */
#define ABS_MAX (3 * PATH_MAX)

static void absolute_path(const char *file, const char *p, char out[ABS_MAX])
{
    char joined[PATH_MAX];
    const char *slash = strrchr(file, '/');
    if (p[0] == '/' || !slash) {
        snprintf(joined, sizeof joined, "%s", p);
    } else {
        while (strncmp(p, "./", 2) == 0) p += 2;
        size_t n = (size_t)(slash - file);
        if (n == 0) n = 1;
        snprintf(joined, sizeof joined, "%.*s%s%s", (int)n, file, file[n - 1] == '/' ? "" : "/", p);
    }
    char real[PATH_MAX];
    if (realpath(joined, real)) {
        snprintf(out, ABS_MAX, "%s", real);
        return;
    }
    char cwd[PATH_MAX];
    if (joined[0] != '/' && getcwd(cwd, sizeof cwd))
        snprintf(out, ABS_MAX, "%s/%s", cwd, joined);
    else
        snprintf(out, ABS_MAX, "%s", joined);
}

static void write_shapes(writer *w, rt_shape *const *items, int n, int depth);

static void write_shape(writer *w, const rt_shape *s, int depth)
{
    static const char *const prim_words[] = {
        [RT_SHAPE_SPHERE] = "#sphere", [RT_SHAPE_TRIANGLE] = "#triangle", [RT_SHAPE_BOX] = "#box",
        [RT_SHAPE_CYLINDER] = "#cylinder", [RT_SHAPE_CONE] = "#cone", [RT_SHAPE_TORUS] = "#torus"};
    FILE *f = w->f;
    char buf[40];
    indent(w, depth);
    switch (s->kind) {
    case RT_SHAPE_GROUP:
        fputs("#group_begin", f);
        if (s->name[0]) fprintf(f, " -n %s", s->name);
        fputs(" --\n", f);
        for (int r = 0; r < 4; r++) {
            indent(w, depth + 1);
            nums(w, s->xform.m + 4 * r, 4);
            fputc('\n', f);
        }
        write_shapes(w, s->children, s->nchildren, depth + 1);
        indent(w, depth);
        fputs("#group_end\n", f);
        return;
    case RT_SHAPE_CSG:
        fputs("#csg_begin", f);
        if (s->name[0]) fprintf(f, " -n %s", s->name);
        fprintf(f, " -o %s --\n", csg_ops[s->csg_op]);
        write_shapes(w, s->children, s->nchildren, depth + 1);
        indent(w, depth);
        fputs("#csg_end\n", f);
        return;
    case RT_SHAPE_MACRO_INSTANCE:
        fprintf(f, "#macro_instance %s\n", s->ref_name);
        return;
    case RT_SHAPE_RAYFILE_INSTANCE:
        fprintf(f, "#rayfile_instance %s\n", s->ref_name);
        return;
    default: break;
    }
    fputs(prim_words[s->kind], f);
    if (s->name[0]) fprintf(f, " -n %s", s->name);
    fprintf(f, " -m %s", s->material_name);
    if (s->texture) fputs(" -t", f);
    if (s->bump != 0) fprintf(f, " -u %s", fmt_double(s->bump, buf));
    if (s->alpha) fputs(" -a", f);
    if (s->cutout) fputs(" -x", f);
    if (s->closed && (s->kind == RT_SHAPE_CYLINDER || s->kind == RT_SHAPE_CONE)) fputs(" -c", f);
    fputs(" --", f);
    const double *d = s->data;
    switch (s->kind) {
    case RT_SHAPE_SPHERE: nums(w, d, 4); break;
    case RT_SHAPE_TRIANGLE:
        /* the parser expects u v after each vertex exactly when -t or -u is given */
        for (int v = 0; v < 3; v++) {
            nums(w, d + 3 * v, 3);
            if (s->has_uv) nums(w, d + 9 + 2 * v, 2);
            if (v < 2) fputs("  ", f);
        }
        break;
    case RT_SHAPE_BOX: nums(w, d, 6); break;
    default: nums(w, d, 5); break; /* cylinder, cone, torus */
    }
    fputc('\n', f);
}

static void write_shapes(writer *w, rt_shape *const *items, int n, int depth)
{
    for (int i = 0; i < n; i++) write_shape(w, items[i], depth);
}

static void write_light(writer *w, const rt_light *l)
{
    static const char *const words[] = {[RT_LIGHT_DIR] = "#light_dir", [RT_LIGHT_POINT] = "#light_point",
                                        [RT_LIGHT_SPOT] = "#light_spot"};
    FILE *f = w->f;
    char buf[40];
    fputs(words[l->kind], f);
    if (l->name[0]) fprintf(f, " -n %s", l->name);
    if (l->kind != RT_LIGHT_DIR && l->radius >= 0) fprintf(f, " -r %s", fmt_double(l->radius, buf));
    fputs(" --", f);
    nums(w, l->color, 3);
    if (l->kind == RT_LIGHT_DIR) {
        nums(w, l->dir, 3);
    } else {
        nums(w, l->pos, 3);
        if (l->kind == RT_LIGHT_SPOT) nums(w, l->dir, 3);
        nums(w, l->atten, 3);
        if (l->kind == RT_LIGHT_SPOT) {
            num(w, l->cutoff);
            num(w, l->dropoff);
        }
    }
    fputc('\n', f);
}

static void write_map(writer *w, const char *flag, const char *path)
{
    if (!path[0]) return;
    char abs[ABS_MAX];
    absolute_path(w->scene->path, path, abs);
    fprintf(w->f, " %s %s", flag, abs);
}

static void write_material(writer *w, const rt_material *m)
{
    FILE *f = w->f;
    char buf[40];
    fprintf(f, "#material -n %s", m->name);
    write_map(w, "-t", m->tex_path);
    write_map(w, "-u", m->bump_path);
    write_map(w, "-a", m->alpha_path);
    write_map(w, "-x", m->cut_path);
    if (m->procedural) fputs(" -p", f);
    if (m->octaves != 3) fprintf(f, " -po %d", m->octaves);
    if (m->persistence != 0.5) fprintf(f, " -pp %s", fmt_double(m->persistence, buf));
    if (m->grad_name[0]) fprintf(f, " -pg %s", m->grad_name);
    if (m->expr[0]) fprintf(f, " -pf %s", m->expr);
    if (m->pscale != 1.0) fprintf(f, " -ps %s", fmt_double(m->pscale, buf));
    if (m->poffset != 0.0) fprintf(f, " -pa %s", fmt_double(m->poffset, buf));
    fputs(" --\n ", f);
    nums(w, m->ambient, 3);
    fputs("  ", f);
    nums(w, m->diffuse, 3);
    fputs("  ", f);
    nums(w, m->specular, 3);
    fputs("  ", f);
    nums(w, m->emissive, 3);
    fputs("  ", f);
    num(w, m->kshine);
    num(w, m->ktrans);
    num(w, m->refind);
    fputc('\n', f);
}

int rt_scene_write(const rt_scene *s, const rt_camera *cam, FILE *out, char *err, size_t n)
{
    writer w = {out, s};
    FILE *f = out;
    if (!cam) cam = &s->camera;
    fputs("#version HMCCS155FALL2002\n", f);
    fprintf(f, "// written by rt (Save RayFile) from %s\n", s->path);
    fputs("#background", f);
    nums(&w, s->background, 3);
    fputs("\n#ambient", f);
    nums(&w, s->ambient, 3);
    fputs("\n#camera\n ", f);
    nums(&w, cam->eye, 3);
    fputs("  // eye\n ", f);
    nums(&w, cam->dir, 3);
    fputs("  // viewing direction\n ", f);
    nums(&w, cam->up, 3);
    fputs("  // up\n ", f);
    num(&w, cam->half_angle);
    fputs("  // half-height angle\n", f);
    if (s->has_focal_blur) {
        fputs("#focal_blur", f);
        num(&w, s->focus);
        num(&w, s->aperture);
        fputc('\n', f);
    }
    for (int i = 0; i < s->nlights; i++) write_light(&w, &s->lights[i]);
    for (int i = 0; i < s->ngradients; i++) {
        const rt_gradient *g = &s->gradients[i];
        fprintf(f, "#grad_begin -n %s --\n", g->name);
        for (int k = 0; k < g->nkeys; k++) {
            num(&w, g->keys[k].t);
            nums(&w, g->keys[k].rgb, 3);
            fputc('\n', f);
        }
        fputs("#grad_end\n", f);
    }
    for (int i = 0; i < s->nmaterials; i++) write_material(&w, &s->materials[i]);
    for (int i = 0; i < s->nincludes; i++) {
        char abs[ABS_MAX];
        absolute_path("", s->includes[i].path, abs); /* already resolved against the including file */
        fprintf(f, "#rayfile_include -n %s -f %s --\n", s->includes[i].name, abs);
    }
    for (int i = 0; i < s->nmacros; i++) {
        const rt_macro *m = &s->macros[i];
        fprintf(f, "#macro_begin -n %s --\n", m->name);
        write_shapes(&w, m->children, m->nchildren, 1);
        fputs("#macro_end\n", f);
    }
    write_shapes(&w, s->shapes, s->nshapes, 0);
    fputs("#rayfile_end\n", f);
    if (fflush(f) != 0 || ferror(f)) {
        snprintf(err, n, "write error: %s", strerror(errno));
        return -1;
    }
    return 0;
}

int rt_scene_write_file(const rt_scene *s, const rt_camera *cam, const char *path, char *err, size_t n)
{
    char tmp[RT_PATH_MAX + 32];
    snprintf(tmp, sizeof tmp, "%s.tmp%ld", path, (long)getpid());
    FILE *f = fopen(tmp, "w");
    if (!f) {
        snprintf(err, n, "cannot write '%s': %s", path, strerror(errno));
        return -1;
    }
    int r = rt_scene_write(s, cam, f, err, n);
    if (fclose(f) != 0 && r == 0) {
        snprintf(err, n, "cannot write '%s': %s", path, strerror(errno));
        r = -1;
    }
    if (r == 0 && rename(tmp, path) != 0) {
        snprintf(err, n, "cannot write '%s': %s", path, strerror(errno));
        r = -1;
    }
    if (r != 0) remove(tmp);
    return r;
}
