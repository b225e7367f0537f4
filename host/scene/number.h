/* Exact decimal-to-double conversion without the C library's locale-aware
 * paths: the lexer's number reader, and the one definition of a RAY number's
 * syntax (lexer.c's rt_ray_number_prefix is the length this reads).
 *
 * rt_decimal_read reads the longest prefix of `s` of the form
 *   [+-] digits [. digits] [(e|E) [+-] digits]   (at least one mantissa digit,
 *   which may be on either side of the point), the C locale's decimal
 * floating-point syntax, and gives exactly strtod's double for it (strtod is
 * correctly rounded). Hexadecimal ("0x10": the prefix "0"), inf and nan are
 * not decimal syntax and are never read as such. */
#ifndef RT_SCENE_NUMBER_H
#define RT_SCENE_NUMBER_H

#include <stddef.h>

/* Reads from s[0 .. len). Returns the number of bytes read (0: no decimal
 * prefix, *out untouched). */
int rt_decimal_read(const char *s, size_t len, double *out);

#endif
