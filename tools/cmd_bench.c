/* cmd_bench — `vfly bench`: the report's Tables 2.1-2.3 re-measured here.
 *
 *   vfly bench [--threads 1,2,4] [--repeat N] [--out DIR] [--only vtm,vtr,cva]
 *              [--quick] [--data DIR]
 *
 * VTM: two synthetic terrains (TERR1, TERR2: fixed-seed fractal noise, so
 * every machine voxelizes the same posts) at three sizes, dense volumes with
 * a Gaussian splat. VTR: those two terrains (the middle size) as two scenes,
 * rendered at 256², 512², 1024² (balanced preset, fixed camera). CVA: the two
 * shared unstructured grids (a Gaussian-puff blob and disk_out_ref, from
 * $VF_DATA or ../shared/data, or --data) voxelized at three sizes.
 *
 * Each (case, thread count) runs once to warm up, then --repeat times; the
 * median is reported with the min–max. Thread count N means the calling
 * thread plus N - 1 pool workers; counts above the machine's CPUs are marked
 * oversubscribed. Every output is hashed and must be identical for all thread
 * counts (the engine's contract); a mismatch fails the command.
 *
 * Writes DIR/bench.csv (algorithm,case,threads,seconds,min,max,runs,
 * oversubscribed — `vfly model` reads it) and DIR/bench.md; prints the
 * Markdown tables. Memory: one tool arena, rewound between cases. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "camera.h"
#include "cli.h"
#include "cva.h"
#include "plat.h"
#include "pool.h"
#include "raster.h"
#include "render.h"
#include "scene.h"
#include "volume.h"
#include "vtk.h"
#include "vtm.h"

int cmd_bench(int argc, char **argv);

enum { MAX_THREADS = 64, MAX_REPEAT = 101, MAX_RESULTS = 64 };

typedef struct bench_result {
    const char *alg;
    char cas[48];
    int threads;
    double median, min, max;
    int runs;
} bench_result;

typedef struct bench {
    arena *a;
    int threads[MAX_THREADS];
    int nthreads;
    int repeat;
    int cpus;
    int quick;
    const char *data;
    bench_result res[MAX_RESULTS * MAX_THREADS];
    int nres;
} bench;

/* ---- deterministic inputs ---------------------------------------------------- */

static uint32_t hash3(uint32_t x, uint32_t y, uint32_t seed)
{
    uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ seed * 0xcb1ab31fu;
    h ^= h >> 13;
    h *= 0x85ebca6bu;
    h ^= h >> 16;
    return h;
}

static double lattice(int x, int y, uint32_t seed)
{
    return (double)(hash3((uint32_t)x, (uint32_t)y, seed) & 0xffffffu) / 16777215.0;
}

/* fBm value noise in [0, 1): 7 octaves from a 32-post base wavelength. */
static double fbm(double x, double y, uint32_t seed)
{
    double sum = 0.0, amp = 0.5, norm = 0.0, f = 1.0 / 32.0;
    for (int o = 0; o < 7; o++) {
        double u = x * f, v = y * f;
        int i = (int)floor(u), j = (int)floor(v);
        double fu = u - i, fv = v - j;
        fu = fu * fu * (3 - 2 * fu);
        fv = fv * fv * (3 - 2 * fv);
        uint32_t s = seed * 31u + (uint32_t)o;
        double a = lattice(i, j, s), b = lattice(i + 1, j, s);
        double c = lattice(i, j + 1, s), d = lattice(i + 1, j + 1, s);
        sum += amp * (a + (b - a) * fu + (c - a) * fv + (a - b - c + d) * fu * fv);
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    return sum / norm;
}

/* A size x size height raster (metres, 0..640) of terrain `seed` (1 or 2). */
static int make_terrain(arena *a, int size, uint32_t seed, raster *r)
{
    memset(r, 0, sizeof *r);
    r->width = r->height = size;
    r->channels = 1;
    r->type = VF_TYPE_F32;
    r->data = arena_push_array(a, (size_t)size * (size_t)size, sizeof(float), 64);
    if (!r->data)
        return -1;
    /* Same landscape at every size: sample a fixed 1024-post world. */
    double k = 1024.0 / size;
    for (int y = 0; y < size; y++)
        for (int x = 0; x < size; x++) {
            double h = fbm(x * k, y * k, seed);
            if (seed == 2) /* TERR2: ridged (mountains) */
                h = 1.0 - fabs(2.0 * h - 1.0);
            r->data[(size_t)y * (size_t)size + (size_t)x] = (float)(640.0 * h * h);
        }
    return 0;
}

static void vtm_bench_params(vtm_params *p)
{
    memset(p, 0, sizeof *p);
    p->spacing_x = p->spacing_y = 30.0;
    p->zscale = 10.0;
    p->splat_sigma = 1.0;
}

static uint64_t fnv(uint64_t h, const void *data, size_t n)
{
    const unsigned char *s = data;
    for (size_t i = 0; i < n; i++)
        h = (h ^ s[i]) * 1099511628211ull;
    return h;
}

/* ---- timing ------------------------------------------------------------------ */

static int cmp_double(const void *pa, const void *pb)
{
    double a = *(const double *)pa, b = *(const double *)pb;
    return a < b ? -1 : a > b;
}

static void record(bench *b, const char *alg, const char *cas, int threads, double *t, int n)
{
    qsort(t, (size_t)n, sizeof *t, cmp_double);
    bench_result *r = &b->res[b->nres++];
    r->alg = alg;
    snprintf(r->cas, sizeof r->cas, "%s", cas);
    r->threads = threads;
    r->min = t[0];
    r->max = t[n - 1];
    r->median = n % 2 ? t[n / 2] : 0.5 * (t[n / 2 - 1] + t[n / 2]);
    r->runs = n;
}

static double seconds_since(uint64_t t0)
{
    return (double)(plat_now_ns() - t0) * 1e-9;
}

/* Checks the output hash of thread count index ti against the first. */
static int same_output(const char *alg, const char *cas, int ti, uint64_t *first, uint64_t h,
                       int threads)
{
    if (ti == 0) {
        *first = h;
        return 0;
    }
    if (h != *first)
        return cli_fail("bench: %s %s: output at %d threads differs from %d thread(s) "
                        "(hash %016llx vs %016llx)",
                        alg, cas, threads, 1, (unsigned long long)h, (unsigned long long)*first);
    return 0;
}

/* ---- VTM ------------------------------------------------------------------------ */

static int bench_vtm(bench *b)
{
    static const int full[3] = {256, 512, 1024}, quick[3] = {128, 256, 512};
    const int *sizes = b->quick ? quick : full;
    for (uint32_t seed = 1; seed <= 2; seed++)
        for (int s = 0; s < 3; s++) {
            arena_mark m0 = arena_get_mark(b->a);
            raster r;
            if (make_terrain(b->a, sizes[s], seed, &r))
                return cli_fail("bench: out of memory for a %d² terrain", sizes[s]);
            char cas[48];
            snprintf(cas, sizeof cas, "TERR%u-%d", seed, sizes[s]);
            vtm_params prm;
            vtm_bench_params(&prm);
            vtm_plan plan;
            vf_err e;
            if (vtm_plan_init(&plan, &r, NULL, &prm, &e))
                return cli_fail("bench: %s: %s", cas, e.msg);
            uint64_t first = 0;
            for (int ti = 0; ti < b->nthreads; ti++) {
                arena_mark m1 = arena_get_mark(b->a);
                pool *p;
                if (pool_create(b->a, b->threads[ti] - 1, &p, &e))
                    return cli_fail_err(&e);
                double t[MAX_REPEAT];
                uint64_t h = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    arena_mark m2 = arena_get_mark(b->a);
                    vtm_result res;
                    uint64_t t0 = plat_now_ns();
                    vf_status st = vtm_voxelize(&plan, b->a, p, &res, &e);
                    double dt = seconds_since(t0);
                    if (st) {
                        pool_destroy(p);
                        return cli_fail("bench: %s: %s", cas, e.msg);
                    }
                    if (rep < 0) {
                        const volume *v = &res.vols[0];
                        h = fnv(1469598103934665603ull, v->vox,
                                volume_stored_voxels(v) * sizeof *v->vox);
                    } else {
                        t[rep] = dt;
                    }
                    arena_rewind(b->a, m2);
                }
                pool_destroy(p);
                arena_rewind(b->a, m1);
                if (same_output("VTM", cas, ti, &first, h, b->threads[ti]))
                    return 1;
                record(b, "VTM", cas, b->threads[ti], t, b->repeat);
                fprintf(stderr, "  VTM %-12s threads %2d  %.4f s\n", cas, b->threads[ti],
                        b->res[b->nres - 1].median);
            }
            arena_rewind(b->a, m0);
        }
    return 0;
}

/* ---- VTR ------------------------------------------------------------------------ */

static int bench_vtr(bench *b)
{
    static const int full[3] = {256, 512, 1024}, quick[3] = {128, 256, 512};
    const int *sizes = b->quick ? quick : full;
    int tsize = b->quick ? 256 : 512;
    for (uint32_t seed = 1; seed <= 2; seed++) {
        arena_mark m0 = arena_get_mark(b->a);
        raster r;
        vf_err e;
        if (make_terrain(b->a, tsize, seed, &r))
            return cli_fail("bench: out of memory for the VTR terrain");
        vtm_params prm;
        vtm_bench_params(&prm);
        vtm_plan plan;
        vtm_result vr;
        scene sc;
        if (vtm_plan_init(&plan, &r, NULL, &prm, &e) || vtm_voxelize(&plan, b->a, NULL, &vr, &e) ||
            scene_init(&sc, b->a, 4, &e))
            return cli_fail("bench: VTR scene %u: %s", seed, e.msg);
        scene_inst_desc d = {.name = "terrain", .kind = SCENE_TERRAIN, .vol = &vr.vols[0]};
        if (scene_add(&sc, &d, &e))
            return cli_fail("bench: VTR scene %u: %s", seed, e.msg);
        /* The default view: from the south edge, 300 m up, across the terrain. */
        double wx = tsize * 30.0, wy = tsize * 30.0;
        double eye[3] = {0.5 * wx, -0.05 * wy, 900.0}, look[3] = {0.5 * wx, 0.6 * wy, 0.0};
        double up[3] = {0, 0, 1};
        camera cam;
        if (camera_look_at(&cam, eye, look, up, 60.0, &e))
            return cli_fail("bench: camera: %s", e.msg);
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_BALANCED);
        int maxs = sizes[2];
        uint8_t *rgb = arena_push_array(b->a, (size_t)maxs * (size_t)maxs, 3, 64);
        if (!rgb)
            return cli_fail("bench: out of memory for a frame");
        for (int s = 0; s < 3; s++) {
            char cas[48];
            snprintf(cas, sizeof cas, "scene%u-%d", seed, sizes[s]);
            int w = sizes[s];
            uint64_t first = 0;
            for (int ti = 0; ti < b->nthreads; ti++) {
                arena_mark m1 = arena_get_mark(b->a);
                pool *p;
                render_ctx *rc;
                if (pool_create(b->a, b->threads[ti] - 1, &p, &e))
                    return cli_fail_err(&e);
                render_desc rd = {.max_w = maxs, .max_h = maxs, .max_instances = 4,
                                  .workers = (int)pool_width(p)};
                if (render_ctx_create(b->a, &rd, &rc, &e)) {
                    pool_destroy(p);
                    return cli_fail("bench: %s: %s", cas, e.msg);
                }
                double t[MAX_REPEAT];
                uint64_t h = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    uint64_t t0 = plat_now_ns();
                    vf_status st = render_frame(rc, p, &sc, &cam, &o, rgb, w, w, (size_t)w * 3,
                                                NULL, &e);
                    double dt = seconds_since(t0);
                    if (st) {
                        pool_destroy(p);
                        return cli_fail("bench: %s: %s", cas, e.msg);
                    }
                    if (rep < 0)
                        h = fnv(1469598103934665603ull, rgb, (size_t)w * (size_t)w * 3);
                    else
                        t[rep] = dt;
                }
                pool_destroy(p);
                arena_rewind(b->a, m1);
                if (same_output("VTR", cas, ti, &first, h, b->threads[ti]))
                    return 1;
                record(b, "VTR", cas, b->threads[ti], t, b->repeat);
                fprintf(stderr, "  VTR %-12s threads %2d  %.4f s\n", cas, b->threads[ti],
                        b->res[b->nres - 1].median);
            }
        }
        arena_rewind(b->a, m0);
    }
    return 0;
}

/* ---- CVA ------------------------------------------------------------------------ */

static int bench_cva(bench *b)
{
    static const struct {
        const char *name, *file;
    } grids[2] = {{"BLOB", "ugrid/blob_density_v51_binary.vtk"},
                  {"DISK", "ugrid/diskoutref_tet_v42_binary.vtk"}};
    static const int full[3] = {64, 128, 256}, quick[3] = {32, 64, 128};
    const int *sizes = b->quick ? quick : full;
    for (int g = 0; g < 2; g++) {
        char path[PATH_MAX];
        snprintf(path, sizeof path, "%s/%s", b->data, grids[g].file);
        arena_mark m0 = arena_get_mark(b->a);
        plat_file f;
        vf_err e;
        vtk_grid grid;
        if (plat_file_map(path, &f, &e)) {
            printf("CVA %s skipped: %s (set --data or VF_DATA)\n", grids[g].name, e.msg);
            continue;
        }
        vf_status st = vtk_read(f.data, f.size, NULL, b->a, &grid, &e);
        plat_file_unmap(&f);
        if (st || cva_check_cells(&grid, &e))
            return cli_fail("%s: %s", path, e.msg);
        for (int s = 0; s < 3; s++) {
            char cas[48];
            int n = sizes[s];
            snprintf(cas, sizeof cas, "%s-%d", grids[g].name, n);
            cva_desc d = {.dims = {n, n, n}};
            uint8_t *slc = arena_push_array(b->a, (size_t)n * n * n, 1, 64);
            if (!slc)
                return cli_fail("bench: out of memory for a %d³ grid", n);
            uint64_t first = 0;
            for (int ti = 0; ti < b->nthreads; ti++) {
                arena_mark m1 = arena_get_mark(b->a);
                pool *p;
                if (pool_create(b->a, b->threads[ti] - 1, &p, &e))
                    return cli_fail_err(&e);
                double t[MAX_REPEAT];
                uint64_t h = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    cva_out out = {.slc = slc};
                    uint64_t t0 = plat_now_ns();
                    st = cva_voxelize(&grid, &d, p, b->a, &out, &e);
                    double dt = seconds_since(t0);
                    if (st) {
                        pool_destroy(p);
                        return cli_fail("bench: %s: %s", cas, e.msg);
                    }
                    if (rep < 0)
                        h = fnv(1469598103934665603ull, slc, (size_t)n * n * n);
                    else
                        t[rep] = dt;
                }
                pool_destroy(p);
                arena_rewind(b->a, m1);
                if (same_output("CVA", cas, ti, &first, h, b->threads[ti]))
                    return 1;
                record(b, "CVA", cas, b->threads[ti], t, b->repeat);
                fprintf(stderr, "  CVA %-12s threads %2d  %.4f s\n", cas, b->threads[ti],
                        b->res[b->nres - 1].median);
            }
        }
        arena_rewind(b->a, m0);
    }
    return 0;
}

/* ---- output ---------------------------------------------------------------------- */

typedef struct sbuf {
    char *s;
    size_t n, cap;
} sbuf;

static void sb_printf(sbuf *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void sb_printf(sbuf *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int k = vsnprintf(b->s + b->n, b->cap - b->n, fmt, ap);
    va_end(ap);
    if (k > 0)
        b->n += (size_t)k < b->cap - b->n ? (size_t)k : b->cap - b->n - 1;
}

static const bench_result *find(const bench *b, const char *alg, const char *cas, int threads)
{
    for (int i = 0; i < b->nres; i++)
        if (!strcmp(b->res[i].alg, alg) && !strcmp(b->res[i].cas, cas) &&
            b->res[i].threads == threads)
            return &b->res[i];
    return NULL;
}

static void tables(const bench *b, sbuf *md)
{
    static const struct {
        const char *alg, *title;
    } t[3] = {{"VTM", "Table 2.1: VTM, voxelizing a terrain (seconds)"},
              {"VTR", "Table 2.2: VTR, ray casting one frame (seconds)"},
              {"CVA", "Table 2.3: CVA, voxelizing an unstructured grid (seconds)"}};
    sb_printf(md, "Median of %d runs after one warm-up; (min–max) below. Machine: %d CPUs; "
                  "a * marks an oversubscribed thread count.\n",
              b->repeat, b->cpus);
    for (int k = 0; k < 3; k++) {
        int any = 0;
        for (int i = 0; i < b->nres; i++)
            any |= !strcmp(b->res[i].alg, t[k].alg);
        if (!any)
            continue;
        sb_printf(md, "\n### %s\n\n| case |", t[k].title);
        for (int i = 0; i < b->nthreads; i++)
            sb_printf(md, " %d%s |", b->threads[i], b->threads[i] > b->cpus ? "*" : "");
        sb_printf(md, "\n| --- |");
        for (int i = 0; i < b->nthreads; i++)
            sb_printf(md, " ---: |");
        sb_printf(md, "\n");
        for (int i = 0; i < b->nres; i++) {
            const bench_result *r = &b->res[i];
            if (strcmp(r->alg, t[k].alg) || r->threads != b->threads[0])
                continue;
            sb_printf(md, "| %s |", r->cas);
            for (int j = 0; j < b->nthreads; j++) {
                const bench_result *q = find(b, r->alg, r->cas, b->threads[j]);
                sb_printf(md, " %.4f (%.4f–%.4f) |", q->median, q->min, q->max);
            }
            sb_printf(md, "\n");
        }
    }
}

static int parse_list(const char *s, int *out, int max, int *n)
{
    *n = 0;
    const char *p = s;
    while (*p) {
        char *end;
        errno = 0;
        long v = strtol(p, &end, 10);
        if (errno || end == p || v < 1 || v > 256 || *n >= max)
            return -1;
        out[(*n)++] = (int)v;
        if (*end == ',')
            p = end + 1;
        else if (*end)
            return -1;
        else
            p = end;
    }
    return *n > 0 ? 0 : -1;
}

int cmd_bench(int argc, char **argv)
{
    static bench b; /* large result table: keep it off the stack */
    memset(&b, 0, sizeof b);
    b.cpus = plat_cpu_count();
    b.repeat = 5;
    const char *outdir = "out/bench", *only = "vtm,vtr,cva";
    const char *env = getenv("VF_DATA");
    b.data = env && *env ? env : "../shared/data";
    for (int i = 1; i < argc; i++) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(argv[i], "--threads") && v) {
            if (parse_list(v, b.threads, MAX_THREADS, &b.nthreads))
                return cli_fail("--threads: expected a list like 1,2,4 (each 1..256), got '%s'",
                                v);
            i++;
        } else if (!strcmp(argv[i], "--repeat") && v) {
            char *end;
            long r = strtol(v, &end, 10);
            if (*end || r < 1 || r > MAX_REPEAT - 1)
                return cli_fail("--repeat: expected 1..%d, got '%s'", MAX_REPEAT - 1, v);
            b.repeat = (int)r;
            i++;
        } else if (!strcmp(argv[i], "--out") && v) {
            outdir = v;
            i++;
        } else if (!strcmp(argv[i], "--only") && v) {
            only = v;
            i++;
        } else if (!strcmp(argv[i], "--data") && v) {
            b.data = v;
            i++;
        } else if (!strcmp(argv[i], "--quick")) {
            b.quick = 1;
            if (b.repeat == 5)
                b.repeat = 3;
        } else {
            fputs("usage: vfly bench [--threads 1,2,4] [--repeat N] [--out DIR] "
                  "[--only vtm,vtr,cva] [--quick] [--data DIR]\n",
                  stderr);
            return 2;
        }
    }
    if (b.nthreads == 0) /* 1, 2, ... P */
        for (int t = 1; t <= b.cpus && t <= MAX_THREADS; t++)
            b.threads[b.nthreads++] = t;

    arena a;
    if (cli_arena_init(&a, cli_arena_default_bytes(), "bench"))
        return 1;
    b.a = &a;
    int rc = 0;
    if (strstr(only, "vtm"))
        rc = bench_vtm(&b);
    if (!rc && strstr(only, "vtr"))
        rc = bench_vtr(&b);
    if (!rc && strstr(only, "cva"))
        rc = bench_cva(&b);
    if (rc) {
        cli_arena_release(&a);
        return rc;
    }

    size_t cap = (size_t)1 << 20;
    sbuf csv = {arena_push(&a, cap, 64), 0, cap}, md = {arena_push(&a, cap, 64), 0, cap};
    if (!csv.s || !md.s) {
        cli_arena_release(&a);
        return cli_fail("bench: out of memory");
    }
    sb_printf(&csv, "algorithm,case,threads,seconds,min,max,runs,oversubscribed\n");
    for (int i = 0; i < b.nres; i++) {
        const bench_result *r = &b.res[i];
        sb_printf(&csv, "%s,%s,%d,%.6f,%.6f,%.6f,%d,%d\n", r->alg, r->cas, r->threads, r->median,
                  r->min, r->max, r->runs, r->threads > b.cpus);
    }
    sb_printf(&md, "## vfly bench%s\n\n", b.quick ? " --quick" : "");
    tables(&b, &md);
    sb_printf(&md, "\nFit the models: `vfly model %s/bench.csv`.\n", outdir);
    fwrite(md.s, 1, md.n, stdout);

    vf_err e;
    char path[PATH_MAX];
    if (plat_mkdir_p(outdir, &e)) {
        rc = cli_fail_err(&e);
    } else {
        snprintf(path, sizeof path, "%s/bench.csv", outdir);
        if (plat_write_atomic(path, csv.s, csv.n, &e))
            rc = cli_fail_err(&e);
        snprintf(path, sizeof path, "%s/bench.md", outdir);
        if (!rc && plat_write_atomic(path, md.s, md.n, &e))
            rc = cli_fail_err(&e);
    }
    cli_arena_release(&a);
    return rc;
}
