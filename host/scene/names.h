/* A hash index over the names of a scene table (materials, macros,
 * includes, gradients), so that looking a name up costs the same for the
 * 100,000th definition as for the first. The index stores positions only;
 * the names stay in the table, given at each call (it may be reallocated
 * between calls). Private to host/scene. */
#ifndef RT_SCENE_NAMES_H
#define RT_SCENE_NAMES_H

#include <stddef.h>

typedef struct rt_names {
    int *slot;  /* position + 1; 0 = empty */
    size_t cap; /* a power of two, or 0 */
    int n;
} rt_names;

/* A table as the functions take it: its first element, where `name` lies in
 * an element, the element size. */
typedef struct rt_name_table {
    const void *first;
    size_t offset, stride;
} rt_name_table;
#define RT_NAME_TABLE(array, type) ((rt_name_table){(array), offsetof(type, name), sizeof(type)})

/* Position of `name` in the table, or -1. */
int rt_names_find(const rt_names *ix, rt_name_table t, const char *name);
/* Indexes position i (its name read from the table); 0, or -1 out of memory. */
int rt_names_add(rt_names *ix, rt_name_table t, int i);
/* Indexes positions 0..n-1 (a later duplicate shadows nothing: the first stays found). */
int rt_names_build(rt_names *ix, rt_name_table t, int n);
void rt_names_free(rt_names *ix);

#endif
