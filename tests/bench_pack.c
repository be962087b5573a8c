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
 * Writes out/bench/pack.md and out/bench/pack.csv. */
#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include "arena.h"
#include "pack.h"
#include "packer.h"
#include "plat.h"
#include "testutil.h"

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
    fclose(md);
    fclose(csv);
    plat_mem_release(mem, cap);
    printf("pack: out/bench/pack.md\n");
    return bad;
}
