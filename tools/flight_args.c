/* flight_args — the shared arguments of `vfly fly` and `vfly movie`
 * (flight_args.h). */
#include "flight_args.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli.h"
#include "plat.h"

int flight_arg(const char *cmd, const char *usage, int argc, char **argv, int *i,
               const flight_opts *o)
{
    const char *a = argv[*i], *v = *i + 1 < argc ? argv[*i + 1] : NULL;
    if (a[0] != '-') {
        if (*o->input)
            return cli_usage_error(usage, "%s: more than one INPUT ('%s')", cmd, a);
        *o->input = a;
        return 0;
    }
    if (!v)
        return cli_usage_error(usage, "%s: %s needs a value", cmd, a);
    ++*i;
    char *end = NULL;
    if (!strcmp(a, "--fps")) {
        *o->fps = strtod(v, &end);
        if (*end || !(*o->fps >= 1 && *o->fps <= 1000))
            return cli_usage_error(usage, "%s: --fps expects 1..1000, got '%s'", cmd, v);
    } else if (!strcmp(a, "--arena-mb")) {
        *o->arena_mb = (int)strtol(v, &end, 10);
        if (*end || *o->arena_mb < 8 || *o->arena_mb > 1 << 20)
            return cli_usage_error(usage, "%s: --arena-mb expects 8 or more, got '%s'", cmd, v);
    } else if (!strcmp(a, "--tile")) {
        unsigned t;
        if (cli_parse_tile(cmd, v, &t)) {
            fprintf(stderr, "%s\n", usage); /* after its "vfly: ..." line */
            return 2;
        }
        *o->tile = (int)t;
    } else if (!strcmp(a, "--fov")) {
        *o->fov = strtod(v, &end);
        if (*end || !(*o->fov >= 1 && *o->fov <= 170))
            return cli_usage_error(usage, "%s: --fov expects degrees in 1..170, got '%s'", cmd, v);
    } else if (!strcmp(a, "--path")) {
        *o->path = v;
    } else if (!strcmp(a, "--color")) {
        *o->color = v;
    } else {
        return 1;
    }
    return 0;
}

int flight_path_load(const char *name, arena *a, double width_m, double height_m, double hmax,
                     path *cp)
{
    vf_err e;
    plat_file pf;
    if (plat_file_map(name, &pf, &e) != VF_OK)
        return cli_fail_err(&e);
    vf_status s = path_parse(a, (const char *)pf.data, pf.size, cp, &e);
    plat_file_unmap(&pf);
    if (s == VF_OK)
        s = path_resolve(a, cp, width_m, height_m, hmax, &e);
    if (s != VF_OK)
        return cli_fail("%s: %s", name, e.msg);
    return 0;
}
