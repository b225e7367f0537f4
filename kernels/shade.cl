/* Shading: the manual's formula as extensions.md 8.1 spells it out,
 * shadows as 8.2, and the bounded explicit ray stack of 8.3.
 *
 *   E  = EA + EE + ED + ES + ER + ET
 *   EA = CA * IA,  EE = emissive
 *   ED = CD * (1 - kt) * [ sum_front CH*I*(N.L) + kt * sum_behind CH*I*|N.L| ]
 *   ES = CS * sum_front CH*I*pow(max(0, R.V), shine)
 *   ER = CS * reflected,  ET = CD * kt * transmitted
 */

#ifdef RT_DOUBLE
#define RT_OFF_REL R(1e-12)
#else
#define RT_OFF_REL R(1.0e-5)
#endif

/* Distance a spawned ray's origin moves off the surface: relative to the
 * magnitudes that went into computing the hit point (the ray origin, the
 * distance travelled, the point), so it scales with the scene. */
static RT_INLINE real ray_offset(__constant const rt_frame *F, real3 o, real t, real3 p)
{
    real3 ao = fabs(o), ap = fabs(p);
    real m = fmax(fmax(ao.x, ao.y), ao.z) + t + fmax(fmax(ap.x, ap.y), ap.z);
    return RT_OFF_REL * m + (real)F->eps;
}

static RT_INLINE real3 ld3c(__constant const float *p) { return (real3)(p[0], p[1], p[2]); }

static RT_INLINE real max3(real3 v) { return fmax(fmax(v.x, v.y), v.z); }

/* x^e for x > 0 (the specular and spot exponents): exp2(e log2 x), within
 * a few ulps of pow where the term matters (relative error about
 * |e log2 x| ulps, tiny once x^e is large enough to see). PoCL's pow keeps
 * full precision for every x and e by double-length log and exp: a fifth of
 * the showcase's render time went there; this is 1.17x the whole render. */
static RT_INLINE real pow_pos(real x, real e) { return exp2(e * log2(x)); }

/* Shadow factor CH for a light seen from p (already offset) toward the
 * light point q (point/spot) or along L to infinity (directional). */
static real3 shadow_factor(const scene_t *S, real3 p, real3 L, real dist, stats_t *st)
{
#ifdef RT_COLOR_SHADOWS
    if (!(S->frame->flags & RT_FRAME_COLOR_SHADOWS))
        return scene_occluded(S, p, L, 0, dist, st) ? (real3)(0, 0, 0) : (real3)(1, 1, 1);
    /* CH starts white and picks up CD*kt of every surface crossed (8.2) */
    st->shadow_rays++;
    real3 ch = (real3)(1, 1, 1);
    real tmin = 0;
    for (int k = 0; k < RT_SHADOW_CROSSINGS; k++) {
        hit_t h;
        if (!scene_intersect(S, p, L, tmin, dist, &h, st)) return ch;
#ifdef RT_MAPS
        ch *= map_shadow_filter(S, h.prim, p + h.t * L, h.n); /* CD * kt after texture and transparency maps */
#else
        __global const rt_dev_material *m = S->materials + S->prims[h.prim].material;
        ch *= ld3(m->diffuse) * (real)m->ktrans;
#endif
        if (max3(ch) <= 0) return (real3)(0, 0, 0);
        tmin = h.t + ray_offset(S->frame, p, h.t, p + h.t * L);
    }
    st->loop_limit++;
    return (real3)(0, 0, 0);
#else
    return scene_occluded(S, p, L, 0, dist, st) ? (real3)(0, 0, 0) : (real3)(1, 1, 1);
#endif
}

/* Orthonormal basis around unit w (Duff et al. 2017). */
static RT_INLINE void basis(real3 w, real3 *a, real3 *b)
{
    real s = w.z >= 0 ? R(1) : R(-1);
    real u = R(-1) / (s + w.z), v = w.x * w.y * u;
    *a = (real3)(R(1) + s * w.x * w.x * u, s * v, -s * w.x);
    *b = (real3)(v, s + w.y * w.y * u, -w.y);
}

/* The shadow ray of a light whose visibility from p is one any-hit query
 * (the light's centre, no colour shadows): true, with the ray in *o, *dir
 * and its end *tmax. False for soft and colour shadows (light_visibility).
 * The packet path (render.cl packet_shadows) traces these very rays. */
static RT_INLINE bool shadow_ray_of(const scene_t *S, __global const rt_dev_light *lt, real3 p, real3 N, real ndl,
                                    real3 L, real off, real3 *o, real3 *dir, real *tmax)
{
#ifdef RT_COLOR_SHADOWS
    if (S->frame->flags & RT_FRAME_COLOR_SHADOWS) return false;
#endif
    real3 origin = p + (ndl > 0 ? off : -off) * N;
    *o = origin;
    if (lt->type == RT_DEV_LIGHT_DIR) {
        *dir = L;
        *tmax = RT_INF;
        return true;
    }
#ifdef RT_SOFT_SHADOWS
    if (S->frame->shadow_rays >= 2 && (real)lt->pos[3] > 0) return false;
#endif
    real3 dq = ld3(lt->pos) - origin;
    real len = length(dq);
    *dir = dq / len;
    *tmax = len * (R(1) - RT_OFF_REL);
    return true;
}

/* Mean shadow factor over the light's disk (soft shadows), or the centre. */
static real3 light_visibility(const scene_t *S, __global const rt_dev_light *lt, real3 p, real3 N, real ndl, real3 L,
                              real off, rng_t *rng, stats_t *st)
{
    real3 so, sd;
    real smax;
    if (shadow_ray_of(S, lt, p, N, ndl, L, off, &so, &sd, &smax))
        return scene_occluded(S, so, sd, 0, smax, st) ? (real3)(0, 0, 0) : (real3)(1, 1, 1);
    real3 origin = p + (ndl > 0 ? off : -off) * N;
    if (lt->type == RT_DEV_LIGHT_DIR) return shadow_factor(S, origin, L, RT_INF, st);
    real3 c = ld3(lt->pos);
#ifdef RT_SOFT_SHADOWS
    int n = S->frame->shadow_rays;
    real radius = (real)lt->pos[3];
    if (n >= 2 && radius > 0) {
        real3 a, b;
        basis(L, &a, &b); /* the disk faces the point */
        real3 sum = (real3)(0, 0, 0);
        /* adaptive: this light's points over all the pixel's samples */
        rng_seq_t seq = {0, 0, 0};
        if (S->frame->round > 0) seq = rng_sequence_seeds(rng, 2 + rng->dim);
        for (int k = 0; k < n; k++) {
            real u = rng_next(rng), v = rng_next(rng);
            if (S->frame->flags & RT_FRAME_STRATIFIED) {
                real2 w = S->frame->round > 0 ? rng_sequence_point(&seq, rng->sample * (uint)n + (uint)k)
                                              : rng_stratum(u, v, k, n);
                u = w.x, v = w.y;
            }
            real r = radius * sqrt(u), phi = R(2) * RT_PI * v;
            real3 q = c + r * (cos(phi) * a + sin(phi) * b);
            real3 dq = q - origin;
            real len = length(dq);
            sum += shadow_factor(S, origin, dq / len, len * (R(1) - RT_OFF_REL), st);
        }
        return sum / (real)n;
    }
#endif
    real3 dq = c - origin;
    real len = length(dq);
    return shadow_factor(S, origin, dq / len, len * (R(1) - RT_OFF_REL), st);
}

typedef struct surface_t {
    real3 p;   /* hit point */
    real3 N;   /* unit normal facing the ray */
    real3 Ng;  /* unit geometric normal */
    real off;  /* spawn offset */
    real3 CA, CD, CS;
    real kt, refind;
} surface_t;

/* Light lt at surface sf: its direction *L, intensity *I (attenuated, the
 * spot's falloff) and N.L in *ndl; false when it adds nothing there (so no
 * shadow ray is traced for it). */
static RT_INLINE bool light_at(const surface_t *sf, __global const rt_dev_light *lt, real3 *L, real3 *I, real *ndl)
{
    *I = ld3(lt->color);
    if (lt->type == RT_DEV_LIGHT_DIR) {
        *L = -ld3(lt->dir);
    } else {
        real3 dl = ld3(lt->pos) - sf->p;
        real dist = length(dl);
        if (!(dist > 0)) return false;
        *L = dl / dist;
        real den = (real)lt->atten[0] + dist * ((real)lt->atten[1] + dist * (real)lt->atten[2]);
        if (den > 0) *I /= den;
#ifdef RT_HAS_SPOT_LIGHT
        if (lt->type == RT_DEV_LIGHT_SPOT) {
            real ca = -dot(ld3(lt->dir), *L);
            if (ca < (real)lt->spot[0]) return false;
            real e = (real)lt->spot[1];
            *I *= e == 0 ? R(1) : ca > 0 ? pow_pos(ca, e) : R(0);
        }
#endif
    }
    *ndl = dot(sf->N, *L);
    if (*ndl == 0 || max3(*I) <= 0) return false;
    return !(*ndl < 0 && sf->kt <= 0); /* light behind an opaque surface adds nothing */
}

/* Lights of this many or fewer can have their shadow rays traced ahead
 * (pre[], a bit a light) */
#define RT_PRE_LIGHTS 32

/* EA + EE + ED + ES at a hit. pre (or 0): the shadow rays already traced
 * for this surface (render.cl packet_shadows): light i's visibility is bit
 * i of pre[1] (1: blocked) when bit i of pre[0] is set. */
static real3 shade_local(const scene_t *S, const surface_t *sf, real3 d, __global const rt_dev_material *m,
                         const uint *pre, rng_t *rng, stats_t *st)
{
    __constant const rt_frame *F = S->frame;
    real3 E = sf->CA * ld3c(F->ambient) + ld3(m->emissive);
    real3 front = (real3)(0, 0, 0), back = (real3)(0, 0, 0), spec = (real3)(0, 0, 0);
    real shine = (real)m->shine;
    real3 V = -d;
    real kt = sf->kt;
    for (int i = 0; i < F->nlights; i++) {
        __global const rt_dev_light *lt = S->lights + i;
        real3 L, I;
        real ndl;
        if (!light_at(sf, lt, &L, &I, &ndl)) continue;
        real3 ch;
        if (pre && i < RT_PRE_LIGHTS && ((pre[0] >> i) & 1))
            ch = ((pre[1] >> i) & 1) ? (real3)(0, 0, 0) : (real3)(1, 1, 1);
        else
            ch = light_visibility(S, lt, sf->p, sf->N, ndl, L, sf->off, rng, st);
        if (ndl > 0) {
            real3 ci = ch * I;
            front += ci * ndl;
            real3 Rr = R(2) * ndl * sf->N - L;
            real rv = dot(Rr, V);
            spec += ci * (shine == 0 ? R(1) : (rv > 0 ? pow_pos(rv, shine) : R(0)));
        } else {
            back += ch * I * (-ndl);
        }
    }
    return E + sf->CD * (R(1) - kt) * (front + kt * back) + sf->CS * spec;
}

/* The surface at hit h of ray o + t d, maps applied; its material in *mp. */
static RT_INLINE void surface_make(const scene_t *S, real3 o, real3 d, const hit_t *h, surface_t *sf,
                                   __global const rt_dev_material **mp)
{
    __global const rt_prim *pr = S->prims + h->prim;
    __global const rt_dev_material *m = S->materials + pr->material;
    sf->p = o + h->t * d;
    sf->Ng = h->n;
    sf->N = dot(h->n, d) > 0 ? -h->n : h->n;
    sf->off = ray_offset(S->frame, o, h->t, sf->p);
    sf->CA = ld3(m->ambient);
    sf->CD = ld3(m->diffuse);
    sf->CS = ld3(m->specular);
    sf->kt = (real)m->ktrans;
    sf->refind = (real)m->refind;
#ifdef RT_MAPS
    if (pr->flags & (RT_PF_TEXTURE | RT_PF_BUMP | RT_PF_ALPHA)) {
        real3 nb = map_surface(S, pr, m, sf->p, h->n, true, &sf->CA, &sf->CD, &sf->kt);
        sf->N = dot(h->n, d) > 0 ? -nb : nb;
    }
#endif
    *mp = m;
}

typedef struct pending_t {
    real3 o, d, w;
    int depth;
} pending_t;

/* Radiance along a camera ray, following reflected and transmitted rays on
 * an explicit stack (depth-first: at most RT_RAY_STACK + 1 entries). first:
 * the camera ray's nearest hit when it is already known (a packet traced it,
 * render.cl), else 0; first_sf: its surface when that is made already, and
 * pre its shadow rays traced (shade_local), else 0. */
static real3 trace(const scene_t *S, real3 o0, real3 d0, const hit_t *first, const surface_t *first_sf,
                   const uint *pre, rng_t *rng, stats_t *st)
{
    __constant const rt_frame *F = S->frame;
    pending_t stack[RT_RAY_STACK + 1];
    int sp = 0;
    stack[sp].o = o0;
    stack[sp].d = d0;
    stack[sp].w = (real3)(1, 1, 1);
    stack[sp].depth = 0;
    sp++;
    real3 color = (real3)(0, 0, 0);
    while (sp > 0) {
        pending_t r = stack[--sp];
        hit_t h;
        bool found;
        const surface_t *known = 0;
        const uint *pre_here = 0;
        if (first) {
            h = *first;
            found = h.prim >= 0;
            first = 0;
            known = first_sf, pre_here = pre;
        } else {
            found = scene_intersect(S, r.o, r.d, 0, RT_INF, &h, st);
        }
        if (!found) {
            color += r.w * ld3c(F->background);
            continue;
        }
        surface_t sf;
        __global const rt_dev_material *m;
        if (known) {
            sf = *known;
            m = S->materials + S->prims[h.prim].material;
        } else {
            surface_make(S, r.o, r.d, &h, &sf, &m);
        }
        color += r.w * shade_local(S, &sf, r.d, m, pre_here, rng, st);
#if RT_RAY_STACK > 0
        if (r.depth >= F->depth) continue;
        real limit = (real)F->contribution;
        real3 wr = r.w * sf.CS;
        real mr = max3(wr);
        if (mr > 0 && mr >= limit) {
            if (sp < RT_RAY_STACK + 1) {
                real3 dr = r.d - R(2) * dot(r.d, sf.N) * sf.N;
                stack[sp].o = sf.p + sf.off * sf.N;
                stack[sp].d = dr;
                stack[sp].w = wr;
                stack[sp].depth = r.depth + 1;
                sp++;
            } else {
                st->overflow++;
            }
        }
#ifdef RT_HAS_TRANSMIT
        real3 wt = r.w * sf.CD * sf.kt;
        real mt = max3(wt);
        if (mt > 0 && mt >= limit) {
            /* entering when d . Ng < 0; outside is always index 1 */
            real eta = dot(r.d, sf.Ng) < 0 ? R(1) / sf.refind : sf.refind;
            real c1 = -dot(r.d, sf.N);
            real k = R(1) - eta * eta * (R(1) - c1 * c1);
            if (k >= 0) { /* else total internal reflection: no ET */
                if (sp < RT_RAY_STACK + 1) {
                    real3 dt = normalize(eta * r.d + (eta * c1 - sqrt(k)) * sf.N);
                    stack[sp].o = sf.p - sf.off * sf.N;
                    stack[sp].d = dt;
                    stack[sp].w = wt;
                    stack[sp].depth = r.depth + 1;
                    sp++;
                } else {
                    st->overflow++;
                }
            }
        }
#endif
#endif
    }
    return color;
}
