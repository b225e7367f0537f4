/* Host arrays that a CPU OpenCL device may use in place, without a copy
 * (host/cl/launch.c): aligned to RT_HOST_ALIGN, a page, which covers the
 * base address alignment OpenCL CPU drivers ask (PoCL: 128 bytes). Freed
 * with free(); realloc keeps the contents but not the alignment. */
#ifndef RT_UTIL_ALIGNED_H
#define RT_UTIL_ALIGNED_H

#include <stddef.h>

#define RT_HOST_ALIGN 4096

/* bytes (at least 1) aligned to RT_HOST_ALIGN, uninitialised; NULL when out of memory */
void *rt_alloc_aligned(size_t bytes);
/* the same, zeroed */
void *rt_calloc_aligned(size_t n, size_t size);

#endif
