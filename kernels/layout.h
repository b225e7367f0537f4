/* Every struct that crosses from the host to the device.
 *
 * Included by the C host (host/pack) and by the kernels, so both agree on
 * the bytes: fixed-width fields, 4-byte scalars only, explicit padding, sizes
 * multiples of 16. The host checks each size with a static assert
 * (host/pack/pack.c). Python reads the same arrays through librt.
 */
#ifndef RT_LAYOUT_H
#define RT_LAYOUT_H

#ifdef __OPENCL_VERSION__
typedef int rt_i32;
typedef uint rt_u32;
typedef float rt_f32;
#else
#include <stdint.h>
typedef int32_t rt_i32;
typedef uint32_t rt_u32;
typedef float rt_f32;
#endif

/* primitive types */
#define RT_PRIM_SPHERE 0
#define RT_PRIM_TRIANGLE 1
#define RT_PRIM_BOX 2
#define RT_PRIM_CYLINDER 3
#define RT_PRIM_CONE 4
#define RT_PRIM_TORUS 5
#define RT_PRIM_CSG 6 /* a CSG object: d[0] holds its root rt_csg_node index (int bits) */
#define RT_PRIM_TYPES 7

/* rt_prim.flags */
#define RT_PF_CLOSED 1   /* cylinder/cone caps */
#define RT_PF_TEXTURE 2  /* shape -t */
#define RT_PF_BUMP 4     /* shape -u != 0 */
#define RT_PF_ALPHA 8    /* shape -a */
#define RT_PF_CUTOUT 16  /* shape -x */
#define RT_PF_UV 32      /* triangle has per-vertex u v */

/* One primitive. Geometry is in the primitive's own (object) space unless
 * xform < 0, in which case object space is world space. Triangles are
 * always baked into world space by the host (their object space for
 * procedural patterns is given by xform all the same, see pattern_xform).
 *
 * d[] layout:
 *   sphere   c.xyz r
 *   triangle v0.xyz v1.xyz v2.xyz u0 v0 u1 v1 u2 v2
 *   box      lo.xyz hi.xyz
 *   cylinder b.xyz r len
 *   cone     b.xyz r h
 *   torus    c.xyz R r
 *   csg      d[0] = the root node's index as int bits (kernel: as_int), d[1..6] the
 *            object's box lo.xyz hi.xyz, padded (csg_hit tests it first), rest 0
 *
 * The top-level objects come first (rt_frame.nprims of them: what the
 * acceleration structure holds); the member primitives of CSG objects follow
 * them, each object's members contiguous (rt_csg_node.first_prim). */
typedef struct rt_prim {
    rt_i32 type;
    rt_i32 material;      /* index into materials */
    rt_i32 flags;         /* RT_PF_* */
    rt_i32 xform;         /* world-to-object transform index, -1 = identity */
    rt_f32 bump;          /* bump scale (shape -u) */
    rt_i32 csg;           /* CSG node this primitive is a member of, -1 = none */
    rt_i32 pattern_xform; /* world-to-object transform for texture space (triangles), -1 = world */
    rt_i32 pad0;
    rt_f32 d[16];
} rt_prim; /* 96 bytes */

/* World-to-object affine transform, rows of a 3x4 matrix: p_obj = M * (p, 1).
 * Object normals go to world by the transpose of M's 3x3 part. */
typedef struct rt_xform {
    rt_f32 m[12];
    rt_f32 pad[4];
} rt_xform; /* 64 bytes */

typedef struct rt_dev_material {
    rt_f32 ambient[4];
    rt_f32 diffuse[4];
    rt_f32 specular[4];
    rt_f32 emissive[4];
    rt_f32 shine;   /* Phong exponent: 128 * kshine */
    rt_f32 ktrans;  /* [0,1] */
    rt_f32 refind;  /* >= 1 */
    rt_i32 pattern; /* procedural pattern index, -1 = none */
    rt_i32 tex_map, bump_map, alpha_map, cut_map; /* texture index, -1 = none */
} rt_dev_material; /* 96 bytes */

#define RT_DEV_LIGHT_DIR 0
#define RT_DEV_LIGHT_POINT 1
#define RT_DEV_LIGHT_SPOT 2

typedef struct rt_dev_light {
    rt_i32 type;
    rt_i32 pad0[3];
    rt_f32 color[4];
    rt_f32 pos[4];   /* xyz position; w = soft-shadow radius */
    rt_f32 dir[4];   /* directional: direction light travels; spot: axis (unit) */
    rt_f32 atten[4]; /* c l q (sanitised), w unused */
    rt_f32 spot[4];  /* cos(cutoff), exponent 128*clamp(dropoff,0,1) */
} rt_dev_light; /* 96 bytes */

/* Per-render constants (camera, options). */
typedef struct rt_frame {
    rt_f32 eye[4];
    rt_f32 dir[4];   /* unit viewing direction */
    rt_f32 right[4]; /* unit */
    rt_f32 up[4];    /* unit */
    rt_f32 background[4];
    rt_f32 ambient[4];
    rt_f32 dist;         /* image plane distance D in pixels: (H/2)/tan(halfHeightAngle) */
    rt_f32 contribution; /* -c; 0 = no limit */
    rt_f32 focus;        /* #focal_blur */
    rt_f32 aperture;
    rt_f32 fisheye;      /* radians; 0 = off */
    rt_f32 eps;          /* ray offset floor: 1e-9 * scene extent (kernels/shade.cl, csg.cl) */
    rt_i32 csg_loop;     /* cap on every CSG object's loop bound (csg.cl) */
    rt_f32 pad0;
    rt_i32 width, height;
    rt_i32 depth;        /* -r */
    rt_i32 seed;
    rt_i32 jitter;       /* -j as given (<= 1: one centre sample) */
    rt_i32 shadow_rays;  /* -h */
    rt_i32 blur_rays;    /* -f */
    rt_i32 nprims;       /* top-level objects (CSG members after them are not counted) */
    rt_i32 nlights;
    rt_i32 nnodes;
    rt_i32 flags;        /* RT_FRAME_* */
    rt_i32 round;        /* adaptive sampling: samples a round, its sub-pixel strata; 0: the -j strata */
} rt_frame; /* 176 bytes */

/* rt_frame.flags: settings that change results are run-time flags, so the
 * generic kernel honours them too; the defines only decide what code exists. */
#define RT_FRAME_COLOR_SHADOWS 1 /* -k */
#define RT_FRAME_STRATIFIED 2    /* --sampler stratified */
#define RT_FRAME_BUMP 4          /* -b: bump maps apply */
#define RT_FRAME_MOMENTS 8       /* out has RT_OUT_MOMENTS int64 a launch index (render.cl) */

/* With RT_FRAME_MOMENTS a launch index's results are its 3 fixed-point sums,
 * then per channel the sum of q and of q * q, q the sample clamped to [0,1]
 * in units of 2^-RT_MOMENT_BITS: exact integers, so any split adds up to the
 * same standard error (host/cl/launch.c). */
#define RT_OUT_MOMENTS 9
#define RT_MOMENT_BITS 16
/* The hierarchy (--accel), for a program built with every kind
 * (RT_ACCEL_ANY, the generic program); neither flag: a bounding-box tree. */
#define RT_FRAME_NO_ACCEL 16 /* none: every object tested */
#define RT_FRAME_OCTREE 32   /* an octree: references repeat, so a mailbox */
/* Camera rays as packets (RT_PACKET lanes) in a program with RT_PACKET_ANY,
 * which is built with the packet code and decides per render. */
#define RT_FRAME_PACKETS 64
/* leaf_refs are rt_i32 object indices, not rt_ref records (see rt_ref) */
#define RT_FRAME_SLIM_REFS 128

/* Maps (extensions.md 4, 8.5). An image: texels[offset .. offset + width *
 * height) of the scene's one texel buffer, 3 floats (RGB) per texel, row 0
 * the top of the picture. */
typedef struct rt_dev_texture {
    rt_i32 offset; /* first texel */
    rt_i32 width, height;
    rt_i32 pad;
} rt_dev_texture; /* 16 bytes */

/* A procedural (-p) pattern: the octave sum of 3-D noise at q = scale * p +
 * (offset, offset, offset), p in object coordinates, through summation
 * function `expr` (its first instruction in pf_code, -1 = identity), looked up in
 * gradient keys gradients[first_key .. first_key + nkeys), each (t r g b),
 * sorted by t. */
typedef struct rt_dev_pattern {
    rt_i32 octaves;
    rt_f32 persistence;
    rt_f32 scale;
    rt_f32 offset;
    rt_i32 first_key, nkeys;
    rt_i32 expr;
    rt_i32 pad;
} rt_dev_pattern; /* 32 bytes */

/* -pf summation functions (pattern.cl pattern_fn), evaluated from a compact
 * form so that no expression is compiled in: each is a program in postfix
 * order in the pf_code buffer, one rt_i32[4] an instruction: the op, then
 * for RT_PF_OP_NUM its constant as float bits and as the two 32-bit halves
 * (low, high) of its double. A program ends at RT_PF_OP_END and needs at
 * most RT_PF_STACK values on its stack (host/pack/maps.c checks). The ops
 * are host/scene/expr.h's rt_expr_op codes. */
#define RT_PF_OP_END 0
#define RT_PF_OP_NUM 1
#define RT_PF_OP_X 2
#define RT_PF_OP_NEG 3
#define RT_PF_OP_ADD 4
#define RT_PF_OP_SUB 5
#define RT_PF_OP_MUL 6
#define RT_PF_OP_DIV 7
#define RT_PF_OP_POW 8
#define RT_PF_OP_ABS 9
#define RT_PF_OP_SIN 10
#define RT_PF_OP_COS 11
#define RT_PF_OP_TAN 12
#define RT_PF_OP_SQRT 13
#define RT_PF_OP_EXP 14
#define RT_PF_OP_LOG 15
#define RT_PF_OP_FLOOR 16
#define RT_PF_OP_FRACT 17
#define RT_PF_OP_MIN 18
#define RT_PF_OP_MAX 19
#define RT_PF_OP_CLAMP 20
#define RT_PF_STACK 32

/* Acceleration node (octree or bounding-box hierarchy, flattened).
 * Interior: first_child >= 0 and nchildren children stored contiguously
 * from first_child. Leaf: first_child < 0, its references are
 * leaf_refs[first_prim .. first_prim + nprims). */
typedef struct rt_node {
    rt_f32 lo[3];
    rt_i32 first_child;
    rt_f32 hi[3];
    rt_i32 nchildren;
    rt_i32 first_prim;
    rt_i32 nprims;
    rt_i32 pad[2];
} rt_node; /* 48 bytes */

/* A leaf's reference to a top-level object (host/pack/pack.c rt_pack_refs):
 * its index in prims and, for an untransformed sphere or triangle without a
 * cut-out map, a copy of its geometry (d[0..3] or d[0..8]), so that a
 * leaf's tests read consecutive memory instead of one primitive record
 * each (kernels/accel.cl, packet.cl). RT_REF_OTHER: test prims[prim].
 * With RT_FRAME_SLIM_REFS (a large scene, host/api/session.c) a reference
 * is the object's index alone (rt_i32: the hierarchy's leaf_prims as they
 * are) and the kernels read the kind and the geometry from prims: 4 bytes
 * instead of 48, for a render 1.2-1.5x as long (bench/speed_report.md 3). */
#define RT_REF_OTHER 0
#define RT_REF_SPHERE 1
#define RT_REF_TRIANGLE 2
typedef struct rt_ref {
    rt_f32 g[9];
    rt_i32 prim;
    rt_i32 kind;
    rt_i32 pad;
} rt_ref; /* 48 bytes */

/* CSG tree node (extensions.md 5; kernels/csg.cl). A CSG object's nodes are
 * csg_nodes[first_node .. root] (the root last) in evaluation order: every
 * node after the nodes of its subtrees, so one pass with a small stack of
 * values evaluates the tree. child[]: >= 0 a node index, -1 the empty set
 * (an empty group as operand), <= -2 the member primitive -2 - child
 * (RT_CSG_MEMBER). RT_CSG_SWAP in op: child[1]'s subtree is evaluated
 * before child[0]'s (the host orders them so the stack stays shallow).
 * RT_CSG_OP_INV has child[1] = -1. first_prim / nprims: the members of the subtree
 * (contiguous prims); loop: the bound on re-casts for a ray through the
 * subtree (2 per convex member, 4 per torus, 1 per triangle, plus 2). */
#define RT_CSG_OP_UNION 0
#define RT_CSG_OP_INTERSECTION 1
#define RT_CSG_OP_DIFFERENCE 2
#define RT_CSG_OP_XOR 3
#define RT_CSG_OP_INV 4
#define RT_CSG_OP_MASK 7
#define RT_CSG_SWAP 8
#define RT_CSG_EMPTY (-1)
#define RT_CSG_MEMBER(prim) (-2 - (prim)) /* its own inverse */
#define RT_CSG_STACK 32                   /* values the evaluation stack holds (2 bits each in a 64-bit word) */

typedef struct rt_csg_node {
    rt_i32 op;       /* RT_CSG_OP_* (the scene model's rt_csg_op values) | RT_CSG_SWAP */
    rt_i32 child[2];
    rt_i32 first_node;
    rt_i32 first_prim, nprims;
    rt_i32 loop;
    rt_i32 pad;
} rt_csg_node; /* 32 bytes */

/* Counters written by the kernels for --stats: a row of RT_STATS_PER_ROW
 * uints per block of RT_PACKET launch indices (a camera-ray packet; one
 * pixel when RT_PACKET is 1), its pixels' sums and maxima; the host adds
 * the rows up (rt_stats_rows in host/cl/launch.c: which rows a launch
 * writes). */
#define RT_STAT_RAYS 0           /* rays traced: camera, secondary and shadow */
#define RT_STAT_SHADOW_RAYS 1
#define RT_STAT_NODE_VISITS 2
#define RT_STAT_PRIM_TESTS 3
#define RT_STAT_MAX_NODE_VISITS 4 /* largest count of one ray */
#define RT_STAT_MAX_PRIM_TESTS 5
#define RT_STAT_STACK_OVERFLOW 6  /* traversal stack overflows (never silent) */
#define RT_STAT_LOOP_LIMIT 7      /* CSG / shadow-crossing loop bounds reached */
#define RT_STATS_PER_ROW 8

/* Launch indices of one run of the launch order (kernels/render.cl): a
 * strip of RT_STRIP_W x RT_STRIP_H pixels, in 4 x 4 tiles from left to
 * right, each tile row by row. Neighbouring pixels are traced one after
 * another, so their rays meet the same nodes in the caches (runs of 8 made
 * camera rays through a 100k-triangle soup 1.4-1.7x slower than row
 * order), and a 4 x 4 tile is a camera-ray packet of 16 (packet.cl: 1.2-1.3x
 * the rate of 16 pixels in a row); a launch of a few thousand pixels still
 * spans several runs spread over the image. A multiple of RT_PACKET. */
#define RT_RUN 512
/* Launch indices a grain: the unit of a launch's tiles, and of an adaptive
 * round's list of grains still sampling (render.cl block_pixels). A
 * multiple of every RT_PACKET. */
#define RT_GRAIN_LEN 16
#define RT_STRIP_W 128
#define RT_STRIP_H 4
/* Launch index k of a run (0 <= k < RT_RUN): its pixel's offset from the strip's corner. */
#define RT_RUN_X(k) ((k) / 16 * 4 + (k) % 4)
#define RT_RUN_Y(k) ((k) % 16 / 4)

#endif
