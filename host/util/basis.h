/* The camera frame: one orthonormal basis from a viewing direction and an
 * up vector, computed the same way wherever a camera is set (the parser's
 * #camera, rt_session_set_camera, the view's drags), so each gives the
 * same pixels for the same camera. */
#ifndef RT_BASIS_H
#define RT_BASIS_H

enum { RT_BASIS_OK = 0, RT_BASIS_DIR_ZERO, RT_BASIS_UP_ZERO, RT_BASIS_PARALLEL };

/* fdir = dir / |dir|, fright = fdir x up' normalised (up' = up / |up|),
 * fup = fright x fdir. Returns RT_BASIS_OK, or why there is no frame (a
 * zero or non-finite vector, or up parallel to dir); the outputs are then
 * unspecified. */
/* v = v / |v|; -1 (v unchanged) if |v| is zero or not finite. */
int rt_normalize3(double v[3]);
int rt_camera_basis(const double dir[3], const double up[3], double fdir[3], double fright[3], double fup[3]);

#endif
