/* Procedural patterns on the host, the same algorithm as kernels/pattern.cl
 * (in double): Perlin's improved noise in 1 to 4 dimensions, clamped to
 * [-1, 1]; the manual's octave sum through a summation function; gradient
 * lookup. Used by tests (through librt) to check the kernels. */
#ifndef RT_NOISE_H
#define RT_NOISE_H

#include "scene/scene.h"

double rt_noise1(double x);
double rt_noise2(double x, double y);
double rt_noise3(double x, double y, double z);
double rt_noise4(double x, double y, double z, double w);

/* The pattern value at object point p (extensions.md 3): q = scale * p +
 * (offset, offset, offset), sum over octaves i of persistence^i *
 * f(noise3(2^i q)) divided by the sum of the amplitudes (0 if that is 0);
 * f is the -pf expression `expr` (NULL or "" = identity). */
double rt_pattern_value(int octaves, double persistence, double scale, double offset, const char *expr,
                        const double p[3]);

/* Colour of gradient keys (sorted by t) at t (extensions.md 2, 8.5);
 * black for no keys. */
void rt_gradient_eval(const rt_grad_key *keys, int nkeys, double t, double rgb[3]);

#endif
