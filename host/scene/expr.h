/* Summation expressions of procedural materials (`-pf EXPR`, extensions.md
 * sections 3 and 8.5): one variable x, numbers, + - * / ^, parentheses,
 * unary minus and the functions abs sin cos tan sqrt exp log floor fract
 * (one argument), min max pow (two) and clamp (three). `^` binds tighter
 * than unary minus and is right-associative: -x^2 = -(x^2), 2^3^2 = 2^9.
 */
#ifndef RT_SCENE_EXPR_H
#define RT_SCENE_EXPR_H

#include <stddef.h>

/* Returns 0 if `s` is a valid expression; else -1 with a message in err
 * and the 1-based position in `s` where it went wrong in *errcol. */
int rt_expr_check(const char *s, char *err, size_t n, int *errcol);

/* OpenCL C for the expression, in a variable `x` of type `real`; every
 * constant is wrapped in R(...). Returns 0, or -1 if the expression is
 * invalid or does not fit in n bytes. */
int rt_expr_to_c(const char *s, char *out, size_t n);

/* Host evaluation in double (for tests and references); NaN if invalid. */
double rt_expr_eval(const char *s, double x);

#endif
