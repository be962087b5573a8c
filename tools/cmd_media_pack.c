/* cmd_media_pack — `vfly media-pack GRID... --size N[xNxN] --out FILE.vmp`:
 * voxelizes a sequence of VTK legacy unstructured grids (the frames of a
 * smoke or cloud simulation) once into a media pack (engine/vmp.h,
 * docs/formats.md "Media pack") that `vfly fly --media FILE.vmp@...` and
 * vf_engine_media_sequence stream and play at a rate.
 *
 * GRID is a file, or a pattern with one %d / %0Nd (GRID_%03d.vtk: frames
 * from 0, or from 1 when there is no 0, while the files exist); several
 * GRIDs are frames in the order given. Two passes: the first reads every
 * grid (cells checked as voxelize-grid does) for the union of the points'
 * boxes and of the scalar ranges (unless --bounds / --range fix them), the
 * second voxelizes each with cva into the same grid over that box with
 * that range, so frame k holds exactly the SLC codes `vfly voxelize-grid
 * GRID_k --dims D --bounds B --range R` writes. The pack is built in memory
 * and written to FILE.tmp.PID, then renamed (plat_write_atomic). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "arena.h"
#include "cli.h"
#include "cva.h"
#include "pack.h"
#include "plat.h"
#include "pool.h"
#include "vmp.h"
#include "vtk.h"

int cmd_media_pack(int argc, char **argv);

#define USAGE                                                                                      \
    "usage: vfly media-pack GRID... (files, or one pattern GRID_%03d.vtk) --size N|XxYxZ "          \
    "--out FILE.vmp [--bounds X0,X1,Y0,Y1,Z0,Z1 (default: the union of the grids' boxes)] "       \
    "[--range LO,HI (default: the union of their scalar ranges)] [--scalar NAME (default: the "    \
    "first)] [--tf LO,HI[,GAMMA] (default: none: the codes are the density)] [--threads N "        \
    "(default: every CPU)]"

#define MAX_NAME 4096

static int parse_size(const char *s, int d[3])
{
    const char *p = s;
    int n = 0;
    for (;;) {
        char *end;
        errno = 0;
        long v = strtol(p, &end, 10);
        if (errno || end == p || v < 1 || v > VMP_MAX_SIDE || n == 3)
            return -1;
        d[n++] = (int)v;
        if (!*end)
            break;
        if (*end != 'x' && *end != 'X')
            return -1;
        p = end + 1;
    }
    if (n == 1)
        d[1] = d[2] = d[0];
    return n == 1 || n == 3 ? 0 : -1;
}

static int parse_list(const char *s, double *out, int want)
{
    const char *p = s;
    for (int n = 0; n < want; n++) {
        char *end;
        errno = 0;
        out[n] = strtod(p, &end);
        if (errno || end == p || !isfinite(out[n]))
            return -1;
        if (n + 1 < want ? *end != ',' : *end != 0)
            return -1;
        p = end + 1;
    }
    return 0;
}

/* A pattern's one conversion %d or %0Nd: its position, length and width
 * (0 = none). -1 when there is no '%', -2 when malformed. */
static int pattern(const char *s, size_t *at, size_t *len, int *width)
{
    const char *pc = strchr(s, '%');
    if (!pc)
        return -1;
    const char *q = pc + 1;
    int w = 0;
    if (*q == '0')
        q++;
    while (*q >= '0' && *q <= '9' && w < 100)
        w = w * 10 + (*q++ - '0');
    if (*q != 'd' || strchr(q, '%'))
        return -2;
    *at = (size_t)(pc - s);
    *len = (size_t)(q + 1 - pc);
    *width = w;
    return 0;
}

static int file_exists(const char *p, off_t *size)
{
    struct stat st;
    if (stat(p, &st) != 0 || !S_ISREG(st.st_mode))
        return 0;
    *size = st.st_size;
    return 1;
}

typedef struct frames {
    char **name;
    uint32_t n;
} frames;

/* Expands the GRID arguments into a.'s list. 0, or prints and returns 1. */
static int expand(char **grids, int ng, arena *a, frames *f, const char **largest)
{
    f->name = arena_push_array(a, VMP_MAX_FRAMES, sizeof(char *), 8);
    if (!f->name)
        return cli_fail("media-pack: %s", a->error);
    f->n = 0;
    off_t big = -1;
    for (int g = 0; g < ng; g++) {
        size_t at, len;
        int width;
        int pk = pattern(grids[g], &at, &len, &width);
        off_t sz;
        if (pk == -1) {
            if (f->n >= VMP_MAX_FRAMES)
                return cli_fail("%s: more than %u frames", grids[g], VMP_MAX_FRAMES);
            f->name[f->n++] = grids[g];
            if (file_exists(grids[g], &sz) && sz > big) {
                big = sz;
                *largest = grids[g];
            }
            continue;
        }
        if (pk == -2)
            return cli_fail("%s: a pattern takes one %%d or %%0Nd and no other '%%'", grids[g]);
        uint32_t found = 0;
        for (long i = 0; i < (long)VMP_MAX_FRAMES + 1; i++) {
            char *nm = arena_push(a, strlen(grids[g]) + 32, 1);
            if (!nm)
                return cli_fail("media-pack: %s", a->error);
            snprintf(nm, strlen(grids[g]) + 32, "%.*s%0*ld%s", (int)at, grids[g], width, i,
                     grids[g] + at + len);
            if (!file_exists(nm, &sz)) {
                if (i == 0)
                    continue; /* numbered from 1 */
                break;
            }
            if (f->n >= VMP_MAX_FRAMES)
                return cli_fail("%s: more than %u frames", grids[g], VMP_MAX_FRAMES);
            f->name[f->n++] = nm;
            found++;
            if (sz > big) {
                big = sz;
                *largest = nm;
            }
        }
        if (!found)
            return cli_fail("%s: no file matches the pattern (from 0 or 1)", grids[g]);
    }
    return 0;
}

/* Reads and checks grid `name` into a (the caller rewinds). */
static int read_grid(const char *name, const char *scalar, arena *a, vtk_grid *g)
{
    vf_err e;
    err_clear(&e);
    plat_file f;
    if (plat_file_map(name, &f, &e))
        return cli_fail_err(&e);
    vf_status s = vtk_read(f.data, f.size, scalar, a, g, &e);
    plat_file_unmap(&f);
    if (s == VF_OK)
        s = cva_check_cells(g, &e);
    if (s != VF_OK)
        return cli_fail("%s: %s", name, e.msg);
    return 0;
}

int cmd_media_pack(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    const char *out = NULL, *scalar = NULL;
    char **grids = NULL;
    int ng = 0, have_size = 0, threads = cli_default_workers();
    cva_desc d;
    memset(&d, 0, sizeof d);
    cva_tf tf = {.gamma = 1, .rgb_lo = {255, 255, 255}, .rgb_hi = {255, 255, 255}};
    int have_tf = 0;
    char *gl[256];
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (o[0] != '-' || !o[1]) {
            if (ng >= (int)(sizeof gl / sizeof gl[0]))
                return cli_usage_error(USAGE, "media-pack: more than %zu GRID arguments (use a "
                                              "pattern)",
                                       sizeof gl / sizeof gl[0]);
            gl[ng++] = argv[i];
            continue;
        }
        if (!v)
            return cli_usage_error(USAGE, "media-pack: %s needs a value", o);
        i++;
        if (!strcmp(o, "--size")) {
            if (parse_size(v, d.dims))
                return cli_usage_error(USAGE,
                                       "media-pack: --size: expected N or XxYxZ, each 1..%d, "
                                       "got '%s'",
                                       VMP_MAX_SIDE, v);
            have_size = 1;
        } else if (!strcmp(o, "--bounds")) {
            if (parse_list(v, d.bounds, 6))
                return cli_usage_error(USAGE, "media-pack: --bounds: expected X0,X1,Y0,Y1,Z0,Z1");
            for (int k = 0; k < 3; k++)
                if (!(d.bounds[2 * k + 1] > d.bounds[2 * k]))
                    return cli_usage_error(
                        USAGE, "media-pack: --bounds: max must exceed min on %c", 'x' + k);
            d.have_bounds = 1;
        } else if (!strcmp(o, "--range")) {
            if (parse_list(v, d.range, 2) || !(d.range[1] > d.range[0]))
                return cli_usage_error(USAGE, "media-pack: --range: expected LO,HI with HI > LO");
            d.have_range = 1;
        } else if (!strcmp(o, "--tf")) {
            double t[3] = {0, 0, 1};
            if ((parse_list(v, t, 3) && parse_list(v, t, 2)) || !(t[1] > t[0]) || !(t[2] > 0))
                return cli_usage_error(USAGE,
                                       "media-pack: --tf: expected LO,HI[,GAMMA] with HI > LO, "
                                       "GAMMA > 0");
            tf.lo = t[0];
            tf.hi = t[1];
            tf.gamma = t[2];
            have_tf = 1;
        } else if (!strcmp(o, "--threads")) {
            if (cli_threads_opt("media-pack", USAGE, v, &threads))
                return 2;
        } else if (!strcmp(o, "--out")) {
            out = v;
        } else if (!strcmp(o, "--scalar")) {
            scalar = v;
        } else {
            return cli_usage_error(USAGE, "media-pack: unknown option '%s'", o);
        }
    }
    grids = gl;
    if (!ng || !out || !have_size)
        return cli_usage_error(USAGE, "media-pack: %s is required",
                               !ng    ? "a GRID (the list is empty)"
                               : !out ? "--out FILE.vmp"
                                      : "--size N|XxYxZ");
    size_t fb = (size_t)d.dims[0] * (size_t)d.dims[1] * (size_t)d.dims[2];
    if (fb > UINT32_MAX)
        return cli_usage_error(USAGE, "media-pack: --size %dx%dx%d: more than 2^32 voxels a frame",
                               d.dims[0], d.dims[1], d.dims[2]);

    /* the plan: the largest grid read, the whole pack, the voxelizer's scratch */
    arena a;
    const char *largest = grids[0];
    arena la; /* the frame list, apart */
    if (cli_arena_init(&la, (size_t)VMP_MAX_FRAMES * (sizeof(char *) + 64) + (1 << 20),
                       "media-pack list"))
        return 1;
    frames fr = {NULL, 0};
    if (expand(grids, ng, &la, &fr, &largest)) {
        cli_arena_release(&la);
        return 1;
    }
    uint64_t total = VMP_HEADER_BYTES + (uint64_t)fr.n * (VMP_INDEX_ENTRY + fb);
    if (cli_arena_init(&a, cli_arena_plan(&largest, 1, CLI_ARENA_PER_POST, (size_t)total + fb * 8),
                       "media-pack")) {
        cli_arena_release(&la);
        return 1;
    }
    int rc = 1;
    pool *p = NULL;
    vf_err e;
    err_clear(&e);
    uint8_t *buf = arena_push(&a, (size_t)total, 64);
    vmp_frame *idx = arena_push_array(&a, fr.n, sizeof *idx, 8);
    if (!buf || !idx) {
        cli_fail("%s: the %llu-byte pack does not fit: %s", out, (unsigned long long)total,
                 a.error);
        goto done;
    }
    if (pool_create(&a, threads, &p, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    uint64_t t0 = plat_now_ns();
    /* pass 1: the union of the boxes and of the scalar ranges */
    double bx[6] = {INFINITY, -INFINITY, INFINITY, -INFINITY, INFINITY, -INFINITY};
    double rg[2] = {INFINITY, -INFINITY};
    int with_scalar = -1;
    uint64_t cells = 0;
    for (uint32_t k = 0; k < fr.n; k++) {
        arena_mark m = arena_get_mark(&a);
        vtk_grid g;
        if (read_grid(fr.name[k], scalar, &a, &g))
            goto done;
        int has = g.scalar != NULL;
        if (with_scalar >= 0 && has != with_scalar) {
            cli_fail("%s: %s a scalar, but %s %s", fr.name[k], has ? "has" : "has no",
                     fr.name[0], with_scalar ? "has one" : "has none");
            goto done;
        }
        with_scalar = has;
        for (int c = 0; c < 3; c++) {
            bx[2 * c] = fmin(bx[2 * c], g.bounds[2 * c]);
            bx[2 * c + 1] = fmax(bx[2 * c + 1], g.bounds[2 * c + 1]);
        }
        if (has) {
            rg[0] = fmin(rg[0], g.smin);
            rg[1] = fmax(rg[1], g.smax);
        }
        cells += g.ncells;
        arena_rewind(&a, m);
    }
    if (!d.have_bounds) {
        for (int c = 0; c < 3; c++)
            if (!(bx[2 * c + 1] > bx[2 * c])) {
                cli_fail("%s: the grids are flat along %c (give --bounds)", fr.name[0], 'x' + c);
                goto done;
            }
        memcpy(d.bounds, bx, sizeof d.bounds);
        d.have_bounds = 1;
    }
    if (!d.have_range && with_scalar && rg[1] > rg[0]) {
        d.range[0] = rg[0];
        d.range[1] = rg[1];
        d.have_range = 1;
    }
    uint64_t t1 = plat_now_ns();
    /* pass 2: every frame into the same grid */
    vmp_info info = {.frames = fr.n, .nx = d.dims[0], .ny = d.dims[1], .nz = d.dims[2],
                     .file_bytes = total, .frame_bytes = fb};
    uint64_t at = VMP_HEADER_BYTES + (uint64_t)fr.n * VMP_INDEX_ENTRY, inside = 0;
    uint32_t lut[256];
    for (uint32_t k = 0; k < fr.n; k++) {
        arena_mark m = arena_get_mark(&a);
        vtk_grid g;
        if (read_grid(fr.name[k], scalar, &a, &g))
            goto done;
        cva_out vo;
        memset(&vo, 0, sizeof vo);
        vo.slc = buf + at;
        if (cva_voxelize(&g, &d, p, &a, &vo, &e)) {
            cli_fail("%s: %s", fr.name[k], e.msg);
            goto done;
        }
        if (k == 0) {
            memcpy(info.origin, vo.origin, sizeof info.origin);
            memcpy(info.spacing, vo.spacing, sizeof info.spacing);
            memcpy(info.range, vo.range, sizeof info.range);
            if (have_tf)
                cva_tf_lut(&tf, vo.range, lut);
        }
        if (have_tf) /* the codes through the transfer function: voxelize-grid --media */
            cva_apply_lut(vo.slc, fb, lut, vo.slc, NULL);
        for (size_t i = 0; i < fb; i++)
            inside += vo.slc[i] != 0;
        idx[k].offset = at;
        idx[k].bytes = (uint32_t)fb;
        idx[k].crc = pack_crc32(vo.slc, fb);
        at += fb;
        arena_rewind(&a, m);
    }
    uint64_t t2 = plat_now_ns();
    vmp_write_index(idx, fr.n, buf + VMP_HEADER_BYTES);
    info.index_crc = pack_crc32(buf + VMP_HEADER_BYTES, (size_t)fr.n * VMP_INDEX_ENTRY);
    vmp_write_header(&info, buf);
    if (plat_write_atomic(out, buf, (size_t)total, &e)) {
        cli_fail_err(&e);
        goto done;
    }
    printf("frames: %u\n", fr.n);
    printf("first: %s\nlast: %s\n", fr.name[0], fr.name[fr.n - 1]);
    printf("cells: %llu\n", (unsigned long long)cells);
    printf("dims: %d %d %d\n", d.dims[0], d.dims[1], d.dims[2]);
    printf("bounds: %.17g %.17g %.17g %.17g %.17g %.17g\n", d.bounds[0], d.bounds[1], d.bounds[2],
           d.bounds[3], d.bounds[4], d.bounds[5]);
    printf("origin: %.9g %.9g %.9g\n", info.origin[0], info.origin[1], info.origin[2]);
    printf("spacing: %.9g %.9g %.9g\n", info.spacing[0], info.spacing[1], info.spacing[2]);
    printf("range: %.17g %.17g\n", info.range[0], info.range[1]);
    printf("inside: %llu\n", (unsigned long long)inside);
    printf("bytes: %llu\n", (unsigned long long)total);
    printf("threads: %d\n", threads + 1);
    printf("scan_ms: %.3f\nvoxelize_ms: %.3f\n", (double)(t1 - t0) / 1e6,
           (double)(t2 - t1) / 1e6);
    rc = 0;
done:
    if (p)
        pool_destroy(p);
    cli_arena_release(&a);
    cli_arena_release(&la);
    return rc;
}
