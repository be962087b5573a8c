/* cmd_pack — `vfly pack INPUT... [--color FILE] [--tile N] [--splat SIGMA] --out FILE.vfp`.
 *
 * One input, or a mosaic of georeferenced cells with the same post spacing
 * (DTED/HGT cells side by side; shared edge posts are taken once). When an
 * input is not a native format, every input goes through GDAL instead (one
 * in-memory VRT for several) and is read by windows per tile
 * (tools/source.c), never decoded whole. The pack
 * is written to FILE.vfp.tmp.PID with positioned writes and renamed into
 * place when complete, so an interrupted build never leaves a pack behind
 * (a device such as /dev/null is written in place). Every stage after the
 * read (the input is mapped, not copied) runs on --threads: the colour and
 * the level pyramid by row bands (packer_raster_prepare_mt, which also
 * yields the height range, so no pass over the tiles is needed for it),
 * then the tiles (packer_build_split), each worker writing its own tiles'
 * records and index entries at their offsets as it finishes them; under
 * mpirun the ranks share the tiles and write with MPI-IO. The bytes do not
 * depend on --threads or the ranks. */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "georef.h"
#include "load.h"
#include "mpi_job.h"
#include "packer.h"
#include "source.h"

int cmd_pack(int argc, char **argv);

#define MAX_INPUTS 64

#define USAGE                                                                                      \
    "usage: vfly pack INPUT... [--color FILE (default: none)] [--tile N (default: 128)] "          \
    "[--splat SIGMA (default: 1)] [--ready (default: off)] [--threads N (default: every CPU)] "     \
    "--out FILE.vfp"

/* Places georeferenced cells into one raster (posts on a common lattice). */
static int mosaic(raster *in, int n, const char **names, arena *a, raster *out)
{
    if (n == 1) {
        *out = in[0];
        return 0;
    }
    double dx = in[0].g.dx, dy = in[0].g.dy;
    double W = 1e30, S = 1e30, E = -1e30, N = -1e30;
    for (int i = 0; i < n; i++) {
        if (!in[i].g.valid || in[i].channels != 1)
            return cli_fail("%s: a mosaic needs georeferenced single-channel inputs", names[i]);
        if (fabs(in[i].g.dx - dx) > 1e-9 * dx || fabs(in[i].g.dy - dy) > 1e-9 * dy)
            return cli_fail("%s: post spacing %gx%g differs from %s (%gx%g)", names[i],
                            in[i].g.dx, in[i].g.dy, names[0], dx, dy);
        W = fmin(W, in[i].g.west);
        S = fmin(S, in[i].g.south);
        E = fmax(E, in[i].g.east);
        N = fmax(N, in[i].g.north);
    }
    double k = in[0].g.geographic ? 3600.0 : 1.0; /* degrees -> arc seconds */
    long w = lround((E - W) * k / dx) + 1, h = lround((N - S) * k / dy) + 1;
    if (w < 1 || h < 1 || w > 65536 || h > 65536)
        return cli_fail("mosaic: %ldx%ld posts", w, h);
    *out = in[0];
    out->width = (int)w;
    out->height = (int)h;
    out->g.west = W;
    out->g.south = S;
    out->g.east = E;
    out->g.north = N;
    out->data = arena_push_array(a, (size_t)w * (size_t)h, sizeof(float), 64);
    if (!out->data)
        return cli_fail("mosaic: %s", a->error);
    for (size_t i = 0; i < (size_t)w * (size_t)h; i++)
        out->data[i] = NAN;
    for (int i = 0; i < n; i++) {
        long x0 = lround((in[i].g.west - W) * k / dx), y0 = lround((N - in[i].g.north) * k / dy);
        for (int y = 0; y < in[i].height; y++)
            for (int x = 0; x < in[i].width; x++)
                out->data[(size_t)(y0 + y) * (size_t)w + (size_t)(x0 + x)] = raster_at(&in[i], x, y, 0);
    }
    out->voids = 0;
    for (size_t i = 0; i < (size_t)w * (size_t)h; i++)
        out->voids += isnan(out->data[i]) ? 1 : 0;
    return 0;
}

int cmd_pack(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *names[MAX_INPUTS], *out = NULL, *color = NULL;
    int n = 0;
    uint32_t tile = 128;
    double sigma = PACK_DEFAULT_SIGMA;
    int workers = cli_default_workers(); /* threads in all = workers + the caller */
    int ready = 0; /* --ready: also the tiles' ready-to-draw records (docs/streaming.md) */
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--out") && i + 1 < argc) {
            out = argv[++i];
        } else if (!strcmp(argv[i], "--color") && i + 1 < argc) {
            color = argv[++i];
        } else if (!strcmp(argv[i], "--tile") && i + 1 < argc) {
            unsigned t;
            if (cli_parse_tile("pack", argv[++i], &t)) {
                fputs(USAGE "\n", stderr); /* after its "vfly: ..." line */
                return 2;
            }
            tile = t;
        } else if (!strcmp(argv[i], "--splat") && i + 1 < argc) {
            char *end;
            sigma = strtod(argv[++i], &end);
            if (*end || !(sigma >= 0 && sigma <= PACK_MAX_SIGMA))
                return cli_usage_error(USAGE,
                                       "pack: --splat expects a sigma in 0..%g voxels, got '%s'",
                                       PACK_MAX_SIGMA, argv[i]);
        } else if (!strcmp(argv[i], "--threads") && i + 1 < argc) {
            if (cli_threads_opt("pack", USAGE, argv[++i], &workers))
                return 2;
        } else if (!strcmp(argv[i], "--ready")) {
            ready = 1;
        } else if (argv[i][0] == '-' && argv[i][1]) {
            int known = !strcmp(argv[i], "--out") || !strcmp(argv[i], "--color") ||
                        !strcmp(argv[i], "--tile") || !strcmp(argv[i], "--splat") ||
                        !strcmp(argv[i], "--threads");
            return cli_usage_error(
                USAGE, known ? "pack: %s needs a value" : "pack: unknown option '%s'", argv[i]);
        } else if (n == MAX_INPUTS) {
            return cli_usage_error(USAGE, "pack: more than %d inputs", MAX_INPUTS);
        } else {
            names[n++] = argv[i];
        }
    }
    if (!n)
        return cli_usage_error(USAGE, "pack: no INPUT given");
    if (!out)
        return cli_usage_error(USAGE, "pack: --out FILE.vfp is required");
    struct stat pst;
    if (!strcmp(out, "-") || (stat(out, &pst) == 0 && S_ISFIFO(pst.st_mode)))
        return cli_usage_error(USAGE,
                               "pack: --out %s: a pack is written with positioned "
                               "writes, to a file or a device, not a pipe",
                               out);
    /* an input no native reader takes: every input through GDAL, by windows */
    int gdal = 0;
    for (int i = 0; i < n; i++)
        gdal |= !load_is_native(names[i], NULL);
    if (color && n > 1 && !gdal)
        return cli_usage_error(USAGE, "pack: --color goes with a single input");
    mpi_job job; /* under mpirun: the ranks share the tiles (tools/mpi_job.h) */
    if (mpi_job_begin(&job, "pack"))
        return 1;
    arena a;
    if (cli_arena_init(&a, cli_arena_plan(names, n, CLI_ARENA_PER_POST,
                                      cli_input_posts(color) * CLI_ARENA_PER_POST +
                                          cli_pack_scratch_bytes(tile, workers + 1)),
                       "pack"))
        return mpi_job_fail(&job, NULL, 1);
    raster in[MAX_INPUTS], elev, col;
    memset(&elev, 0, sizeof elev);
    vf_err e;
    int rc = 0;
    pack_source gsrc;
    if (gdal) {
        if (source_open(&gsrc, names, n, color, &a, &e) != VF_OK)
            rc = cli_fail_err(&e);
        elev.width = gsrc.ed.width;
        elev.height = gsrc.ed.height;
        elev.g = gsrc.ed.g;
    }
    for (int i = 0; i < n && !rc && !gdal; i++)
        if (load_raster(names[i], NULL, &a, &in[i], &e) != VF_OK)
            rc = cli_fail_err(&e);
    if (!rc && !gdal)
        rc = mosaic(in, n, names, &a, &elev);
    if (!rc && !gdal && color && load_color(color, NULL, &elev, &a, &col, &e) != VF_OK)
        rc = cli_fail_err(&e);
    pack_info pi;
    double sx = 1, sy = 1;
    if (!rc)
        packer_spacing(&elev, &sx, &sy);
    if (!rc && pack_plan(&pi, (uint32_t)elev.width, (uint32_t)elev.height, tile, color != NULL, sx,
                         sy, sigma, &e) != VF_OK)
        rc = cli_fail("%s: %s", names[0], e.msg);
    packer_raster_src src;
    double range[2] = {0, 0};
    if (!rc) {
        pi.g = elev.g;
        if (!gdal && packer_raster_prepare_mt(&src, &pi, &elev, color ? &col : NULL, &a,
                                              workers + 1, range, &e) != VF_OK)
            rc = cli_fail("%s: %s", names[0], e.msg);
    }
    mpi_out mo;
    int opened = 0;
    if (!rc) {
        if (mpi_out_open(&job, &mo, out, &e) != VF_OK)
            rc = cli_fail_err(&e);
        else
            opened = 1;
    }
    if (!rc) {
        packer_split sp = {.threads = workers + 1, .rank = job.rank, .ranks = job.size,
                           .ready = ready, .combine = job.size > 1 ? mpi_job_minmax : NULL,
                           .user = &job, .range_known = !gdal, .range = {range[0], range[1]}};
        vf_status s = gdal ? packer_build_split(&pi, source_tile, &gsrc, mpi_out_write_at, &mo,
                                                &a, 1, &sp, &e)
                           : packer_build_split(&pi, packer_raster_tile, &src, mpi_out_write_at,
                                                &mo, &a, 1, &sp, &e);
        int src_bad = gdal && source_status(&gsrc, &e) != VF_OK; /* "INPUT: reason" */
        if (src_bad)
            s = e.code;
        if (s != VF_OK) {
            rc = src_bad ? cli_fail_err(&e) : cli_fail("%s: %s", out, e.msg);
        } else {
            opened = 0;
            if (mpi_out_close(&mo, 1, &e) != VF_OK)
                rc = cli_fail_err(&e);
        }
    }
    if (rc && opened && !job.active)
        mpi_out_close(&mo, 0, &e); /* removes the temporary file */
    if (rc) /* under mpirun: removes it and ends every rank */
        mpi_job_fail(&job, opened ? mo.tmp : NULL, rc);
    if (job.rank != 0) { /* rank 0 reports */
        if (gdal)
            source_close(&gsrc);
        cli_arena_release(&a);
        mpi_job_end(&job);
        return rc;
    }
    if (!rc)
        printf("pack: %s\nwidth: %u\nheight: %u\ntile: %u\nlevels: %u\ntiles: %u\n"
               "bytes: %llu\nmin: %g\nmax: %g\nsplat: %g\napron: %u\nslot_bytes: %llu\n",
               out, pi.width, pi.height, pi.tile, pi.levels, pi.tile_count,
               (unsigned long long)pi.file_bytes, pi.hmin, pi.hmax, pi.splat_sigma, pi.apron,
               (unsigned long long)pi.max_volume_bytes);
    if (gdal)
        source_close(&gsrc);
    cli_arena_release(&a);
    mpi_job_end(&job);
    return rc;
}
