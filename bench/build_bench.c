/* The acceleration build alone (rt_accel_build on the packed scene's
 * bounds, as a batch render does after bench/load_bench.c's phases), timed
 * REPS times in one process: each build's wall and CPU seconds (both
 * threads counted), millions of primitives a second of each, and the
 * tree's size; optionally the first tree's bytes (nodes, then leaf
 * references) to compare two builds of it byte for byte.
 *
 *   cc -O2 -Ihost -Ikernels -DCL_TARGET_OPENCL_VERSION=120 bench/build_bench.c build/librt.a \
 *      -lOpenCL -lpng -lm -lpthread -o /tmp/build_bench
 *   /tmp/build_bench SCENE.ray bbox|octree [DUMP|-] [REPS] [THREADS]
 *
 * THREADS (default 0: every core) is rt_accel_set_threads's argument.
 * bench/speed_report.md section 2 says how its figures were taken with it
 * (runs of two builds of librt alternated, medians). */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "accel/accel.h"
#include "pack/pack.h"
#include "scene/scene.h"

static double clock_of(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: build_bench SCENE.ray bbox|octree [DUMP|-] [REPS] [THREADS]\n");
        return 2;
    }
    rt_accel kind = strcmp(argv[2], "bbox") == 0 ? RT_ACCEL_BBOX : RT_ACCEL_OCTREE;
    const char *dump = argc > 3 && strcmp(argv[3], "-") != 0 ? argv[3] : NULL;
    int reps = argc > 4 ? atoi(argv[4]) : 1;
    if (argc > 5) rt_accel_set_threads(atoi(argv[5]));
    rt_diag d;
    rt_diag_init(&d);
    rt_load_opts lo = {.max_include_depth = 32};
    rt_scene *s;
    if (rt_scene_load(argv[1], &lo, &d, &s)) {
        fprintf(stderr, "%s\n", d.first_error ? d.first_error : "load failed");
        return 2;
    }
    rt_packed p;
    rt_pack_opts po = {.light_radius = 0.1};
    if (rt_pack_scene_freeing(s, &po, &d, &p)) return 2;
    rt_scene_free_shapes(s);
    double n = p.nobjects > 0 ? p.nobjects : 1;
    for (int r = 0; r < reps; r++) {
        rt_accel_tree t;
        double w0 = clock_of(CLOCK_MONOTONIC), c0 = clock_of(CLOCK_PROCESS_CPUTIME_ID);
        if (rt_accel_build(p.bounds, p.nobjects, &p.scene_bounds, kind, 20, 4, &t)) return 1;
        double w1 = clock_of(CLOCK_MONOTONIC), c1 = clock_of(CLOCK_PROCESS_CPUTIME_ID);
        printf("%s %s: %.3f wall %.3f cpu  %.2f Mp/s wall %.2f Mp/s cpu  nodes %d refs %d depth %d stack %d\n", argv[1],
               argv[2], w1 - w0, c1 - c0, n / (w1 - w0) / 1e6, n / (c1 - c0) / 1e6, t.nnodes, t.nleaf_prims, t.depth,
               t.stack_depth);
        if (dump && r == 0) {
            FILE *f = fopen(dump, "wb");
            if (!f || fwrite(t.nodes, sizeof(rt_node), (size_t)t.nnodes, f) != (size_t)t.nnodes ||
                fwrite(t.leaf_prims, sizeof(int), (size_t)t.nleaf_prims, f) != (size_t)t.nleaf_prims) {
                fprintf(stderr, "%s: cannot write\n", dump);
                return 2;
            }
            fclose(f);
        }
        rt_accel_free(&t);
    }
    rt_packed_free(&p);
    rt_scene_free(s);
    rt_diag_free(&d);
    return 0;
}
