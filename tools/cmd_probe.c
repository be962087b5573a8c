/* cmd_probe — `vfly probe FILE COL ROW [COL ROW ...] [--raw SPEC]`: one line
 * per point, the sample (or "R G B") or "void". COL/ROW count from the
 * top-left (north-west) corner. For SLC/TEX volumes the points are triples
 * X Y Z of voxel indices as stored. A point outside the grid is an error. */
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "load.h"

int cmd_probe(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly probe FILE COL ROW [COL ROW ...] [--raw WxH:TYPE[:le|be][:planar|interleaved] "   \
    "(default: by content)] [--threads N (default: every CPU; probing is serial)]"

static int parse_index(const char *s, long *v)
{
    char *end;
    errno = 0;
    *v = strtol(s, &end, 10);
    return errno || end == s || *end ? -1 : 0;
}

int cmd_probe(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *path = NULL;
    load_opts opt = {0};
    long pts[2 * 4096];
    int np = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int workers;
        if ((!strcmp(a, "--raw") || !strcmp(a, "--threads")) && !v)
            return cli_usage_error(USAGE, "probe: %s needs a value", a);
        if (!strcmp(a, "--raw")) {
            if (cli_raw_opt("probe", USAGE, a, v))
                return 2;
            opt.raw_spec = argv[++i];
        } else if (!strcmp(a, "--threads")) {
            if (cli_threads_opt("probe", USAGE, argv[++i], &workers))
                return 2;
        } else if (a[0] == '-' && a[1] && !(a[1] >= '0' && a[1] <= '9')) {
            return cli_usage_error(USAGE, "probe: unknown option '%s'", a);
        } else if (!path) {
            path = a;
        } else {
            if (np >= (int)(sizeof pts / sizeof pts[0]))
                return cli_usage_error(USAGE, "probe: at most %zu coordinates",
                                       sizeof pts / sizeof pts[0]);
            if (parse_index(a, &pts[np]))
                return cli_usage_error(USAGE, "probe: '%s' is not an integer coordinate", a);
            np++;
        }
    }
    if (!path)
        return cli_usage_error(USAGE, "probe: no FILE given");
    if (np == 0)
        return cli_usage_error(USAGE, "probe: no COL ROW given");
    arena a;
    if (cli_arena_init(&a, cli_arena_plan(&path, 1, CLI_ARENA_PER_POST, 0), "probe"))
        return 1;
    load_result res;
    vf_err e;
    if (load_any(path, &opt, &a, &res, &e)) {
        cli_arena_release(&a);
        return cli_fail_err(&e);
    }
    int per = res.is_volume ? 3 : 2;
    if (np % per) {
        cli_arena_release(&a);
        return cli_fail("%s: probe takes %s", path,
                        per == 3 ? "X Y Z triples for a volume" : "COL ROW pairs") + 1;
    }
    /* validate every point first, so output is all or nothing */
    for (int k = 0; k < np; k += per) {
        long c = pts[k], r = pts[k + 1];
        int w = res.is_volume ? res.v.nx : res.r.width, h = res.is_volume ? res.v.ny : res.r.height;
        int bad = c < 0 || r < 0 || c >= w || r >= h;
        if (res.is_volume)
            bad |= pts[k + 2] < 0 || pts[k + 2] >= res.v.nz;
        if (bad) {
            cli_arena_release(&a);
            if (res.is_volume)
                return cli_fail("%s: point (%ld, %ld, %ld) outside the %dx%dx%d volume", path, c,
                                r, pts[k + 2], res.v.nx, res.v.ny, res.v.nz);
            return cli_fail("%s: point (%ld, %ld) outside the %dx%d raster", path, c, r, w, h);
        }
    }
    char b[64];
    for (int k = 0; k < np; k += per) {
        if (res.is_volume) {
            const vol8 *v = &res.v;
            size_t base = (((size_t)pts[k + 2] * (size_t)v->ny + (size_t)pts[k + 1]) *
                               (size_t)v->nx +
                           (size_t)pts[k]) *
                          (size_t)v->channels;
            for (int c = 0; c < v->channels; c++)
                printf(c ? " %u" : "%u", v->data[base + (size_t)c]);
            putchar('\n');
            continue;
        }
        const raster *r = &res.r;
        int any_void = 0;
        for (int c = 0; c < r->channels; c++)
            any_void |= isnan(raster_at(r, (int)pts[k], (int)pts[k + 1], c));
        if (any_void) {
            puts("void");
            continue;
        }
        for (int c = 0; c < r->channels; c++) {
            float v = raster_at(r, (int)pts[k], (int)pts[k + 1], c);
            printf(c ? " %s" : "%s", load_num(b, sizeof b, v, 9));
        }
        putchar('\n');
    }
    cli_arena_release(&a);
    return 0;
}
