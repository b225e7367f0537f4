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
    uint pixel;  /* hash of seed and pixel (rng_sequence) */
} rng_t;

static RT_INLINE rng_t rng_make(uint seed, uint pixel, uint sample)
{
    rng_t r;
    r.pixel = rng_mix(rng_mix(seed ^ 0x9e3779b9U) ^ pixel);
    r.key = rng_mix(r.pixel ^ sample);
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

static RT_INLINE uint rng_reverse(uint x)
{
    x = (x << 16) | (x >> 16);
    x = ((x & 0x00ff00ffU) << 8) | ((x >> 8) & 0x00ff00ffU);
    x = ((x & 0x0f0f0f0fU) << 4) | ((x >> 4) & 0x0f0f0f0fU);
    x = ((x & 0x33333333U) << 2) | ((x >> 2) & 0x33333333U);
    return ((x & 0x55555555U) << 1) | ((x >> 1) & 0x55555555U);
}

/* A hashed Owen scramble of a base-2 fraction (bit 31 its first digit):
 * each digit is flipped by a hash of the digits before it (the Laine-Karras
 * permutation on the reversed bits, as in Burley, "Practical Hash-based
 * Owen Scrambling", JCGT 2020). It maps every elementary interval onto one. */
static RT_INLINE uint rng_owen(uint x, uint seed)
{
    x = rng_reverse(x);
    x += seed;
    x ^= x * 0x6c50b47cU;
    x ^= x * 0xb82f1e52U;
    x ^= x * 0xc7afe638U;
    x ^= x * 0x8d22f6e6U;
    return rng_reverse(x);
}

/* Point k of the pixel's stream `stream` of a scrambled (0,2)-sequence (the
 * first two Sobol' dimensions), in [0,1)^2: the index shuffled by an Owen
 * scramble (which keeps every aligned block of 2^m indices an aligned
 * block), each coordinate Owen-scrambled. Every aligned block of 2^m points,
 * and so every prefix of 2^m, has one point in each cell of every 2^m-cell
 * grid of 2^a x 2^b cells: adaptive rounds of 4 stay stratified together
 * as a whole -j grid is. Each point is uniform on its own (unbiased). */
static RT_INLINE real2 rng_sequence(const rng_t *r, uint stream, uint k)
{
    uint seed = rng_mix(r->pixel ^ rng_mix(stream + 0x2545f491U));
    uint i = rng_owen(k, seed), y = 0;
    uint x = rng_reverse(i);
    for (uint v = 1U << 31; i; i >>= 1, v ^= v >> 1)
        if (i & 1U) y ^= v;
    x = rng_owen(x, rng_mix(seed ^ 0x68e31da4U));
    y = rng_owen(y, rng_mix(seed ^ 0xb5297a4dU));
    return (real2)((real)(x >> 8) * R(5.9604644775390625e-8), (real)(y >> 8) * R(5.9604644775390625e-8));
}
