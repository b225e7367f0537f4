#define _POSIX_C_SOURCE 200809L
#include <stdlib.h>
#include <string.h>

#include "cl/cl.h"

#define MAX_PLATFORMS 16
#define MAX_DEVICES 64

static int platforms(cl_platform_id *ids, cl_uint *n, char *err, size_t errlen)
{
    cl_int e = clGetPlatformIDs(MAX_PLATFORMS, ids, n);
    if (e == -1001 /* CL_PLATFORM_NOT_FOUND_KHR */ || (e == CL_SUCCESS && *n == 0)) {
        snprintf(err, errlen,
                 "no OpenCL platform found (is an ICD installed? Debian: apt install pocl-opencl-icd)");
        return 1;
    }
    if (e != CL_SUCCESS) {
        snprintf(err, errlen, "clGetPlatformIDs failed: %s", rt_cl_error_name(e));
        return 1;
    }
    if (*n > MAX_PLATFORMS) *n = MAX_PLATFORMS;
    return 0;
}

static cl_uint devices(cl_platform_id p, cl_device_id *ids)
{
    cl_uint n = 0;
    if (clGetDeviceIDs(p, CL_DEVICE_TYPE_ALL, MAX_DEVICES, ids, &n) != CL_SUCCESS) return 0;
    return n > MAX_DEVICES ? MAX_DEVICES : n;
}

int rt_cl_list_devices(FILE *out)
{
    cl_platform_id ps[MAX_PLATFORMS];
    cl_uint np = 0;
    char err[256];
    if (platforms(ps, &np, err, sizeof err)) {
        fprintf(stderr, "rt: error: %s\n", err);
        return 1;
    }
    for (cl_uint i = 0; i < np; i++) {
        char name[256] = "", ver[256] = "";
        clGetPlatformInfo(ps[i], CL_PLATFORM_NAME, sizeof name, name, NULL);
        clGetPlatformInfo(ps[i], CL_PLATFORM_VERSION, sizeof ver, ver, NULL);
        fprintf(out, "platform %u: %s (%s)\n", i, name, ver);
        cl_device_id ds[MAX_DEVICES];
        cl_uint nd = devices(ps[i], ds);
        for (cl_uint j = 0; j < nd; j++) {
            char dn[256] = "";
            cl_device_type t = 0;
            cl_ulong mem = 0;
            cl_uint cu = 0;
            clGetDeviceInfo(ds[j], CL_DEVICE_NAME, sizeof dn, dn, NULL);
            clGetDeviceInfo(ds[j], CL_DEVICE_TYPE, sizeof t, &t, NULL);
            clGetDeviceInfo(ds[j], CL_DEVICE_GLOBAL_MEM_SIZE, sizeof mem, &mem, NULL);
            clGetDeviceInfo(ds[j], CL_DEVICE_MAX_COMPUTE_UNITS, sizeof cu, &cu, NULL);
            fprintf(out, "  device %u:%u: %s [%s, %u compute units, %.1f GiB]\n", i, j, dn,
                    (t & CL_DEVICE_TYPE_GPU) ? "GPU" : (t & CL_DEVICE_TYPE_CPU) ? "CPU" : "other", cu,
                    (double)mem / (1 << 30));
        }
    }
    return 0;
}

static int choose(const char *spec, cl_platform_id *ps, cl_uint np, cl_platform_id *pp, cl_device_id *pd, char *err,
                  size_t errlen)
{
    unsigned want_p, want_d;
    char tail;
    int by_index = spec && sscanf(spec, "%u:%u%c", &want_p, &want_d, &tail) == 2;
    cl_platform_id first_p = NULL, gpu_p = NULL;
    cl_device_id first_d = NULL, gpu_d = NULL;
    for (cl_uint i = 0; i < np; i++) {
        cl_device_id ds[MAX_DEVICES];
        cl_uint nd = devices(ps[i], ds);
        for (cl_uint j = 0; j < nd; j++) {
            if (by_index) {
                if (i == want_p && j == want_d) {
                    *pp = ps[i], *pd = ds[j];
                    return 0;
                }
                continue;
            }
            if (spec) {
                char dn[256] = "";
                clGetDeviceInfo(ds[j], CL_DEVICE_NAME, sizeof dn, dn, NULL);
                if (strstr(dn, spec)) {
                    *pp = ps[i], *pd = ds[j];
                    return 0;
                }
                continue;
            }
            cl_device_type t = 0;
            clGetDeviceInfo(ds[j], CL_DEVICE_TYPE, sizeof t, &t, NULL);
            if (!first_d) first_p = ps[i], first_d = ds[j];
            if (!gpu_d && (t & CL_DEVICE_TYPE_GPU)) gpu_p = ps[i], gpu_d = ds[j];
        }
    }
    if (spec) {
        snprintf(err, errlen, "no OpenCL device matches --device '%s' (rt --list-devices shows them)", spec);
        return 1;
    }
    if (!first_d) {
        snprintf(err, errlen, "no OpenCL device found on any platform");
        return 1;
    }
    *pp = gpu_d ? gpu_p : first_p;
    *pd = gpu_d ? gpu_d : first_d;
    return 0;
}

int rt_cl_open(rt_cl *cl, const char *spec, char *err, size_t errlen)
{
    memset(cl, 0, sizeof *cl);
    /* PoCL compiles a kernel for each work-group size at its first launch
     * unless told to make one for any size: that takes seconds on each new
     * program (21 s for the generic double one here) and renders no faster
     * (bench/first_image.py), so one is made, at build time; the user's
     * setting wins. Set before the ICD loader starts PoCL. */
    setenv("POCL_WORK_GROUP_SPECIALIZATION", "0", 0);
    cl_platform_id ps[MAX_PLATFORMS];
    cl_uint np = 0;
    if (platforms(ps, &np, err, errlen)) return 1;
    if (choose(spec, ps, np, &cl->platform, &cl->device, err, errlen)) return 1;
    clGetPlatformInfo(cl->platform, CL_PLATFORM_NAME, sizeof cl->platform_name, cl->platform_name, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_NAME, sizeof cl->device_name, cl->device_name, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_VERSION, sizeof cl->device_version, cl->device_version, NULL);
    clGetDeviceInfo(cl->device, CL_DRIVER_VERSION, sizeof cl->driver_version, cl->driver_version, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof cl->global_mem, &cl->global_mem, NULL);
    clGetDeviceInfo(cl->device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof cl->max_alloc, &cl->max_alloc, NULL);
    cl_device_type type = 0;
    clGetDeviceInfo(cl->device, CL_DEVICE_TYPE, sizeof type, &type, NULL);
    /* the packet rule: a device whose type includes GPU gets the scalar path,
     * even one that also says CPU (Oclgrind reports every type at once) */
    cl->is_cpu = (type & CL_DEVICE_TYPE_CPU) && !(type & CL_DEVICE_TYPE_GPU);
    cl_device_fp_config fp64 = 0;
    clGetDeviceInfo(cl->device, CL_DEVICE_DOUBLE_FP_CONFIG, sizeof fp64, &fp64, NULL);
    cl->has_double = fp64 != 0;
    /* test hooks (tests/test_hardening.py): a device with less memory */
    const char *t = getenv("RT_TEST_MAX_ALLOC");
    if (t && *t) cl->max_alloc = strtoull(t, NULL, 10);
    if ((t = getenv("RT_TEST_GLOBAL_MEM")) && *t) cl->global_mem = strtoull(t, NULL, 10);
    /* and a device taken for a CPU or a GPU (cpu|gpu): both paths on any device */
    if ((t = getenv("RT_TEST_DEVICE_TYPE")) && *t) cl->is_cpu = strcmp(t, "cpu") == 0;
    cl_int e;
    cl->ctx = clCreateContext(NULL, 1, &cl->device, NULL, NULL, &e);
    if (e != CL_SUCCESS) {
        snprintf(err, errlen, "clCreateContext failed on %s: %s", cl->device_name, rt_cl_error_name(e));
        return 1;
    }
    cl->queue = clCreateCommandQueue(cl->ctx, cl->device, 0, &e);
    if (e != CL_SUCCESS) {
        snprintf(err, errlen, "clCreateCommandQueue failed on %s: %s", cl->device_name, rt_cl_error_name(e));
        clReleaseContext(cl->ctx);
        cl->ctx = NULL;
        return 1;
    }
    return 0;
}

void rt_cl_close(rt_cl *cl)
{
    if (cl->queue) clReleaseCommandQueue(cl->queue);
    if (cl->ctx) clReleaseContext(cl->ctx);
    memset(cl, 0, sizeof *cl);
}
