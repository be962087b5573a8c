/* cmd_format — `vfly format --elev FILE [--color FILE] --out DIR`: the
 * report's terrain_format utility. Splits the terrain into components and
 * writes each as an SGI RGB file in DIR: elev.rgb (16-bit unless the
 * elevation is 8-bit), and with --color r.rgb, g.rgb, b.rgb (at the colour
 * file's depth, 8 or 16 bits). Elevations must fit 0..65535 after adding
 * --elev-offset M. Without --elev-offset, heights below zero (bathymetry, the
 * Dead Sea shore) choose the offset: the whole metres that lift the lowest
 * post to 0; it is printed on the elev line and recorded in elev.rgb's SGI
 * image name ("vfly elev-offset M"). Voids are written as 0 and counted.
 * Options: --raw SPEC / --color-raw SPEC for raw inputs, --verbatim for
 * uncompressed SGI, --threads N (accepted; the work is sequential). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "georef.h"
#include "load.h"
#include "plat.h"
#include "save.h"

int cmd_format(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly format --elev FILE [--color FILE] --out DIR [--elev-offset M (default: 0, or "    \
    "what lifts heights below zero to 0)] [--raw SPEC (default: by content)] "                     \
    "[--color-raw SPEC (default: by content)] [--verbatim (default: RLE)] "                        \
    "[--threads N (default: every CPU; the work is serial)]"

int cmd_format(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *elev = NULL, *color = NULL, *dir = NULL;
    load_opts eo = {0}, co = {0};
    double offset = 0;
    int verbatim = 0, have_offset = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int workers;
        if (!strcmp(a, "--verbatim")) {
            verbatim = 1;
            continue;
        }
        if (strcmp(a, "--elev") && strcmp(a, "--color") && strcmp(a, "--out") &&
            strcmp(a, "--raw") && strcmp(a, "--color-raw") && strcmp(a, "--elev-offset") &&
            strcmp(a, "--threads"))
            return cli_usage_error(USAGE,
                                   a[0] == '-' ? "format: unknown option '%s'"
                                               : "format: unexpected argument '%s'",
                                   a);
        if (!v)
            return cli_usage_error(USAGE, "format: %s needs a value", a);
        i++;
        if (!strcmp(a, "--elev"))
            elev = v;
        else if (!strcmp(a, "--color"))
            color = v;
        else if (!strcmp(a, "--out"))
            dir = v;
        else if (!strcmp(a, "--raw") || !strcmp(a, "--color-raw")) {
            if (cli_raw_opt("format", USAGE, a, v))
                return 2;
            (a[2] == 'r' ? &eo : &co)->raw_spec = v;
        } else if (!strcmp(a, "--elev-offset")) {
            char *end;
            offset = strtod(v, &end);
            if (end == v || *end || !isfinite(offset) || fabs(offset) > 1e6)
                return cli_usage_error(USAGE, "format: --elev-offset: '%s' is not a number", v);
            have_offset = 1;
        } else if (cli_threads_opt("format", USAGE, v, &workers)) {
            return 2;
        }
    }
    if (!elev)
        return cli_usage_error(USAGE, "format: --elev FILE is required");
    if (!dir)
        return cli_usage_error(USAGE, "format: --out DIR is required");

    arena ar;
    if (cli_arena_init(&ar, cli_arena_plan((const char *const[]){elev, color}, color ? 2 : 1, CLI_ARENA_PER_POST, 0),
                       "format"))
        return 1;
    int rc = 1;
    vf_err e;
    raster er, cr;
    char path[4096];
    if (load_raster(elev, &eo, &ar, &er, &e)) {
        rc = cli_fail_err(&e);
        goto done;
    }
    if (er.channels != 1) {
        rc = cli_fail("%s: elevation has %d channels, expected 1", elev, er.channels);
        goto done;
    }
    if (color) {
        if (load_color(color, &co, &er, &ar, &cr, &e)) {
            rc = cli_fail_err(&e);
            goto done;
        }
        if (cr.width != er.width || cr.height != er.height) {
            rc = cli_fail("%s: colour is %dx%d, elevation %s is %dx%d", color, cr.width,
                          cr.height, elev, er.width, er.height);
            goto done;
        }
        if (cr.channels < 3) {
            rc = cli_fail("%s: colour has %d channel(s), expected RGB", color, cr.channels);
            goto done;
        }
    }
    if (plat_mkdir_p(dir, &e)) {
        rc = cli_fail_err(&e);
        goto done;
    }

    /* elevation: shift, check the range, keep voids as 0 */
    size_t n = (size_t)er.width * (size_t)er.height, voids = 0, frac = 0;
    if (!have_offset) {
        double lo = 0;
        for (size_t k = 0; k < n; k++)
            if (!isnan(er.data[k]) && er.data[k] < lo)
                lo = er.data[k];
        offset = lo < 0 ? ceil(-lo) : 0;
    }
    int bits = er.type == VF_TYPE_U8 && offset == 0 ? 8 : 16;
    double hi = bits == 8 ? 255 : 65535;
    for (size_t k = 0; k < n; k++) {
        float v = er.data[k];
        if (isnan(v)) {
            voids++;
            continue;
        }
        double s = (double)v + offset;
        if (s < -0.5 || s >= hi + 0.5) {
            rc = cli_fail("%s: elevation %g at column %zu row %zu does not fit 0..%.0f%s", elev,
                          (double)v, k % (size_t)er.width, k / (size_t)er.width, hi,
                          offset == 0 ? " (use --elev-offset M)" : " with that offset");
            goto done;
        }
        if (s != floor(s))
            frac++;
        er.data[k] = (float)s;
    }
    char name[80];
    snprintf(name, sizeof name, "vfly elev-offset %g", offset);
    save_opts so = {.bits = bits, .sgi_verbatim = verbatim, .sgi_name = offset != 0 ? name : NULL};
    snprintf(path, sizeof path, "%s/elev.rgb", dir);
    if (save_raster(path, &er, &so, &e)) {
        rc = cli_fail_err(&e);
        goto done;
    }
    printf("elev: %s %dx%d %d-bit offset %g voids %zu rounded %zu\n", path, er.width, er.height,
           bits, offset, voids, frac);

    if (color) {
        static const char *const names[3] = {"r", "g", "b"};
        static const char *const keys[3] = {"red", "green", "blue"};
        raster comp;
        arena_mark m = arena_get_mark(&ar);
        int cbits = cr.type == VF_TYPE_U8 ? 8 : 16;
        for (int c = 0; c < 3; c++) {
            arena_rewind(&ar, m);
            if (fmt_raster_alloc(&ar, cr.width, cr.height, 1, cr.type, &comp, &e)) {
                rc = cli_fail_err(&e);
                goto done;
            }
            for (size_t k = 0; k < n; k++)
                comp.data[k] = cr.data[k * (size_t)cr.channels + (size_t)c];
            snprintf(path, sizeof path, "%s/%s.rgb", dir, names[c]);
            so.bits = cbits;
            so.sgi_name = NULL;
            if (save_raster(path, &comp, &so, &e)) {
                rc = cli_fail_err(&e);
                goto done;
            }
            printf("%s: %s %dx%d %d-bit\n", keys[c], path, comp.width, comp.height, cbits);
        }
    }
    rc = 0;
done:
    cli_arena_release(&ar);
    return rc;
}
