/* cmd_bench — `vfly bench`: the report's Tables 2.1-2.3 re-measured here.
 *
 *   vfly bench [--threads 1,2,4] [--repeat N] [--out DIR] [--only vtm,vtr,cva]
 *              [--quick] [--data DIR]
 *
 * VTM: two synthetic terrains (TERR1, TERR2: fixed-seed fractal noise, so
 * every machine voxelizes the same posts) at three sizes, dense volumes with
 * a Gaussian splat. VTR: those two terrains (the middle size) as two scenes,
 * rendered at 256², 512², 1024² (balanced preset, fixed camera). CVA: the two
 * fixture unstructured grids (a Gaussian-puff blob and disk_out_ref, from
 * --data, else $VF_DATA, else the repository's tests/data) voxelized at
 * three sizes.
 *
 * Each (case, thread count) runs once to warm up, then --repeat times; the
 * median is reported with the min–max. Thread count N means the calling
 * thread plus N - 1 pool workers; counts above the machine's CPUs are marked
 * oversubscribed. Every output is hashed and must be identical for all thread
 * counts (the engine's contract); a mismatch fails the command.
 *
 * Speed versus accuracy (--only quality, accuracy; both on by default):
 * every render preset and each knob varied alone from `balanced` (step,
 * interpolation, refinement, normals, skipping, supersampling, resolution
 * scale), timed and compared with the `reference` frame (PSNR, SSIM, Pareto
 * front) on both scenes; and voxelization LOD x splat sigma, timed, against
 * the surface position error in metres (every post against the iso-surface
 * of the column covering it).
 *
 * Writes DIR/bench.csv (algorithm,case,threads,seconds,min,max,runs,
 * oversubscribed — `vfly model` reads it), DIR/quality.csv,
 * DIR/accuracy.csv and DIR/bench.md (all tables, also printed).
 * Memory: one tool arena, rewound between cases. */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "arena.h"
#include "cli.h"
#include "cva.h"
#include "plat.h"
#include "pool.h"
#include "raster.h"
#include "tool_engine.h"
#include "vfly.h"
#include "vtk.h"

/* The tool arena for bench's fixed suite (its inputs are its own cases):
 * the full suite measured 291 MiB at its peak (VF_ARENA_REPORT=1). */
#define BENCH_ARENA_BYTES ((size_t)512 << 20)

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

static uint64_t fnv(uint64_t h, const void *data, size_t n)
{
    const unsigned char *s = data;
    for (size_t i = 0; i < n; i++)
        h = (h ^ s[i]) * 1099511628211ull;
    return h;
}

static void vtm_bench_params(vf_voxelize_desc *p, const vf_raster *elev)
{
    memset(p, 0, sizeof *p);
    p->elev = elev;
    p->spacing_x = p->spacing_y = 30.0;
    p->zscale = 10.0;
    p->splat_sigma = 1.0;
}

/* An engine with threads - 1 workers in the rest of the bench arena (the
 * caller rewinds b->a past it after tool_engine_close). */
static int bench_engine(bench *b, int threads, vf_engine **e)
{
    return tool_engine_open(b->a, threads - 1, "bench", e);
}

/* The stored voxels of a scene's first tile, hashed. */
static uint64_t scene_hash(const vf_scene *sc)
{
    vf_voxel_tile t;
    if (vf_scene_tile(sc, 0, &t) != VF_OK)
        return 0;
    return fnv(1469598103934665603ull, t.voxels, t.stored * sizeof *t.voxels);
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

/* CPU seconds of the whole process (all threads): unlike the wall clock it
 * barely moves when other processes compete for the CPUs. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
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
            vf_raster er = tool_raster(&r);
            vf_voxelize_desc prm;
            vtm_bench_params(&prm, &er);
            uint64_t first = 0;
            for (int ti = 0; ti < b->nthreads; ti++) {
                arena_mark m1 = arena_get_mark(b->a);
                vf_engine *e;
                if (bench_engine(b, b->threads[ti], &e))
                    return 1;
                vf_voxelizer *vz;
                if (vf_engine_voxelizer(e, &prm, &vz, NULL)) {
                    cli_fail("bench: %s: %s", cas, vf_engine_error(e));
                    tool_engine_close(e);
                    return 1;
                }
                double t[MAX_REPEAT];
                uint64_t h = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    size_t m2 = vf_engine_mark(e);
                    vf_scene *sc;
                    uint64_t t0 = plat_now_ns();
                    vf_status st = vf_voxelizer_scene(e, vz, &sc);
                    double dt = seconds_since(t0);
                    if (st) {
                        cli_fail("bench: %s: %s", cas, vf_engine_error(e));
                        tool_engine_close(e);
                        return 1;
                    }
                    if (rep < 0)
                        h = scene_hash(sc);
                    else
                        t[rep] = dt;
                    vf_engine_rewind(e, m2);
                }
                tool_engine_close(e);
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

/* The bench's fixed view: from just south of the terrain (a square of
 * tsize 30 m posts), 900 m up, looking north across it; the camera's
 * default range (as the tables were measured). */
static void bench_view(vf_render_desc *d, vf_scene *sc, int tsize, double eye[3], double look[3])
{
    double wx = tsize * 30.0, wy = tsize * 30.0;
    eye[0] = 0.5 * wx;
    eye[1] = -0.05 * wy;
    eye[2] = 900.0;
    look[0] = 0.5 * wx;
    look[1] = 0.6 * wy;
    look[2] = 0.0;
    memset(d, 0, sizeof *d);
    d->scene = sc;
    d->eye = eye;
    d->look = look;
    d->fov_deg = 60.0;
    d->flags = VF_RENDER_FULL_RANGE;
}

static int bench_vtr(bench *b)
{
    static const int full[3] = {256, 512, 1024}, quick[3] = {128, 256, 512};
    const int *sizes = b->quick ? quick : full;
    int tsize = b->quick ? 256 : 512;
    for (uint32_t seed = 1; seed <= 2; seed++) {
        arena_mark m0 = arena_get_mark(b->a);
        raster r;
        if (make_terrain(b->a, tsize, seed, &r))
            return cli_fail("bench: out of memory for the VTR terrain");
        vf_raster er = tool_raster(&r);
        vf_voxelize_desc prm;
        vtm_bench_params(&prm, &er);
        int maxs = sizes[2];
        uint8_t *rgb = arena_push_array(b->a, (size_t)maxs * (size_t)maxs, 3, 64);
        if (!rgb)
            return cli_fail("bench: out of memory for a frame");
        uint64_t first[3] = {0};
        /* one engine (its pool) per thread count, the scene voxelized in it */
        for (int ti = 0; ti < b->nthreads; ti++) {
            arena_mark m1 = arena_get_mark(b->a);
            vf_engine *e;
            if (bench_engine(b, b->threads[ti], &e))
                return 1;
            vf_voxelizer *vz;
            vf_scene *sc;
            vf_view *view;
            vf_render_desc d;
            double eye[3], look[3];
            bench_view(&d, NULL, tsize, eye, look);
            d.quality = VF_QUALITY_BALANCED;
            d.path = VF_PATH_VOLUME;
            d.width = d.height = maxs;
            if (vf_engine_voxelizer(e, &prm, &vz, NULL) || vf_voxelizer_scene(e, vz, &sc) ||
                (d.scene = sc, vf_engine_view(e, &d, &view, NULL))) {
                cli_fail("bench: VTR scene %u: %s", seed, vf_engine_error(e));
                tool_engine_close(e);
                return 1;
            }
            for (int s = 0; s < 3; s++) {
                char cas[48];
                snprintf(cas, sizeof cas, "scene%u-%d", seed, sizes[s]);
                int w = sizes[s];
                vf_framebuffer fb = {rgb, w, w, (size_t)w * 3};
                double t[MAX_REPEAT];
                uint64_t h = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    uint64_t t0 = plat_now_ns();
                    vf_status st = vf_engine_render(e, view, &d, &fb, NULL);
                    double dt = seconds_since(t0);
                    if (st) {
                        cli_fail("bench: %s: %s", cas, vf_engine_error(e));
                        tool_engine_close(e);
                        return 1;
                    }
                    if (rep < 0)
                        h = fnv(1469598103934665603ull, rgb, (size_t)w * (size_t)w * 3);
                    else
                        t[rep] = dt;
                }
                if (same_output("VTR", cas, ti, &first[s], h, b->threads[ti])) {
                    tool_engine_close(e);
                    return 1;
                }
                record(b, "VTR", cas, b->threads[ti], t, b->repeat);
                fprintf(stderr, "  VTR %-12s threads %2d  %.4f s\n", cas, b->threads[ti],
                        b->res[b->nres - 1].median);
            }
            tool_engine_close(e);
            arena_rewind(b->a, m1);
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

/* ---- speed versus accuracy ------------------------------------------------------ */

/* PSNR (dB) of a against b over RGB; 99 for identical images. */
static double psnr(const uint8_t *a, const uint8_t *b, size_t n)
{
    double se = 0.0;
    for (size_t i = 0; i < n; i++) {
        double d = (double)a[i] - (double)b[i];
        se += d * d;
    }
    if (se == 0.0)
        return 99.0;
    return 10.0 * log10(255.0 * 255.0 / (se / (double)n));
}

/* Mean SSIM of the luma (Rec. 601) over 8x8 windows, stride 4, with the usual
 * constants C1 = (0.01 * 255)^2, C2 = (0.03 * 255)^2. */
static double ssim(const uint8_t *a, const uint8_t *b, int w, int h)
{
    const double c1 = 6.5025, c2 = 58.5225;
    double sum = 0.0;
    int count = 0;
    for (int y0 = 0; y0 + 8 <= h; y0 += 4)
        for (int x0 = 0; x0 + 8 <= w; x0 += 4) {
            double ma = 0, mb = 0, vaa = 0, vbb = 0, vab = 0;
            for (int y = y0; y < y0 + 8; y++)
                for (int x = x0; x < x0 + 8; x++) {
                    const uint8_t *pa = a + 3 * ((size_t)y * w + x), *pb = b + 3 * ((size_t)y * w + x);
                    double la = 0.299 * pa[0] + 0.587 * pa[1] + 0.114 * pa[2];
                    double lb = 0.299 * pb[0] + 0.587 * pb[1] + 0.114 * pb[2];
                    ma += la;
                    mb += lb;
                    vaa += la * la;
                    vbb += lb * lb;
                    vab += la * lb;
                }
            ma /= 64;
            mb /= 64;
            vaa = vaa / 64 - ma * ma;
            vbb = vbb / 64 - mb * mb;
            vab = vab / 64 - ma * mb;
            sum += ((2 * ma * mb + c1) * (2 * vab + c2)) /
                   ((ma * ma + mb * mb + c1) * (vaa + vbb + c2));
            count++;
        }
    return count ? sum / count : 1.0;
}

typedef struct qrow {
    char name[56];
    vf_render_desc d; /* quality, path and knobs (the scene and camera are set per scene) */
    int scale_pct;    /* resolution scale, percent */
} qrow;

static int quality_rows(qrow *rows, int max)
{
    memset(rows, 0, (size_t)max * sizeof *rows);
    int n = 0;
    static const char *pn[4] = {"preset fast", "preset balanced", "preset high",
                                "preset reference"};
    for (int q = 0; q < VF_QUALITY_COUNT; q++) {
        snprintf(rows[n].name, sizeof rows[n].name, "%s", pn[q]);
        rows[n].d.quality = (vf_quality)q;
        rows[n].d.path = VF_PATH_VOLUME;
        rows[n++].scale_pct = 100;
    }
    vf_render_desc base = {.quality = VF_QUALITY_BALANCED, .path = VF_PATH_VOLUME};
    static const float steps[] = {2.0f, 0.5f, 0.25f};
    for (int i = 0; i < 3; i++) {
        rows[n].d = base;
        rows[n].d.step = steps[i];
        rows[n].scale_pct = 100;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, step %g", steps[i]);
    }
    rows[n].d = base;
    rows[n].d.interp = VF_INTERP_NEAREST;
    rows[n].scale_pct = 100;
    snprintf(rows[n++].name, sizeof rows[0].name, "balanced, nearest");
    static const int refine[] = {0, 8, 16};
    for (int i = 0; i < 3; i++) {
        rows[n].d = base;
        rows[n].d.refine = refine[i];
        rows[n].d.flags |= VF_RENDER_REFINE;
        rows[n].scale_pct = 100;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, refine %d", refine[i]);
    }
    rows[n].d = base;
    rows[n].d.flags |= VF_RENDER_CENTRAL_NORMALS;
    rows[n].scale_pct = 100;
    snprintf(rows[n++].name, sizeof rows[0].name, "balanced, central normals");
    rows[n].d = base;
    rows[n].d.flags |= VF_RENDER_NO_SKIP;
    rows[n].scale_pct = 100;
    snprintf(rows[n++].name, sizeof rows[0].name, "balanced, no skipping");
    rows[n].d = base;
    rows[n].d.ssaa = 2;
    rows[n].scale_pct = 100;
    snprintf(rows[n++].name, sizeof rows[0].name, "balanced, ssaa 2");
    static const int scale[] = {50, 75};
    for (int i = 0; i < 2; i++) {
        rows[n].d = base;
        rows[n].scale_pct = scale[i];
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, resolution %d%%", scale[i]);
    }
    for (int i = 1; i <= 2; i++) { /* the terrain fast paths (set up per scene) */
        rows[n].d = base;
        rows[n].scale_pct = 100;
        rows[n].d.path = i == 1 ? VF_PATH_SURFACE : VF_PATH_SWEEP;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, %s path",
                 i == 1 ? "surface" : "sweep");
    }
    static const float spacing[] = {1.0f, 2.0f, 3.0f};
    for (int i = 0; i < 3; i++) { /* the sweep's line spacing */
        rows[n].d = base;
        rows[n].d.sweep_spacing = spacing[i];
        rows[n].d.sweep_tol = 0; /* every line walked */
        rows[n].d.flags |= VF_RENDER_SWEEP_TOL;
        rows[n].scale_pct = 100;
        rows[n].d.path = VF_PATH_SWEEP;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, sweep, lines %g px, tol 0",
                 spacing[i]);
    }
    static const int tol[] = {4, 8, 16};
    for (int i = 0; i < 3; i++) { /* the sweep's refinement tolerance */
        rows[n].d = base;
        rows[n].d.sweep_tol = tol[i];
        rows[n].d.flags |= VF_RENDER_SWEEP_TOL;
        rows[n].scale_pct = 100;
        rows[n].d.path = VF_PATH_SWEEP;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, sweep, refine tol %d", tol[i]);
    }
    for (int i = 0; i < 2; i++) { /* silhouette re-cast, refined (balanced) or not */
        rows[n].d = base;
        rows[n].d.sweep_recast = 2;
        rows[n].d.flags |= VF_RENDER_SWEEP_RECAST;
        if (i) {
            rows[n].d.sweep_tol = 0;
            rows[n].d.flags |= VF_RENDER_SWEEP_TOL;
        }
        rows[n].scale_pct = 100;
        rows[n].d.path = VF_PATH_SWEEP;
        snprintf(rows[n++].name, sizeof rows[0].name, "balanced, sweep, re-cast 2%s",
                 i ? ", tol 0" : "");
    }
    return n;
}

static int bench_quality(bench *b, sbuf *md, sbuf *csv)
{
    enum { QW = 384, QH = 216, MAXROWS = 28 };
    int tsize = b->quick ? 256 : 512;
    int threads = b->threads[b->nthreads - 1];
    qrow rows[MAXROWS];
    int nrows = quality_rows(rows, MAXROWS);
    sb_printf(md, "\n### Speed versus accuracy: rendering (%dx%d, %d thread%s, median of %d)\n\n"
                  "Error against the `reference` preset at full resolution. Reduced "
                  "resolutions are upscaled (nearest) before comparing. P = on the Pareto front "
                  "(nothing else costs less CPU time and has a higher PSNR).\n",
              QW, QH, threads, threads > 1 ? "s" : "", b->repeat);
    for (uint32_t seed = 1; seed <= 2; seed++) {
        arena_mark m0 = arena_get_mark(b->a);
        raster r;
        if (make_terrain(b->a, tsize, seed, &r))
            return cli_fail("bench: out of memory");
        uint8_t *ref = arena_push_array(b->a, QW * QH, 3, 64);
        uint8_t *img = arena_push_array(b->a, QW * QH, 3, 64);
        uint8_t *up_img = arena_push_array(b->a, QW * QH, 3, 64);
        if (!ref || !img || !up_img)
            return cli_fail("bench: reference frame: out of memory");
        vf_raster er = tool_raster(&r);
        vf_voxelize_desc prm;
        vtm_bench_params(&prm, &er);
        vf_engine *e;
        if (bench_engine(b, threads, &e))
            return 1;
        vf_voxelizer *vz;
        vf_scene *sc;
        vf_view *view;
        double eye[3], look[3];
        vf_render_desc vd;
        bench_view(&vd, NULL, tsize, eye, look);
        vd.quality = VF_QUALITY_BALANCED;
        vd.path = VF_PATH_SWEEP; /* every path's maps, once */
        vd.width = QW;
        vd.height = QH;
        if (vf_engine_voxelizer(e, &prm, &vz, NULL) || vf_voxelizer_scene(e, vz, &sc) ||
            (vd.scene = sc, vf_engine_view(e, &vd, &view, NULL))) {
            cli_fail("bench: quality scene %u: %s", seed, vf_engine_error(e));
            tool_engine_close(e);
            return 1;
        }
        for (int i = 0; i < nrows; i++) {
            vf_render_desc k = rows[i].d;
            rows[i].d = vd;
            rows[i].d.quality = k.quality;
            rows[i].d.path = k.path;
            rows[i].d.ssaa = k.ssaa;
            rows[i].d.step = k.step;
            rows[i].d.interp = k.interp;
            rows[i].d.refine = k.refine;
            rows[i].d.sweep_spacing = k.sweep_spacing;
            rows[i].d.sweep_tol = k.sweep_tol;
            rows[i].d.sweep_recast = k.sweep_recast;
            rows[i].d.flags = vd.flags | k.flags;
        }
        double ms[MAXROWS], cms[MAXROWS], pv[MAXROWS], sv[MAXROWS];
        /* the reference frame first (row 3 is the reference preset) */
        vf_framebuffer rfb = {ref, QW, QH, (size_t)QW * 3};
        if (vf_engine_render(e, view, &rows[3].d, &rfb, NULL)) {
            cli_fail("bench: reference frame: %s", vf_engine_error(e));
            tool_engine_close(e);
            return 1;
        }
        for (int i = 0; i < nrows; i++) {
            int w = QW * rows[i].scale_pct / 100, h = QH * rows[i].scale_pct / 100;
            vf_framebuffer fb = {img, w, h, (size_t)w * 3};
            double t[MAX_REPEAT] = {0}, c[MAX_REPEAT] = {0};
            for (int rep = -1; rep < b->repeat; rep++) {
                uint64_t t0 = plat_now_ns();
                double c0 = cpu_now();
                vf_status st = vf_engine_render(e, view, &rows[i].d, &fb, NULL);
                double dt = seconds_since(t0), dc = cpu_now() - c0;
                if (st) {
                    cli_fail("bench: %s: %s", rows[i].name, vf_engine_error(e));
                    tool_engine_close(e);
                    return 1;
                }
                if (rep >= 0) {
                    t[rep] = dt;
                    c[rep] = dc;
                }
            }
            qsort(t, (size_t)b->repeat, sizeof t[0], cmp_double);
            qsort(c, (size_t)b->repeat, sizeof c[0], cmp_double);
            ms[i] = 1e3 * t[b->repeat / 2];
            cms[i] = 1e3 * c[b->repeat / 2];
            /* nearest upscale of a reduced frame to QW x QH */
            for (int y = 0; y < QH; y++)
                for (int x = 0; x < QW; x++) {
                    int sx = x * w / QW, sy = y * h / QH;
                    memcpy(up_img + 3 * ((size_t)y * QW + x), img + 3 * ((size_t)sy * w + sx), 3);
                }
            pv[i] = psnr(up_img, ref, (size_t)QW * QH * 3);
            sv[i] = ssim(up_img, ref, QW, QH);
            fprintf(stderr, "  quality scene%u %-28s %8.1f ms %6.2f dB\n", seed, rows[i].name,
                    ms[i], pv[i]);
        }
        tool_engine_close(e);
        sb_printf(md, "\n#### scene%u\n\n| setting | ms/frame (wall) | CPU ms/frame | PSNR (dB) | "
                      "SSIM | Pareto |\n| --- | ---: | ---: | ---: | ---: | :---: |\n",
                  seed);
        for (int i = 0; i < nrows; i++) {
            int front = 1;
            for (int j = 0; j < nrows; j++)
                if (j != i && cms[j] <= cms[i] && pv[j] >= pv[i] &&
                    (cms[j] < cms[i] || pv[j] > pv[i]))
                    front = 0;
            sb_printf(md, "| %s | %.1f | %.1f | %.2f | %.4f | %s |\n", rows[i].name, ms[i], cms[i],
                      pv[i], sv[i], front ? "P" : "");
            sb_printf(csv, "scene%u,%s,%d,%.3f,%.3f,%.3f,%.5f,%d\n", seed, rows[i].name, threads,
                      ms[i], cms[i], pv[i], sv[i], front);
        }
        arena_rewind(b->a, m0);
    }
    return 0;
}

/* Density of a stored voxel (RGBA8, density in alpha: vfly.h). */
static double vox_alpha(uint32_t x) { return (double)(x >> 24); }

/* Height of column (i, j)'s iso-surface at the renderer's threshold: the
 * topmost crossing of density 127.5 between voxel centres (a dense tile). */
static double column_surface(const vf_voxel_tile *v, int i, int j, double dz)
{
    const uint32_t *col = v->voxels + ((size_t)j * v->nx + i) * v->nz;
    for (int k = v->nz - 1; k > 0; k--) {
        double hi = vox_alpha(col[k]), lo = vox_alpha(col[k - 1]);
        if (lo >= 127.5 && hi < 127.5)
            return v->origin[2] + (k - 0.5 + (lo - 127.5) / (lo - hi)) * dz;
    }
    return vox_alpha(col[v->nz - 1]) >= 127.5 ? v->origin[2] + v->nz * dz
                                               : v->origin[2] + 0.5 * dz;
}

static int bench_accuracy(bench *b, sbuf *md, sbuf *csv)
{
    int tsize = b->quick ? 256 : 512;
    static const int lods[] = {0, 1, 2, 3};
    static const double sigmas[] = {0.0, 0.5, 1.0, 2.0};
    sb_printf(md, "\n### Speed versus accuracy: voxelization (TERR1 and TERR2, %d² posts, 30 m, "
                  "zscale 10 m, %d thread%s)\n\n"
                  "Surface error: every post's height against the iso-surface (density 127.5, "
                  "linear between voxel centres) of the column that covers it.\n\n"
                  "| terrain | LOD | splat sigma | CPU ms | voxels | rms error (m) | max error (m) |\n"
                  "| --- | ---: | ---: | ---: | ---: | ---: | ---: |\n",
              tsize, b->threads[b->nthreads - 1], b->threads[b->nthreads - 1] > 1 ? "s" : "");
    for (uint32_t seed = 1; seed <= 2; seed++) {
        arena_mark m0 = arena_get_mark(b->a);
        raster r;
        vf_engine *e;
        if (make_terrain(b->a, tsize, seed, &r))
            return cli_fail("bench: accuracy: out of memory");
        if (bench_engine(b, b->threads[b->nthreads - 1], &e))
            return 1;
        vf_raster er = tool_raster(&r);
        for (int li = 0; li < 4; li++)
            for (int si = 0; si < 4; si++) {
                vf_voxelize_desc prm;
                vtm_bench_params(&prm, &er);
                prm.lod = lods[li];
                prm.splat_sigma = sigmas[si];
                size_t mp = vf_engine_mark(e);
                vf_voxelizer *vz;
                vf_voxelize_info plan;
                if (vf_engine_voxelizer(e, &prm, &vz, &plan)) {
                    cli_fail("bench: accuracy: %s", vf_engine_error(e));
                    tool_engine_close(e);
                    return 1;
                }
                int f = 1 << lods[li];
                double t[MAX_REPEAT] = {0}, rms = 0, maxe = 0;
                size_t voxels = 0;
                for (int rep = -1; rep < b->repeat; rep++) {
                    size_t m1 = vf_engine_mark(e);
                    vf_scene *sc;
                    double c0 = cpu_now();
                    vf_status st = vf_voxelizer_scene(e, vz, &sc);
                    double dt = cpu_now() - c0;
                    if (st) {
                        cli_fail("bench: accuracy: %s", vf_engine_error(e));
                        tool_engine_close(e);
                        return 1;
                    }
                    if (rep < 0) {
                        vf_voxel_tile v;
                        vf_scene_tile(sc, 0, &v);
                        voxels = v.stored;
                        double se = 0;
                        for (int y = 0; y < tsize; y++)
                            for (int x = 0; x < tsize; x++) {
                                int jj = tsize - 1 - y; /* row 0 is north */
                                int ci = x / f, cj = jj / f;
                                if (ci >= v.nx || cj >= v.ny)
                                    continue;
                                double err = column_surface(&v, ci, cj, plan.spacing[2]) -
                                             r.data[(size_t)y * tsize + x];
                                se += err * err;
                                maxe = fabs(err) > maxe ? fabs(err) : maxe;
                            }
                        rms = sqrt(se / ((double)tsize * tsize));
                    } else {
                        t[rep] = dt;
                    }
                    vf_engine_rewind(e, m1);
                }
                vf_engine_rewind(e, mp);
                qsort(t, (size_t)b->repeat, sizeof t[0], cmp_double);
                double ms = 1e3 * t[b->repeat / 2];
                sb_printf(md, "| TERR%u | %d | %.1f | %.2f | %zu | %.2f | %.2f |\n", seed, lods[li],
                          sigmas[si], ms, voxels, rms, maxe);
                sb_printf(csv, "TERR%u,lod %d splat %.1f,%d,%.3f,%.4f,%.4f,%zu\n", seed, lods[li],
                          sigmas[si], b->threads[b->nthreads - 1], ms, rms, maxe, voxels);
            }
        tool_engine_close(e);
        arena_rewind(b->a, m0);
    }
    return 0;
}

/* ---- output ---------------------------------------------------------------------- */

/* The Pareto plot of quality.csv (run: cd out/bench && gnuplot quality.gp):
 * CPU time per frame against PSNR, every setting labelled, the front marked. */
static const char pareto_gp[] =
    "# written by vfly bench; run: gnuplot quality.gp\n"
    "set datafile separator ','\n"
    "set xlabel 'CPU ms per frame'\nset ylabel 'PSNR against reference (dB)'\n"
    "set grid\nset key bottom right\nset yrange [15:100]\n"
    "do for [fmt in 'png svg'] {\n"
    "  if (fmt eq 'png') { if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) "
    "{ set terminal pngcairo size 900,600 } else { set terminal png size 900,600 } } "
    "else { set terminal svg size 900,600 }\n"
    "  do for [sc in 'scene1 scene2'] {\n"
    "    set output 'pareto-'.sc.'.'.fmt\n    set title 'speed vs accuracy, '.sc\n"
    "    plot 'quality.csv' every ::1 using (strcol(1) eq sc ? $5 : NaN):6 with points pt 7 "
    "title 'setting', \\\n"
    "         '' every ::1 using (strcol(1) eq sc && $8 == 1 ? $5 : NaN):6 with points pt 6 "
    "ps 2.5 title 'Pareto front', \\\n"
    "         '' every ::1 using (strcol(1) eq sc ? $5 : NaN):6:2 with labels left offset 1,0 "
    "font ',7' notitle\n"
    "  }\n}\n";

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

#define USAGE                                                                                      \
    "usage: vfly bench [--threads 1,2,4 (threads in all; default: 1, 2, ... every CPU)] "          \
    "[--repeat N (default: 5; 3 with --quick)] [--out DIR (default: out/bench)] "                  \
    "[--only vtm,vtr,cva,quality,accuracy (default: all)] [--quick] "                              \
    "[--data DIR (default: $VF_DATA, else tests/data)]"

int cmd_bench(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    static bench b; /* large result table: keep it off the stack */
    memset(&b, 0, sizeof b);
    b.cpus = plat_cpu_count();
    b.repeat = 5;
    const char *outdir = "out/bench", *only = "vtm,vtr,cva,quality,accuracy";
    const char *env = getenv("VF_DATA");
    static char data_buf[PATH_MAX];
    b.data = env && *env ? env : cli_find_resource("tests/data", data_buf, sizeof data_buf);
    if (!b.data)
        b.data = "tests/data"; /* named in the CVA lines' "skipped" note */
    for (int i = 1; i < argc; i++) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(argv[i], "--threads") && v) {
            if (parse_list(v, b.threads, MAX_THREADS, &b.nthreads))
                return cli_usage_error(
                    USAGE, "bench: --threads expects a list like 1,2,4 (each 1..256), got '%s'", v);
            i++;
        } else if (!strcmp(argv[i], "--repeat") && v) {
            char *end;
            long r = strtol(v, &end, 10);
            if (*end || r < 1 || r > MAX_REPEAT - 1)
                return cli_usage_error(USAGE, "bench: --repeat expects 1..%d, got '%s'",
                                       MAX_REPEAT - 1, v);
            b.repeat = (int)r;
            i++;
        } else if (!strcmp(argv[i], "--out") && v) {
            outdir = v;
            i++;
        } else if (!strcmp(argv[i], "--only") && v) {
            only = v;
            for (const char *p = v; *p;) {
                size_t k = strcspn(p, ",");
                static const char *const parts[] = {"vtm", "vtr", "cva", "quality", "accuracy"};
                int ok = 0;
                for (int j = 0; j < 5; j++)
                    ok |= strlen(parts[j]) == k && !strncmp(p, parts[j], k);
                if (!ok)
                    return cli_usage_error(
                        USAGE,
                        "bench: --only expects names from vtm,vtr,cva,quality,accuracy, got '%s'",
                        v);
                p += k + (p[k] == ',');
            }
            i++;
        } else if (!strcmp(argv[i], "--data") && v) {
            b.data = v;
            i++;
        } else if (!strcmp(argv[i], "--quick")) {
            b.quick = 1;
            if (b.repeat == 5)
                b.repeat = 3;
        } else {
            int known = !strcmp(argv[i], "--threads") || !strcmp(argv[i], "--repeat") ||
                        !strcmp(argv[i], "--out") || !strcmp(argv[i], "--only") ||
                        !strcmp(argv[i], "--data");
            return cli_usage_error(USAGE,
                                   known               ? "bench: %s needs a value"
                                   : argv[i][0] == '-' ? "bench: unknown option '%s'"
                                                       : "bench: unexpected argument '%s'",
                                   argv[i]);
        }
    }
    if (b.nthreads == 0) /* 1, 2, ... P */
        for (int t = 1; t <= b.cpus && t <= MAX_THREADS; t++)
            b.threads[b.nthreads++] = t;

    arena a;
    if (cli_arena_init(&a, cli_arena_plan(NULL, 0, 0, BENCH_ARENA_BYTES), "bench"))
        return 1;
    b.a = &a;
    size_t cap = (size_t)1 << 20;
    sbuf csv = {arena_push(&a, cap, 64), 0, cap}, md = {arena_push(&a, cap, 64), 0, cap};
    sbuf qcsv = {arena_push(&a, cap, 64), 0, cap}, acsv = {arena_push(&a, cap, 64), 0, cap};
    if (!csv.s || !md.s || !qcsv.s || !acsv.s) {
        cli_arena_release(&a);
        return cli_fail("bench: out of memory");
    }
    int rc = 0;
    if (strstr(only, "vtm"))
        rc = bench_vtm(&b);
    if (!rc && strstr(only, "vtr"))
        rc = bench_vtr(&b);
    if (!rc && strstr(only, "cva"))
        rc = bench_cva(&b);
    sb_printf(&md, "## vfly bench%s\n\n", b.quick ? " --quick" : "");
    if (!rc && b.nres)
        tables(&b, &md);
    sb_printf(&qcsv, "scene,setting,threads,ms,cpu_ms,psnr_db,ssim,pareto\n");
    sb_printf(&acsv, "terrain,setting,threads,cpu_ms,rms_m,max_m,voxels\n");
    if (!rc && strstr(only, "quality"))
        rc = bench_quality(&b, &md, &qcsv);
    if (!rc && strstr(only, "accuracy"))
        rc = bench_accuracy(&b, &md, &acsv);
    if (rc) {
        cli_arena_release(&a);
        return rc;
    }
    sb_printf(&csv, "algorithm,case,threads,seconds,min,max,runs,oversubscribed\n");
    for (int i = 0; i < b.nres; i++) {
        const bench_result *r = &b.res[i];
        sb_printf(&csv, "%s,%s,%d,%.6f,%.6f,%.6f,%d,%d\n", r->alg, r->cas, r->threads, r->median,
                  r->min, r->max, r->runs, r->threads > b.cpus);
    }
    if (b.nres)
        sb_printf(&md, "\nFit the models: `vfly model %s/bench.csv`.\n", outdir);
    fwrite(md.s, 1, md.n, stdout);

    vf_err e;
    char path[PATH_MAX];
    if (plat_mkdir_p(outdir, &e)) {
        rc = cli_fail_err(&e);
    } else {
        snprintf(path, sizeof path, "%s/bench.csv", outdir);
        if (b.nres && plat_write_atomic(path, csv.s, csv.n, &e))
            rc = cli_fail_err(&e);
        snprintf(path, sizeof path, "%s/bench.md", outdir);
        if (!rc && plat_write_atomic(path, md.s, md.n, &e))
            rc = cli_fail_err(&e);
        snprintf(path, sizeof path, "%s/quality.csv", outdir);
        if (!rc && strstr(only, "quality") && plat_write_atomic(path, qcsv.s, qcsv.n, &e))
            rc = cli_fail_err(&e);
        snprintf(path, sizeof path, "%s/quality.gp", outdir);
        if (!rc && strstr(only, "quality") &&
            plat_write_atomic(path, pareto_gp, strlen(pareto_gp), &e))
            rc = cli_fail_err(&e);
        snprintf(path, sizeof path, "%s/accuracy.csv", outdir);
        if (!rc && strstr(only, "accuracy") && plat_write_atomic(path, acsv.s, acsv.n, &e))
            rc = cli_fail_err(&e);
    }
    cli_arena_release(&a);
    return rc;
}
