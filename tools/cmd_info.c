/* cmd_info — `vfly info FILE [--raw SPEC]`: the contract's key: value lines
 * (format, width, height, channels, type, min, max, mean, voids; west,
 * south, east, north, dx, dy when georeferenced; depth and dz for
 * volumes). Integers print without a fraction; other values with up to 15
 * significant digits (mean) or 9 (samples, which are floats). */
#include <stdio.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "load.h"

int cmd_info(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly info FILE [--raw WxH:TYPE[:le|be][:planar|interleaved] (default: by content)] "   \
    "[--threads N (default: every CPU; the statistics are serial)]"

static void key(const char *k, double v, int digits)
{
    char b[64];
    printf("%s: %s\n", k, load_num(b, sizeof b, v, digits));
}

int cmd_info(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *path = NULL;
    load_opts opt = {0};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int workers;
        if ((!strcmp(a, "--raw") || !strcmp(a, "--threads")) && !v)
            return cli_usage_error(USAGE, "info: %s needs a value", a);
        if (!strcmp(a, "--raw")) {
            if (cli_raw_opt("info", USAGE, a, v))
                return 2;
            opt.raw_spec = argv[++i];
        } else if (!strcmp(a, "--threads")) {
            if (cli_threads_opt("info", USAGE, argv[++i], &workers))
                return 2;
        } else if (a[0] == '-' && a[1]) {
            return cli_usage_error(USAGE, "info: unknown option '%s'", a);
        } else if (!path)
            path = a;
        else
            return cli_usage_error(USAGE, "info: one FILE only, got '%s' and '%s'", path, a);
    }
    if (!path)
        return cli_usage_error(USAGE, "info: no FILE given");
    arena a;
    if (cli_arena_init(&a, cli_arena_plan(&path, 1, CLI_ARENA_PER_POST, 0), "info"))
        return 1;
    load_result res;
    vf_err e;
    if (load_any(path, &opt, &a, &res, &e)) {
        cli_arena_release(&a);
        return cli_fail_err(&e);
    }
    fmt_stats s;
    if (res.is_volume) {
        /* statistics over every voxel byte of every channel */
        size_t n = (size_t)res.v.nx * res.v.ny * res.v.nz * res.v.channels;
        double mn = 255, mx = 0, sum = 0;
        for (size_t k = 0; k < n; k++) {
            double v = res.v.data[k];
            mn = v < mn ? v : mn;
            mx = v > mx ? v : mx;
            sum += v;
        }
        s.min = mn;
        s.max = mx;
        s.mean = sum / (double)n;
        s.voids = 0;
    } else {
        fmt_stats_compute(&res.r, &s);
    }
    printf("format: %s\n", res.driver[0] ? res.driver : fmt_kind_name(res.kind));
    if (res.is_volume) {
        printf("width: %d\nheight: %d\ndepth: %d\nchannels: %d\ntype: u8\n", res.v.nx, res.v.ny,
               res.v.nz, res.v.channels);
    } else {
        printf("width: %d\nheight: %d\nchannels: %d\ntype: %s\n", res.r.width, res.r.height,
               res.r.channels, fmt_type_name(res.r.type));
    }
    key("min", s.min, 9);
    key("max", s.max, 9);
    key("mean", s.mean, 15);
    printf("voids: %zu\n", s.voids);
    if (res.is_volume) {
        key("dx", res.v.spacing[0], 9);
        key("dy", res.v.spacing[1], 9);
        key("dz", res.v.spacing[2], 9);
    } else if (res.r.g.valid) {
        key("west", res.r.g.west, 15);
        key("south", res.r.g.south, 15);
        key("east", res.r.g.east, 15);
        key("north", res.r.g.north, 15);
        key("dx", res.r.g.dx, 15);
        key("dy", res.r.g.dy, 15);
    }
    cli_arena_release(&a);
    return 0;
}
