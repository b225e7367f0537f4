/* RAY tokenizer: whitespace-separated tokens with line and column, comments
 * removed, and the number conversions of the format (ray-format.md section 1,
 * extensions.md 8.6).
 *
 * Comments are tokens too: a token beginning with `//` drops the rest of its
 * line; a token beginning with `/` `*` opens a block comment that closes at the
 * first later token beginning with `*` `/`. The lexer reports its own
 * problems (token too long, unterminated block comment, nested block comment)
 * to the diag; callers only look at the returned status.
 */
#ifndef RT_SCENE_LEXER_H
#define RT_SCENE_LEXER_H

#include <stddef.h>

#include "util/diag.h"

#define RT_TOKEN_MAX 1024 /* longest token, in bytes (the original's MAX_LINE) */

typedef struct rt_token {
    char text[RT_TOKEN_MAX + 1];
    int line, col; /* 1-based, of the first character */
} rt_token;

typedef enum rt_lex_status {
    RT_LEX_OK = 0,
    RT_LEX_EOF = 1,
    RT_LEX_ERROR = -1 /* already reported; sticky */
} rt_lex_status;

typedef struct rt_lexer {
    const char *src;
    size_t len, pos;
    int line, col;          /* position of src[pos] */
    int end_line, end_col;  /* just past the last token read (not counting comments) */
    const char *file;       /* for diagnostics */
    rt_diag *diag;
    int failed;
    int has_ahead;
    rt_lex_status ahead_status;
    rt_token ahead;
} rt_lexer;

void rt_lexer_init(rt_lexer *lx, const char *src, size_t len, const char *file, rt_diag *diag);

/* Next token with comments skipped. */
rt_lex_status rt_lexer_next(rt_lexer *lx, rt_token *tok);

/* The token rt_lexer_next would return, without consuming it. *tok stays
 * valid until the next call on the lexer. */
rt_lex_status rt_lexer_peek(rt_lexer *lx, const rt_token **tok);

/* Where "unexpected end of file" is reported: just past the last token. */
void rt_lexer_eof_pos(const rt_lexer *lx, int *line, int *col);

/* Number conversion of one token. */
typedef enum rt_num_status {
    RT_NUM_OK = 0,    /* the whole token is the number */
    RT_NUM_PREFIX,    /* a valid number followed by other characters: the prefix is used */
    RT_NUM_INVALID,   /* no numeric prefix, nan or inf */
    RT_NUM_RANGE      /* not representable (overflow to infinity, or outside int) */
} rt_num_status;

/* Length of the longest prefix of `text` that is a RAY number (decimal:
 * sign, digits, point, exponent); 0 when there is none. The one place that
 * says what a number is: hexadecimal, inf and nan are not. */
size_t rt_ray_number_prefix(const char *text);

/* That prefix converted as strtod would (C locale); non-finite results refused. */
rt_num_status rt_number_double(const char *text, double *out);
/* As atoi: base 10 integer prefix. A token that is a whole integral double
 * ("3.0") is OK; "3.5" is RT_NUM_PREFIX with 3. */
rt_num_status rt_number_int(const char *text, int *out);

/* Read one number token and convert it, reporting errors and warnings.
 * `what` names what is being read, for the error ("#sphere needs 4 numbers,
 * 2 read"); it may be NULL. The token read is stored in *tok if tok is not
 * NULL. Returns 0, or -1 after reporting an error. */
int rt_lexer_double(rt_lexer *lx, double *out, const char *what, rt_token *tok);

/* The common case of rt_lexer_double without a token copy: when the next
 * token is a whole, valid number (no comment, nothing pending from a peek)
 * it is consumed, *out and its position set, and 1 returned; otherwise
 * nothing is consumed and 0 returned (use rt_lexer_double for the message). */
int rt_lexer_number_fast(rt_lexer *lx, double *out, int *line, int *col);
int rt_lexer_int(rt_lexer *lx, int *out, const char *what, rt_token *tok);

#endif
