/* libFuzzer harness: the image readers (rt_image_decode: BMP, PPM P3/P6,
 * PNG, by magic bytes), as used for texture, bump, transparency and cutout
 * maps.
 *
 * Oracles beyond the sanitizers: a failed decode says why; a decoded image
 * has at most the default texel budget (RT_DEFAULT_MAX_TEXELS: a bomb
 * declaring more is refused from its header, as maps are) and values in [0, 1]; a small decoded image written by
 * rt's own 8-bit encoders (BMP, PPM, PNG) decodes to the very same values
 * (they are k/255 already), which checks the writers against the readers.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "image/image.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    rt_image img;
    char err[512], warn[512];
    if (rt_image_decode(data, size, &img, err, sizeof err, warn, sizeof warn) != 0) {
        if (!err[0] || img.rgb) {
            fprintf(stderr, "fuzz_image: failed decode without a message or with pixels\n");
            abort();
        }
        return 0;
    }
    if (img.width <= 0 || img.height <= 0 || !img.rgb ||
        (uint64_t)img.width * (uint64_t)img.height > RT_DEFAULT_MAX_TEXELS) {
        fprintf(stderr, "fuzz_image: bad decoded size %dx%d\n", img.width, img.height);
        abort();
    }
    size_t n = (size_t)img.width * (size_t)img.height * 3;
    for (size_t i = 0; i < n; i++)
        if (!(img.rgb[i] >= 0.0f && img.rgb[i] <= 1.0f)) {
            fprintf(stderr, "fuzz_image: value %zu = %g outside [0, 1]\n", i, (double)img.rgb[i]);
            abort();
        }
    if (n <= 3 * 4096) {
        /* values that are exactly k/255 survive an 8-bit round trip */
        int exact = 1;
        for (size_t i = 0; i < n && exact; i++) exact = rt_to_8bit(img.rgb[i]) / 255.0f == img.rgb[i];
        static const rt_image_format fmts[] = {RT_FMT_BMP, RT_FMT_PPM, RT_FMT_PNG};
        for (int k = 0; k < 3; k++) {
            unsigned char *enc = NULL;
            size_t len = 0;
            if (rt_image_encode(fmts[k], img.width, img.height, img.rgb, &enc, &len, err, sizeof err) != 0) {
                fprintf(stderr, "fuzz_image: encode %d failed: %s\n", k, err);
                abort();
            }
            rt_image back;
            if (rt_image_decode(enc, len, &back, err, sizeof err, warn, sizeof warn) != 0) {
                fprintf(stderr, "fuzz_image: own %d-encoded image does not decode: %s\n", k, err);
                abort();
            }
            if (back.width != img.width || back.height != img.height ||
                (exact && memcmp(back.rgb, img.rgb, n * sizeof(float)) != 0)) {
                fprintf(stderr, "fuzz_image: round trip %d changed the image\n", k);
                abort();
            }
            rt_image_free(&back);
            free(enc);
        }
    }
    rt_image_free(&img);
    return 0;
}
