/* The feature set of a packed scene under given options: the kernel
 * program's configuration ("model no more than a scene needs", or the
 * generic program), the per-render constants, and warnings for features
 * that are parsed but not rendered yet. */
#ifndef RT_FEATURES_H
#define RT_FEATURES_H

#include <stddef.h>

#include "api/options.h"
#include "pack/pack.h"

/* What a kernel program holds (RT_KF_* bits; each is a define of
 * kernels/render.cl, host/cl/program.c names them). */
enum {
    RT_KF_SPHERE = 1 << 0, /* RT_PRIM_<type>: 1 << type */
    RT_KF_CSG = 1 << 6,
    RT_KF_XFORM = 1 << 7,
    RT_KF_SPOT_LIGHT = 1 << 8,
    RT_KF_TRANSMIT = 1 << 9,
    RT_KF_JITTER = 1 << 10,
    RT_KF_SOFT_SHADOWS = 1 << 11,
    RT_KF_DOF = 1 << 12,
    RT_KF_FISHEYE = 1 << 13,
    RT_KF_COLOR_SHADOWS = 1 << 14,
    RT_KF_TEXTURE = 1 << 15,
    RT_KF_BUMP = 1 << 16,
    RT_KF_ALPHA = 1 << 17,
    RT_KF_CUTOUT = 1 << 18,
    RT_KF_PATTERN = 1 << 19,
    RT_KF_ALL = (1 << 20) - 1
};
#define RT_KF_COUNT 20

/* The generic program's traversal stack: trees that need more get a
 * specialised program (rt_kernel_generic_unfit). */
#define RT_GENERIC_NODE_STACK 64
/* Camera rays a packet (kernels/packet.cl) on a CPU device */
#define RT_PACKET_LANES 16

/* The configuration of a kernel program, decided once the device is known;
 * host/cl turns it into build options (rt_cl_build). Everything that
 * changes an image but not the code is in the frame (rt_make_frame), so
 * one program can render any scene it holds the code for. */
typedef struct rt_kernel_config {
    int generic;          /* every feature, hierarchy kind and packets chosen at run time */
    unsigned features;    /* RT_KF_* */
    int ray_stack;        /* pending rays of the recursion (RT_RAY_STACK); 0: no recursion */
    int node_stack;       /* traversal stack entries (RT_NODE_STACK); 0: no hierarchy */
    int accel;            /* RT_ACCEL_* compiled in; -1: every kind (the generic program) */
    int packet;           /* camera rays a work-item (RT_PACKET); 1: no packets */
    int double_precision; /* RT_DOUBLE */
} rt_kernel_config;

/* The generic program for a device: one per precision. */
void rt_kernel_config_generic(int device_is_cpu, int double_precision, rt_kernel_config *c);

/* The program specialised to the scene under opts (the least code that
 * renders it). node_stack is the traversal stack the acceleration
 * structure needs (rt_accel_tree.stack_depth). */
void rt_kernel_config_specialised(const rt_packed *p, const rt_scene *scene, const rt_options *opts, int node_stack,
                                  int device_is_cpu, rt_kernel_config *c);

/* Why the generic program cannot render this scene (a deeper tree than
 * its stack, a packet width set in the environment), or NULL if it can. */
const char *rt_kernel_generic_unfit(const rt_scene *scene, const rt_options *opts, int node_stack);

/* Per-render constants (camera frame, image, settings). */
void rt_make_frame(const rt_scene *scene, const rt_packed *p, const rt_options *opts, int nnodes, rt_frame *f);

/* Once per feature that the scene uses but the renderer does not draw yet. */
void rt_warn_unrendered(const rt_packed *p, const rt_scene *scene, const rt_options *opts, rt_diag *diag);

#endif
