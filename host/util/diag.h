/* Diagnostics: warnings and errors as values, collected in order.
 *
 * Messages are formatted "FILE:LINE:COL: warning: TEXT" (or "error:").
 * A location with line 0 prints as "FILE: warning: TEXT"; a NULL file as
 * "rt: warning: TEXT". The caller decides where they go (rt prints them to
 * stderr; Python returns them as a list).
 */
#ifndef RT_DIAG_H
#define RT_DIAG_H

#include <stdarg.h>

typedef struct rt_diag {
    char **msgs;   /* every warning and error, in order */
    int nmsgs;
    int nwarnings;
    int nerrors;
    char *first_error; /* points into msgs; NULL when none */
} rt_diag;

void rt_diag_init(rt_diag *d);
void rt_diag_free(rt_diag *d);
void rt_diag_warn(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));
void rt_diag_error(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));
/* a warning that is not added again if the same message exists */
void rt_diag_warn_unique(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

#endif
