/* Primary-ray rate of Embree 3 on the spheres and triangles of a scene dumped by
 * bench/embree_bench.py: the ceiling a CPU can reach, to set rt's rate against (issue 8).
 *
 *   cc -O3 -fopenmp bench/embree_rays.c -lembree3 -o build/embree_rays   (bench/embree_bench.py does it)
 *   embree_rays SCENE.bin THREADS REPEATS
 *
 * SCENE.bin (little endian): int32 W, H; float32 eye[3], dir[3] (x D, rt's image-plane
 * distance in pixels), right[3], up[3] (unit); int32 nspheres; nspheres x float32
 * (x, y, z, r); int32 ntriangles; ntriangles x 9 float32. Camera rays are rt's: pixel
 * (i, j) looks along dir + (i + 0.5 - W/2) right + (H/2 - j - 0.5) up (not normalised:
 * Embree does not need it).
 *
 * Geometry: RTC_GEOMETRY_TYPE_SPHERE_POINT (true ray-sphere intersection) and
 * RTC_GEOMETRY_TYPE_TRIANGLE, one static scene, RTC_BUILD_QUALITY_HIGH (the best BVH; build
 * time printed apart). Traced two ways, THREADS OpenMP threads over rows of the image (and
 * the device limited to as many build threads):
 *   single   rtcIntersect1 for every ray
 *   packet8  rtcIntersect8 on 4x2 pixel blocks (coherent primary rays)
 * Each REPEATS times; prints the best and median seconds, rays/s and the hit count. */
#include <embree3/rtcore.h>
#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static void die(const char *m)
{
    fprintf(stderr, "embree_rays: %s\n", m);
    exit(1);
}

static void rd(void *p, size_t n, FILE *f)
{
    if (fread(p, 1, n, f) != n) die("short scene file");
}

static int W, H;
static float eye[3], dir[3], right[3], up[3];

static void ray_dir(int i, int j, float *d)
{
    float x = i + 0.5f - 0.5f * W, y = 0.5f * H - j - 0.5f;
    for (int k = 0; k < 3; k++) d[k] = dir[k] + x * right[k] + y * up[k];
}

static long trace_single(RTCScene sc)
{
    long hits = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : hits)
    for (int j = 0; j < H; j++) {
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (int i = 0; i < W; i++) {
            struct RTCRayHit rh;
            float d[3];
            ray_dir(i, j, d);
            rh.ray.org_x = eye[0], rh.ray.org_y = eye[1], rh.ray.org_z = eye[2];
            rh.ray.dir_x = d[0], rh.ray.dir_y = d[1], rh.ray.dir_z = d[2];
            rh.ray.tnear = 0, rh.ray.tfar = INFINITY, rh.ray.time = 0, rh.ray.mask = -1, rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID, rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(sc, &ctx, &rh);
            hits += rh.hit.geomID != RTC_INVALID_GEOMETRY_ID;
        }
    }
    return hits;
}

static long trace_packet8(RTCScene sc)
{
    long hits = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : hits)
    for (int j0 = 0; j0 < H; j0 += 2) {
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (int i0 = 0; i0 < W; i0 += 4) {
            struct RTCRayHit8 rh;
            int valid[8];
            for (int k = 0; k < 8; k++) {
                int i = i0 + (k & 3), j = j0 + (k >> 2);
                valid[k] = (i < W && j < H) ? -1 : 0;
                float d[3];
                ray_dir(i, j, d);
                rh.ray.org_x[k] = eye[0], rh.ray.org_y[k] = eye[1], rh.ray.org_z[k] = eye[2];
                rh.ray.dir_x[k] = d[0], rh.ray.dir_y[k] = d[1], rh.ray.dir_z[k] = d[2];
                rh.ray.tnear[k] = 0, rh.ray.tfar[k] = INFINITY, rh.ray.time[k] = 0;
                rh.ray.mask[k] = -1, rh.ray.flags[k] = 0, rh.ray.id[k] = k;
                rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID, rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
            }
            rtcIntersect8(valid, sc, &ctx, &rh);
            for (int k = 0; k < 8; k++) hits += valid[k] && rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;
        }
    }
    return hits;
}

int main(int argc, char **argv)
{
    if (argc < 4) die("usage: embree_rays SCENE.bin THREADS REPEATS");
    int threads = atoi(argv[2]), repeats = atoi(argv[3]);
    FILE *f = fopen(argv[1], "rb");
    if (!f) die("cannot open the scene file");
    int ns, nt;
    rd(&W, 4, f), rd(&H, 4, f);
    rd(eye, 12, f), rd(dir, 12, f), rd(right, 12, f), rd(up, 12, f);
    rd(&ns, 4, f);
    float *sph = malloc(16 * (size_t)(ns > 0 ? ns : 1));
    rd(sph, 16 * (size_t)ns, f);
    rd(&nt, 4, f);
    float *tri = malloc(36 * (size_t)(nt > 0 ? nt : 1));
    rd(tri, 36 * (size_t)nt, f);
    fclose(f);

    char cfg[64];
    snprintf(cfg, sizeof cfg, "threads=%d", threads);
    omp_set_num_threads(threads);
    RTCDevice dev = rtcNewDevice(cfg);
    if (!dev) die("rtcNewDevice failed");
    RTCScene sc = rtcNewScene(dev);
    rtcSetSceneBuildQuality(sc, RTC_BUILD_QUALITY_HIGH);
    if (ns > 0) {
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_SPHERE_POINT);
        float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT4, 16, ns);
        memcpy(v, sph, 16 * (size_t)ns);
        rtcCommitGeometry(g);
        rtcAttachGeometry(sc, g);
        rtcReleaseGeometry(g);
    }
    if (nt > 0) {
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 12, 3 * (size_t)nt);
        unsigned *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3, 12, nt);
        memcpy(v, tri, 36 * (size_t)nt);
        for (unsigned k = 0; k < 3 * (unsigned)nt; k++) ix[k] = k;
        rtcCommitGeometry(g);
        rtcAttachGeometry(sc, g);
        rtcReleaseGeometry(g);
    }
    double t0 = now();
    rtcCommitScene(sc);
    double build = now() - t0;
    if (rtcGetDeviceError(dev) != RTC_ERROR_NONE) die("embree error");

    const char *names[2] = {"single", "packet8"};
    long (*fn[2])(RTCScene) = {trace_single, trace_packet8};
    double *ts = malloc(sizeof(double) * (repeats > 0 ? repeats : 1));
    printf("embree %s threads %d spheres %d triangles %d size %dx%d build %.4f\n", RTC_VERSION_STRING, threads, ns,
           nt, W, H, build);
    for (int m = 0; m < 2; m++) {
        long hits = fn[m](sc); /* warm-up */
        for (int r = 0; r < repeats; r++) {
            double a = now();
            hits = fn[m](sc);
            ts[r] = now() - a;
        }
        qsort(ts, repeats, sizeof(double), cmp);
        double med = ts[repeats / 2];
        printf("mode %s best %.6f median %.6f mrays %.3f hits %ld\n", names[m], ts[0], med,
               (double)W * H / med / 1e6, hits);
    }
    rtcReleaseScene(sc);
    rtcReleaseDevice(dev);
    return 0;
}
