/* Private to host/image: the size limits every reader and writer enforces
 * (well above rt's own output limits of extensions.md 8.6, so any image rt
 * writes reads back), and message formatting. */
#ifndef RT_IMAGE_LIMITS_H
#define RT_IMAGE_LIMITS_H

#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>

#define MAX_SIDE 65536
#define MAX_PIXELS ((uint64_t)1 << 28)

static void set_msg(char *buf, size_t size, const char *fmt, ...) __attribute__((format(printf, 3, 4)));

static void set_msg(char *buf, size_t size, const char *fmt, ...)
{
    if (!buf || size == 0) return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, size, fmt, ap);
    va_end(ap);
}

#endif
