/* libFuzzer harness: the RAY parser and linker (rt_scene_load_string), then
 * what rt does with a scene before any OpenCL call: packing, the
 * acceleration structure, the kernel defines, the frame and the -pf
 * expressions.
 *
 * The input is the text of the main file, named tests/fuzz/fixtures/main.ray
 * (no such file exists; nothing is written), so that the fixed include files
 * and textures beside it make includes, include cycles, the include depth
 * limit, relative paths and texture loading reachable (tests/test_hardening.py
 * replays the saved inputs through rt the same way):
 *   inc.ray        FALL2005: material, macro, CSG, group with transforms
 *   old.ray        FALL2002: 16-number group matrix
 *   self.ray       includes itself (a cycle)
 *   a.ray, b.ray   include each other (a cycle)
 *   bad.ray        a parse error inside an include
 *   chain0.ray     chain0 -> chain1 -> ... -> chain40 (deeper than the limit 32)
 *   dir/sub.ray    includes ../inc.ray (relative to its own folder)
 *   parts/column.ray   as scenes/showcase.ray expects
 *   tex.ppm tex.bmp tex.png   tiny maps for -t -u -a -x
 *
 * Oracles beyond the sanitizers: a failed load reports an error; a packed
 * scene holds only finite floats (extensions.md 8.6: absurd numbers are
 * rejected with a message, never NaN pixels); expressions that check also
 * translate to OpenCL C.
 */
#define _DEFAULT_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "accel/accel.h"
#include "api/options.h"
#include "image/image.h"
#include "cl/cl.h"
#include "api/features.h"
#include "pack/pack.h"
#include "scene/expr.h"
#include "scene/scene.h"

#ifndef RT_FUZZ_FIXTURES
#define RT_FUZZ_FIXTURES "tests/fuzz/fixtures"
#endif

static char g_main[1200];

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
    (void)argc;
    (void)argv;
    const char *dir = getenv("RT_FUZZ_FIXTURES");
    if (!dir || !*dir) dir = RT_FUZZ_FIXTURES;
    snprintf(g_main, sizeof g_main, "%s/inc.ray", dir);
    if (access(g_main, R_OK) != 0) {
        fprintf(stderr, "fuzz_ray: no fixtures at %s (set RT_FUZZ_FIXTURES)\n", dir);
        abort();
    }
    /* never read: the input is the text of main.ray */
    snprintf(g_main, sizeof g_main, "%s/main.ray", dir);
    return 0;
}

static void check_finite(const float *v, size_t n, const char *what)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) {
            fprintf(stderr, "fuzz_ray: packed %s[%zu] = %g is not finite\n", what, i, (double)v[i]);
            abort();
        }
}

static void exercise_packed(const rt_scene *s, rt_diag *d)
{
    rt_pack_opts po = {.light_radius = 0.1, .max_prims = 1 << 12};
    rt_packed pk;
    if (rt_pack_scene(s, &po, d, &pk) != 0) {
        if (d->nerrors == 0) {
            fprintf(stderr, "fuzz_ray: rt_pack_scene failed without an error message\n");
            abort();
        }
        return;
    }
    for (int i = 0; i < pk.nprims; i++) {
        check_finite(pk.prims[i].d, sizeof pk.prims[i].d / sizeof(float), "prims.d");
        check_finite(pk.bounds[i].lo, 3, "bounds.lo");
        check_finite(pk.bounds[i].hi, 3, "bounds.hi");
    }
    for (int i = 0; i < pk.nxforms; i++) check_finite(pk.xforms[i].m, 12, "xforms.m");
    for (int i = 0; i < pk.nprims; i++) check_finite(&pk.prims[i].bump, 1, "prims.bump");
    for (int i = 0; i < pk.nmaterials; i++) {
        check_finite(pk.materials[i].ambient, 16, "materials colours"); /* ambient diffuse specular emissive */
        check_finite(&pk.materials[i].shine, 3, "materials shine ktrans refind");
    }
    for (int i = 0; i < pk.nlights; i++) check_finite(pk.lights[i].color, 20, "lights"); /* color .. spot */

    rt_options o;
    rt_options_default(&o);
    o.interactive = 0;
    o.width = 64;
    o.height = 48;
    o.depth = 3;
    o.jitter = 2;
    o.shadow_rays = 2;
    rt_accel_tree t;
    for (int kind = RT_ACCEL_BBOX; kind <= RT_ACCEL_OCTREE; kind++) {
        o.accel = (rt_accel)kind;
        if (rt_accel_build(pk.bounds, pk.nprims, &pk.scene_bounds, o.accel, 8, 4, &t) != 0) continue;
        char defines[2048];
        rt_warn_unrendered(&pk, s, &o, d);
        rt_kernel_config kc;
        rt_kernel_config_specialised(&pk, s, &o, t.stack_depth, 1, &kc);
        if (rt_cl_config_defines(&kc, defines, sizeof defines) != 0) {
            fprintf(stderr, "fuzz_ray: kernel defines do not fit\n");
            abort();
        }
        rt_frame f;
        rt_make_frame(s, &pk, &o, t.nnodes, &f);
        check_finite(f.eye, 24, "frame vectors");
        rt_accel_free(&t);
    }
    rt_packed_free(&pk);
}

static void exercise_exprs(const rt_scene *s, int depth)
{
    if (depth > 40) return;
    for (int i = 0; i < s->nmaterials; i++) {
        const char *e = s->materials[i].expr;
        if (!e[0]) continue;
        char code[8192];
        if (rt_expr_to_c(e, code, sizeof code) != 0 && strlen(e) < 200) {
            fprintf(stderr, "fuzz_ray: expression '%s' checks but does not translate\n", e);
            abort();
        }
        volatile double v = rt_expr_eval(e, 0.5) + rt_expr_eval(e, -1e30) + rt_expr_eval(e, 0);
        (void)v;
    }
    for (int i = 0; i < s->nincludes; i++)
        if (s->includes[i].scene) exercise_exprs(s->includes[i].scene, depth + 1);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size > (1 << 20)) return 0;
    rt_diag d;
    rt_diag_init(&d);
    rt_load_opts lo = {.max_include_depth = 32};
    rt_scene *s = NULL;
    int rc = rt_scene_load_string((const char *)data, size, g_main, &lo, &d, &s);
    if (rc != 0) {
        if (s || d.nerrors == 0 || !d.first_error) {
            fprintf(stderr, "fuzz_ray: load failed (%d) without an error message\n", rc);
            abort();
        }
    } else {
        exercise_exprs(s, 0);
        exercise_packed(s, &d);
        rt_scene_free(s);
    }
    rt_diag_free(&d);
    return 0;
}
