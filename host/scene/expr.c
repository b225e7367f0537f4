/* Recursive-descent parser to a small tree, then evaluation or OpenCL C.
 *
 *   expr    := term (('+' | '-') term)*
 *   term    := unary (('*' | '/') unary)*
 *   unary   := '-' unary | power
 *   power   := primary ('^' unary)?          right-associative, above unary minus
 *   primary := NUMBER | 'x' | NAME '(' expr (',' expr)* ')' | '(' expr ')'
 */
#include "scene/expr.h"
#include "scene/lexer.h"

#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_NESTING 200

typedef enum node_kind { N_NUM, N_X, N_NEG, N_ADD, N_SUB, N_MUL, N_DIV, N_POW, N_CALL } node_kind;

typedef enum func_id {
    F_ABS, F_SIN, F_COS, F_TAN, F_SQRT, F_EXP, F_LOG, F_FLOOR, F_FRACT,
    F_MIN, F_MAX, F_POW, F_CLAMP, F_COUNT
} func_id;

static const struct {
    const char *name;
    int arity;
} funcs[F_COUNT] = {
    {"abs", 1},  {"sin", 1},   {"cos", 1},   {"tan", 1}, {"sqrt", 1}, {"exp", 1},   {"log", 1},
    {"floor", 1}, {"fract", 1}, {"min", 2}, {"max", 2}, {"pow", 2},  {"clamp", 3},
};

typedef struct node {
    node_kind kind;
    double num;
    func_id fn;
    int arg[3]; /* node indices */
} node;

typedef struct expr_tree {
    node *nodes;
    int n, cap;
    int root;
} expr_tree;

typedef struct expr_parser {
    const char *s;
    size_t pos;
    int nesting;
    expr_tree *tree;
    char err[160];
    int errcol;
} expr_parser;

static int fail(expr_parser *p, size_t at, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static int fail(expr_parser *p, size_t at, const char *fmt, ...)
{
    if (p->errcol) return -1; /* keep the first, innermost message */
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(p->err, sizeof p->err, fmt, ap);
    va_end(ap);
    p->errcol = (int)at + 1;
    return -1;
}

static int new_node(expr_parser *p, node_kind kind)
{
    expr_tree *t = p->tree;
    if (t->n == t->cap) {
        int cap = t->cap ? 2 * t->cap : 16;
        node *grown = realloc(t->nodes, sizeof *grown * (size_t)cap);
        if (!grown) return fail(p, p->pos, "out of memory");
        t->nodes = grown;
        t->cap = cap;
    }
    node *n = &t->nodes[t->n];
    memset(n, 0, sizeof *n);
    n->kind = kind;
    n->arg[0] = n->arg[1] = n->arg[2] = -1;
    return t->n++;
}

static char peek(const expr_parser *p) { return p->s[p->pos]; }

static int parse_expr(expr_parser *p);
static int parse_unary(expr_parser *p);

static int describe_here(expr_parser *p, const char *expected)
{
    char c = peek(p);
    if (!c) return fail(p, p->pos, "expected %s, got the end of the expression", expected);
    return fail(p, p->pos, "expected %s, got '%c'", expected, c);
}

static int parse_number(expr_parser *p)
{
    size_t start = p->pos; /* at a digit or '.': no sign (unary minus is an operator here) */
    size_t i = start + rt_ray_number_prefix(p->s + start);
    if (i == start) return describe_here(p, "a number");
    char buf[64];
    size_t len = i - start;
    if (len >= sizeof buf) return fail(p, start, "number too long");
    memcpy(buf, p->s + start, len);
    buf[len] = '\0';
    double v = strtod(buf, NULL);
    if (!isfinite(v)) return fail(p, start, "number '%s' out of range", buf);
    int n = new_node(p, N_NUM);
    if (n < 0) return -1;
    p->tree->nodes[n].num = v;
    p->pos = i;
    return n;
}

static int parse_call(expr_parser *p, size_t name_at, size_t name_len)
{
    int fn = -1;
    for (int i = 0; i < F_COUNT; i++)
        if (strlen(funcs[i].name) == name_len && memcmp(funcs[i].name, p->s + name_at, name_len) == 0)
            fn = i;
    if (fn < 0)
        return fail(p, name_at, "unknown name '%.*s' (the variable is x; functions: abs sin cos tan "
                    "sqrt exp log floor fract min max pow clamp)", (int)name_len, p->s + name_at);
    if (peek(p) != '(') return fail(p, p->pos, "expected '(' after %s", funcs[fn].name);
    p->pos++;
    int args[3], nargs = 0;
    for (;;) {
        size_t arg_at = p->pos;
        int a = parse_expr(p);
        if (a < 0) return -1;
        if (nargs == funcs[fn].arity)
            return fail(p, arg_at, "%s takes %d argument%s", funcs[fn].name, funcs[fn].arity,
                        funcs[fn].arity == 1 ? "" : "s");
        args[nargs++] = a;
        if (peek(p) == ',') {
            p->pos++;
            continue;
        }
        if (peek(p) == ')') break;
        return describe_here(p, "',' or ')'");
    }
    if (nargs != funcs[fn].arity)
        return fail(p, p->pos, "%s takes %d argument%s, got %d", funcs[fn].name, funcs[fn].arity,
                    funcs[fn].arity == 1 ? "" : "s", nargs);
    p->pos++; /* ')' */
    int n = new_node(p, N_CALL);
    if (n < 0) return -1;
    node *nd = &p->tree->nodes[n];
    nd->fn = (func_id)fn;
    for (int i = 0; i < nargs; i++) nd->arg[i] = args[i];
    return n;
}

static int parse_primary(expr_parser *p)
{
    char c = peek(p);
    if (isdigit((unsigned char)c) || c == '.') return parse_number(p);
    if (isalpha((unsigned char)c) || c == '_') {
        size_t at = p->pos;
        while (isalnum((unsigned char)peek(p)) || peek(p) == '_') p->pos++;
        size_t len = p->pos - at;
        if (len == 1 && p->s[at] == 'x') return new_node(p, N_X);
        return parse_call(p, at, len);
    }
    if (c == '(') {
        size_t open = p->pos++;
        int e = parse_expr(p);
        if (e < 0) return -1;
        if (peek(p) != ')') {
            if (!peek(p)) return fail(p, open, "unbalanced '(': no matching ')'");
            return describe_here(p, "')'");
        }
        p->pos++;
        return e;
    }
    return describe_here(p, "a number, x, a function or '('");
}

static int binary(expr_parser *p, node_kind kind, int a, int b)
{
    int n = new_node(p, kind);
    if (n < 0) return -1;
    p->tree->nodes[n].arg[0] = a;
    p->tree->nodes[n].arg[1] = b;
    return n;
}

static int parse_power(expr_parser *p)
{
    int base = parse_primary(p);
    if (base < 0 || peek(p) != '^') return base;
    p->pos++;
    int exponent = parse_unary(p);
    if (exponent < 0) return -1;
    return binary(p, N_POW, base, exponent);
}

static int parse_unary(expr_parser *p)
{
    if (++p->nesting > MAX_NESTING) return fail(p, p->pos, "expression nested too deeply");
    int r;
    if (peek(p) == '-') {
        p->pos++;
        int a = parse_unary(p);
        r = a < 0 ? -1 : binary(p, N_NEG, a, -1);
    } else {
        r = parse_power(p);
    }
    p->nesting--;
    return r;
}

static int parse_term(expr_parser *p)
{
    int a = parse_unary(p);
    while (a >= 0 && (peek(p) == '*' || peek(p) == '/')) {
        node_kind k = peek(p) == '*' ? N_MUL : N_DIV;
        p->pos++;
        int b = parse_unary(p);
        a = b < 0 ? -1 : binary(p, k, a, b);
    }
    return a;
}

static int parse_expr(expr_parser *p)
{
    if (++p->nesting > MAX_NESTING) return fail(p, p->pos, "expression nested too deeply");
    int a = parse_term(p);
    while (a >= 0 && (peek(p) == '+' || peek(p) == '-')) {
        node_kind k = peek(p) == '+' ? N_ADD : N_SUB;
        p->pos++;
        int b = parse_term(p);
        a = b < 0 ? -1 : binary(p, k, a, b);
    }
    p->nesting--;
    return a;
}

/* Parses all of s into *tree; returns 0 or -1 with p->err / p->errcol. */
static int parse_all(const char *s, expr_tree *tree, expr_parser *p)
{
    memset(tree, 0, sizeof *tree);
    memset(p, 0, sizeof *p);
    p->s = s;
    p->tree = tree;
    if (!*s) return fail(p, 0, "empty expression");
    int root = parse_expr(p);
    if (root < 0) return -1;
    if (peek(p)) {
        if (peek(p) == ')') return fail(p, p->pos, "unbalanced ')'");
        return fail(p, p->pos, "unexpected '%c' (expected an operator + - * / ^ or the end)", peek(p));
    }
    tree->root = root;
    return 0;
}

int rt_expr_check(const char *s, char *err, size_t n, int *errcol)
{
    expr_tree tree;
    expr_parser p;
    int rc = parse_all(s, &tree, &p);
    free(tree.nodes);
    if (rc == 0) return 0;
    if (err && n) snprintf(err, n, "%s", p.err);
    if (errcol) *errcol = p.errcol;
    return -1;
}

static double eval(const expr_tree *t, int i, double x)
{
    const node *n = &t->nodes[i];
    double a = n->arg[0] >= 0 ? eval(t, n->arg[0], x) : 0;
    double b = n->arg[1] >= 0 ? eval(t, n->arg[1], x) : 0;
    switch (n->kind) {
    case N_NUM: return n->num;
    case N_X: return x;
    case N_NEG: return -a;
    case N_ADD: return a + b;
    case N_SUB: return a - b;
    case N_MUL: return a * b;
    case N_DIV: return a / b;
    case N_POW: return pow(a, b);
    case N_CALL: break;
    }
    switch (n->fn) {
    case F_ABS: return fabs(a);
    case F_SIN: return sin(a);
    case F_COS: return cos(a);
    case F_TAN: return tan(a);
    case F_SQRT: return sqrt(a);
    case F_EXP: return exp(a);
    case F_LOG: return log(a);
    case F_FLOOR: return floor(a);
    case F_FRACT: return a - floor(a);
    case F_MIN: return fmin(a, b);
    case F_MAX: return fmax(a, b);
    case F_POW: return pow(a, b);
    case F_CLAMP: return fmin(fmax(a, b), eval(t, n->arg[2], x)); /* OpenCL clamp */
    case F_COUNT: break;
    }
    return NAN;
}

double rt_expr_eval(const char *s, double x)
{
    expr_tree tree;
    expr_parser p;
    double v = NAN;
    if (parse_all(s, &tree, &p) == 0) v = eval(&tree, tree.root, x);
    free(tree.nodes);
    return v;
}

typedef struct writer {
    char *out;
    size_t n, len;
    int overflow;
} writer;

static void put(writer *w, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(writer *w, const char *fmt, ...)
{
    if (w->overflow) return;
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(w->out + w->len, w->n - w->len, fmt, ap);
    va_end(ap);
    if (k < 0 || (size_t)k >= w->n - w->len)
        w->overflow = 1;
    else
        w->len += (size_t)k;
}

static void emit(writer *w, const expr_tree *t, int i)
{
    const node *n = &t->nodes[i];
    static const char ops[] = {[N_ADD] = '+', [N_SUB] = '-', [N_MUL] = '*', [N_DIV] = '/'};
    switch (n->kind) {
    case N_NUM: {
        char num[40];
        for (int digits = 15; digits <= 17; digits++) { /* shortest text that reads back exactly */
            snprintf(num, sizeof num, "%.*g", digits, n->num);
            if (strtod(num, NULL) == n->num) break;
        }
        put(w, "R(%s%s)", num, strpbrk(num, ".e") ? "" : ".0");
        return;
    }
    case N_X: put(w, "x"); return;
    case N_NEG:
        put(w, "(-");
        emit(w, t, n->arg[0]);
        put(w, ")");
        return;
    case N_ADD: case N_SUB: case N_MUL: case N_DIV:
        put(w, "(");
        emit(w, t, n->arg[0]);
        put(w, "%c", ops[n->kind]);
        emit(w, t, n->arg[1]);
        put(w, ")");
        return;
    case N_POW:
        put(w, "pow(");
        emit(w, t, n->arg[0]);
        put(w, ",");
        emit(w, t, n->arg[1]);
        put(w, ")");
        return;
    case N_CALL: break;
    }
    if (n->fn == F_FRACT) { /* OpenCL's fract() takes a pointer for the integer part */
        put(w, "(");
        emit(w, t, n->arg[0]);
        put(w, "-floor(");
        emit(w, t, n->arg[0]);
        put(w, "))");
        return;
    }
    static const char *cname[F_COUNT] = {
        [F_ABS] = "fabs", [F_SIN] = "sin", [F_COS] = "cos", [F_TAN] = "tan", [F_SQRT] = "sqrt",
        [F_EXP] = "exp", [F_LOG] = "log", [F_FLOOR] = "floor", [F_MIN] = "fmin", [F_MAX] = "fmax",
        [F_POW] = "pow", [F_CLAMP] = "clamp"};
    put(w, "%s(", cname[n->fn]);
    for (int k = 0; k < funcs[n->fn].arity; k++) {
        if (k) put(w, ",");
        emit(w, t, n->arg[k]);
    }
    put(w, ")");
}

int rt_expr_to_c(const char *s, char *out, size_t n)
{
    if (!out || !n) return -1;
    out[0] = '\0';
    expr_tree tree;
    expr_parser p;
    int rc = -1;
    if (parse_all(s, &tree, &p) == 0) {
        writer w = {out, n, 0, 0};
        emit(&w, &tree, tree.root);
        rc = w.overflow ? -1 : 0;
        if (rc) out[0] = '\0';
    }
    free(tree.nodes);
    return rc;
}

typedef struct postfix {
    rt_expr_op *ops;
    int n, max, sp, depth;
} postfix;

static void push_op(postfix *w, rt_expr_opcode op, double num, int pops)
{
    if (w->n < w->max) w->ops[w->n] = (rt_expr_op){op, num};
    w->n++;
    w->sp += 1 - pops;
    if (w->sp > w->depth) w->depth = w->sp;
}

static void postfix_emit(postfix *w, const expr_tree *t, int i)
{
    static const rt_expr_opcode bin[] = {[N_ADD] = RT_EXPR_ADD, [N_SUB] = RT_EXPR_SUB, [N_MUL] = RT_EXPR_MUL,
                                         [N_DIV] = RT_EXPR_DIV, [N_POW] = RT_EXPR_POW};
    static const rt_expr_opcode fn[F_COUNT] = {
        [F_ABS] = RT_EXPR_ABS, [F_SIN] = RT_EXPR_SIN, [F_COS] = RT_EXPR_COS, [F_TAN] = RT_EXPR_TAN,
        [F_SQRT] = RT_EXPR_SQRT, [F_EXP] = RT_EXPR_EXP, [F_LOG] = RT_EXPR_LOG, [F_FLOOR] = RT_EXPR_FLOOR,
        [F_FRACT] = RT_EXPR_FRACT, [F_MIN] = RT_EXPR_MIN, [F_MAX] = RT_EXPR_MAX, [F_POW] = RT_EXPR_POW,
        [F_CLAMP] = RT_EXPR_CLAMP};
    const node *n = &t->nodes[i];
    switch (n->kind) {
    case N_NUM: push_op(w, RT_EXPR_NUM, n->num, 0); return;
    case N_X: push_op(w, RT_EXPR_X, 0, 0); return;
    case N_NEG:
        postfix_emit(w, t, n->arg[0]);
        push_op(w, RT_EXPR_NEG, 0, 1);
        return;
    case N_ADD: case N_SUB: case N_MUL: case N_DIV: case N_POW:
        postfix_emit(w, t, n->arg[0]);
        postfix_emit(w, t, n->arg[1]);
        push_op(w, bin[n->kind], 0, 2);
        return;
    case N_CALL: break;
    }
    int k = funcs[n->fn].arity;
    for (int a = 0; a < k; a++) postfix_emit(w, t, n->arg[a]);
    push_op(w, fn[n->fn], 0, k);
}

int rt_expr_to_postfix(const char *s, rt_expr_op *ops, int max, int *nops, int *depth)
{
    expr_tree tree;
    expr_parser p;
    int rc = -1;
    *nops = *depth = 0;
    if (parse_all(s, &tree, &p) == 0) {
        postfix w = {ops, 0, max, 0, 0};
        postfix_emit(&w, &tree, tree.root);
        push_op(&w, RT_EXPR_END, 0, 1);
        if (w.n <= max) {
            *nops = w.n;
            *depth = w.depth;
            rc = 0;
        }
    }
    free(tree.nodes);
    return rc;
}
