/* cmd_voxelize_grid — `vfly voxelize-grid GRID.vtk --dims XxYxZ --out VOL.slc`:
 * reads a VTK legacy unstructured grid, checks its cells, voxelizes it with
 * cva (per-cell front/back depth buffers, on the pool) and writes the scalar
 * SLC (0 outside every cell, 1..255 the scalar range inside). Optionally a
 * media SLC (density through a transfer function), its TEX colour, and a
 * scene file with a media instance. Prints key: value lines (counts, the
 * scalar range used, timings). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "cli.h"
#include "cva.h"
#include "plat.h"
#include "pool.h"
#include "save.h"
#include "vtk.h"

int cmd_voxelize_grid(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly voxelize-grid GRID.vtk --dims XxYxZ --out VOL.slc [--bounds "                     \
    "X0,X1,Y0,Y1,Z0,Z1 (default: the points' box)] [--range LO,HI (default: the scalar's)] "       \
    "[--scalar NAME (default: the first)] [--threads N (default: every CPU)] "                     \
    "[--media MEDIA.slc [--tex MEDIA.tex] [--tf LO,HI[,GAMMA] (default: the range, 1)] "           \
    "[--scene OUT.scene [--scene-base BASE.scene] [--name NAME (default: cloud)] "                 \
    "[--translate X,Y,Z (default: 0,0,0)] [--scale S (default: 1)] [--sigma S (default: "          \
    "0.01)] [--albedo R,G,B (default: 1,1,1)]]]"

static int parse_doubles(const char *s, double *out, int min, int max)
{
    int n = 0;
    const char *p = s;
    while (n < max) {
        char *end;
        errno = 0;
        double v = strtod(p, &end);
        if (errno || end == p || !isfinite(v))
            return -1;
        out[n++] = v;
        if (*end == '\0')
            break;
        if (*end != ',')
            return -1;
        p = end + 1;
    }
    return n >= min && n <= max && (n < max || strchr(p, ',') == NULL) ? n : -1;
}

static int parse_dims(const char *s, int d[3])
{
    const char *p = s;
    for (int k = 0; k < 3; k++) {
        char *end;
        errno = 0;
        long v = strtol(p, &end, 10);
        if (errno || end == p || v < 1 || v > CVA_MAX_SIDE)
            return -1;
        d[k] = (int)v;
        if (k < 2) {
            if (*end != 'x' && *end != 'X')
                return -1;
            p = end + 1;
        } else if (*end) {
            return -1;
        }
    }
    return 0;
}

/* The file name part of path (scene paths are relative to the scene's folder). */
static const char *base_name(const char *path)
{
    const char *s = strrchr(path, '/');
    return s ? s + 1 : path;
}

static int write_scene(const char *scene_path, const char *base_path, const char *name,
                       const char *media, const char *tex, const double tr[3], double scale,
                       double sigma, const double albedo[3], arena *a)
{
    size_t cap = 1 << 16;
    char *buf = arena_push(a, cap, 1);
    if (!buf)
        return cli_fail("%s: %s", scene_path, a->error);
    size_t n = 0;
    if (base_path) {
        plat_file f;
        vf_err e;
        if (plat_file_map(base_path, &f, &e))
            return cli_fail_err(&e);
        if (f.size + 1024 > cap) {
            plat_file_unmap(&f);
            return cli_fail("%s: base scene larger than %zu bytes", base_path, cap - 1024);
        }
        memcpy(buf, f.data, f.size);
        n = f.size;
        plat_file_unmap(&f);
        if (n && buf[n - 1] != '\n')
            buf[n++] = '\n';
    } else {
        n = (size_t)snprintf(buf, cap, "vfly-scene 1\n");
    }
    int w = snprintf(buf + n, cap - n,
                     "# written by vfly voxelize-grid\n"
                     "instance %s kind=media slc=%s%s%s translate=%.9g,%.9g,%.9g "
                     "scale=%.9g,%.9g,%.9g albedo=%.4g,%.4g,%.4g sigma=%.6g\n",
                     name, base_name(media), tex ? " tex=" : "", tex ? base_name(tex) : "", tr[0],
                     tr[1], tr[2], scale, scale, scale, albedo[0], albedo[1], albedo[2], sigma);
    if (w < 0 || (size_t)w >= cap - n)
        return cli_fail("%s: scene line too long", scene_path);
    vf_err e;
    if (plat_write_atomic(scene_path, buf, n + (size_t)w, &e))
        return cli_fail_err(&e);
    return 0;
}

int cmd_voxelize_grid(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *in = NULL, *out = NULL, *media = NULL, *tex = NULL, *scene_path = NULL;
    const char *scene_base = NULL, *scalar = NULL, *name = "cloud";
    cva_desc d;
    memset(&d, 0, sizeof d);
    cva_tf tf = {.gamma = 1, .rgb_lo = {255, 255, 255}, .rgb_hi = {255, 255, 255}};
    double tr[3] = {0, 0, 0}, scale = 1, sigma = 0.01, albedo[3] = {1, 1, 1};
    int have_tr = 0, have_dims = 0, threads = cli_default_workers();
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        double tmp[6];
        if (o[0] != '-' || !o[1]) {
            if (in)
                return cli_usage_error(USAGE, "voxelize-grid: one GRID only, got '%s' and '%s'", in,
                                       o);
            in = o;
            continue;
        }
        if (!v)
            return cli_usage_error(USAGE, "voxelize-grid: %s needs a value", o);
        i++;
        if (!strcmp(o, "--dims")) {
            if (parse_dims(v, d.dims))
                return cli_usage_error(
                    USAGE, "voxelize-grid: --dims: expected XxYxZ, each 1..%d, got '%s'",
                    CVA_MAX_SIDE, v);
            have_dims = 1;
        } else if (!strcmp(o, "--bounds")) {
            if (parse_doubles(v, d.bounds, 6, 6) != 6)
                return cli_usage_error(USAGE,
                                       "voxelize-grid: --bounds: expected X0,X1,Y0,Y1,Z0,Z1");
            for (int k = 0; k < 3; k++)
                if (!(d.bounds[2 * k + 1] > d.bounds[2 * k]))
                    return cli_usage_error(
                        USAGE, "voxelize-grid: --bounds: max must exceed min on %c", 'x' + k);
            d.have_bounds = 1;
        } else if (!strcmp(o, "--range")) {
            if (parse_doubles(v, d.range, 2, 2) != 2 || !(d.range[1] > d.range[0]))
                return cli_usage_error(USAGE,
                                       "voxelize-grid: --range: expected LO,HI with HI > LO");
            d.have_range = 1;
        } else if (!strcmp(o, "--tf")) {
            int n = parse_doubles(v, tmp, 2, 3);
            if (n < 2 || !(tmp[1] > tmp[0]) || (n == 3 && !(tmp[2] > 0)))
                return cli_usage_error(USAGE,
                                       "voxelize-grid: --tf: expected LO,HI[,GAMMA] with HI > LO");
            tf.lo = tmp[0];
            tf.hi = tmp[1];
            tf.gamma = n == 3 ? tmp[2] : 1;
        } else if (!strcmp(o, "--translate")) {
            if (cli_parse_vec3(v, tr))
                return cli_usage_error(USAGE, "voxelize-grid: --translate: expected X,Y,Z");
            have_tr = 1;
        } else if (!strcmp(o, "--scale")) {
            if (parse_doubles(v, tmp, 1, 1) != 1 || !(tmp[0] > 0))
                return cli_usage_error(USAGE, "voxelize-grid: --scale: expected a number > 0");
            scale = tmp[0];
        } else if (!strcmp(o, "--sigma")) {
            if (parse_doubles(v, tmp, 1, 1) != 1 || !(tmp[0] >= 0))
                return cli_usage_error(USAGE, "voxelize-grid: --sigma: expected a number >= 0");
            sigma = tmp[0];
        } else if (!strcmp(o, "--albedo")) {
            if (cli_parse_vec3(v, albedo) || albedo[0] < 0 || albedo[0] > 1 || albedo[1] < 0 ||
                albedo[1] > 1 || albedo[2] < 0 || albedo[2] > 1)
                return cli_usage_error(USAGE, "voxelize-grid: --albedo: expected R,G,B in 0..1");
        } else if (!strcmp(o, "--threads")) {
            if (cli_threads_opt("voxelize-grid", USAGE, v, &threads))
                return 2;
        } else if (!strcmp(o, "--out"))
            out = v;
        else if (!strcmp(o, "--media"))
            media = v;
        else if (!strcmp(o, "--tex"))
            tex = v;
        else if (!strcmp(o, "--scene"))
            scene_path = v;
        else if (!strcmp(o, "--scene-base"))
            scene_base = v;
        else if (!strcmp(o, "--scalar"))
            scalar = v;
        else if (!strcmp(o, "--name")) {
            for (const char *c = v; *c; c++)
                if (*c == ' ' || *c == '\t' || *c == '=' || *c == '#')
                    return cli_usage_error(USAGE, "voxelize-grid: --name: no spaces, '=' or '#'");
            if (!*v || strlen(v) > 60)
                return cli_usage_error(USAGE, "voxelize-grid: --name: 1..60 characters");
            name = v;
        } else
            return cli_usage_error(USAGE, "voxelize-grid: unknown option '%s'", o);
    }
    if (!in || !out || !have_dims)
        return cli_usage_error(USAGE, "voxelize-grid: %s is required",
                               !in    ? "GRID.vtk"
                               : !out ? "--out VOL.slc"
                                      : "--dims XxYxZ");
    if ((tex || scene_path) && !media)
        return cli_usage_error(USAGE, "voxelize-grid: --tex and --scene need --media");
    if (scene_base && !scene_path)
        return cli_usage_error(USAGE, "voxelize-grid: --scene-base needs --scene");

    arena a;
    if (cli_arena_init(&a,
                       cli_arena_plan(&in, 1, CLI_ARENA_PER_POST,
                                      (size_t)d.dims[0] * (size_t)d.dims[1] * (size_t)d.dims[2] * 8),
                       "voxelize-grid"))
        return 1;
    int rc = 1;
    vf_err e;
    err_clear(&e);
    pool *p = NULL;
    plat_file f = {0};
    if (plat_file_map(in, &f, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    uint64_t t0 = plat_now_ns();
    vtk_grid g;
    if (vtk_read(f.data, f.size, scalar, &a, &g, &e) || cva_check_cells(&g, &e)) {
        cli_fail("%s: %s", in, e.msg);
        goto done;
    }
    uint64_t t1 = plat_now_ns();
    if (pool_create(&a, threads, &p, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    size_t total = (size_t)d.dims[0] * (size_t)d.dims[1] * (size_t)d.dims[2];
    if (total > SLC_MAX_BYTES) {
        cli_fail("%s: --dims %dx%dx%d is %zu voxels, more than the SLC limit of %zu", out,
                 d.dims[0], d.dims[1], d.dims[2], total, (size_t)SLC_MAX_BYTES);
        goto done;
    }
    cva_out vo;
    memset(&vo, 0, sizeof vo);
    vo.slc = arena_push(&a, total, 64);
    if (!vo.slc) {
        cli_fail("%s: the %zu-byte volume does not fit: %s", out, total, a.error);
        goto done;
    }
    if (cva_voxelize(&g, &d, p, &a, &vo, &e)) {
        cli_fail("%s: %s", in, e.msg);
        goto done;
    }
    uint64_t t2 = plat_now_ns();
    uint64_t inside = 0;
    for (size_t i = 0; i < total; i++)
        inside += vo.slc[i] != 0;

    vol8 v = {.nx = d.dims[0], .ny = d.dims[1], .nz = d.dims[2], .channels = 1,
              .spacing = {(float)vo.spacing[0], (float)vo.spacing[1], (float)vo.spacing[2]},
              .data = vo.slc};
    if (save_slc(out, &v, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    printf("points: %u\ncells: %u\n", g.npoints, g.ncells);
    static const int types[] = {VTK_TETRA, VTK_VOXEL, VTK_HEXAHEDRON, VTK_WEDGE, VTK_PYRAMID};
    for (size_t k = 0; k < sizeof types / sizeof types[0]; k++)
        if (g.cell_type_count[types[k]])
            printf("cells_%s: %d\n", vtk_cell_name(types[k]), g.cell_type_count[types[k]]);
    printf("tets: %llu\n", (unsigned long long)vo.tets);
    printf("dims: %d %d %d\n", d.dims[0], d.dims[1], d.dims[2]);
    printf("origin: %.9g %.9g %.9g\n", vo.origin[0], vo.origin[1], vo.origin[2]);
    printf("spacing: %.9g %.9g %.9g\n", vo.spacing[0], vo.spacing[1], vo.spacing[2]);
    printf("scalar: %s\n", g.scalar ? g.scalar_name : "none");
    printf("range: %.9g %.9g\n", vo.range[0], vo.range[1]);
    printf("inside: %llu\n", (unsigned long long)inside);
    printf("writes: %llu\n", (unsigned long long)vo.writes);
    if (vo.writes)
        printf("value_min: %.9g\nvalue_max: %.9g\nvalue_mean: %.9g\n", vo.vmin, vo.vmax,
               vo.vsum / (double)vo.writes);
    printf("threads: %d\n", threads + 1);
    printf("read_ms: %.3f\nvoxelize_ms: %.3f\n", (double)(t1 - t0) / 1e6,
           (double)(t2 - t1) / 1e6);

    if (media) {
        uint32_t lut[256];
        cva_tf_lut(&tf, vo.range, lut);
        uint8_t *dens = arena_push(&a, total, 64);
        uint8_t *rgb = tex ? arena_push_array(&a, total, 3, 64) : NULL;
        if (!dens || (tex && !rgb)) {
            cli_fail("%s: the media volume does not fit: %s", media, a.error);
            goto done;
        }
        cva_apply_lut(vo.slc, total, lut, dens, rgb);
        vol8 mv = v;
        mv.data = dens;
        if (save_slc(media, &mv, &e)) {
            cli_fail_err(&e);
            goto done;
        }
        if (tex) {
            vol8 tv = v;
            tv.channels = 3;
            tv.data = rgb;
            if (save_tex(tex, &tv, &e)) {
                cli_fail_err(&e);
                goto done;
            }
        }
        if (scene_path) {
            if (!have_tr)
                for (int k = 0; k < 3; k++)
                    tr[k] = vo.origin[k] - 0.5 * vo.spacing[k];
            if (write_scene(scene_path, scene_base, name, media, tex, tr, scale, sigma, albedo,
                            &a))
                goto done;
        }
    }
    rc = 0;
done:
    if (p)
        pool_destroy(p);
    if (f.data)
        plat_file_unmap(&f);
    cli_arena_release(&a);
    return rc;
}
