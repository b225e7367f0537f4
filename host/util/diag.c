#include "util/diag.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void rt_diag_init(rt_diag *d) { memset(d, 0, sizeof *d); }

void rt_diag_free(rt_diag *d)
{
    for (int i = 0; i < d->nmsgs; i++) free(d->msgs[i]);
    free(d->msgs);
    memset(d, 0, sizeof *d);
}

static char *push(rt_diag *d, const char *kind, const char *file, int line, int col,
                  const char *fmt, va_list ap)
{
    char text[2048], prefix[1200];
    vsnprintf(text, sizeof text, fmt, ap);
    if (!file)
        snprintf(prefix, sizeof prefix, "rt");
    else if (line <= 0)
        snprintf(prefix, sizeof prefix, "%s", file);
    else if (col <= 0)
        snprintf(prefix, sizeof prefix, "%s:%d", file, line);
    else
        snprintf(prefix, sizeof prefix, "%s:%d:%d", file, line, col);
    size_t n = strlen(prefix) + strlen(kind) + strlen(text) + 8;
    char *msg = malloc(n);
    char **grown = realloc(d->msgs, sizeof *d->msgs * (size_t)(d->nmsgs + 1));
    if (!msg || !grown) {
        free(msg);
        if (grown) d->msgs = grown;
        return NULL;
    }
    d->msgs = grown;
    snprintf(msg, n, "%s: %s: %s", prefix, kind, text);
    d->msgs[d->nmsgs++] = msg;
    return msg;
}

void rt_diag_warn(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    if (push(d, "warning", file, line, col, fmt, ap)) d->nwarnings++;
    va_end(ap);
}

void rt_diag_error(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *m = push(d, "error", file, line, col, fmt, ap);
    va_end(ap);
    if (!m) return;
    d->nerrors++;
    if (!d->first_error) d->first_error = m;
}

void rt_diag_warn_unique(rt_diag *d, const char *file, int line, int col, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char *m = push(d, "warning", file, line, col, fmt, ap);
    va_end(ap);
    if (!m) return;
    for (int i = 0; i + 1 < d->nmsgs; i++)
        if (strcmp(d->msgs[i], m) == 0) { /* already said: take it back */
            free(m);
            d->nmsgs--;
            return;
        }
    d->nwarnings++;
}
