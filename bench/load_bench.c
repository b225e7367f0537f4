/* The host's load pipeline alone, phase by phase (no OpenCL), as a batch
 * render runs it (host/api/session.c with free_shapes): read + parse + link
 * (rt_scene_load), pack, the shape tree freed, acceleration build. Prints
 * each phase's wall and CPU seconds, the file's MB/s, primitives a second of
 * the build, references per primitive, and the resident memory after each
 * phase and its peak up to then (the peak of a phase is its transients:
 * the file buffer while parsing, the build's temporaries), in bytes per
 * primitive.
 *
 *   cc -O2 -Ihost -Ikernels -DCL_TARGET_OPENCL_VERSION=120 bench/load_bench.c build/librt.a \
 *      -lOpenCL -lpng -lm -lpthread -o /tmp/load_bench
 *   /tmp/load_bench SCENE.ray [octree|bbox] [THREADS]
 *
 * THREADS (default 0: every core) is rt_accel_set_threads's argument. */
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "accel/accel.h"
#include "pack/pack.h"
#include "scene/scene.h"

static double clock_of(clockid_t id)
{
    struct timespec t;
    clock_gettime(id, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static double peak_bytes(void)
{
    struct rusage u;
    getrusage(RUSAGE_SELF, &u);
    return 1024.0 * (double)u.ru_maxrss;
}

/* resident now (Linux /proc/self/statm: pages) */
static double rss_bytes(void)
{
    long size = 0, res = 0;
    FILE *f = fopen("/proc/self/statm", "r");
    if (f) {
        if (fscanf(f, "%ld %ld", &size, &res) != 2) res = 0;
        fclose(f);
    }
    return (double)res * (double)sysconf(_SC_PAGESIZE);
}

typedef struct mark {
    double wall, cpu, peak, rss;
} mark;

static mark now(void)
{
    return (mark){clock_of(CLOCK_MONOTONIC), clock_of(CLOCK_PROCESS_CPUTIME_ID), peak_bytes(), rss_bytes()};
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: load_bench SCENE.ray [octree|bbox] [THREADS]\n");
        return 2;
    }
    rt_accel kind = argc > 2 && strcmp(argv[2], "bbox") == 0 ? RT_ACCEL_BBOX : RT_ACCEL_OCTREE;
#ifdef RT_ACCEL_MAX_THREADS /* builders without threads (older librt) take no count */
    if (argc > 3) rt_accel_set_threads(atoi(argv[3]));
#endif
    struct stat st;
    double mb = stat(argv[1], &st) == 0 ? (double)st.st_size / 1e6 : 0;
    rt_diag d;
    rt_diag_init(&d);
    rt_load_opts lo = {.max_include_depth = 32};
    mark m0 = now();
    rt_scene *s;
    if (rt_scene_load(argv[1], &lo, &d, &s)) {
        fprintf(stderr, "%s\n", d.first_error ? d.first_error : "load failed");
        return 2;
    }
    mark m1 = now();
    rt_packed p;
    rt_pack_opts po = {.light_radius = 0.1};
    if (rt_pack_scene_freeing(s, &po, &d, &p)) return 2;
    mark m2 = now();
    rt_scene_free_shapes(s);
    mark m3 = now();
    rt_accel_tree t;
    if (rt_accel_build(p.bounds, p.nobjects, &p.scene_bounds, kind, 20, 4, &t)) return 1;
    mark m4 = now();
    double n = p.nobjects > 0 ? p.nobjects : 1;
    printf("%s: %d primitives, %.1f MB, %s; before loading %.0f B/prim resident\n", argv[1], p.nobjects, mb,
           kind == RT_ACCEL_BBOX ? "bbox" : "octree", m0.rss / n);
    printf("  load (read, parse, link) %.3f s wall, %.3f s cpu: %.1f MB/s wall, %.1f MB/s cpu; %.0f B/prim, peak %.0f\n",
           m1.wall - m0.wall, m1.cpu - m0.cpu, mb / (m1.wall - m0.wall), mb / (m1.cpu - m0.cpu), m1.rss / n,
           m1.peak / n);
    printf("  pack %.3f s wall, %.3f s cpu; %.0f B/prim, peak %.0f\n", m2.wall - m1.wall, m2.cpu - m1.cpu, m2.rss / n,
           m2.peak / n);
    printf("  shapes freed %.3f s wall; %.0f B/prim, peak %.0f\n", m3.wall - m2.wall, m3.rss / n, m3.peak / n);
    printf("  accel %.3f s wall, %.3f s cpu: %.2f Mprims/s wall; %.2f refs/prim, %d nodes; %.0f B/prim, peak %.0f\n",
           m4.wall - m3.wall, m4.cpu - m3.cpu, n / (m4.wall - m3.wall) / 1e6, t.nleaf_prims / n, t.nnodes,
           m4.rss / n, m4.peak / n);
    rt_accel_free(&t);
    rt_packed_free(&p);
    rt_scene_free(s);
    rt_diag_free(&d);
    return 0;
}
