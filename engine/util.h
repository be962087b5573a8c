/* util — tiny text helpers shared by the engine's parsers (header only). */
#ifndef VF_UTIL_H
#define VF_UTIL_H

#include <stddef.h>

/* 1 for the C locale's white space (space, \t, \n, \v, \f, \r), as isspace()
 * without the locale; c is a byte value or a (possibly signed) char. */
static inline int is_space(int c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

/* The line at *pos of text[0 .. len): returns where it starts and sets *n
 * to its length without the '\n'; *pos moves past the '\n' (past len on a
 * last line without one). */
static inline size_t text_line(const char *text, size_t len, size_t *pos, size_t *n)
{
    size_t st = *pos;
    while (*pos < len && text[*pos] != '\n')
        (*pos)++;
    *n = *pos - st;
    (*pos)++;
    return st;
}

#endif
