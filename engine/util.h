/* util — tiny text helpers shared by the engine's parsers (header only). */
#ifndef VF_UTIL_H
#define VF_UTIL_H

/* 1 for the C locale's white space (space, \t, \n, \v, \f, \r), as isspace()
 * without the locale; c is a byte value or a (possibly signed) char. */
static inline int is_space(int c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v';
}

#endif
