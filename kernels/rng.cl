/* Counter-based random numbers: a value depends only on (seed, pixel,
 * sample, dimension), never on tiling, local size or thread timing.
 * The hash is Chris Wellons' "lowbias32" integer finaliser, chained. */

static RT_INLINE uint rng_mix(uint x)
{
    x ^= x >> 16;
    x *= 0x7feb352dU;
    x ^= x >> 15;
    x *= 0x846ca68bU;
    x ^= x >> 16;
    return x;
}

typedef struct rng_t {
    uint key;    /* hash of seed, pixel and sample */
    uint dim;    /* next dimension */
    uint sample; /* the camera sample index it was made for (camera.cl: lens stratum) */
} rng_t;

static RT_INLINE rng_t rng_make(uint seed, uint pixel, uint sample)
{
    rng_t r;
    r.key = rng_mix(rng_mix(rng_mix(seed ^ 0x9e3779b9U) ^ pixel) ^ sample);
    r.dim = 0;
    r.sample = sample;
    return r;
}

/* Uniform in [0, 1): 24 random bits. */
static RT_INLINE real rng_next(rng_t *r)
{
    uint h = rng_mix(r->key ^ rng_mix(r->dim++ + 0x632be5abU));
    return (real)(h >> 8) * R(5.9604644775390625e-8);
}

/* Sample k of n (k in [0, n)), stratified: one uniform point (u, v) in each
 * cell of an n-cell grid of gx x gy cells, gy the largest divisor of n not
 * above sqrt(n) (a square grid when n is a square; strips when n is prime).
 * Every sample is uniform on [0,1)^2 on its own, so the mean over the n
 * samples is unbiased for every n. */
static RT_INLINE real2 rng_stratum(real u, real v, int k, int n)
{
    int gy = max(1, (int)sqrt((float)n));
    while (n % gy) gy--;
    int gx = n / gy, c = k % n;
    return (real2)(((real)(c % gx) + u) / (real)gx, ((real)(c / gx) + v) / (real)gy);
}
