/* Image readers: BMP, PPM (P3, P6) and PNG, recognised by their magic bytes.
 *
 * Input is untrusted: every size and offset is checked against the buffer
 * before it is used, in 64-bit arithmetic on values that are at most 32 bits
 * wide, so nothing overflows; image sides are limited to 65536 and the pixel
 * count to 2^28; and the pixel data must be present before the float image is
 * allocated, so a small file cannot ask for a huge allocation.
 */
#define _XOPEN_SOURCE 700 /* fstat, O_CLOEXEC */

#include "image/image.h"
#include "image/limits.h"

#include <errno.h>
#include <fcntl.h>
#include <png.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_FILE_BYTES ((uint64_t)1 << 32)


typedef unsigned long long ull; /* for printing sizes */

static int check_size(const char *format, int64_t w, int64_t h, char *err, size_t errlen)
{
    if (w <= 0 || h <= 0) {
        set_msg(err, errlen, "bad %s image size %lldx%lld", format, (long long)w, (long long)h);
        return -1;
    }
    if (w > MAX_SIDE || h > MAX_SIDE || (uint64_t)w * (uint64_t)h > MAX_PIXELS) {
        set_msg(err, errlen,
                "%s image size %lldx%lld is too large (at most %d per side and 2^28 pixels)",
                format, (long long)w, (long long)h, MAX_SIDE);
        return -1;
    }
    return 0;
}

/* The texel budget (rt_image_decode_budget): checked from the header, before
 * anything is decoded or allocated. Returns 0, or -2 with a message. */
static int check_budget(const char *format, int64_t w, int64_t h, uint64_t max_texels, char *err, size_t errlen)
{
    uint64_t texels = (uint64_t)w * (uint64_t)h;
    if (texels <= max_texels) return 0;
    set_msg(err, errlen, "%s image %lldx%lld has %llu texels, over the limit of %llu texels", format, (long long)w,
            (long long)h, (ull)texels, (ull)max_texels);
    return -2;
}

/* Sizes must have passed check_size. */
static int alloc_image(rt_image *out, int w, int h, char *err, size_t errlen)
{
    out->rgb = calloc((size_t)w * (size_t)h * 3, sizeof *out->rgb);
    if (!out->rgb) {
        set_msg(err, errlen, "out of memory for a %dx%d image", w, h);
        return -1;
    }
    out->width = w;
    out->height = h;
    return 0;
}

static float *pixel_at(rt_image *img, int64_t x, int64_t y)
{
    return img->rgb + ((size_t)y * (size_t)img->width + (size_t)x) * 3;
}

static void set_pixel(rt_image *img, int64_t x, int64_t y, float r, float g, float b)
{
    float *p = pixel_at(img, x, y);
    p[0] = r;
    p[1] = g;
    p[2] = b;
}

/* ---- BMP ----------------------------------------------------------------- */

enum {
    BMP_FILE_HEADER = 14,
    BMP_INFO_HEADER = 40, /* BITMAPINFOHEADER; V2..V5 headers extend it */
    BMP_MASKS_AT = BMP_FILE_HEADER + BMP_INFO_HEADER, /* BI_BITFIELDS masks */
    BI_RGB = 0,
    BI_RLE8 = 1,
    BI_RLE4 = 2,
    BI_BITFIELDS = 3,
    BI_JPEG = 4,
    BI_PNG = 5,
    BI_ALPHABITFIELDS = 6
};

static uint32_t get_u16le(const unsigned char *p) { return (uint32_t)p[0] | (uint32_t)p[1] << 8; }

static uint32_t get_u32le(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static int64_t get_s32le(const unsigned char *p)
{
    uint32_t u = get_u32le(p);
    return (u & 0x80000000u) ? (int64_t)u - ((int64_t)1 << 32) : (int64_t)u;
}

typedef struct bmp_layout {
    int64_t width, height; /* height > 0; top_down says which way the rows go */
    int top_down;
    uint32_t bits, compression;
    uint64_t header_end; /* file header + DIB header */
    uint64_t pixel_offset, stride;
    uint32_t masks[3]; /* 16 and 32 bits: red, green, blue */
    float palette[256][3];
} bmp_layout;

static const char *bmp_compression_name(uint32_t c)
{
    switch (c) {
    case BI_RLE8: return "RLE8";
    case BI_RLE4: return "RLE4";
    case BI_JPEG: return "JPEG";
    case BI_PNG: return "PNG";
    default: return "unknown";
    }
}

static int bmp_read_header(const unsigned char *d, size_t len, bmp_layout *bmp, char *err,
                           size_t errlen)
{
    if (len < BMP_FILE_HEADER + 4) {
        set_msg(err, errlen, "truncated BMP: %zu bytes, too short for a header", len);
        return -1;
    }
    uint32_t header_size = get_u32le(d + 14);
    if (header_size < BMP_INFO_HEADER) {
        set_msg(err, errlen, "unsupported BMP header of %u bytes (OS/2 BMP?)", header_size);
        return -1;
    }
    bmp->header_end = (uint64_t)BMP_FILE_HEADER + header_size;
    if (bmp->header_end > len) {
        set_msg(err, errlen, "truncated BMP: header ends at byte %llu of %zu",
                (ull)bmp->header_end, len);
        return -1;
    }
    bmp->pixel_offset = get_u32le(d + 10);
    bmp->width = get_s32le(d + 18);
    int64_t height = get_s32le(d + 22);
    bmp->top_down = height < 0;
    bmp->height = height < 0 ? -height : height;
    bmp->bits = get_u16le(d + 28);
    bmp->compression = get_u32le(d + 30);
    return check_size("BMP", bmp->width, bmp->height, err, errlen);
}

static int bmp_check_encoding(const bmp_layout *bmp, char *err, size_t errlen)
{
    uint32_t bits = bmp->bits, c = bmp->compression;
    if (bits != 1 && bits != 4 && bits != 8 && bits != 16 && bits != 24 && bits != 32) {
        set_msg(err, errlen, "unsupported BMP bit depth %u (use 24-bit, 32-bit or 8-bit)", bits);
        return -1;
    }
    int masked = c == BI_BITFIELDS || c == BI_ALPHABITFIELDS;
    if (c == BI_RGB || (masked && (bits == 16 || bits == 32))) return 0;
    if (masked)
        set_msg(err, errlen, "bad BMP: bit fields with %u bits per pixel", bits);
    else
        set_msg(err, errlen, "unsupported BMP compression %u (%s): only uncompressed BMPs are read",
                c, bmp_compression_name(c));
    return -1;
}

static int bmp_read_masks(const unsigned char *d, size_t len, bmp_layout *bmp, char *err,
                          size_t errlen)
{
    if (bmp->compression == BI_RGB) {
        static const uint32_t masks16[3] = {0x7c00, 0x03e0, 0x001f};
        static const uint32_t masks32[3] = {0xff0000, 0x00ff00, 0x0000ff};
        memcpy(bmp->masks, bmp->bits == 16 ? masks16 : masks32, sizeof bmp->masks);
        return 0;
    }
    /* in a 40-byte header the masks follow it; in larger ones they are part of it */
    uint64_t end = BMP_MASKS_AT + (bmp->compression == BI_ALPHABITFIELDS ? 16 : 12);
    if (end > len) {
        set_msg(err, errlen, "truncated BMP: colour masks end at byte %llu of %zu", (ull)end, len);
        return -1;
    }
    if (bmp->header_end == BMP_MASKS_AT) bmp->header_end = end;
    for (int c = 0; c < 3; c++) bmp->masks[c] = get_u32le(d + BMP_MASKS_AT + 4 * c);
    return 0;
}

static int palette_is_grey(const unsigned char *entries, uint32_t count)
{
    for (uint32_t i = 0; i < count; i++) {
        const unsigned char *e = entries + 4 * i; /* B G R reserved */
        if (e[0] != e[1] || e[1] != e[2]) return 0;
    }
    return 1;
}

/* A colour palette is read as grey from its red channel, with a warning. */
static int bmp_read_palette(const unsigned char *d, size_t len, bmp_layout *bmp, char *err,
                            size_t errlen, char *warn, size_t warnlen)
{
    uint32_t max_colours = 1u << bmp->bits;
    uint32_t used = get_u32le(d + 46);
    uint32_t count = (used == 0 || used > max_colours) ? max_colours : used;
    /* some writers store fewer entries than the bit depth allows and say nothing */
    if (used == 0 && bmp->pixel_offset >= bmp->header_end &&
        (bmp->pixel_offset - bmp->header_end) / 4 < count)
        count = (uint32_t)((bmp->pixel_offset - bmp->header_end) / 4);
    uint64_t end = bmp->header_end + 4 * (uint64_t)count;
    if (end > len) {
        set_msg(err, errlen, "truncated BMP: palette ends at byte %llu of %zu", (ull)end, len);
        return -1;
    }
    const unsigned char *entries = d + bmp->header_end;
    int grey = palette_is_grey(entries, count);
    if (!grey)
        set_msg(warn, warnlen, "%u-bit BMP with a colour palette: using its red channel",
                bmp->bits);
    memset(bmp->palette, 0, sizeof bmp->palette); /* indices past the palette are black */
    for (uint32_t i = 0; i < count; i++) {
        float red = entries[4 * i + 2] / 255.0f;
        bmp->palette[i][0] = red;
        bmp->palette[i][1] = grey ? entries[4 * i + 1] / 255.0f : red;
        bmp->palette[i][2] = grey ? entries[4 * i] / 255.0f : red;
    }
    bmp->header_end = end;
    return 0;
}

static int bmp_check_pixel_data(const bmp_layout *bmp, size_t len, char *err, size_t errlen)
{
    if (bmp->pixel_offset < bmp->header_end) {
        set_msg(err, errlen, "bad BMP: pixel data offset %llu lies inside the headers (%llu bytes)",
                (ull)bmp->pixel_offset, (ull)bmp->header_end);
        return -1;
    }
    /* the last row's padding may be missing */
    uint64_t used_row_bytes = ((uint64_t)bmp->width * bmp->bits + 7) / 8;
    uint64_t end = bmp->pixel_offset + bmp->stride * (uint64_t)(bmp->height - 1) + used_row_bytes;
    if (end > len) {
        set_msg(err, errlen, "truncated BMP: pixel data ends at byte %llu of %zu", (ull)end, len);
        return -1;
    }
    return 0;
}

typedef struct channel_mask {
    uint32_t mask;
    unsigned shift;
    float max; /* mask >> shift */
} channel_mask;

static channel_mask make_channel_mask(uint32_t mask)
{
    channel_mask m = {mask, 0, 0.0f};
    if (mask == 0) return m;
    while (!((mask >> m.shift) & 1u)) m.shift++;
    m.max = (float)(mask >> m.shift);
    return m;
}

static float masked_channel(uint32_t pixel, const channel_mask *m)
{
    if (m->mask == 0) return 0.0f;
    return (float)((pixel & m->mask) >> m->shift) / m->max;
}

static void bmp_convert_row(const bmp_layout *bmp, const unsigned char *row, const channel_mask *masks,
                            rt_image *img, int64_t y)
{
    for (int64_t x = 0; x < bmp->width; x++) {
        if (bmp->bits == 24) {
            const unsigned char *p = row + 3 * x;
            set_pixel(img, x, y, p[2] / 255.0f, p[1] / 255.0f, p[0] / 255.0f);
        } else if (bmp->bits == 16 || bmp->bits == 32) {
            uint32_t pixel = bmp->bits == 16 ? get_u16le(row + 2 * x) : get_u32le(row + 4 * x);
            set_pixel(img, x, y, masked_channel(pixel, &masks[0]), masked_channel(pixel, &masks[1]),
                      masked_channel(pixel, &masks[2]));
        } else { /* 1, 4 or 8 bits: palette indices, most significant bits first */
            uint64_t bit = (uint64_t)x * bmp->bits;
            unsigned shift = 8 - bmp->bits - (unsigned)(bit % 8);
            unsigned index = (row[bit / 8] >> shift) & ((1u << bmp->bits) - 1);
            const float *c = bmp->palette[index];
            set_pixel(img, x, y, c[0], c[1], c[2]);
        }
    }
}

static int decode_bmp(const unsigned char *d, size_t len, uint64_t budget, rt_image *out, char *err,
                      size_t errlen, char *warn, size_t warnlen)
{
    bmp_layout layout = {0}, *bmp = &layout;
    int ok = bmp_read_header(d, len, bmp, err, errlen) == 0 &&
             bmp_check_encoding(bmp, err, errlen) == 0;
    if (ok && check_budget("BMP", bmp->width, bmp->height, budget, err, errlen)) return -2;
    if (ok && (bmp->bits == 16 || bmp->bits == 32))
        ok = bmp_read_masks(d, len, bmp, err, errlen) == 0;
    if (ok && bmp->bits <= 8) ok = bmp_read_palette(d, len, bmp, err, errlen, warn, warnlen) == 0;
    if (ok) {
        bmp->stride = ((uint64_t)bmp->width * bmp->bits + 31) / 32 * 4;
        ok = bmp_check_pixel_data(bmp, len, err, errlen) == 0;
    }
    if (ok) ok = alloc_image(out, (int)bmp->width, (int)bmp->height, err, errlen) == 0;
    if (ok) {
        channel_mask masks[3];
        for (int c = 0; c < 3; c++) masks[c] = make_channel_mask(bmp->masks[c]);
        for (int64_t r = 0; r < bmp->height; r++) {
            int64_t y = bmp->top_down ? r : bmp->height - 1 - r;
            bmp_convert_row(bmp, d + bmp->pixel_offset + (uint64_t)r * bmp->stride, masks, out, y);
        }
    }
    return ok ? 0 : -1;
}

/* ---- PPM ----------------------------------------------------------------- */

typedef struct text_cursor {
    const unsigned char *data;
    size_t len, pos;
} text_cursor;

static int is_space(unsigned char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f'; }

static void skip_space_and_comments(text_cursor *t)
{
    while (t->pos < t->len) {
        unsigned char c = t->data[t->pos];
        if (c == '#') {
            while (t->pos < t->len && t->data[t->pos] != '\n' && t->data[t->pos] != '\r') t->pos++;
        } else if (is_space(c)) {
            t->pos++;
        } else {
            return;
        }
    }
}

/* A decimal number followed by whitespace, '#' or the end. Returns 0, or -1
 * when there is none (*value = 0) or it exceeds `max` (*value = max + 1).
 * `max` is at most 65536. */
static int read_number(text_cursor *t, uint32_t max, uint32_t *value)
{
    uint64_t v = 0;
    size_t start = t->pos;
    *value = 0;
    while (t->pos < t->len && t->data[t->pos] >= '0' && t->data[t->pos] <= '9') {
        v = v * 10 + (uint64_t)(t->data[t->pos] - '0');
        if (v > max) {
            *value = max + 1;
            return -1;
        }
        t->pos++;
    }
    if (t->pos == start) return -1;
    if (t->pos < t->len && !is_space(t->data[t->pos]) && t->data[t->pos] != '#') return -1;
    *value = (uint32_t)v;
    return 0;
}

static int ppm_header_number(text_cursor *t, const char *what, uint32_t max, uint32_t *value,
                             char *err, size_t errlen)
{
    skip_space_and_comments(t);
    if (read_number(t, max, value) == 0) return 0;
    if (*value > max)
        set_msg(err, errlen, "bad PPM: %s is larger than %u", what, max);
    else if (t->pos >= t->len)
        set_msg(err, errlen, "truncated PPM: header ends before the %s", what);
    else
        set_msg(err, errlen, "bad PPM: %s is not a number (byte %zu)", what, t->pos);
    return -1;
}

static int ppm_read_p6_pixels(text_cursor *t, uint32_t maxval, rt_image *out, char *err,
                              size_t errlen)
{
    uint64_t sample_bytes = maxval > 255 ? 2 : 1;
    uint64_t samples = (uint64_t)out->width * (uint64_t)out->height * 3;
    uint64_t end = t->pos + samples * sample_bytes;
    if (end > t->len) {
        set_msg(err, errlen, "truncated PPM: pixel data ends at byte %llu of %zu", (ull)end, t->len);
        return -1;
    }
    if (alloc_image(out, out->width, out->height, err, errlen) != 0) return -1;
    const unsigned char *p = t->data + t->pos;
    for (uint64_t i = 0; i < samples; i++) {
        uint32_t v = sample_bytes == 2 ? (uint32_t)p[2 * i] << 8 | p[2 * i + 1] : p[i];
        if (v > maxval) v = maxval;
        out->rgb[i] = (float)v / (float)maxval;
    }
    return 0;
}

static int ppm_read_p3_pixels(text_cursor *t, uint32_t maxval, rt_image *out, char *err,
                              size_t errlen)
{
    uint64_t samples = (uint64_t)out->width * (uint64_t)out->height * 3;
    /* each value takes a digit and all but the last a separator */
    if (2 * samples - 1 > t->len - t->pos) {
        set_msg(err, errlen, "truncated PPM: %llu values cannot fit in the %zu bytes left",
                (ull)samples, t->len - t->pos);
        return -1;
    }
    if (alloc_image(out, out->width, out->height, err, errlen) != 0) return -1;
    for (uint64_t i = 0; i < samples; i++) {
        skip_space_and_comments(t);
        uint32_t v;
        if (read_number(t, maxval, &v) != 0) {
            if (v > maxval)
                set_msg(err, errlen, "bad PPM: value %llu is larger than maxval %u", (ull)i + 1, maxval);
            else if (t->pos >= t->len)
                set_msg(err, errlen, "truncated PPM: %llu of %llu values present", (ull)i, (ull)samples);
            else
                set_msg(err, errlen, "bad PPM: value %llu is not a number (byte %zu)", (ull)i + 1, t->pos);
            return -1;
        }
        out->rgb[i] = (float)v / (float)maxval;
    }
    return 0;
}

static int decode_ppm(const unsigned char *d, size_t len, uint64_t budget, rt_image *out, char *err, size_t errlen)
{
    int binary = d[1] == '6';
    text_cursor t = {d, len, 2};
    if (t.pos < len && !is_space(d[t.pos]) && d[t.pos] != '#') {
        set_msg(err, errlen, "bad PPM: no whitespace after the magic number");
        return -1;
    }
    uint32_t w, h, maxval;
    if (ppm_header_number(&t, "width", MAX_SIDE, &w, err, errlen) != 0 ||
        ppm_header_number(&t, "height", MAX_SIDE, &h, err, errlen) != 0 ||
        ppm_header_number(&t, "maxval", 65535, &maxval, err, errlen) != 0)
        return -1;
    if (maxval == 0) {
        set_msg(err, errlen, "bad PPM: maxval 0 (must be 1..65535)");
        return -1;
    }
    if (check_size("PPM", w, h, err, errlen) != 0) return -1;
    if (check_budget("PPM", w, h, budget, err, errlen)) return -2;
    if (binary) {
        if (t.pos >= len) {
            set_msg(err, errlen, "truncated PPM: no pixel data");
            return -1;
        }
        if (!is_space(d[t.pos])) {
            set_msg(err, errlen, "bad PPM: maxval must be followed by one whitespace character");
            return -1;
        }
        t.pos++;
    }
    out->width = (int)w;
    out->height = (int)h;
    int rc = binary ? ppm_read_p6_pixels(&t, maxval, out, err, errlen)
                    : ppm_read_p3_pixels(&t, maxval, out, err, errlen);
    return rc;
}

/* ---- PNG ----------------------------------------------------------------- */

/* libpng state shared with the callbacks. It lives in the caller of the
 * function that calls setjmp, so longjmp does not clobber it. */
typedef struct png_reader {
    const unsigned char *data;
    size_t len, pos;
    char *err;
    size_t errlen;
    int have_error; /* err already says what went wrong */
    uint64_t budget; /* texels */
    int over_budget;
    unsigned char *pixels; /* 8-bit RGB, rows top first */
    png_bytep *rows;
} png_reader;

/* Ends decoding with the message already in r->err. */
static _Noreturn void png_fail(png_structp png, png_reader *r)
{
    r->have_error = 1;
    png_error(png, "see r->err");
}

static void png_read_from_memory(png_structp png, png_bytep dest, size_t n)
{
    png_reader *r = png_get_io_ptr(png);
    if (n > r->len - r->pos) {
        set_msg(r->err, r->errlen, "truncated PNG: data end at byte %zu", r->len);
        png_fail(png, r);
    }
    memcpy(dest, r->data + r->pos, n);
    r->pos += n;
}

static void png_read_error(png_structp png, png_const_charp msg)
{
    png_reader *r = png_get_error_ptr(png);
    if (!r->have_error) set_msg(r->err, r->errlen, "bad PNG: %s", msg);
    r->have_error = 1;
    png_longjmp(png, 1);
}

static void png_ignore_warning(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

/* Deflate expands at most 1032 times, so the pixels must fit in what the file
 * could hold; this stops a tiny file from asking for a huge buffer. */
static int png_size_is_plausible(png_structp png, png_infop info, const png_reader *r)
{
    uint64_t bits = (uint64_t)png_get_image_width(png, info) * png_get_image_height(png, info) *
                    png_get_channels(png, info) * png_get_bit_depth(png, info);
    return bits / 8 <= (uint64_t)r->len * 1032 + 4096;
}

static void png_request_8bit_rgb(png_structp png, png_infop info)
{
    int colour = png_get_color_type(png, info);
    if (colour == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
    if (colour == PNG_COLOR_TYPE_GRAY && png_get_bit_depth(png, info) < 8)
        png_set_expand_gray_1_2_4_to_8(png);
    if (png_get_bit_depth(png, info) == 16) png_set_scale_16(png);
    if (colour == PNG_COLOR_TYPE_GRAY || colour == PNG_COLOR_TYPE_GRAY_ALPHA)
        png_set_gray_to_rgb(png);
    png_set_strip_alpha(png);
    png_set_interlace_handling(png);
    png_read_update_info(png, info);
}

static int png_read_pixels(png_reader *r, uint32_t *width, uint32_t *height)
{
    png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, r, png_read_error,
                                             png_ignore_warning);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    if (!info) {
        png_destroy_read_struct(&png, NULL, NULL);
        set_msg(r->err, r->errlen, "PNG decoder: out of memory");
        return -1;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_read_struct(&png, &info, NULL);
        return -1;
    }
    png_set_read_fn(png, r, png_read_from_memory);
    png_set_user_limits(png, MAX_SIDE, MAX_SIDE);
    png_read_info(png, info);
    uint32_t w = png_get_image_width(png, info), h = png_get_image_height(png, info);
    if (check_size("PNG", w, h, r->err, r->errlen) != 0) png_fail(png, r);
    if (!png_size_is_plausible(png, info, r)) {
        set_msg(r->err, r->errlen, "bad PNG: %ux%u pixels cannot be stored in %zu bytes", w, h,
                r->len);
        png_fail(png, r);
    }
    if (check_budget("PNG", w, h, r->budget, r->err, r->errlen)) {
        r->over_budget = 1;
        png_fail(png, r);
    }
    png_request_8bit_rgb(png, info);
    if (png_get_channels(png, info) != 3 || png_get_bit_depth(png, info) != 8 ||
        png_get_rowbytes(png, info) != (size_t)w * 3)
        png_error(png, "cannot convert to 8-bit RGB");
    r->pixels = malloc((size_t)w * h * 3);
    r->rows = malloc(sizeof *r->rows * h);
    if (!r->pixels || !r->rows) png_error(png, "out of memory");
    for (uint32_t y = 0; y < h; y++) r->rows[y] = r->pixels + (size_t)y * w * 3;
    png_read_image(png, r->rows);
    png_read_end(png, NULL);
    png_destroy_read_struct(&png, &info, NULL);
    *width = w;
    *height = h;
    return 0;
}

static int decode_png(const unsigned char *d, size_t len, uint64_t budget, rt_image *out, char *err, size_t errlen)
{
    png_reader r = {.data = d, .len = len, .err = err, .errlen = errlen, .budget = budget};
    uint32_t w = 0, h = 0;
    int rc = png_read_pixels(&r, &w, &h);
    if (rc != 0 && r.over_budget) rc = -2;
    if (rc == 0) rc = alloc_image(out, (int)w, (int)h, err, errlen);
    if (rc == 0)
        for (size_t i = 0; i < (size_t)w * h * 3; i++) out->rgb[i] = r.pixels[i] / 255.0f;
    free(r.pixels);
    free(r.rows);
    return rc;
}

/* ---- entry points -------------------------------------------------------- */

static const unsigned char png_signature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

int rt_image_decode(const unsigned char *data, size_t len, rt_image *out, char *err, size_t errlen,
                    char *warn, size_t warnlen)
{
    return rt_image_decode_budget(data, len, 0, out, err, errlen, warn, warnlen);
}

int rt_image_decode_budget(const unsigned char *data, size_t len, uint64_t max_texels, rt_image *out, char *err,
                           size_t errlen, char *warn, size_t warnlen)
{
    uint64_t budget = max_texels ? max_texels : RT_DEFAULT_MAX_TEXELS;
    out->width = out->height = 0;
    out->rgb = NULL;
    set_msg(warn, warnlen, "%s", "");
    set_msg(err, errlen, "%s", "");
    int rc;
    if (!data || len < 2) {
        set_msg(err, errlen, "not an image: %zu bytes", data ? len : 0);
        return -1;
    }
    if (data[0] == 'B' && data[1] == 'M')
        rc = decode_bmp(data, len, budget, out, err, errlen, warn, warnlen);
    else if (data[0] == 'P' && (data[1] == '3' || data[1] == '6'))
        rc = decode_ppm(data, len, budget, out, err, errlen);
    else if (len >= sizeof png_signature && memcmp(data, png_signature, sizeof png_signature) == 0)
        rc = decode_png(data, len, budget, out, err, errlen);
    else {
        set_msg(err, errlen, "unknown image format (not BMP, PPM P3/P6 or PNG)");
        rc = -1;
    }
    if (rc != 0) rt_image_free(out);
    return rc;
}

/* ---- reading a file: the header first, then only what the format needs ---- */

#define HEAD_BYTES 65536 /* the first read: every header rt reads fits (a PPM's comments included) */
#define P3_BYTES_PER_VALUE 64 /* a P3 value with its separator and comments, at most */
#define PNG_MAX_OTHER_BYTES ((uint64_t)64 << 20) /* chunks that are not image data, with chunk headers */

static uint64_t min_u64(uint64_t a, uint64_t b) { return a < b ? a : b; }

/* Where a map's bytes come from: an open file, or a buffer in memory (a
 * scene's files given to the loader); both go through the same checks. */
typedef struct byte_source {
    int fd;
    const unsigned char *mem; /* non-NULL: read from here, not from fd */
    uint64_t memlen;
} byte_source;

static int read_at(const byte_source *src, unsigned char *buf, size_t n, uint64_t at, size_t *got)
{
    *got = 0;
    if (src->mem) {
        uint64_t left = at < src->memlen ? src->memlen - at : 0;
        *got = (size_t)min_u64(n, left);
        if (*got) memcpy(buf, src->mem + at, *got);
        return 0;
    }
    int fd = src->fd;
    while (*got < n) {
        ssize_t k = pread(fd, buf + *got, n - *got, (off_t)(at + *got));
        if (k < 0 && errno == EINTR) continue;
        if (k < 0) return -1;
        if (k == 0) break; /* the end of the file */
        *got += (size_t)k;
    }
    return 0;
}

static uint32_t get_u32be(const unsigned char *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | (uint32_t)p[3];
}

/* A PNG ends with its IEND chunk: the chunk headers are walked (8 bytes read
 * per chunk) to find it, with the image data bounded by what the declared
 * size can need, so a huge or sparse file is never read whole. */
static int png_needed(const byte_source *fd, uint64_t fsize, const unsigned char *head, size_t hlen, uint64_t *needed, char *err,
                      size_t errlen)
{
    uint32_t w = get_u32be(head + 16), h = get_u32be(head + 20);
    unsigned depth = head[24], colour = head[25];
    unsigned channels = colour == 2 ? 3 : colour == 4 ? 2 : colour == 6 ? 4 : 1;
    uint64_t raw = (uint64_t)h * (((uint64_t)w * channels * depth + 7) / 8 + 1) + 16 * (uint64_t)h;
    uint64_t idat_max = raw + raw / 8 + 65536; /* deflate's stored blocks add 5 bytes in 65535 */
    uint64_t at = 8, idat = 0, other = 0;
    for (;;) {
        unsigned char ch[8];
        size_t got;
        if (read_at(fd, ch, 8, at, &got) != 0) {
            set_msg(err, errlen, "%s", strerror(errno));
            return -1;
        }
        if (got < 8) break; /* no IEND: the decoder says where the data end */
        uint32_t n = get_u32be(ch);
        uint64_t next = at + 12 + (uint64_t)n;
        if (memcmp(ch + 4, "IDAT", 4) == 0)
            idat += n;
        else
            other += 12 + (uint64_t)n;
        if (idat > idat_max) {
            set_msg(err, errlen, "bad PNG: more than %llu bytes of image data for %ux%u pixels", (ull)idat_max, w,
                    h);
            return -1;
        }
        if (other > PNG_MAX_OTHER_BYTES) {
            set_msg(err, errlen, "bad PNG: more than %llu bytes of chunks besides the image data",
                    (ull)PNG_MAX_OTHER_BYTES);
            return -1;
        }
        at = next;
        if (memcmp(ch + 4, "IEND", 4) == 0 || at >= fsize) break;
    }
    (void)hlen;
    *needed = min_u64(at, fsize);
    return 0;
}

/* How many bytes of the file the decoder needs, from its header (`head`,
 * the first hlen bytes of fsize); the texel budget is checked here, before
 * the rest is read. Where the header is malformed, the head alone goes to the
 * decoder, which says what is wrong. Returns 0, -1 or -2 (over the budget). */
static int needed_bytes(const byte_source *fd, uint64_t fsize, const unsigned char *head, size_t hlen, uint64_t budget,
                        uint64_t *needed, char *err, size_t errlen)
{
    *needed = hlen;
    if (hlen >= 30 && head[0] == 'B' && head[1] == 'M') {
        uint32_t header_size = get_u32le(head + 14);
        int64_t w = get_s32le(head + 18), h = get_s32le(head + 22);
        if (h < 0) h = -h;
        uint32_t bits = get_u16le(head + 28);
        if (header_size > HEAD_BYTES / 2 || check_size("BMP", w, h, NULL, 0) != 0)
            return 0; /* the decoder refuses it from the head */
        if (check_budget("BMP", w, h, budget, err, errlen)) return -2;
        uint64_t stride = ((uint64_t)w * bits + 31) / 32 * 4;
        uint64_t end = (uint64_t)get_u32le(head + 10) + stride * (uint64_t)h;
        *needed = min_u64(fsize, end > hlen ? end : hlen);
        return 0;
    }
    if (hlen >= 2 && head[0] == 'P' && (head[1] == '3' || head[1] == '6')) {
        text_cursor t = {head, hlen, 2};
        uint32_t w, h, maxval;
        char why[256];
        if (ppm_header_number(&t, "width", MAX_SIDE, &w, why, sizeof why) != 0 ||
            ppm_header_number(&t, "height", MAX_SIDE, &h, why, sizeof why) != 0 ||
            ppm_header_number(&t, "maxval", 65535, &maxval, why, sizeof why) != 0) {
            if (t.pos >= hlen && hlen < fsize) {
                set_msg(err, errlen, "bad PPM: a header longer than %d bytes", HEAD_BYTES);
                return -1;
            }
            return 0;
        }
        if (check_size("PPM", w, h, NULL, 0) != 0) return 0;
        if (check_budget("PPM", w, h, budget, err, errlen)) return -2;
        uint64_t samples = (uint64_t)w * h * 3;
        uint64_t end = head[1] == '6' ? t.pos + 1 + samples * (maxval > 255 ? 2 : 1)
                                      : t.pos + samples * P3_BYTES_PER_VALUE + 1;
        if (head[1] == '3' && fsize > end) {
            set_msg(err, errlen, "bad PPM: %llu bytes for %u values, more than %d bytes a value", (ull)fsize,
                    (unsigned)samples, P3_BYTES_PER_VALUE);
            return -1;
        }
        *needed = min_u64(fsize, end > hlen ? end : hlen);
        return 0;
    }
    if (hlen >= 33 && memcmp(head, png_signature, sizeof png_signature) == 0 && memcmp(head + 12, "IHDR", 4) == 0) {
        uint32_t w = get_u32be(head + 16), h = get_u32be(head + 20);
        if (check_size("PNG", w, h, NULL, 0) != 0) return 0;
        if (check_budget("PNG", w, h, budget, err, errlen)) return -2;
        return png_needed(fd, fsize, head, hlen, needed, err, errlen);
    }
    return 0;
}

/* The header first, then only the bytes the format needs, of a file fsize
 * bytes long: into *data (*len bytes). */
static int read_image_bytes(const char *path, const byte_source *src, uint64_t fsize, uint64_t budget,
                            unsigned char **data, size_t *len, char *err, size_t errlen)
{
    const char *problem = NULL;
    unsigned char *head = malloc(HEAD_BYTES);
    if (!head) problem = "out of memory";
    size_t hlen = 0;
    if (!problem && read_at(src, head, (size_t)min_u64(fsize, HEAD_BYTES), 0, &hlen) != 0) problem = strerror(errno);
    char why[512] = "";
    uint64_t needed = 0;
    int rc = problem ? -1 : needed_bytes(src, fsize, head, hlen, budget, &needed, why, sizeof why);
    if (!problem && rc != 0) {
        free(head);
        set_msg(err, errlen, "%s: %s", path, why);
        return rc;
    }
    if (!problem && (needed > MAX_FILE_BYTES || needed >= SIZE_MAX)) problem = "file too large";
    unsigned char *buf = head;
    size_t got = hlen;
    if (!problem && needed > hlen) {
        buf = realloc(head, (size_t)needed);
        if (!buf) {
            buf = head;
            problem = "out of memory";
        } else {
            size_t more = 0;
            if (read_at(src, buf + hlen, (size_t)needed - hlen, hlen, &more) != 0) problem = strerror(errno);
            got += more; /* short if the file shrank: the decoder reports the truncation */
        }
    } else if (!problem) {
        got = (size_t)needed;
    }
    if (problem) {
        free(buf);
        set_msg(err, errlen, "cannot read '%s': %s", path, problem);
        return -1;
    }
    *data = buf;
    *len = got;
    return 0;
}

/* O_NONBLOCK: a FIFO with no writer would block the open forever; files
 * that are not regular are refused once open. */
static int read_image_file(const char *path, uint64_t budget, unsigned char **data, size_t *len,
                           unsigned long long id[2], char *err, size_t errlen)
{
    *data = NULL;
    *len = 0;
    int fd = open(path, O_RDONLY | O_NONBLOCK | O_CLOEXEC);
    if (fd < 0) {
        set_msg(err, errlen, "cannot open '%s': %s", path, strerror(errno));
        return -1;
    }
    struct stat st;
    const char *problem = NULL;
    if (fstat(fd, &st) != 0)
        problem = strerror(errno);
    else if (S_ISDIR(st.st_mode))
        problem = "is a directory";
    else if (S_ISFIFO(st.st_mode))
        problem = "a FIFO, not a regular file";
    else if (!S_ISREG(st.st_mode))
        problem = "not a regular file";
    if (problem) {
        close(fd);
        set_msg(err, errlen, "cannot read '%s': %s", path, problem);
        return -1;
    }
    if (id) {
        id[0] = (unsigned long long)st.st_dev;
        id[1] = (unsigned long long)st.st_ino;
    }
    byte_source src = {fd, NULL, 0};
    int rc = read_image_bytes(path, &src, (uint64_t)st.st_size, budget, data, len, err, errlen);
    close(fd);
    return rc;
}

int rt_image_read(const char *path, rt_image *out, char *err, size_t errlen, char *warn,
                  size_t warnlen)
{
    return rt_image_read_file(path, 0, out, NULL, err, errlen, warn, warnlen);
}

int rt_image_read_file(const char *path, uint64_t max_texels, rt_image *out, unsigned long long id[2], char *err,
                       size_t errlen, char *warn, size_t warnlen)
{
    return rt_image_load(path, NULL, 0, max_texels, out, id, NULL, NULL, err, errlen, warn, warnlen);
}

int rt_image_load(const char *path, const unsigned char *mem, size_t memlen, uint64_t max_texels, rt_image *out,
                  unsigned long long id[2], unsigned char **raw, size_t *rawlen, char *err, size_t errlen, char *warn,
                  size_t warnlen)
{
    out->width = out->height = 0;
    out->rgb = NULL;
    set_msg(warn, warnlen, "%s", "");
    if (raw) *raw = NULL, *rawlen = 0;
    uint64_t budget = max_texels ? max_texels : RT_DEFAULT_MAX_TEXELS;
    unsigned char *data = NULL;
    size_t len = 0;
    int rc;
    if (mem) {
        byte_source src = {-1, mem, memlen};
        rc = read_image_bytes(path, &src, memlen, budget, &data, &len, err, errlen);
    } else {
        rc = read_image_file(path, budget, &data, &len, id, err, errlen);
    }
    if (rc != 0) return rc;
    char why[512], caution[512];
    rc = rt_image_decode_budget(data, len, budget, out, why, sizeof why, caution, sizeof caution);
    if (raw) {
        *raw = data, *rawlen = len;
    } else {
        free(data);
    }
    if (rc != 0)
        set_msg(err, errlen, "%s: %s", path, why);
    else if (caution[0])
        set_msg(warn, warnlen, "%s: %s", path, caution);
    return rc;
}

/* Frees the pixels (not the rt_image itself) and empties it. */
void rt_image_free(rt_image *img)
{
    if (!img) return;
    free(img->rgb);
    img->rgb = NULL;
    img->width = img->height = 0;
}
