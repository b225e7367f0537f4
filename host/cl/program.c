#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "cl/cl.h"

const char *rt_kernel_dir(void)
{
    const char *env = getenv("RT_KERNEL_DIR");
    if (env && *env) return env;
    struct stat st;
    if (stat(RT_KERNEL_SOURCE_DIR "/render.cl", &st) == 0) return RT_KERNEL_SOURCE_DIR;
    return RT_KERNEL_INSTALL_DIR;
}

void rt_cl_build_options(const char *defines, char *buf, size_t n)
{
    /* -cl-std pinned so every front end sees the same language */
    snprintf(buf, n, "-cl-std=CL1.2 -I %s %s", rt_kernel_dir(), defines);
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static uint64_t fnv(uint64_t h, const void *p, size_t n)
{
    const unsigned char *c = p;
    for (size_t i = 0; i < n; i++) h = (h ^ c[i]) * 1099511628211ULL;
    return h;
}

static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* Hash of every kernel source file (sorted by name) with its name. */
static uint64_t hash_sources(const char *dir, uint64_t h)
{
    DIR *d = opendir(dir);
    if (!d) return h;
    char *names[256];
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)) && n < 256) {
        size_t l = strlen(e->d_name);
        if ((l > 3 && !strcmp(e->d_name + l - 3, ".cl")) || (l > 2 && !strcmp(e->d_name + l - 2, ".h")))
            names[n++] = strdup(e->d_name);
    }
    closedir(d);
    qsort(names, (size_t)n, sizeof *names, cmp_str);
    for (int i = 0; i < n; i++) {
        char path[2048];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        h = fnv(h, names[i], strlen(names[i]) + 1);
        FILE *f = fopen(path, "rb");
        if (f) {
            char buf[8192];
            size_t r;
            while ((r = fread(buf, 1, sizeof buf, f)) > 0) h = fnv(h, buf, r);
            fclose(f);
        }
        free(names[i]);
    }
    return h;
}

static int cache_dir(char *buf, size_t n)
{
    const char *c = getenv("RT_CACHE_DIR");
    const char *x = getenv("XDG_CACHE_HOME");
    const char *home = getenv("HOME");
    if (c && *c)
        snprintf(buf, n, "%s", c);
    else if (x && *x)
        snprintf(buf, n, "%s/rt", x);
    else if (home && *home)
        snprintf(buf, n, "%s/.cache/rt", home);
    else
        return -1;
    return 0;
}

static void mkdirs(const char *path)
{
    char tmp[1024];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0755);
            *p = '/';
        }
    mkdir(tmp, 0755);
}

static unsigned char *read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    unsigned char *data = NULL;
    if (fseek(f, 0, SEEK_END) == 0) {
        long n = ftell(f);
        if (n > 0 && fseek(f, 0, SEEK_SET) == 0 && (data = malloc((size_t)n)) &&
            fread(data, 1, (size_t)n, f) != (size_t)n) {
            free(data);
            data = NULL;
        }
        *len = n > 0 ? (size_t)n : 0;
    }
    fclose(f);
    return data;
}

static void write_cache(const char *dir, const char *path, const unsigned char *bin, size_t len)
{
    mkdirs(dir);
    char tmp[1200];
    snprintf(tmp, sizeof tmp, "%s.%ld.tmp", path, (long)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f) return;
    int ok = fwrite(bin, 1, len, f) == len;
    ok &= fclose(f) == 0;
    if (ok)
        rename(tmp, path);
    else
        unlink(tmp);
}

static int finish_build(rt_cl *cl, cl_program prog, const char *opts, char *err, size_t errlen)
{
    cl_int e = clBuildProgram(prog, 1, &cl->device, opts, NULL, NULL);
    if (e == CL_SUCCESS) return 0;
    size_t n = 0;
    clGetProgramBuildInfo(prog, cl->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &n);
    char *log = malloc(n + 1);
    if (log) {
        log[0] = 0;
        clGetProgramBuildInfo(prog, cl->device, CL_PROGRAM_BUILD_LOG, n, log, NULL);
        log[n] = 0;
    }
    snprintf(err, errlen, "kernel build failed (clBuildProgram: %s) with options '%s':\n%s", rt_cl_error_name(e),
             opts, log ? log : "");
    free(log);
    return 1;
}

int rt_cl_build(rt_cl *cl, const char *defines, rt_cl_program *out, char *err, size_t errlen)
{
    memset(out, 0, sizeof *out);
    double t0 = now();
    char opts[4096];
    rt_cl_build_options(defines, opts, sizeof opts);
    const char *src = "#include \"render.cl\"\n";

    uint64_t h = 1469598103934665603ULL;
    h = hash_sources(rt_kernel_dir(), h);
    h = fnv(h, opts, strlen(opts) + 1);
    h = fnv(h, cl->platform_name, strlen(cl->platform_name) + 1);
    h = fnv(h, cl->device_name, strlen(cl->device_name) + 1);
    h = fnv(h, cl->device_version, strlen(cl->device_version) + 1);
    h = fnv(h, cl->driver_version, strlen(cl->driver_version) + 1);
    char dir[1024], path[1100];
    const char *nc = getenv("RT_NO_CACHE");
    int use_cache = !(nc && *nc && strcmp(nc, "0")) && cache_dir(dir, sizeof dir) == 0;
    if (use_cache) snprintf(path, sizeof path, "%s/%016llx.bin", dir, (unsigned long long)h);

    cl_int e;
    cl_program prog = NULL;
    if (use_cache) {
        size_t len = 0;
        unsigned char *bin = read_file(path, &len);
        if (bin && len) {
            const unsigned char *bins[1] = {bin};
            cl_int status;
            prog = clCreateProgramWithBinary(cl->ctx, 1, &cl->device, &len, bins, &status, &e);
            if (e != CL_SUCCESS || status != CL_SUCCESS || clBuildProgram(prog, 1, &cl->device, opts, NULL, NULL)) {
                if (prog) clReleaseProgram(prog);
                prog = NULL; /* stale or foreign: rebuild from source */
            } else {
                out->cached = 1;
            }
        }
        free(bin);
    }
    if (!prog) {
        prog = clCreateProgramWithSource(cl->ctx, 1, &src, NULL, &e);
        if (e != CL_SUCCESS) {
            snprintf(err, errlen, "clCreateProgramWithSource failed: %s", rt_cl_error_name(e));
            return 1;
        }
        if (finish_build(cl, prog, opts, err, errlen)) {
            clReleaseProgram(prog);
            return 1;
        }
        if (use_cache) {
            size_t len = 0;
            if (clGetProgramInfo(prog, CL_PROGRAM_BINARY_SIZES, sizeof len, &len, NULL) == CL_SUCCESS && len) {
                unsigned char *bin = malloc(len);
                unsigned char *bins[1] = {bin};
                if (bin && clGetProgramInfo(prog, CL_PROGRAM_BINARIES, sizeof bins, bins, NULL) == CL_SUCCESS)
                    write_cache(dir, path, bin, len);
                free(bin);
            }
        }
    }
    out->program = prog;
    out->kernel = clCreateKernel(prog, "rt_render", &e);
    if (e != CL_SUCCESS) {
        snprintf(err, errlen, "clCreateKernel(rt_render) failed: %s", rt_cl_error_name(e));
        rt_cl_program_release(out);
        return 1;
    }
    out->build_seconds = now() - t0;
    return 0;
}

void rt_cl_program_release(rt_cl_program *p)
{
    if (p->kernel) clReleaseKernel(p->kernel);
    if (p->program) clReleaseProgram(p->program);
    memset(p, 0, sizeof *p);
}
