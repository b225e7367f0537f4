/* OpenCL: device choice, program build with feature defines and a binary
 * cache, error names. Every OpenCL call is checked; a failure names the
 * call and the error (CL_OUT_OF_RESOURCES, not -5). */
#ifndef RT_CL_H
#define RT_CL_H

#include <stddef.h>
#include <stdio.h>

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>

#include "pack/features.h"

typedef struct rt_cl {
    cl_platform_id platform;
    cl_device_id device;
    cl_context ctx;
    cl_command_queue queue;
    char platform_name[256], device_name[256], device_version[256], driver_version[256];
    cl_ulong global_mem, max_alloc;
    int is_cpu; /* CPU and not GPU in CL_DEVICE_TYPE: camera-ray packets pay off (kernels/packet.cl) */
    int has_double; /* --precision double can run */
} rt_cl;

typedef struct rt_cl_program {
    cl_program program;
    cl_kernel kernel;
    rt_kernel_config config;
    double build_seconds;
    int cached;        /* loaded from rt's binary cache */
    char warning[1400]; /* a damaged cache file that was rebuilt, or "" */
    char key[20];       /* its cache key (the file name), "" without the cache */
} rt_cl_program;

const char *rt_cl_error_name(cl_int err);

/* Picks the device: spec "P:D", a name substring, or NULL (first GPU, else
 * the first device). Returns 0, or 1 with a message. */
int rt_cl_open(rt_cl *cl, const char *spec, char *err, size_t errlen);
void rt_cl_close(rt_cl *cl);
int rt_cl_list_devices(FILE *out);

/* The directory of the kernel sources: $RT_KERNEL_DIR, else the source
 * tree this was built from, else the install location. */
const char *rt_kernel_dir(void);

/* Builds kernels/render.cl for configuration c (its defines and -I
 * kernel_dir), through the binary cache ($RT_CACHE_DIR, else
 * $XDG_CACHE_HOME/rt, else ~/.cache/rt; RT_NO_CACHE=1 skips it). The cache
 * holds at most $RT_CACHE_LIMIT_MB megabytes (default 256), the least
 * recently used programs dropped first; a damaged file is rebuilt, with
 * out->warning saying so. A build error returns 1 with the compiler's log
 * (which names the .cl file and line) in err. */
int rt_cl_build(rt_cl *cl, const rt_kernel_config *c, rt_cl_program *out, char *err, size_t errlen);
void rt_cl_program_release(rt_cl_program *p);

/* Whether the binary cache is on (a folder, RT_NO_CACHE unset). */
int rt_cl_cache_enabled(void);

/* Whether c's program is in the binary cache (building it is a load). */
int rt_cl_cached(const rt_cl *cl, const rt_kernel_config *c);

/* Counts a render that could have used c's program (beside the cache);
 * returns how many were counted before. */
int rt_cl_note_use(const rt_cl *cl, const rt_kernel_config *c);

/* Seconds the last build from source of a generic (or a specialised)
 * program took on this device, or -1 if none was measured. */
double rt_cl_build_seconds(const rt_cl *cl, int generic);
/* Estimated seconds a build from source of c's (specialised) program takes
 * on this device: its compile cost (rt_cl_config_weight) times the median
 * seconds a unit took in the last specialised-style builds recorded (the
 * buckets' after rt --warm-cache), *rate that median and *nbuilds their
 * number; with none recorded, the last such build's seconds (*rate -1), or
 * -1. */
double rt_cl_build_estimate(const rt_cl *cl, const rt_kernel_config *c, double *rate, int *nbuilds);
/* Relative compile cost of c's program: 1 for spheres alone without a
 * hierarchy, more for each feature's code (host/cl/config.c). */
double rt_cl_config_weight(const rt_kernel_config *c);
/* Builds from source shorter than this are not recorded (a driver's cache served them). */
#define RT_MIN_COMPILE_SECONDS 0.5

/* The -D defines of c, and the full option string given to clBuildProgram.
 * Return 0, or -1 if buf is too small. */
int rt_cl_config_defines(const rt_kernel_config *c, char *buf, size_t n);
int rt_cl_config_options(const rt_kernel_config *c, char *buf, size_t n);

#endif
