#include "scene/lexer.h"

#include "scene/number.h"

#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void rt_lexer_init(rt_lexer *lx, const char *src, size_t len, const char *file, rt_diag *diag)
{
    memset(lx, 0, sizeof *lx);
    lx->src = src;
    lx->len = len;
    lx->line = lx->col = 1;
    lx->end_line = lx->end_col = 1;
    lx->file = file;
    lx->diag = diag;
}

/* istream >> char[] separates on every isspace character in the C locale. */
static int is_space(char c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\v' || c == '\f';
}

static void advance(rt_lexer *lx)
{
    if (lx->src[lx->pos] == '\n') {
        lx->line++;
        lx->col = 1;
    } else {
        lx->col++;
    }
    lx->pos++;
}

/* A raw token: a run of non-space bytes, pointing into the source. */
typedef struct raw_token {
    const char *s;
    size_t len;
    int line, col;
} raw_token;

/* The token begins with the two bytes a b (the comment markers). */
static int starts_with(const raw_token *t, char a, char b) { return t->len >= 2 && t->s[0] == a && t->s[1] == b; }

/* Every space byte is <= ' ': most bytes are told apart by one comparison. */
static int is_space_fast(char c) { return (unsigned char)c <= ' ' && is_space(c); }

static int next_raw(rt_lexer *lx, raw_token *t)
{
    const char *src = lx->src;
    size_t pos = lx->pos, len = lx->len;
    int line = lx->line, col = lx->col;
    for (; pos < len && is_space_fast(src[pos]); pos++) {
        if (src[pos] == '\n')
            line++, col = 1;
        else
            col++;
    }
    lx->pos = pos, lx->line = line, lx->col = col;
    if (pos >= len) return 0;
    t->s = src + pos;
    t->line = line;
    t->col = col;
    while (pos < len && !is_space_fast(src[pos])) pos++; /* no newline inside a token */
    t->len = pos - lx->pos;
    lx->col = col + (int)t->len;
    lx->pos = pos;
    return 1;
}

static void skip_rest_of_line(rt_lexer *lx)
{
    while (lx->pos < lx->len && lx->src[lx->pos] != '\n') advance(lx);
}

/* Skips to the first token beginning with the closing marker. The opening
 * token is not looked at, so a one-token open-and-close does not close
 * itself (the original's rule). */
static int skip_block_comment(rt_lexer *lx, const raw_token *open)
{
    raw_token t;
    while (next_raw(lx, &t)) {
        if (starts_with(&t, '*', '/')) return 0;
        if (starts_with(&t, '/', '*'))
            rt_diag_warn(lx->diag, lx->file, t.line, t.col, "nested block comment ignored");
    }
    rt_diag_error(lx->diag, lx->file, open->line, open->col,
                  "unterminated block comment (the '/*' here is never closed by a token "
                  "beginning with '*/')");
    return -1;
}

static rt_lex_status scan(rt_lexer *lx, rt_token *tok)
{
    if (lx->failed) return RT_LEX_ERROR;
    raw_token t;
    for (;;) {
        if (!next_raw(lx, &t)) return RT_LEX_EOF;
        if (starts_with(&t, '/', '/')) {
            skip_rest_of_line(lx);
            continue;
        }
        if (starts_with(&t, '/', '*')) {
            if (skip_block_comment(lx, &t) != 0) {
                lx->failed = 1;
                return RT_LEX_ERROR;
            }
            continue;
        }
        break;
    }
    lx->end_line = lx->line;
    lx->end_col = lx->col;
    if (t.len > RT_TOKEN_MAX) {
        rt_diag_error(lx->diag, lx->file, t.line, t.col,
                      "token too long (%zu characters; the limit is %d)", t.len, RT_TOKEN_MAX);
        lx->failed = 1;
        return RT_LEX_ERROR;
    }
    for (size_t i = 0; i < t.len; i++) { /* copied and checked in one pass */
        unsigned char c = (unsigned char)t.s[i];
        if (c < 0x20 || c == 0x7f) { /* spaces ended the token; other control bytes are no RAY text */
            rt_diag_error(lx->diag, lx->file, t.line, t.col + (int)i,
                          "unexpected byte 0x%02x (a control character; a scene is text)", c);
            lx->failed = 1;
            return RT_LEX_ERROR;
        }
        tok->text[i] = (char)c;
    }
    tok->text[t.len] = '\0';
    tok->line = t.line;
    tok->col = t.col;
    return RT_LEX_OK;
}

rt_lex_status rt_lexer_next(rt_lexer *lx, rt_token *tok)
{
    if (lx->has_ahead) {
        lx->has_ahead = 0;
        if (lx->ahead_status == RT_LEX_OK) { /* the text only: a whole rt_token is 1 KiB */
            tok->line = lx->ahead.line;
            tok->col = lx->ahead.col;
            memcpy(tok->text, lx->ahead.text, strlen(lx->ahead.text) + 1);
        }
        return lx->ahead_status;
    }
    return scan(lx, tok);
}

rt_lex_status rt_lexer_peek(rt_lexer *lx, const rt_token **tok)
{
    if (!lx->has_ahead) {
        lx->ahead_status = scan(lx, &lx->ahead);
        lx->has_ahead = 1;
    }
    *tok = &lx->ahead;
    return lx->ahead_status;
}

void rt_lexer_eof_pos(const rt_lexer *lx, int *line, int *col)
{
    *line = lx->end_line;
    *col = lx->end_col;
}

/* What a RAY number is: [+-] digits [. digits] [(e|E) [+-] digits], with at
 * least one digit before the exponent. strtod takes more (hexadecimal, hex
 * floats, inf, nan): those are not RAY numbers, so only the longest prefix of
 * this form is converted. The syntax is read in one place, the exact
 * conversion (number.c), which returns the prefix's length (0: no number). */
size_t rt_ray_number_prefix(const char *s)
{
    double v;
    return (size_t)rt_decimal_read(s, strlen(s), &v);
}

/* The number of token text[0 .. len), converted exactly in the same pass. */
static rt_num_status number_of(const char *text, size_t len, double *out)
{
    double v;
    size_t n = (size_t)rt_decimal_read(text, len, &v);
    if (n == 0) return RT_NUM_INVALID;
    if (!isfinite(v)) return RT_NUM_RANGE;
    *out = v;
    return n < len ? RT_NUM_PREFIX : RT_NUM_OK;
}

rt_num_status rt_number_double(const char *text, double *out) { return number_of(text, strlen(text), out); }

int rt_lexer_number_fast(rt_lexer *lx, double *out, int *line, int *col)
{
    if (lx->has_ahead || lx->failed) return 0;
    const char *src = lx->src;
    size_t pos = lx->pos, len = lx->len;
    int l = lx->line, c = lx->col;
    for (; pos < len && is_space_fast(src[pos]); pos++) {
        if (src[pos] == '\n')
            l++, c = 1;
        else
            c++;
    }
    /* the number read straight from the source: the token is that number
     * when a space or the end follows it (a longer token, a comment or a
     * bad number goes the slow way, which reads the token again) */
    size_t room = len - pos < RT_TOKEN_MAX + 1 ? len - pos : RT_TOKEN_MAX + 1;
    double v;
    size_t n = room ? (size_t)rt_decimal_read(src + pos, room, &v) : 0;
    if (n == 0 || n > RT_TOKEN_MAX || (pos + n < len && !is_space_fast(src[pos + n])) || !isfinite(v)) return 0;
    *out = v;
    *line = l;
    *col = c;
    lx->pos = pos + n;
    lx->line = l;
    lx->col = c + (int)n;
    lx->end_line = lx->line;
    lx->end_col = lx->col;
    return 1;
}

rt_num_status rt_number_int(const char *text, int *out)
{
    double d;
    if (rt_number_double(text, &d) == RT_NUM_OK && d == floor(d)) {
        if (d < INT_MIN || d > INT_MAX) return RT_NUM_RANGE;
        *out = (int)d;
        return RT_NUM_OK;
    }
    const char *s = text;
    if (*s == '+' || *s == '-') s++;
    if (!isdigit((unsigned char)*s)) return RT_NUM_INVALID;
    char *end;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (errno == ERANGE || v < INT_MIN || v > INT_MAX) return RT_NUM_RANGE;
    *out = (int)v;
    return *end ? RT_NUM_PREFIX : RT_NUM_OK;
}

static int number_token(rt_lexer *lx, const char *what, rt_token *tok)
{
    rt_lex_status st = rt_lexer_next(lx, tok);
    if (st == RT_LEX_ERROR) return -1;
    if (st == RT_LEX_EOF) {
        int line, col;
        rt_lexer_eof_pos(lx, &line, &col);
        if (what)
            rt_diag_error(lx->diag, lx->file, line, col, "unexpected end of file (%s)", what);
        else
            rt_diag_error(lx->diag, lx->file, line, col, "unexpected end of file (expected a number)");
        return -1;
    }
    return 0;
}

static int number_status(rt_lexer *lx, rt_num_status st, const rt_token *tok, const char *what)
{
    if (st == RT_NUM_INVALID || st == RT_NUM_RANGE) {
        const char *range = st == RT_NUM_RANGE ? "out of range" : "";
        const char *sep = range[0] && what ? "; " : "";
        int paren = range[0] || what;
        rt_diag_error(lx->diag, lx->file, tok->line, tok->col, "expected a number, got '%s'%s%s%s%s%s",
                      tok->text, paren ? " (" : "", range, sep, what ? what : "", paren ? ")" : "");
        return -1;
    }
    return 0;
}

/* What strtod would have read differently, said in the prefix warning. */
static const char *not_ray_number_note(const char *text)
{
    size_t n = rt_ray_number_prefix(text);
    if ((text[n] == 'x' || text[n] == 'X') && n > 0 && text[n - 1] == '0')
        return " (hexadecimal is not a RAY number)";
    return "";
}

int rt_lexer_double(rt_lexer *lx, double *out, const char *what, rt_token *tok)
{
    rt_token local;
    if (!tok) tok = &local;
    if (number_token(lx, what, tok) != 0) return -1;
    rt_num_status st = rt_number_double(tok->text, out);
    if (number_status(lx, st, tok, what) != 0) return -1;
    if (st == RT_NUM_PREFIX)
        rt_diag_warn(lx->diag, lx->file, tok->line, tok->col, "number '%s' read as %g%s", tok->text,
                     *out, not_ray_number_note(tok->text));
    return 0;
}

int rt_lexer_int(rt_lexer *lx, int *out, const char *what, rt_token *tok)
{
    rt_token local;
    if (!tok) tok = &local;
    if (number_token(lx, what, tok) != 0) return -1;
    rt_num_status st = rt_number_int(tok->text, out);
    if (number_status(lx, st, tok, what) != 0) return -1;
    if (st == RT_NUM_PREFIX)
        rt_diag_warn(lx->diag, lx->file, tok->line, tok->col, "number '%s' read as %d%s", tok->text,
                     *out, not_ray_number_note(tok->text));
    return 0;
}
