/* The scene model: what the parser produces and the packer consumes.
 *
 * A scene is a tree of shape items with its own materials, lights, camera,
 * gradients, macros and included scenes. Names are resolved by the linker
 * (link.c) into indices; an included scene keeps its own materials.
 * Everything is owned by the rt_scene and freed by rt_scene_free.
 */
#ifndef RT_SCENE_H
#define RT_SCENE_H

#include <stddef.h>

#include "image/image.h" /* rt_image */
#include "util/diag.h"

#define RT_NAME_MAX 128
#define RT_PATH_MAX 1024

typedef struct rt_loc {
    const char *file; /* interned path as given/resolved; owned by the scene's file table */
    int line, col;    /* 1-based */
} rt_loc;

/* 4x4 matrix, row-major, column vectors: p' = M p (translation in m[3], m[7], m[11]). */
typedef struct rt_mat4 {
    double m[16];
} rt_mat4;

typedef enum rt_shape_kind {
    RT_SHAPE_SPHERE = 0,
    RT_SHAPE_TRIANGLE,
    RT_SHAPE_BOX,
    RT_SHAPE_CYLINDER,
    RT_SHAPE_CONE,
    RT_SHAPE_TORUS,
    RT_SHAPE_GROUP,
    RT_SHAPE_MACRO_INSTANCE,
    RT_SHAPE_RAYFILE_INSTANCE,
    RT_SHAPE_CSG,
    RT_SHAPE_KIND_COUNT
} rt_shape_kind;

typedef enum rt_csg_op {
    RT_CSG_UNION = 0,
    RT_CSG_INTERSECTION,
    RT_CSG_DIFFERENCE,
    RT_CSG_XOR,
    RT_CSG_INV
} rt_csg_op;

typedef struct rt_shape rt_shape;

/* A shape is kept small (a million of them are common): names are interned
 * in the owning scene (rt_scene_intern_name), a group's transform shares
 * storage with a primitive's data, and a primitive other than a triangle is
 * allocated with room for 6 numbers only (RT_SHAPE_SIZE). */
struct rt_shape {
    rt_shape_kind kind;
    rt_loc loc;
    const char *name; /* -n; "" when not given */

    /* primitives (kinds SPHERE..TORUS) */
    const char *material_name; /* -m */
    int material;              /* index into the owning scene's materials; -1 until linked */
    int texture;               /* -t */
    double bump;               /* -u SCALE (0 = off) */
    int alpha;                 /* -a (transparency map) */
    int cutout;                /* -x */
    int closed;                /* -c (cylinder, cone) */
    int has_uv;                /* triangle: u v given per vertex */
    /* group, CSG: children in order (CSG: 1 or 2 operands) */
    rt_shape **children;
    int nchildren;

    /* instances */
    const char *ref_name; /* macro or include name */
    int ref;              /* index into macros or includes of the owning scene; -1 until linked */

    /* CSG */
    rt_csg_op csg_op;

    /* last: a primitive is allocated only as far as its data reaches (RT_SHAPE_SIZE) */
    union {
        /* primitives: positional data, in the order of ray-format.md:
         * sphere   cx cy cz r
         * triangle x0 y0 z0 [u0 v0] ... stored as x0 y0 z0 x1 y1 z1 x2 y2 z2 u0 v0 u1 v1 u2 v2
         * box      cx cy cz sx sy sz   (sizes stored as absolute values)
         * cylinder bx by bz r len;  cone bx by bz r h;  torus cx cy cz R r */
        double data[15];
        /* group */
        rt_mat4 xform;
    };
};

/* Bytes allocated for a shape of kind k: triangles hold 15 numbers, other
 * primitives at most 6; groups, CSG and instances the whole struct. */
#define RT_SHAPE_SIZE(k)                                                                \
    ((k) == RT_SHAPE_TRIANGLE ? offsetof(rt_shape, data) + 15 * sizeof(double)         \
     : (k) <= RT_SHAPE_TORUS  ? offsetof(rt_shape, data) + 6 * sizeof(double)          \
                              : sizeof(rt_shape))

typedef enum rt_light_kind { RT_LIGHT_DIR = 0, RT_LIGHT_POINT, RT_LIGHT_SPOT } rt_light_kind;

typedef struct rt_light {
    rt_light_kind kind;
    rt_loc loc;
    char name[RT_NAME_MAX];
    double color[3];
    double pos[3];    /* point, spot */
    double dir[3];    /* dir: direction the light travels; spot: axis. Normalised by the parser. */
    double atten[3];  /* c l q, sanitised (negatives -> 0, all zero -> c = 1) */
    double cutoff;    /* spot: degrees, half-angle */
    double dropoff;   /* spot: as written */
    double radius;    /* -r, soft-shadow radius; < 0 when not given */
} rt_light;

typedef struct rt_material {
    rt_loc loc;
    char name[RT_NAME_MAX];
    double ambient[3], diffuse[3], specular[3], emissive[3];
    double kshine; /* clamped to [0,1] (not yet x128) */
    double ktrans; /* clamped to [0,1] */
    double refind; /* >= 1 */
    /* map sources: paths as written (empty = none) and the loaded image (NULL if absent or unreadable) */
    char tex_path[RT_PATH_MAX], bump_path[RT_PATH_MAX], alpha_path[RT_PATH_MAX], cut_path[RT_PATH_MAX];
    rt_image *tex, *bump, *alpha, *cut;
    /* procedural */
    int procedural;    /* -p */
    int octaves;       /* -po, default 3 */
    double persistence;/* -pp, default 0.5 */
    double pscale;     /* -ps, default 1 */
    double poffset;    /* -pa, default 0 */
    char grad_name[RT_NAME_MAX]; /* -pg, empty = built-in grey ramp */
    int gradient;      /* index into the scene's gradients, -1 = built-in */
    char expr[RT_PATH_MAX];      /* -pf, empty = identity */
} rt_material;

typedef struct rt_grad_key {
    double t, rgb[3];
} rt_grad_key;

typedef struct rt_gradient {
    rt_loc loc;
    char name[RT_NAME_MAX];
    rt_grad_key *keys; /* stable-sorted by t */
    int nkeys;
} rt_gradient;

typedef struct rt_macro {
    rt_loc loc;
    char name[RT_NAME_MAX];
    rt_shape **children;
    int nchildren;
} rt_macro;

typedef struct rt_scene rt_scene;

/* A file read to build a scene (the scene, an include, a map image), once
 * per path as the loader opened it, with the identity of the file on disk:
 * so an output can be checked against them whatever path (./, ../, a link)
 * names it; and with its bytes where the loader was asked to keep them, so
 * a farm can ship exactly what was read. */
typedef struct rt_input_file {
    char *path; /* as opened (relative to the working directory, or absolute) */
    int on_disk; /* dev, ino are valid (not a file given in memory) */
    unsigned long long dev, ino;
    unsigned char *data; /* rt_load_opts keep_bytes: the bytes read (NULL: not kept) */
    size_t len;
} rt_input_file;

/* A file given to the loader in memory (rt_load_opts files): path as the
 * loader resolves it (the scene's path; an include's or a map's joined with
 * the naming file's directory, as rt_scene_input paths are), and its bytes. */
typedef struct rt_memory_file {
    const char *path;
    const unsigned char *data;
    size_t len;
} rt_memory_file;

typedef struct rt_include {
    rt_loc loc;
    char name[RT_NAME_MAX];
    char path[RT_PATH_MAX]; /* resolved relative to the including file's directory */
    rt_scene *scene;        /* parsed; keeps its own materials */
} rt_include;

typedef struct rt_camera {
    double eye[3], dir[3], up[3]; /* as written */
    double half_angle;            /* degrees */
    /* orthonormal frame (dir, right = dir x up, up' = right x dir), filled by the parser */
    double fdir[3], fright[3], fup[3];
} rt_camera;

struct rt_scene {
    char path[RT_PATH_MAX]; /* the file this scene was read from */
    int version;            /* 2002 or 2005 */
    double background[3], ambient[3];
    int has_camera;
    rt_camera camera;
    int has_focal_blur;
    double focus, aperture;

    rt_light *lights;       int nlights;
    rt_material *materials; int nmaterials;
    rt_gradient *gradients; int ngradients;
    rt_macro *macros;       int nmacros;
    rt_include *includes;   int nincludes;
    rt_shape **shapes;      int nshapes; /* top-level shape items in file order */

    /* interned file names, for rt_loc.file; shared with included scenes through the root */
    char **files; int nfiles;
    /* every file read for the scene (root only, in the order read; see rt_scene_input_same_as) */
    rt_input_file *inputs; int ninputs;
    /* root only: bytes the model holds (shapes, map images), for the memory estimate */
    double model_bytes;
    int shapes_freed; /* rt_scene_free_shapes, _free_shape: shapes are gone, the rest of the scene kept */
    long nfreed;      /* shapes freed one by one */

    struct rt_names *names; /* interned shape, material and reference names (scene.c) */
};

/* Deepest nesting of shapes (groups, CSG, macro and rayfile instances) the packer expands */
#define RT_MAX_NESTING 256

/* Largest scene or include file read (a clear error past it) */
#define RT_MAX_SCENE_BYTES ((unsigned long long)1 << 30)

/* Load options that affect parsing. */
typedef struct rt_load_opts {
    int max_include_depth; /* 32 */
    /* texels a map may decode, and all maps of the scene together (0: the
     * defaults below); a map over either is refused from its header, with a warning */
    unsigned long long max_texels, max_scene_texels;
    /* memory budget in bytes (0: none): a scene whose estimate from file to
     * image (rt_scene.model_bytes plus RT_BYTES_PER_PRIM a primitive) passes
     * it is an error while it is read, before the memory is taken */
    double max_memory;
    /* files non-NULL: every file the loader opens (the scene, includes, maps)
     * comes from files[], never from the disk; a path not there is missing
     * (ENOENT). The sizes, the texel budgets and the include limits apply as
     * to files on disk. files[] is read only while loading. */
    const rt_memory_file *files;
    size_t nfiles;
    /* keep every file's bytes as read in the scene's inputs (rt_input_file data) */
    int keep_bytes;
} rt_load_opts;

/* The memory estimate (rt_load_opts.max_memory): a shape item's model is
 * RT_SHAPE_SIZE of its kind and RT_SHAPE_OVERHEAD (the allocator's header
 * and rounding, its pointer in a list); a primitive costs RT_BYTES_PER_PRIM
 * beyond it from the packed arrays to the image (packed primitive 96 and
 * bounds 24, the acceleration build and its result, the references). Both
 * are counted as if held at once, as a session that keeps its model holds
 * them; rt's batch render frees the model as it packs (rt_pack_scene_freeing),
 * so its peak is lower. Measured, whole process above an empty scene's
 * (bench/speed_report.md section 3): 1M spheres 335 bytes a sphere in an rtcl
 * session (estimate 176 + 300 = 476), 170-200 in a batch render; 300k
 * triangles 410 in a session (estimate 248 + 300 = 548), 185 in a batch render. */
#define RT_SHAPE_OVERHEAD 24.0
#define RT_BYTES_PER_PRIM 300.0
/* Each texel of a map is held twice as float RGB: the scene's image, the packed atlas */
#define RT_BYTES_PER_TEXEL 24.0

#define RT_DEFAULT_MAX_SCENE_TEXELS ((unsigned long long)1 << 26) /* 64 Mi texels, 768 MiB as float RGB */

/* Parse and link `path`. On success returns 0 and *out; warnings go to `diag`.
 * On failure returns 2 (scene or input-file error), the error message
 * ("file:line:col: error: ...") is in diag, and *out is NULL. */
int rt_scene_load(const char *path, const rt_load_opts *opts, rt_diag *diag, rt_scene **out);

/* Same, from a string in memory; `name` is used in messages and to resolve
 * relative paths (its directory). */
int rt_scene_load_string(const char *text, size_t len, const char *name, const rt_load_opts *opts,
                         rt_diag *diag, rt_scene **out);

void rt_scene_free(rt_scene *scene);

/* Frees the shape tree (shapes, macros' shapes, those of included scenes)
 * and gives the memory back to the system, once it is packed and nothing
 * will pack it again (a batch render: a million spheres' model is 170
 * bytes each); the camera, lights, materials, maps and input files stay. */
void rt_scene_free_shapes(rt_scene *scene);
/* Frees top-level shape i once packed, when it is a primitive (nothing else
 * refers to one; groups, CSG and instances wait for rt_scene_free_shapes),
 * leaving NULL: so a million spheres' model goes back to the system while
 * their primitives are made. The scene then counts as shapes_freed. */
void rt_scene_free_shape(rt_scene *scene, int i);

/* The input of `scene` that `path` names, if it exists and is one (same
 * device and inode, so ./x, ../d/x and links all match); else NULL. */
const rt_input_file *rt_scene_input_same_as(const rt_scene *scene, const char *path);
/* The scene's one copy of a name (text itself when it is ""): valid until
 * rt_scene_free; NULL when out of memory. */
const char *rt_scene_intern_name(rt_scene *scene, const char *text);

/* Matrix helpers (scene/xform.c) */
void rt_mat4_identity(rt_mat4 *m);
void rt_mat4_mul(const rt_mat4 *a, const rt_mat4 *b, rt_mat4 *out); /* out = a * b */
void rt_mat4_translate(double x, double y, double z, rt_mat4 *out);
void rt_mat4_scale(double x, double y, double z, rt_mat4 *out);
/* right-handed rotation by deg about axis (normalised first); returns -1 on a zero axis */
int rt_mat4_rotate(double deg, double ax, double ay, double az, rt_mat4 *out);
/* affine inverse (bottom row ignored, taken as 0 0 0 1); returns -1 if singular */
int rt_mat4_inverse_affine(const rt_mat4 *m, rt_mat4 *out);
void rt_mat4_apply_point(const rt_mat4 *m, const double p[3], double out[3]);
void rt_mat4_apply_vector(const rt_mat4 *m, const double v[3], double out[3]);

#endif
