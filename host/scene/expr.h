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

/* The expression in postfix order, for evaluation on a stack (the
 * kernel's pattern_fn, kernels/pattern.cl): each op takes its operands
 * from the top of the stack (the last pushed is the right or last
 * argument) and pushes its result; RT_EXPR_END ends the program. The codes
 * are kernels/layout.h's RT_PF_OP_*. */
typedef enum rt_expr_opcode {
    RT_EXPR_END, RT_EXPR_NUM, RT_EXPR_X, RT_EXPR_NEG, RT_EXPR_ADD, RT_EXPR_SUB, RT_EXPR_MUL, RT_EXPR_DIV,
    RT_EXPR_POW, RT_EXPR_ABS, RT_EXPR_SIN, RT_EXPR_COS, RT_EXPR_TAN, RT_EXPR_SQRT, RT_EXPR_EXP, RT_EXPR_LOG,
    RT_EXPR_FLOOR, RT_EXPR_FRACT, RT_EXPR_MIN, RT_EXPR_MAX, RT_EXPR_CLAMP
} rt_expr_opcode;

typedef struct rt_expr_op {
    rt_expr_opcode op;
    double num; /* RT_EXPR_NUM's constant */
} rt_expr_op;

/* Writes the program (its RT_EXPR_END included) to ops[0 .. *nops) and the
 * most values it holds on its stack at once to *depth. Returns 0, or -1 if
 * the expression is invalid or needs more than max ops. */
int rt_expr_to_postfix(const char *s, rt_expr_op *ops, int max, int *nops, int *depth);

/* Host evaluation in double (for tests and references); NaN if invalid. */
double rt_expr_eval(const char *s, double x);

#endif
