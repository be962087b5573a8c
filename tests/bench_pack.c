/* Benchmark: pack build throughput on 1 and 2 threads (packer_build_split),
 * in one run, on generated terrain at 2048^2 and 8192^2 posts, 128-post
 * tiles: rolling terrain (bench_fly's: 10 m posts, 100..700 m, colour) by
 * default, or with VF_BENCH_PACK_TERRAIN=steep the steep 16-bit terrain of
 * issue 16 (2000 + 800 sin(37x) cos(23y) + 300 sin(211x + 97y) m, x, y in
 * [0, 1) across the grid, 1 m posts; its coarse tiles are tall columns and
 * cost several times more). The pack goes to a sink that hashes every
 * write with its offset (order-independent), so the bytes of the thread
 * counts are compared without a 200 MB file. Repetitions are interleaved
 * (1 thread, 2 threads, then again) and the table gives medians.
 *
 *   VF_BENCH_PACK_SIDES=2048,8192 (default)   VF_BENCH_PACK_REPS=3
 *
 * Besides wall time, each run records the process CPU time and each
 * thread's CPU time in the per-tile work (packer_split.thread_cpu_s): on a
 * host shared with other jobs the wall ratio measures the scheduler, while
 * the busiest thread's CPU time is the build's critical path with a core
 * per thread (its ratio is the speed-up a dedicated machine would see).
 *
 * Then the command itself, end to end (VF_BENCH_PACK_CLI=SIDE, default
 * 8192; 0 skips it): the steep terrain written as a SIDE^2 16-bit PGM, and
 * `vfly pack` of it (in-process: read, colour-less level pyramid, tiles,
 * writes into the temporary file, fsync, rename) at --threads 1 and 2,
 * interleaved, wall and process CPU time, the two packs compared byte for
 * byte.
 *
 * Writes out/bench/pack.md and out/bench/pack.csv. */
#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "arena.h"
#include "load.h"
#include "pack.h"
#include "packer.h"
#include "plat.h"
#include "testutil.h"

int cmd_pack(int argc, char **argv);

typedef struct hash_sink {
    _Atomic uint64_t sum;
    _Atomic uint64_t bytes;
} hash_sink;

static vf_status hash_write(void *user, uint64_t off, const void *buf, size_t len, vf_err *e)
{
    (void)e;
    hash_sink *h = user;
    uint64_t c = pack_crc32(buf, len);
    uint64_t k = (off + 1) * 0x9E3779B97F4A7C15ull;
    atomic_fetch_add(&h->sum, (c + 1) * (k | 1) ^ (k >> 29));
    atomic_fetch_add(&h->bytes, len);
    return VF_OK;
}

static void steep(void *user, const pack_info *p, unsigned l, uint32_t tx, uint32_t ty, float *h,
                  uint8_t *rgb)
{
    (void)user;
    uint32_t S = p->side;
    double W = p->width, H = p->height, f = ldexp(1.0, (int)l);
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            size_t o = (size_t)r * S + c;
            if (!pack_rec_post(p, l, tx, ty, r, c, &i, &js)) {
                h[o] = NAN;
                memset(rgb + 3 * o, 0, 3);
                continue;
            }
            double x = ((double)i + 0.5) * f / W, y = ((double)js + 0.5) * f / H;
            double z = 2000 + 800 * sin(37 * x) * cos(23 * y) + 300 * sin(211 * x + 97 * y);
            h[o] = (float)z;
            uint8_t g = (uint8_t)(40 + (z - 900) / 2200 * 200);
            rgb[3 * o] = rgb[3 * o + 1] = rgb[3 * o + 2] = g;
        }
}

static double cpu_s(void)
{
    struct rusage ru;
    getrusage(RUSAGE_SELF, &ru);
    return (double)ru.ru_utime.tv_sec + (double)ru.ru_stime.tv_sec +
           1e-6 * (double)(ru.ru_utime.tv_usec + ru.ru_stime.tv_usec);
}

/* The command's stages through the API at `threads`, timed by CPU: the
 * read (serial: this thread's CPU), the levels (every thread's CPU), the
 * tiles (each thread's CPU: the busiest), into the hashing sink. Returns
 * the critical path with a core per thread: the read, the levels' CPU
 * shared evenly (small row-band jobs from a shared counter), the busiest
 * tile thread. */
static double stage_path(const char *pgm, int threads, double *rd, double *lev, double *til)
{
    size_t cap = (size_t)3 << 30;
    void *m = plat_mem_reserve(cap);
    if (!m)
        return -1;
    arena a;
    arena_init(&a, m, cap, "bench_pack stages");
    raster el;
    vf_err e;
    pack_info pi;
    packer_raster_src src;
    double range[2], tcpu[2] = {0, 0}, c0 = plat_thread_cpu_s(), path = -1;
    if (load_raster(pgm, NULL, &a, &el, &e) == VF_OK &&
        pack_plan(&pi, (uint32_t)el.width, (uint32_t)el.height, 128, 0, 1, 1, PACK_DEFAULT_SIGMA,
                  &e) == VF_OK) {
        *rd = plat_thread_cpu_s() - c0;
        double p0 = cpu_s();
        if (packer_raster_prepare_mt(&src, &pi, &el, NULL, &a, threads, range, &e) == VF_OK) {
            *lev = cpu_s() - p0;
            hash_sink hs = {0, 0};
            packer_split sp = {.threads = threads, .ranks = 1, .thread_cpu_s = tcpu,
                               .range_known = 1, .range = {range[0], range[1]}};
            if (packer_build_split(&pi, packer_raster_tile, &src, hash_write, &hs, &a, 0, &sp,
                                   &e) == VF_OK) {
                *til = tcpu[0] > tcpu[1] ? tcpu[0] : tcpu[1];
                path = *rd + *lev / threads + *til;
            }
        }
    }
    if (path < 0)
        fprintf(stderr, "bench_pack: stages: %s\n", e.msg);
    plat_mem_release(m, cap);
    return path;
}

/* `vfly pack` of the steep terrain as a side^2 PGM16, 1 and 2 threads. */
static int bench_cli(int side, int reps, FILE *md, FILE *csv)
{
    char pgm[256], out[2][256];
    snprintf(pgm, sizeof pgm, "out/bench/pack_steep_%d.pgm", side);
    if (test_write_steep_pgm(pgm, side, side) != 0) {
        fprintf(stderr, "bench_pack: cannot write %s\n", pgm);
        return 1;
    }
    static char so[1 << 16], se[1 << 16];
    double t[2][15], cpu[2][15];
    int bad = 0;
    printf("vfly pack of the steep %d^2 PGM16 (1 m posts), load %.1f\n", side, test_load_avg());
    for (int r = 0; r < reps; r++)
        for (int k = 0; k < 2; k++) {
            char th[16];
            snprintf(th, sizeof th, "%d", k + 1);
            snprintf(out[k], sizeof out[k], "out/bench/pack_steep_t%d.vfp", k + 1);
            char *argv[] = {"pack", pgm, "--threads", th, "--out", out[k], NULL};
            double c0 = cpu_s();
            uint64_t t0 = plat_now_ns();
            if (test_run_split(cmd_pack, 6, argv, so, se, sizeof so) != 0) {
                fprintf(stderr, "bench_pack: vfly pack: %s", se);
                return 1;
            }
            t[k][r] = (double)(plat_now_ns() - t0) / 1e9;
            cpu[k][r] = cpu_s() - c0;
            fprintf(csv, "cli%d,0,%d,%d,%.4f,%.4f\n", side, k + 1, r, t[k][r], cpu[k][r]);
            printf("  vfly pack %d^2  --threads %d  run %d: %.3f s (cpu %.3f s)\n", side, k + 1, r,
                   t[k][r], cpu[k][r]);
            fflush(stdout);
        }
    double rd[2][15], lev[2][15], til[2][15], path[2][15];
    for (int r = 0; r < reps; r++)
        for (int k = 0; k < 2; k++) {
            path[k][r] = stage_path(pgm, k + 1, &rd[k][r], &lev[k][r], &til[k][r]);
            if (path[k][r] < 0)
                return 1;
            printf("  stages %d^2  %d thread%s run %d: read %.3f s, levels %.3f s CPU, busiest "
                   "tile thread %.3f s: critical path %.3f s\n",
                   side, k + 1, k ? "s" : " ", r, rd[k][r], lev[k][r], til[k][r], path[k][r]);
            fflush(stdout);
        }
    double p1 = test_median(path[0], reps), p2 = test_median(path[1], reps);
    double r1 = test_median(rd[0], reps), l1 = test_median(lev[0], reps),
           l2 = test_median(lev[1], reps), b1 = test_median(til[0], reps),
           b2 = test_median(til[1], reps);
    printf("vfly pack %d^2 stages: critical path %.3f s (1 thread) / %.3f s (2 threads): %.2fx "
           "with a core per thread\n",
           side, p1, p2, p1 / p2);
    int same = test_same_file(out[0], out[1]);
    bad |= !same;
    const char *sl = strstr(so, "slot_bytes: ");
    unsigned long long slot = 0;
    if (sl)
        sscanf(sl, "slot_bytes: %llu", &slot);
    double m1 = test_median(t[0], reps), m2 = test_median(t[1], reps);
    double c1 = test_median(cpu[0], reps), c2 = test_median(cpu[1], reps);
    printf("vfly pack %d^2: 1 thread %.3f s, 2 threads %.3f s: %.2fx (CPU %.2f / %.2f s), "
           "slot %.1f MiB, bytes %s\n",
           side, m1, m2, m1 / m2, c1, c2, (double)slot / (1 << 20), same ? "equal" : "DIFFER");
    fprintf(md, "\n`vfly pack` of the steep terrain as a %d^2 PGM16 (read, level pyramid, tiles, "
                "writes, fsync, rename), median of %d interleaved runs, load %.1f\n\n"
                "| posts | 1 thread s | 2 threads s | speed-up | CPU s 1 / 2 thr | slot_bytes MiB | "
                "bytes equal |\n|---|---|---|---|---|---|---|\n"
                "| %d^2 | %.2f | %.2f | %.2fx | %.2f / %.2f | %.1f | %s |\n",
            side, reps, test_load_avg(), side, m1, m2, m1 / m2, c1, c2, (double)slot / (1 << 20),
            same ? "yes" : "NO");
    fprintf(md, "\nThe same stages through the API, CPU seconds (medians): read %.2f (serial); "
                "levels %.2f / %.2f (1 / 2 threads, all threads); tiles, busiest thread %.2f / "
                "%.2f. Critical path with a core per thread (read + levels / threads + busiest "
                "tile thread): %.2f s / %.2f s = **%.2fx**.\n",
            r1, l1, l2, b1, b2, p1, p2, p1 / p2);
    remove(pgm);
    remove(out[0]);
    remove(out[1]);
    return bad;
}

int main(void)
{
    const char *sides_env = getenv("VF_BENCH_PACK_SIDES");
    const char *reps_env = getenv("VF_BENCH_PACK_REPS");
    char sides_buf[128];
    snprintf(sides_buf, sizeof sides_buf, "%s", sides_env && *sides_env ? sides_env : "2048,8192");
    int reps = reps_env ? atoi(reps_env) : 3;
    const char *ter = getenv("VF_BENCH_PACK_TERRAIN");
    int is_steep = ter && !strcmp(ter, "steep");
    packer_tile_fn src = is_steep ? steep : test_rolling_tile;
    double spacing = is_steep ? 1 : 10;
    reps = reps < 1 ? 1 : reps > 15 ? 15 : reps;
    FILE *md = fopen("out/bench/pack.md", "w"), *csv = fopen("out/bench/pack.csv", "w");
    if (!md || !csv) {
        fprintf(stderr, "bench_pack: cannot write out/bench/\n");
        return 1;
    }
    size_t cap = (size_t)4 << 30;
    void *mem = plat_mem_reserve(cap);
    if (!mem) {
        fprintf(stderr, "bench_pack: cannot reserve %zu bytes\n", cap);
        return 1;
    }
    printf("pack build (%d CPUs): %s terrain, 128-post tiles, median of %d interleaved runs\n",
           plat_cpu_count(), is_steep ? "steep" : "rolling", reps);
    fprintf(md, "%s terrain (tests/bench_pack.c), 128-post tiles, median of %d interleaved runs\n\n",
            is_steep ? "steep" : "rolling", reps);
    fprintf(md, "| posts | tiles | 1 thread s | 2 threads s | speed-up | Mposts/s (2 thr) | "
                "CPU ms/tile | CPU s 1 / 2 thr | busiest thread CPU s 1 / 2 thr | bytes equal |\n"
                "|---|---|---|---|---|---|---|---|---|---|\n");
    fprintf(csv, "side,tiles,threads,rep,seconds,cpu_seconds\n");
    int bad = 0;
    for (char *tok = strtok(sides_buf, ","); tok; tok = strtok(NULL, ",")) {
        uint32_t side = (uint32_t)atoi(tok);
        if (side < 16 || side > 65536)
            continue;
        double t[2][15], cpu[2][15], crit[2][15];
        uint64_t sum[2] = {0, 0};
        pack_info pi;
        for (int r = 0; r < reps; r++)
            for (int k = 0; k < 2; k++) {
                vf_err e;
                if (pack_plan(&pi, side, side, 128, 1, spacing, spacing, PACK_DEFAULT_SIGMA, &e) != VF_OK) {
                    fprintf(stderr, "bench_pack: %s\n", e.msg);
                    return 1;
                }
                arena a;
                arena_init(&a, mem, cap, "bench_pack");
                hash_sink hs = {0, 0};
                double tcpu[2] = {0, 0};
                packer_split sp = {.threads = k + 1, .ranks = 1, .thread_cpu_s = tcpu};
                double c0 = cpu_s();
                uint64_t t0 = plat_now_ns();
                if (packer_build_split(&pi, src, NULL, hash_write, &hs, &a, 0, &sp, &e) !=
                    VF_OK) {
                    fprintf(stderr, "bench_pack: %u^2: %s\n", side, e.msg);
                    return 1;
                }
                t[k][r] = (double)(plat_now_ns() - t0) / 1e9;
                cpu[k][r] = cpu_s() - c0;
                crit[k][r] = tcpu[0] > tcpu[1] ? tcpu[0] : tcpu[1];
                uint64_t h = atomic_load(&hs.sum) ^ atomic_load(&hs.bytes);
                if (r == 0)
                    sum[k] = h;
                else if (h != sum[k])
                    bad = 1;
                fprintf(csv, "%u,%u,%d,%d,%.4f,%.4f\n", side, pi.tile_count, k + 1, r, t[k][r],
                        cpu[k][r]);
                printf("  %u^2  %d thread%s  run %d: %.3f s (cpu %.3f s: %.2f cores; busiest "
                       "thread %.3f s)\n",
                       side, k + 1, k ? "s" : " ", r, t[k][r], cpu[k][r], cpu[k][r] / t[k][r],
                       crit[k][r]);
                fflush(stdout);
            }
        qsort(t[0], (size_t)reps, sizeof(double), test_cmp_double);
        qsort(t[1], (size_t)reps, sizeof(double), test_cmp_double);
        qsort(cpu[0], (size_t)reps, sizeof(double), test_cmp_double);
        qsort(cpu[1], (size_t)reps, sizeof(double), test_cmp_double);
        qsort(crit[0], (size_t)reps, sizeof(double), test_cmp_double);
        qsort(crit[1], (size_t)reps, sizeof(double), test_cmp_double);
        double k1 = crit[0][reps / 2], k2 = crit[1][reps / 2];
        double m1 = t[0][reps / 2], m2 = t[1][reps / 2];
        double c1 = cpu[0][reps / 2], c2 = cpu[1][reps / 2];
        int same = sum[0] == sum[1];
        bad |= !same;
        printf("%u^2: 1 thread %.3f s (%.3f..%.3f), 2 threads %.3f s (%.3f..%.3f): %.2fx, "
               "bytes %s\n",
               side, m1, t[0][0], t[0][reps - 1], m2, t[1][0], t[1][reps - 1], m1 / m2,
               same ? "equal" : "DIFFER");
        printf("%u^2: busiest thread's CPU %.3f s (1 thread) / %.3f s (2 threads): %.2fx with a "
               "core per thread\n",
               side, k1, k2, k1 / k2);
        fprintf(md, "| %u^2 | %u | %.2f | %.2f | %.2fx | %.2f | %.2f | %.2f / %.2f | %.2f / %.2f = "
                    "%.2fx | %s |\n",
                side, pi.tile_count, m1, m2, m1 / m2, (double)side * side / m2 / 1e6,
                1e3 * c1 / pi.tile_count, c1, c2, k1, k2, k1 / k2, same ? "yes" : "NO");
    }
    plat_mem_release(mem, cap);
    const char *cli_env = getenv("VF_BENCH_PACK_CLI");
    int cli = cli_env && *cli_env ? atoi(cli_env) : 8192;
    if (cli >= 64 && cli <= 16384)
        bad |= bench_cli(cli, reps, md, csv);
    fclose(md);
    fclose(csv);
    printf("pack: out/bench/pack.md\n");
    return bad;
}
