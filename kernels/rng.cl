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

/* The Laine-Karras permutation of Burley's hashed Owen scrambling, on a
 * base-2 fraction with its first digit in bit 0 (the bits reversed): each
 * digit flipped by a hash of the digits before it. */
static RT_INLINE uint rng_lk(uint x, uint seed)
{
    x += seed;
    x ^= x * 0x6c50b47cU;
    x ^= x * 0xb82f1e52U;
    x ^= x * 0xc7afe638U;
    x ^= x * 0x8d22f6e6U;
    return x;
}

/* A hashed Owen scramble of a base-2 fraction (bit 31 its first digit):
 * each digit is flipped by a hash of the digits before it (the Laine-Karras
 * permutation on the reversed bits, as in Burley, "Practical Hash-based
 * Owen Scrambling", JCGT 2020). It maps every elementary interval onto one. */
static RT_INLINE uint rng_owen(uint x, uint seed) { return rng_reverse(rng_lk(rng_reverse(x), seed)); }

/* The scrambles of one stream of a pixel's (0,2)-sequence (rng_sequence):
 * the index's and each coordinate's. A loop over one stream's points
 * (a light's disk points) makes them once. */
typedef struct rng_seq_t {
    uint index, x, y;
} rng_seq_t;

static RT_INLINE rng_seq_t rng_sequence_seeds(const rng_t *r, uint stream)
{
    rng_seq_t q;
    q.index = rng_mix(r->pixel ^ rng_mix(stream + 0x2545f491U));
    q.x = rng_mix(q.index ^ 0x68e31da4U);
    q.y = rng_mix(q.index ^ 0xb5297a4dU);
    return q;
}

/* Point k of a scrambled (0,2)-sequence (the first two Sobol' dimensions),
 * in [0,1)^2: the index shuffled by an Owen scramble (which keeps every
 * aligned block of 2^m indices an aligned block), each coordinate
 * Owen-scrambled. Every aligned block of 2^m points, and so every prefix of
 * 2^m, has one point in each cell of every 2^m-cell grid of 2^a x 2^b
 * cells: adaptive rounds of 4 stay stratified together as a whole -j grid
 * is. Each point is uniform on its own (unbiased).
 * The first coordinate is the index's bits reversed (the van der Corput
 * radical inverse). The second is the Pascal matrix mod 2 times them: its
 * digit m (bit 31 - m) is the parity of the index bits j with m a bit
 * subset of j (Lucas), which five shift-and-mask steps (a superset sum over
 * the 5-bit positions) give for all m at once, without a loop over the
 * index's 32 bits. Both are Owen-scrambled on the reversed bits, so the
 * reversal that makes each coordinate a fraction and the scramble's first
 * reversal cancel. */
static RT_INLINE real2 rng_sequence_point(const rng_seq_t *q, uint k)
{
    uint i = rng_owen(k, q->index), a = i;
    a ^= (a >> 1) & 0x55555555U;
    a ^= (a >> 2) & 0x33333333U;
    a ^= (a >> 4) & 0x0f0f0f0fU;
    a ^= (a >> 8) & 0x00ff00ffU;
    a ^= (a >> 16) & 0x0000ffffU;
    uint x = rng_reverse(rng_lk(i, q->x)), y = rng_reverse(rng_lk(a, q->y));
    return (real2)((real)(x >> 8) * R(5.9604644775390625e-8), (real)(y >> 8) * R(5.9604644775390625e-8));
}

/* Point k of the pixel's stream `stream` (rng_sequence_point). */
static RT_INLINE real2 rng_sequence(const rng_t *r, uint stream, uint k)
{
    rng_seq_t q = rng_sequence_seeds(r, stream);
    return rng_sequence_point(&q, k);
}
