/* Texture, bump, transparency and cutout maps (extensions.md 4 and 8.5).
 *
 * A map that a shape switches on (rt_prim.flags) takes its colour from the
 * material's image (rt_dev_material.*_map, an index into the scene's
 * textures) at the hit's (u, v), else from the material's procedural
 * pattern (rt_dev_material.pattern) at the hit's object-space point, else
 * does nothing. Images are filtered here, bilinearly with wrapping, so every
 * device gives the same result. Included by scene.cl (the cutout test is
 * part of accepting a hit) when the host defines RT_TEXTURE, RT_BUMP,
 * RT_ALPHA or RT_CUTOUT; RT_PATTERN adds the procedural code. */

#if defined(RT_TEXTURE) || defined(RT_BUMP) || defined(RT_ALPHA) || defined(RT_CUTOUT)
#define RT_MAPS 1

#ifdef RT_PATTERN
#include "pattern.cl"
#endif

/* cut-out surfaces one primitive query may skip before giving up (counted
 * in the loop-limit stat); a torus has at most 4 surface crossings */
#ifndef RT_CUT_LOOPS
#define RT_CUT_LOOPS 8
#endif
/* after a cut-out hit at t the search resumes past t * (1 + RT_CUT_ADVANCE) */
#define RT_CUT_ADVANCE R(1e-6)

static RT_INLINE real map_intensity(real3 c) { return (c.x + c.y + c.z) / R(3); }

/* World normal -> object normal for the world-to-object matrix m: the
 * inverse of xf_normal, M^-T n, whose rows are (r1 x r2, r2 x r0, r0 x r1) /
 * det for the rows r of M's 3x3 part (the direction is what matters). */
static RT_INLINE real3 xf_normal_inv(__global const float *m, real3 n)
{
    real3 r0 = (real3)(m[0], m[1], m[2]), r1 = (real3)(m[4], m[5], m[6]), r2 = (real3)(m[8], m[9], m[10]);
    real3 c0 = cross(r1, r2), c1 = cross(r2, r0), c2 = cross(r0, r1);
    real3 v = (real3)(dot(c0, n), dot(c1, n), dot(c2, n));
    return dot(r0, c0) < R(0) ? -v : v;
}

/* (u, v) of a point p and normal n in the primitive's geometry space */
static real2 prim_uv(__global const rt_prim *pr, real3 p, real3 n)
{
    __global const float *g = pr->d;
    switch (pr->type) {
#ifdef RT_HAS_SPHERE
    case RT_PRIM_SPHERE: return sphere_uv(g, pr->flags, p, n);
#endif
#ifdef RT_HAS_TRIANGLE
    case RT_PRIM_TRIANGLE: return triangle_uv(g, pr->flags, p, n);
#endif
#ifdef RT_HAS_BOX
    case RT_PRIM_BOX: return box_uv(g, pr->flags, p, n);
#endif
#ifdef RT_HAS_CYLINDER
    case RT_PRIM_CYLINDER: return cylinder_uv(g, pr->flags, p, n);
#endif
#ifdef RT_HAS_CONE
    case RT_PRIM_CONE: return cone_uv(g, pr->flags, p, n);
#endif
#ifdef RT_HAS_TORUS
    case RT_PRIM_TORUS: return torus_uv(g, pr->flags, p, n);
#endif
    default: return (real2)(R(0), R(0));
    }
}

/* Texel index along one axis of n texels for coordinate c (in texels):
 * floor(c) wrapped into [0, n), *f the fraction c - floor(c). */
static RT_INLINE int tex_wrap(real c, int n, real *f)
{
    if (!isfinite(c)) {
        *f = R(0);
        return 0;
    }
    real fl = floor(c);
    *f = c - fl;
    real m = fl - (real)n * floor(fl / (real)n); /* [0, n) up to rounding */
    if (!(fabs(m) < R(1073741824.0))) return 0;
    int i = (int)m % n;
    return i < 0 ? i + n : i;
}

static RT_INLINE real3 texel_at(const scene_t *S, __global const rt_dev_texture *tx, int x, int y)
{
    __global const float *q = S->texels + 3 * ((size_t)tx->offset + (size_t)y * (size_t)tx->width + (size_t)x);
    return (real3)(q[0], q[1], q[2]);
}

/* The four texels around (u, v) (8.5: x = u W - 0.5, y = v H - 0.5, row 0
 * the top): c[0] = I00 (x0, y0), c[1] = I10 (x0 + 1, y0), c[2] = I01 (x0,
 * y0 + 1), c[3] = I11, indices wrapping; *fx, *fy the bilinear weights. */
static void tex_quad(const scene_t *S, int ti, real2 uv, real3 c[4], real *fx, real *fy)
{
    __global const rt_dev_texture *tx = S->textures + ti;
    int W = tx->width, H = tx->height;
    int x0 = tex_wrap(uv.x * (real)W - R(0.5), W, fx);
    int y0 = tex_wrap(uv.y * (real)H - R(0.5), H, fy);
    int x1 = x0 + 1 == W ? 0 : x0 + 1, y1 = y0 + 1 == H ? 0 : y0 + 1;
    c[0] = texel_at(S, tx, x0, y0);
    c[1] = texel_at(S, tx, x1, y0);
    c[2] = texel_at(S, tx, x0, y1);
    c[3] = texel_at(S, tx, x1, y1);
}

static real3 tex_lookup(const scene_t *S, int ti, real2 uv)
{
    real3 c[4];
    real fx, fy;
    tex_quad(S, ti, uv, c, &fx, &fy);
    return (R(1) - fy) * ((R(1) - fx) * c[0] + fx * c[1]) + fy * ((R(1) - fx) * c[2] + fx * c[3]);
}

/* Where a map is evaluated: the point and normal in the primitive's
 * geometry space (for (u, v); world space for the baked triangles) and in
 * its object space (for patterns and bump frames), and the world-to-object
 * matrix between world and object space (0: the same). */
typedef struct maploc_t {
    real3 pg, ng, po, no;
    __global const float *m;
} maploc_t;

/* Colour of a map with image `tex` (-1: none) at loc: the image at (u, v),
 * else the material's pattern at the object point. False without a source. */
static bool map_color(const scene_t *S, __global const rt_prim *pr, __global const rt_dev_material *mat, int tex,
                      const maploc_t *loc, real3 *c)
{
    if (tex >= 0) {
        *c = tex_lookup(S, tex, prim_uv(pr, loc->pg, loc->ng));
        return true;
    }
#ifdef RT_PATTERN
    if (mat->pattern >= 0) {
        *c = pattern_color(S->patterns + mat->pattern, S->gradients, S->pf_code, loc->po);
        return true;
    }
#endif
    return false;
}

#ifdef RT_CUTOUT
/* Is the hit at geometry-space point p (normal n) of primitive pr cut out
 * (map intensity < 0.5)? Called by prim_hit for RT_PF_CUTOUT primitives. */
static bool map_cut(const scene_t *S, __global const rt_prim *pr, real3 p, real3 n)
{
    __global const rt_dev_material *mat = S->materials + pr->material;
    maploc_t loc;
    loc.pg = loc.po = p;
    loc.ng = loc.no = n;
    loc.m = 0;
    if (pr->type == RT_PRIM_TRIANGLE && pr->pattern_xform >= 0) loc.po = xf_point(S->xforms[pr->pattern_xform].m, p);
    real3 c;
    return map_color(S, pr, mat, mat->cut_map, &loc, &c) && map_intensity(c) < R(0.5);
}
#endif

/* Applies the texture, transparency and (with `bump`) bump maps that the
 * primitive switches on at world point p with unit world geometric normal
 * n: CA and CD are multiplied by the texture colour, kt becomes
 * 1 - (1 - kt) I (clamped to [0, 1]). Returns the (bumped) unit world
 * normal, oriented as n. */
static real3 map_surface(const scene_t *S, __global const rt_prim *pr, __global const rt_dev_material *mat, real3 p,
                         real3 n, bool bump, real3 *CA, real3 *CD, real *kt)
{
    int fl = pr->flags;
    maploc_t loc;
    loc.po = p;
    loc.no = n;
    loc.m = 0;
    int xi = pr->type == RT_PRIM_TRIANGLE ? pr->pattern_xform : pr->xform;
    if (xi >= 0) {
        loc.m = S->xforms[xi].m;
        loc.po = xf_point(loc.m, p);
        loc.no = xf_normal_inv(loc.m, n);
    }
    loc.pg = pr->type == RT_PRIM_TRIANGLE ? p : loc.po;
    loc.ng = pr->type == RT_PRIM_TRIANGLE ? n : loc.no;
    real3 c;
#ifdef RT_TEXTURE
    if ((fl & RT_PF_TEXTURE) && map_color(S, pr, mat, mat->tex_map, &loc, &c)) {
        *CA *= c;
        *CD *= c;
    }
#endif
#ifdef RT_ALPHA
    if ((fl & RT_PF_ALPHA) && map_color(S, pr, mat, mat->alpha_map, &loc, &c))
        *kt = clamp(R(1) - (R(1) - *kt) * map_intensity(c), R(0), R(1));
#endif
#ifdef RT_BUMP
    if (bump && (fl & RT_PF_BUMP) && (S->frame->flags & RT_FRAME_BUMP)) {
        /* 8.5: the frame in object space: U = +z (+y where |N.z| > 0.999),
         * Rt = normalize(U x N), U' = N x Rt */
        real3 N = normalize(loc.no);
        real3 U = fabs(N.z) > R(0.999) ? (real3)(R(0), R(1), R(0)) : (real3)(R(0), R(0), R(1));
        real3 Rt = normalize(cross(U, N)), Up = cross(N, Rt);
        real3 dn = (real3)(R(0), R(0), R(0));
        bool on = false;
        if (mat->bump_map >= 0) {
            real3 q[4];
            real fx, fy;
            tex_quad(S, mat->bump_map, prim_uv(pr, loc.pg, loc.ng), q, &fx, &fy);
            real i00 = map_intensity(q[0]), i10 = map_intensity(q[1]), i01 = map_intensity(q[2]),
                 i11 = map_intensity(q[3]);
            real dx = ((i10 - i00) + (i11 - i01)) * R(0.5), dy = ((i00 - i01) + (i10 - i11)) * R(0.5);
            dn = dx * Rt + dy * Up;
            on = true;
        }
#ifdef RT_PATTERN
        else if (mat->pattern >= 0) {
            __global const rt_dev_pattern *pt = S->patterns + mat->pattern;
            real3 g;
            real e = R(0.05);
            g.x = map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po + (real3)(e, 0, 0))) -
                  map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po - (real3)(e, 0, 0)));
            g.y = map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po + (real3)(0, e, 0))) -
                  map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po - (real3)(0, e, 0)));
            g.z = map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po + (real3)(0, 0, e))) -
                  map_intensity(pattern_color(pt, S->gradients, S->pf_code, loc.po - (real3)(0, 0, e)));
            dn = g.x * Rt + g.y * Up + g.z * cross(Up, Rt);
            on = true;
        }
#endif
        if (on) {
            real3 nb = N + (real)pr->bump * dn;
            if (loc.m) nb = xf_normal(loc.m, nb);
            real len = length(nb);
            if (len > R(0) && isfinite(len)) return nb / len;
        }
    }
#endif
    return n;
}

/* -k colour shadows (8.2): CD * kt of a crossed surface, after its texture
 * and transparency maps. */
static real3 map_shadow_filter(const scene_t *S, int prim, real3 p, real3 n)
{
    __global const rt_prim *pr = S->prims + prim;
    __global const rt_dev_material *mat = S->materials + pr->material;
    real3 CA = (real3)(R(0), R(0), R(0)), CD = ld3(mat->diffuse);
    real kt = (real)mat->ktrans;
    if (pr->flags & (RT_PF_TEXTURE | RT_PF_ALPHA)) map_surface(S, pr, mat, p, n, false, &CA, &CD, &kt);
    return CD * kt;
}

#endif
