/* What a kernel program holds: its configuration, plain data that host/cl
 * turns into build options. api/features.h decides it from a scene and the
 * options. */
#ifndef RT_FEATURES_H
#define RT_FEATURES_H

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

#endif
