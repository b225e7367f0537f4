/* Image files: writers (BMP, PPM, PNG, PFM) and readers (BMP, PPM, PNG).
 *
 * In memory an image is float RGB, row 0 the top of the picture, holding
 * linear radiance E (unclamped). 8-bit formats store round(clamp(E,0,1)*255)
 * with no gamma (extensions.md 8.6); PFM stores E as is.
 */
#ifndef RT_IMAGE_H
#define RT_IMAGE_H

#include <stddef.h>
#include <stdint.h>

typedef struct rt_image {
    int width, height;
    float *rgb; /* width*height*3, row 0 = top of the picture, linear 0..1 */
} rt_image;

typedef enum rt_image_format {
    RT_FMT_UNKNOWN = -1,
    RT_FMT_BMP = 0,
    RT_FMT_PPM,
    RT_FMT_PNG,
    RT_FMT_PFM
} rt_image_format;

/* By the destination's extension (case-insensitive): .bmp .ppm .png .pfm */
rt_image_format rt_image_format_from_path(const char *path);

/* round(clamp(v, 0, 1) * 255); NaN gives 0 */
uint8_t rt_to_8bit(float v);

/* Write w x h float RGB (row 0 on top) to `path` in the format of its
 * extension. The data go to a temporary file in the same directory, which is
 * renamed over `path` only when complete, so a failure never leaves a partial
 * or clobbered destination. A symbolic link is followed: its target is
 * replaced (the temporary file beside the target) and the link stays. Returns 0, or -1 with a message in err. */
int rt_image_write(const char *path, int w, int h, const float *rgb, char *err, size_t errlen);

/* Encode to memory (for tests and Python): *out is malloc'ed. */
int rt_image_encode(rt_image_format fmt, int w, int h, const float *rgb, unsigned char **out,
                    size_t *outlen, char *err, size_t errlen);

/* The texels (pixels) a map may decode unless told otherwise: 4096 x 4096,
 * 192 MiB as float RGB. An image declaring more is refused from its header. */
#define RT_DEFAULT_MAX_TEXELS ((uint64_t)1 << 24)

/* Read BMP (24-bit; 8-bit paletted: grey, or the red channel of a colour
 * palette with a warning in `warn` if non-NULL), PPM (P3, P6) or PNG, by content
 * (magic bytes). Values are scaled to 0..1, row 0 the top of the picture.
 * Returns 0, or -1 with a message in err. */
int rt_image_read(const char *path, rt_image *out, char *err, size_t errlen, char *warn,
                  size_t warnlen);
int rt_image_decode(const unsigned char *data, size_t len, rt_image *out, char *err, size_t errlen,
                    char *warn, size_t warnlen);
/* The two above read at most RT_DEFAULT_MAX_TEXELS texels; these take the
 * budget (0: the default) and return -2 (a message in err, nothing decoded)
 * for an image whose header declares more. rt_image_read_file opens without
 * blocking, refuses what is not a regular file, reads the header first and
 * then only the bytes the format needs; id (may be NULL) gets the file's
 * device and inode once it is open, even when decoding then fails. */
int rt_image_decode_budget(const unsigned char *data, size_t len, uint64_t max_texels, rt_image *out, char *err,
                           size_t errlen, char *warn, size_t warnlen);
int rt_image_read_file(const char *path, uint64_t max_texels, rt_image *out, unsigned long long id[2], char *err,
                       size_t errlen, char *warn, size_t warnlen);
/* rt_image_read_file, or with mem non-NULL the file's memlen bytes given in
 * memory (path names it in messages): the same header-first reading, the
 * same size limit and texel budget. raw (may be NULL) gets the bytes read,
 * which the caller frees, whenever they were read (a decoding error too);
 * decoding them again gives the same result. */
int rt_image_load(const char *path, const unsigned char *mem, size_t memlen, uint64_t max_texels, rt_image *out,
                  unsigned long long id[2], unsigned char **raw, size_t *rawlen, char *err, size_t errlen, char *warn,
                  size_t warnlen);
void rt_image_free(rt_image *img);

#endif
