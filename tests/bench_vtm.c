/* Benchmark: VTM voxelization throughput against the memory-bandwidth limit.
 *
 * For 1024^2 and 4096^2 synthetic terrains (smooth hills, ~16 voxels of
 * relief), dense / thin sheet, hard fill / Gaussian splat, at 1 and 2 threads:
 * median time of vtm_voxelize (measure + fill + pyramid), voxels/s (voxels
 * of the tiles' boxes), bytes/s written, and a memset of the same output
 * size into the same memory, timed in the same run (the bandwidth limit).
 * Writes out/bench/vtm.md and out/bench/vtm.csv. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plat.h"
#include "pool.h"
#include "vtm.h"

#define ARENA_BYTES ((size_t)6 << 30)

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

static void hills(raster *r, int n)
{
    memset(r, 0, sizeof *r);
    r->width = r->height = n;
    r->channels = 1;
    r->type = VF_TYPE_S16;
    r->data = malloc((size_t)n * n * sizeof(float));
    double k = 2 * M_PI / 1024.0;
    for (int y = 0; y < n; y++)
        for (int x = 0; x < n; x++)
            r->data[(size_t)y * n + x] =
                (float)(100 + 7 * sin(x * k * 3) * cos(y * k * 2) + 5 * sin((x + 2 * y) * k * 5));
}

typedef struct result {
    double t, tmem;
    size_t voxels, bytes;
} result;

static uint64_t median(uint64_t *v, int n)
{
    qsort(v, (size_t)n, sizeof v[0], cmp_u64);
    return v[n / 2];
}

static int run_case(const vtm_plan *plan, arena *a, pool *p, int reps, result *out)
{
    vf_err e;
    uint64_t tv[9], tm[9];
    vtm_result res;
    arena_mark m = arena_get_mark(a);
    for (int r = -1; r < reps; r++) { /* r = -1 warms the pages */
        arena_rewind(a, m);
        uint64_t t0 = plat_now_ns();
        if (vtm_voxelize(plan, a, p, &res, &e)) {
            fprintf(stderr, "bench_vtm: %s\n", e.msg);
            return 1;
        }
        uint64_t t1 = plat_now_ns();
        if (r >= 0)
            tv[r] = t1 - t0;
    }
    size_t voxels = 0, bytes = 0;
    for (int n = 0; n < res.count; n++) {
        voxels += (size_t)res.tiles[n].nx * res.tiles[n].ny * res.tiles[n].nz;
        bytes += volume_stored_voxels(&res.vols[n]) * 4;
    }
    /* the bandwidth limit: the same number of bytes into the same memory */
    unsigned char *dst = (unsigned char *)res.vols[0].vox;
    for (int r = -1; r < reps; r++) {
        uint64_t t0 = plat_now_ns();
        memset(dst, r & 0xFF, bytes);
        uint64_t t1 = plat_now_ns();
        if (r >= 0)
            tm[r] = t1 - t0;
    }
    arena_rewind(a, m);
    out->t = (double)median(tv, reps) * 1e-9;
    out->tmem = (double)median(tm, reps) * 1e-9;
    out->voxels = voxels;
    out->bytes = bytes;
    return 0;
}

int main(void)
{
    static const int sizes[] = {1024, 4096};
    static const struct {
        const char *name;
        int thin;
        double sigma;
    } cfgs[] = {{"dense", 0, 0}, {"dense+splat", 0, 1.0}, {"thin", 1, 0}, {"thin+splat", 1, 1.0}};
    unsigned char *mem = plat_mem_reserve(ARENA_BYTES);
    FILE *md = fopen("out/bench/vtm.md", "w");
    FILE *csv = fopen("out/bench/vtm.csv", "w");
    if (!mem || !md || !csv) {
        fprintf(stderr, "bench_vtm: cannot reserve memory or write out/bench/\n");
        return 1;
    }
    arena a;
    arena_init(&a, mem, ARENA_BYTES, "bench_vtm");
    static unsigned char pool_mem[1 << 16];
    pool *pools[2];
    arena pa;
    vf_err e;
    arena_init(&pa, pool_mem, sizeof pool_mem, "pools");
    if (pool_create(&pa, 0, &pools[0], &e) || pool_create(&pa, 1, &pools[1], &e)) {
        fprintf(stderr, "bench_vtm: %s\n", e.msg);
        return 1;
    }
    fprintf(md,
            "# VTM voxelization (%d cores)\n\n"
            "| terrain | layout | threads | ms | Mvoxels/s | GB/s written | memset GB/s | "
            "x memset time | speedup |\n|---|---|---|---|---|---|---|---|---|\n",
            plat_cpu_count());
    fprintf(csv, "size,layout,threads,seconds,voxels,bytes,voxels_per_s,bytes_per_s,"
                 "memset_bytes_per_s,ratio_to_memset,speedup\n");
    printf("vtm voxelization: median of runs, memset of the same bytes in the same run\n");
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        raster r;
        hills(&r, sizes[s]);
        int reps = sizes[s] > 2048 ? 3 : 7;
        for (size_t c = 0; c < sizeof cfgs / sizeof cfgs[0]; c++) {
            vtm_params prm = {.zscale = 1,
                              .thin = cfgs[c].thin,
                              .splat_sigma = cfgs[c].sigma,
                              .tiles_x = sizes[s] / 1024,
                              .tiles_y = sizes[s] / 1024};
            vtm_plan plan;
            if (vtm_plan_init(&plan, &r, NULL, &prm, &e)) {
                fprintf(stderr, "bench_vtm: %s\n", e.msg);
                return 1;
            }
            result res[2];
            for (int t = 0; t < 2; t++) {
                if (run_case(&plan, &a, pools[t], reps, &res[t]))
                    return 1;
                double speedup = t ? res[0].t / res[1].t : 1.0;
                double vps = res[t].voxels / res[t].t, bps = res[t].bytes / res[t].t;
                double mps = res[t].bytes / res[t].tmem, ratio = res[t].t / res[t].tmem;
                printf("  %4d^2 %-12s threads=%d %9.2f ms %8.1f Mvox/s %6.2f GB/s "
                       "(memset %6.2f GB/s, x%.2f) speedup %.2f\n",
                       sizes[s], cfgs[c].name, t + 1, res[t].t * 1e3, vps / 1e6, bps / 1e9,
                       mps / 1e9, ratio, speedup);
                fprintf(md, "| %d^2 | %s | %d | %.2f | %.1f | %.2f | %.2f | %.2f | %.2f |\n",
                        sizes[s], cfgs[c].name, t + 1, res[t].t * 1e3, vps / 1e6, bps / 1e9,
                        mps / 1e9, ratio, speedup);
                fprintf(csv, "%d,%s,%d,%.6f,%zu,%zu,%.0f,%.0f,%.0f,%.4f,%.4f\n", sizes[s],
                        cfgs[c].name, t + 1, res[t].t, res[t].voxels, res[t].bytes, vps, bps, mps,
                        ratio, speedup);
            }
        }
        free(r.data);
    }
    fprintf(md, "\nx memset time = voxelization time / memset time of the same output bytes "
                "(target <= 2 for dense). Voxels counted over the tiles' boxes; thin sheets "
                "write fewer bytes than their boxes hold.\n");
    fclose(md);
    fclose(csv);
    pool_destroy(pools[0]);
    pool_destroy(pools[1]);
    plat_mem_release(mem, ARENA_BYTES);
    return 0;
}
