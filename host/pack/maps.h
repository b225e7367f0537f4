/* Map sources of materials -> device arrays (rt_packed's textures, texels,
 * patterns, gradient keys and summation expressions). */
#ifndef RT_PACK_MAPS_H
#define RT_PACK_MAPS_H

#include "pack/pack.h"

/* Most instructions of one -pf expression's program (kernels/pattern.cl). */
#define RT_MAX_PF_OPS 512
/* Octaves beyond this add nothing a float can show (frequency 2^64). */
#define RT_MAX_OCTAVES 64

/* Fills the map fields of d (tex_map, bump_map, alpha_map, cut_map,
 * pattern) for material m of scene s, appending its images (each image
 * once) and its pattern to p. Returns 0, or 2 with an error in diag. */
int rt_pack_material_maps(rt_packed *p, const rt_scene *s, const rt_material *m, rt_dev_material *d, rt_diag *diag);

/* Frees what rt_pack_material_maps added. */
void rt_pack_maps_free(rt_packed *p);

#endif
