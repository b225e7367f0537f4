/* Malformed scenes under tests/data/errors: each must fail to load with
 * exit status 2 and an error at the expected line.
 *
 * The first line of every file is
 *     // expect-error LINE SUBSTRING
 * and the first error message must contain "FILE:LINE:" (FILE as passed to
 * the loader) and SUBSTRING (the rest of that line, which may contain
 * spaces). Files named *.inc.ray are helpers included by others and are
 * not loaded on their own. */
#define _POSIX_C_SOURCE 200809L

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/scene.h"

#define ERRORS_DIR "tests/data/errors"

static int passed, failed;

static int by_name(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

static int ends_with(const char *s, const char *suffix)
{
    size_t n = strlen(s), k = strlen(suffix);
    return n >= k && strcmp(s + n - k, suffix) == 0;
}

/* Reads the header; returns 0 with *line and sub filled. */
static int read_expectation(const char *path, int *line, char *sub, size_t n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return -1;
    char buf[2048];
    int ok = fgets(buf, sizeof buf, f) != NULL;
    fclose(f);
    if (!ok) return -1;
    buf[strcspn(buf, "\r\n")] = '\0';
    int used = 0;
    if (sscanf(buf, "// expect-error %d %n", line, &used) != 1 || used == 0) return -1;
    snprintf(sub, n, "%s", buf + used);
    return sub[0] ? 0 : -1;
}

static void check_file(const char *name)
{
    char path[1024], sub[2048], where[1100];
    snprintf(path, sizeof path, "%s/%s", ERRORS_DIR, name);
    int line;
    if (read_expectation(path, &line, sub, sizeof sub) != 0) {
        fprintf(stderr, "%s: first line is not '// expect-error LINE SUBSTRING'\n", path);
        failed++;
        return;
    }
    snprintf(where, sizeof where, "%s:%d:", path, line);
    rt_diag d;
    rt_diag_init(&d);
    rt_scene *s = (rt_scene *)&d; /* must come back NULL */
    int rc = rt_scene_load(path, NULL, &d, &s);
    const char *err = d.first_error;
    if (rc == 2 && s == NULL && err && strstr(err, where) && strstr(err, sub)) {
        passed++;
    } else {
        failed++;
        fprintf(stderr, "%s: expected rc 2 and an error with \"%s\" and \"%s\"\n  got rc %d: %s\n", path,
                where, sub, rc, err ? err : "(no error)");
        if (rc == 0) rt_scene_free(s);
    }
    rt_diag_free(&d);
}

int main(void)
{
    DIR *dir = opendir(ERRORS_DIR);
    if (!dir) {
        fprintf(stderr, "cannot open %s (run from the repository root)\n", ERRORS_DIR);
        printf("0 passed, 1 failed\n");
        return 1;
    }
    char **names = NULL;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(dir))) {
        if (!ends_with(e->d_name, ".ray") || ends_with(e->d_name, ".inc.ray")) continue;
        names = realloc(names, sizeof *names * (size_t)(n + 1));
        names[n++] = strdup(e->d_name);
    }
    closedir(dir);
    qsort(names, (size_t)n, sizeof *names, by_name);
    for (int i = 0; i < n; i++) {
        check_file(names[i]);
        free(names[i]);
    }
    free(names);
    if (n < 30) {
        fprintf(stderr, "only %d error scenes (at least 30 expected)\n", n);
        failed++;
    }
    printf("%d passed, %d failed\n", passed, failed);
    return failed != 0;
}
