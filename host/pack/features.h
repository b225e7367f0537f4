/* The feature set of a packed scene under given options: the kernel's -D
 * defines ("model no more than a scene needs"), the per-render constants,
 * and warnings for features that are parsed but not rendered yet. */
#ifndef RT_FEATURES_H
#define RT_FEATURES_H

#include <stddef.h>

#include "api/options.h"
#include "pack/pack.h"

/* Writes the -D defines for the kernel build into buf. With
 * opts->generic_kernel every feature is on. node_stack is the traversal stack
 * the acceleration structure needs (rt_accel_tree.stack_depth).
 * Returns 0, or -1 if buf is too small. */
int rt_kernel_defines(const rt_packed *p, const rt_scene *scene, const rt_options *opts, int node_stack, char *buf,
                      size_t n);

/* Per-render constants (camera frame, image, settings). */
void rt_make_frame(const rt_scene *scene, const rt_packed *p, const rt_options *opts, int nnodes, rt_frame *f);

/* Once per feature that the scene uses but the renderer does not draw yet. */
void rt_warn_unrendered(const rt_packed *p, const rt_scene *scene, const rt_options *opts, rt_diag *diag);

#endif
