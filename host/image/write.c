/* Image writers: BMP (24-bit), PPM (ASCII P3), PNG (8-bit RGB) and PFM
 * (float RGB), to memory, and the atomic file write on top of them.
 *
 * In memory row 0 is the top of the picture. BMP and PFM store the bottom row
 * first; PPM and PNG the top row first. 8-bit values are rt_to_8bit(E) (no
 * gamma); PFM keeps E as is.
 */
#define _XOPEN_SOURCE 700 /* mkstemp, fsync, fchmod */

#include "image/image.h"
#include "image/limits.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <png.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define PPM_MAX_LINE 69 /* the PPM format asks for lines of at most 70 characters */


/* ---- format and value conversion ---------------------------------------- */

static int ascii_lower(int c) { return (c >= 'A' && c <= 'Z') ? c - 'A' + 'a' : c; }

static int equals_ignoring_case(const char *a, const char *b)
{
    for (; *a && *b; a++, b++)
        if (ascii_lower((unsigned char)*a) != ascii_lower((unsigned char)*b)) return 0;
    return *a == *b;
}

rt_image_format rt_image_format_from_path(const char *path)
{
    if (!path) return RT_FMT_UNKNOWN;
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    const char *ext = strrchr(base, '.');
    if (!ext) return RT_FMT_UNKNOWN;
    if (equals_ignoring_case(ext, ".bmp")) return RT_FMT_BMP;
    if (equals_ignoring_case(ext, ".ppm")) return RT_FMT_PPM;
    if (equals_ignoring_case(ext, ".png")) return RT_FMT_PNG;
    if (equals_ignoring_case(ext, ".pfm")) return RT_FMT_PFM;
    return RT_FMT_UNKNOWN;
}

uint8_t rt_to_8bit(float v)
{
    if (!(v > 0.0f)) return 0; /* zero, negative, NaN */
    if (v >= 1.0f) return 255;
    return (uint8_t)floor((double)v * 255.0 + 0.5);
}

/* ---- growable byte buffer ----------------------------------------------- */

typedef struct byte_buf {
    unsigned char *data;
    size_t len, cap;
    int out_of_memory; /* sticky: once set, appends are dropped */
} byte_buf;

static int buf_reserve(byte_buf *b, size_t extra)
{
    if (b->out_of_memory) return -1;
    if (extra <= b->cap - b->len) return 0;
    if (extra > SIZE_MAX / 2 - b->len) {
        b->out_of_memory = 1;
        return -1;
    }
    size_t cap = b->cap ? b->cap : 256;
    while (cap - b->len < extra) cap *= 2;
    unsigned char *grown = realloc(b->data, cap);
    if (!grown) {
        b->out_of_memory = 1;
        return -1;
    }
    b->data = grown;
    b->cap = cap;
    return 0;
}

static void buf_append(byte_buf *b, const void *bytes, size_t n)
{
    if (n == 0 || buf_reserve(b, n) != 0) return;
    memcpy(b->data + b->len, bytes, n);
    b->len += n;
}

static void buf_append_str(byte_buf *b, const char *s) { buf_append(b, s, strlen(s)); }

static void buf_append_u16le(byte_buf *b, uint32_t v)
{
    unsigned char bytes[2] = {(unsigned char)(v & 0xff), (unsigned char)((v >> 8) & 0xff)};
    buf_append(b, bytes, 2);
}

static void buf_append_u32le(byte_buf *b, uint32_t v)
{
    unsigned char bytes[4] = {(unsigned char)(v & 0xff), (unsigned char)((v >> 8) & 0xff),
                              (unsigned char)((v >> 16) & 0xff), (unsigned char)((v >> 24) & 0xff)};
    buf_append(b, bytes, 4);
}

/* ---- encoders ------------------------------------------------------------ */

static const float *pixel_at(const float *rgb, int w, int x, int y)
{
    return rgb + ((size_t)y * (size_t)w + (size_t)x) * 3;
}

static void encode_bmp(byte_buf *b, int w, int h, const float *rgb)
{
    uint32_t stride = ((uint32_t)w * 3 + 3) & ~(uint32_t)3;
    uint32_t pixel_bytes = stride * (uint32_t)h;
    uint32_t offset = 14 + 40;
    buf_reserve(b, (size_t)offset + pixel_bytes);

    buf_append(b, "BM", 2);
    buf_append_u32le(b, offset + pixel_bytes); /* file size */
    buf_append_u32le(b, 0);                    /* reserved */
    buf_append_u32le(b, offset);               /* pixel data offset */

    buf_append_u32le(b, 40); /* BITMAPINFOHEADER */
    buf_append_u32le(b, (uint32_t)w);
    buf_append_u32le(b, (uint32_t)h); /* positive: bottom-up */
    buf_append_u16le(b, 1);           /* planes */
    buf_append_u16le(b, 24);          /* bits per pixel */
    buf_append_u32le(b, 0);           /* BI_RGB */
    buf_append_u32le(b, pixel_bytes);
    buf_append_u32le(b, 2835); /* 72 dpi */
    buf_append_u32le(b, 2835);
    buf_append_u32le(b, 0); /* colours used */
    buf_append_u32le(b, 0); /* important colours */

    static const unsigned char padding[3] = {0, 0, 0};
    for (int y = h - 1; y >= 0; y--) {
        for (int x = 0; x < w; x++) {
            const float *p = pixel_at(rgb, w, x, y);
            unsigned char bgr[3] = {rt_to_8bit(p[2]), rt_to_8bit(p[1]), rt_to_8bit(p[0])};
            buf_append(b, bgr, 3);
        }
        buf_append(b, padding, stride - (uint32_t)w * 3);
    }
}

static void encode_ppm(byte_buf *b, int w, int h, const float *rgb)
{
    char line[PPM_MAX_LINE + 2];
    snprintf(line, sizeof line, "P3\n%d %d\n255\n", w, h);
    buf_append_str(b, line);
    for (int y = 0; y < h; y++) {
        size_t col = 0;
        for (int x = 0; x < w; x++) {
            const float *p = pixel_at(rgb, w, x, y);
            for (int c = 0; c < 3; c++) {
                char value[8];
                int n = snprintf(value, sizeof value, "%u", (unsigned)rt_to_8bit(p[c]));
                if (col > 0 && col + 1 + (size_t)n > PPM_MAX_LINE) {
                    buf_append(b, "\n", 1);
                    col = 0;
                }
                if (col > 0) {
                    buf_append(b, " ", 1);
                    col++;
                }
                buf_append(b, value, (size_t)n);
                col += (size_t)n;
            }
        }
        buf_append(b, "\n", 1);
    }
}

static void encode_pfm(byte_buf *b, int w, int h, const float *rgb)
{
    char header[64];
    snprintf(header, sizeof header, "PF\n%d %d\n-1.0\n", w, h);
    buf_reserve(b, strlen(header) + (size_t)w * (size_t)h * 12);
    buf_append_str(b, header);
    for (int y = h - 1; y >= 0; y--) {
        for (int x = 0; x < w; x++) {
            const float *p = pixel_at(rgb, w, x, y);
            for (int c = 0; c < 3; c++) {
                uint32_t bits;
                memcpy(&bits, &p[c], sizeof bits);
                buf_append_u32le(b, bits);
            }
        }
    }
}

/* libpng state shared with its callbacks; lives in the caller of the function
 * that calls setjmp, so nothing here is clobbered by longjmp. */
typedef struct png_writer {
    byte_buf *out;
    unsigned char *row;
    char *err;
    size_t errlen;
} png_writer;

static void png_write_to_buf(png_structp png, png_bytep data, size_t n)
{
    png_writer *pw = png_get_io_ptr(png);
    buf_append(pw->out, data, n);
    if (pw->out->out_of_memory) png_error(png, "out of memory");
}

static void png_flush_nothing(png_structp png) { (void)png; }

static void png_write_error(png_structp png, png_const_charp msg)
{
    png_writer *pw = png_get_error_ptr(png);
    set_msg(pw->err, pw->errlen, "PNG encoder: %s", msg);
    png_longjmp(png, 1);
}

static void png_ignore_warning(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

static int encode_png_rows(png_writer *pw, int w, int h, const float *rgb)
{
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, pw, png_write_error,
                                              png_ignore_warning);
    if (!png) {
        set_msg(pw->err, pw->errlen, "PNG encoder: out of memory");
        return -1;
    }
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        set_msg(pw->err, pw->errlen, "PNG encoder: out of memory");
        return -1;
    }
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        return -1;
    }
    png_set_write_fn(png, pw, png_write_to_buf, png_flush_nothing);
    png_set_IHDR(png, info, (png_uint_32)w, (png_uint_32)h, 8, PNG_COLOR_TYPE_RGB,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (int y = 0; y < h; y++) {
        for (int x = 0; x < w; x++) {
            const float *p = pixel_at(rgb, w, x, y);
            for (int c = 0; c < 3; c++) pw->row[(size_t)x * 3 + (size_t)c] = rt_to_8bit(p[c]);
        }
        png_write_row(png, pw->row);
    }
    png_write_end(png, info);
    png_destroy_write_struct(&png, &info);
    return 0;
}

static int encode_png(byte_buf *b, int w, int h, const float *rgb, char *err, size_t errlen)
{
    png_writer pw = {.out = b, .row = malloc((size_t)w * 3), .err = err, .errlen = errlen};
    if (!pw.row) {
        set_msg(err, errlen, "PNG encoder: out of memory");
        return -1;
    }
    int rc = encode_png_rows(&pw, w, h, rgb);
    free(pw.row);
    return rc;
}

static int check_output_size(int w, int h, char *err, size_t errlen)
{
    if (w <= 0 || h <= 0) {
        set_msg(err, errlen, "invalid image size %dx%d", w, h);
        return -1;
    }
    if (w > MAX_SIDE || h > MAX_SIDE || (uint64_t)w * (uint64_t)h > MAX_PIXELS) {
        set_msg(err, errlen,
                "image size %dx%d is too large (at most %d per side and 2^28 pixels)", w, h,
                MAX_SIDE);
        return -1;
    }
    return 0;
}

int rt_image_encode(rt_image_format fmt, int w, int h, const float *rgb, unsigned char **out,
                    size_t *outlen, char *err, size_t errlen)
{
    *out = NULL;
    *outlen = 0;
    if (check_output_size(w, h, err, errlen) != 0) return -1;
    if (!rgb) {
        set_msg(err, errlen, "no pixel data to encode");
        return -1;
    }
    byte_buf b = {0};
    int rc = 0;
    switch (fmt) {
    case RT_FMT_BMP: encode_bmp(&b, w, h, rgb); break;
    case RT_FMT_PPM: encode_ppm(&b, w, h, rgb); break;
    case RT_FMT_PFM: encode_pfm(&b, w, h, rgb); break;
    case RT_FMT_PNG: rc = encode_png(&b, w, h, rgb, err, errlen); break;
    default:
        set_msg(err, errlen, "unknown image format %d", (int)fmt);
        rc = -1;
        break;
    }
    if (rc == 0 && b.out_of_memory) {
        set_msg(err, errlen, "out of memory encoding a %dx%d image", w, h);
        rc = -1;
    }
    if (rc != 0) {
        free(b.data);
        return -1;
    }
    *out = b.data;
    *outlen = b.len;
    return 0;
}

/* ---- atomic file write --------------------------------------------------- */

/* The process umask, read without changing it (umask(2) can only be read by
 * setting it, which would race with other threads creating files). */
static mode_t current_umask(void)
{
    mode_t mask = 022;
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return mask;
    char line[256];
    while (fgets(line, sizeof line, f)) {
        unsigned value;
        if (sscanf(line, "Umask: %o", &value) == 1) {
            mask = (mode_t)(value & 0777);
            break;
        }
    }
    fclose(f);
    return mask;
}

/* An existing destination keeps its permissions; a new one gets 0666 less the
 * umask, as open(2) would have given it (mkstemp creates files 0600). */
static mode_t destination_mode(const char *path)
{
    struct stat st;
    if (stat(path, &st) == 0 && S_ISREG(st.st_mode)) return st.st_mode & 0777;
    return 0666 & ~current_umask();
}

/* "dir/.name.XXXXXX" for "dir/name": malloc'ed, NULL when out of memory. */
static char *temp_path_for(const char *path)
{
    const char *slash = strrchr(path, '/');
    size_t dir_len = slash ? (size_t)(slash - path) + 1 : 0;
    const char *base = path + dir_len;
    size_t n = dir_len + 1 + strlen(base) + 8 + 1;
    char *tmp = malloc(n);
    if (!tmp) return NULL;
    snprintf(tmp, n, "%.*s.%s.XXXXXX", (int)dir_len, path, base);
    return tmp;
}

/* "dir" of "dir/name", "/" of "/name", "." of "name". */
static void parent_directory(const char *path, char *dir, size_t size)
{
    const char *slash = strrchr(path, '/');
    if (!slash)
        snprintf(dir, size, ".");
    else
        snprintf(dir, size, "%.*s", slash == path ? 1 : (int)(slash - path), path);
}

static void describe_create_failure(const char *path, int error, char *err, size_t errlen)
{
    char dir[4096];
    struct stat st;
    parent_directory(path, dir, sizeof dir);
    if (error == ENOENT && stat(dir, &st) != 0)
        set_msg(err, errlen, "cannot write '%s': directory '%s' does not exist", path, dir);
    else
        set_msg(err, errlen, "cannot write '%s': %s", path, strerror(error));
}

static int write_all(int fd, const unsigned char *data, size_t len)
{
    while (len > 0) {
        ssize_t n = write(fd, data, len);
        if (n < 0) {
            if (errno == EINTR) continue;
            return -1;
        }
        data += n;
        len -= (size_t)n;
    }
    return 0;
}

/* Makes the rename durable; failure here is not an error (some file systems
 * cannot fsync a directory). */
/* Makes the rename durable; failure here is not an error (some file systems
 * cannot fsync a directory). */
static void sync_parent_directory(const char *path)
{
    char dir[4096];
    parent_directory(path, dir, sizeof dir);
    int fd = open(dir, O_RDONLY);
    if (fd < 0) return;
    fsync(fd);
    close(fd);
}

static int write_file_atomically(const char *path, const unsigned char *data, size_t len,
                                 char *err, size_t errlen)
{
    char *tmp = temp_path_for(path);
    if (!tmp) {
        set_msg(err, errlen, "cannot write '%s': out of memory", path);
        return -1;
    }
    mode_t mode = destination_mode(path);
    int fd = mkstemp(tmp);
    if (fd < 0) {
        describe_create_failure(path, errno, err, errlen);
        free(tmp);
        return -1;
    }
    const char *step = NULL;
    if (write_all(fd, data, len) != 0)
        step = "write";
    else if (fchmod(fd, mode) != 0)
        step = "chmod";
    else if (fsync(fd) != 0)
        step = "fsync";
    int error = step ? errno : 0;
    if (close(fd) != 0 && !step) {
        step = "close";
        error = errno;
    }
    if (!step && rename(tmp, path) != 0) {
        step = "rename";
        error = errno;
    }
    if (step) {
        unlink(tmp);
        free(tmp);
        set_msg(err, errlen, "cannot write '%s': %s: %s", path, step, strerror(error));
        return -1;
    }
    free(tmp);
    sync_parent_directory(path);
    return 0;
}

/* The file a destination names: a symbolic link (or a chain of them, even
 * one that dangles) is followed to its target, so the image replaces the
 * target beside it and the link stays a link. malloc'ed; NULL with errno set. */
static char *follow_links(const char *path)
{
    char *p = strdup(path);
    for (int hops = 0; p; hops++) {
        struct stat st;
        if (lstat(p, &st) != 0 || !S_ISLNK(st.st_mode)) return p;
        if (hops == 40) {
            free(p);
            errno = ELOOP;
            return NULL;
        }
        char target[4096];
        ssize_t n = readlink(p, target, sizeof target - 1);
        if (n < 0) {
            free(p);
            return NULL;
        }
        target[n] = '\0';
        const char *slash = strrchr(p, '/');
        size_t dir = target[0] == '/' || !slash ? 0 : (size_t)(slash - p) + 1;
        char *next = malloc(dir + (size_t)n + 1);
        if (next) {
            memcpy(next, p, dir);
            memcpy(next + dir, target, (size_t)n + 1);
        }
        free(p);
        p = next;
    }
    return NULL;
}

int rt_image_write(const char *path, int w, int h, const float *rgb, char *err, size_t errlen)
{
    if (rt_image_format_from_path(path) == RT_FMT_UNKNOWN) {
        set_msg(err, errlen, "unsupported image type '%s' (use .bmp, .ppm, .png or .pfm)",
                path ? path : "");
        return -1;
    }
    unsigned char *data;
    size_t len;
    char why[512];
    if (rt_image_encode(rt_image_format_from_path(path), w, h, rgb, &data, &len, why,
                        sizeof why) != 0) {
        set_msg(err, errlen, "cannot write '%s': %s", path, why);
        return -1;
    }
    char *target = follow_links(path);
    if (!target) {
        set_msg(err, errlen, "cannot write '%s': %s", path, strerror(errno));
        free(data);
        return -1;
    }
    int rc = write_file_atomically(target, data, len, err, errlen);
    free(target);
    free(data);
    return rc;
}
