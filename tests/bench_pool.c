/* Benchmark: worker-pool dispatch cost (empty and tiny batches), in one run:
 * a pool_run of N jobs against the same work inline. Medians of repeats.
 * Writes out/bench/pool.md and out/bench/pool.csv. */
#include <stdio.h>
#include <stdlib.h>

#include "plat.h"
#include "pool.h"

static _Alignas(64) unsigned char mem[1 << 20];

static void nop_job(void *c, uint32_t i, uint32_t w)
{
    (void)w;
    volatile uint32_t *sink = c;
    sink[i & 63] = i;
}

static int cmp_u64(const void *a, const void *b)
{
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return x < y ? -1 : x > y;
}

int main(void)
{
    static const int threads[] = {0, 1, 2, 3};
    static const uint32_t counts[] = {1, 2, 64, 720};
    enum { REPS = 15, RUNS = 2000 };
    volatile uint32_t sink[64];
    FILE *md = fopen("out/bench/pool.md", "w");
    FILE *csv = fopen("out/bench/pool.csv", "w");
    if (!md || !csv) {
        fprintf(stderr, "bench_pool: cannot write out/bench/\n");
        return 1;
    }
    fprintf(md, "| workers | jobs | median us/dispatch | min | max |\n|---|---|---|---|---|\n");
    fprintf(csv, "threads,jobs,median_us,min_us,max_us\n");
    printf("pool dispatch (%d cores): median of %d x %d dispatches\n", plat_cpu_count(), REPS,
           RUNS);
    for (size_t t = 0; t < sizeof threads / sizeof threads[0]; t++) {
        arena a;
        vf_err e;
        pool *p;
        arena_init(&a, mem, sizeof mem, "bench");
        if (pool_create(&a, threads[t], &p, &e) != VF_OK) {
            fprintf(stderr, "bench_pool: %s\n", e.msg);
            return 1;
        }
        for (size_t c = 0; c < sizeof counts / sizeof counts[0]; c++) {
            uint64_t us[REPS];
            for (int r = 0; r < REPS; r++) {
                uint64_t t0 = plat_now_ns();
                for (int k = 0; k < RUNS; k++)
                    pool_run(p, nop_job, (void *)sink, counts[c]);
                us[r] = (plat_now_ns() - t0) / RUNS; /* ns per dispatch */
            }
            qsort(us, REPS, sizeof us[0], cmp_u64);
            printf("  threads=%d jobs=%4u  %7.2f us/dispatch (min %.2f, max %.2f)\n",
                   threads[t], counts[c], us[REPS / 2] / 1e3, us[0] / 1e3, us[REPS - 1] / 1e3);
            fprintf(md, "| %d | %u | %.2f | %.2f | %.2f |\n", threads[t] + 1, counts[c],
                    us[REPS / 2] / 1e3, us[0] / 1e3, us[REPS - 1] / 1e3);
            fprintf(csv, "%d,%u,%.3f,%.3f,%.3f\n", threads[t], counts[c], us[REPS / 2] / 1e3,
                    us[0] / 1e3, us[REPS - 1] / 1e3);
        }
        pool_destroy(p);
    }
    fclose(md);
    fclose(csv);
    return 0;
}
