#define _POSIX_C_SOURCE 200809L
#include <dirent.h>
#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <utime.h>

#include "cl/cl.h"
#include "util/clock.h"

const char *rt_kernel_dir(void)
{
    const char *env = getenv("RT_KERNEL_DIR");
    if (env && *env) return env;
    struct stat st;
    if (stat(RT_KERNEL_SOURCE_DIR "/render.cl", &st) == 0) return RT_KERNEL_SOURCE_DIR;
    return RT_KERNEL_INSTALL_DIR;
}

int rt_cl_config_options(const rt_kernel_config *c, char *buf, size_t n)
{
    char defines[2048];
    if (rt_cl_config_defines(c, defines, sizeof defines)) return -1;
    /* -cl-std pinned so every front end sees the same language */
    int w = snprintf(buf, n, "-cl-std=CL1.2 -I %s %s", rt_kernel_dir(), defines);
    return w < 0 || (size_t)w >= n ? -1 : 0;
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

static int use_cache(char *dir, size_t n)
{
    const char *nc = getenv("RT_NO_CACHE");
    return !(nc && *nc && strcmp(nc, "0")) && cache_dir(dir, n) == 0;
}

int rt_cl_cache_enabled(void)
{
    char dir[1024];
    return use_cache(dir, sizeof dir);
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

/* A cache file: this header, then the program binary. The checksum finds
 * a file that was cut short or overwritten, which is then rebuilt, and
 * never handed to the driver. */
#define CACHE_MAGIC "rtkcache1"
typedef struct cache_header {
    char magic[16];
    uint64_t length;   /* of the binary */
    uint64_t checksum; /* fnv of the binary */
} cache_header;

#define FNV_START 1469598103934665603ULL

/* The binary in a cache file, or NULL: *damaged says whether a file was
 * there but not whole. */
static unsigned char *read_cache(const char *path, size_t *len, int *damaged)
{
    *damaged = 0;
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    cache_header h;
    unsigned char *data = NULL;
    *damaged = 1;
    if (fread(&h, sizeof h, 1, f) == 1 && memcmp(h.magic, CACHE_MAGIC, sizeof CACHE_MAGIC) == 0 && h.length > 0 &&
        h.length < ((uint64_t)1 << 32) && (data = malloc((size_t)h.length))) {
        if (fread(data, 1, (size_t)h.length, f) == h.length && fgetc(f) == EOF &&
            fnv(FNV_START, data, (size_t)h.length) == h.checksum) {
            *damaged = 0;
            *len = (size_t)h.length;
        } else {
            free(data);
            data = NULL;
        }
    }
    fclose(f);
    return data;
}

static int write_file(const char *path, const void *head, size_t hlen, const void *data, size_t len)
{
    char tmp[1200];
    snprintf(tmp, sizeof tmp, "%s.%ld.tmp", path, (long)getpid());
    FILE *f = fopen(tmp, "wb");
    if (!f) return -1;
    int ok = (!hlen || fwrite(head, 1, hlen, f) == hlen) && fwrite(data, 1, len, f) == len;
    ok &= fclose(f) == 0;
    if (ok && rename(tmp, path) == 0) return 0;
    unlink(tmp);
    return -1;
}

/* The cache's size bound: RT_CACHE_LIMIT_MB, default RT_CACHE_DEFAULT_MB. */
#define RT_CACHE_DEFAULT_MB 256
static double cache_limit_bytes(void)
{
    const char *e = getenv("RT_CACHE_LIMIT_MB");
    double mb = e && *e && atof(e) > 0 ? atof(e) : RT_CACHE_DEFAULT_MB;
    return mb * 1024 * 1024;
}

typedef struct cache_entry {
    char name[64];
    double mtime;
    off_t size;
} cache_entry;

static int older(const void *a, const void *b)
{
    double x = ((const cache_entry *)a)->mtime, y = ((const cache_entry *)b)->mtime;
    return x < y ? -1 : x > y;
}

/* Drops the least recently used programs (a hit touches its file) until
 * the cache is within its bound; keep (the one just written) stays. */
static void evict(const char *dir, const char *keep)
{
    DIR *d = opendir(dir);
    if (!d) return;
    cache_entry *e = NULL;
    int n = 0, cap = 0;
    double total = 0;
    struct dirent *de;
    while ((de = readdir(d))) {
        size_t l = strlen(de->d_name);
        if (l < 5 || l >= sizeof e->name || strcmp(de->d_name + l - 4, ".bin")) continue;
        char path[1200];
        struct stat st;
        snprintf(path, sizeof path, "%s/%s", dir, de->d_name);
        if (stat(path, &st) || !S_ISREG(st.st_mode)) continue;
        if (n == cap) {
            cache_entry *m = realloc(e, sizeof *e * (size_t)(cap = cap ? 2 * cap : 64));
            if (!m) break;
            e = m;
        }
        snprintf(e[n].name, sizeof e[n].name, "%s", de->d_name);
        e[n].mtime = (double)st.st_mtim.tv_sec + 1e-9 * (double)st.st_mtim.tv_nsec;
        e[n].size = st.st_size;
        total += (double)st.st_size;
        n++;
    }
    closedir(d);
    double limit = cache_limit_bytes();
    if (total > limit) qsort(e, (size_t)n, sizeof *e, older);
    for (int i = 0; i < n && total > limit; i++) {
        if (strcmp(e[i].name, keep) == 0) continue;
        char path[1200];
        snprintf(path, sizeof path, "%s/%s", dir, e[i].name);
        if (unlink(path) == 0) total -= (double)e[i].size;
    }
    free(e);
}

static void write_cache(const char *dir, const char *name, const unsigned char *bin, size_t len)
{
    mkdirs(dir);
    char path[1200];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    cache_header h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, CACHE_MAGIC, sizeof CACHE_MAGIC);
    h.length = len;
    h.checksum = fnv(FNV_START, bin, len);
    if (write_file(path, &h, sizeof h, bin, len) == 0) evict(dir, name);
}

/* The device's identity in cache keys: a driver update rebuilds. */
static uint64_t hash_device(const rt_cl *cl)
{
    uint64_t h = FNV_START;
    h = fnv(h, cl->platform_name, strlen(cl->platform_name) + 1);
    h = fnv(h, cl->device_name, strlen(cl->device_name) + 1);
    h = fnv(h, cl->device_version, strlen(cl->device_version) + 1);
    return fnv(h, cl->driver_version, strlen(cl->driver_version) + 1);
}

/* The cache key of a program: the kernel sources' contents, the defines
 * and the device, nothing of the host binary or where the sources lie
 * (the -I path), so a rebuilt rt or another checkout shares the cache. */
static void cache_name(const rt_cl *cl, const char *defines, char *name, size_t n)
{
    uint64_t h = hash_sources(rt_kernel_dir(), FNV_START);
    h = fnv(h, defines, strlen(defines) + 1);
    uint64_t dev = hash_device(cl);
    h = fnv(h, &dev, sizeof dev);
    snprintf(name, n, "%016llx.bin", (unsigned long long)h);
}

int rt_cl_cached(const rt_cl *cl, const rt_kernel_config *c)
{
    char dir[1024], defines[2048], name[64], path[1200];
    if (!use_cache(dir, sizeof dir) || rt_cl_config_defines(c, defines, sizeof defines)) return 0;
    cache_name(cl, defines, name, sizeof name);
    snprintf(path, sizeof path, "%s/%s", dir, name);
    size_t len;
    int damaged;
    unsigned char *bin = read_cache(path, &len, &damaged);
    free(bin);
    return bin != NULL;
}

int rt_cl_note_use(const rt_cl *cl, const rt_kernel_config *c)
{
    char dir[1024], defines[2048], name[64], path[1200];
    if (!use_cache(dir, sizeof dir) || rt_cl_config_defines(c, defines, sizeof defines)) return 0;
    cache_name(cl, defines, name, sizeof name);
    snprintf(path, sizeof path, "%s/uses-%.16s.txt", dir, name);
    int n = 0;
    FILE *f = fopen(path, "r");
    if (f) {
        if (fscanf(f, "%d", &n) != 1 || n < 0) n = 0;
        fclose(f);
    }
    char text[32];
    int len = snprintf(text, sizeof text, "%d\n", n + 1);
    mkdirs(dir);
    write_file(path, NULL, 0, text, (size_t)len);
    return n;
}

/* Measured seconds of builds from source on this device, kept beside the
 * cache (one file per device): the generic program's last build, the last
 * specialised-style build (a bucket's or a scene's own), and the seconds a
 * unit of compile cost (rt_cl_config_weight) took in the last
 * RT_BUILD_RATES of those, from which a specialised build is estimated. */
#define RT_BUILD_RATES 8
typedef struct build_record {
    double generic, specialised;
    double rate[RT_BUILD_RATES];
    int nrate;
} build_record;

static void seconds_path(const rt_cl *cl, const char *dir, char *path, size_t n)
{
    snprintf(path, n, "%s/build-seconds-%016llx.txt", dir, (unsigned long long)hash_device(cl));
}

static void read_seconds(const rt_cl *cl, build_record *r)
{
    memset(r, 0, sizeof *r);
    r->generic = r->specialised = -1;
    char dir[1024], path[1200];
    if (!use_cache(dir, sizeof dir)) return;
    seconds_path(cl, dir, path, sizeof path);
    FILE *f = fopen(path, "r");
    if (!f) return;
    if (fscanf(f, "generic %lf specialised %lf", &r->generic, &r->specialised) != 2) {
        r->generic = r->specialised = -1;
    } else {
        int got = 0; /* the line is absent in a file an older rt wrote */
        if (fscanf(f, " per-unit%n", &got) < 0) got = 0;
        double v;
        while (got && r->nrate < RT_BUILD_RATES && fscanf(f, "%lf", &v) == 1)
            if (v > 0) r->rate[r->nrate++] = v;
    }
    fclose(f);
}

static void record_seconds(const rt_cl *cl, const rt_kernel_config *c, double seconds)
{
    char dir[1024], path[1200], text[512];
    if (!use_cache(dir, sizeof dir)) return;
    build_record r;
    read_seconds(cl, &r);
    if (c->generic) {
        r.generic = seconds;
    } else {
        r.specialised = seconds;
        if (r.nrate == RT_BUILD_RATES) memmove(r.rate, r.rate + 1, sizeof r.rate[0] * --r.nrate);
        r.rate[r.nrate++] = seconds / rt_cl_config_weight(c);
    }
    seconds_path(cl, dir, path, sizeof path);
    int n = snprintf(text, sizeof text, "generic %.3f specialised %.3f\nper-unit", r.generic, r.specialised);
    for (int i = 0; i < r.nrate; i++) n += snprintf(text + n, sizeof text - (size_t)n, " %.4f", r.rate[i]);
    n += snprintf(text + n, sizeof text - (size_t)n, "\n");
    mkdirs(dir);
    write_file(path, NULL, 0, text, (size_t)n);
}

double rt_cl_build_seconds(const rt_cl *cl, int generic)
{
    build_record r;
    read_seconds(cl, &r);
    return generic ? r.generic : r.specialised;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

double rt_cl_build_estimate(const rt_cl *cl, const rt_kernel_config *c, double *rate, int *nbuilds)
{
    build_record r;
    read_seconds(cl, &r);
    *nbuilds = r.nrate;
    *rate = -1;
    if (!r.nrate) return r.specialised; /* an older rt's record: its last build, unscaled */
    qsort(r.rate, (size_t)r.nrate, sizeof r.rate[0], cmp_double);
    int h = r.nrate / 2;
    *rate = r.nrate % 2 ? r.rate[h] : 0.5 * (r.rate[h - 1] + r.rate[h]);
    return *rate * rt_cl_config_weight(c);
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

int rt_cl_build(rt_cl *cl, const rt_kernel_config *c, rt_cl_program *out, char *err, size_t errlen)
{
    memset(out, 0, sizeof *out);
    double t0 = rt_now();
    char defines[2048], opts[4096];
    if (rt_cl_config_defines(c, defines, sizeof defines) || rt_cl_config_options(c, opts, sizeof opts)) {
        snprintf(err, errlen, "kernel build options too long");
        return 1;
    }
    const char *src = "#include \"render.cl\"\n";
    char dir[1024], name[64], path[1200];
    int cache = use_cache(dir, sizeof dir);
    if (cache) {
        cache_name(cl, defines, name, sizeof name);
        snprintf(path, sizeof path, "%s/%s", dir, name);
    }

    cl_int e;
    cl_program prog = NULL;
    if (cache) {
        size_t len = 0;
        int damaged;
        unsigned char *bin = read_cache(path, &len, &damaged);
        if (damaged)
            snprintf(out->warning, sizeof out->warning, "kernel cache file %s is damaged; rebuilding it", path);
        if (bin) {
            const unsigned char *bins[1] = {bin};
            cl_int status;
            prog = clCreateProgramWithBinary(cl->ctx, 1, &cl->device, &len, bins, &status, &e);
            if (e != CL_SUCCESS || status != CL_SUCCESS || clBuildProgram(prog, 1, &cl->device, opts, NULL, NULL)) {
                if (prog) clReleaseProgram(prog);
                prog = NULL; /* from another driver: rebuild from source */
            } else {
                out->cached = 1;
                utime(path, NULL); /* recently used: the last to be evicted */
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
        if (cache) {
            size_t len = 0;
            if (clGetProgramInfo(prog, CL_PROGRAM_BINARY_SIZES, sizeof len, &len, NULL) == CL_SUCCESS && len) {
                unsigned char *bin = malloc(len);
                unsigned char *bins[1] = {bin};
                if (bin && clGetProgramInfo(prog, CL_PROGRAM_BINARIES, sizeof bins, bins, NULL) == CL_SUCCESS)
                    write_cache(dir, name, bin, len);
                free(bin);
            }
        }
        /* the binary's code generation included (PoCL does it on the query).
         * A build this fast was served by the driver's own cache (PoCL's,
         * NVIDIA's): it says nothing of what compiling another program
         * costs, and the cost model would then specialise every render. */
        double seconds = rt_now() - t0;
        if (seconds >= RT_MIN_COMPILE_SECONDS) record_seconds(cl, c, seconds);
    }
    out->program = prog;
    out->kernel = clCreateKernel(prog, "rt_render", &e);
    if (e != CL_SUCCESS) {
        snprintf(err, errlen, "clCreateKernel(rt_render) failed: %s", rt_cl_error_name(e));
        rt_cl_program_release(out);
        return 1;
    }
    out->config = *c;
    if (cache) snprintf(out->key, sizeof out->key, "%.16s", name);
    out->build_seconds = rt_now() - t0;
    return 0;
}

void rt_cl_program_release(rt_cl_program *p)
{
    if (p->kernel) clReleaseKernel(p->kernel);
    if (p->program) clReleaseProgram(p->program);
    memset(p, 0, sizeof *p);
}
