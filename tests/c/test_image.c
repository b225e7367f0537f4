/* Tests of host/image: 8-bit conversion, the encoders and decoders, the atomic
 * file write, malformed input, and the course's texture BMPs.
 * Run from the repository root. Prints "N passed, N failed"; exits non-zero on
 * failure. */
#define _XOPEN_SOURCE 700 /* mkdtemp, umask, opendir */

#include "image/image.h"

#include <dirent.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct tally {
    int passed, failed;
} tally;

static void check_at(tally *t, int ok, int line, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

static void check_at(tally *t, int ok, int line, const char *fmt, ...)
{
    if (ok) {
        t->passed++;
        return;
    }
    t->failed++;
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "test_image.c:%d: FAILED: ", line);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
}

#define CHECK(t, cond, ...) check_at((t), (cond) ? 1 : 0, __LINE__, __VA_ARGS__)

/* ---- helpers -------------------------------------------------------------- */

/* A deterministic test picture: values on the 8-bit grid, with some outside
 * 0..1 that the 8-bit formats clamp. */
static float *make_picture(int w, int h)
{
    float *rgb = malloc(sizeof *rgb * (size_t)w * (size_t)h * 3);
    for (int i = 0; i < w * h * 3; i++) {
        unsigned v = (unsigned)(i * 37 + 11) % 300;
        rgb[i] = v < 256 ? (float)v / 255.0f : (v < 280 ? 1.5f : -0.25f);
    }
    return rgb;
}

static float expected_8bit(float v) { return (float)rt_to_8bit(v) / 255.0f; }

static int count_mismatches(const rt_image *img, const float *rgb, int w, int h)
{
    if (img->width != w || img->height != h || !img->rgb) return -1;
    int bad = 0;
    for (int i = 0; i < w * h * 3; i++)
        if (img->rgb[i] != expected_8bit(rgb[i])) bad++;
    return bad;
}

static uint32_t u32le(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void put_u16le(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)v;
    p[1] = (unsigned char)(v >> 8);
}

static void put_u32le(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (8 * i));
}

static void put_u32be(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (unsigned char)(v >> (24 - 8 * i));
}

static int decode(const unsigned char *data, size_t len, rt_image *img, char *err, size_t errlen)
{
    return rt_image_decode(data, len, img, err, errlen, NULL, 0);
}

/* Number of directory entries other than . and .. */
static int count_entries(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) return -1;
    int n = 0;
    struct dirent *e;
    while ((e = readdir(d)))
        if (strcmp(e->d_name, ".") != 0 && strcmp(e->d_name, "..") != 0) n++;
    closedir(d);
    return n;
}

static int write_text_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    fputs(text, f);
    return fclose(f);
}

/* The whole file, NUL-terminated; NULL if it cannot be read. */
static char *read_text_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 4096, n = 0;
    char *buf = malloc(cap);
    size_t got;
    while (buf && (got = fread(buf + n, 1, cap - n - 1, f)) > 0) {
        n += got;
        if (cap - n - 1 == 0) {
            char *grown = realloc(buf, cap * 2);
            if (!grown) {
                free(buf);
                buf = NULL;
                break;
            }
            buf = grown;
            cap *= 2;
        }
    }
    fclose(f);
    if (!buf) return NULL;
    buf[n] = '\0';
    if (len) *len = n;
    return buf;
}

/* ---- rt_to_8bit and rt_image_format_from_path ---------------------------- */

static void test_to_8bit(tally *t)
{
    CHECK(t, rt_to_8bit(0.0f) == 0, "0 -> 0");
    CHECK(t, rt_to_8bit(1.0f) == 255, "1 -> 255");
    CHECK(t, rt_to_8bit(0.5f) == 128, "0.5 -> 128 (127.5 rounds up), got %u", rt_to_8bit(0.5f));
    CHECK(t, rt_to_8bit(-0.5f) == 0, "negative -> 0");
    CHECK(t, rt_to_8bit(-INFINITY) == 0, "-inf -> 0");
    CHECK(t, rt_to_8bit(1.5f) == 255, ">1 -> 255");
    CHECK(t, rt_to_8bit(INFINITY) == 255, "inf -> 255");
    CHECK(t, rt_to_8bit(NAN) == 0, "NaN -> 0");
    CHECK(t, rt_to_8bit(1.0f / 255.0f) == 1, "1/255 -> 1");
    CHECK(t, rt_to_8bit(0.4f / 255.0f) == 0, "0.4/255 -> 0");
    CHECK(t, rt_to_8bit(0.6f / 255.0f) == 1, "0.6/255 -> 1");
    int exact = 1;
    for (int k = 0; k < 256; k++) exact &= rt_to_8bit((float)k / 255.0f) == k;
    CHECK(t, exact, "k/255 -> k for every k");
}

static void test_format_from_path(tally *t)
{
    CHECK(t, rt_image_format_from_path("a.bmp") == RT_FMT_BMP, "a.bmp");
    CHECK(t, rt_image_format_from_path("dir/A.BMP") == RT_FMT_BMP, "upper case");
    CHECK(t, rt_image_format_from_path("x.ppm") == RT_FMT_PPM, "ppm");
    CHECK(t, rt_image_format_from_path("x.Png") == RT_FMT_PNG, "png");
    CHECK(t, rt_image_format_from_path("/tmp/x.pfm") == RT_FMT_PFM, "pfm");
    CHECK(t, rt_image_format_from_path("x.jpg") == RT_FMT_UNKNOWN, "jpg");
    CHECK(t, rt_image_format_from_path("x") == RT_FMT_UNKNOWN, "no extension");
    CHECK(t, rt_image_format_from_path("dir.png/x") == RT_FMT_UNKNOWN, "dot in the directory");
    CHECK(t, rt_image_format_from_path("x.png.tmp") == RT_FMT_UNKNOWN, "last extension counts");
    CHECK(t, rt_image_format_from_path("") == RT_FMT_UNKNOWN, "empty");
}

/* ---- encoders ------------------------------------------------------------- */

static void test_round_trips(tally *t)
{
    static const int sizes[][2] = {{1, 1}, {3, 2}, {5, 7}, {2, 3}, {30, 4}};
    static const rt_image_format formats[] = {RT_FMT_BMP, RT_FMT_PPM, RT_FMT_PNG};
    static const char *names[] = {"BMP", "PPM", "PNG"};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        int w = sizes[s][0], h = sizes[s][1];
        float *rgb = make_picture(w, h);
        for (size_t f = 0; f < 3; f++) {
            unsigned char *data = NULL;
            size_t len = 0;
            char err[256] = "";
            int rc = rt_image_encode(formats[f], w, h, rgb, &data, &len, err, sizeof err);
            CHECK(t, rc == 0 && data && len > 0, "%s encode %dx%d: %s", names[f], w, h, err);
            rt_image img;
            rc = decode(data, len, &img, err, sizeof err);
            CHECK(t, rc == 0, "%s decode %dx%d: %s", names[f], w, h, err);
            int bad = count_mismatches(&img, rgb, w, h);
            CHECK(t, bad == 0, "%s %dx%d round trip: %d values differ", names[f], w, h, bad);
            rt_image_free(&img);
            free(data);
        }
        free(rgb);
    }
}

static void test_bmp_layout(tally *t)
{
    int w = 3, h = 2;
    float *rgb = make_picture(w, h);
    unsigned char *bmp;
    size_t len;
    char err[256] = "";
    CHECK(t, rt_image_encode(RT_FMT_BMP, w, h, rgb, &bmp, &len, err, sizeof err) == 0, "encode: %s", err);
    uint32_t stride = 12; /* 3 * 3 = 9 bytes, padded to 12 */
    CHECK(t, len == 54 + stride * 2, "BMP size %zu", len);
    CHECK(t, bmp[0] == 'B' && bmp[1] == 'M', "BM magic");
    CHECK(t, u32le(bmp + 2) == len, "file size field");
    CHECK(t, u32le(bmp + 10) == 54, "pixel offset");
    CHECK(t, u32le(bmp + 14) == 40, "BITMAPINFOHEADER");
    CHECK(t, u32le(bmp + 18) == 3 && u32le(bmp + 22) == 2, "positive size (bottom-up)");
    CHECK(t, (bmp[28] | bmp[29] << 8) == 24 && u32le(bmp + 30) == 0, "24-bit BI_RGB");
    /* the last row in the file is the top row in memory, stored B G R */
    const unsigned char *top = bmp + 54 + stride;
    const unsigned char *bottom = bmp + 54;
    int ok = 1;
    for (int x = 0; x < w; x++)
        for (int c = 0; c < 3; c++) {
            ok &= top[3 * x + (2 - c)] == rt_to_8bit(rgb[3 * x + c]);
            ok &= bottom[3 * x + (2 - c)] == rt_to_8bit(rgb[3 * (w + x) + c]);
        }
    CHECK(t, ok, "BMP rows bottom-up, BGR");
    CHECK(t, top[9] == 0 && top[10] == 0 && top[11] == 0, "row padding is zero");
    free(bmp);
    free(rgb);
}

static void test_ppm_layout(tally *t)
{
    int w = 3, h = 2;
    float *rgb = make_picture(w, h);
    unsigned char *ppm;
    size_t len;
    char err[256] = "";
    CHECK(t, rt_image_encode(RT_FMT_PPM, w, h, rgb, &ppm, &len, err, sizeof err) == 0, "encode: %s", err);
    char *text = malloc(len + 1);
    memcpy(text, ppm, len);
    text[len] = '\0';
    CHECK(t, strncmp(text, "P3\n3 2\n255\n", 11) == 0, "P3 header: %.11s", text);
    /* the first values are the top row */
    unsigned r, g, b;
    CHECK(t, sscanf(text + 11, "%u %u %u", &r, &g, &b) == 3 && r == rt_to_8bit(rgb[0]) &&
                 g == rt_to_8bit(rgb[1]) && b == rt_to_8bit(rgb[2]),
          "first PPM values are pixel (0,0)");
    free(text);
    free(ppm);
    free(rgb);

    /* lines stay under 70 characters, also for a wide image */
    w = 41;
    h = 3;
    rgb = malloc(sizeof *rgb * (size_t)w * h * 3);
    for (int i = 0; i < w * h * 3; i++) rgb[i] = 1.0f; /* "255" everywhere */
    CHECK(t, rt_image_encode(RT_FMT_PPM, w, h, rgb, &ppm, &len, err, sizeof err) == 0, "encode wide");
    size_t longest = 0, line = 0;
    for (size_t i = 0; i < len; i++) {
        if (ppm[i] == '\n') {
            if (line > longest) longest = line;
            line = 0;
        } else {
            line++;
        }
    }
    CHECK(t, longest < 70 && len > 0 && ppm[len - 1] == '\n', "longest PPM line %zu", longest);
    rt_image img;
    CHECK(t, decode(ppm, len, &img, err, sizeof err) == 0 && count_mismatches(&img, rgb, w, h) == 0,
          "wide PPM round trip: %s", err);
    rt_image_free(&img);
    free(ppm);
    free(rgb);
}

/* Walks the PNG chunks: the header is 8-bit RGB and there is no colour-space
 * chunk (values are stored with no gamma). */
static void test_png_layout(tally *t)
{
    float rgb[3 * 2] = {0.0f, 0.5f, 1.0f, 0.25f, 0.75f, 2.0f};
    unsigned char *png;
    size_t len;
    char err[256] = "";
    CHECK(t, rt_image_encode(RT_FMT_PNG, 2, 1, rgb, &png, &len, err, sizeof err) == 0, "encode: %s", err);
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    CHECK(t, len > 33 && memcmp(png, sig, 8) == 0, "PNG signature");
    CHECK(t, memcmp(png + 12, "IHDR", 4) == 0 && png[24] == 8 && png[25] == 2 && png[28] == 0,
          "IHDR: 8-bit RGB, not interlaced");
    int colour_space_chunks = 0, saw_iend = 0;
    for (size_t pos = 8; pos + 12 <= len;) {
        uint32_t n = (uint32_t)png[pos] << 24 | (uint32_t)png[pos + 1] << 16 |
                     (uint32_t)png[pos + 2] << 8 | png[pos + 3];
        const unsigned char *type = png + pos + 4;
        if (!memcmp(type, "gAMA", 4) || !memcmp(type, "sRGB", 4) || !memcmp(type, "iCCP", 4) ||
            !memcmp(type, "cHRM", 4))
            colour_space_chunks++;
        if (!memcmp(type, "IEND", 4)) saw_iend = 1;
        pos += 12 + (size_t)n;
    }
    CHECK(t, colour_space_chunks == 0 && saw_iend, "no gamma/colour-space chunk; IEND present");
    free(png);
}

static void test_pfm_bytes(tally *t)
{
    /* 2x2, row 0 on top: (2.5, -1, 0) (0.5, 1, 1e-3) / (3, 4, 5) (-0, 100, 0.25) */
    float rgb[12] = {2.5f, -1.0f, 0.0f, 0.5f, 1.0f, 1e-3f, 3.0f, 4.0f, 5.0f, -0.0f, 100.0f, 0.25f};
    unsigned char *pfm;
    size_t len;
    char err[256] = "";
    CHECK(t, rt_image_encode(RT_FMT_PFM, 2, 2, rgb, &pfm, &len, err, sizeof err) == 0, "encode: %s", err);
    static const char header[] = "PF\n2 2\n-1.0\n";
    size_t hl = sizeof header - 1;
    CHECK(t, len == hl + 48, "PFM size %zu", len);
    CHECK(t, len >= hl && memcmp(pfm, header, hl) == 0, "PFM header");
    int ok = len == hl + 48;
    for (int fy = 0; ok && fy < 2; fy++) { /* file row 0 = bottom row = memory row 1 */
        const float *src = rgb + (1 - fy) * 6;
        for (int i = 0; i < 6; i++) {
            uint32_t bits;
            memcpy(&bits, &src[i], 4);
            const unsigned char *p = pfm + hl + (size_t)fy * 24 + (size_t)i * 4;
            ok &= p[0] == (bits & 0xff) && p[1] == ((bits >> 8) & 0xff) &&
                  p[2] == ((bits >> 16) & 0xff) && p[3] == (bits >> 24);
        }
    }
    CHECK(t, ok, "PFM floats little-endian, bottom row first, unclamped");
    /* 2.5 is 0x40200000: bytes 00 00 20 40, in the second file row */
    CHECK(t, len == hl + 48 && memcmp(pfm + hl + 24, "\x00\x00\x20\x40\x00\x00\x80\xbf", 8) == 0,
          "2.5 and -1 bytes");
    free(pfm);
}

static void test_encode_errors(tally *t)
{
    float rgb[3] = {0};
    unsigned char *data = (unsigned char *)"x";
    size_t len = 7;
    char err[256] = "";
    CHECK(t, rt_image_encode(RT_FMT_BMP, 0, 1, rgb, &data, &len, err, sizeof err) == -1 &&
                 data == NULL && len == 0 && err[0],
          "0 width fails");
    CHECK(t, rt_image_encode(RT_FMT_PNG, 1, -3, rgb, &data, &len, err, sizeof err) == -1, "negative height");
    CHECK(t, rt_image_encode(RT_FMT_PPM, 70000, 1, rgb, &data, &len, err, sizeof err) == -1 &&
                 strstr(err, "too large"),
          "too wide: %s", err);
    CHECK(t, rt_image_encode(RT_FMT_PFM, 65536, 65536, rgb, &data, &len, err, sizeof err) == -1,
          "too many pixels");
    CHECK(t, rt_image_encode(RT_FMT_UNKNOWN, 1, 1, rgb, &data, &len, err, sizeof err) == -1,
          "unknown format");
    CHECK(t, rt_image_encode(RT_FMT_BMP, 1, 1, NULL, &data, &len, err, sizeof err) == -1, "no pixels");
}

/* ---- rt_image_write --------------------------------------------------------- */

static void test_write_files(tally *t)
{
    char dir[] = "/tmp/rt_test_image.XXXXXX";
    if (!mkdtemp(dir)) {
        CHECK(t, 0, "mkdtemp failed");
        return;
    }
    char path[512], err[512];
    float *rgb = make_picture(5, 7);

    /* a missing directory: an error that says so, and nothing created */
    snprintf(path, sizeof path, "%s/missing/out.png", dir);
    err[0] = '\0';
    CHECK(t, rt_image_write(path, 5, 7, rgb, err, sizeof err) == -1, "missing directory fails");
    CHECK(t, strstr(err, path) && strstr(err, "does not exist"), "message: %s", err);
    CHECK(t, count_entries(dir) == 0, "nothing created for a missing directory");

    /* unknown extension: the listed types, nothing created */
    snprintf(path, sizeof path, "%s/x.jpg", dir);
    CHECK(t, rt_image_write(path, 5, 7, rgb, err, sizeof err) == -1, "jpg fails");
    char expected[600];
    snprintf(expected, sizeof expected, "unsupported image type '%s' (use .bmp, .ppm, .png or .pfm)", path);
    CHECK(t, strcmp(err, expected) == 0, "message: %s", err);
    CHECK(t, count_entries(dir) == 0, "nothing created for .jpg");

    /* success, in each format: only the destination is left, and it reads back */
    static const char *exts[] = {"bmp", "ppm", "png", "pfm"};
    mode_t mask = umask(022);
    umask(mask);
    for (int i = 0; i < 4; i++) {
        snprintf(path, sizeof path, "%s/out.%s", dir, exts[i]);
        err[0] = '\0';
        CHECK(t, rt_image_write(path, 5, 7, rgb, err, sizeof err) == 0, "write %s: %s", path, err);
        CHECK(t, count_entries(dir) == i + 1, "no temp file left after writing %s", exts[i]);
        struct stat st;
        CHECK(t, stat(path, &st) == 0 && (st.st_mode & 0777) == (0666 & ~mask),
              "new file mode %o", (unsigned)(st.st_mode & 0777));
        if (i == 3) continue; /* PFM is not read */
        rt_image img;
        char warn[256];
        CHECK(t, rt_image_read(path, &img, err, sizeof err, warn, sizeof warn) == 0 &&
                     count_mismatches(&img, rgb, 5, 7) == 0 && warn[0] == '\0',
              "read back %s: %s", path, err);
        rt_image_free(&img);
    }

    /* overwriting keeps the destination's permissions */
    snprintf(path, sizeof path, "%s/out.bmp", dir);
    chmod(path, 0640);
    CHECK(t, rt_image_write(path, 1, 1, rgb, err, sizeof err) == 0, "overwrite: %s", err);
    struct stat st;
    CHECK(t, stat(path, &st) == 0 && (st.st_mode & 0777) == 0640 && st.st_size == 58,
          "overwritten file: mode %o size %lld", (unsigned)(st.st_mode & 0777), (long long)st.st_size);

    /* failing writes leave an existing destination untouched */
    snprintf(path, sizeof path, "%s/keep.jpg", dir);
    write_text_file(path, "original");
    CHECK(t, rt_image_write(path, 5, 7, rgb, err, sizeof err) == -1, "jpg over existing fails");
    char *text = read_text_file(path, NULL);
    CHECK(t, text && strcmp(text, "original") == 0, "existing .jpg untouched");
    free(text);
    snprintf(path, sizeof path, "%s/keep.png", dir);
    write_text_file(path, "original");
    CHECK(t, rt_image_write(path, 0, 7, rgb, err, sizeof err) == -1 && strstr(err, path),
          "bad size fails: %s", err);
    text = read_text_file(path, NULL);
    CHECK(t, text && strcmp(text, "original") == 0, "existing .png untouched");
    free(text);
    int before = count_entries(dir);

    /* the destination is a directory: rename fails, the temp file is removed */
    snprintf(path, sizeof path, "%s/sub.ppm", dir);
    mkdir(path, 0755);
    CHECK(t, rt_image_write(path, 5, 7, rgb, err, sizeof err) == -1 && strstr(err, path),
          "writing over a directory fails: %s", err);
    CHECK(t, count_entries(dir) == before + 1, "no temp file left after a failed rename");
    rmdir(path);

    /* a relative path with no directory part works too (temp in cwd) */
    char cwd[512];
    if (getcwd(cwd, sizeof cwd) && chdir(dir) == 0) {
        CHECK(t, rt_image_write("plain.ppm", 2, 2, rgb, err, sizeof err) == 0, "plain name: %s", err);
        CHECK(t, count_entries(".") == before + 1, "no temp file in cwd");
        unlink("plain.ppm");
        CHECK(t, chdir(cwd) == 0, "chdir back");
    }

    /* clean up */
    DIR *d = opendir(dir);
    struct dirent *e;
    while (d && (e = readdir(d))) {
        if (e->d_name[0] == '.' && (e->d_name[1] == '\0' || strcmp(e->d_name, "..") == 0)) continue;
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        unlink(path);
    }
    if (d) closedir(d);
    CHECK(t, rmdir(dir) == 0, "temp directory empty at the end");
    free(rgb);
}

static void test_read_errors(tally *t)
{
    rt_image img;
    char err[512] = "", warn[64];
    const char *missing = "/tmp/rt_test_image_no_such_file.bmp";
    CHECK(t, rt_image_read(missing, &img, err, sizeof err, warn, sizeof warn) == -1 &&
                 strstr(err, missing) && img.rgb == NULL,
          "missing file: %s", err);
    CHECK(t, rt_image_read("/tmp", &img, err, sizeof err, NULL, 0) == -1 && strstr(err, "directory"),
          "directory: %s", err);
}

/* ---- hand-made BMPs ------------------------------------------------------- */

/* A BMP with a 40-byte header, `bits` per pixel, `colours` palette entries
 * (BGRA each, from `palette`), rows given bottom-up as stored. Returns the
 * length; the buffer is malloc'ed. */
static size_t make_bmp(unsigned char **out, int32_t w, int32_t h, int bits, uint32_t compression,
                       const unsigned char *palette, uint32_t colours, const unsigned char *rows,
                       size_t row_bytes_total)
{
    size_t offset = 54 + 4 * (size_t)colours;
    size_t len = offset + row_bytes_total;
    unsigned char *b = calloc(1, len);
    b[0] = 'B';
    b[1] = 'M';
    put_u32le(b + 2, (uint32_t)len);
    put_u32le(b + 10, (uint32_t)offset);
    put_u32le(b + 14, 40);
    put_u32le(b + 18, (uint32_t)w);
    put_u32le(b + 22, (uint32_t)h);
    put_u16le(b + 26, 1);
    put_u16le(b + 28, (uint32_t)bits);
    put_u32le(b + 30, compression);
    put_u32le(b + 46, colours);
    if (colours) memcpy(b + 54, palette, 4 * (size_t)colours);
    memcpy(b + offset, rows, row_bytes_total);
    *out = b;
    return len;
}

static int pixel_is(const rt_image *img, int x, int y, int r, int g, int b)
{
    const float *p = img->rgb + ((size_t)y * img->width + x) * 3;
    return p[0] == r / 255.0f && p[1] == g / 255.0f && p[2] == b / 255.0f;
}

static void test_bmp_8bit(tally *t)
{
    unsigned char grey[256 * 4];
    for (int i = 0; i < 256; i++) {
        grey[4 * i] = grey[4 * i + 1] = grey[4 * i + 2] = (unsigned char)i;
        grey[4 * i + 3] = 0;
    }
    /* 3x2, rows of 3 bytes padded to 4; bottom row first */
    unsigned char rows[8] = {10, 20, 30, 0, 200, 255, 0, 0};
    unsigned char *bmp;
    size_t len = make_bmp(&bmp, 3, 2, 8, 0, grey, 256, rows, sizeof rows);
    rt_image img;
    char err[256] = "", warn[256] = "x";
    int rc = rt_image_decode(bmp, len, &img, err, sizeof err, warn, sizeof warn);
    CHECK(t, rc == 0 && img.width == 3 && img.height == 2, "8-bit grey BMP: %s", err);
    CHECK(t, rc == 0 && pixel_is(&img, 0, 0, 200, 200, 200) && pixel_is(&img, 1, 0, 255, 255, 255) &&
                 pixel_is(&img, 2, 0, 0, 0, 0) && pixel_is(&img, 0, 1, 10, 10, 10) &&
                 pixel_is(&img, 2, 1, 30, 30, 30),
          "8-bit grey values, bottom-up");
    CHECK(t, warn[0] == '\0', "no warning for a grey palette: %s", warn);
    rt_image_free(&img);
    free(bmp);

    /* a colour palette of 2 entries: red channel, with a warning; index 2 is past it: black */
    unsigned char colour[8] = {50, 60, 70, 0, 1, 2, 3, 0}; /* B G R A */
    unsigned char rows2[4] = {0, 1, 2, 0};
    len = make_bmp(&bmp, 3, -1, 8, 0, colour, 2, rows2, sizeof rows2);
    rc = rt_image_decode(bmp, len, &img, err, sizeof err, warn, sizeof warn);
    CHECK(t, rc == 0 && pixel_is(&img, 0, 0, 70, 70, 70) && pixel_is(&img, 1, 0, 3, 3, 3) &&
                 pixel_is(&img, 2, 0, 0, 0, 0),
          "colour palette -> red channel: %s", err);
    CHECK(t, strstr(warn, "colour palette") != NULL, "colour palette warning: '%s'", warn);
    rt_image_free(&img);
    free(bmp);

    /* a short grey palette with "colours used" 0: the pixel offset says how long it is */
    unsigned char rows4[4] = {3, 0, 1, 0};
    len = make_bmp(&bmp, 3, 1, 8, 0, grey + 4 * 100, 4, rows4, sizeof rows4);
    put_u32le(bmp + 46, 0);
    rc = rt_image_decode(bmp, len, &img, err, sizeof err, warn, sizeof warn);
    CHECK(t, rc == 0 && pixel_is(&img, 0, 0, 103, 103, 103) && pixel_is(&img, 2, 0, 101, 101, 101) &&
                 warn[0] == '\0',
          "short palette with colours used 0: %s", err);
    rt_image_free(&img);
    free(bmp);

    /* 1-bit, top-down (negative height) */
    unsigned char bw[8] = {0, 0, 0, 0, 255, 255, 255, 0};
    unsigned char rows3[8] = {0xA0, 0, 0, 0, 0x40, 0, 0, 0}; /* 101 / 010 */
    len = make_bmp(&bmp, 3, -2, 1, 0, bw, 2, rows3, sizeof rows3);
    rc = rt_image_decode(bmp, len, &img, err, sizeof err, warn, sizeof warn);
    CHECK(t, rc == 0 && pixel_is(&img, 0, 0, 255, 255, 255) && pixel_is(&img, 1, 0, 0, 0, 0) &&
                 pixel_is(&img, 2, 0, 255, 255, 255) && pixel_is(&img, 1, 1, 255, 255, 255) &&
                 pixel_is(&img, 0, 1, 0, 0, 0),
          "1-bit top-down BMP: %s", err);
    rt_image_free(&img);
    free(bmp);
}

static void test_bmp_other_depths(tally *t)
{
    unsigned char *bmp;
    rt_image img;
    char err[256] = "";
    /* 32-bit BI_RGB, 2x1: B G R X */
    unsigned char rows32[8] = {1, 2, 3, 99, 255, 128, 0, 7};
    size_t len = make_bmp(&bmp, 2, 1, 32, 0, NULL, 0, rows32, sizeof rows32);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 3, 2, 1) &&
                 pixel_is(&img, 1, 0, 0, 128, 255),
          "32-bit BMP: %s", err);
    rt_image_free(&img);
    free(bmp);

    /* 24-bit top-down 1x2 */
    unsigned char rows24[8] = {10, 20, 30, 0, 40, 50, 60, 0};
    len = make_bmp(&bmp, 1, -2, 24, 0, NULL, 0, rows24, sizeof rows24);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 30, 20, 10) &&
                 pixel_is(&img, 0, 1, 60, 50, 40),
          "24-bit top-down BMP: %s", err);
    rt_image_free(&img);
    free(bmp);

    /* RLE is refused with a clear message */
    len = make_bmp(&bmp, 1, 1, 8, 1, rows24, 1, rows24, 4);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "RLE8"), "RLE: %s", err);
    free(bmp);
}

static void test_bmp_malformed(tally *t)
{
    unsigned char *bmp;
    rt_image img;
    char err[256] = "";
    unsigned char rows[64] = {0};
    size_t len = make_bmp(&bmp, 4, 4, 24, 0, NULL, 0, rows, 48);

    put_u32le(bmp + 18, 70000);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "too large"), "wide: %s", err);
    put_u32le(bmp + 18, 65536);
    put_u32le(bmp + 22, 65536);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "too large"), "2^32 px: %s", err);
    put_u32le(bmp + 22, 0x80000000u); /* INT32_MIN */
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1, "INT32_MIN height: %s", err);
    put_u32le(bmp + 18, 0);
    put_u32le(bmp + 22, 4);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "bad BMP image size"),
          "zero width: %s", err);
    put_u32le(bmp + 18, 4);
    put_u32le(bmp + 10, 0xfffffff0u);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "truncated BMP"),
          "huge offset: %s", err);
    put_u32le(bmp + 10, 54);
    put_u32le(bmp + 14, 0xffffffffu);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "truncated BMP"),
          "huge header: %s", err);
    put_u32le(bmp + 14, 12);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "header"), "OS/2: %s", err);
    put_u32le(bmp + 14, 40);
    put_u16le(bmp + 28, 7);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "bit depth 7"), "7 bits: %s", err);
    put_u16le(bmp + 28, 24);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == 0, "restored header decodes: %s", err);
    rt_image_free(&img);

    /* the message of a truncated file names where the pixels end */
    CHECK(t, decode(bmp, len - 20, &img, err, sizeof err) == -1 &&
                 strcmp(err, "truncated BMP: pixel data ends at byte 102 of 82") == 0,
          "truncated: %s", err);
    free(bmp);

    /* an 8-bit BMP whose palette runs past the end */
    unsigned char palette[16] = {0};
    len = make_bmp(&bmp, 2, 2, 8, 0, palette, 4, rows, 8);
    put_u32le(bmp + 46, 200);
    CHECK(t, decode(bmp, len, &img, err, sizeof err) == -1 && strstr(err, "palette ends"),
          "palette past the end: %s", err);
    free(bmp);
}

/* ---- PPM variants ------------------------------------------------------------ */

static void test_ppm_variants(tally *t)
{
    rt_image img;
    char err[256] = "";
    const char *p3 = "P3 # comment\n# another\n2 1 # size\n 15\n0 15 5\n\t15 0 # x\n 10\n";
    CHECK(t, decode((const unsigned char *)p3, strlen(p3), &img, err, sizeof err) == 0 &&
                 img.width == 2 && img.height == 1 && img.rgb[1] == 1.0f && img.rgb[2] == 5 / 15.0f &&
                 img.rgb[5] == 10 / 15.0f,
          "P3 with comments and maxval 15: %s", err);
    rt_image_free(&img);

    const char *over = "P3\n1 1\n255\n0 256 0\n";
    CHECK(t, decode((const unsigned char *)over, strlen(over), &img, err, sizeof err) == -1 &&
                 strstr(err, "larger than maxval"),
          "value over maxval: %s", err);
    const char *over1 = "P3\n1 1\n1\n0 5 0\n";
    CHECK(t, decode((const unsigned char *)over1, strlen(over1), &img, err, sizeof err) == -1 &&
                 strstr(err, "larger than maxval"),
          "value over maxval 1: %s", err);
    const char *max1 = "P3\n1 1\n1\n0 1 0\n";
    CHECK(t, decode((const unsigned char *)max1, strlen(max1), &img, err, sizeof err) == 0 &&
                 img.rgb[0] == 0.0f && img.rgb[1] == 1.0f,
          "maxval 1: %s", err);
    rt_image_free(&img);
    const char *short3 = "P3\n2 2\n255\n1 2 3 4 5 6 7 8 9 10 11";
    CHECK(t, decode((const unsigned char *)short3, strlen(short3), &img, err, sizeof err) == -1 &&
                 strstr(err, "truncated PPM"),
          "missing values: %s", err);
    const char *zero = "P3\n1 1\n0\n0 0 0\n";
    CHECK(t, decode((const unsigned char *)zero, strlen(zero), &img, err, sizeof err) == -1 &&
                 strstr(err, "maxval 0"),
          "maxval 0: %s", err);
    const char *bigmax = "P3\n1 1\n65536\n0 0 0\n";
    CHECK(t, decode((const unsigned char *)bigmax, strlen(bigmax), &img, err, sizeof err) == -1,
          "maxval 65536: %s", err);
    const char *junk = "P3\n1 x\n255\n0 0 0\n";
    CHECK(t, decode((const unsigned char *)junk, strlen(junk), &img, err, sizeof err) == -1 &&
                 strstr(err, "height"),
          "junk height: %s", err);
    const char *huge = "P6\n99999999999999999999 1\n255\n";
    CHECK(t, decode((const unsigned char *)huge, strlen(huge), &img, err, sizeof err) == -1,
          "huge width: %s", err);

    /* P6, 8-bit: 2x1 */
    unsigned char p6[] = "P6\n2 1\n255\n\x01\x02\x03\xff\x80\x00";
    size_t len = sizeof p6 - 1;
    CHECK(t, decode(p6, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 1, 2, 3) &&
                 pixel_is(&img, 1, 0, 255, 128, 0),
          "P6 8-bit: %s", err);
    rt_image_free(&img);
    CHECK(t, decode(p6, len - 1, &img, err, sizeof err) == -1 &&
                 strcmp(err, "truncated PPM: pixel data ends at byte 17 of 16") == 0,
          "P6 truncated: %s", err);

    /* P6, 16-bit big-endian: 1x1 */
    unsigned char p16[] = "P6 1 1 65535\n\xff\xff\x80\x00\x00\x01";
    CHECK(t, decode(p16, sizeof p16 - 1, &img, err, sizeof err) == 0 && img.rgb[0] == 1.0f &&
                 img.rgb[1] == 32768.0f / 65535.0f && img.rgb[2] == 1.0f / 65535.0f,
          "P6 16-bit: %s", err);
    rt_image_free(&img);
}

/* ---- hand-made PNGs (stored deflate blocks, so independent of libpng's writer) */

static uint32_t crc32_of(const unsigned char *p, size_t n)
{
    uint32_t crc = 0xffffffffu;
    for (size_t i = 0; i < n; i++) {
        crc ^= p[i];
        for (int k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xffffffffu;
}

static size_t add_chunk(unsigned char *out, const char *type, const unsigned char *data, uint32_t n)
{
    put_u32be(out, n);
    memcpy(out + 4, type, 4);
    if (n) memcpy(out + 8, data, n);
    put_u32be(out + 8 + n, crc32_of(out + 4, 4 + (size_t)n));
    return 12 + (size_t)n;
}

/* raw: the filtered scanlines (filter byte 0 + row), at most 65535 bytes */
static size_t make_png(unsigned char *out, uint32_t w, uint32_t h, int depth, int colour,
                       const unsigned char *plte, uint32_t plte_len, const unsigned char *raw,
                       uint32_t raw_len)
{
    static const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    memcpy(out, sig, 8);
    size_t pos = 8;
    unsigned char ihdr[13] = {0};
    put_u32be(ihdr, w);
    put_u32be(ihdr + 4, h);
    ihdr[8] = (unsigned char)depth;
    ihdr[9] = (unsigned char)colour;
    pos += add_chunk(out + pos, "IHDR", ihdr, 13);
    if (plte) pos += add_chunk(out + pos, "PLTE", plte, plte_len);
    unsigned char z[70000];
    z[0] = 0x78;
    z[1] = 0x01;
    z[2] = 0x01; /* final stored block */
    put_u16le(z + 3, raw_len);
    put_u16le(z + 5, ~raw_len & 0xffff);
    memcpy(z + 7, raw, raw_len);
    uint32_t a = 1, b = 0;
    for (uint32_t i = 0; i < raw_len; i++) {
        a = (a + raw[i]) % 65521;
        b = (b + a) % 65521;
    }
    put_u32be(z + 7 + raw_len, b << 16 | a);
    pos += add_chunk(out + pos, "IDAT", z, 7 + raw_len + 4);
    pos += add_chunk(out + pos, "IEND", NULL, 0);
    return pos;
}

/* The texel budget, checked from the header before anything is decoded. */
static void test_texel_budget(tally *t)
{
    unsigned char png[256];
    rt_image img;
    char err[512] = "", warn[256];
    unsigned char grey[] = {0, 10, 20, 0, 30, 40};
    size_t len = make_png(png, 2, 2, 8, 0, NULL, 0, grey, sizeof grey);
    CHECK(t, rt_image_decode_budget(png, len, 3, &img, err, sizeof err, warn, sizeof warn) == -2 &&
                 strstr(err, "PNG image 2x2 has 4 texels, over the limit of 3 texels") && !img.rgb,
          "PNG over budget: %s", err);
    CHECK(t, rt_image_decode_budget(png, len, 4, &img, err, sizeof err, warn, sizeof warn) == 0 && img.width == 2,
          "PNG at budget: %s", err);
    rt_image_free(&img);
    const char *ppm = "P3\n3 1\n255\n1 2 3 4 5 6 7 8 9\n";
    CHECK(t, rt_image_decode_budget((const unsigned char *)ppm, strlen(ppm), 2, &img, err, sizeof err, warn,
                                    sizeof warn) == -2 && strstr(err, "PPM image 3x1 has 3 texels"),
          "PPM over budget: %s", err);
    unsigned char *bmp;
    unsigned char rows[48] = {0};
    len = make_bmp(&bmp, 4, 4, 24, 0, NULL, 0, rows, sizeof rows);
    CHECK(t, rt_image_decode_budget(bmp, len, 15, &img, err, sizeof err, warn, sizeof warn) == -2 &&
                 strstr(err, "BMP image 4x4 has 16 texels"),
          "BMP over budget: %s", err);
    free(bmp);

    /* the fuzz corpus's bomb: 16384x16384 1-bit in 32 KB, over the default budget, never decoded */
    FILE *f = fopen("tests/fuzz/regressions/image/png-bomb-16384x16384-1bit.png", "rb");
    unsigned char *bomb = malloc(65536);
    size_t n = f && bomb ? fread(bomb, 1, 65536, f) : 0;
    if (f) fclose(f);
    CHECK(t, n > 30000 && n < 65536, "bomb read: %zu bytes", n);
    CHECK(t, rt_image_decode(bomb, n, &img, err, sizeof err, warn, sizeof warn) == -2 &&
                 strstr(err, "PNG image 16384x16384 has 268435456 texels, over the limit of 16777216 texels") &&
                 !img.rgb,
          "bomb: %s", err);
    free(bomb);
}

static unsigned long long bytes_read_so_far(void) /* rchar of /proc/self/io; 0 where there is none */
{
    FILE *f = fopen("/proc/self/io", "r");
    unsigned long long v = 0;
    if (f) {
        if (fscanf(f, "rchar: %llu", &v) != 1) v = 0;
        fclose(f);
    }
    return v;
}

/* Files: a FIFO does not block; a huge sparse file is read as far as its header says. */
static void test_read_hostile_files(tally *t)
{
    char dir[] = "/tmp/rt_test_image_XXXXXX", path[256], fifo[256];
    CHECK(t, mkdtemp(dir) != NULL, "mkdtemp");
    snprintf(path, sizeof path, "%s/big.bmp", dir);
    snprintf(fifo, sizeof fifo, "%s/fifo.png", dir);
    rt_image img;
    char err[512] = "", warn[256];
    unsigned long long id[2] = {0, 0};

    CHECK(t, mkfifo(fifo, 0600) == 0, "mkfifo");
    CHECK(t, rt_image_read_file(fifo, 0, &img, id, err, sizeof err, warn, sizeof warn) == -1 && strstr(err, "FIFO"),
          "FIFO: %s", err);

    unsigned char *bmp;
    unsigned char rows[48];
    for (int i = 0; i < 48; i++) rows[i] = (unsigned char)(i * 5);
    size_t len = make_bmp(&bmp, 4, 4, 24, 0, NULL, 0, rows, sizeof rows);
    FILE *f = fopen(path, "wb");
    CHECK(t, f && fwrite(bmp, 1, len, f) == len, "write BMP");
    if (f) fclose(f);
    free(bmp);
    CHECK(t, truncate(path, (off_t)1 << 31) == 0, "truncate to 2 GiB"); /* sparse */
    unsigned long long before = bytes_read_so_far();
    CHECK(t, rt_image_read_file(path, 0, &img, id, err, sizeof err, warn, sizeof warn) == 0 && img.width == 4 &&
                 pixel_is(&img, 0, 3, 10, 5, 0), /* the first pixel stored (B G R) is the bottom left */
          "sparse BMP: %s", err);
    unsigned long long read = bytes_read_so_far() - before;
    CHECK(t, before == 0 || read < (1 << 20), "sparse BMP: %llu bytes read", read);
    struct stat st;
    CHECK(t, stat(path, &st) == 0 && id[0] == (unsigned long long)st.st_dev && id[1] == (unsigned long long)st.st_ino,
          "identity of the file read");
    rt_image_free(&img);

    /* over the budget: refused after the header, not read further */
    before = bytes_read_so_far();
    CHECK(t, rt_image_read_file(path, 15, &img, NULL, err, sizeof err, warn, sizeof warn) == -2 &&
                 strstr(err, "16 texels, over the limit of 15"),
          "budget from the file's header: %s", err);
    read = bytes_read_so_far() - before;
    CHECK(t, before == 0 || read <= 65536 + 4096, "budget: %llu bytes read", read);
    unlink(path);
    unlink(fifo);
    CHECK(t, rmdir(dir) == 0, "temp directory empty at the end");
}

/* Bytes in memory go through the file reader's checks: the header first, then only what the
 * format needs (raw: those bytes), the texel budget from the header, the same messages. */
static void test_read_from_memory(tally *t)
{
    unsigned char *bmp;
    unsigned char rows[48];
    for (int i = 0; i < 48; i++) rows[i] = (unsigned char)(i * 5);
    size_t len = make_bmp(&bmp, 4, 4, 24, 0, NULL, 0, rows, sizeof rows);
    size_t padded = len + (1 << 20); /* trailing bytes no decoder needs */
    unsigned char *mem = calloc(1, padded);
    CHECK(t, mem != NULL, "alloc");
    if (!mem) return;
    memcpy(mem, bmp, len);
    rt_image img;
    char err[512] = "", warn[256];
    unsigned char *raw = NULL;
    size_t rawlen = 0;
    CHECK(t, rt_image_load("m.bmp", mem, padded, 0, &img, NULL, &raw, &rawlen, err, sizeof err, warn, sizeof warn) == 0 &&
                 img.width == 4 && pixel_is(&img, 0, 3, 10, 5, 0),
          "BMP from memory: %s", err);
    /* the first read (64 KiB, every header fits) covers this image: no more of the MiB is read */
    CHECK(t, raw && rawlen == 65536 && memcmp(raw, mem, rawlen) == 0, "the bytes read: %zu of %zu", rawlen, padded);
    rt_image again;
    CHECK(t, raw && rt_image_decode(raw, rawlen, &again, err, sizeof err, warn, sizeof warn) == 0 &&
                 memcmp(again.rgb, img.rgb, sizeof(float) * 48) == 0,
          "decoding the bytes read gives the image");
    rt_image_free(&again);
    rt_image_free(&img);
    free(raw);
    CHECK(t, rt_image_load("m.bmp", mem, padded, 15, &img, NULL, NULL, NULL, err, sizeof err, warn, sizeof warn) == -2 &&
                 strstr(err, "m.bmp: BMP image 4x4 has 16 texels, over the limit of 15"),
          "budget from the header in memory: %s", err);
    const char *p3 = "P3\n1 1\n255\n1 2 3\n";
    size_t big = 4096;
    char *many = calloc(1, big);
    if (many) {
        memcpy(many, p3, strlen(p3));
        memset(many + strlen(p3), ' ', big - strlen(p3));
        CHECK(t, rt_image_load("m.ppm", (unsigned char *)many, big, 0, &img, NULL, NULL, NULL, err, sizeof err, warn,
                               sizeof warn) == -1 &&
                     strstr(err, "bad PPM: 4096 bytes for 3 values"),
              "P3 longer than its values can be: %s", err);
    }
    free(many);
    free(mem);
    free(bmp);
}

static void test_png_variants(tally *t)
{
    static unsigned char png[80000];
    rt_image img;
    char err[256] = "";

    /* 8-bit grey 2x2 */
    unsigned char grey[] = {0, 0, 255, 0, 128, 7};
    size_t len = make_png(png, 2, 2, 8, 0, NULL, 0, grey, sizeof grey);
    CHECK(t, decode(png, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 0, 0, 0) &&
                 pixel_is(&img, 1, 0, 255, 255, 255) && pixel_is(&img, 0, 1, 128, 128, 128) &&
                 pixel_is(&img, 1, 1, 7, 7, 7),
          "grey PNG: %s", err);
    rt_image_free(&img);

    /* 16-bit RGB 1x1: scaled to 8 bits */
    unsigned char rgb16[] = {0, 0xff, 0xff, 0x80, 0x80, 0x00, 0x00};
    len = make_png(png, 1, 1, 16, 2, NULL, 0, rgb16, sizeof rgb16);
    CHECK(t, decode(png, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 255, 128, 0),
          "16-bit PNG: %s", err);
    rt_image_free(&img);

    /* palette, 2 bits, 3x1 */
    unsigned char plte[] = {255, 0, 0, 0, 255, 0, 0, 0, 255};
    unsigned char idx[] = {0, 0x24}; /* 00 10 01 00 */
    len = make_png(png, 3, 1, 2, 3, plte, sizeof plte, idx, sizeof idx);
    CHECK(t, decode(png, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 255, 0, 0) &&
                 pixel_is(&img, 1, 0, 0, 0, 255) && pixel_is(&img, 2, 0, 0, 255, 0),
          "palette PNG: %s", err);
    rt_image_free(&img);

    /* grey + alpha: alpha dropped */
    unsigned char ga[] = {0, 77, 0};
    len = make_png(png, 1, 1, 8, 4, NULL, 0, ga, sizeof ga);
    CHECK(t, decode(png, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 77, 77, 77),
          "grey+alpha PNG: %s", err);
    rt_image_free(&img);

    /* RGBA 1x1 */
    unsigned char rgba[] = {0, 1, 2, 3, 4};
    len = make_png(png, 1, 1, 8, 6, NULL, 0, rgba, sizeof rgba);
    CHECK(t, decode(png, len, &img, err, sizeof err) == 0 && pixel_is(&img, 0, 0, 1, 2, 3),
          "RGBA PNG: %s", err);
    rt_image_free(&img);

    /* a bad CRC in IDAT fails */
    len = make_png(png, 1, 1, 8, 6, NULL, 0, rgba, sizeof rgba);
    png[len - 12 - 1] ^= 1;
    CHECK(t, decode(png, len, &img, err, sizeof err) == -1 && strstr(err, "PNG"), "bad CRC: %s", err);

    /* a huge size with no data behind it fails before allocating it */
    len = make_png(png, 60000, 4000, 8, 2, NULL, 0, rgba, sizeof rgba);
    CHECK(t, decode(png, len, &img, err, sizeof err) == -1 && strstr(err, "cannot be stored"),
          "implausible size: %s", err);
    len = make_png(png, 70000, 1, 8, 2, NULL, 0, rgba, sizeof rgba);
    CHECK(t, decode(png, len, &img, err, sizeof err) == -1, "too wide PNG: %s", err);

    /* missing pixel rows fail */
    len = make_png(png, 1, 3, 8, 0, NULL, 0, grey, 4);
    CHECK(t, decode(png, len, &img, err, sizeof err) == -1, "short IDAT: %s", err);
}

/* ---- malformed input ----------------------------------------------------------- */

static uint32_t next_random(uint32_t *state)
{
    *state = *state * 1664525u + 1013904223u;
    return *state >> 8;
}

/* decode must either fail (-1, or -2 over the texel budget) with a message
 * and an empty image, or succeed */
static int decode_is_clean(const unsigned char *data, size_t len)
{
    rt_image img = {7, 7, (float *)1};
    char err[256] = "", warn[256];
    int rc = rt_image_decode(data, len, &img, err, sizeof err, warn, sizeof warn);
    int ok = rc == 0 ? (img.rgb && img.width > 0 && img.height > 0)
                     : ((rc == -1 || rc == -2) && err[0] && !img.rgb && img.width == 0 && img.height == 0);
    rt_image_free(&img);
    return ok;
}

static void test_malformed(tally *t)
{
    static const rt_image_format formats[] = {RT_FMT_BMP, RT_FMT_PPM, RT_FMT_PNG};
    float *rgb = make_picture(5, 7);
    uint32_t seed = 12345;
    for (int f = 0; f < 3; f++) {
        unsigned char *data;
        size_t len;
        char err[256];
        rt_image_encode(formats[f], 5, 7, rgb, &data, &len, err, sizeof err);
        /* every truncation */
        int clean = 1, failed_early = 1;
        for (size_t n = 0; n < len; n++) {
            clean &= decode_is_clean(data, n);
            rt_image img;
            if (n < len / 2 && decode(data, n, &img, err, sizeof err) == 0) {
                failed_early = 0;
                rt_image_free(&img);
            }
        }
        CHECK(t, clean, "format %d: truncations handled cleanly", f);
        CHECK(t, failed_early, "format %d: decoding half a file fails", f);
        /* random corruption of a few bytes */
        unsigned char *copy = malloc(len);
        clean = 1;
        for (int round = 0; round < 3000; round++) {
            memcpy(copy, data, len);
            int flips = 1 + (int)(next_random(&seed) % 4);
            size_t span = (round % 2 && len > 64) ? 64 : len; /* odd rounds: the header */
            for (int k = 0; k < flips; k++) copy[next_random(&seed) % span] = (unsigned char)next_random(&seed);
            clean &= decode_is_clean(copy, len);
        }
        CHECK(t, clean, "format %d: corrupted files handled cleanly", f);
        free(copy);
        free(data);
    }
    free(rgb);

    /* garbage behind each magic */
    static const char *magics[] = {"BM", "P3", "P6", "\x89PNG\r\n\x1a\n", ""};
    unsigned char junk[512];
    int clean = 1;
    for (int m = 0; m < 5; m++) {
        size_t ml = strlen(magics[m]);
        for (int round = 0; round < 500; round++) {
            size_t len = ml + next_random(&seed) % (sizeof junk - ml);
            memcpy(junk, magics[m], ml);
            for (size_t i = ml; i < len; i++) junk[i] = (unsigned char)next_random(&seed);
            clean &= decode_is_clean(junk, len);
        }
    }
    CHECK(t, clean, "garbage handled cleanly");
    rt_image img;
    char err[256];
    CHECK(t, decode((const unsigned char *)"GIF89a", 6, &img, err, sizeof err) == -1 &&
                 strstr(err, "unknown image format"),
          "GIF: %s", err);
    CHECK(t, decode(NULL, 0, &img, err, sizeof err) == -1, "empty input");
}

/* ---- the course's textures ------------------------------------------------------ */

static void test_real_textures(tally *t)
{
    static const struct {
        const char *path;
        int w, h;
    } files[] = {
        {"../shared/external-scenes/hmc-rayFiles-2015/stripes.bmp", 200, 200},
        {"../shared/external-scenes/hmc-rayFiles-2015/bump.bmp", 128, 128},
        {"../shared/external-scenes/oseifert-labs/BumpingLab/Rock.bmp", 512, 512},
        {"../shared/external-scenes/oseifert-labs/rayFiles/z.bmp", 200, 200},
    };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        size_t len;
        unsigned char *raw = (unsigned char *)read_text_file(files[i].path, &len);
        if (!raw) {
            CHECK(t, 0, "cannot open %s", files[i].path);
            continue;
        }
        unsigned bits = len >= 30 ? (unsigned)(raw[28] | raw[29] << 8) : 0;
        uint32_t header = len >= 18 ? u32le(raw + 14) : 0;
        rt_image img;
        char err[512] = "", warn[512] = "";
        int rc = rt_image_read(files[i].path, &img, err, sizeof err, warn, sizeof warn);
        CHECK(t, rc == 0 && img.width == files[i].w && img.height == files[i].h, "%s: %s",
              files[i].path, err);
        if (rc == 0) {
            /* the first bytes of pixel data (B G R) are the bottom-left pixel */
            const unsigned char *first = raw + u32le(raw + 10);
            CHECK(t, bits == 24 && pixel_is(&img, 0, img.height - 1, first[2], first[1], first[0]),
                  "%s: bottom row first", files[i].path);
            double sum[3] = {0, 0, 0};
            for (int p = 0; p < img.width * img.height; p++)
                for (int c = 0; c < 3; c++) sum[c] += img.rgb[3 * p + c];
            double n = (double)img.width * img.height;
            printf("texture %s: %dx%d, %u-bit, %u-byte header, %zu bytes, mean rgb %.3f %.3f %.3f%s%s\n",
                   files[i].path, img.width, img.height, bits, header, len, sum[0] / n, sum[1] / n,
                   sum[2] / n, warn[0] ? ", warning: " : "", warn);
        }
        rt_image_free(&img);
        free(raw);
    }
}

int main(void)
{
    tally t = {0, 0};
    test_to_8bit(&t);
    test_format_from_path(&t);
    test_round_trips(&t);
    test_bmp_layout(&t);
    test_ppm_layout(&t);
    test_png_layout(&t);
    test_pfm_bytes(&t);
    test_encode_errors(&t);
    test_write_files(&t);
    test_read_errors(&t);
    test_bmp_8bit(&t);
    test_bmp_other_depths(&t);
    test_bmp_malformed(&t);
    test_ppm_variants(&t);
    test_png_variants(&t);
    test_malformed(&t);
    test_texel_budget(&t);
    test_read_hostile_files(&t);
    test_read_from_memory(&t);
    test_real_textures(&t);
    printf("%d passed, %d failed\n", t.passed, t.failed);
    return t.failed != 0;
}
