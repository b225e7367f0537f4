#define _POSIX_C_SOURCE 200809L
#include "util/aligned.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

void *rt_alloc_aligned(size_t bytes)
{
    void *p = NULL;
    return posix_memalign(&p, RT_HOST_ALIGN, bytes ? bytes : 1) ? NULL : p;
}

void *rt_calloc_aligned(size_t n, size_t size)
{
    if (size && n > SIZE_MAX / size) return NULL;
    size_t bytes = n * size > 0 ? n * size : 1;
    void *p = rt_alloc_aligned(bytes);
    if (p) memset(p, 0, bytes);
    return p;
}
