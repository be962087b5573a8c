#define _GNU_SOURCE /* sched_getaffinity, CPU_* */
/* Suite: pool — every index exactly once, back-to-back dispatch, a late
 * worker never runs a finished batch, thread-count independence, pinning,
 * no allocation per run.
 * Run under TSan by `make sanitize`. */
#include <check.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <string.h>

#include <sched.h>

#include "plat_thread.h"
#include "pool.h"
#include "testutil.h"

static unsigned char mem[1 << 20];

/* A pool of `threads` workers in mem (one at a time: each call reuses it). */
static pool *make_pool(int threads)
{
    arena a;
    vf_err e;
    pool *p;
    arena_init(&a, mem, sizeof mem, "t");
    ck_assert_int_eq(pool_create(&a, threads, &p, &e), VF_OK);
    return p;
}

typedef struct {
    _Atomic uint32_t *hits;
    _Atomic uint32_t bad_worker;
    uint32_t width;
} count_ctx;

static void count_job(void *c, uint32_t i, uint32_t w)
{
    count_ctx *cc = c;
    atomic_fetch_add_explicit(&cc->hits[i], 1, memory_order_relaxed);
    if (w >= cc->width)
        atomic_store(&cc->bad_worker, 1);
}

static void check_counts(int threads, uint32_t n)
{
    pool *p = make_pool(threads);
    _Atomic uint32_t *hits = calloc(n ? n : 1, sizeof *hits);
    count_ctx c = {.hits = hits, .width = pool_width(p)};
    atomic_init(&c.bad_worker, 0);
    pool_run(p, count_job, &c, n);
    for (uint32_t i = 0; i < n; i++)
        ck_assert_msg(atomic_load(&hits[i]) == 1, "job %u ran %u times", i,
                      atomic_load(&hits[i]));
    ck_assert_uint_eq(atomic_load(&c.bad_worker), 0);
    pool_destroy(p);
    free(hits);
}

START_TEST(every_index_once)
{
    static const uint32_t counts[] = {0, 1, 7, 1000000};
    for (int t = 0; t <= 3; t++)
        for (size_t k = 0; k < sizeof counts / sizeof counts[0]; k++) {
            uint32_t n = counts[k];
            if (test_under_tsan() && n > 100000)
                n = 100000;
            check_counts(t, n);
        }
}
END_TEST

static void sum_job(void *c, uint32_t i, uint32_t w)
{
    (void)w;
    uint64_t *out = c;
    out[i] = (uint64_t)i * i + 1; /* each job owns its slot: no race */
}

START_TEST(back_to_back_dispatch)
{
    pool *p = make_pool(2);
    uint64_t out[16];
    int runs = test_under_tsan() ? 10000 : 100000;
    uint64_t before = test_alloc_count();
    for (int r = 0; r < runs; r++) {
        memset(out, 0, sizeof out);
        pool_run(p, sum_job, out, 16);
        for (uint32_t i = 0; i < 16; i++)
            if (out[i] != (uint64_t)i * i + 1)
                ck_abort_msg("run %d job %u lost", r, i);
    }
    ck_assert_uint_eq(test_alloc_count(), before); /* no allocation per run */
    pool_destroy(p);
}
END_TEST

/* A row-band job like the renderer's: the output must not depend on how
 * many threads took part. */
static void band_job(void *c, uint32_t row, uint32_t w)
{
    (void)w;
    uint32_t *img = c;
    uint32_t h = row * 2654435761u;
    for (int x = 0; x < 256; x++) {
        h ^= h << 13;
        h ^= h >> 17;
        h ^= h << 5;
        img[row * 256 + (uint32_t)x] = h;
    }
}

START_TEST(thread_count_independent)
{
    static uint32_t ref[256 * 256], img[256 * 256];
    for (int t = 0; t <= 4; t++) {
        pool *p = make_pool(t);
        pool_run(p, band_job, t == 0 ? ref : img, 256);
        if (t > 0)
            ck_assert_int_eq(memcmp(ref, img, sizeof img), 0);
        pool_destroy(p);
    }
}
END_TEST

/* A run ends when its jobs have, and the next run reuses the queue at
 * once: a worker that wakes late (count 2: the owner often takes both jobs
 * before it is scheduled) must never run the finished batch's fn on the new
 * run's indices. Two batches alternate; each job counts itself in its
 * batch's own array, so a stale execution shows as a 2 two runs later. */
typedef struct {
    _Atomic uint32_t hits[4];
} batch;

static void batch_job(void *c, uint32_t i, uint32_t w)
{
    (void)w;
    batch *b = c;
    atomic_fetch_add_explicit(&b->hits[i], 1, memory_order_relaxed);
}

START_TEST(late_workers_never_run_a_finished_batch)
{
    pool *p = make_pool(3);
    static batch bt[2];
    memset(bt, 0, sizeof bt);
    int runs = test_under_tsan() ? 20000 : 200000;
    for (int r = 0; r < runs; r++) {
        batch *b = &bt[r & 1];
        uint32_t n = 1 + (uint32_t)(r % 3 == 0) + (uint32_t)(r % 5 == 0) * 2; /* 1..4 */
        pool_run(p, batch_job, b, n);
        for (uint32_t i = 0; i < 4; i++) {
            uint32_t h = atomic_load_explicit(&b->hits[i], memory_order_relaxed);
            if (h != (i < n))
                ck_abort_msg("run %d: job %u of %u ran %u times", r, i, n, h);
            atomic_store_explicit(&b->hits[i], 0, memory_order_relaxed);
        }
    }
    pool_destroy(p);
}
END_TEST

/* plat_thread_pin binds to the slot-th allowed CPU (modulo the set). */
START_TEST(pin_binds_to_the_slot)
{
    cpu_set_t all, now;
    ck_assert_int_eq(sched_getaffinity(0, sizeof all, &all), 0);
    int n = CPU_COUNT(&all), first = -1, last = -1;
    for (int c = 0; c < CPU_SETSIZE; c++)
        if (CPU_ISSET(c, &all)) {
            first = first < 0 ? c : first;
            last = c;
        }
    ck_assert_int_eq(plat_thread_pin_self(0), 0);
    ck_assert_int_eq(sched_getaffinity(0, sizeof now, &now), 0);
    ck_assert_int_eq(CPU_COUNT(&now), 1);
    ck_assert(CPU_ISSET(first, &now));
    ck_assert_int_eq(sched_setaffinity(0, sizeof all, &all), 0);
    ck_assert_int_eq(plat_thread_pin_self((unsigned)(n - 1) + (unsigned)n), 0); /* wraps */
    ck_assert_int_eq(sched_getaffinity(0, sizeof now, &now), 0);
    ck_assert_int_eq(CPU_COUNT(&now), 1);
    ck_assert(CPU_ISSET(last, &now));
    ck_assert_int_eq(sched_setaffinity(0, sizeof all, &all), 0);
}
END_TEST

START_TEST(bad_thread_count)
{
    arena a;
    vf_err e;
    pool *p;
    arena_init(&a, mem, sizeof mem, "t");
    ck_assert_int_eq(pool_create(&a, -1, &p, &e), VF_ERR_RANGE);
    ck_assert_int_eq(pool_create(&a, 100000, &p, &e), VF_ERR_RANGE);
    arena tiny;
    arena_init(&tiny, mem, 64, "tiny");
    ck_assert_int_eq(pool_create(&tiny, 1, &p, &e), VF_ERR_NOMEM);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("pool");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, every_index_once);
    tcase_add_test(tc, back_to_back_dispatch);
    tcase_add_test(tc, late_workers_never_run_a_finished_batch);
    tcase_add_test(tc, pin_binds_to_the_slot);
    tcase_add_test(tc, thread_count_independent);
    tcase_add_test(tc, bad_thread_count);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
