/* Camera-ray and shadow-ray rates of Embree 3 on the spheres and triangles of a scene dumped
 * by bench/embree_bench.py: the ceiling a CPU can reach, to set rt's rates against.
 *
 *   cc -O3 -fopenmp bench/embree_rays.c -lembree3 -o build/embree_rays   (bench/embree_bench.py does it)
 *   embree_rays SCENE.bin THREADS REPEATS
 *
 * SCENE.bin (little endian): int32 W, H; float32 eye[3], dir[3] (x D, rt's image-plane
 * distance in pixels), right[3], up[3] (unit); int32 nspheres; nspheres x float32
 * (x, y, z, r); int32 ntriangles; ntriangles x 9 float32; int32 nshadow (0 or W x H), then
 * nshadow x 8 float32 shadow rays, one a pixel in row-major order: origin[3], tfar,
 * direction[3], 1 (0: the pixel has none). Camera rays are rt's: pixel (i, j) looks along
 * dir + (i + 0.5 - W/2) right + (H/2 - j - 0.5) up (not normalised: Embree does not need it).
 * The shadow rays are the very rays rt's shading traces from its camera hits toward the
 * light (rtcl.renderer.ShadowCast), over (0, tfar).
 *
 * Geometry: RTC_GEOMETRY_TYPE_SPHERE_POINT (true ray-sphere intersection) and
 * RTC_GEOMETRY_TYPE_TRIANGLE, one static scene, RTC_BUILD_QUALITY_HIGH (the best BVH; build
 * time printed apart). Traced THREADS OpenMP threads over rows of pixel tiles (and the
 * device limited to as many build threads), context flag COHERENT:
 *   single, packet4, packet8, packet16  rtcIntersect1 for every camera ray, rtcIntersect4 /
 *       8 / 16 on 2x2 / 4x2 / 4x4 pixel tiles
 *   occluded1, occluded4, occluded8, occluded16  the same for the shadow rays with
 *       rtcOccluded1 / 4 / 8 / 16 (a tile's pixels without a shadow ray invalid lanes)
 * Each REPEATS times after a warm-up; prints the best and median seconds, rays/s (camera
 * rays: W x H; shadow rays: those there are), the median CPU seconds of the process and the
 * hit (occluded) count; and which packet widths the device runs natively. */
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

/* Camera rays in packets of N on TWxTH pixel tiles. */
#define CAMERA_PACKET(N, TW, TH)                                                                               \
    static long trace_packet##N(RTCScene sc)                                                                   \
    {                                                                                                          \
        long hits = 0;                                                                                         \
        _Pragma("omp parallel for schedule(dynamic, 1) reduction(+ : hits)") for (int j0 = 0; j0 < H; j0 += TH) \
        {                                                                                                      \
            struct RTCIntersectContext ctx;                                                                    \
            rtcInitIntersectContext(&ctx);                                                                     \
            ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;                                                   \
            for (int i0 = 0; i0 < W; i0 += TW) {                                                               \
                struct RTCRayHit##N rh;                                                                        \
                int valid[N] __attribute__((aligned(64)));                                                                                \
                for (int k = 0; k < N; k++) {                                                                  \
                    int i = i0 + k % TW, j = j0 + k / TW;                                                      \
                    valid[k] = (i < W && j < H) ? -1 : 0;                                                      \
                    float d[3];                                                                                \
                    ray_dir(i, j, d);                                                                          \
                    rh.ray.org_x[k] = eye[0], rh.ray.org_y[k] = eye[1], rh.ray.org_z[k] = eye[2];              \
                    rh.ray.dir_x[k] = d[0], rh.ray.dir_y[k] = d[1], rh.ray.dir_z[k] = d[2];                    \
                    rh.ray.tnear[k] = 0, rh.ray.tfar[k] = INFINITY, rh.ray.time[k] = 0;                        \
                    rh.ray.mask[k] = -1, rh.ray.flags[k] = 0, rh.ray.id[k] = k;                                \
                    rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID, rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID; \
                }                                                                                              \
                rtcIntersect##N(valid, sc, &ctx, &rh);                                                         \
                for (int k = 0; k < N; k++) hits += valid[k] && rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID;  \
            }                                                                                                  \
        }                                                                                                      \
        return hits;                                                                                           \
    }
CAMERA_PACKET(4, 2, 2)
CAMERA_PACKET(8, 4, 2)
CAMERA_PACKET(16, 4, 4)

static const float *shadow; /* W x H x 8 */
static long nshadow_rays;

static long occluded_single(RTCScene sc)
{
    long occ = 0;
#pragma omp parallel for schedule(dynamic, 1) reduction(+ : occ)
    for (int j = 0; j < H; j++) {
        struct RTCIntersectContext ctx;
        rtcInitIntersectContext(&ctx);
        ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
        for (int i = 0; i < W; i++) {
            const float *s = shadow + 8 * ((size_t)j * W + i);
            if (s[7] == 0) continue;
            struct RTCRay r;
            r.org_x = s[0], r.org_y = s[1], r.org_z = s[2], r.tnear = 0, r.tfar = s[3];
            r.dir_x = s[4], r.dir_y = s[5], r.dir_z = s[6], r.time = 0, r.mask = -1, r.flags = 0, r.id = 0;
            rtcOccluded1(sc, &ctx, &r);
            occ += r.tfar < 0; /* -inf: occluded */
        }
    }
    return occ;
}

/* Shadow rays in packets of N on TWxTH pixel tiles. */
#define SHADOW_PACKET(N, TW, TH)                                                                               \
    static long occluded_packet##N(RTCScene sc)                                                                \
    {                                                                                                          \
        long occ = 0;                                                                                          \
        _Pragma("omp parallel for schedule(dynamic, 1) reduction(+ : occ)") for (int j0 = 0; j0 < H; j0 += TH) \
        {                                                                                                      \
            struct RTCIntersectContext ctx;                                                                    \
            rtcInitIntersectContext(&ctx);                                                                     \
            ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;                                                   \
            for (int i0 = 0; i0 < W; i0 += TW) {                                                               \
                struct RTCRay##N r;                                                                            \
                int valid[N] __attribute__((aligned(64))), any = 0;                                                                       \
                for (int k = 0; k < N; k++) {                                                                  \
                    int i = i0 + k % TW, j = j0 + k / TW;                                                      \
                    const float *s = shadow + 8 * ((size_t)(j < H ? j : H - 1) * W + (i < W ? i : W - 1));    \
                    valid[k] = (i < W && j < H && s[7] != 0) ? -1 : 0;                                         \
                    any |= valid[k];                                                                           \
                    r.org_x[k] = s[0], r.org_y[k] = s[1], r.org_z[k] = s[2], r.tnear[k] = 0, r.tfar[k] = s[3]; \
                    r.dir_x[k] = s[4], r.dir_y[k] = s[5], r.dir_z[k] = s[6], r.time[k] = 0;                    \
                    r.mask[k] = -1, r.flags[k] = 0, r.id[k] = k;                                               \
                }                                                                                              \
                if (!any) continue;                                                                            \
                rtcOccluded##N(valid, sc, &ctx, &r);                                                           \
                for (int k = 0; k < N; k++) occ += valid[k] && r.tfar[k] < 0;                                  \
            }                                                                                                  \
        }                                                                                                      \
        return occ;                                                                                            \
    }
SHADOW_PACKET(4, 2, 2)
SHADOW_PACKET(8, 4, 2)
SHADOW_PACKET(16, 4, 4)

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
    int nsh = 0;
    float *sh = NULL;
    if (fread(&nsh, 1, 4, f) == 4 && nsh > 0) {
        if (nsh != W * H) die("shadow rays: one a pixel");
        sh = malloc(32 * (size_t)nsh);
        rd(sh, 32 * (size_t)nsh, f);
        for (int k = 0; k < nsh; k++) nshadow_rays += sh[8 * (size_t)k + 7] != 0;
    }
    shadow = sh;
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

    enum { NMODES = 8 };
    const char *names[NMODES] = {"single",    "packet4",   "packet8",   "packet16",
                                 "occluded1", "occluded4", "occluded8", "occluded16"};
    long (*fn[NMODES])(RTCScene) = {trace_single,    trace_packet4,     trace_packet8,     trace_packet16,
                                    occluded_single, occluded_packet4, occluded_packet8, occluded_packet16};
    double *ts = malloc(sizeof(double) * (repeats > 0 ? repeats : 1));
    double *cs = malloc(sizeof(double) * (repeats > 0 ? repeats : 1));
    printf("embree %s threads %d spheres %d triangles %d size %dx%d shadow_rays %ld build %.4f\n", RTC_VERSION_STRING,
           threads, ns, nt, W, H, nshadow_rays, build);
    printf("native packets: 4 %s, 8 %s, 16 %s\n", rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY4_SUPPORTED) ? "yes" : "no",
           rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED) ? "yes" : "no",
           rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) ? "yes" : "no");
    for (int m = 0; m < NMODES; m++) {
        double rays = m < 4 ? (double)W * H : (double)nshadow_rays;
        if (m >= 4 && !shadow) continue;
        long hits = fn[m](sc); /* warm-up */
        for (int r = 0; r < repeats; r++) {
            double a = now(), c = (double)clock() / CLOCKS_PER_SEC;
            hits = fn[m](sc);
            ts[r] = now() - a;
            cs[r] = (double)clock() / CLOCKS_PER_SEC - c; /* the process's CPU seconds, all threads */
        }
        qsort(ts, repeats, sizeof(double), cmp);
        qsort(cs, repeats, sizeof(double), cmp);
        double med = ts[repeats / 2];
        printf("mode %s best %.6f median %.6f cpu %.6f mrays %.3f hits %ld\n", names[m], ts[0], med, cs[repeats / 2],
               rays / med / 1e6, hits);
    }
    rtcReleaseScene(sc);
    rtcReleaseDevice(dev);
    return 0;
}
