/* cli — shared argument parsing and error printing for the vfly commands. */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int cli_fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("vfly: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    return 1;
}

int cli_fail_err(const vf_err *e)
{
    return cli_fail("%s", e->msg[0] ? e->msg : vf_status_str(e->code));
}

int cli_parse_threads(const char *s)
{
    if (!s)
        return -1;
    if (strcmp(s, "auto") == 0)
        return 1024; /* callers clamp to the machine */
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < 0 || v > 256) {
        cli_fail("--threads: expected a number from 0 to 256, got '%s'", s);
        return -1;
    }
    return (int)v;
}

int cli_parse_size(const char *s, int max, int *w, int *h)
{
    char *end;
    errno = 0;
    long a = strtol(s, &end, 10);
    if (errno || end == s || (*end != 'x' && *end != 'X'))
        return -1;
    const char *p = end + 1;
    long b = strtol(p, &end, 10);
    if (errno || end == p || *end || a < 1 || b < 1 || a > max || b > max)
        return -1;
    *w = (int)a;
    *h = (int)b;
    return 0;
}

int cli_parse_vec3(const char *s, double out[3])
{
    const char *p = s;
    for (int i = 0; i < 3; i++) {
        char *end;
        errno = 0;
        out[i] = strtod(p, &end);
        if (errno || end == p || !isfinite(out[i]))
            return -1;
        if (i < 2) {
            if (*end != ',')
                return -1;
            p = end + 1;
        } else if (*end) {
            return -1;
        }
    }
    return 0;
}
