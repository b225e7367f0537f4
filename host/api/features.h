/* The feature set of a packed scene under given options: the kernel
 * program's configuration ("model no more than a scene needs", or the
 * generic program), the per-render constants, and warnings for features
 * that are parsed but not rendered yet. */
#ifndef RT_API_FEATURES_H
#define RT_API_FEATURES_H

#include "api/options.h"
#include "pack/features.h"
#include "pack/pack.h"

/* The generic program for a device: one per precision. */
void rt_kernel_config_generic(int device_is_cpu, int double_precision, rt_kernel_config *c);

/* The program specialised to the scene under opts (the least code that
 * renders it). node_stack is the traversal stack the acceleration
 * structure needs (rt_accel_tree.stack_depth). */
void rt_kernel_config_specialised(const rt_packed *p, const rt_scene *scene, const rt_options *opts, int node_stack,
                                  int device_is_cpu, rt_kernel_config *c);

/* The prebuilt programs between the generic and a specialised one (coarse
 * buckets of features, built with the generic one by rt --warm-cache),
 * smallest first: up to max into out, their names into name (may be NULL);
 * returns how many. */
int rt_kernel_config_buckets(int device_is_cpu, int double_precision, rt_kernel_config *out, const char **name,
                             int max);

/* Whether the program of configuration c renders everything a program of
 * configuration need does, with the same bits (more features, deeper
 * stacks, the same hierarchy kind and packet width, or the generic's any). */
int rt_kernel_config_covers(const rt_kernel_config *c, const rt_kernel_config *need);

/* Why the generic program cannot render this scene (a deeper tree than
 * its stack, a packet width set in the environment), or NULL if it can. */
const char *rt_kernel_generic_unfit(const rt_scene *scene, const rt_options *opts, int node_stack);

/* Per-render constants (camera frame, image, settings). */
void rt_make_frame(const rt_scene *scene, const rt_packed *p, const rt_options *opts, int nnodes, rt_frame *f);

/* Once per feature that the scene uses but the renderer does not draw yet. */
void rt_warn_unrendered(const rt_packed *p, const rt_scene *scene, const rt_options *opts, rt_diag *diag);

#endif
