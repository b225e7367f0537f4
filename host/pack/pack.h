/* Scene model -> plain device arrays + the feature set of the scene.
 *
 * Flattening expands groups, macro instances and rayfile instances into a
 * flat list of primitives, each with its world-to-object transform (or
 * none), gathers every scene's materials into one table (an included scene
 * keeps its own materials, appended with an offset), and the top scene's
 * lights. World bounds of every primitive are kept for the acceleration
 * structure.
 */
#ifndef RT_PACK_H
#define RT_PACK_H

#include <stddef.h>

#include "accel/accel.h" /* rt_bounds */
#include "layout.h"
#include "scene/scene.h"
#include "util/diag.h"

/* Which code the kernel needs (-D defines, see features.c). */
typedef struct rt_features {
    int prim_types[RT_PRIM_TYPES]; /* count of each type */
    int any_xform;
    int light_types[3];            /* count of directional, point, spot */
    int any_reflect;               /* some material has specular > 0 */
    int any_transmit;              /* some material has ktrans > 0 */
    int any_csg, any_texture, any_bump, any_alpha, any_cutout, any_procedural;
    int pattern_maps;              /* RT_MAP_* bits of the maps some shape takes from a -p pattern */
} rt_features;

/* rt_features.pattern_maps */
#define RT_MAP_TEXTURE 1
#define RT_MAP_BUMP 2
#define RT_MAP_ALPHA 4
#define RT_MAP_CUTOUT 8

typedef struct rt_packed {
    rt_prim *prims;         int nprims;
    int nobjects;           /* top-level objects: prims[0 .. nobjects); CSG members follow them */
    rt_bounds *bounds;      /* world bounds, one per prim (a CSG object's: what of it can be visible) */
    rt_csg_node *csg_nodes; int ncsg_nodes; /* CSG trees (layout.h) */
    rt_xform *xforms;       int nxforms;
    rt_dev_material *materials; int nmaterials;
    rt_dev_light *lights;    int nlights;
    /* map sources (host/pack/maps.c): images (each once) with their texels
     * (RGB, 3 floats each), -p patterns with their gradient keys (t r g b),
     * and each distinct -pf expression as a program of pf_code
     * instructions (layout.h RT_PF_OP_*) from expr_first[k] */
    rt_dev_texture *textures; int ntextures;
    float *texels;           size_t ntexels;
    rt_dev_pattern *patterns; int npatterns;
    float *gradient_keys;    int ngradient_keys;
    rt_i32 (*pf_code)[4];    int npf_code;
    int *expr_first;         int nexprs;
    const rt_image **texture_images; /* source of each texture (borrowed from the scene) */
    rt_bounds scene_bounds; /* union of the top-level objects' bounds (empty scene: the origin) */
    double origin[3];       /* the world point at 0 of the packed coordinates (rebase; else 0) */
    rt_features features;
} rt_packed;

typedef struct rt_pack_opts {
    double light_radius; /* default soft-shadow radius when a light has no -r */
    int rebase;          /* subtract origin from every world coordinate (primitives, transforms, lights) */
    double origin[3];    /* in double, before the float conversion: --precision auto's camera-relative float */
    int max_prims;       /* expansion limit (macro/include instancing) */
    double max_memory;   /* bytes, 0 = none: the scene's model_bytes + RT_BYTES_PER_PRIM per expanded primitive */
    double image_bytes;  /* the render's buffers, counted in the estimate beside the scene's */
} rt_pack_opts;

/* Returns 0, or 2 with an error in diag (e.g. too many primitives). */
int rt_pack_scene(const rt_scene *scene, const rt_pack_opts *opts, rt_diag *diag, rt_packed *out);
/* The same, freeing the scene's shapes as they are packed, then the rest of
 * its shape tree (rt_scene_free_shape, rt_scene_free_shapes): the model and
 * the primitives are never held whole at once. The scene cannot be packed
 * again (after a failure neither). */
int rt_pack_scene_freeing(rt_scene *scene, const rt_pack_opts *opts, rt_diag *diag, rt_packed *out);

/* The leaves' references (kernels/layout.h rt_ref) for leaf_prims[0 .. n):
 * an RT_HOST_ALIGN-aligned array (util/aligned.h), or NULL when out of memory. */
rt_ref *rt_pack_refs(const rt_packed *p, const int *leaf_prims, int n);
void rt_packed_free(rt_packed *p);

#endif
