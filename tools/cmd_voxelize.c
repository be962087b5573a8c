/* cmd_voxelize — `vfly voxelize`: terrain (+ colour) -> one SLC and one TEX per
 * tile and a scene file listing them (the report's terrain_voxelize).
 *
 * Tiles are voxelized one at a time into the tool arena (rewound after each
 * is written), so the peak memory is one tile, not the whole terrain. The
 * SLC holds density, the TEX colour; with --thin the tile is modeled as a
 * thin sheet in memory and written out dense (hidden voxels are solid, as
 * the sheet defines them). Prints key: value lines at the end. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "georef.h"
#include "load.h"
#include "plat.h"
#include "save.h"
#include "tool_engine.h"
#include "vfly.h"

int cmd_voxelize(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly voxelize --elev FILE [--color FILE (default: none)] [--tiles NXxNY (default: "    \
    "1x1)] [--lod K (default: 0)] [--lod-filter box|gauss|decimate (default: box)] "               \
    "[--splat SIGMA (default: 0, no splat)] [--splat-radius R (default: 2 SIGMA)] [--thin] "       \
    "[--zscale M (default: the post spacing)] [--exaggeration X (default: 1)] "                    \
    "[--spacing SX[,SY] (default: from the georeference, else 1)] "                                \
    "[--threads N (default: every CPU)] --out DIR"

static int parse_int(const char *s, int lo, int hi, int *out)
{
    if (!s || !*s)
        return -1;
    char *end;
    long v = strtol(s, &end, 10);
    if (*end || v < lo || v > hi)
        return -1;
    *out = (int)v;
    return 0;
}

static int parse_double(const char *s, double *out)
{
    if (!s || !*s)
        return -1;
    char *end;
    double v = strtod(s, &end);
    if (*end || !(v == v) || v > 1e300 || v < -1e300)
        return -1;
    *out = v;
    return 0;
}

int cmd_voxelize(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *elev_path = NULL, *color_path = NULL, *out = NULL;
    vf_voxelize_desc prm;
    memset(&prm, 0, sizeof prm);
    int threads = cli_default_workers(); /* workers besides the caller */
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        int bad = 0;
        if (!strcmp(o, "--thin")) {
            prm.thin = 1;
            continue;
        }
        if (!v)
            return cli_usage_error(USAGE, "voxelize: %s needs a value", o);
        i++;
        if (!strcmp(o, "--elev"))
            elev_path = v;
        else if (!strcmp(o, "--color") || !strcmp(o, "--colour"))
            color_path = v;
        else if (!strcmp(o, "--out"))
            out = v;
        else if (!strcmp(o, "--tiles"))
            bad = cli_parse_size(v, VF_VOXELIZE_MAX_TILES, &prm.tiles_x, &prm.tiles_y);
        else if (!strcmp(o, "--lod"))
            bad = parse_int(v, 0, VF_VOXELIZE_MAX_LOD, &prm.lod);
        else if (!strcmp(o, "--lod-filter")) {
            if (!strcmp(v, "box"))
                prm.lod_filter = VF_LOD_BOX;
            else if (!strcmp(v, "gauss"))
                prm.lod_filter = VF_LOD_GAUSS;
            else if (!strcmp(v, "decimate"))
                prm.lod_filter = VF_LOD_DECIMATE;
            else
                bad = 1;
        } else if (!strcmp(o, "--splat"))
            bad = parse_double(v, &prm.splat_sigma) || prm.splat_sigma < 0;
        else if (!strcmp(o, "--splat-radius"))
            bad = parse_int(v, 1, VF_VOXELIZE_MAX_RADIUS, &prm.splat_radius);
        else if (!strcmp(o, "--zscale"))
            bad = parse_double(v, &prm.zscale) || !(prm.zscale > 0);
        else if (!strcmp(o, "--exaggeration"))
            bad = parse_double(v, &prm.exaggeration) || !(prm.exaggeration > 0);
        else if (!strcmp(o, "--spacing")) {
            char *end;
            prm.spacing_x = strtod(v, &end);
            prm.spacing_y = prm.spacing_x;
            if (*end == ',')
                prm.spacing_y = strtod(end + 1, &end);
            bad = *end || !(prm.spacing_x > 0) || !(prm.spacing_y > 0);
        } else if (!strcmp(o, "--threads")) {
            if (cli_threads_opt("voxelize", USAGE, v, &threads))
                return 2;
        } else
            return cli_usage_error(USAGE, "voxelize: unknown option '%s'", o);
        if (bad)
            return cli_usage_error(USAGE, "voxelize: bad value '%s' for %s", v, o);
    }
    if (!elev_path)
        return cli_usage_error(USAGE, "voxelize: --elev FILE is required");
    if (!out)
        return cli_usage_error(USAGE, "voxelize: --out DIR is required");

    arena a;
    if (cli_arena_init(&a,
                       cli_arena_plan((const char *const[]){elev_path, color_path},
                                      color_path ? 2 : 1, CLI_ARENA_VOXEL_POST, 0),
                       "voxelize"))
        return 1;
    int rc = 1;
    vf_err e;
    err_clear(&e);
    vf_engine *eng = NULL;
    raster elev, color;
    if (load_raster(elev_path, NULL, &a, &elev, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    if (elev.channels != 1) {
        cli_fail("%s: %d channels; an elevation needs 1", elev_path, elev.channels);
        goto done;
    }
    if (color_path && load_color(color_path, NULL, &elev, &a, &color, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    /* the scene text and the file names first: the engine takes the rest */
    char *scene = NULL, *path = NULL;
    size_t scene_cap = 4096 + (size_t)(prm.tiles_x > 0 ? prm.tiles_x : 1) *
                                  (size_t)(prm.tiles_y > 0 ? prm.tiles_y : 1) * 256;
    scene = arena_push(&a, scene_cap, 1);
    path = arena_push(&a, 4096 + strlen(out), 1);
    if (!scene || !path) {
        cli_fail("voxelize: %s", a.error);
        goto done;
    }
    size_t base = arena_get_mark(&a), high0 = a.high;
    if (tool_engine_open(&a, threads, "voxelize", &eng))
        goto done;
    vf_raster er = tool_raster(&elev), cr = color_path ? tool_raster(&color) : er;
    prm.elev = &er;
    prm.color = color_path ? &cr : NULL;
    vf_voxelizer *vz;
    vf_voxelize_info plan;
    if (vf_engine_voxelizer(eng, &prm, &vz, &plan)) {
        cli_fail("%s: %s", elev_path, vf_engine_error(eng));
        goto done;
    }
    if (plat_mkdir_p(out, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    size_t sn = (size_t)snprintf(scene, scene_cap,
                                 "vfly-scene 1\n# written by vfly voxelize from %s\n"
                                 "# %d x %d tiles, lod %d, %.6g x %.6g x %.6g m per voxel\n",
                                 elev_path, plan.tiles_x, plan.tiles_y, prm.lod, plan.spacing[0],
                                 plan.spacing[1], plan.spacing[2]);
    int count = plan.tiles_x * plan.tiles_y, tty = isatty(2);
    size_t voxels = 0, stored = 0, peak = high0, file_bytes = 0;
    uint64_t t0 = plat_now_ns(), model_ns = 0;
    for (int ty = 0; ty < plan.tiles_y; ty++)
        for (int tx = 0; tx < plan.tiles_x; tx++) {
            int n = ty * plan.tiles_x + tx;
            if (tty)
                fprintf(stderr, "\rvoxelize: tile %d/%d", n + 1, count);
            size_t m = vf_engine_mark(eng);
            vf_voxel_tile t;
            uint64_t m0 = plat_now_ns();
            if (vf_voxelizer_tile(eng, vz, tx, ty, &t)) {
                if (tty)
                    fputc('\n', stderr);
                cli_fail("%s: %s", elev_path, vf_engine_error(eng));
                goto done;
            }
            model_ns += plat_now_ns() - m0;
            size_t nvox = (size_t)t.nx * t.ny * t.nz;
            voxels += nvox;
            stored += t.stored;
            uint8_t *slc, *tex;
            if (vf_engine_tile_planes(eng, &t, &slc, &tex)) {
                if (tty)
                    fputc('\n', stderr);
                cli_fail("%s", vf_engine_error(eng));
                goto done;
            }
            vol8 sv = {.nx = t.nx, .ny = t.ny, .nz = t.nz, .channels = 1, .data = slc};
            for (int i = 0; i < 3; i++)
                sv.spacing[i] = (float)t.spacing[i];
            vol8 tv = sv;
            tv.channels = 3;
            tv.data = tex;
            char name[64];
            snprintf(name, sizeof name, "tile_%d_%d", tx, ty);
            snprintf(path, 4096 + strlen(out), "%s/%s.slc", out, name);
            if (save_slc(path, &sv, &e)) {
                if (tty)
                    fputc('\n', stderr);
                cli_fail_err(&e);
                goto done;
            }
            snprintf(path, 4096 + strlen(out), "%s/%s.tex", out, name);
            if (save_tex(path, &tv, &e)) {
                if (tty)
                    fputc('\n', stderr);
                cli_fail_err(&e);
                goto done;
            }
            file_bytes += nvox * 4;
            int w = snprintf(scene + sn, scene_cap - sn,
                             "instance %s kind=terrain slc=%s.slc tex=%s.tex "
                             "translate=%.17g,%.17g,%.17g\n",
                             name, name, name, t.origin[0], t.origin[1], t.origin[2]);
            if (w < 0 || (size_t)w >= scene_cap - sn) {
                cli_fail("voxelize: scene too long");
                goto done;
            }
            sn += (size_t)w;
            size_t used = base + vf_engine_arena_high(eng);
            peak = used > peak ? used : peak;
            vf_engine_rewind(eng, m);
        }
    if (tty)
        fputc('\n', stderr);
    snprintf(path, 4096 + strlen(out), "%s/terrain.scene", out);
    if (plat_write_atomic(path, scene, sn, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    double secs = (double)(plat_now_ns() - t0) * 1e-9;
    printf("scene: %s\n", path);
    printf("tiles: %d\n", count);
    printf("grid: %dx%d\n", plan.width, plan.height);
    printf("spacing: %.6g,%.6g,%.6g\n", plan.spacing[0], plan.spacing[1], plan.spacing[2]);
    printf("voxels: %zu\n", voxels);
    printf("stored_voxels: %zu\n", stored);
    printf("model_ms: %.3f\n", (double)model_ns * 1e-6);
    printf("total_ms: %.3f\n", secs * 1e3);
    printf("arena_bytes: %zu\n", peak);
    printf("threads: %d\n", threads + 1);
    printf("file_voxel_bytes: %zu\n", file_bytes);
    rc = 0;
done:
    if (eng)
        tool_engine_close(eng);
    cli_arena_release(&a);
    return rc;
}
