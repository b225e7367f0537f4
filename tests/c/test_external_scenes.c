/* Every external scene (../shared/external-scenes, 30 files written by
 * others) loads, and prints exactly the warnings of
 * tests/data/external_warnings.tsv. */
#define _POSIX_C_SOURCE 200809L

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "scene/scene.h"

#define SCENES_DIR "../shared/external-scenes"
#define TABLE "tests/data/external_warnings.tsv"
#define EXPECTED_SCENES 30

#include "check.h"

typedef struct string_list {
    char **items;
    int n;
} string_list;

static void push(string_list *l, const char *s)
{
    l->items = realloc(l->items, sizeof *l->items * (size_t)(l->n + 1));
    l->items[l->n++] = strdup(s);
}

static void free_list(string_list *l)
{
    for (int i = 0; i < l->n; i++) free(l->items[i]);
    free(l->items);
}

static int by_name(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

/* .ray files under dir, as paths relative to SCENES_DIR */
static void find_scenes(const char *rel, string_list *out)
{
    char dir[1024];
    snprintf(dir, sizeof dir, "%s%s%s", SCENES_DIR, rel[0] ? "/" : "", rel);
    DIR *d = opendir(dir);
    if (!d) return;
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        char child[1024], full[2100];
        snprintf(child, sizeof child, "%s%s%s", rel, rel[0] ? "/" : "", e->d_name);
        snprintf(full, sizeof full, "%s/%s", SCENES_DIR, child);
        struct stat st;
        if (stat(full, &st) != 0) continue;
        size_t n = strlen(e->d_name);
        if (S_ISDIR(st.st_mode))
            find_scenes(child, out);
        else if (n > 4 && strcmp(e->d_name + n - 4, ".ray") == 0)
            push(out, child);
    }
    closedir(d);
}

typedef struct expected {
    char path[512];
    int line;
    char text[1024];
    int seen;
} expected;

static int read_table(expected **rows)
{
    FILE *f = fopen(TABLE, "r");
    if (!f) {
        fprintf(stderr, "cannot open %s\n", TABLE);
        return -1;
    }
    int n = 0;
    char buf[2048];
    *rows = NULL;
    while (fgets(buf, sizeof buf, f)) {
        buf[strcspn(buf, "\r\n")] = '\0';
        if (!buf[0] || buf[0] == '#') continue;
        char *tab1 = strchr(buf, '\t'), *tab2 = tab1 ? strchr(tab1 + 1, '\t') : NULL;
        if (!tab2) {
            fprintf(stderr, "%s: malformed row: %s\n", TABLE, buf);
            CHECK(0);
            continue;
        }
        *rows = realloc(*rows, sizeof **rows * (size_t)(n + 1));
        expected *r = &(*rows)[n++];
        *tab1 = *tab2 = '\0';
        snprintf(r->path, sizeof r->path, "%.511s", buf);
        r->line = atoi(tab1 + 1);
        snprintf(r->text, sizeof r->text, "%.1023s", tab2 + 1);
        r->seen = 0;
    }
    fclose(f);
    return n;
}

static int text_matches(const char *want, const char *got)
{
    size_t n = strlen(want);
    if (n && want[n - 1] == '*') return strncmp(want, got, n - 1) == 0;
    return strcmp(want, got) == 0;
}

/* "FILE:LINE:COL: warning: TEXT" -> LINE and TEXT */
static int split_warning(const char *msg, const char *file, int *line, const char **text)
{
    size_t fl = strlen(file);
    if (strncmp(msg, file, fl) != 0 || msg[fl] != ':') return -1;
    int col, used = 0;
    if (sscanf(msg + fl, ":%d:%d: warning: %n", line, &col, &used) != 2 || used == 0) return -1;
    *text = msg + fl + used;
    return 0;
}

static void check_scene(const char *rel, expected *rows, int nrows)
{
    char path[1200];
    snprintf(path, sizeof path, "%s/%s", SCENES_DIR, rel);
    rt_diag d;
    rt_diag_init(&d);
    rt_scene *s = NULL;
    int rc = rt_scene_load(path, NULL, &d, &s);
    if (rc != 0) fprintf(stderr, "%s does not load: %s\n", rel, d.first_error ? d.first_error : "?");
    CHECK(rc == 0 && s != NULL && d.nerrors == 0);

    int next = 0; /* rows of this file are matched in order */
    for (int i = 0; i < d.nmsgs; i++) {
        int line;
        const char *text;
        if (split_warning(d.msgs[i], path, &line, &text) != 0) {
            fprintf(stderr, "%s: unexpected message: %s\n", rel, d.msgs[i]);
            CHECK(0);
            continue;
        }
        while (next < nrows && strcmp(rows[next].path, rel) != 0) next++;
        if (next < nrows && rows[next].line == line && text_matches(rows[next].text, text)) {
            rows[next++].seen = 1;
            passed++;
        } else {
            fprintf(stderr, "%s: unexpected warning at line %d: %s\n", rel, line, text);
            CHECK(0);
        }
    }
    rt_scene_free(s);
    rt_diag_free(&d);
}

/* A few facts per scene, so "it loads" also means "it loads right". */
static void spot_checks(void)
{
    static const struct {
        const char *rel;
        int version, nshapes, nmaterials, nlights;
    } facts[] = {
        {"hmc-rayFiles-2015/11.texture.ray", 2002, 1, 1, 1},  /* two #rayfile_end */
        {"hmc-rayFiles-2015/3.xfm.ray", 2005, 1, 1, 1},
        {"hmc-Tests2-2016/06.test_transform_refraction.ray", 2002, 2, 3, 3}, /* comment before #version */
        {"oseifert-labs/lightslab/rtLighting.ray", 2002, 3, 3, 0},
        {"ryanluo-rt2015/test8.ray", 2005, 1, 4, 2},
    };
    for (size_t i = 0; i < sizeof facts / sizeof facts[0]; i++) {
        char path[1200];
        snprintf(path, sizeof path, "%s/%s", SCENES_DIR, facts[i].rel);
        rt_diag d;
        rt_diag_init(&d);
        rt_scene *s = NULL;
        if (rt_scene_load(path, NULL, &d, &s) == 0) {
            CHECK(s->version == facts[i].version && s->nshapes == facts[i].nshapes &&
                  s->nmaterials == facts[i].nmaterials && s->nlights == facts[i].nlights);
        } else {
            CHECK(0);
        }
        rt_scene_free(s);
        rt_diag_free(&d);
    }

    rt_diag d;
    rt_diag_init(&d);
    rt_scene *s = NULL;
    /* the comment after "ktrans" swallows the "1", so refind reads ".0" and is reset */
    if (rt_scene_load(SCENES_DIR "/oseifert-labs/lightslab/rtLighting.ray", NULL, &d, &s) == 0)
        CHECK(s->materials[0].refind == 1 && s->materials[0].ktrans == 0);
    rt_scene_free(s);
    rt_diag_free(&d);

    rt_diag_init(&d);
    if (rt_scene_load(SCENES_DIR "/hmc-rayFiles-2015/9.texture.ray", NULL, &d, &s) == 0) {
        const rt_shape *t = s->shapes[0];
        CHECK(t->kind == RT_SHAPE_TRIANGLE && t->has_uv && t->data[9] == -1 && t->data[14] == 2.79);
    }
    rt_scene_free(s);
    rt_diag_free(&d);

    rt_diag_init(&d);
    if (rt_scene_load(SCENES_DIR "/hmc-rayFiles-2015/test_bump.ray", NULL, &d, &s) == 0) {
        CHECK(s->ambient[0] == 1); /* the second #ambient wins */
        CHECK(s->shapes[0]->bump == 1 && s->materials[0].tex && s->materials[0].bump);
    }
    rt_scene_free(s);
    rt_diag_free(&d);
}

int main(void)
{
    string_list scenes = {0};
    find_scenes("", &scenes);
    qsort(scenes.items, (size_t)scenes.n, sizeof *scenes.items, by_name);
    if (scenes.n != EXPECTED_SCENES)
        fprintf(stderr, "found %d scenes under %s (run from the repository root)\n", scenes.n, SCENES_DIR);
    CHECK(scenes.n == EXPECTED_SCENES);

    expected *rows = NULL;
    int nrows = read_table(&rows);
    CHECK(nrows > 0);
    for (int i = 0; i < scenes.n; i++) check_scene(scenes.items[i], rows, nrows > 0 ? nrows : 0);
    for (int i = 0; i < nrows; i++)
        if (!rows[i].seen) {
            fprintf(stderr, "expected warning not printed: %s:%d: %s\n", rows[i].path, rows[i].line, rows[i].text);
            CHECK(0);
        }
    spot_checks();
    free(rows);
    free_list(&scenes);
    return check_report("test_external_scenes");
}
