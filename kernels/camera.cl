/* Camera rays: pinhole with the pixel mapping of ray-format.md section 9,
 * jittered sub-pixel positions (-j), the thin lens of #focal_blur and the
 * equidistant fisheye of extensions.md 8.4. */

/* Sub-pixel position in [0,1)^2 of sample s of n: stratified over an
 * n-cell grid (rng_stratum), or in adaptive rounds over all the pixel's
 * samples so far (rng_sequence), or uniform random. */
static RT_INLINE real2 camera_subpixel(__constant const rt_frame *F, int s, int n, rng_t *rng)
{
#ifdef RT_JITTER
    if (n >= 2) {
        real a = rng_next(rng), b = rng_next(rng);
        if ((F->flags & RT_FRAME_STRATIFIED) && F->round > 0) return rng_sequence(rng, 0, rng->sample);
        if (F->flags & RT_FRAME_STRATIFIED) return rng_stratum(a, b, s, n);
        return (real2)(a, b);
    }
#endif
    return (real2)(R(0.5), R(0.5));
}

/* Ray through image point (px, py) in pixels from the top-left corner.
 * Returns 0 when the point is outside the fisheye image circle. */
static RT_INLINE int camera_ray(__constant const rt_frame *F, real px, real py, rng_t *rng, real3 *o, real3 *d)
{
    real3 eye = (real3)(F->eye[0], F->eye[1], F->eye[2]);
    real3 fwd = (real3)(F->dir[0], F->dir[1], F->dir[2]);
    real3 right = (real3)(F->right[0], F->right[1], F->right[2]);
    real3 up = (real3)(F->up[0], F->up[1], F->up[2]);
    real x = px - R(0.5) * (real)F->width;  /* right of the centre */
    real y = R(0.5) * (real)F->height - py; /* above the centre */
    real3 dir;
#ifdef RT_FISHEYE
    if (F->fisheye > 0) {
        real rad = R(0.5) * (real)min(F->width, F->height);
        real r = hypot(x, y);
        if (r > rad) return 0;
        real theta = (r / rad) * (real)F->fisheye;
        real phi = atan2(y, x);
        dir = cos(theta) * fwd + sin(theta) * (cos(phi) * right + sin(phi) * up);
    } else
#endif
        dir = normalize((real)F->dist * fwd + y * up + x * right);
    *o = eye;
#ifdef RT_DOF
    if (F->aperture > 0) {
        real u = rng_next(rng), v = rng_next(rng);
        /* lens sample f = s / nj of nf (render.cl: s = f * nj + j), stratified
         * like the sub-pixel position: every (f, j) pair is one sample */
        int nf = max(1, F->blur_rays), nj = max(1, F->jitter);
        if ((F->flags & RT_FRAME_STRATIFIED) && nf >= 2) {
            real2 w = F->round > 0 ? rng_sequence(rng, 1, rng->sample)
                                   : rng_stratum(u, v, (int)(rng->sample / (uint)nj) % nf, nf);
            u = w.x, v = w.y;
        }
        /* aim at the point where the undisplaced ray meets the focal plane;
         * a fisheye ray at >= 90 degrees never meets it and stays a pinhole ray */
        real c = dot(dir, fwd);
        if (c > 0) {
            real3 focal = eye + dir * ((real)F->focus / c);
            real rr = (real)F->aperture * sqrt(u), a = R(2.0) * RT_PI * v;
            *o = eye + rr * (cos(a) * right + sin(a) * up);
            dir = normalize(focal - *o);
        }
    }
#endif
    *d = dir;
    return 1;
}
