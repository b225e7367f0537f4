/* Tokenizer and number rules of the RAY format (ray-format.md section 1,
 * extensions.md 8.6). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "scene/lexer.h"

#include "check.h"

typedef struct lexed {
    rt_diag diag;
    rt_lexer lx;
} lexed;

static void start(lexed *l, const char *src)
{
    rt_diag_init(&l->diag);
    rt_lexer_init(&l->lx, src, strlen(src), "t.ray", &l->diag);
}

static void finish(lexed *l) { rt_diag_free(&l->diag); }

/* Next token must be `text` at line:col. */
static int expect_token(lexed *l, const char *text, int line, int col)
{
    rt_token t;
    if (rt_lexer_next(&l->lx, &t) != RT_LEX_OK) {
        fprintf(stderr, "  expected '%s', got no token\n", text);
        return 0;
    }
    if (strcmp(t.text, text) != 0 || t.line != line || t.col != col) {
        fprintf(stderr, "  expected '%s' at %d:%d, got '%s' at %d:%d\n", text, line, col, t.text, t.line,
                t.col);
        return 0;
    }
    return 1;
}

static int at_eof(lexed *l)
{
    rt_token t;
    return rt_lexer_next(&l->lx, &t) == RT_LEX_EOF;
}

static int has_msg(const rt_diag *d, const char *sub)
{
    for (int i = 0; i < d->nmsgs; i++)
        if (strstr(d->msgs[i], sub)) return 1;
    return 0;
}

static void test_positions_crlf(void)
{
    lexed l;
    start(&l, "a bb\r\n  ccc\r\n\td\r\n");
    CHECK(expect_token(&l, "a", 1, 1));
    CHECK(expect_token(&l, "bb", 1, 3));
    CHECK(expect_token(&l, "ccc", 2, 3));
    CHECK(expect_token(&l, "d", 3, 2));
    CHECK(at_eof(&l));
    CHECK(at_eof(&l)); /* EOF is stable */
    CHECK(l.diag.nmsgs == 0);
    finish(&l);

    start(&l, "x\ny"); /* mixed endings and no final newline */
    CHECK(expect_token(&l, "x", 1, 1));
    CHECK(expect_token(&l, "y", 2, 1));
    int line, col;
    CHECK(at_eof(&l));
    rt_lexer_eof_pos(&l.lx, &line, &col);
    CHECK(line == 2 && col == 2);
    finish(&l);
}

static void test_peek(void)
{
    lexed l;
    start(&l, "one two");
    const rt_token *t;
    CHECK(rt_lexer_peek(&l.lx, &t) == RT_LEX_OK && strcmp(t->text, "one") == 0);
    CHECK(rt_lexer_peek(&l.lx, &t) == RT_LEX_OK && strcmp(t->text, "one") == 0);
    CHECK(expect_token(&l, "one", 1, 1));
    CHECK(expect_token(&l, "two", 1, 5));
    CHECK(rt_lexer_peek(&l.lx, &t) == RT_LEX_EOF);
    CHECK(at_eof(&l));
    finish(&l);
}

static void test_line_comments(void)
{
    lexed l;
    start(&l, "1 // a b c\r\n2 //x y\n//whole line\n3");
    CHECK(expect_token(&l, "1", 1, 1));
    CHECK(expect_token(&l, "2", 2, 1));
    CHECK(expect_token(&l, "3", 4, 1));
    CHECK(at_eof(&l));
    finish(&l);

    /* `1.0//x` is one token: only a token that begins with // is a comment */
    start(&l, "1.0//x y\n2");
    CHECK(expect_token(&l, "1.0//x", 1, 1));
    CHECK(expect_token(&l, "y", 1, 8));
    CHECK(expect_token(&l, "2", 2, 1));
    finish(&l);

    start(&l, "// only a comment, no newline");
    CHECK(at_eof(&l));
    CHECK(l.diag.nmsgs == 0);
    finish(&l);
}

static void test_block_comments(void)
{
    lexed l;
    start(&l, "1 /* a\r\n b */ 2 /* x */3");
    CHECK(expect_token(&l, "1", 1, 1));
    CHECK(expect_token(&l, "2", 2, 7));
    /* "*" "/" "3" as one token closes the comment; the rest of it is dropped */
    CHECK(at_eof(&l));
    finish(&l);

    start(&l, "/* a */b 4");
    CHECK(expect_token(&l, "4", 1, 10));
    finish(&l);

    /* a one-token open-and-close does not close itself */
    start(&l, "/*x*/ 4 */ 5");
    CHECK(expect_token(&l, "5", 1, 12));
    finish(&l);

    /* a line comment marker inside a block comment is just a word */
    start(&l, "/* // \n */ 6");
    CHECK(expect_token(&l, "6", 2, 5));
    finish(&l);

    start(&l, "/* /* */ 7");
    CHECK(expect_token(&l, "7", 1, 10));
    CHECK(l.diag.nwarnings == 1 && has_msg(&l.diag, "t.ray:1:4: warning: nested block comment ignored"));
    finish(&l);

    /* comments between the numbers of one vector */
    start(&l, "1 /* c */ 2 // d\n 3");
    CHECK(expect_token(&l, "1", 1, 1));
    CHECK(expect_token(&l, "2", 1, 11));
    CHECK(expect_token(&l, "3", 2, 2));
    finish(&l);

    /* unterminated: an error at the line where it opened */
    start(&l, "1\n  /* never\n closed\n");
    CHECK(expect_token(&l, "1", 1, 1));
    rt_token t;
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR);
    CHECK(l.diag.nerrors == 1 && l.diag.first_error &&
          strncmp(l.diag.first_error, "t.ray:2:3: error: unterminated block comment", 44) == 0);
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR); /* sticky */
    CHECK(l.diag.nerrors == 1);
    finish(&l);
}

static void test_token_length(void)
{
    char *src = malloc(RT_TOKEN_MAX + 8);
    memset(src, 'a', RT_TOKEN_MAX);
    src[RT_TOKEN_MAX] = '\0';
    lexed l;
    start(&l, src);
    rt_token t;
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_OK && strlen(t.text) == RT_TOKEN_MAX);
    finish(&l);

    memset(src, 'a', RT_TOKEN_MAX + 1);
    src[RT_TOKEN_MAX + 1] = '\0';
    start(&l, src);
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "t.ray:1:1: error: token too long"));
    finish(&l);

    /* a long comment is fine */
    src[0] = '/';
    src[1] = '/';
    start(&l, src);
    CHECK(at_eof(&l) && l.diag.nmsgs == 0);
    finish(&l);
    free(src);
}

static void test_number_conversion(void)
{
    double d = -1;
    CHECK(rt_number_double(".5", &d) == RT_NUM_OK && d == 0.5);
    CHECK(rt_number_double("5.", &d) == RT_NUM_OK && d == 5.0);
    CHECK(rt_number_double("1e-3", &d) == RT_NUM_OK && d == 1e-3);
    CHECK(rt_number_double("+1", &d) == RT_NUM_OK && d == 1.0);
    CHECK(rt_number_double("-2", &d) == RT_NUM_OK && d == -2.0);
    CHECK(rt_number_double("-.25", &d) == RT_NUM_OK && d == -0.25);
    CHECK(rt_number_double("0.5.0", &d) == RT_NUM_PREFIX && d == 0.5);
    CHECK(rt_number_double("1s.0", &d) == RT_NUM_PREFIX && d == 1.0);
    CHECK(rt_number_double("1.0//x", &d) == RT_NUM_PREFIX && d == 1.0);
    CHECK(rt_number_double("abc", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("-", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double(".", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("--", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("#sphere", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("nan", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("NaN", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("inf", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("-Infinity", &d) == RT_NUM_INVALID);
    CHECK(rt_number_double("1e999", &d) == RT_NUM_RANGE);

    int i = -1;
    CHECK(rt_number_int("3", &i) == RT_NUM_OK && i == 3);
    CHECK(rt_number_int("-7", &i) == RT_NUM_OK && i == -7);
    CHECK(rt_number_int("3.0", &i) == RT_NUM_OK && i == 3);
    CHECK(rt_number_int("3.5", &i) == RT_NUM_PREFIX && i == 3);
    CHECK(rt_number_int("4x", &i) == RT_NUM_PREFIX && i == 4);
    CHECK(rt_number_int("x4", &i) == RT_NUM_INVALID);
    CHECK(rt_number_int("nan", &i) == RT_NUM_INVALID);
    CHECK(rt_number_int("99999999999", &i) == RT_NUM_RANGE);
}

/* A RAY number is decimal: what strtod reads beyond that (hexadecimal, hex
 * floats, inf, nan) ends the number, as any other trailing characters. */
static void test_ray_number_rule(void)
{
    CHECK(rt_ray_number_prefix("0x10") == 1);
    CHECK(rt_ray_number_prefix("-0X1p3") == 2);
    CHECK(rt_ray_number_prefix("1e5") == 3);
    CHECK(rt_ray_number_prefix("1e") == 1);
    CHECK(rt_ray_number_prefix("1e+") == 1);
    CHECK(rt_ray_number_prefix("-.5e-3x") == 6);
    CHECK(rt_ray_number_prefix("1.2.3") == 3);
    CHECK(rt_ray_number_prefix("5.") == 2);
    CHECK(rt_ray_number_prefix(".") == 0);
    CHECK(rt_ray_number_prefix("+") == 0);
    CHECK(rt_ray_number_prefix("inf") == 0);
    CHECK(rt_ray_number_prefix("nan") == 0);
    CHECK(rt_ray_number_prefix("") == 0);
    double d = -1;
    CHECK(rt_number_double("0x10", &d) == RT_NUM_PREFIX && d == 0.0);
    CHECK(rt_number_double("0x1p3", &d) == RT_NUM_PREFIX && d == 0.0);
    CHECK(rt_number_double("1e5", &d) == RT_NUM_OK && d == 1e5);
    CHECK(rt_number_double("2e", &d) == RT_NUM_PREFIX && d == 2.0);
    int i = -1;
    CHECK(rt_number_int("0x10", &i) == RT_NUM_PREFIX && i == 0);
    CHECK(rt_number_int("16", &i) == RT_NUM_OK && i == 16);

    lexed l;
    start(&l, "1 0x10");
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0 && d == 1.0);
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0 && d == 0.0);
    CHECK(l.diag.nwarnings == 1 &&
          has_msg(&l.diag, "t.ray:1:3: warning: number '0x10' read as 0 (hexadecimal is not a RAY number)"));
    finish(&l);
}

/* Control bytes (but the spaces) are no RAY text: the error names the byte. */
static void test_control_bytes(void)
{
    static const char src[] = "ab\n c\0d e";
    lexed l;
    rt_diag_init(&l.diag);
    rt_lexer_init(&l.lx, src, sizeof src - 1, "t.ray", &l.diag);
    CHECK(expect_token(&l, "ab", 1, 1));
    rt_token t;
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "t.ray:2:3: error: unexpected byte 0x00"));
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR); /* sticky */
    finish(&l);

    start(&l, "x\x7f y");
    CHECK(rt_lexer_next(&l.lx, &t) == RT_LEX_ERROR);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "t.ray:1:2: error: unexpected byte 0x7f"));
    finish(&l);

    start(&l, "// a comment may hold \x01 anything\n\tok\f\v"); /* tabs, form feeds are spaces */
    CHECK(expect_token(&l, "ok", 2, 2));
    CHECK(at_eof(&l));
    finish(&l);

    start(&l, "caf\xc3\xa9"); /* bytes above 0x7f (UTF-8) are text */
    CHECK(expect_token(&l, "caf\xc3\xa9", 1, 1));
    finish(&l);
}

static void test_number_reading(void)
{
    lexed l;
    double d;
    rt_token t;
    start(&l, "  0.5.0 1s.0 .5");
    CHECK(rt_lexer_double(&l.lx, &d, NULL, &t) == 0 && d == 0.5 && t.col == 3);
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0 && d == 1.0);
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0 && d == 0.5);
    CHECK(l.diag.nwarnings == 2 && l.diag.nerrors == 0);
    CHECK(has_msg(&l.diag, "t.ray:1:3: warning: number '0.5.0' read as 0.5"));
    CHECK(has_msg(&l.diag, "t.ray:1:9: warning: number '1s.0' read as 1"));
    finish(&l);

    start(&l, "\n abc");
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) != 0);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "t.ray:2:2: error: expected a number, got 'abc'"));
    finish(&l);

    start(&l, "nan");
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) != 0);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "expected a number, got 'nan'"));
    finish(&l);

    start(&l, "1 #sphere");
    CHECK(rt_lexer_double(&l.lx, &d, "#camera needs 10 numbers", NULL) == 0);
    CHECK(rt_lexer_double(&l.lx, &d, "#camera needs 10 numbers", NULL) != 0);
    CHECK(l.diag.first_error &&
          strstr(l.diag.first_error, "t.ray:1:3: error: expected a number, got '#sphere' (#camera needs 10"));
    finish(&l);

    start(&l, "1 2 // end\n");
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0);
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) == 0);
    CHECK(rt_lexer_double(&l.lx, &d, NULL, NULL) != 0);
    CHECK(l.diag.first_error && strstr(l.diag.first_error, "t.ray:1:4: error: unexpected end of file"));
    finish(&l);

    int i;
    start(&l, "3.5 8");
    CHECK(rt_lexer_int(&l.lx, &i, NULL, NULL) == 0 && i == 3);
    CHECK(rt_lexer_int(&l.lx, &i, NULL, NULL) == 0 && i == 8);
    CHECK(l.diag.nwarnings == 1 && has_msg(&l.diag, "number '3.5' read as 3"));
    finish(&l);
}

int main(void)
{
    test_positions_crlf();
    test_peek();
    test_line_comments();
    test_block_comments();
    test_token_length();
    test_number_conversion();
    test_number_reading();
    test_ray_number_rule();
    test_control_bytes();
    return check_report("test_lexer");
}
