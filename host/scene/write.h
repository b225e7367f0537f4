/* Save RayFile: the scene model back to a RAY file.
 *
 * The output is always FALL2002 (extensions.md 8.7): every group transform is
 * written as its 16-number matrix, so FALL2005 #translate/#rotate/#scale
 * lists come out composed. Includes stay #rayfile_include lines (pointing at
 * the included file by absolute path, so the result loads from any
 * directory), macros stay macros, and CSG, gradients, focal blur, maps and
 * every flag are kept. Map paths are made absolute the same way.
 *
 * Each number is printed with the fewest significant digits (15 to 17) that
 * read back to the very same double, so loading the file gives the same
 * flattened scene as the original.
 */
#ifndef RT_SCENE_WRITE_H
#define RT_SCENE_WRITE_H

#include <stddef.h>
#include <stdio.h>

#include "scene/scene.h"

/* Writes `s` with camera `cam` (NULL: the scene's own) to `out`.
 * Returns 0, or -1 with a message in err (a write error). */
int rt_scene_write(const rt_scene *s, const rt_camera *cam, FILE *out, char *err, size_t n);

/* Same, to a file; it is written next to `path` and renamed over it only when
 * complete. Returns 0 or -1 with a message. */
int rt_scene_write_file(const rt_scene *s, const rt_camera *cam, const char *path, char *err, size_t n);

#endif
