/* cmd_info — `vfly info FILE [--raw SPEC]`: the contract's key: value lines
 * (format, width, height, channels, type, min, max, mean, voids; west,
 * south, east, north, dx, dy when georeferenced; depth and dz for
 * volumes). Integers print without a fraction; other values with up to 15
 * significant digits (mean) or 9 (samples, which are floats). A terrain
 * pack (.vfp) prints its validated header instead: level 0's size, tiles,
 * levels, height range, spacing, voxel height, ready records and bytes
 * (no mean or voids: those would read every tile). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "gdal_in.h"
#include "load.h"
#include "pack.h"
#include "plat.h"

int cmd_info(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly info FILE [--raw WxH:TYPE[:le|be][:planar|interleaved] (default: by content)] "   \
    "[--threads N (default: every CPU; the statistics are serial)]"

static void key(const char *k, double v, int digits)
{
    char b[64];
    printf("%s: %s\n", k, load_num(b, sizeof b, v, digits));
}

/* 1 when f is a terrain pack (its magic), else 0. */
static int is_pack(const plat_file *f)
{
    return f->size >= 8 && !memcmp(f->data, PACK_MAGIC, 8);
}

/* The pack's header lines; 1 (the message printed) when it is malformed. */
static int pack_lines(const char *path, const plat_file *f)
{
    pack_info pi;
    vf_err e;
    err_clear(&e);
    if (pack_read_header(f->data, f->size, f->size, &pi, &e) != VF_OK)
        return cli_fail("%s: %s", path, e.msg);
    printf("format: vfp\nversion: %d\nwidth: %u\nheight: %u\nchannels: 1\ntype: u16\ncolor: %s\n",
           PACK_VERSION, pi.width, pi.height, pi.has_color ? "yes" : "no");
    key("min", pi.hmin, 9);
    key("max", pi.hmax, 9);
    printf("tile: %u\napron: %u\nlevels: %u\ntiles: %u\n", pi.tile, pi.apron, pi.levels,
           pi.tile_count);
    key("spacing_x", pi.spacing_x, 15);
    key("spacing_y", pi.spacing_y, 15);
    key("dz", pi.dz, 15);
    key("splat", pi.splat_sigma, 9);
    printf("slot_bytes: %llu\nready: %s\nbytes: %llu\n",
           (unsigned long long)pi.max_volume_bytes, pi.ready ? "yes" : "no",
           (unsigned long long)pi.file_bytes);
    if (pi.g.valid) {
        key("west", pi.g.west, 15);
        key("south", pi.g.south, 15);
        key("east", pi.g.east, 15);
        key("north", pi.g.north, 15);
        key("dx", pi.g.dx, 15);
        key("dy", pi.g.dy, 15);
    }
    return 0;
}

/* The raster lines after format: size, type, statistics, georeference. */
static void raster_lines(int w, int h, int ch, vf_type t, const fmt_stats *s, const geo *g)
{
    printf("width: %d\nheight: %d\nchannels: %d\ntype: %s\n", w, h, ch, fmt_type_name(t));
    key("min", s->min, 9);
    key("max", s->max, 9);
    key("mean", s->mean, 15);
    printf("voids: %zu\n", s->voids);
    if (g->valid) {
        key("west", g->west, 15);
        key("south", g->south, 15);
        key("east", g->east, 15);
        key("north", g->north, 15);
        key("dx", g->dx, 15);
        key("dy", g->dy, 15);
    }
}

/* A file GDAL reads: the lines from strips read by windows (gdal_load's,
 * gdal_strip_rows), so a raster of any size is described in bounded
 * memory; the statistics are summed in raster order, as fmt_stats_compute
 * sums a loaded raster. */
static int gdal_lines(const char *path)
{
    gdal_ds *ds;
    vf_err e;
    if (gdal_open(&path, 1, &ds, &e) != VF_OK)
        return cli_fail_err(&e);
    const gdal_desc *d = gdal_describe(ds);
    size_t row = (size_t)d->width * (size_t)d->channels;
    int strip = gdal_strip_rows(ds);
    float *buf = malloc(row * (size_t)strip * sizeof *buf);
    if (!buf) {
        gdal_close(ds);
        return cli_fail("%s: out of memory", path);
    }
    fmt_stats_sum sum;
    fmt_stats_start(&sum);
    vf_status st = VF_OK;
    for (int y = 0; y < d->height && st == VF_OK; y += strip) {
        int hh = d->height - y < strip ? d->height - y : strip;
        st = gdal_read(ds, d->channels, 0, y, d->width, hh, d->width, hh, buf, &e);
        if (st == VF_OK)
            fmt_stats_add(&sum, buf, row * (size_t)hh);
    }
    free(buf);
    if (st != VF_OK) {
        gdal_close(ds);
        return cli_fail("%s: %s", path, e.msg);
    }
    fmt_stats s;
    fmt_stats_end(&sum, &s);
    printf("format: %s\n", d->driver);
    raster_lines(d->width, d->height, d->channels, d->type, &s, &d->g);
    gdal_close(ds);
    return 0;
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
    if (!opt.raw_spec) { /* a terrain pack: its header, without loading the tiles */
        plat_file f;
        vf_err fe;
        if (plat_file_map(path, &f, &fe) == VF_OK) {
            int pack = is_pack(&f), rc = pack ? pack_lines(path, &f) : 0;
            plat_file_unmap(&f);
            if (pack)
                return rc;
        }
        if (gdal_available() && !load_is_native(path, NULL))
            return gdal_lines(path);
    }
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
        key("min", s.min, 9);
        key("max", s.max, 9);
        key("mean", s.mean, 15);
        printf("voids: %zu\n", s.voids);
        key("dx", res.v.spacing[0], 9);
        key("dy", res.v.spacing[1], 9);
        key("dz", res.v.spacing[2], 9);
    } else {
        raster_lines(res.r.width, res.r.height, res.r.channels, res.r.type, &s, &res.r.g);
    }
    cli_arena_release(&a);
    return 0;
}
