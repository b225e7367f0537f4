#include "scene/names.h"

#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static uint64_t hash(const char *s) /* FNV-1a */
{
    uint64_t h = 1469598103934665603ull;
    for (; *s; s++) h = (h ^ (unsigned char)*s) * 1099511628211ull;
    return h;
}

static const char *name_at(rt_name_table t, int i) { return (const char *)t.first + t.offset + (size_t)i * t.stride; }

int rt_names_find(const rt_names *ix, rt_name_table t, const char *name)
{
    if (!ix->cap) return -1;
    for (size_t k = hash(name) & (ix->cap - 1);; k = (k + 1) & (ix->cap - 1)) {
        int v = ix->slot[k];
        if (!v) return -1;
        if (strcmp(name_at(t, v - 1), name) == 0) return v - 1;
    }
}

static void put(int *slot, size_t cap, const char *name, int v)
{
    size_t k = hash(name) & (cap - 1);
    while (slot[k]) k = (k + 1) & (cap - 1);
    slot[k] = v;
}

int rt_names_add(rt_names *ix, rt_name_table t, int i)
{
    if ((size_t)(ix->n + 1) * 2 > ix->cap) { /* at most half full: probes stay short */
        size_t cap = ix->cap ? ix->cap * 2 : 64;
        int *slot = calloc(cap, sizeof *slot);
        if (!slot) return -1;
        for (size_t k = 0; k < ix->cap; k++)
            if (ix->slot[k]) put(slot, cap, name_at(t, ix->slot[k] - 1), ix->slot[k]);
        free(ix->slot);
        ix->slot = slot;
        ix->cap = cap;
    }
    put(ix->slot, ix->cap, name_at(t, i), i + 1);
    ix->n++;
    return 0;
}

int rt_names_build(rt_names *ix, rt_name_table t, int n)
{
    for (int i = 0; i < n; i++)
        if (rt_names_find(ix, t, name_at(t, i)) < 0 && rt_names_add(ix, t, i) != 0)
            return -1;
    return 0;
}

void rt_names_free(rt_names *ix)
{
    free(ix->slot);
    memset(ix, 0, sizeof *ix);
}
